"""The local East-North-Up frame that everything is planned in.

Horizontal: an azimuthal-equidistant projection centred on home, through pyproj with
``always_xy=True`` (x = East, y = North, metres). Vertical: metres above home's ground,
which is what MAVLink's relative-altitude frames fly, so a constant-altitude leg stays
level in the map. The vertical axis passes through unchanged; it is not topocentric Up,
which drops by d^2 / 2R away from home (about 2 m at 5 km).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from pyproj import CRS, Transformer

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LocalFrame:
    """ENU frame centred on (lat0, lon0); altitudes are metres above home's ground."""

    lat0: float
    lon0: float
    _forward: Transformer = field(init=False, repr=False, compare=False)
    _inverse: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lat0", float(self.lat0))
        object.__setattr__(self, "lon0", float(self.lon0))
        if not (-90.0 <= self.lat0 <= 90.0 and -180.0 <= self.lon0 <= 180.0):
            raise ValueError(f"frame origin {self.lat0}, {self.lon0} is not a latitude/longitude")
        local = CRS.from_proj4(
            f"+proj=aeqd +lat_0={self.lat0!r} +lon_0={self.lon0!r} +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
        )
        geographic = CRS.from_epsg(4326)
        object.__setattr__(self, "_forward", Transformer.from_crs(geographic, local, always_xy=True))
        object.__setattr__(self, "_inverse", Transformer.from_crs(local, geographic, always_xy=True))

    @property
    def proj_string(self) -> str:
        return f"+proj=aeqd +lat_0={self.lat0!r} +lon_0={self.lon0!r} +ellps=WGS84 +units=m"

    def lonlat_to_en(self, lon: npt.ArrayLike, lat: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        e, n = self._forward.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(e, float), np.asarray(n, float)

    def en_to_lonlat(self, e: npt.ArrayLike, n: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        lon, lat = self._inverse.transform(np.asarray(e, float), np.asarray(n, float))
        return np.asarray(lon, float), np.asarray(lat, float)

    def to_enu(self, lla: npt.ArrayLike) -> FloatArray:
        """(N, 3) lat, lon, alt-above-home → (N, 3) east, north, up."""
        pts = np.atleast_2d(np.asarray(lla, float))
        e, n = self.lonlat_to_en(pts[:, 1], pts[:, 0])
        return np.column_stack([e, n, pts[:, 2]])

    def to_lla(self, enu: npt.ArrayLike) -> FloatArray:
        """(N, 3) east, north, up → (N, 3) lat, lon, alt-above-home."""
        pts = np.atleast_2d(np.asarray(enu, float))
        lon, lat = self.en_to_lonlat(pts[:, 0], pts[:, 1])
        return np.column_stack([lat, lon, pts[:, 2]])

    def transform_coords(self, lonlat: FloatArray) -> FloatArray:
        """(N, 2) lon, lat → (N, 2) east, north; the shape that ``shapely.transform`` passes."""
        e, n = self.lonlat_to_en(lonlat[:, 0], lonlat[:, 1])
        return np.column_stack([e, n])

"""The emulator's own local frame: metres east and north of home, by pyproj's azimuthal equidistant.

The emulator is the product's second opinion, so it shares no code with it (neither ``missionplan``
nor ``geo``): it projects waypoints and its flown position with pyproj by itself. The projection is
the one the DESIGN names for the local frame (``+proj=aeqd`` centred on home, WGS 84, ``always_xy``:
x east, y north); the third coordinate, metres above home, passes through unchanged.
"""

from __future__ import annotations

from pyproj import CRS, Transformer


class EnuFrame:
    """East, north (metres) about (lat0, lon0); up is the altitude above home, unchanged."""

    def __init__(self, lat0: float, lon0: float) -> None:
        self.lat0, self.lon0 = float(lat0), float(lon0)
        local = CRS.from_proj4(
            f"+proj=aeqd +lat_0={self.lat0!r} +lon_0={self.lon0!r} +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
        )
        geographic = CRS.from_epsg(4326)
        self._forward = Transformer.from_crs(geographic, local, always_xy=True)
        self._inverse = Transformer.from_crs(local, geographic, always_xy=True)

    def to_enu(self, lat: float, lon: float, alt: float = 0.0) -> tuple[float, float, float]:
        """A latitude, longitude (degrees) and altitude above home as east, north, up (metres)."""
        e, n = self._forward.transform(lon, lat)
        return float(e), float(n), float(alt)

    def to_lla(self, e: float, n: float, u: float = 0.0) -> tuple[float, float, float]:
        """East, north, up (metres) as latitude, longitude (degrees) and altitude above home."""
        lon, lat = self._inverse.transform(e, n)
        return float(lat), float(lon), float(u)

"""UAS geographical zones as read from a file: volumes with vertical limits, when they apply, and a
spatial index over them.

A zone is one or more volumes (ED-269's ``geometry[]``): an outline in lon/lat degrees between a
lower and an upper limit. Outlines have no holes: a zone's outline is its exterior ring, holes
filled, because a fence cannot hold a hole either and the filled outline only errs on the side of
keeping out. A circle keeps its centre and radius beside an outline that contains it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.airspace.schedule import Applicability

FloatArray = npt.NDArray[np.float64]

RESTRICTIONS = ("PROHIBITED", "REQ_AUTHORISATION", "CONDITIONAL", "NO_RESTRICTION")
REFERENCES = ("AGL", "AMSL", "WGS84")
CIRCLE_SIDES = 64
_A, _F = 6378137.0, 1 / 298.257223563  # WGS 84
_E2 = _F * (2 - _F)


@dataclass(frozen=True)
class Limit:
    """A vertical limit in metres; None is the ground (as a lower limit) or unlimited (as an upper one)."""

    metres: float | None
    reference: str  # "AGL", "AMSL" or "WGS84"; a null limit keeps its stated reference, or "AGL" if none

    def describe(self, lower: bool) -> str:
        """E.g. "30 m AGL"; a null limit is "the ground" (lower) or "unlimited" (upper)."""
        if self.metres is None:
            return "the ground" if lower else "unlimited"
        return f"{self.metres:g} m {self.reference}"


@dataclass(frozen=True)
class Volume:
    """One element of a zone's geometry: an outline between two limits."""

    outline: shapely.Polygon  # lon/lat degrees, valid, no holes; for a circle, a 64-gon that contains it
    lower: Limit
    upper: Limit
    circle: tuple[float, float, float] | None = None  # (lon, lat, radius_m) of a Circle projection


@dataclass(frozen=True)
class Malformed:
    """A zone that could not be used: where it is in its file, and why."""

    source: str
    index: int  # position in the file's zone list
    identifier: str | None
    reason: str  # one line

    def __str__(self) -> str:
        named = f' ("{self.identifier}")' if self.identifier is not None else ""
        return f"{self.source}: zone #{self.index}{named}: {self.reason}"


@dataclass(frozen=True)
class Zone:
    """A UAS geographical zone: its restriction, volumes, and when it applies (empty: always)."""

    identifier: str
    restriction: str  # one of RESTRICTIONS
    volumes: tuple[Volume, ...]
    applicability: tuple[Applicability, ...]  # empty: applies always
    name: str = ""
    message: str = ""
    reasons: tuple[str, ...] = ()
    source: str = ""  # the file it came from (path string, or "<dict>")
    index: int = 0  # its position in that file's zone list

    def applies(self, start: datetime, end: datetime) -> bool:
        """True if the zone applies at any instant of [start, end]: while any of its entries applies."""
        return not self.applicability or any(entry.applies(start, end) for entry in self.applicability)

    def when(self) -> str:
        """When it applies, in words: "always", "permanent", or its windows and weekly slots."""
        return "; ".join(entry.describe() for entry in self.applicability) if self.applicability else "always"

    def describe(self) -> str:
        """For messages: 'zone "LSZH-CTR" (Zurich airport, PROHIBITED)'."""
        what = f"{self.name}, {self.restriction}" if self.name else self.restriction
        return f'zone "{self.identifier}" ({what})'


@dataclass
class Airspace:
    """The usable zones of one or more files, the malformed ones, and the files read."""

    zones: list[Zone]
    malformed: list[Malformed] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    _index: _VolumeIndex | None = field(default=None, init=False, repr=False, compare=False)

    def near(self, lon_min: float, lat_min: float, lon_max: float, lat_max: float) -> list[Zone]:
        """The zones, in order, with a volume whose outline's bounding box meets the box (edges included)."""
        index = self._index
        if index is None or index.stale(self.zones):  # built once; again only if the zone list was changed
            index = self._index = _VolumeIndex(self.zones)
        return [self.zones[i] for i in index.query(lon_min, lat_min, lon_max, lat_max)]

    def __len__(self) -> int:
        return len(self.zones)


def circle_outlines(lon: FloatArray, lat: FloatArray, radius_m: FloatArray, sides: int = 64) -> FloatArray:
    """Rings (k, sides + 1, 2) of lon/lat regular polygons that contain the geodesic circles, all at once.

    The vertices lie at radius / cos(pi / sides), so that the middle of every edge is at the radius
    or beyond. They are placed with the ellipsoid's local radii of curvature (meridional at the
    middle latitude of centre and vertex, prime vertical at the vertex): exact to first order,
    numpy only. What is left over grows with radius x tan(latitude) (edges are straight in degrees,
    not on the ellipsoid); measured against pyproj.Geod it stays below 0.2 (radius / a) tan|lat|,
    so the vertices go out by 0.3 of that, and by 2e-6 for rounding: 0.12 % + 0.03 % larger than
    the circle for a 5 km one at 42 degrees.
    """
    lon, lat, radius = (np.asarray(a, np.float64)[:, None] for a in (lon, lat, radius_m))
    phi0 = np.radians(lat)
    margin = 1.0 + 0.3 * radius / _A * np.abs(np.tan(phi0)) + 2e-6
    reach = radius / np.cos(np.pi / sides) * margin
    azimuth = np.arange(sides + 1) * (2 * np.pi / sides)
    azimuth[-1] = 0.0  # the ring closes on its first vertex exactly
    north, east = reach * np.cos(azimuth), reach * np.sin(azimuth)
    phi = phi0 + north / _meridional(phi0 + north / _meridional(phi0) / 2)
    sin_phi = np.sin(phi)
    lam = east * np.sqrt(1.0 - _E2 * sin_phi**2) / (_A * np.cos(phi))
    return np.stack([lon + np.degrees(lam), np.degrees(phi)], axis=-1)


def _meridional(phi: FloatArray) -> FloatArray:
    return _A * (1.0 - _E2) / (1.0 - _E2 * np.sin(phi) ** 2) ** 1.5


class _VolumeIndex:
    """An STRtree over every volume outline of a zone list, answering with zone positions."""

    def __init__(self, zones: list[Zone]) -> None:
        self.zones = zones
        self.ids = [id(zone) for zone in zones]
        outlines = [volume.outline for zone in zones for volume in zone.volumes]
        self.zone_of = np.repeat(np.arange(len(zones)), [len(zone.volumes) for zone in zones])
        self.tree = shapely.STRtree(outlines)

    def stale(self, zones: list[Zone]) -> bool:
        return zones is not self.zones or len(zones) != len(self.ids) or [id(z) for z in zones] != self.ids

    def query(self, lon_min: float, lat_min: float, lon_max: float, lat_max: float) -> list[int]:
        box: Any = shapely.box(
            min(lon_min, lon_max), min(lat_min, lat_max), max(lon_min, lon_max), max(lat_min, lat_max)
        )
        hits = self.tree.query(box)  # no predicate: bounding boxes that intersect
        return [int(i) for i in np.unique(self.zone_of[hits])]

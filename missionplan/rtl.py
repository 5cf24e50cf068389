"""What the autopilot's own RTL would hit: it climbs to its return altitude and flies straight home.

ArduPilot (RTL_ALT, default 15 m) and PX4 (RTL_RETURN_ALT, default 30 m) both climb to at least
that altitude where they are, fly straight to home at it, and descend (research on real SITLs:
ArduPilot at 15 m went through a 30 m building, PX4 at 30 m through a 42 m one). A failsafe
(link loss, low battery) can start it from any point of the mission, so every point is checked.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from geo.clearance import path_clearance
from geo.geojson import Buildings

FloatArray = npt.NDArray[np.float64]
DEFAULT_RETURN_ALT_M = {"ardupilot": 15.0, "px4": 30.0}
RETURN_ALT_PARAM = {"ardupilot": ("RTL_ALT", 100.0), "px4": ("RTL_RETURN_ALT", 1.0)}  # name, units per metre


@dataclass(frozen=True)
class RTLCheck:
    return_alt_m: float
    source: str  # where the return altitude came from
    safe: bool
    worst_point: FloatArray  # ENU point of the route from which RTL comes closest to a building
    worst_clearance_m: float
    building: str | None  # the building it would come closest to
    needed_alt_m: float  # the lowest return altitude clearing every building on every way home

    def to_dict(self) -> dict[str, object]:
        return {
            "return_alt_m": self.return_alt_m,
            "source": self.source,
            "safe": self.safe,
            "worst_point_enu": [round(float(v), 2) for v in self.worst_point],
            "worst_clearance_m": round(self.worst_clearance_m, 3),
            "building": self.building,
            "needed_return_alt_m": round(self.needed_alt_m, 1),
        }


def rtl_path(point: FloatArray, return_alt: float) -> FloatArray:
    """The autopilot's RTL from ``point``: up to the return altitude, straight home, down."""
    h = max(float(point[2]), return_alt)
    return np.array([point, [point[0], point[1], h], [0.0, 0.0, h], [0.0, 0.0, 0.0]])


def check_failsafe_rtl(
    route: npt.ArrayLike, buildings: Buildings, return_alt: float, safety: float, source: str, spacing: float = 5.0
) -> RTLCheck:
    """RTL started from points every ``spacing`` metres along the route (ENU, home at the origin)."""
    points = _along(np.asarray(route, float), spacing)
    worst = (math.inf, points[0], -1)
    needed = 0.0
    for p in points:
        c = path_clearance(rtl_path(p, return_alt), buildings)
        if c.distance < worst[0]:
            worst = (c.distance, p, c.building)
        needed = max(needed, _needed_alt(p, buildings, safety))
    distance, point, building = worst
    return RTLCheck(
        return_alt_m=return_alt,
        source=source,
        safe=distance >= safety,
        worst_point=point,
        worst_clearance_m=float(distance),
        building=buildings.describe(building) if building >= 0 else None,
        needed_alt_m=needed,
    )


def buildings_in_the_way(path: npt.ArrayLike, buildings: Buildings, safety: float) -> list[str]:
    """Every building the path comes closer to than ``safety`` (exact 3D distance)."""
    from geo.clearance import segment_prism_distance

    pts = np.asarray(path, float)
    names = []
    for b in range(len(buildings)):
        for a, c in itertools.pairwise(pts):
            line = shapely.LineString([a[:2], c[:2]]) if np.hypot(*(c - a)[:2]) > 1e-9 else shapely.Point(a[:2])
            if shapely.distance(line, buildings.footprints[b]) >= safety:
                continue
            d = segment_prism_distance(
                a, c, buildings.footprints[b], float(buildings.bottoms[b]), float(buildings.tops[b])
            )
            if d < safety:
                names.append(f"{buildings.describe(b)}, {buildings.tops[b]:.0f} m tall")
                break
    return names


def _along(route: FloatArray, spacing: float) -> FloatArray:
    out = [route[0]]
    for a, b in itertools.pairwise(route):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        out.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
    return np.array(out)


def _needed_alt(p: FloatArray, buildings: Buildings, safety: float) -> float:
    """Lowest level for the straight way home from p: above every top within the safety distance."""
    line = shapely.LineString([(p[0], p[1]), (0.0, 0.0)]) if np.hypot(p[0], p[1]) > 1e-6 else shapely.Point(0, 0)
    near = shapely.distance(line, buildings.footprints) < safety
    return float(buildings.tops[near].max() + safety) if near.any() else 0.0

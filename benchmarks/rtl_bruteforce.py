"""The failsafe-RTL check as it was before the spatial index: every route point against every building.

Kept only as the benchmarks' side-by-side baseline (bench_city_scale.py); the product's check is
missionplan/safety/rtl.py.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import shapely

from geo.city import Buildings
from geo.clearance import TINY, Clearance, _flat_length, segment_prism_distance
from missionplan.planning.metrics import resampled  # the same route points the product checks

FloatArray = npt.NDArray[np.float64]


def point_clearance(points: npt.ArrayLike, buildings: Buildings) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """For each ENU point: distance to the nearest building solid, and that building's index."""
    pts = np.atleast_2d(np.asarray(points, float))
    dist = np.full(len(pts), np.inf)
    nearest = np.full(len(pts), -1, np.int64)
    for n, p in enumerate(pts):
        dxy = shapely.distance(shapely.Point(p[0], p[1]), buildings.footprints)
        dz = np.maximum.reduce([buildings.bottoms - p[2], p[2] - buildings.tops, np.zeros(len(buildings))])
        d = np.hypot(dxy, dz)
        if len(d):
            nearest[n] = int(np.argmin(d))
            dist[n] = float(d[nearest[n]])
    return dist, nearest


def path_clearance(path: npt.ArrayLike, buildings: Buildings) -> Clearance:
    """Smallest distance between the ENU polyline and any building solid."""
    pts = np.atleast_2d(np.asarray(path, float))
    if len(pts) == 1:
        dist, nearest = point_clearance(pts, buildings)
        return Clearance(float(dist[0]), int(nearest[0]), 0)
    best = Clearance(float("inf"), -1, -1)
    lines = shapely.linestrings(np.stack([pts[:-1, :2], pts[1:, :2]], axis=1))
    for s, line in enumerate(lines):
        if _flat_length(pts[s], pts[s + 1]) < TINY:
            line = shapely.Point(pts[s, 0], pts[s, 1])
        lower_bounds = shapely.distance(line, buildings.footprints)  # 2D distance never exceeds 3D
        for b in np.argsort(lower_bounds, kind="stable"):
            if lower_bounds[b] >= best.distance:
                break
            d = segment_prism_distance(
                pts[s], pts[s + 1], buildings.footprints[b], float(buildings.bottoms[b]), float(buildings.tops[b])
            )
            if d < best.distance:
                best = Clearance(d, int(b), s)
    return best


def rtl_path(point: FloatArray, return_alt: float) -> FloatArray:
    """The autopilot's RTL from ``point``: up to the return altitude, straight home, down."""
    h = max(float(point[2]), return_alt)
    return np.array([point, [point[0], point[1], h], [0.0, 0.0, h], [0.0, 0.0, 0.0]])


def check_failsafe_rtl_bruteforce(
    route: npt.ArrayLike, buildings: Buildings, return_alt: float, safety: float, spacing: float = 5.0
) -> tuple[bool, FloatArray, float, int, float]:
    """(safe, worst point, worst clearance, building index, needed altitude) of an RTL started from points
    every ``spacing`` metres along the route (ENU, home at the origin)."""
    points = resampled(np.asarray(route, float), spacing)
    worst = (math.inf, points[0], -1)
    needed = 0.0
    for p in points:
        c = path_clearance(rtl_path(p, return_alt), buildings)
        if c.distance < worst[0]:
            worst = (c.distance, p, c.building)
        needed = max(needed, _needed_alt(p, buildings, safety))
    distance, point, building = worst
    return distance >= safety, point, float(distance), building, needed


def _needed_alt(p: FloatArray, buildings: Buildings, safety: float) -> float:
    """Lowest level for the straight way home from p: above every top within the safety distance."""
    line = shapely.LineString([(p[0], p[1]), (0.0, 0.0)]) if np.hypot(p[0], p[1]) > 1e-6 else shapely.Point(0, 0)
    near = shapely.distance(line, buildings.footprints) < safety
    return float(buildings.tops[near].max() + safety) if near.any() else 0.0

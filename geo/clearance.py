"""Exact 3D distance from points and polylines to building solids (footprint x [bottom, top]).

Measured against the original polygons, not the voxels: this is the check that the
voxel map's conservative inflation really kept the safety distance.

For a segment and one prism, the segment is cut where it crosses the prism's bottom and
top heights. Within the band the nearest prism point is at the same height, so the
distance is the 2D distance of that piece to the footprint. Above the top (below the
bottom likewise) the nearest point is on the roof face: directly below, where the
piece passes over the footprint (the smallest height gap is at an end of an overlap,
height being linear along the piece), or on a roof edge (a 3D segment-segment distance).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from geo.geojson import Buildings

FloatArray = npt.NDArray[np.float64]
TINY = 1e-9  # metres: a horizontal extent below this is a vertical segment or a point


@dataclass(frozen=True)
class Clearance:
    distance: float  # metres; 0 when the path touches or enters a building
    building: int  # index into the Buildings (-1 when there are none)
    segment: int  # index of the path segment (or point) where it is smallest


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


def segment_prism_distance(
    a: FloatArray, b: FloatArray, footprint: shapely.Geometry, bottom: float, top: float
) -> float:
    pieces = _split_by_height(a, b, bottom, top)
    best = float("inf")
    for p, q, where in pieces:
        if where == "band":
            best = min(best, _planar_distance(p, q, footprint))
        else:
            best = min(best, _face_distance(p, q, footprint, top if where == "above" else bottom))
        if best == 0.0:
            break
    return best


def _split_by_height(
    a: FloatArray, b: FloatArray, bottom: float, top: float
) -> list[tuple[FloatArray, FloatArray, str]]:
    cuts = [0.0, 1.0]
    dz = b[2] - a[2]
    if abs(dz) > 1e-12:
        for level in (bottom, top):
            t = (level - a[2]) / dz
            if 0.0 < t < 1.0:
                cuts.append(t)
    cuts.sort()
    pieces = []
    for t0, t1 in itertools.pairwise(cuts):
        p, q = a + t0 * (b - a), a + t1 * (b - a)
        zmid = 0.5 * (p[2] + q[2])
        where = "above" if zmid > top else "below" if zmid < bottom else "band"
        pieces.append((p, q, where))
    return pieces


def _flat_length(p: FloatArray, q: FloatArray) -> float:
    return float(np.hypot(q[0] - p[0], q[1] - p[1]))


def _planar_distance(p: FloatArray, q: FloatArray, footprint: shapely.Geometry) -> float:
    if _flat_length(p, q) < TINY:
        return float(shapely.distance(shapely.Point(p[0], p[1]), footprint))
    return float(shapely.distance(shapely.LineString([p[:2], q[:2]]), footprint))


def _face_distance(p: FloatArray, q: FloatArray, footprint: shapely.Geometry, level: float) -> float:
    """Distance from segment p-q (entirely on one side of ``level``) to footprint x {level}."""
    best = float("inf")
    d = q[:2] - p[:2]
    length2 = float(d @ d)
    if length2 < TINY * TINY:
        if shapely.intersects_xy(footprint, p[0], p[1]):
            best = min(abs(p[2] - level), abs(q[2] - level))
    else:
        overlap = shapely.intersection(shapely.LineString([p[:2], q[:2]]), footprint)
        if not overlap.is_empty:
            xy = shapely.get_coordinates(overlap)
            t = np.clip(((xy - p[:2]) @ d) / length2, 0.0, 1.0)
            best = float(np.min(np.abs(p[2] + t * (q[2] - p[2]) - level)))
    edges = _roof_edges(footprint, level)
    if len(edges):
        best = min(best, float(np.min(segment_segment_distance(p, q, edges[:, 0], edges[:, 1]))))
    return best


def _roof_edges(footprint: shapely.Geometry, level: float) -> FloatArray:
    rings = shapely.get_rings(shapely.get_parts(footprint))
    edges = []
    for ring in rings:
        xy = shapely.get_coordinates(ring)
        if len(xy) >= 2:
            edges.append(np.stack([xy[:-1], xy[1:]], axis=1))
    if not edges:
        return np.empty((0, 2, 3))
    e2 = np.concatenate(edges)
    return np.concatenate([e2, np.full((len(e2), 2, 1), level)], axis=2)


def segment_segment_distance(p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray) -> FloatArray:
    """Distance from segment p0-p1 to each segment q0[i]-q1[i] in 3D (Ericson, RTCD 5.1.9), vectorised."""
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = float(d1 @ d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = r @ d1
    b = d2 @ d1
    eps = 1e-12
    n = len(q0)
    s = np.zeros(n)
    t = np.zeros(n)
    if a <= eps:
        t = np.where(e > eps, np.clip(f / np.where(e > eps, e, 1.0), 0.0, 1.0), 0.0)
    else:
        denom = a * e - b * b
        safe = np.where(denom > eps, denom, 1.0)
        s = np.where(denom > eps, np.clip((b * f - c * e) / safe, 0.0, 1.0), 0.0)
        t = np.where(e > eps, (b * s + f) / np.where(e > eps, e, 1.0), 0.0)
        low, high = t < 0.0, t > 1.0
        s = np.where(low, np.clip(-c / a, 0.0, 1.0), s)
        s = np.where(high, np.clip((b - c) / a, 0.0, 1.0), s)
        t = np.clip(t, 0.0, 1.0)
        degenerate = e <= eps
        s = np.where(degenerate, np.clip(-c / a, 0.0, 1.0), s)
        t = np.where(degenerate, 0.0, t)
    closest_p = p0 + s[:, None] * d1
    closest_q = q0 + t[:, None] * d2
    distances: FloatArray = np.linalg.norm(closest_p - closest_q, axis=1)
    return distances

"""Exact 3D distance from points and polylines to building solids (footprint x [bottom, top]).

Measured against the original polygons, not the voxels: this is the check that the
voxel map's conservative inflation really kept the safety distance.

For a segment and one prism, the segment is cut where it crosses the prism's bottom and
top heights. Within the band the nearest prism point is at the same height, so the
distance is the 2D distance of that piece to the footprint. Above the top (below the
bottom likewise) the nearest point is on the roof face: directly below, where the
piece passes over the footprint (the smallest height gap is at an end of an overlap,
height being linear along the piece), or on a roof edge (a 3D segment-segment distance).

At city scale the buildings to measure come from an STRtree of the footprints (built once per
``Buildings``, see ``building_index``) inside a search radius that grows until the best exact
distance lies within it. Neither the 2D distance nor the height gap exceeds the 3D distance,
so whatever lies outside the radius cannot be nearer: the cost follows the buildings near the
path, not the file, and the answers are those of a scan over every building.
"""

from __future__ import annotations

import itertools
import math
import weakref
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from geo.city import Buildings

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
TINY = 1e-9  # metres: a horizontal extent below this is a vertical segment or a point
SLACK = 1e-6  # metres: more than the kernel's rounding, so a bound never drops a building that could be nearest
FIRST_RADIUS_M = 1.0  # the first search radius; it grows by GROWTH until the best distance is inside
GROWTH = 4.0
PIECE_M = 40.0  # tree queries cut long segments: the envelope of a long diagonal covers a large part of a city


@dataclass(frozen=True)
class Clearance:
    distance: float  # metres; 0 when the path touches or enters a building
    building: int  # index into the Buildings (-1 when there are none)
    segment: int  # index of the path segment (or point) where it is smallest


class BuildingIndex:
    """An STRtree over the footprints, their bounds and their extent."""

    def __init__(self, footprints: npt.NDArray[np.object_]) -> None:
        self.footprints = footprints
        self.tree = shapely.STRtree(footprints)
        self.bounds: FloatArray = shapely.bounds(footprints).reshape(-1, 4)
        known = self.bounds[~np.isnan(self.bounds).any(axis=1)]  # empty geometries have NaN bounds
        self._lo = known[:, :2].min(axis=0) if len(known) else np.zeros(2)
        self._hi = known[:, 2:].max(axis=0) if len(known) else np.zeros(2)

    def reach(self, xy: FloatArray) -> float:
        """A radius that takes in every footprint from any of the points ``xy``."""
        lo = np.minimum(self._lo, np.min(xy, axis=0))
        hi = np.maximum(self._hi, np.max(xy, axis=0))
        return float(np.hypot(*(hi - lo))) + 1.0


_INDEXES: dict[int, BuildingIndex] = {}


def building_index(buildings: Buildings) -> BuildingIndex:
    """The index of these buildings, built on first use and kept while the object lives.

    It is rebuilt when ``footprints`` is a new array; footprints changed in place after the
    first query are not noticed.
    """
    key = id(buildings)
    index = _INDEXES.get(key)
    if index is not None and index.footprints is buildings.footprints:
        return index
    index = BuildingIndex(buildings.footprints)
    try:
        weakref.finalize(buildings, _INDEXES.pop, key, None)
    except TypeError:  # an object that takes no weak reference: no cache, an index per call
        return index
    _INDEXES[key] = index
    return index


def height_gap(z_low: FloatArray, z_high: FloatArray, bottoms: FloatArray, tops: FloatArray) -> FloatArray:
    """Vertical distance between the heights [z_low, z_high] and the solids' [bottom, top]."""
    gap: FloatArray = np.maximum(np.maximum(bottoms - z_high, z_low - tops), 0.0)
    return gap


def point_clearance(points: npt.ArrayLike, buildings: Buildings) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """For each ENU point: distance to the nearest building solid, and that building's index (lowest on a tie)."""
    pts = np.atleast_2d(np.asarray(points, float))
    dist = np.full(len(pts), np.inf)
    nearest = np.full(len(pts), -1, np.int64)
    if len(buildings) == 0 or len(pts) == 0:
        return dist, nearest
    index = building_index(buildings)
    xy = shapely.points(pts[:, :2])
    radius = np.full(len(pts), FIRST_RADIUS_M)
    todo = np.arange(len(pts))
    while len(todo):
        found = index.tree.query(xy[todo], predicate="dwithin", distance=radius[todo] + SLACK)
        p, b = todo[found[0]], found[1]
        d = _point_prism_distance(pts[p], xy[p], buildings, b)
        order = np.lexsort((b, d, p))  # per point, nearest first, then the lowest index
        first = order[np.r_[True, p[order][1:] != p[order][:-1]]] if len(order) else order
        dist[p[first]], nearest[p[first]] = d[first], b[first]
        # Settled once the best lies inside the radius: a nearer building is nearer in 2D too.
        todo = todo[dist[todo] > radius[todo]]
        radius[todo] = dist[todo]
        lost = todo[np.isinf(dist[todo])]
        if len(lost):  # nothing within the radius: the footprint nearest in 2D gives a radius that holds one
            p, b = index.tree.query_nearest(xy[lost])
            bound = np.full(len(pts), np.inf)
            np.minimum.at(bound, lost[p], _point_prism_distance(pts[lost[p]], xy[lost[p]], buildings, b))
            radius[lost] = bound[lost]
            todo = todo[np.isfinite(radius[todo])]  # no footprint at all (empty geometries): stays at infinity
    return dist, nearest


def _point_prism_distance(
    pts: FloatArray, xy: npt.NDArray[np.object_], buildings: Buildings, b: IntArray
) -> FloatArray:
    dz = np.maximum.reduce([buildings.bottoms[b] - pts[:, 2], pts[:, 2] - buildings.tops[b], np.zeros(len(b))])
    distance: FloatArray = np.hypot(shapely.distance(xy, buildings.footprints[b]), dz)
    return distance


def path_clearance(path: npt.ArrayLike, buildings: Buildings) -> Clearance:
    """Smallest distance between the ENU polyline and any building solid.

    On a tie the first segment wins, then the building nearer in 2D, then the lowest index.
    """
    pts = np.atleast_2d(np.asarray(path, float))
    if len(pts) == 1:
        dist, nearest = point_clearance(pts, buildings)
        return Clearance(float(dist[0]), int(nearest[0]), 0)
    if len(buildings) == 0:
        return Clearance(float("inf"), -1, -1)
    a, c = pts[:-1], pts[1:]
    geoms = _flat_geometries(a, c)
    z_low, z_high = np.minimum(a[:, 2], c[:, 2]), np.maximum(a[:, 2], c[:, 2])
    kernel: dict[tuple[int, int], float] = {}
    best, key = float("inf"), (-1, 0.0, -1)  # key: segment, 2D distance, building
    index = building_index(buildings)
    radius, reach = FIRST_RADIUS_M, index.reach(pts[:, :2])
    while True:
        s, b = segment_candidates(a, c, buildings, radius)
        bottoms, tops = buildings.bottoms[b], buildings.tops[b]
        planar = shapely.distance(geoms[s], buildings.footprints[b])
        low = np.hypot(planar, height_gap(z_low[s], z_high[s], bottoms, tops))
        floor, exact = kernel_floor(a[s], c[s], planar, bottoms, tops)
        for n in np.lexsort((b, planar, s, low)):
            if low[n] > best + SLACK:
                break
            here = (int(s[n]), float(planar[n]), int(b[n]))
            if floor[n] > best or (floor[n] == best and here >= key):
                continue  # it can neither come nearer nor win the tie
            if exact[n]:
                d = float(floor[n])
            else:
                if (here[0], here[2]) not in kernel:
                    kernel[here[0], here[2]] = building_distance(pts[here[0]], pts[here[0] + 1], buildings, here[2])
                d = kernel[here[0], here[2]]
            if d < best or (d == best and here < key):
                best, key = d, here
        if best + SLACK <= radius or radius >= reach:
            return Clearance(best, key[2], key[0])
        radius = min(radius * GROWTH, best + 2 * SLACK)
        if math.isinf(best):  # nothing within the radius: the footprint nearest in 2D gives one that holds it
            radius = _nearest_bound(a, c, buildings, index, radius)


def building_distance(a: FloatArray, c: FloatArray, buildings: Buildings, b: int) -> float:
    """The exact kernel for segment a-c and building b."""
    footprint, bottom, top = buildings.footprints[b], float(buildings.bottoms[b]), float(buildings.tops[b])
    return segment_prism_distance(a, c, footprint, bottom, top)


def _nearest_bound(a: FloatArray, c: FloatArray, buildings: Buildings, index: BuildingIndex, otherwise: float) -> float:
    """The exact distance from the segment to the footprint nearest it in 2D: the path comes no farther."""
    seg, pieces = _pieces(a, c)
    (piece, j), planar = index.tree.query_nearest(pieces, return_distance=True, all_matches=False)
    if not len(j):
        return otherwise
    n = int(np.argmin(planar))
    s = int(seg[piece[n]])
    return building_distance(a[s], c[s], buildings, int(j[n])) + 2 * SLACK


def kernel_floor(
    a: FloatArray, c: FloatArray, planar: FloatArray, bottoms: FloatArray, tops: FloatArray
) -> tuple[FloatArray, BoolArray]:
    """A lower bound of segment_prism_distance that holds to the last bit (0 where none is known),
    and where it is the kernel's very value.

    ``planar`` is the 2D distance of the segment as the kernel sees it from above. Where a level
    segment passes above a roof or below a lifted part, or a climb starts above a roof, every
    height the kernel compares is the segment's own, so it never returns less than the height
    gap. A level segment in the band is one piece for the kernel, whose end it recomputes; where
    that end comes out exact, the kernel returns ``planar`` itself. With these, ties at a bound
    (common where many roofs share a height) need no kernel call. The tests hold this to the kernel.
    """
    z = a[:, 2]
    level = z == c[:, 2]
    climb = (a[:, 0] == c[:, 0]) & (a[:, 1] == c[:, 1]) & (c[:, 2] >= z)
    floor = np.zeros(len(a))
    above = (level | climb) & (z > tops)
    floor[above] = (z - tops)[above]
    below = level & (z < bottoms)
    floor[below] = (bottoms - z)[below]
    end_exact = ((a[:, :2] + (c[:, :2] - a[:, :2])) == c[:, :2]).all(axis=1)
    band = level & ~above & ~below & end_exact
    floor[band] = planar[band]
    return floor, band


def segment_candidates(
    starts: npt.ArrayLike, ends: npt.ArrayLike, buildings: Buildings, radius: float | FloatArray
) -> tuple[IntArray, IntArray]:
    """(segment, building) pairs, sorted and unique, among them every pair within ``radius`` in 2D."""
    a = np.atleast_2d(np.asarray(starts, float))[:, :2]
    c = np.atleast_2d(np.asarray(ends, float))[:, :2]
    seg, pieces = _pieces(a, c)
    limit = np.broadcast_to(np.asarray(radius, float), (len(a),))[seg] + SLACK
    piece, building = building_index(buildings).tree.query(pieces, predicate="dwithin", distance=limit)
    pairs = np.unique(np.stack([seg[piece], building]), axis=1).astype(np.int64)
    return pairs[0], pairs[1]


def _pieces(a: FloatArray, c: FloatArray) -> tuple[IntArray, npt.NDArray[np.object_]]:
    """The segments a-c seen from above, cut into pieces of at most PIECE_M, and each piece's segment."""
    length = np.hypot(c[:, 0] - a[:, 0], c[:, 1] - a[:, 1])
    count = np.maximum(1, np.ceil(length / PIECE_M)).astype(np.int64)
    seg = np.repeat(np.arange(len(a)), count)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
    t0, t1 = (k / count[seg])[:, None], ((k + 1) / count[seg])[:, None]
    step = (c - a)[seg]
    return seg, _flat_geometries(a[seg] + t0 * step, a[seg] + t1 * step)


def _flat_geometries(a: FloatArray, c: FloatArray) -> npt.NDArray[np.object_]:
    """The segments a-c seen from above: a LineString, or a Point where the segment is vertical."""
    geoms: npt.NDArray[np.object_] = shapely.linestrings(np.stack([a[:, :2], c[:, :2]], axis=1))
    flat = np.hypot(c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]) < TINY
    geoms[flat] = shapely.points(a[flat, :2])
    return geoms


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

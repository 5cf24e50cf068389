"""What the autopilot's own RTL would hit: it climbs to its return altitude and flies straight home.

ArduPilot (RTL_ALT, default 15 m) and PX4 (RTL_RETURN_ALT, default 30 m) both climb to at least
that altitude where they are, fly straight to home at it, and descend (research on real SITLs:
ArduPilot at 15 m went through a 30 m building, PX4 at 30 m through a 42 m one). A failsafe
(link loss, low battery) can start it from any point of the mission, so every point is checked.
Which return altitude to check is ``return_altitude``'s decision, the same for every front end:
the one given (``--rtl-alt``), else the vehicle's own parameter, else the autopilot's default.

At city scale the route's thousands of ways home are checked together: the straight legs home
form a fan from the home point, and a building can only be near the legs whose direction
crosses its bounding box (grown by the search radius), so each block of route points meets the
buildings under its fan only. Points are scanned in order and the scan stops at the first block
that touches a building; the needed altitude looks at the tallest buildings first.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from geo.airspace.solids import UNLIMITED_M
from geo.city import Buildings
from geo.clearance import (
    FIRST_RADIUS_M,
    GROWTH,
    SLACK,
    TINY,
    BuildingIndex,
    building_distance,
    building_index,
    height_gap,
    kernel_floor,
    path_clearance,
    segment_candidates,
)
from missionplan.mission.autopilots import default_return_alt, return_alt_param
from missionplan.planning.metrics import resampled

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
BLOCK = 64  # route points checked together; the scan stops after the first block that touches a building
HOME_M = 1.0  # boxes this close to home meet every way home; farther ones only the legs crossing them
ANGLE_SLACK = 1e-9  # radians added to each side of a box's directions, for the rounding of atan2


@dataclass(frozen=True)
class ZoneCrossing:
    """A zone that a straight way home from the route comes closer to than the safety distance."""

    zone: str
    return_alt_m: float
    from_point: FloatArray  # the route point (ENU) whose way home comes nearest it
    clearance_m: float
    clear_above_m: float | None  # a return altitude that passes over it; None: none does (no ceiling,
    # or the way home starts under it)

    def describe(self) -> str:
        p = self.from_point
        over = (
            f"a return at {self.clear_above_m:.0f} m would pass over it"
            if self.clear_above_m is not None
            else "no return altitude passes over it: plan the way home (--end home)"
        )
        return (
            f"at {self.return_alt_m:g} m the way home from the route point at {p[0]:.0f} m E, {p[1]:.0f} m N, "
            f"{p[2]:.0f} m up crosses {self.zone} ({self.clearance_m:.1f} m); {over}"
        )

    def to_dict(self) -> dict[str, object]:
        return {
            "zone": self.zone,
            "return_alt_m": self.return_alt_m,
            "from_point_enu": [round(float(v), 2) for v in self.from_point],
            "clearance_m": round(self.clearance_m, 3),
            "clear_above_m": None if self.clear_above_m is None else round(self.clear_above_m, 1),
        }


@dataclass(frozen=True)
class RTLCheck:
    return_alt_m: float
    source: str  # where the return altitude came from
    safe: bool
    worst_point: FloatArray  # ENU point of the route from which RTL comes closest to a building
    worst_clearance_m: float
    building: str | None  # the building it would come closest to
    needed_alt_m: float  # the lowest return altitude clearing every building on every way home
    # the zones a way home crosses (comes closer than the safety distance to), each with its figures
    zones: tuple[ZoneCrossing, ...] = ()

    def to_dict(self) -> dict[str, object]:
        return {
            "return_alt_m": self.return_alt_m,
            "source": self.source,
            "safe": self.safe,
            "worst_point_enu": [round(float(v), 2) for v in self.worst_point],
            "worst_clearance_m": round(self.worst_clearance_m, 3),
            "building": self.building,
            "needed_return_alt_m": round(self.needed_alt_m, 1),
            "zones": [z.to_dict() for z in self.zones],
        }


@dataclass(frozen=True)
class ReturnAltitude:
    """The altitude a failsafe RTL climbs to, where that figure came from, and the vehicle's parameter."""

    metres: float
    source: str  # as reports print it: "--rtl-alt", "vehicle parameter RTL_ALT", "px4 default ..."
    param: tuple[str, float] | None  # (name, units per metre); None when the autopilot's is not known


def return_altitude(
    dialect: str | None, given: float | None = None, read_param: Callable[[str], float | None] | None = None
) -> ReturnAltitude:
    """Where the return altitude comes from: ``given`` (--rtl-alt) first, then the vehicle's own
    parameter (``read_param``, only when there is a vehicle), then the autopilot's default.

    ``dialect`` is ``ardupilot``, ``px4`` or None (a spec-following or unknown autopilot, for
    which no parameter is read and ArduPilot's lower default is assumed: the cautious one).
    """
    param = return_alt_param(dialect)
    if given is not None:
        return ReturnAltitude(float(given), "--rtl-alt", param)
    if dialect is not None and param is not None and read_param is not None:
        value = read_param(param[0])
        if value is None:
            return ReturnAltitude(
                default_return_alt(dialect), f"{dialect} default (the vehicle did not say {param[0]})", param
            )
        return ReturnAltitude(value / param[1], f"vehicle parameter {param[0]}", param)
    key = dialect if dialect is not None and param is not None else "ardupilot"  # the cautious, lower default
    shown = param or return_alt_param(key)
    assert shown is not None
    return ReturnAltitude(default_return_alt(key), f"{key} default {shown[0]}", param)


def rtl_path(point: FloatArray, return_alt: float) -> FloatArray:
    """The autopilot's RTL from ``point``: up to the return altitude, straight home, down."""
    h = max(float(point[2]), return_alt)
    return np.array([point, [point[0], point[1], h], [0.0, 0.0, h], [0.0, 0.0, 0.0]])


def check_failsafe_rtl(
    route: npt.ArrayLike, buildings: Buildings, return_alt: float, safety: float, source: str, spacing: float = 5.0
) -> RTLCheck:
    """RTL started from points every ``spacing`` metres along the route (ENU, home at the origin)."""
    points = resampled(route, spacing)
    worst = _first_closest(points, buildings, return_alt)
    c = path_clearance(rtl_path(points[worst], return_alt), buildings)
    return RTLCheck(
        return_alt_m=return_alt,
        source=source,
        safe=c.distance >= safety,
        worst_point=points[worst],
        worst_clearance_m=float(c.distance),
        building=buildings.describe(c.building) if c.building >= 0 else None,
        needed_alt_m=_needed_alt(points, buildings, safety),
    )


def zones_on_the_way_home(
    route: npt.ArrayLike, zones: Buildings, return_alt: float, safety: float, spacing: float = 5.0
) -> list[ZoneCrossing]:
    """Each zone solid that the autopilot's RTL, started every ``spacing`` metres along the route,
    comes closer to than ``safety``: the climb where it is, the level leg home, the descent at home.

    For a vertical or a level segment the distance to a prism is exactly the 2D distance combined
    with the height gap, so every way home is measured exactly, all at once for each zone.
    """
    points = resampled(route, spacing)
    if not len(zones) or not len(points):
        return []
    xy, z = points[:, :2], points[:, 2]
    h = np.maximum(z, return_alt)
    columns = shapely.points(xy)
    legs = shapely.linestrings(np.stack([xy, np.zeros_like(xy)], axis=1))
    flat = np.hypot(xy[:, 0], xy[:, 1]) < TINY
    legs[flat] = columns[flat]
    home = shapely.Point(0.0, 0.0)
    found = []
    for k in range(len(zones)):
        fp, bottom, top = zones.footprints[k], zones.bottoms[k : k + 1], zones.tops[k : k + 1]
        column = shapely.distance(columns, fp)
        climb = np.hypot(column, height_gap(z, h, bottom, top))
        level = np.hypot(shapely.distance(legs, fp), height_gap(h, h, bottom, top))
        descent = np.hypot(shapely.distance(home, fp), height_gap(np.zeros_like(h), h, bottom, top))
        d = np.minimum(np.minimum(climb, level), descent)
        worst = int(np.argmin(d))
        if d[worst] >= safety:
            continue
        # over it: above its top by the safety distance, if it has one and no way home starts under it
        under = bool((column < safety).any()) or shapely.distance(home, fp) < safety
        above = float(top[0]) + safety if top[0] < UNLIMITED_M and not under else None
        found.append(ZoneCrossing(zones.describe(k), return_alt, points[worst], float(d[worst]), above))
    return found


def buildings_in_the_way(path: npt.ArrayLike, buildings: Buildings, safety: float) -> list[str]:
    """Every building the path comes closer to than ``safety`` (exact 3D distance), in index order."""
    pts = np.asarray(path, float)
    if len(pts) < 2 or len(buildings) == 0:
        return []
    seg, near = segment_candidates(pts[:-1], pts[1:], buildings, safety)
    a, c, fp = pts[seg], pts[seg + 1], buildings.footprints[near]
    bottoms, tops = buildings.bottoms[near], buildings.tops[near]
    across = np.hypot(c[:, 0] - a[:, 0], c[:, 1] - a[:, 1])
    lines, starts = shapely.linestrings(np.stack([a[:, :2], c[:, :2]], axis=1)), shapely.points(a[:, :2])
    near_2d = shapely.distance(np.where(across > 1e-9, lines, starts), fp) < safety
    as_kernel = np.where(across < TINY, starts, lines)  # the 2D view the kernel takes
    floor, exact = kernel_floor(a, c, shapely.distance(as_kernel, fp), bottoms, tops)
    hit = near_2d & exact & (floor < safety)
    for n in np.flatnonzero(near_2d & ~exact & (floor < safety)):
        hit[n] = building_distance(a[n], c[n], buildings, int(near[n])) < safety
    return [f"{buildings.describe(b)}, {buildings.tops[b]:.0f} m tall" for b in np.unique(near[hit])]


def _first_closest(points: FloatArray, buildings: Buildings, return_alt: float) -> int:
    """Index of the first point whose RTL comes closest to a building (0 when there are none)."""
    if len(buildings) == 0:
        return 0
    index = building_index(buildings)
    reach = index.reach(np.vstack([points[:, :2], np.zeros((1, 2))]))
    best, first = math.inf, 0
    for start in range(0, len(points), BLOCK):
        d, i = _block_closest(points[start : start + BLOCK], return_alt, buildings, index, best, reach)
        if d < best:
            best, first = d, start + i
        if best == 0.0:
            break  # nothing later can come closer than touching
    return first


def _block_closest(
    points: FloatArray, return_alt: float, buildings: Buildings, index: BuildingIndex, bound: float, reach: float
) -> tuple[float, int]:
    """Smallest RTL clearance from these points and the first point with it; exact when below ``bound``."""
    paths = np.array([rtl_path(p, return_alt) for p in points])
    kernel: dict[tuple[int, float, int], float] = {}
    best, first = math.inf, -1
    radius = min(FIRST_RADIUS_M, bound + 2 * SLACK)  # grown as needed: the bound may be loose here
    while True:
        i, s, b, low, floor, exact = _rtl_candidates(paths, buildings, index, radius, bound)
        for n in np.lexsort((i, low)):
            limit = min(bound, best)
            if low[n] > limit + SLACK:
                break
            if floor[n] > limit or (floor[n] == limit and (limit == bound or i[n] >= first)):
                continue  # it can neither come nearer nor win the tie
            p, leg, j = paths[i[n]], int(s[n]), int(b[n])
            # The descent at home depends on the return height only: one kernel call serves every point.
            key = (leg, float(p[leg, 2]) if leg == 2 else float(i[n]), j)
            if exact[n]:
                kernel[key] = float(floor[n])
            elif key not in kernel:
                kernel[key] = building_distance(p[leg], p[leg + 1], buildings, j)
            d = kernel[key]
            if d < best or (d == best and i[n] < first):
                best, first = d, int(i[n])
        limit = min(bound, best)
        if limit + SLACK <= radius or radius >= reach:
            return best, first
        radius = min(radius * GROWTH, limit + 2 * SLACK)
        if math.isinf(best):  # nothing yet: the climb nearest to a footprint gives a radius that holds one
            radius = min(_climb_bound(paths, buildings, index, radius), limit + 2 * SLACK)


def _climb_bound(paths: FloatArray, buildings: Buildings, index: BuildingIndex, otherwise: float) -> float:
    """The exact distance from a climb to the footprint nearest it in 2D: the block's closest RTL is no farther."""
    (point, j), planar = index.tree.query_nearest(
        shapely.points(paths[:, 0, :2]), return_distance=True, all_matches=False
    )
    if not len(j):
        return otherwise
    n = int(np.argmin(planar))
    p = paths[point[n]]
    return building_distance(p[0], p[1], buildings, int(j[n])) + 2 * SLACK


def _rtl_candidates(
    paths: FloatArray, buildings: Buildings, index: BuildingIndex, radius: float, bound: float
) -> tuple[IntArray, IntArray, IntArray, FloatArray, FloatArray, BoolArray]:
    """(point, RTL segment, building, lower bound, kernel floor, floor exact) for the segments within ``radius``.

    Segment 0 climbs at the point, 1 flies home level, 2 descends at home. The lower bound, the
    2D distance with the height gap, is exact for these vertical and level segments.
    """
    n, fp, bottoms, tops = len(paths), buildings.footprints, buildings.bottoms, buildings.tops
    xy, z, high = paths[:, 0, :2], paths[:, 0, 2], paths[:, 1, 2]
    columns = shapely.points(xy)
    i0, b0 = index.tree.query(columns, predicate="dwithin", distance=radius + SLACK)
    planar0 = shapely.distance(columns[i0], fp[b0])
    low0 = np.hypot(planar0, height_gap(z[i0], high[i0], bottoms[b0], tops[b0]))
    i1, b1 = _home_leg_candidates(xy, high, buildings, index, radius + SLACK, bound)
    legs = shapely.linestrings(np.stack([xy, np.zeros((n, 2))], axis=1))
    flat = np.hypot(xy[:, 0], xy[:, 1]) < TINY  # as path_clearance sees a leg that short: its start
    legs[flat] = columns[flat]
    planar1 = shapely.distance(legs[i1], fp[b1])
    low1 = np.hypot(planar1, height_gap(high[i1], high[i1], bottoms[b1], tops[b1]))
    at_home = index.tree.query(shapely.Point(0.0, 0.0), predicate="dwithin", distance=radius + SLACK)
    i2, b2 = np.repeat(np.arange(n), len(at_home)), np.tile(at_home, n)
    planar2 = np.tile(shapely.distance(shapely.Point(0.0, 0.0), fp[at_home]), n)
    low2 = np.hypot(planar2, height_gap(np.zeros(len(i2)), high[i2], bottoms[b2], tops[b2]))
    i = np.concatenate([i0, i1, i2]).astype(np.int64)
    s = np.repeat(np.arange(3, dtype=np.int64), [len(i0), len(i1), len(i2)])
    b = np.concatenate([b0, b1, b2]).astype(np.int64)
    low, planar = np.concatenate([low0, low1, low2]), np.concatenate([planar0, planar1, planar2])
    keep = low <= radius + SLACK
    i, s, b, low, planar = i[keep], s[keep], b[keep], low[keep], planar[keep]
    floor, exact = kernel_floor(paths[i, s], paths[i, s + 1], planar, bottoms[b], tops[b])
    return i, s, b, low, floor, exact


def _home_leg_candidates(
    xy: FloatArray, high: FloatArray, buildings: Buildings, index: BuildingIndex, radius: float, bound: float
) -> tuple[IntArray, IntArray]:
    """(point, building) pairs for the level legs home, among them every pair within ``radius``.

    A building whose height gap alone reaches the bound cannot come nearer (the gap is an
    exact floor for a level leg), and the gap narrows how far its box reaches sideways.
    """
    lo = np.minimum(xy.min(axis=0), 0.0) - radius
    hi = np.maximum(xy.max(axis=0), 0.0) + radius
    near = index.tree.query(shapely.box(lo[0], lo[1], hi[0], hi[1]))  # bounding boxes only: cheap
    gap = height_gap(
        np.full(len(near), high.min()), np.full(len(near), high.max()), buildings.bottoms[near], buildings.tops[near]
    )
    keep = (gap <= radius) & ((gap < bound) | (gap == 0.0))
    near, gap = near[keep], gap[keep]
    sideways = np.sqrt(np.maximum(radius * radius - gap * gap, 0.0)) + SLACK
    line, k = _fan_pairs(xy, _grown(index.bounds[near], sideways))
    return line, near[k].astype(np.int64)


def _needed_alt(points: FloatArray, buildings: Buildings, safety: float) -> float:
    """Lowest level for every straight way home: above every top within the safety distance of one.

    The tallest buildings under the fan come first; the first batch with one near a way home
    holds the answer, since every later building is no taller.
    """
    if len(buildings) == 0 or safety <= 0.0:
        return 0.0
    index = building_index(buildings)
    xy = points[:, :2]
    ways = shapely.linestrings(np.stack([xy, np.zeros_like(xy)], axis=1))
    ways[np.hypot(xy[:, 0], xy[:, 1]) <= 1e-6] = shapely.Point(0.0, 0.0)
    grow = safety + SLACK
    lo, hi = np.minimum(xy.min(axis=0), 0.0) - grow, np.maximum(xy.max(axis=0), 0.0) + grow
    near = index.tree.query(shapely.box(lo[0], lo[1], hi[0], hi[1]))
    near = near[np.argsort(-buildings.tops[near], kind="stable")]
    start, size = 0, BLOCK
    while start < len(near):
        batch = near[start : start + size]
        line, k = _fan_pairs(xy, _grown(index.bounds[batch], grow))
        close = shapely.distance(ways[line], buildings.footprints[batch[k]]) < safety
        if close.any():
            return float(buildings.tops[batch[k[close]]].max() + safety)
        start, size = start + size, size * 2
    return 0.0


def _grown(bounds: FloatArray, by: float | FloatArray) -> FloatArray:
    """Bounding boxes (x0, y0, x1, y1) grown by ``by`` on every side (one value, or one per box)."""
    grown: FloatArray = bounds + np.multiply.outer(by, [-1.0, -1.0, 1.0, 1.0])
    return grown


def _fan_pairs(xy: FloatArray, boxes: FloatArray) -> tuple[IntArray, IntArray]:
    """(point, box) pairs where the segment from the point to the origin may enter the box.

    A box more than HOME_M from the origin is seen from it within an angle below 180 degrees,
    bounded by its corners: only the legs pointing inside that angle and long enough can enter.
    """
    rho = np.hypot(xy[:, 0], xy[:, 1])
    dx = np.maximum(np.maximum(boxes[:, 0], -boxes[:, 2]), 0.0)
    dy = np.maximum(np.maximum(boxes[:, 1], -boxes[:, 3]), 0.0)
    home = np.hypot(dx, dy)  # distance from the origin to the box
    close = np.flatnonzero(home <= HOME_M)
    lines = [np.tile(np.arange(len(xy)), len(close))]
    owners = [np.repeat(close, len(xy))]
    far = np.flatnonzero(home > HOME_M)
    if len(far):
        x0, y0, x1, y1 = boxes[far].T
        ref = np.arctan2((y0 + y1) / 2, (x0 + x1) / 2)
        corners = np.arctan2(np.stack([y0, y0, y1, y1], axis=1), np.stack([x0, x1, x1, x0], axis=1))
        rel = (corners - ref[:, None] + np.pi) % (2 * np.pi) - np.pi
        first = ref + rel.min(axis=1) - ANGLE_SLACK
        last = ref + rel.max(axis=1) + ANGLE_SLACK
        turn = 2 * np.pi * np.floor((first + np.pi) / (2 * np.pi))  # start each span in [-pi, pi)
        first, last = first - turn, last - turn
        order = np.argsort(np.arctan2(xy[:, 1], xy[:, 0]))
        theta = np.arctan2(xy[order, 1], xy[order, 0])
        for lo, hi in ((first, np.minimum(last, np.pi)), (np.full(len(far), -np.pi), last - 2 * np.pi)):
            start = np.searchsorted(theta, lo, side="left")  # the second span: the part past +pi, if any
            stop = np.searchsorted(theta, hi, side="right")
            box, pos = _expand(start, np.maximum(stop, start))
            line = order[pos]
            reaches = rho[line] >= home[far[box]] - SLACK
            lines.append(line[reaches])
            owners.append(far[box][reaches])
    return np.concatenate(lines).astype(np.int64), np.concatenate(owners).astype(np.int64)


def _expand(start: IntArray, stop: IntArray) -> tuple[IntArray, IntArray]:
    """For ranges [start[j], stop[j]): the range number and the position of every element."""
    count = stop - start
    owner = np.repeat(np.arange(len(start)), count)
    pos = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count) + np.repeat(start, count)
    return owner.astype(np.int64), pos.astype(np.int64)

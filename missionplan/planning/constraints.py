"""Turning a planner's path into flyable waypoints, and checking the mission's constraints.

Every change made here is checked on the voxel map before it is kept, so it can only
make the path shorter or smoother, never less safe. What cannot be met is reported as
a violation with its reason; nothing is bent to fit.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from geo.voxels import VoxelMap
from missionplan.planning.metrics import interior_angles_deg, path_length, resampled
from missionplan.planning.reroute import rerouted_copies

FloatArray = npt.NDArray[np.float64]
CHAMFER_FRACTIONS = (0.5, 0.35, 0.25, 0.15, 0.1, 0.05)
ALTITUDE_SHIFTS_CELLS = (1, 2, 4, -1, -2)  # tried by post_process(): a few cells up, and down
LIFT_STEP_M = 10.0  # and lifted to every level this far apart (at least two cells),
LIFT_SPACING_M = 25.0  # with points this far apart along the route for pruning to join,
LIFT_SLOPE = 0.1  # climbing from the start and descending to the goal at most this steeply;
LIFTS_WITHOUT_GAIN = 4  # the ladder stops after this many variants in a row that are no shorter


@dataclass(frozen=True)
class Limits:
    min_turn_angle_deg: float = 30.0
    max_range_m: float = 200.0
    min_alt_m: float = 2.0
    max_alt_m: float = 120.0
    clearance_m: float = 1.0  # the safety distance plus any tracking margin


class _Sight:
    """One map's single-segment checks, remembered for the length of one ``post_process``.

    The same segment is asked again and again there (each pass of ``pull_taut`` retries the legs
    of points that did not move, and every variant is polished the same way): the map does not
    change meanwhile, so each distinct segment is traversed once.
    """

    def __init__(self, space: VoxelMap) -> None:
        self.space = space
        self.known: dict[bytes, bool] = {}

    def free(self, a: FloatArray, b: FloatArray) -> bool:
        key = a.tobytes() + b.tobytes()
        found = self.known.get(key)
        if found is None:
            found = self.known[key] = self.space.segment_free(a, b)
        return found


_SIGHT: ContextVar[_Sight | None] = ContextVar("_SIGHT", default=None)


def _segment_free(space: VoxelMap, a: FloatArray, b: FloatArray) -> bool:
    """``space.segment_free(a, b)`` for two float64 points, remembered within ``post_process``."""
    sight = _SIGHT.get()
    if sight is None or sight.space is not space:
        return space.segment_free(a, b)
    return sight.free(a, b)


def prune(path: npt.ArrayLike, space: VoxelMap) -> FloatArray:
    """Line-of-sight pruning: from each kept waypoint jump to the farthest one still in view."""
    pts = np.asarray(path, float)
    pts = np.ascontiguousarray(pts[np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]])  # drop repeated points
    if len(pts) <= 2:
        return pts
    keep = [0]
    i = 0
    while i < len(pts) - 1:
        j = _farthest_visible(pts, i, space)
        keep.append(j)
        i = j
    return pts[keep]


def _farthest_visible(pts: FloatArray, i: int, space: VoxelMap) -> int:
    """The last point after ``i`` that ``i`` sees on the map, else the next one.

    Asked from the far end back (``VoxelMap.farthest_free``): the answer is the same as checking
    every point with ``segments_free``, but the long free sight lines behind that one are never
    traversed (a raw 1 m grid path has thousands of points).
    """
    found = space.farthest_free(pts, i)
    # the planner's own next step is free by contract, even if a rounding tie says otherwise
    return found if found > i else i + 1


def random_shortcuts(path: npt.ArrayLike, space: VoxelMap, rounds: int = 1000, seed: int = 0) -> FloatArray:
    """Random shortcuts between points anywhere on the path, kept where the map says they are free.

    Vertex pruning only joins waypoints; a corner cut between two points in the middle of legs
    is often shorter still. Seeded, so the same path always gives the same result.
    """
    pts = np.asarray(path, float).copy()
    rng = np.random.default_rng(seed)
    for _ in range(rounds):
        if len(pts) < 3:
            break
        legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        along = np.concatenate([[0.0], np.cumsum(legs)])
        t1, t2 = np.sort(rng.uniform(0.0, along[-1], 2))
        i, j = int(np.searchsorted(along, t1, side="right") - 1), int(np.searchsorted(along, t2, side="right") - 1)
        i, j = min(i, len(legs) - 1), min(j, len(legs) - 1)
        if j <= i:
            continue
        a = pts[i] + (pts[i + 1] - pts[i]) * ((t1 - along[i]) / max(legs[i], 1e-12))
        b = pts[j] + (pts[j + 1] - pts[j]) * ((t2 - along[j]) / max(legs[j], 1e-12))
        if np.linalg.norm(b - a) < t2 - t1 - 1e-6 and _segment_free(space, a, b):
            pts = np.vstack([pts[: i + 1], a, b, pts[j + 1 :]])
    return prune(pts, space)


def pull_taut(path: npt.ArrayLike, space: VoxelMap, passes: int = 40, tolerance_m: float = 1e-3) -> FloatArray:
    """Pull the pruned path taut, off the voxel centres: an any-angle shortening.

    Each interior waypoint slides toward the nearest point of the segment joining its
    neighbours, as far as both its legs stay free (bisection). Along that line the sum
    of the two legs only decreases (it is convex, with its minimum on that segment), so
    every pass shortens the path; waypoints whose neighbours come into view are dropped.
    """
    pts = np.asarray(path, float).copy()
    for _ in range(passes):
        before = path_length(pts)
        for i in range(1, len(pts) - 1):
            a, p, b = pts[i - 1], pts[i], pts[i + 1]
            ab = b - a
            t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
            target = a + t * ab
            lo, hi = 0.0, 1.0
            for _step in range(10):
                candidate = p + hi * (target - p)
                if _segment_free(space, a, candidate) and _segment_free(space, candidate, b):
                    lo = hi
                    break
                hi = (lo + hi) / 2
            if lo > 0.0:
                pts[i] = p + lo * (target - p)
        pts = prune(pts, space)
        if before - path_length(pts) < tolerance_m:
            break
    return pts


def relieve_sharp_turns(path: npt.ArrayLike, space: VoxelMap, min_turn_angle_deg: float) -> FloatArray:
    """Cut each corner sharper than the limit with a short free chamfer (two gentler turns).

    The chamfer joins two points on the corner's legs, so the new turns are both
    (180° + θ) / 2 ≥ 90°. It is kept only where the map says the chamfer is free.
    """
    pts = [np.asarray(p, float) for p in np.asarray(path, float)]
    i = 1
    while i < len(pts) - 1:
        angle = interior_angles_deg(np.array(pts[i - 1 : i + 2]))[0]
        if angle >= min_turn_angle_deg:
            i += 1
            continue
        u, v = pts[i - 1] - pts[i], pts[i + 1] - pts[i]
        reach = min(np.linalg.norm(u), np.linalg.norm(v))
        u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
        for fraction in CHAMFER_FRACTIONS:
            a, b = pts[i] + u * reach * fraction, pts[i] + v * reach * fraction
            if _segment_free(space, a, b):
                pts[i : i + 1] = [a, b]
                break
        i += 1  # past the chamfer (or the corner that could not be cut; the check reports it)
    return np.array(pts)


def at_other_altitudes(path: npt.ArrayLike, space: VoxelMap) -> list[FloatArray]:
    """The route with its interior waypoints moved in altitude, where every leg stays free.

    A 26-grid prices a climb far above its length (10 m up over 1 km costs 4 m on the grid and
    5 cm in the air), so a grid path weaves between buildings at low altitude where a gentle
    climb would fly straight over them; pruning only joins the points it has (issue: A* at city
    scale). So pruning is also given the same route shifted a few cells up or down, and lifted
    to each level of a ladder up to the ceiling (a waypoint already higher keeps its altitude),
    lowest first.
    """
    return [*shifted_copies(path, space), *lifted_copies(path, space)]


def shifted_copies(path: npt.ArrayLike, space: VoxelMap) -> Iterator[FloatArray]:
    """The interior waypoints moved a few cells up or down together, where every leg stays free."""
    pts = np.asarray(path, float)
    if len(pts) < 3:
        return
    _lo, hi = space.bounds
    floor, ceiling = space.min_alt + 0.5 * space.resolution, float(hi[2]) - 0.5 * space.resolution
    for cells in ALTITUDE_SHIFTS_CELLS:
        moved = pts.copy()
        moved[1:-1, 2] = np.clip(moved[1:-1, 2] + cells * space.resolution, floor, ceiling)
        if space.path_free(moved) and not np.array_equal(moved, pts):
            yield moved


def lifted_copies(path: npt.ArrayLike, space: VoxelMap) -> Iterator[FloatArray]:
    """The route through points every 25 m, lifted to each level of the ladder (lowest first)
    under a ramp out of the start and into the goal; points whose legs would not be free stay."""
    pts = np.asarray(path, float)
    if len(pts) < 3:
        return
    _lo, hi = space.bounds
    ceiling = float(hi[2]) - 0.5 * space.resolution
    step = max(LIFT_STEP_M, 2 * space.resolution)
    dense = resampled(pts, max(LIFT_SPACING_M, 4 * space.resolution))
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    # climb out of the start and down to the goal gently, so that pruning can join far points
    ramp = np.minimum(dense[0, 2] + LIFT_SLOPE * along, dense[-1, 2] + LIFT_SLOPE * (along[-1] - along))
    for level in np.arange(math.ceil(pts[1:-1, 2].min() / step) * step, ceiling, step):
        yield _lifted(dense, np.maximum(dense[:, 2], np.minimum(level, ramp)), space)


def _lifted(pts: FloatArray, target: FloatArray, space: VoxelMap) -> FloatArray:
    """Interior points raised to ``target``, except where a raised leg is not free: those points go
    back to their own altitude until every leg is (the path they came from is free)."""
    out = pts.copy()
    out[1:-1, 2] = target[1:-1]
    for _ in range(len(pts)):
        blocked = ~space.segments_free(out[:-1], out[1:])
        if not blocked.any():
            break
        ends = np.union1d(np.flatnonzero(blocked), np.flatnonzero(blocked) + 1)  # both ends of each blocked leg
        out[ends, 2] = pts[ends, 2]
    return out


def post_process(path: npt.ArrayLike, space: VoxelMap, min_turn_angle_deg: float) -> FloatArray:
    """The shared post-processing every planner's path goes through, in order: line-of-sight
    pruning, random shortcuts and pulling taut; the same for the route at other altitudes, keeping
    the shortest; then other ways round (``reroute``), kept only where the result is shorter; then
    chamfers for corners sharper than the limit."""
    token = _SIGHT.set(_Sight(space))
    try:
        return _post_process(path, space, min_turn_angle_deg)
    finally:
        _SIGHT.reset(token)


def _post_process(path: npt.ArrayLike, space: VoxelMap, min_turn_angle_deg: float) -> FloatArray:
    best = _shortest_at_any_altitude(path, space)
    rerouted = best
    for variant in rerouted_copies(best, space):  # other ways round, which the grid priced wrongly
        candidate = pull_taut(prune(variant, space), space)
        if path_length(candidate) < path_length(rerouted) - 1e-6:
            rerouted = candidate
    finished = relieve_sharp_turns(best, space, min_turn_angle_deg)
    if rerouted is best:
        return finished
    # polished as the first path was, and kept only if no longer, with no more sharp turns, than without it
    other = relieve_sharp_turns(pull_taut(random_shortcuts(rerouted, space), space), space, min_turn_angle_deg)
    sharp, length = _sharp_turns(other, min_turn_angle_deg), path_length(other)
    if sharp <= _sharp_turns(finished, min_turn_angle_deg) and length < path_length(finished) - 1e-6:
        return other
    return finished


def _sharp_turns(path: FloatArray, min_turn_angle_deg: float) -> int:
    return int((interior_angles_deg(path) < min_turn_angle_deg).sum())


def _shortest_at_any_altitude(path: npt.ArrayLike, space: VoxelMap) -> FloatArray:
    """Pruning, random shortcuts and pulling taut, and the same for the route at other altitudes: the shortest."""
    best = pull_taut(random_shortcuts(prune(path, space), space), space)
    moved = False
    for variant in shifted_copies(best, space):
        candidate = pull_taut(prune(variant, space), space)
        if path_length(candidate) < path_length(best) - 1e-6:
            best, moved = candidate, True
    worse = 0
    for variant in lifted_copies(best, space):
        candidate = pull_taut(prune(variant, space), space)
        if path_length(candidate) < path_length(best) - 1e-6:
            best, moved, worse = candidate, True, 0
        else:  # once the levels clear the roofs, every higher one is only a longer climb
            worse += 1
            if worse >= LIFTS_WITHOUT_GAIN:
                break
    if moved:  # polish the winner as the first path was
        best = pull_taut(random_shortcuts(best, space), space)
    return best


def violations(
    path: npt.ArrayLike, limits: Limits, min_clearance_m: float, stops: Sequence[int] = (), round_trip: bool = False
) -> list[str]:
    """Every constraint the waypoints break, each as a sentence with the figures.

    ``stops`` are waypoint indices where the vehicle holds (a round trip's goal): no turn there.
    ``round_trip``: the waypoints go to the goal and back, so the range sentence says so (the
    route a user sees drawn is the way there).
    """
    pts = np.asarray(path, float)
    found = []
    interior = interior_angles_deg(pts)
    interior[[i - 1 for i in stops if 0 < i < len(pts) - 1]] = 180.0
    sharp = np.flatnonzero(interior < limits.min_turn_angle_deg)
    if len(sharp):
        worst = sharp[np.argmin(interior[sharp])]
        found.append(
            f"sharp turn: {len(sharp)} waypoint(s) with an interior angle under {limits.min_turn_angle_deg:g}°, "
            f"smallest {interior[worst]:.1f}° at waypoint {worst + 1}"
        )
    length = path_length(pts)
    if length > limits.max_range_m:
        flight = "the flight, there and back," if round_trip else "the path"
        found.append(f"range: {flight} is {length:.1f} m, over the {limits.max_range_m:g} m flight range")
    low, high = pts[:, 2].min(), pts[:, 2].max()
    if low < limits.min_alt_m - 1e-9:
        found.append(f"altitude: a waypoint at {low:.1f} m is below the {limits.min_alt_m:g} m minimum")
    if high > limits.max_alt_m + 1e-9:
        found.append(f"altitude: a waypoint at {high:.1f} m is above the {limits.max_alt_m:g} m ceiling")
    if min_clearance_m < limits.clearance_m - 1e-9:
        found.append(
            f"clearance: the path passes {min_clearance_m:.2f} m from a building, "
            f"closer than the {limits.clearance_m:g} m it must keep"
        )
    return found

"""Legs shorter than the acceptance radius, merged away where the path does not need them.

A vehicle reaches a waypoint once it is within its acceptance radius R (PX4's NAV_ACC_RAD,
ArduCopter's WPNAV_RADIUS: 2 m by default on both). A leg shorter than R ends inside the radius
it starts from: ArduCopter slows nearly to a stop for it, and a person reading the mission sees
a duplicate waypoint. So each such leg's two waypoints are replaced by one (the leg's midpoint,
else either end, else the point where the legs on either side meet when that is near: a path
pulled taut round a corner of the map leaves such pairs, and only the corner point clears it),
keeping the start, the goal and the holds where they are, wherever the merged path still keeps
every constraint: both new legs free on the voxel map, the exact clearance from the buildings,
the turn limit at the new waypoint and its neighbours, the altitude limits, the range (and
whatever else the caller checks, e.g. the ground under a DEM). A short leg no merge can remove
stays, with the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from geo.city import Buildings
from geo.clearance import path_clearance
from geo.voxels import VoxelMap
from missionplan.planning.constraints import Limits
from missionplan.planning.metrics import interior_angles_deg, path_length

FloatArray = npt.NDArray[np.float64]
# what the new legs (the previous waypoint, the merged one, the next; two points at an end) break, or None
LegCheck = Callable[[FloatArray], "str | None"]


@dataclass(frozen=True)
class ShortLeg:
    """A leg kept shorter than the minimum: from waypoint ``leg`` to ``leg + 1``."""

    leg: int
    length_m: float
    reason: str

    def to_dict(self) -> dict[str, object]:
        return {
            "leg": self.leg,
            "from": self.leg,
            "to": self.leg + 1,
            "length_m": round(self.length_m, 3),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Merged:
    waypoints: FloatArray
    stops: list[int]  # the holds' indices in the merged path
    merged: int  # how many short legs were merged away
    kept: list[ShortLeg]  # the short legs left, each with why


def map_and_clearance(space: VoxelMap, buildings: Buildings, limits: Limits) -> LegCheck:
    """The checks every plan passes, for a merge's new legs: free on the map, the exact clearance
    from the buildings (``path_clearance``, as the pipeline verifies), the altitude limits."""

    def check(legs: FloatArray) -> str | None:
        if not space.path_free(legs):
            return "merging would cross an occupied cell of the map"
        near = path_clearance(legs, buildings)
        if near.distance < limits.clearance_m - 1e-9:
            return (
                f"merging would pass {near.distance:.2f} m from {buildings.describe(near.building)}, "
                f"closer than the {limits.clearance_m:g} m the path keeps"
            )
        low, high = float(legs[:, 2].min()), float(legs[:, 2].max())
        if low < limits.min_alt_m - 1e-9 or high > limits.max_alt_m + 1e-9:
            return (
                f"merging would fly at {low:.1f}-{high:.1f} m, outside the {limits.min_alt_m:g}-"
                f"{limits.max_alt_m:g} m altitude limits"
            )
        return None

    return check


def merge_short_legs(
    path: npt.ArrayLike, min_leg_m: float, checks: Sequence[LegCheck], limits: Limits, stops: Sequence[int] = ()
) -> Merged:
    """Replace each leg shorter than ``min_leg_m`` by one waypoint where every check and the turn
    limit allow it (see the module); the start, the goal and ``stops`` never move.

    The shortest leg is tried first; after each merge every short leg left is tried again (the
    merge changes its neighbours). A merge at the legs' meeting point lengthens the path a little:
    it is kept only within the range limit.
    """
    pts = np.asarray(path, float).copy()
    holds = sorted({int(s) for s in stops if 0 < s < len(pts) - 1})
    merged = 0
    while True:
        kept: dict[int, str] = {}
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        fixed = {0, len(pts) - 1, *holds}
        for i in (int(k) for k in np.argsort(lengths, kind="stable") if lengths[k] < min_leg_m):
            out = _merge(pts, i, fixed, checks, limits)
            if isinstance(out, str):
                kept[i] = out
                continue
            pts = out
            holds = [h - 1 if h > i else h for h in holds]
            merged += 1
            break
        else:  # no short leg left that a merge can remove
            short = [ShortLeg(i, float(lengths[i]), why) for i, why in sorted(kept.items())]
            return Merged(pts, holds, merged, short)


def _merge(pts: FloatArray, i: int, fixed: set[int], checks: Sequence[LegCheck], limits: Limits) -> FloatArray | str:
    """The path with leg i's two waypoints replaced by one, or why no candidate keeps the constraints."""
    a, b = pts[i], pts[i + 1]
    if i in fixed and i + 1 in fixed:
        return "both its ends stay where they are (the start, the goal or a hold)"
    if i in fixed:
        candidates = [("its first end", a)]
    elif i + 1 in fixed:
        candidates = [("its last end", b)]
    else:
        candidates = [("the midpoint", (a + b) / 2), ("its first end", a), ("its last end", b)]
        meet = _meeting_point(pts[i - 1], a, b, pts[i + 2], float(np.linalg.norm(b - a)))
        if meet is not None:
            candidates.append(("the legs' meeting point", meet))
    reasons: dict[str, list[str]] = {}  # why -> the candidates it stopped
    length = path_length(pts)
    holds = {h - 1 if h > i else h for h in fixed}  # indices in the merged path
    for name, point in candidates:
        out = np.vstack([pts[:i], point, pts[i + 2 :]])
        why = _problem(out, i, holds, checks, limits.min_turn_angle_deg)
        longer = path_length(out)
        if why is None and longer > limits.max_range_m + 1e-9 >= length:
            why = f"merging would make the path {longer:.1f} m, over the {limits.max_range_m:g} m flight range"
        if why is None:
            return out
        reasons.setdefault(why, []).append(name)
    return "; ".join(f"{_either(names)}: {why}" for why, names in reasons.items())


def _either(names: list[str]) -> str:
    """'the midpoint', 'the midpoint or its first end', 'the midpoint, its first end or its last end'"""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def _meeting_point(p: FloatArray, a: FloatArray, b: FloatArray, q: FloatArray, leg: float) -> FloatArray | None:
    """Where the line p→a, carried on past a, comes nearest the line q→b carried back past b (the
    middle of the two nearest points), if that is ahead of a, behind b and within the leg's length
    of both; else None."""
    u, v, w = a - p, b - q, p - q
    uu, uv, vv, uw, vw = u @ u, u @ v, v @ v, u @ w, v @ w
    det = float(uu * vv - uv * uv)
    if det <= 1e-12 * float(uu * vv):  # parallel legs never meet
        return None
    s, t = (uv * vw - vv * uw) / det, (uu * vw - uv * uw) / det
    point: FloatArray = (p + s * u + q + t * v) / 2
    if s <= 1.0 or t <= 1.0 or max(np.linalg.norm(point - a), np.linalg.norm(point - b)) > max(leg, 1e-9):
        return None
    return point


def _problem(
    out: FloatArray, k: int, holds: set[int], checks: Sequence[LegCheck], min_turn_angle_deg: float
) -> str | None:
    """What the merged path breaks around its new waypoint k, or None."""
    legs = out[max(k - 1, 0) : k + 2]
    for check in checks:
        if (why := check(legs)) is not None:
            return why
    lo, hi = max(k - 2, 0), min(k + 3, len(out))  # the turns at k - 1, k and k + 1
    window = out[lo:hi]
    angles = interior_angles_deg(window)
    for j, angle in enumerate(angles, start=lo + 1):
        if j not in holds and angle < min_turn_angle_deg - 1e-9:
            return f"merging would turn at an interior angle of {angle:.1f}°, under the {min_turn_angle_deg:g}° limit"
    return None

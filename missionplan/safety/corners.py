"""Where the vehicle cuts corners, and the waypoints it has to stop at to keep the safety distance.

Neither autopilot flies through a waypoint it passes on the way; each turns early, by rules
that grow with the acceptance radius R it flies:

- PX4 multicopter: the navigator switches to the next waypoint once within R, and while turning
  the vehicle steers at the L1 point on the new leg, ``max(R, 5 m)`` ahead (``PositionSmoothing::
  _getL1Point``), at a speed limited so the turn fits R (``computeMaxSpeedInWaypoint``). So it
  leaves the route R before the waypoint and is back on the new leg within R + max(R, 5 m).
- ArduCopter: the next leg's speed profile is added to the last one's only while the turn's mid
  point stays within WPNAV_RADIUS of the waypoint (``SCurve::advance_target_along_track``). The two
  profiles mirror each other, so the track runs along the chord between points at equal distance
  e before and after the waypoint, and the mid-point rule makes e <= R / cos(a/2) (a the interior
  angle): a cut of up to R.

Either way, around waypoint k the vehicle stays inside the convex hull of the route's stretch from
that far before the waypoint to that far after it (the chord it may fly is one of the hull's
edges). Speed does not widen the hull (both slow down to fit the turn); it adds the controller's
tracking error, which ``PlanParams.tracking_margin`` covers along the legs.

Where a hull comes nearer a building than the safety distance, the vehicle must not cut that
corner: it stops there. A hold makes both come to rest on the waypoint (PX4 waits out the hold
in ``MissionBlock::is_mission_item_reached``; ArduCopter's delayed waypoint is not a fast one, so
no next leg is blended in). A stop costs seconds, not metres, and keeps the passages that a wider
inflation of the whole map would close.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from geo import Buildings
from geo.clearance import building_index, height_gap
from geo.terrain.dem import terrain_clearance
from geo.terrain.ground import GroundGrid

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CornerCheck:
    """The corners of one route at the radius the vehicle flies."""

    radius_m: float
    radius_source: str
    clearance: FloatArray  # per waypoint: the distance of its corner hull to the buildings (inf: not cut)
    needed_m: float  # each hull must keep this much (the safety distance)
    stops: tuple[int, ...]  # waypoints where the vehicle must stop (indices into the route)

    def to_dict(self) -> dict[str, object]:
        cut = self.clearance[np.isfinite(self.clearance)]
        return {
            "radius_m": self.radius_m,
            "radius_source": self.radius_source,
            "needed_m": self.needed_m,
            "smallest_corner_clearance_m": float(cut.min()) if len(cut) else None,
            "stops": list(self.stops),
        }


PX4_L1_MIN_M = 5.0  # PositionSmoothing: the L1 point is max(R, 5 m) ahead while turning
AUTOPILOTS = ("px4", "ardupilot")


def corner_extent(autopilot: str | None, radius: float, interior_deg: float) -> tuple[float, float]:
    """How far before and after a waypoint the vehicle may leave the route (see the module's rules);
    with the autopilot unknown, the farther of the two on each side."""
    half = math.radians(min(max(interior_deg, 1.0), 179.0)) / 2.0
    ardupilot = radius / math.cos(half)
    px4 = (radius, radius + max(radius, PX4_L1_MIN_M))
    if autopilot == "ardupilot":
        return ardupilot, ardupilot
    if autopilot == "px4":
        return px4
    return max(ardupilot, px4[0]), max(ardupilot, px4[1])


def corner_pieces(
    path: npt.ArrayLike, radius: float, stops: Sequence[int] = (), autopilot: str | None = None
) -> list[tuple[int, FloatArray]]:
    """For each waypoint the vehicle may cut: (index, the stretch of the route it may cut across).

    The stretch runs from where the vehicle may leave the route before the waypoint to where it
    is back after it (``corner_extent``): for ArduCopter within the waypoint's two legs, for PX4
    on to the first waypoint more than 2R on (it skips those nearer); never past a waypoint where
    the vehicle stops (the ends, ``stops``).
    """
    pts = np.asarray(path, float)
    n = len(pts)
    if n < 3 or radius <= 0:
        return []
    legs = np.diff(pts, axis=0)
    length = np.linalg.norm(legs, axis=1)
    at = np.concatenate([[0.0], np.cumsum(length)])
    rest = sorted({0, n - 1, *(int(s) for s in stops if 0 <= s < n)})
    out = []
    for k in range(1, n - 1):
        if k in rest:
            continue
        cos = -float(np.dot(legs[k - 1], legs[k])) / max(float(length[k - 1] * length[k]), 1e-12)
        before, after = corner_extent(autopilot, radius, math.degrees(math.acos(min(1.0, max(-1.0, cos)))))
        lo, hi = at[k] - before, at[k] + after
        if autopilot == "ardupilot":  # a blend joins this waypoint's two legs only
            lo, hi = max(lo, at[k - 1]), min(hi, at[k + 1])
        else:  # PX4 is already inside the radius of waypoints within 2R: it heads for the first beyond
            hi = max(hi, at[next((j for j in range(k + 1, n) if np.linalg.norm(pts[j] - pts[k]) > 2 * radius), n - 1)])
        lo = max(lo, at[max(s for s in rest if s < k)])
        hi = min(hi, at[min(s for s in rest if s > k)])
        inside = pts[(at > lo) & (at < hi)]
        out.append((k, np.vstack([_along(pts, at, lo), inside, _along(pts, at, hi)])))
    return out


def corner_hulls(
    path: npt.ArrayLike, radius: float, stops: Sequence[int] = (), autopilot: str | None = None
) -> list[tuple[int, shapely.Geometry, float, float]]:
    """For each corner piece (``corner_pieces``): (index, horizontal hull, lowest z, highest z)."""
    return _hulls(corner_pieces(path, radius, stops, autopilot))


def _hulls(pieces: list[tuple[int, FloatArray]]) -> list[tuple[int, shapely.Geometry, float, float]]:
    return [
        (k, shapely.convex_hull(shapely.multipoints(p[:, :2])), float(p[:, 2].min()), float(p[:, 2].max()))
        for k, p in pieces
    ]


def _ground_clearance(pieces: list[tuple[int, FloatArray]], ground: GroundGrid, reach: float) -> dict[int, float]:
    """Each piece's distance to the ground, from the chords the vehicle may fly across it: from
    either end of the piece to each of its points, sampled every half metre (less a quarter)."""
    out = {}
    for k, piece in pieces:
        ends = np.vstack([np.repeat(piece[:1], len(piece), 0), np.repeat(piece[-1:], len(piece), 0)])
        other = np.vstack([piece, piece])
        n = max(2, int(np.ceil(float(np.linalg.norm(other - ends, axis=1).max()) / 0.5)) + 1)
        t = np.linspace(0.0, 1.0, n)[None, :, None]
        samples = (ends[:, None, :] + t * (other - ends)[:, None, :]).reshape(-1, 3)
        out[k] = float(terrain_clearance(samples, ground, reach).min()) - 0.25
    return out


def corner_clearance(
    path: npt.ArrayLike,
    radius: float,
    buildings: Buildings,
    reach: float,
    stops: Sequence[int] = (),
    autopilot: str | None = None,
    ground: GroundGrid | None = None,
) -> FloatArray:
    """Distance from each waypoint's corner hull (times its height range) to the buildings, and
    to the ``ground`` when there is a DEM.

    Exact for the hull as a horizontal polygon over [lowest, highest] z, which contains the
    flown turn; distances of ``reach`` or more are reported as ``inf``.
    """
    pts = np.asarray(path, float)
    out = np.full(len(pts), np.inf)
    pieces = corner_pieces(pts, radius, stops, autopilot)
    if ground is not None:
        for k, d in _ground_clearance(pieces, ground, reach).items():
            out[k] = d if d < reach - 0.25 else np.inf
    hulls = _hulls(pieces)
    if not hulls or len(buildings) == 0:
        return out
    index = building_index(buildings)
    geoms = np.array([h for _, h, _, _ in hulls], dtype=object)
    h, b = index.tree.query(geoms, predicate="dwithin", distance=reach)
    if len(h) == 0:
        return out
    zlo = np.array([z for _, _, z, _ in hulls])[h]
    zhi = np.array([z for _, _, _, z in hulls])[h]
    dz = height_gap(zlo, zhi, buildings.bottoms[b], buildings.tops[b])
    d = np.hypot(shapely.distance(geoms[h], buildings.footprints[b]), dz)
    k = np.array([i for i, _, _, _ in hulls])[h]
    np.minimum.at(out, k, np.where(d < reach, d, np.inf))
    return out


def corners_to_stop(
    path: npt.ArrayLike,
    radius: float,
    source: str,
    buildings: Buildings,
    needed: float,
    stops: Sequence[int] = (),
    autopilot: str | None = None,
    ground: GroundGrid | None = None,
) -> CornerCheck:
    """The waypoints the vehicle must stop at so that no corner it cuts comes within ``needed``.

    Stopping at a waypoint shortens its neighbours' hulls, so stops are added one corner at a
    time, worst first, until every hull left keeps the distance.
    """
    pts = np.asarray(path, float)
    chosen = sorted({int(s) for s in stops})
    added: list[int] = []
    reach = needed + 2.0 * radius + PX4_L1_MIN_M  # nearer hulls are reported; farther ones keep the distance anyway
    while True:
        clearance = corner_clearance(pts, radius, buildings, reach, chosen, autopilot, ground)
        worst = int(np.argmin(clearance)) if len(clearance) else 0
        if not len(clearance) or clearance[worst] >= needed:
            return CornerCheck(radius, source, clearance, needed, tuple(sorted(added)))
        chosen = sorted({*chosen, worst})
        added.append(worst)


def _along(pts: FloatArray, at: FloatArray, s: float) -> FloatArray:
    """The point of the polyline at arc length ``s``."""
    return np.array([np.interp(s, at, pts[:, i]) for i in range(3)])[None, :]

"""A corridor geofence around the planned route: one inclusion polygon the vehicle can hold.

``corridor_fence`` buffers the route's ground track (home, the climb there, every leg, the way
back of a round trip) by ``width_m`` to each side in the plan's ENU frame, keeps one simple
polygon (the legs are buffered one by one and unioned; holes, which neither autopilot can be
sent, are filled and said so), and simplifies it to fit the vehicle, never inward of the route
buffered by the safety distance plus the tracking margin. ``fence_items`` lays it out as
MAV_MISSION_TYPE_FENCE items, ``plan_geofence`` as QGroundControl's ``geoFence`` section.

What the vehicles take (written from their source, as stored):

- ArduPilot, ``libraries/AC_Fence/AC_PolyFence_loader.cpp``: a polygon is stored as 1 type byte,
  1 vertex-count byte and 8 bytes a vertex after a 4-byte header, with an end-of-storage byte
  after it (``fence_storage_space_required``, ``write_fence``, ``write_eos_to_storage``); the
  fence area (``libraries/StorageManager/StorageManager.cpp``, boards with 16 KB or more, SITL
  included) is 48 + 256 + 256 = 560 bytes on Copter and 160 + 256 + 256 = 672 on Plane and
  Rover: at most 69 and 83 vertices (37 and 51 on 8 KB boards). ``validate_fence`` wants at
  least 3 vertices, each carrying the polygon's vertex count in param1 (a uint8).
- PX4, ``src/modules/dataman/dataman.h`` (DM_KEY_FENCE_POINTS_MAX = 64) and
  ``src/modules/mavlink/mavlink_mission.h`` (MAX_COUNT: 64 on main, DM_KEY_FENCE_POINTS_MAX - 1 =
  63 on releases whose first fence slot holds the stats): 63 is taken. ``mavlink_mission.cpp``
  refuses a polygon of fewer than 3 vertices; ``navigator/geofence.cpp`` tests with PNPOLY,
  which "only supports non-complex polygons (not self intersecting)", and drops a polygon that
  does not contain home.
- Orientation: neither vehicle needs one (ArduPilot's ``Polygon_outside`` counts crossings and
  takes the winding from the area's sign; PX4's PNPOLY is winding-free). QGroundControl makes
  fence polygons clockwise (``QGCMapPolygon::verifyClockwiseWinding``), so they are stored so.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from missionplan.errors import BadInput
from missionplan.mission.autopilots import (
    ARDUCOPTER_MAX_VERTICES,
    ARDUPLANE_MAX_VERTICES,
    MAV_TYPE_QUADROTOR,
    PX4_MAX_VERTICES,
    vertex_limit,
)
from missionplan.mission.items import MAV_MISSION_TYPE_FENCE, Autopilot, Frame, MissionItem, to_e7

if TYPE_CHECKING:
    from geo.frame import LocalFrame
    from missionplan.planning.pipeline import PlanParams, PlanResult

MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
EXTRA_WIDTH_M = 5.0  # beyond safety + tracking margin: room to simplify and to stray a little
_E7 = 1e7
# the vertex limits (ARDUCOPTER_MAX_VERTICES, ...) and vertex_limit() are the autopilot table's
# (missionplan.mission.autopilots), shared with the vehicle layer; re-exported here for the fence's users


def default_width(params: PlanParams) -> float:
    """Metres to each side of the route: the clearance the plan keeps plus room to simplify."""
    return params.clearance_needed + EXTRA_WIDTH_M


@dataclass(frozen=True)
class Fence:
    """One inclusion polygon: (lat, lon) vertices in degrees (1e-7 exact), not closed, clockwise."""

    polygon_lla: list[tuple[float, float]]
    width_m: float  # nominal; simplifying may bring the edge up to simplified_by_m closer, never within
    # the plan's clearance (safety distance + tracking margin) of the route
    ceiling_m: float  # metres above home: the plan's altitude ceiling
    vertices_before: int  # of the buffered corridor, before simplification
    simplified_by_m: float  # Douglas-Peucker tolerance used (0: none needed)
    grown_m: float = 0.0  # the corridor was widened this much first to fit the limit
    vertex_limit: int = PX4_MAX_VERTICES
    direct_return: bool = False  # includes the straight way home (an autopilot RTL from the goal)
    notes: list[str] = field(default_factory=list)

    @property
    def vertices(self) -> int:
        return len(self.polygon_lla)

    def polygon_enu(self, frame: LocalFrame) -> Polygon:
        """The polygon as the vehicle holds it, in the plan's ENU frame."""
        lat = np.array([p[0] for p in self.polygon_lla])
        lon = np.array([p[1] for p in self.polygon_lla])
        e, n = frame.lonlat_to_en(lon, lat)
        return Polygon(np.column_stack([e, n]))

    def to_dict(self) -> dict[str, Any]:
        return {
            "polygon": [[lat, lon] for lat, lon in self.polygon_lla],
            "polygon_order": "[lat, lon] degrees, clockwise, not closed (as QGroundControl stores fences)",
            "width_m": round(self.width_m, 3),
            "ceiling_m": round(self.ceiling_m, 3),
            "ceiling_reference": "metres above home",
            "vertices": self.vertices,
            "vertex_limit": self.vertex_limit,
            "simplification": {
                "vertices_before": self.vertices_before,
                "vertices_after": self.vertices,
                "tolerance_m": round(self.simplified_by_m, 3),
                "grown_m": round(self.grown_m, 3),
            },
            "direct_return": self.direct_return,
            "notes": list(self.notes),
        }


def corridor_fence(
    result: PlanResult,
    width_m: float | None = None,
    max_vertices: int | None = None,
    *,
    autopilot: int | None = None,
    vehicle_type: int = MAV_TYPE_QUADROTOR,
    direct_return: bool = False,
) -> Fence:
    """The inclusion fence around the whole flown route, ``width_m`` to each side.

    ``max_vertices`` defaults to ``vertex_limit(autopilot, vehicle_type)``. ``direct_return``
    adds the straight line from the goal home, which an autopilot RTL at the end flies.
    Raises BadInput when the width leaves no room around the clearance the plan keeps.
    """
    params = result.params
    keep = params.clearance_needed
    width = default_width(params) if width_m is None else float(width_m)
    if not (math.isfinite(width) and width > keep):
        raise BadInput(
            f"the fence width ({width:g} m) must exceed the safety distance plus the tracking margin "
            f"({keep:g} m) the route keeps"
        )
    limit = vertex_limit(autopilot, vehicle_type) if max_vertices is None else int(max_vertices)
    if limit < 3:
        raise BadInput(f"a fence polygon needs at least 3 vertices, the limit is {limit}")
    legs = _legs(result.waypoints[:, :2], direct_return)
    outer, notes = _corridor(legs, width)
    before = _count(outer)
    polygon, tolerance, grown = _fit(outer, _track(legs), keep, limit, result.frame)
    if grown > 0:
        notes.append(
            f"widened by up to {grown:.1f} m to fit {limit} vertices without cutting into the route's "
            f"{keep:g} m clearance"
        )
    return Fence(
        polygon_lla=clockwise_lla(polygon, result.frame),
        width_m=width,
        ceiling_m=float(params.max_alt),
        vertices_before=before,
        simplified_by_m=tolerance,
        grown_m=grown,
        vertex_limit=limit,
        direct_return=direct_return,
        notes=notes,
    )


def fence_violations(fence: Fence, result: PlanResult) -> list[str]:
    """Every planned waypoint and leg outside the fence (shapely ``covers``, exact), and every
    waypoint at or above its ceiling, as sentences naming them; empty when all is inside."""
    polygon = fence.polygon_enu(result.frame)
    wps = result.waypoints
    back_from = result.stops[0] if result.stops else len(wps)
    found = []
    for i, p in enumerate(wps):
        name = "home (waypoint 0)" if i == 0 else f"waypoint {i}"
        where = Point(p[0], p[1])
        if not polygon.covers(where):
            found.append(f"{name} at e={p[0]:.1f} n={p[1]:.1f} m is {polygon.distance(where):.2f} m outside the fence")
        if p[2] >= fence.ceiling_m:
            found.append(f"{name} at {p[2]:.1f} m is at or above the {fence.ceiling_m:g} m fence ceiling")
    legs = [(i, wps[i, :2], wps[i + 1, :2]) for i in range(len(wps) - 1)]
    if fence.direct_return:
        legs.append((len(wps) - 1, wps[-1, :2], wps[0, :2]))
    for i, a, b in legs:
        track = LineString([a, b]) if np.any(a != b) else Point(a)
        if polygon.covers(track):
            continue
        outside = track.difference(polygon)
        to = "home (the straight return)" if i == len(wps) - 1 else f"waypoint {i + 1}"
        way = ", on the way back" if i >= back_from else ""
        found.append(f"leg {i + 1} (waypoint {i} to {to}{way}) leaves the fence over {outside.length:.2f} m")
    return found


def fence_items(fence: Fence, autopilot: int | None = None) -> list[MissionItem]:
    """MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION items, mission_type 1, param1 the vertex count.

    Frame: ArduPilot reads any global frame and returns MAV_FRAME_GLOBAL
    (``MissionItemProtocol_Fence::convert_MISSION_ITEM_INT_to_AC_PolyFenceItem`` /
    ``get_item_as_mission_item``), so it is sent GLOBAL; PX4 takes GLOBAL_INT with
    MISSION_ITEM_INT (``parse_mavlink_mission_item``, int mode) and returns it. Altitude 0 and
    autocontinue 0 (neither vehicle keeps them; both read back 0); item 0 is current, as
    MAVSDK's ``MissionImport::import_geofence`` marks it (MAVSDK's uploader wants one current).
    """
    frame = Frame.GLOBAL if autopilot == Autopilot.ARDUPILOTMEGA else Frame.GLOBAL_INT
    count = float(fence.vertices)
    common = {
        "frame": int(frame),
        "command": MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        "autocontinue": 0,
        "param1": count,
        "param2": 0.0,
        "param3": 0.0,
        "param4": 0.0,
        "z": 0.0,
        "mission_type": MAV_MISSION_TYPE_FENCE,
    }
    return [
        MissionItem(seq=i, current=int(i == 0), x=to_e7(lat), y=to_e7(lon), **common)  # type: ignore[arg-type]
        for i, (lat, lon) in enumerate(fence.polygon_lla)
    ]


def plan_geofence(fence: Fence) -> dict[str, Any]:
    """QGroundControl's ``.plan`` ``geoFence`` section (``GeoFenceController::save``, version 2;
    ``QGCFencePolygon::saveToJson``, version 1, ``inclusion`` and ``[[lat, lon], ...]``)."""
    polygon = [[lat, lon] for lat, lon in fence.polygon_lla]
    return {"version": 2, "polygons": [{"version": 1, "inclusion": True, "polygon": polygon}], "circles": []}


# ---- geometry ----------------------------------------------------------------------------------


def _legs(track: np.ndarray, direct_return: bool) -> list[np.ndarray]:
    """The ground track's legs; a climb or descent in place is a leg of one point."""
    pts = [np.asarray(p, float) for p in track]
    if direct_return:
        pts.append(pts[0])
    if len(pts) == 1:
        return [np.array([pts[0], pts[0]])]
    return [np.array([a, b]) for a, b in itertools.pairwise(pts)]


def _corridor(legs: Sequence[np.ndarray], width: float) -> tuple[Polygon, list[str]]:
    """Each leg buffered by ``width``, unioned, its holes filled: one simple polygon."""
    shapes = [Point(a).buffer(width) if np.allclose(a, b) else LineString([a, b]).buffer(width) for a, b in legs]
    union = shapely.union_all(shapes)
    if union.geom_type != "Polygon":  # the legs are joined end to end, so this cannot be
        raise ValueError(f"the corridor came out as a {union.geom_type}")
    notes = []
    if union.interiors:
        area = sum(Polygon(ring).area for ring in union.interiors)
        notes.append(
            f"the route encloses {len(union.interiors)} area(s) ({area:.0f} m^2) outside the corridor; "
            "the fence includes them (an autopilot takes no holes in an inclusion polygon)"
        )
    return Polygon(union.exterior), notes


def _count(polygon: Polygon) -> int:
    return len(polygon.exterior.coords) - 1


def tolerances() -> list[float]:
    """0, then 5 cm growing by half each step, up to past 10 km."""
    out, t = [0.0], 0.05
    while t < 20_000:
        out.append(t)
        t *= 1.5
    return out


def _track(legs: Sequence[np.ndarray]) -> Point | LineString:
    """The whole ground track as one line (a point when the route never leaves home's column)."""
    pts = np.vstack([legs[0][:1], *(leg[1:] for leg in legs)])
    return Point(pts[0]) if np.allclose(pts, pts[0]) else LineString(pts)


def _keeps(polygon: Polygon, track: Point | LineString, keep: float) -> bool:
    """The track is inside and at least ``keep`` from the edge: the polygon covers the track's
    ``keep`` buffer, exactly (a polygonal buffer would be inscribed in the true one)."""
    return bool(polygon.covers(track) and polygon.exterior.distance(track) >= keep)


def _fit(
    outer: Polygon, track: Point | LineString, keep: float, limit: int, frame: LocalFrame
) -> tuple[Polygon, float, float]:
    """The simplest polygon within ``limit`` vertices that still keeps ``keep`` around the track,
    as the vehicle will hold it (vertices rounded to 1e-7 degree): (polygon, tolerance, widened by)."""
    for t in tolerances():
        # simplify as is (may cut inward, so checked), else widen by t first so that it cannot
        tries = [(outer, 0.0)] if t == 0 else [(outer, 0.0), (outer.buffer(t), t)]
        for shape, grown in tries:
            candidate = shape if t == 0 else shapely.simplify(shape, t, preserve_topology=True)
            if candidate.geom_type != "Polygon" or _count(candidate) > limit:
                continue
            held = as_held(candidate, frame)
            if held.is_valid and _count(held) >= 3 and _keeps(held, track, keep):
                return held, t, grown
    raise ValueError(f"no polygon of {limit} vertices covers the route")  # a convex blob always fits


def as_held(polygon: Polygon, frame: LocalFrame) -> Polygon:
    """The polygon after its vertices go through lat/lon at 1e-7 degree."""
    ring = np.asarray(polygon.exterior.coords)[:-1]
    lon, lat = frame.en_to_lonlat(ring[:, 0], ring[:, 1])
    lon_q, lat_q = np.round(lon * _E7) / _E7, np.round(lat * _E7) / _E7
    e, n = frame.lonlat_to_en(lon_q, lat_q)
    return Polygon(np.column_stack([e, n]))


def clockwise_lla(polygon: Polygon, frame: LocalFrame) -> list[tuple[float, float]]:
    ring = np.asarray(polygon.exterior.coords)[:-1]
    lon, lat = frame.en_to_lonlat(ring[:, 0], ring[:, 1])
    pts = [(round(float(a) * _E7) / _E7, round(float(o) * _E7) / _E7) for a, o in zip(lat, lon, strict=True)]
    if _winding(pts) < 0:  # counter-clockwise: reverse, as QGroundControl does
        pts.reverse()
    return pts


def _winding(pts: Sequence[tuple[float, float]]) -> float:
    """QGroundControl's test: sum of (lon2 - lon1) * (lat2 + lat1); positive is clockwise."""
    return sum((b[1] - a[1]) * (b[0] + a[0]) for a, b in zip(pts, [*pts[1:], pts[0]], strict=True))


__all__ = [
    "ARDUCOPTER_MAX_VERTICES",
    "ARDUPLANE_MAX_VERTICES",
    "MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION",
    "MAV_MISSION_TYPE_FENCE",
    "PX4_MAX_VERTICES",
    "Fence",
    "corridor_fence",
    "default_width",
    "fence_items",
    "fence_violations",
    "plan_geofence",
    "vertex_limit",
]

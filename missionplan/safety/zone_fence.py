"""The zones the route keeps out of, as exclusion fences the vehicle holds (``--fence zones``).

Both autopilots take exclusion polygons (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, 5002) and
circles (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 5004) as MAV_MISSION_TYPE_FENCE items, and both
hold them in 2-D, at every altitude: ArduPilot's ``AC_PolyFence_loader::breached`` and PX4's
``Geofence::isInsidePolygonOrCircle`` test the position's latitude and longitude only. Their one
vertical limit is a ceiling above home for the whole fence (FENCE_ALT_MAX, GF_MAX_VER_DIST).
Neither can hold a zone's floor or its own ceiling. So:

- a zone the route goes round (its column is never entered) is uploaded, and the vehicle keeps
  out of its whole column, which contains the zone;
- a zone the route flies under or over (it enters the column, not the zone) is not uploaded: as
  a 2-D fence it would stop the flight there. The plan keeps out of it; the report says so.

Each fence contains its zone: a polygon is simplified only outward (grown, then Douglas-Peucker,
then checked to cover the zone as the vehicle will store it, at 1e-7 degree) and never to within
the plan's clearance of the route; a circle's radius is rounded up to whole metres. The storage is shared with a
corridor fence: every polygon costs its vertices plus one, a circle two, within the one-polygon
limit of ``mission.autopilots.vertex_limit`` (ArduPilot's bytes: 2 + 8 a vertex a polygon, 13 a
circle; PX4's items: one a vertex or circle). Zones nearest the route come first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from geo.airspace.solids import circle_around
from missionplan.mission.autopilots import MAV_TYPE_QUADROTOR, vertex_limit
from missionplan.mission.items import MAV_MISSION_TYPE_FENCE, Autopilot, Frame, MissionItem, to_e7
from missionplan.safety.fence import as_held, clockwise_lla, tolerances

if TYPE_CHECKING:
    from geo.airspace import Zone
    from geo.frame import LocalFrame
    from missionplan.planning.pipeline import PlanResult

MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
ZONE_VERTICES = 16  # the most vertices one zone's polygon takes, so that several zones fit
CORRIDOR_RESERVE = 24  # slots kept for a corridor fence uploaded beside the zones
_E7 = 1e7


@dataclass(frozen=True)
class Exclusion:
    """One zone as the vehicle will hold it: a polygon (lat, lon, clockwise) or a circle."""

    identifier: str
    zone: str  # as the report names it
    polygon_lla: list[tuple[float, float]] = field(default_factory=list)
    circle: tuple[float, float, float] | None = None  # lat, lon degrees (1e-7 exact), radius metres
    grown_m: float = 0.0  # how far out of the zone the simplified polygon may reach
    vertices_before: int = 0

    @property
    def cost(self) -> int:
        return 2 if self.circle is not None else len(self.polygon_lla) + 1

    def to_dict(self) -> dict[str, Any]:
        return {
            "identifier": self.identifier,
            "zone": self.zone,
            "kind": "circle" if self.circle is not None else "polygon",
            "polygon": [list(p) for p in self.polygon_lla],
            "circle": None
            if self.circle is None
            else {"lat": self.circle[0], "lon": self.circle[1], "radius_m": self.circle[2]},
            "grown_m": round(self.grown_m, 3),
            "vertices_before": self.vertices_before,
        }


@dataclass(frozen=True)
class ZoneFence:
    exclusions: list[Exclusion]
    skipped: list[str]  # each zone not uploaded, and why
    limit: int  # the storage's slots (vertex_limit)

    @property
    def cost(self) -> int:
        return sum(e.cost for e in self.exclusions)

    def to_dict(self) -> dict[str, Any]:
        return {
            "exclusions": [e.to_dict() for e in self.exclusions],
            "not_uploaded": list(self.skipped),
            "slots_used": self.cost,
            "slots": self.limit,
            "vertical": "2-D: the vehicle keeps out of each zone's whole column; its floor and ceiling are not held",
        }


def zone_fence(
    result: PlanResult,
    *,
    autopilot: int | None = None,
    vehicle_type: int = MAV_TYPE_QUADROTOR,
    with_corridor: bool = False,
) -> ZoneFence:
    """The exclusion fences of the zones ``result`` keeps out of near its route (``result.airspace``)."""
    limit = vertex_limit(autopilot, vehicle_type)
    use = result.airspace
    if use is None or not use.obstacles.zones:
        return ZoneFence([], [], limit)
    budget = limit - (min(CORRIDOR_RESERVE, limit // 2) if with_corridor else 0)
    keep = result.params.clearance_needed
    track = _ground_track(result.waypoints)
    order = sorted(use.obstacles.zones, key=lambda z: _outline(z, result.frame).distance(track))
    exclusions: list[Exclusion] = []
    skipped: list[str] = []
    used = 0
    for zone in order:
        outline = _outline(zone, result.frame)
        if outline.distance(track) < keep:
            skipped.append(
                f"{zone.describe()}: the route flies under or over it, and a fence is 2-D (it would stop the "
                "flight there); the plan keeps out of it"
            )
            continue
        fence = _exclusion(zone, outline, track, keep, min(ZONE_VERTICES, budget - used - 1), result.frame)
        if fence is None or used + fence.cost > budget:
            skipped.append(
                f"{zone.describe()}: the vehicle's fence storage is full ({budget} slots); the plan keeps it"
            )
            continue
        exclusions.append(fence)
        used += fence.cost
    return ZoneFence(exclusions, skipped, limit)


def corridor_vertices(fence: ZoneFence) -> int:
    """The vertices left for a corridor polygon beside these exclusions."""
    return fence.limit - fence.cost - (1 if fence.exclusions else 0)


def exclusion_items(fence: ZoneFence, autopilot: int | None = None, first_seq: int = 0) -> list[MissionItem]:
    """The exclusions as MAV_MISSION_TYPE_FENCE items from ``first_seq`` on, laid out as
    ``fence.fence_items`` lays the corridor out (frame, altitude 0, autocontinue 0); a polygon's
    vertices carry its vertex count in param1, a circle its radius."""
    frame = Frame.GLOBAL if autopilot == Autopilot.ARDUPILOTMEGA else Frame.GLOBAL_INT
    items: list[MissionItem] = []
    for e in fence.exclusions:
        if e.circle is not None:
            lat, lon, radius = e.circle
            points, command, param1 = [(lat, lon)], MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, radius
        else:
            points = e.polygon_lla
            command, param1 = MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, float(len(points))
        for lat, lon in points:
            seq = first_seq + len(items)
            items.append(
                MissionItem(
                    seq=seq,
                    frame=int(frame),
                    command=command,
                    current=int(seq == 0),
                    autocontinue=0,
                    param1=param1,
                    param2=0.0,
                    param3=0.0,
                    param4=0.0,
                    x=to_e7(lat),
                    y=to_e7(lon),
                    z=0.0,
                    mission_type=MAV_MISSION_TYPE_FENCE,
                )
            )
    return items


def plan_exclusions(fence: ZoneFence) -> dict[str, list[dict[str, Any]]]:
    """The exclusions as QGroundControl's ``geoFence`` polygons and circles (``inclusion`` false)."""
    polygons = [
        {"version": 1, "inclusion": False, "polygon": [[lat, lon] for lat, lon in e.polygon_lla]}
        for e in fence.exclusions
        if e.circle is None
    ]
    circles = [
        {"version": 1, "inclusion": False, "circle": {"center": [e.circle[0], e.circle[1]], "radius": e.circle[2]}}
        for e in fence.exclusions
        if e.circle is not None
    ]
    return {"polygons": polygons, "circles": circles}


def zone_fence_violations(fence: ZoneFence, result: PlanResult) -> list[str]:
    """Every leg of the route that enters an exclusion (exact, in the plan's frame)."""
    track = _ground_track(result.waypoints)
    found = []
    for e in fence.exclusions:
        shape = held_shape(e, result.frame)
        if shape.intersects(track):
            found.append(f"the route enters the exclusion fence of {e.zone}")
    return found


def held_shape(e: Exclusion, frame: LocalFrame) -> Polygon:
    """The exclusion in the plan's frame, as the vehicle holds it (a circle: a polygon around it)."""
    if e.circle is not None:
        lat, lon, radius = e.circle
        return circle_around(*frame.lonlat_to_en(lon, lat), radius)
    ring = np.array(e.polygon_lla)
    x, y = frame.lonlat_to_en(ring[:, 1], ring[:, 0])
    return Polygon(np.column_stack([x, y]))


# ---- geometry ----------------------------------------------------------------------------------


def _ground_track(waypoints: np.ndarray) -> Point | LineString:
    pts = waypoints[:, :2]
    return Point(pts[0]) if np.allclose(pts, pts[0]) else LineString(pts)


def _outline(zone: Zone, frame: LocalFrame) -> shapely.Geometry:
    """The zone's whole footprint in the plan's frame: the union of its volumes' outlines."""
    parts = []
    for v in zone.volumes:
        if v.circle is not None:
            lon, lat, radius = v.circle
            parts.append(circle_around(*frame.lonlat_to_en(lon, lat), radius))
        else:
            parts.append(shapely.transform(v.outline, frame.transform_coords))
    return shapely.union_all(parts)


def _exclusion(
    zone: Zone, outline: shapely.Geometry, track: Point | LineString, keep: float, most: int, frame: LocalFrame
) -> Exclusion | None:
    """One zone's fence: its circle when it is one circle, else a polygon of at most ``most`` vertices
    covering the zone and keeping ``keep`` from the track; None when none fits."""
    if len(zone.volumes) == 1 and zone.volumes[0].circle is not None:
        lon, lat, radius = zone.volumes[0].circle
        lat_q, lon_q = round(lat * _E7) / _E7, round(lon * _E7) / _E7
        moved = Point(*frame.lonlat_to_en(lon, lat)).distance(Point(*frame.lonlat_to_en(lon_q, lat_q)))
        # the centre moves by its rounding; the radius is rounded up to whole metres, which both
        # autopilots' stores keep exactly (a float32 either way)
        held = float(math.ceil(radius + moved + 1e-6))
        return Exclusion(zone.identifier, zone.describe(), circle=(lat_q, lon_q, held))
    if most < 3:
        return None
    hull = outline if outline.geom_type == "Polygon" else outline.convex_hull
    hull = Polygon(hull.exterior)  # a fence has no holes: filled, which only grows it
    before = len(hull.exterior.coords) - 1
    for grow in tolerances():
        shape = hull if grow == 0 else hull.buffer(grow, join_style="mitre", mitre_limit=2.0)
        candidate = shape if grow == 0 else shapely.simplify(shape, grow, preserve_topology=True)
        if candidate.geom_type != "Polygon" or len(candidate.exterior.coords) - 1 > most:
            if grow > 0 and candidate.geom_type == "Polygon":
                candidate = candidate.convex_hull  # fewer vertices, still outward
            if candidate.geom_type != "Polygon" or len(candidate.exterior.coords) - 1 > most:
                continue
        held = as_held(candidate, frame)
        if held.is_valid and held.covers(outline) and held.distance(track) >= keep:
            return Exclusion(
                zone.identifier,
                zone.describe(),
                polygon_lla=clockwise_lla(held, frame),
                grown_m=grow,
                vertices_before=before,
            )
        if held.distance(track) < keep:
            return None  # growing further only comes nearer the route
    return None

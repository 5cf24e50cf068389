"""The corridor fence and the operational volumes: geometry on real cities, the fence on the
emulator's two dialects and MAVSDK's server (upload, read back, refusals), the fence parameters,
and the volumes as GeoJSON. No test here is decided by wall-clock time."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon, shape

import missionplan
from missionplan.errors import BadInput
from missionplan.mission.files import plan_document
from missionplan.mission.items import Autopilot, Frame, MissionItem, build_mission, for_autopilot
from missionplan.planning.pipeline import PlanResult
from missionplan.safety.fence import (
    ARDUCOPTER_MAX_VERTICES,
    PX4_MAX_VERTICES,
    Fence,
    corridor_fence,
    fence_items,
    fence_violations,
    plan_geofence,
    vertex_limit,
)
from missionplan.safety.volumes import operational_volumes
from missionplan.vehicle.fence_upload import (
    FenceUploadFailed,
    breach_action_warning,
    compare_fence,
    fence_parameters,
    upload_fence,
)
from missionplan.vehicle.protocol import transfer
from missionplan.vehicle.protocol.common import TransferError, TransferSettings
from missionplan.vehicle.session import Session, open_session
from missionplan.vehicle.verified_upload import upload_mission
from missionplan.vehicle.verify import compare
from sitl import VehicleEmulator
from sitl import ardupilot as ap_dialect
from sitl import px4 as px4_dialect
from sitl.protocol import ardupilot_fence_item, px4_fence_point, px4_fence_read_back
from sitl.wire import Item
from tests.conftest import free_udp_port

BUSAN = [
    ((35.1364934, 129.101345, 10.0), (35.1376841, 129.1018536, 20.0)),
    ((35.1394218, 129.1019371, 10.0), (35.1387978, 129.1032724, 20.0)),
]
BOSTON = [
    ((42.361666, -71.0640138, 10.0), (42.3612796, -71.0656314, 20.0)),
    ((42.3551396, -71.0599947, 10.0), (42.3563636, -71.0595893, 20.0)),
]
DIALECT = {"ardupilot": Autopilot.ARDUPILOTMEGA, "px4": Autopilot.PX4}


@pytest.fixture(scope="module")
def example() -> PlanResult:
    return missionplan.plan(Path(__file__).resolve().parents[1] / "examples" / "city.geojson")


@pytest.fixture(scope="module")
def round_trip() -> PlanResult:
    return missionplan.plan(Path(__file__).resolve().parents[1] / "examples" / "city.geojson", return_home=True)


def track(result: PlanResult) -> LineString:
    return LineString(result.waypoints[:, :2])


def check_fence(fence: Fence, result: PlanResult, limit: int = PX4_MAX_VERTICES) -> Polygon:
    """What every fence must be; the polygon as the vehicle holds it, in ENU."""
    assert fence_violations(fence, result) == []
    lat = np.array([p[0] for p in fence.polygon_lla])
    lon = np.array([p[1] for p in fence.polygon_lla])
    e, n = result.frame.lonlat_to_en(lon, lat)
    polygon = Polygon(np.column_stack([e, n]))  # rebuilt here, not with the product's helper
    assert polygon.is_valid and polygon.exterior.is_simple and not polygon.interiors
    assert fence.polygon_lla[0] != fence.polygon_lla[-1], "stored open, as QGroundControl and the vehicles take it"
    assert 3 <= fence.vertices <= limit <= fence.vertex_limit
    assert all(abs(v * 1e7 - round(v * 1e7)) < 1e-6 for p in fence.polygon_lla for v in p), "1e-7 degree, as sent"
    # clockwise in lon/lat, QGroundControl's test (QGCMapPolygon::verifyClockwiseWinding)
    ring = Polygon(np.column_stack([lon, lat]))
    assert not shapely.is_ccw(ring.exterior)
    # never inward of the route: the track inside, at least safety + margin from the edge
    keep = result.params.clearance_needed
    route = track(result)
    assert polygon.covers(route) and polygon.exterior.distance(route) >= keep
    assert polygon.covers(route.buffer(keep))
    assert all(p[2] < fence.ceiling_m for p in result.waypoints) and fence.ceiling_m == result.params.max_alt
    assert fence.vertices_before >= fence.vertices and fence.simplified_by_m >= 0
    return polygon


# ---- the fence around real routes --------------------------------------------------------------


def test_example_city_fence(example: PlanResult) -> None:
    fence = corridor_fence(example)
    polygon = check_fence(fence, example)
    assert fence.width_m == example.params.clearance_needed + 5.0
    # the corridor is about the route's length times twice the width, not a blob
    assert polygon.area < 1.2 * (track(example).length * 2 * fence.width_m + math.pi * fence.width_m**2)
    assert polygon.area > 0.8 * track(example).length * 2 * fence.width_m
    out = fence.to_dict()
    assert json.loads(json.dumps(out))["vertices"] == fence.vertices
    assert out["polygon"][0] == list(fence.polygon_lla[0]) and out["ceiling_m"] == fence.ceiling_m
    assert out["simplification"]["vertices_before"] == fence.vertices_before


def test_round_trip_doubling_back_is_one_simple_polygon(round_trip: PlanResult) -> None:
    assert round_trip.stops, "a round trip holds at the goal and comes back"
    fence = corridor_fence(round_trip)
    check_fence(fence, round_trip)


@pytest.mark.parametrize(("start", "goal"), BUSAN)
def test_busan_fence(busan: Path, start: tuple, goal: tuple) -> None:
    result = missionplan.plan(busan, start, goal)
    assert result.ok
    check_fence(corridor_fence(result), result)
    check_fence(corridor_fence(result, autopilot=Autopilot.ARDUPILOTMEGA), result, ARDUCOPTER_MAX_VERTICES)


@pytest.mark.parametrize(("start", "goal"), BOSTON)
def test_boston_fence(boston: Path, start: tuple, goal: tuple) -> None:
    result = missionplan.plan(boston, start, goal, return_home=True, max_range=400)  # there and back
    assert result.ok
    check_fence(corridor_fence(result, width_m=12.0), result)


def zigzag(result: PlanResult, legs: int, step: float = 25.0) -> PlanResult:
    """The result with a long zig-zag route: more corners than any vehicle's vertex limit."""
    pts = [[i * step, (i % 2) * step, 20.0] for i in range(legs + 1)]
    return replace(result, waypoints=np.array(pts, float), stops=[])


def test_each_autopilots_vertex_limit_is_kept(example: PlanResult) -> None:
    long = zigzag(example, 60)
    loose = corridor_fence(long, max_vertices=10_000)
    assert loose.vertices > ARDUCOPTER_MAX_VERTICES, "the test needs a corridor over both limits"
    for autopilot, limit in ((Autopilot.ARDUPILOTMEGA, 69), (Autopilot.PX4, 63), (None, 63)):
        assert vertex_limit(autopilot) == limit
        fence = corridor_fence(long, autopilot=autopilot)
        check_fence(fence, long, limit)
        assert fence.simplified_by_m > 0


def test_a_tight_limit_widens_rather_than_cutting_into_the_route(example: PlanResult) -> None:
    fence = corridor_fence(example, max_vertices=6)
    check_fence(fence, example, 6)
    assert fence.vertices <= 6 and fence.grown_m > 0 and fence.simplified_by_m > 0
    assert any("widened" in note for note in fence.notes)


def test_a_loop_route_fills_its_hole_and_says_so(example: PlanResult) -> None:
    side = 80.0
    loop = replace(
        example,
        waypoints=np.array([[0, 0, 20], [side, 0, 20], [side, side, 20], [0, side, 20], [0, 3.0, 20]], float),
        stops=[],
    )
    fence = corridor_fence(loop)
    polygon = check_fence(fence, loop)
    assert polygon.covers(Point(side / 2, side / 2)), "the enclosed area is part of the fence"
    assert any("encloses 1 area" in note for note in fence.notes)


def test_vertices_are_stored_clockwise_whatever_the_input(example: PlanResult) -> None:
    from missionplan.safety.fence import clockwise_lla

    square = Polygon([(0, 0), (50, 0), (50, 50), (0, 50)])  # counter-clockwise
    for polygon in (square, Polygon(square.exterior.coords[::-1])):
        lla = clockwise_lla(polygon, example.frame)
        ring = Polygon([(lon, lat) for lat, lon in lla])
        assert not shapely.is_ccw(ring.exterior) and len(lla) == 4


def test_width_must_leave_room_around_the_clearance(example: PlanResult) -> None:
    with pytest.raises(BadInput, match="must exceed"):
        corridor_fence(example, width_m=example.params.clearance_needed)


def test_violations_name_the_leg_and_the_waypoint(round_trip: PlanResult) -> None:
    fence = corridor_fence(round_trip)
    moved = round_trip.waypoints.copy()
    k = len(moved) - 2  # on the way back
    moved[k, :2] += [60.0, -60.0]  # across the route, out of the corridor
    moved[1, 2] = fence.ceiling_m + 1.0
    found = fence_violations(fence, replace(round_trip, waypoints=moved))
    assert any(f.startswith(f"waypoint {k} at") and "outside the fence" in f for f in found)
    assert any(f.startswith(f"leg {k} (waypoint {k - 1} to waypoint {k}, on the way back)") for f in found)
    assert any(f.startswith(f"leg {k + 1} (waypoint {k} to waypoint {k + 1}, on the way back)") for f in found)
    assert any(f.startswith("waypoint 1 at") and "ceiling" in f for f in found)
    assert len(found) == 4


def test_the_straight_return_is_fenced_only_when_asked(example: PlanResult) -> None:
    plain = corridor_fence(example)
    direct = corridor_fence(example, direct_return=True)
    home_leg = LineString([example.waypoints[-1, :2], example.waypoints[0, :2]])
    assert not plain.polygon_enu(example.frame).covers(home_leg)
    assert direct.polygon_enu(example.frame).covers(home_leg)
    assert fence_violations(direct, example) == []
    assert any(
        "straight return" in v for v in fence_violations(replace(direct, polygon_lla=plain.polygon_lla), example)
    )


# ---- items, .plan ------------------------------------------------------------------------------


def test_fence_items(example: PlanResult) -> None:
    fence = corridor_fence(example)
    for autopilot, frame in ((Autopilot.ARDUPILOTMEGA, Frame.GLOBAL), (Autopilot.PX4, Frame.GLOBAL_INT)):
        items = fence_items(fence, autopilot)
        assert [it.seq for it in items] == list(range(fence.vertices))
        kinds = {(it.command, it.mission_type, it.frame, it.param1) for it in items}
        assert kinds == {(5001, 1, frame, fence.vertices)}
        assert [(it.x / 1e7, it.y / 1e7) for it in items] == fence.polygon_lla
        assert [it.current for it in items] == [1] + [0] * (fence.vertices - 1)


# ---- on the vehicle ----------------------------------------------------------------------------


class Emulated:
    def __init__(self, dialect: str, result: PlanResult, **kw: Any) -> None:
        port = free_udp_port()
        home = (result.frame.lat0, result.frame.lon0, 30.0)
        self.emulator = VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home, **kw)
        self.autopilot = DIALECT[dialect]
        self.url = f"udpin:127.0.0.1:{port}"


@pytest.fixture(params=["ardupilot", "px4"])
def vehicle(request: pytest.FixtureRequest, example: PlanResult) -> Iterator[Emulated]:
    v = Emulated(request.param, example)
    v.emulator.start()
    yield v
    v.emulator.stop()


@pytest.fixture
def session(vehicle: Emulated) -> Iterator[Session]:
    s = open_session(vehicle.url, connect_timeout=10)
    yield s
    s.close()


def test_mission_and_fence_upload_and_read_back(vehicle: Emulated, session: Session, example: PlanResult) -> None:
    mission = build_mission(example.waypoints_lla)
    assert upload_mission(session, mission, home_alt_amsl=30.0).verified
    fence = corridor_fence(example, autopilot=vehicle.autopilot)
    report = upload_fence(session, fence_items(fence, vehicle.autopilot))
    assert report.verified and report.accepted and report.items_sent == fence.vertices and not report.mismatches
    assert report.autopilot == ("ArduPilot" if vehicle.autopilot == Autopilot.ARDUPILOTMEGA else "PX4")
    stored = vehicle.emulator.missions.fence
    assert [(s.x, s.y) for s in stored] == [(it.x, it.y) for it in fence_items(fence)]
    assert {s.param1 for s in stored} == {float(fence.vertices)}
    # the fence went into its own store: the mission is untouched
    held, _ = session.download(TransferSettings())
    assert compare(for_autopilot(mission, vehicle.autopilot, 30.0), held, vehicle.autopilot) == []


def small_fence(n: int) -> Fence:
    lat0, lon0 = 47.3769, 8.5417
    angles = [-2 * math.pi * i / n for i in range(n)]
    pts = [(round(lat0 + 4e-4 * math.cos(a), 7), round(lon0 + 6e-4 * math.sin(a), 7)) for a in angles]
    return Fence(pts, 7.5, 120.0, n, 0.0)


def test_a_fence_over_the_storage_is_refused_whole(vehicle: Emulated, session: Session) -> None:
    with pytest.raises(FenceUploadFailed) as failed:
        upload_fence(session, fence_items(small_fence(80), vehicle.autopilot))
    assert "MAV_MISSION_NO_SPACE" in str(failed.value)
    assert any("stores at most" in w for w in failed.value.report.warnings)
    assert failed.value.report.vehicle_holds == "The vehicle now holds no fence."
    assert upload_fence(session, fence_items(small_fence(8), vehicle.autopilot)).verified
    with pytest.raises(FenceUploadFailed) as failed:
        upload_fence(session, fence_items(small_fence(80), vehicle.autopilot))
    assert failed.value.report.vehicle_holds == (
        "The vehicle kept its previous fence of 8 items (a fence is replaced only by a complete, valid upload)."
    )
    assert len(vehicle.emulator.missions.fence) == 8


def test_a_polygon_of_two_vertices_is_not_sent(vehicle: Emulated, session: Session) -> None:
    with pytest.raises(FenceUploadFailed, match="at least 3 vertices"):
        upload_fence(session, fence_items(small_fence(2), vehicle.autopilot))
    assert vehicle.emulator.received_items == []


def test_ardupilot_checks_the_fence_on_its_last_item(example: PlanResult) -> None:
    """validate_fence runs in complete(): every item is taken, then the whole fence refused."""
    v = Emulated("ardupilot", example)
    with v.emulator:
        s = open_session(v.url, connect_timeout=10)
        try:
            assert upload_fence(s, fence_items(small_fence(5), Autopilot.ARDUPILOTMEGA)).verified
            items = fence_items(small_fence(4), Autopilot.ARDUPILOTMEGA)
            items[2] = replace(items[2], param1=5.0)  # one vertex says the polygon has 5
            with pytest.raises(TransferError, match="MAV_MISSION_ERROR"):
                transfer.upload(s.link, items, TransferSettings())  # type: ignore[attr-defined]
        finally:
            s.close()
    assert "Unexpected vertex count want=4 got=5" in v.emulator.statustexts
    assert "Fence validation failed" in v.emulator.statustexts
    assert len(v.emulator.missions.fence) == 5, "the old fence stays"


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_the_mavsdk_back_end_uploads_the_fence(dialect: str, example: PlanResult) -> None:
    v = Emulated(dialect, example)
    fence = corridor_fence(example)
    with v.emulator:
        s = open_session(v.url, "mavsdk", connect_timeout=10)
        try:
            report = upload_fence(s, fence_items(fence, v.autopilot))
            # the .plan geoFence through MAVSDK's own importer (MissionImport::import_geofence)
            doc = plan_document(build_mission(example.waypoints_lla), v.autopilot)
            doc["geoFence"] = plan_geofence(fence)
            imported = s._mission.import_qgroundcontrol_mission_from_string(json.dumps(doc))  # type: ignore[attr-defined]
        finally:
            s.close()
    assert report.verified and report.backend == "mavsdk"
    assert len(v.emulator.missions.fence) == fence.vertices
    got = [(g.command, g.param1, g.x, g.y, g.mission_type) for g in imported.geofence_items]
    assert got == [(it.command, it.param1, it.x, it.y, it.mission_type) for it in fence_items(fence)]


def test_mavsdks_mission_server_takes_the_fence(mavsdk_vehicle: Any, example: PlanResult) -> None:
    """MAVSDK's MissionRawServer transfers fences; note it hands them to its incoming-mission
    callback like a mission (so a vehicle built on it must look at the items' mission_type)."""
    fence = corridor_fence(example)
    s = open_session(mavsdk_vehicle.url, connect_timeout=10)
    try:
        report = upload_fence(s, fence_items(fence, s.vehicle.autopilot))
    finally:
        s.close()
    assert report.verified
    result, plan = mavsdk_vehicle.received[-1]
    assert int(result) == 1
    held = [MissionItem(**{f: getattr(g, f) for f in MissionItem.__dataclass_fields__}) for g in plan.mission_items]
    assert compare_fence(fence_items(fence), held, Autopilot.GENERIC) == []


def test_fence_parameters_set_and_read_back(vehicle: Emulated, session: Session, example: PlanResult) -> None:
    ardupilot = vehicle.autopilot == Autopilot.ARDUPILOTMEGA
    table = ap_dialect.FENCE_PARAMETERS if ardupilot else px4_dialect.FENCE_PARAMETERS
    for name, value in table.items():  # sitl.params has no fence parameters yet
        vehicle.emulator.params.setdefault(name, value)
    fence = corridor_fence(example)
    action = "FENCE_ACTION" if vehicle.autopilot == Autopilot.ARDUPILOTMEGA else "GF_ACTION"
    before = {action: session.read_param(action)}
    wanted = fence_parameters(vehicle.autopilot, fence.ceiling_m)
    assert wanted[-1][0] in ("FENCE_ENABLE", "GF_ACTION")
    for name, value in wanted:
        assert session.set_param(name, value) == value
    held = {name: session.read_param(name) for name, _ in wanted}
    assert held == dict(wanted)
    assert breach_action_warning(vehicle.autopilot, {k: v for k, v in held.items() if v is not None}) is None
    if vehicle.autopilot == Autopilot.ARDUPILOTMEGA:
        assert held["FENCE_TYPE"] == 5 and held["FENCE_ALT_MAX"] == fence.ceiling_m
        warning = breach_action_warning(vehicle.autopilot, before)  # type: ignore[arg-type]
        assert warning is not None and "FENCE_ACTION 1 (RTL or land)" in warning and "straight home" in warning
    else:
        assert held["GF_MAX_VER_DIST"] == fence.ceiling_m
        assert breach_action_warning(vehicle.autopilot, {"GF_ACTION": 3.0}) is not None


def test_breach_actions() -> None:
    ap, px4 = Autopilot.ARDUPILOTMEGA, Autopilot.PX4
    assert breach_action_warning(ap, {"FENCE_ACTION": 4.0}) is None
    assert "SmartRTL or RTL" in (breach_action_warning(ap, {"FENCE_ACTION": 3.0}) or "")
    assert "only reports" in (breach_action_warning(ap, {"FENCE_ACTION": 0.0}) or "")
    assert "RTL" in (breach_action_warning(ap, {"FENCE_ACTION": 1.0}, vehicle_type=1) or "")  # ArduPlane
    assert breach_action_warning(px4, {"GF_ACTION": 2.0}) is None and breach_action_warning(px4, {}) is None
    assert "falls" in (breach_action_warning(px4, {"GF_ACTION": 4.0}) or "")
    assert fence_parameters(ap, small_fence(4).ceiling_m, vehicle_type=1)[-1] == ("FENCE_ENABLE", 1.0)
    assert "FENCE_ACTION" not in dict(fence_parameters(ap, small_fence(4).ceiling_m, vehicle_type=1)), (
        "Plane has no brake"
    )


# ---- what the vehicles keep --------------------------------------------------------------------


def test_compare_fence_knows_each_autopilots_storage() -> None:
    sent = fence_items(small_fence(4), Autopilot.PX4)
    ap_held = [replace(it, frame=0, autocontinue=0, current=0) for it in fence_items(small_fence(4), Autopilot.PX4)]
    assert compare_fence(sent, ap_held, Autopilot.ARDUPILOTMEGA) == []
    assert compare_fence(sent, [replace(h, z=12.0) for h in ap_held], Autopilot.ARDUPILOTMEGA) == []
    assert compare_fence(sent, [replace(h, frame=0) for h in sent], Autopilot.PX4) == []
    moved = [replace(sent[0], x=sent[0].x + 1), *sent[1:]]
    assert compare_fence(sent, moved, Autopilot.PX4) == [f"fence item 0: x sent {sent[0].x}, held {sent[0].x + 1}"]
    assert compare_fence(sent, [replace(h, z=3.0) for h in sent], Autopilot.PX4)[0].endswith("altitude sent 0, held 3")
    assert compare_fence(sent, [replace(h, param1=3.0) for h in sent], Autopilot.PX4)
    assert compare_fence(sent, [replace(h, autocontinue=1) for h in sent], Autopilot.GENERIC)
    assert compare_fence(sent, sent[:3], Autopilot.PX4) == ["the vehicle holds 3 fence items, 4 were sent"]


def test_emulated_storage_of_a_fence_vertex() -> None:
    sent = Item(0, int(Frame.GLOBAL_RELATIVE_ALT_INT), 5001, 1, 1, 4.7, 9.0, 9.0, 9.0, 473769000, 85417000, 30.0, 1)
    ap = ardupilot_fence_item(sent)
    assert ap == Item(0, 0, 5001, 0, 0, 4.0, 0.0, 0.0, 0.0, 473769000, 85417000, 0.0, 1), "uint8 vertex count, zeros"
    assert ardupilot_fence_item(replace(sent, param1=300.0)) == 6  # MAV_MISSION_INVALID_PARAM1
    assert ardupilot_fence_item(replace(sent, frame=1)) == 2  # LOCAL_NED: MAV_MISSION_UNSUPPORTED_FRAME
    point = px4_fence_point(sent)
    assert isinstance(point, Item) and point.param1 == 5.0, "(uint16_t)(param1 + 0.5f)"
    back = px4_fence_read_back(point, 0, False, int_mode=True)
    assert (back.frame, back.z, back.param2, back.autocontinue) == (int(Frame.GLOBAL_INT), 30.0, 0.0, 0)
    assert px4_fence_point(replace(sent, param1=2.2)) == 1  # too few vertices: MAV_MISSION_ERROR


# ---- operational volumes -----------------------------------------------------------------------


@pytest.mark.parametrize("start", [None, datetime(2025, 5, 1, 9, 30, tzinfo=UTC)])
def test_volumes_are_valid_geojson_covering_each_leg(round_trip: PlanResult, start: datetime | None) -> None:
    holds = {round_trip.stops[0]: 4.0}
    doc = json.loads(json.dumps(operational_volumes(round_trip, 5.0, start_time=start, holds=holds)))
    assert doc["type"] == "FeatureCollection"
    features = doc["features"]
    wps = round_trip.waypoints
    assert len(features) == len(wps) + 1, "the climb, every leg, the descent"
    ends = []
    for f in features:
        p = f["properties"]
        ring = f["geometry"]["coordinates"][0]
        assert f["geometry"]["type"] == "Polygon" and ring[0] == ring[-1]
        lon, lat = np.array(ring).T
        assert np.all(np.abs(lon - round_trip.frame.lon0) < 0.01) and np.all(np.abs(lat - round_trip.frame.lat0) < 0.01)
        geom = shape(f["geometry"])
        assert geom.is_valid and shapely.is_ccw(geom.exterior), "RFC 7946: exterior counter-clockwise"
        a, b = wps[p["from_waypoint"]], wps[p["to_waypoint"]]
        e, n = round_trip.frame.lonlat_to_en(lon, lat)
        footprint = Polygon(np.column_stack([e, n]))
        leg = Point(a[:2]) if p["kind"] != "cruise" else LineString([a[:2], b[:2]])
        width = round_trip.params.clearance_needed + 5.0  # the default, the fence's
        assert footprint.covers(leg) and footprint.exterior.distance(leg) > 0.99 * width
        low = 0.0 if p["kind"] != "cruise" else min(a[2], b[2])
        assert p["min_alt_m"] <= low and max(a[2], b[2]) <= p["max_alt_m"]
        t0, t1 = (
            (p["time_start"], p["time_end"])
            if start is None
            else ((datetime.fromisoformat(p[k]) - start).total_seconds() for k in ("time_start", "time_end"))
        )
        assert t1 > t0 and p["duration_s"] == pytest.approx(t1 - t0, abs=2e-3)
        ends.append((t0, t1))
    assert ends[0][0] == 0 and all(b[0] == pytest.approx(a[1], abs=2e-3) for a, b in itertools.pairwise(ends))
    arriving = next(f["properties"] for f in features if f["properties"]["to_waypoint"] == round_trip.stops[0])
    leg = np.linalg.norm(wps[arriving["to_waypoint"]] - wps[arriving["from_waypoint"]])
    assert arriving["duration_s"] == pytest.approx(leg / 5.0 + 4.0, abs=2e-3), "the hold is in the leg arriving"


def test_volumes_need_a_speed(example: PlanResult) -> None:
    with pytest.raises(BadInput, match="speed"):
        operational_volumes(example, 0.0)

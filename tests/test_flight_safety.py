"""Issue: flight-safe missions. The emulator flies like a multicopter: it cuts corners, and its RTL
climbs to the return-altitude parameter and flies straight home, whatever is in the way."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

import missionplan
from geo import LocalFrame, load_city
from missionplan.mission.items import build_mission
from missionplan.safety.rtl import check_failsafe_rtl
from missionplan.vehicle.link import mavlink
from missionplan.vehicle.verified_upload import open_session, upload_mission
from sitl import VehicleEmulator
from tests.conftest import free_udp_port
from tests.helpers import city_file, cli, fly_and_record, track_clearance

LON, LAT = 8.54, 47.37
FRAME = LocalFrame(LAT, LON)
HOME = (LAT, LON, 400.0)


def box(x0: float, y0: float, x1: float, y1: float) -> dict:
    lon, lat = FRAME.en_to_lonlat([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0])
    return {"type": "Polygon", "coordinates": [[[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]]}


def point(x: float, y: float) -> list[float]:
    lon, lat = FRAME.en_to_lonlat(x, y)
    return [float(lon), float(lat)]


def city(buildings: list[tuple[tuple[float, float, float, float], float]], goal: tuple[float, float]) -> dict:
    features = [{"type": "Feature", "geometry": box(*b), "properties": {"height": h}} for b, h in buildings]
    for role, xy in (("start", (0.0, 0.0)), ("goal", goal)):
        geometry = {"type": "Point", "coordinates": point(*xy)}
        features.append({"type": "Feature", "geometry": geometry, "properties": {"role": role, "alt": 10}})
    return {"type": "FeatureCollection", "bbox": [*point(-80, -40), *point(90, 100)], "features": features}


# a block the way home crosses (30 m: above ArduPilot's 15 m RTL_ALT), and a corner to round
CORNER = city([((-50.0, 5.0, 40.0, 60.0), 150.0)], goal=(44.0, 45.0))
BLOCK = city([((15.0, 10.0, 35.0, 40.0), 30.0)], goal=(50.0, 50.0))


@pytest.fixture(scope="module")
def block_out() -> missionplan.PlanResult:
    """BLOCK planned once for the module: out to the goal, with the default options."""
    return missionplan.plan(BLOCK)


@pytest.fixture(scope="module")
def block_round_trip() -> missionplan.PlanResult:
    return missionplan.plan(BLOCK, return_home=True)


@pytest.fixture(scope="module")
def corner_plans() -> tuple[missionplan.PlanResult, missionplan.PlanResult]:
    """CORNER without the tracking margin, and with the default one (both dialects fly the same plans)."""
    return missionplan.plan(CORNER, tracking_margin=0.0, resolution=0.5), missionplan.plan(CORNER, resolution=0.5)


def flown_clearance(
    mission_city: dict, result: missionplan.PlanResult, dialect: str, rtl_now: bool = False, end: str = "land"
) -> float:
    """How near the buildings the emulator flew the mission: its own track, every integration step
    (FlightModel.step_s) as segments, so a fast clock (speedup) loses nothing of it."""
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, speedup=500.0) as emulator:
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        try:
            holds = {i: 2.0 for i in result.stops}
            assert upload_mission(
                session, build_mission(result.waypoints_lla, end=end, holds=holds), home_alt_amsl=HOME[2]
            ).verified
            fly_and_record(session, timeout=60, settle=0.0)
        finally:
            session.close()
        assert emulator.flight.finished
        enu = np.array([(e, n, u) for _, e, n, u in emulator.track])
    buildings = load_city(mission_city).buildings.projected(FRAME)
    return track_clearance(enu, buildings.footprints, buildings.bottoms, buildings.tops, above=0.3)


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_the_tracking_margin_keeps_the_flown_track_at_the_safety_distance(
    corner_plans: tuple[missionplan.PlanResult, missionplan.PlanResult], dialect: str
) -> None:
    tight, margin = corner_plans  # default margin 1.5 m
    assert tight.ok and margin.ok
    assert margin.params.tracking_margin == 1.5 and margin.metrics.min_clearance_m >= 2.5
    if dialect == "px4":  # ArduCopter does not blend over the short chamfer leg here (test_corner_stops has it)
        assert flown_clearance(CORNER, tight, dialect) < 1.0, "without the margin the cut corner loses the distance"
    assert flown_clearance(CORNER, margin, dialect) >= 1.0, "with it the flown track keeps it"


def test_blind_rtl_hits_the_block_and_the_planned_return_does_not(
    block_out: missionplan.PlanResult, block_round_trip: missionplan.PlanResult
) -> None:
    out = block_out
    assert out.ok
    assert flown_clearance(BLOCK, out, "ardupilot", end="rtl-direct") == 0.0, "RTL at 15 m flies through the 30 m block"
    back = block_round_trip
    assert back.ok and len(back.stops) == 1
    assert np.allclose(back.waypoints[-1], back.start), "the route ends at home"
    assert flown_clearance(BLOCK, back, "ardupilot") >= 1.0


def test_round_trip_counts_the_whole_range_and_stops_at_the_goal(
    block_out: missionplan.PlanResult, block_round_trip: missionplan.PlanResult
) -> None:
    one_way, both = block_out, block_round_trip
    assert both.metrics.path_length_m > 1.8 * one_way.metrics.path_length_m
    goal_index = both.stops[0]
    assert np.allclose(both.waypoints[goal_index], both.goal)
    assert both.metrics.min_interior_angle_deg >= 30, "the reversal at the goal is a stop, not a sharp turn"
    short = missionplan.plan(BLOCK, return_home=True, max_range=both.metrics.path_length_m - 5)
    assert any("flight range" in v for v in short.violations)


def test_failsafe_rtl_report_names_the_building_and_the_safe_altitude(block_out: missionplan.PlanResult) -> None:
    result = block_out
    buildings = load_city(BLOCK).buildings.projected(result.frame)
    low = check_failsafe_rtl(result.waypoints, buildings, 15.0, 1.0, "test")
    assert not low.safe and low.building == "building #0" and low.worst_clearance_m == 0.0
    assert low.needed_alt_m == pytest.approx(31.0)
    assert check_failsafe_rtl(result.waypoints, buildings, low.needed_alt_m + 0.5, 1.0, "test").safe


def test_cli_reads_and_raises_the_vehicle_return_altitude(tmp_path: Path) -> None:
    path = city_file(tmp_path, BLOCK)
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "ardupilot", HOME) as emulator:
        url = f"udpin:127.0.0.1:{port}"
        proc = cli("--geojson", path, "--upload", url, "--json", "-")
        assert proc.returncode == 0, proc.stderr
        doc = json.loads(proc.stdout)
        assert doc["failsafe_rtl"]["source"] == "vehicle parameter RTL_ALT"
        assert doc["failsafe_rtl"]["return_alt_m"] == 15.0 and doc["failsafe_rtl"]["safe"] is False
        assert emulator.params["RTL_ALT"] == 1500.0, "never raised silently"
        raised = cli("--geojson", path, "--upload", url, "--set-rtl-alt")
        assert raised.returncode == 0, raised.stderr
        assert "set RTL_ALT to 3100 (read back)" in raised.stdout
        assert emulator.params["RTL_ALT"] == 3100.0


def test_rtl_direct_warns_with_the_buildings_it_would_cross(tmp_path: Path) -> None:
    proc = cli(
        "--geojson",
        city_file(tmp_path, BLOCK),
        "--end",
        "rtl-direct",
        "--autopilot",
        "ardupilot",
        "--plan-out",
        str(tmp_path / "m.plan"),
    )
    assert proc.returncode == 0, proc.stderr
    assert "blind RTL" in proc.stderr and "through building #0, 30 m tall" in proc.stderr
    items = json.loads((tmp_path / "m.plan").read_text())["mission"]["items"]
    assert items[-1]["command"] == 20 and items[-1]["frame"] == 2


def test_home_end_plans_the_way_back_and_lands_at_home(tmp_path: Path) -> None:
    proc = cli(
        "--geojson", city_file(tmp_path, BLOCK), "--end", "home", "--json", "-", "--plan-out", str(tmp_path / "m.plan")
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["waypoints"][-1]["e"] == 0 and doc["waypoints"][-1]["n"] == 0 and doc["stops"]
    items = json.loads((tmp_path / "m.plan").read_text())["mission"]["items"]
    assert items[-1]["command"] == 21 and items[-1]["params"][4:6] == pytest.approx([LAT, LON], abs=1e-7)
    assert any(it["command"] == 16 and it["params"][0] == 2.0 for it in items), "it holds at the goal"
    assert not any(it["command"] == 20 for it in items), "no blind RTL item"


def test_the_study_keeps_the_papers_one_metre() -> None:
    from missionplan.study.compare import Case, run_case
    from missionplan.study.scenarios import scenario_city

    row = run_case(Case("b", "astar", 0))
    paper = missionplan.plan(scenario_city("b", 0), tracking_margin=0.0)
    margin = missionplan.plan(scenario_city("b", 0))
    assert np.allclose(row["waypoints"], paper.waypoints.round(3))
    assert not np.array_equal(paper.waypoints, margin.waypoints)


def test_emulator_rtl_command_climbs_to_its_parameter() -> None:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "px4", HOME, speedup=25.0) as emulator:
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        try:
            route = FRAME.to_lla(np.array([[0, 0, 10.0], [60.0, 0, 10.0], [60.0, 60.0, 10.0]]))
            upload_mission(session, build_mission(route, end="land"))
            link = session.link
            link.mav.command_long_send(1, 1, mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
            time.sleep(1.0)
            link.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + 30
            while not emulator.flight.finished and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            session.close()
    heights = [u for _, _, _, u in emulator.track]
    assert max(heights) == pytest.approx(30.0, abs=0.1), "PX4's RTL_RETURN_ALT default"
    assert emulator.flight.finished and abs(emulator.flight.e) < 0.1 and emulator.flight.u == 0.0

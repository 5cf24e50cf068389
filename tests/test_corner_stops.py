"""Issue 13, item 5: whatever acceptance radius and speed the vehicle flies, the flown track keeps
the safety distance. The workflow finds the corners the vehicle would cut too close at its radius
and has it stop there; the emulator (its own corner model, from each autopilot's source) flies
the uploaded mission and the track is measured against the buildings with shapely."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import shapely

import missionplan
from geo import LocalFrame, load_city
from missionplan.mission.items import build_mission
from missionplan.safety.corners import corner_hulls, corners_to_stop
from missionplan.vehicle.verified_upload import open_session, upload_mission
from missionplan.workflow.sequence import MissionOptions, run_mission
from sitl import VehicleEmulator
from tests.conftest import free_udp_port
from tests.helpers import fly_and_record, track_clearance

LON, LAT = 8.54, 47.37
FRAME = LocalFrame(LAT, LON)
HOME = (LAT, LON, 400.0)
SAFETY = 1.0


def _box(x0: float, y0: float, x1: float, y1: float) -> dict:
    lon, lat = FRAME.en_to_lonlat([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0])
    return {"type": "Polygon", "coordinates": [[[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]]}


def _city(boxes: list[tuple[float, float, float, float]], goal: tuple[float, float]) -> dict:
    features = [{"type": "Feature", "geometry": _box(*b), "properties": {"height": 150.0}} for b in boxes]
    for role, (x, y) in (("start", (0.0, 0.0)), ("goal", goal)):
        lon, lat = FRAME.en_to_lonlat(x, y)
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]},
                "properties": {"role": role, "alt": 10},
            }
        )
    lon0, lat0 = FRAME.en_to_lonlat(-80.0, -60.0)
    lon1, lat1 = FRAME.en_to_lonlat(120.0, 120.0)
    return {
        "type": "FeatureCollection",
        "bbox": [float(lon0), float(lat0), float(lon1), float(lat1)],
        "features": features,
    }


# a tall block to round (one corner), and two walls to weave between (an S-bend)
CORNER = _city([(-50.0, 5.0, 40.0, 60.0)], goal=(44.0, 45.0))
SLALOM = _city([(20.0, -40.0, 30.0, 12.0), (50.0, 4.0, 60.0, 60.0)], goal=(80.0, 10.0))
# one clean 90° corner with long legs, 3 m or more off the block's corner: planners chamfer corners into
# short legs, over which ArduCopter does not blend, so this route is given, not planned
BLOCK = _city([(0.0, 3.5, 47.0, 48.0)], goal=(50.0, 50.0))
L_ROUTE = np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 10.0], [50.0, 50.0, 10.0]])


def _flown_clearance(city: dict, track: list[tuple[float, float, float, float]]) -> float:
    """The oracle: shapely on the footprints (all 150 m tall), against every segment the emulator
    integrated (its own track at the simulation rate, not the telemetry's samples), when airborne."""
    enu = np.array([(e, n, u) for _, e, n, u in track])
    buildings = load_city(city).buildings.projected(FRAME)
    return track_clearance(enu, buildings.footprints, buildings.bottoms, buildings.tops, above=0.3)


def _plan(city: dict) -> missionplan.PlanResult:
    result = missionplan.plan(city, resolution=0.5)
    if city is BLOCK:
        result = replace(result, waypoints=L_ROUTE.copy())
        assert result.buildings.footprints[0].distance(shapely.Point(50.0, 0.0)) > 4.0
    assert result.ok, result.violations
    return result


@pytest.fixture(scope="module")
def plans() -> dict[int, missionplan.PlanResult]:
    """Each city planned once for the module (every test plans it with the same options)."""
    return {id(city): _plan(city) for city in (CORNER, SLALOM, BLOCK)}


# simulated seconds per wall second: the flown track is the emulator's own, integrated every
# FlightModel.step_s whatever the clock's rate, so a fast clock loses no detail of it
SPEEDUP = 500.0


def _fly(
    city: dict, result: missionplan.PlanResult, dialect: str, radius: float, speed: float, *, stops: bool = True
) -> tuple[float, dict]:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, speedup=SPEEDUP) as emulator:
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        try:
            if stops:
                options = MissionOptions(acceptance_radius=radius, speed=speed, set_wp_radius=dialect == "ardupilot")
                outcome = run_mission(result, session, options, report=False)
                assert outcome.uploaded, outcome.errors
                doc = outcome.document["corners"]
            else:  # the negative control: the same items without the corner stops
                if dialect == "ardupilot":
                    session.set_param("WPNAV_RADIUS", radius * 100.0)
                mission = build_mission(result.waypoints_lla, acceptance_radius=radius, speed=speed)
                assert upload_mission(session, mission, home_alt_amsl=HOME[2]).verified
                doc = {}
            fly_and_record(session, timeout=90, settle=0.0)
        finally:
            session.close()
        assert emulator.flight.finished
        track = emulator.track
    return _flown_clearance(city, track), doc


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
@pytest.mark.parametrize("radius", [1.0, 2.0, 5.0, 10.0])
@pytest.mark.parametrize("speed", [3.0, 8.0, 15.0])
def test_the_flown_track_keeps_the_safety_distance_at_any_radius_and_speed(
    plans: dict[int, missionplan.PlanResult], dialect: str, radius: float, speed: float
) -> None:
    for city in (CORNER, SLALOM, BLOCK):
        clearance, doc = _fly(city, plans[id(city)], dialect, radius, speed)
        assert doc["radius_m"] == radius, doc
        assert clearance >= SAFETY, f"{dialect} R={radius} v={speed}: flew {clearance:.2f} m from a building"


@pytest.mark.parametrize(("dialect", "city", "speed"), [("px4", SLALOM, 8.0), ("ardupilot", BLOCK, 15.0)])
def test_without_the_stops_a_wide_radius_cuts_into_the_safety_distance(
    plans: dict[int, missionplan.PlanResult], dialect: str, city: dict, speed: float
) -> None:
    clearance, _ = _fly(city, plans[id(city)], dialect, 10.0, speed, stops=False)
    assert clearance < SAFETY, "the control: the stops are what keeps the distance"


@pytest.mark.parametrize("city", [CORNER, SLALOM, BLOCK])
def test_a_small_radius_needs_no_stop_and_a_wide_one_stops_at_the_tight_corners(
    plans: dict[int, missionplan.PlanResult], city: dict
) -> None:
    result = plans[id(city)]
    small = corners_to_stop(result.waypoints, 1.0, "test", result.buildings, SAFETY, autopilot="ardupilot")
    assert small.stops == ()
    # ArduCopter blends only over long legs (the planned routes' chamfers are short): BLOCK's corner
    for autopilot in ("px4", None) if city is not BLOCK else ("px4", "ardupilot", None):
        wide = corners_to_stop(result.waypoints, 10.0, "test", result.buildings, SAFETY, autopilot=autopilot)
        assert wide.stops and all(0 < k < len(result.waypoints) - 1 for k in wide.stops), "never the ends"
        assert (wide.clearance >= SAFETY).all(), "every corner left to cut keeps the distance"


@pytest.mark.parametrize("interior", [30.0, 90.0, 135.0])
def test_the_hull_holds_each_autopilots_turn(interior: float) -> None:
    turn = np.radians(180.0 - interior)
    path = np.array([[-50.0, 0.0, 10.0], [0.0, 0.0, 10.0], [50 * np.cos(turn), 50 * np.sin(turn), 10.0]])
    u1, u2 = np.array([1.0, 0.0]), np.array([np.cos(turn), np.sin(turn)])
    radius = 4.0
    # ArduCopter: the chord between equal distances e before and after, its mid point at R from the corner
    e = radius / np.cos(np.radians(interior) / 2)
    chord = np.array([-e * u1 + t * e * (u1 + u2) for t in np.linspace(0, 1, 41)])
    assert np.hypot(*chord[20]) == pytest.approx(radius)
    [(k, hull, zlo, zhi)] = corner_hulls(path, radius, autopilot="ardupilot")
    assert k == 1 and zlo == zhi == 10.0
    assert shapely.contains(hull.buffer(1e-6), shapely.points(chord)).all()
    # PX4: from R before the corner straight at the L1 point max(R, 5 m) further on the new leg
    reach = -radius * u1 + np.array([0.0, 0.0])
    l1 = u2 * (radius + max(radius, 5.0))
    [(_, hull, _, _)] = corner_hulls(path, radius, autopilot="px4")
    assert shapely.contains(hull.buffer(1e-6), shapely.points(np.linspace(reach, l1, 41))).all()
    [(_, either, _, _)] = corner_hulls(path, radius)
    assert either.buffer(1e-6).contains(hull) and either.buffer(1e-6).contains(shapely.points(chord)).all()
    assert corner_hulls(path, radius, stops=[1]) == [], "a stop is not cut"

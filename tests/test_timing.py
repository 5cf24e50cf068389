"""The mission's timeline (``missionplan.traffic.timing``) against missions flown by the emulator.

Each flight is planned, uploaded through ``run_mission`` to a ``VehicleEmulator`` over MAVLink and read
back; then the emulator's own flight model flies the stored mission on MISSION_START, stepped here in its
integration steps, so the MISSION_ITEM_REACHED times (sim time since MISSION_START) are exact to 0.02 s and
no assertion depends on the wall clock. The estimate is taken from the uploaded mission's own holds.

The emulator is a simplified vehicle (``sitl.flight``): take-off (at once: no spool-up) and landing at
its ``climb_rate`` (2.5 m/s) and ``max_accel`` (ArduPilot 8, PX4 10 m/s²), ArduPilot's legs plain
trapezoids (no jerk), and PX4 reports a waypoint it stops at only 0.05 m from it. ``EMULATOR_PARAMS`` gives those to
``Kinematics.of`` as a vehicle's parameters would be given, in each autopilot's names and units.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

import missionplan
from missionplan.mission.items import Cmd, Mission
from missionplan.planning.pipeline import PlanResult
from missionplan.safety.volumes import operational_volumes
from missionplan.traffic.timing import (
    TOLERANCE,
    Kinematics,
    Profile,
    Timeline,
    effective_accel,
    timeline,
)
from missionplan.vehicle.session import open_session
from missionplan.workflow.sequence import GOAL_HOLD_S, MissionOptions, run_mission
from sitl import VehicleEmulator
from tests.conftest import EXAMPLE, free_udp_port

EMULATOR_PARAMS: dict[str, dict[str, float]] = {
    "px4": {
        "MPC_TKO_SPEED": 2.5,
        "MPC_Z_V_AUTO_UP": 2.5,
        "MPC_Z_V_AUTO_DN": 2.5,
        "MPC_Z_VEL_MAX_DN": 2.5,
        "MPC_LAND_SPEED": 2.5,
        "MPC_ACC_UP_MAX": 10.0,
        "MPC_ACC_DOWN_MAX": 10.0,
        "MPC_TKO_RAMP_T": 0.25,  # MPC_TKO_SPEED / MPC_TKO_RAMP_T: the emulator's 10 m/s² from the ground
        "MPC_Z_VEL_P_ACC": 1e9,  # its take-off ramp starts at 0 m/s ...
        "COM_SPOOLUP_TIME": 0.0,  # ... and at once: the emulator has no motors to spool up
    },
    "ardupilot": {
        "WPNAV_SPEED_UP": 250.0,
        "WPNAV_SPEED_DN": 250.0,
        "LAND_SPEED": 250.0,
        "WPNAV_ACCEL_Z": 800.0,
        "WPNAV_JERK": 0.0,  # the emulator's legs are trapezoids
        "MOT_SPOOL_TIME": 0.0,  # it climbs at once
        "TKOFF_SLEW_TIME": 0.0,
    },
}
SPEEDS = [3.0, 5.0, 8.0, 12.0]
STEP_S = 0.02  # the emulator's integration step (sitl.flight.FlightModel.step_s)


def emulator_kinematics(dialect: str, speed: float | None) -> Kinematics:
    k = Kinematics.of(dialect, speed, EMULATOR_PARAMS[dialect])
    return dataclasses.replace(k, stop_radius=0.05) if dialect == "px4" else k


@dataclasses.dataclass
class Flown:
    mission: Mission
    reached: dict[int, float]  # plan waypoint index -> MISSION_ITEM_REACHED sim time since MISSION_START
    landed: float  # the landing item reached: on the ground
    holds: dict[int, float]  # plan waypoint index -> the hold the uploaded mission carries


def fly(result: PlanResult, dialect: str, options: MissionOptions) -> Flown:
    """Upload through the workflow, then fly the stored mission on the emulator's flight model."""
    port = free_udp_port()
    emulator = VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, (result.frame.lat0, result.frame.lon0, 30.0))
    emulator.start()
    try:
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=10)
        try:
            outcome = run_mission(result, session, options, report=False)
        finally:
            session.close()
    finally:
        emulator.stop()  # its clock stops; the flight below runs on the model's own steps
    assert outcome.uploaded and outcome.mission is not None, outcome.errors
    model = emulator.flight_model
    assert model.start() == 0  # MAV_RESULT_ACCEPTED
    start, seen = model.sim_time, {}
    while not model.state.finished and model.sim_time - start < 1200.0:
        model.step(STEP_S)
        for seq in model.reached:
            seen.setdefault(seq, model.sim_time - start)
    assert model.state.finished, "the emulator did not finish the mission"
    # the plan's waypoints in the stored mission: the take-off is waypoint 0, then each NAV_WAYPOINT;
    # ArduPilot's seq 0 is home, so its items are one further on
    shift = 1 if dialect == "ardupilot" else 0
    index, reached, holds, landed = 0, {}, {}, math.nan
    for item in outcome.mission.items:
        seq = item.seq + shift
        if item.command == Cmd.NAV_TAKEOFF:
            reached[0] = seen[seq]
        elif item.command == Cmd.NAV_WAYPOINT:
            index += 1
            reached[index] = seen[seq]
            if item.param1 > 0:
                holds[index] = float(item.param1)
        elif item.command == Cmd.NAV_LAND:
            landed = seen[seq]
    assert len(reached) == len(result.waypoints)
    return Flown(outcome.mission, reached, landed, holds)


def disagreement(estimate: Timeline, flown: Flown) -> tuple[float, float]:
    """The worst |estimate - flown| over the waypoints, as a multiple of the tolerance there, and in seconds."""
    times = np.array([flown.reached[i] for i in range(len(estimate.waypoint_times))] + [flown.landed])
    guess = np.concatenate([estimate.reached_times, [estimate.duration]])
    gap = np.abs(guess - times)
    return float(np.max(gap / estimate.uncertainty(times))), float(np.max(gap))


# ---- the plans ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def example() -> PlanResult:
    return missionplan.plan(EXAMPLE)


@pytest.fixture(scope="module")
def round_trip() -> PlanResult:
    result = missionplan.plan(EXAMPLE, return_home=True, max_range=400)  # twice the route: it needs the range
    assert result.ok, result.violations
    return result


def _route(result: PlanResult, waypoints: list[tuple[float, float, float]]) -> PlanResult:
    """The example's frame and city with another route (high above its buildings)."""
    return dataclasses.replace(result, waypoints=np.array(waypoints, float), stops=[])


STRAIGHT = [(0.0, 0.0, 60.0), (50.0, 0.0, 60.0), (100.0, 0.0, 60.0), (150.0, 0.0, 60.0)]
ZIGZAG = [(0.0, 0.0, 60.0), (40.0, 0.0, 60.0), (40.0, 40.0, 62.0), (80.0, 40.0, 62.0), (80.0, 80.0, 60.0)]
PLANS: dict[str, Callable[[PlanResult, PlanResult], tuple[PlanResult, str]]] = {
    "straight": lambda ex, rt: (_route(ex, STRAIGHT), "land"),
    "zigzag": lambda ex, rt: (_route(ex, ZIGZAG), "land"),
    "city": lambda ex, rt: (ex, "land"),
    "round-trip": lambda ex, rt: (rt, "home"),
}


# ---- the emulator, flown --------------------------------------------------------------------


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("pattern", list(PLANS))
@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_the_estimated_times_agree_with_the_emulators_flight(
    dialect: str, pattern: str, speed: float, example: PlanResult, round_trip: PlanResult
) -> None:
    result, end = PLANS[pattern](example, round_trip)
    flown = fly(result, dialect, MissionOptions(speed=speed, end=end))
    if pattern == "round-trip":
        assert flown.holds.get(result.stops[0]) == GOAL_HOLD_S  # the goal's hover is in the mission
    estimate = timeline(result, emulator_kinematics(dialect, speed), holds=flown.holds, end=end)
    ratio, worst = disagreement(estimate, flown)
    print(
        f"[timing] emulator {dialect} {pattern} {speed:g} m/s: flown {flown.landed:.1f} s, "
        f"estimated {estimate.duration:.1f} s, worst waypoint gap {worst:.2f} s ({ratio:.2f} of the tolerance)"
    )
    # every waypoint and the landing within the stated tolerance; on the emulator, well within it
    assert ratio <= 1.0, (ratio, worst)
    assert worst <= 0.03 * flown.landed + 1.0, worst


def test_a_constant_speed_estimate_is_outside_the_tolerance(example: PlanResult) -> None:
    """The negative control: the old volumes' clock (the route's length at the cruise speed, no take-off,
    corners or landing) misses the flown times by more than the tolerance, so the agreement above means
    something. At 12 m/s the take-off and the short legs dominate."""
    flown = fly(example, "px4", MissionOptions(speed=12.0))
    legs = np.linalg.norm(np.diff(example.waypoints, axis=0), axis=1)
    naive = np.concatenate([[example.waypoints[0, 2]], example.waypoints[0, 2] + np.cumsum(legs)]) / 12.0
    gaps = [abs(naive[i] - flown.reached[i]) / float(TOLERANCE(flown.reached[i])) for i in range(len(naive))]
    assert max(gaps) > 1.0, gaps
    estimate = timeline(example, emulator_kinematics("px4", 12.0))
    assert disagreement(estimate, flown)[0] <= 1.0


def test_wrong_kinematics_are_caught(example: PlanResult) -> None:
    """Half the cruise speed in the estimate: the comparison fails (the tolerance is not vacuous)."""
    flown = fly(example, "ardupilot", MissionOptions(speed=8.0))
    wrong = timeline(example, emulator_kinematics("ardupilot", 4.0), holds=flown.holds)
    assert disagreement(wrong, flown)[0] > 1.0


# ---- the model, by hand ---------------------------------------------------------------------


def test_a_100_m_leg_at_5_mps_and_2_5_mps2_takes_22_s() -> None:
    """2 s to reach 5 m/s (5 m), 18 s at 5 m/s (90 m), 2 s to stop (5 m): 20 s + 2 s."""
    leg = Profile(100.0, 0.0, 0.0, 5.0, 2.5)
    assert leg.duration == pytest.approx(22.0)
    assert leg.distance(2.0) == pytest.approx(5.0) and leg.distance(20.0) == pytest.approx(95.0)
    assert leg.time_at(50.0) == pytest.approx(11.0)
    # too short to cruise: a triangle, 2 sqrt(L / a)
    assert Profile(10.0, 0.0, 0.0, 5.0, 2.5).duration == pytest.approx(2 * math.sqrt(10.0 / 2.5))


def test_the_same_leg_in_a_timeline(example: PlanResult) -> None:
    plan = dataclasses.replace(example, waypoints=np.array([[0.0, 0.0, 20.0], [100.0, 0.0, 20.0]]), stops=[])
    k = Kinematics(speed=5.0, accel=2.5, climb=2.0, descent=1.0, accel_z=2.0, takeoff_speed=2.0, land_speed=1.0)
    estimate = timeline(plan, k)
    assert estimate.waypoint_times[1] - estimate.waypoint_times[0] == pytest.approx(22.0, abs=1e-9)
    # the points: home on the ground, each waypoint (the take-off's top first), the landing on the ground
    assert np.allclose(estimate.points, [[0, 0, 0], [0, 0, 20], [100, 0, 20], [100, 0, 0]])
    assert np.allclose(estimate.times[1:3], estimate.waypoint_times) and estimate.times[-1] == estimate.duration
    # the landing from 20 m: 10 m at 1.5 m/s (land_speed_high), then 10 m at 1 m/s (land_speed)
    assert estimate.duration - estimate.waypoint_times[1] == pytest.approx(10 / 1.5 + 10 / 1.0, abs=1.0)
    # the take-off: 1 s to 2 m/s (1 m), 9 s at 2 m/s (18 m), 1 s to stop (1 m): 11 s, less the last
    # 0.05 m the autopilots call arrived
    assert estimate.waypoint_times[0] == pytest.approx(11.0, abs=0.2)
    # where it is: on the ground before, over the waypoints when there, on the ground at the goal after
    assert np.allclose(estimate.position(-5.0), [0, 0, 0])
    assert np.allclose(estimate.position(estimate.waypoint_times[1]), [100, 0, 20], atol=1e-6)
    assert np.allclose(estimate.position(estimate.waypoint_times[0] + 11.0), [50, 0, 20], atol=0.3)
    assert np.allclose(estimate.position(estimate.duration + 10.0), [100, 0, 0])


def test_jerk_slows_a_speed_change_as_the_autopilots_profile_does() -> None:
    # ArduCopter's defaults: 0 to 10 m/s at 2.5 m/s² and 1 m/s³ takes 10/2.5 + 2.5/1 = 6.5 s
    assert 10.0 / effective_accel(2.5, 1.0, 10.0) == pytest.approx(6.5)
    # 5 m/s is under a^2/j = 6.25 m/s: it never reaches 2.5 m/s², 2 sqrt(5 / 1) s
    assert 5.0 / effective_accel(2.5, 1.0, 5.0) == pytest.approx(2 * math.sqrt(5.0))
    assert effective_accel(2.5, math.inf, 5.0) == 2.5


def test_climbs_are_limited_by_the_vertical_speed(example: PlanResult) -> None:
    k = Kinematics(speed=10.0, accel=50.0, climb=1.0, descent=1.0, accel_z=50.0, takeoff_speed=1.0)
    steep = dataclasses.replace(example, waypoints=np.array([[0.0, 0.0, 10.0], [10.0, 0.0, 30.0]]), stops=[])
    estimate = timeline(steep, k)
    assert estimate.waypoint_times[1] - estimate.waypoint_times[0] == pytest.approx(20.0, abs=0.5)  # 20 m at 1 m/s


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_the_autopilots_defaults(dialect: str) -> None:
    k = Kinematics.of(dialect)
    if dialect == "px4":
        assert (k.speed, k.accel, k.climb, k.descent, k.land_speed, k.acceptance_radius) == (5, 3, 3, 1.5, 0.7, 2)
    else:
        assert (k.speed, k.accel, k.climb, k.descent, k.land_speed, k.acceptance_radius) == (10, 2.5, 2.5, 1.5, 0.5, 2)
    assert Kinematics.of(dialect, 7.0).speed == 7.0  # --speed
    unit = 100.0 if dialect == "ardupilot" else 1.0
    name = "WPNAV_ACCEL" if dialect == "ardupilot" else "MPC_ACC_HOR"
    assert Kinematics.of(dialect, params={name: 2.0 * unit}).accel == 2.0  # a vehicle's parameter, its units
    generic = Kinematics.of(None)
    assert generic.cornering == "stop" and generic.speed == 5.0


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_flying_on_is_quicker_than_stopping_and_holds_add_their_time(dialect: str, example: PlanResult) -> None:
    k = Kinematics.of(dialect, 8.0)
    route = _route(example, ZIGZAG)
    flying = timeline(route, k)
    stopped = timeline(route, k, stops=[1, 2, 3])
    held = timeline(route, k, holds={1: 3.0, 2: 3.0, 3: 3.0})
    assert flying.duration < stopped.duration < held.duration
    assert np.allclose(held.reached_times - held.waypoint_times, [0, 3, 3, 3, 0])  # reported after the hold
    if dialect == "ardupilot":  # it stops on the waypoint, then hovers
        assert held.duration - stopped.duration == pytest.approx(9.0)
    else:  # PX4 flies on from a stop once within NAV_ACC_RAD; a hold counts down from inside 1 m
        assert 9.0 < held.duration - stopped.duration < 9.0 + 3 * 1.5  # and the creep from 2 m to 1 m


# ---- the operational volumes ----------------------------------------------------------------


def test_the_volumes_windows_come_from_the_timeline_and_hold_the_flown_times(round_trip: PlanResult) -> None:
    flown = fly(round_trip, "ardupilot", MissionOptions(speed=8.0, end="home"))
    estimate = timeline(round_trip, emulator_kinematics("ardupilot", 8.0), holds=flown.holds)
    doc = operational_volumes(round_trip, 8.0, timeline=estimate)
    features = [f["properties"] for f in doc["features"]]
    cruise = [p for p in features if p["kind"] == "cruise"]
    assert len(cruise) == len(round_trip.waypoints) - 1
    reached = [flown.reached[i] + flown.holds.get(i, 0.0) for i in range(len(round_trip.waypoints))]
    for p in cruise:  # the vehicle is in each leg's volume from leaving one waypoint to leaving the next
        assert p["time_start"] <= reached[p["from_waypoint"]] and reached[p["to_waypoint"]] <= p["time_end"], p
        assert p["time_uncertainty_s"] > 0
    assert features[0]["time_start"] == 0.0 and features[-1]["time_end"] >= flown.landed
    # without a timeline: the constant-speed windows, unchanged
    plain = operational_volumes(round_trip, 8.0)["features"]
    assert "time_uncertainty_s" not in plain[1]["properties"]
    assert plain[1]["properties"]["time_start"] == pytest.approx(round_trip.waypoints[0, 2] / 8.0, abs=1e-3)

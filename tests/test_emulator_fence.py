"""The emulated vehicle enforces its stored fence in flight, as each autopilot does (``sitl/geofence.py``
cites the source): ArduPilot's FENCE_ENABLE / FENCE_TYPE / FENCE_ACTION and FENCE_STATUS, PX4's
GF_ACTION and its STATUSTEXT; the action taken shows as the mode in HEARTBEAT.

No missionplan here: fences, parameters and missions go up with raw pymavlink over loopback UDP, and
the flight runs on the emulator's fast clock. Every wait is bounded.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import pytest

from sitl import VehicleEmulator
from sitl.frame import EnuFrame
from sitl.geofence import Zone, breaks, inside_polygon, zones
from sitl.wire import Item, mavutil
from tests.conftest import free_udp_port

mav = mavutil.mavlink
HOME = (47.3769, 8.5417, 488.0)
FRAME = EnuFrame(HOME[0], HOME[1])
SPEEDUP = 25.0
REL_INT = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
WP, LAND, TAKEOFF = mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_TAKEOFF
POLY_OUT, POLY_IN = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
CIRCLE_OUT = mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
AP_MODES = {"AUTO": 3, "RTL": 6, "LAND": 9, "BRAKE": 17}  # ArduCopter/mode.h
PX4_SUB = {"MISSION": 4, "LOITER": 3, "RTL": 5, "LAND": 6}  # px4_custom_mode.h, main mode AUTO (4)
# the zones (metres east, north of home): a square east of home, a circle west of it
SQUARE = [(25.0, -10.0), (45.0, -10.0), (45.0, 10.0), (25.0, 10.0)]
CIRCLE = ((-40.0, 0.0), 10.0)
BIG = [(-50.0, -50.0), (50.0, -50.0), (50.0, 50.0), (-50.0, 50.0)]  # an inclusion square around home


def xy(e: float, n: float) -> tuple[int, int]:
    lat, lon, _ = FRAME.to_lla(e, n)
    return round(lat * 1e7), round(lon * 1e7)


def msg_item(seq: int, command: int, p1: float, e: float, n: float, z: float, mission_type: int, frame: int) -> Any:
    x, y = xy(e, n)
    return mav.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, p1, 0, 0, 0, x, y, z, mission_type)


def fence(polygons: list[tuple[int, list[tuple[float, float]]]], circles: list[tuple[int, tuple, float]]) -> list[Any]:
    """Polygon vertices (param1: their count) and circles (param1: the radius) as fence items."""
    raw: list[tuple[int, float, float, float]] = []
    for command, vertices in polygons:
        raw += [(command, float(len(vertices)), e, n) for e, n in vertices]
    raw += [(command, radius, c[0], c[1]) for command, c, radius in circles]
    return [msg_item(i, cmd, p1, e, n, 0.0, 1, REL_INT) for i, (cmd, p1, e, n) in enumerate(raw)]


def mission(dialect: str, *legs: tuple[float, float]) -> list[Any]:
    """Take off to 10 m, fly the legs at 10 m and land where the last one ends (ArduPilot: home at 0)."""
    raw = [(TAKEOFF, 0.0, 0.0, 10.0)] + [(WP, e, n, 10.0) for e, n in legs] + [(LAND, *legs[-1], 0.0)]
    items = [msg_item(i, cmd, 0.0, e, n, z, 0, REL_INT) for i, (cmd, e, n, z) in enumerate(raw)]
    if dialect == "ardupilot":
        home = msg_item(0, WP, 0.0, 0.0, 0.0, HOME[2], 0, mav.MAV_FRAME_GLOBAL_INT)
        items = [home] + [msg_item(i + 1, cmd, 0.0, e, n, z, 0, REL_INT) for i, (cmd, e, n, z) in enumerate(raw)]
    return items


@dataclass
class Seen:
    """What the ground station heard."""

    texts: list[str] = field(default_factory=list)
    fence_status: list[Any] = field(default_factory=list)
    custom_mode: int | None = None


class Gcs:
    """A ground station in a few lines of pymavlink: it keeps what it hears while it waits."""

    def __init__(self, port: int, dialect: str) -> None:
        self.dialect = dialect
        self.seen = Seen()
        self.conn: Any = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        assert self.recv(["HEARTBEAT"], 10) is not None, "the emulator never sent a heartbeat"

    def _keep(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            self.seen.texts.append(msg.text)
        elif kind == "FENCE_STATUS":
            self.seen.fence_status.append(msg)
        elif kind == "HEARTBEAT":
            self.seen.custom_mode = int(msg.custom_mode)

    def recv(self, types: list[str], timeout: float = 5.0) -> Any:
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.1))
            if msg is None:
                continue
            self._keep(msg)
            if msg.get_type() in types:
                return msg
        return None

    def wait(self, until: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not until():
            assert time.monotonic() < deadline, f"{what}: not within {timeout} s; texts {self.seen.texts[-6:]}"
            self.recv([], 0.05)

    def upload(self, items: list[Any], mission_type: int) -> int:
        """Answer each request with the item asked for; the vehicle's MISSION_ACK result."""
        self.conn.mav.mission_count_send(1, 1, len(items), mission_type)
        for _ in range(4 * len(items) + 4):
            msg = self.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"])
            assert msg is not None, "the vehicle stopped answering the upload"
            if msg.get_type() == "MISSION_ACK":
                return int(msg.type)
            self.conn.mav.send(items[msg.seq])
        raise AssertionError("the upload did not end")

    def set_param(self, name: str, value: float) -> None:
        """PARAM_SET as each autopilot takes it: PX4's GF_ACTION is an INT32 sent as its bytes."""
        kind, wire = mav.MAV_PARAM_TYPE_REAL32, float(value)
        if self.dialect == "px4" and name == "GF_ACTION":
            kind, wire = mav.MAV_PARAM_TYPE_INT32, struct.unpack("<f", struct.pack("<i", int(value)))[0]
        elif self.dialect == "ardupilot" and name in ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION"):
            kind = mav.MAV_PARAM_TYPE_INT8
        self.conn.mav.param_set_send(1, 1, name.encode(), wire, kind)
        for _ in range(50):
            msg = self.recv(["PARAM_VALUE"], 2.0)
            assert msg is not None, f"no PARAM_VALUE for {name}"
            if msg.param_id == name:
                return
        raise AssertionError(f"{name} was not answered")

    def command(self, command: int, *params: float) -> int:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.conn.mav.command_long_send(1, 1, command, 0, *p)
        for _ in range(50):
            ack = self.recv(["COMMAND_ACK"], 2.0)
            assert ack is not None, f"no COMMAND_ACK for {command}"
            if ack.command == command:
                return int(ack.result)
        raise AssertionError(f"command {command} was not answered")

    def mode_is(self, name: str) -> bool:
        if self.dialect == "ardupilot":
            return self.seen.custom_mode == AP_MODES[name]
        return self.seen.custom_mode == (4 << 16) | (PX4_SUB[name] << 24)

    def close(self) -> None:
        self.conn.close()


@contextmanager
def vehicle(dialect: str) -> Iterator[tuple[VehicleEmulator, Gcs]]:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, speedup=SPEEDUP) as emulator:
        gcs = Gcs(port, dialect)
        try:
            yield emulator, gcs
        finally:
            gcs.close()


def arm_fence(gcs: Gcs, items: list[Any], params: dict[str, float]) -> None:
    assert gcs.upload(items, mav.MAV_MISSION_TYPE_FENCE) == mav.MAV_MISSION_ACCEPTED
    for name, value in params.items():
        gcs.set_param(name, value)


def fly(emulator: VehicleEmulator, gcs: Gcs, items: list[Any]) -> None:
    assert gcs.upload(items, mav.MAV_MISSION_TYPE_MISSION) == mav.MAV_MISSION_ACCEPTED
    assert gcs.command(mav.MAV_CMD_MISSION_START) == mav.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: emulator.flight.active or emulator.flight.finished, 5, "the take-off")


def finished(emulator: VehicleEmulator, gcs: Gcs) -> None:
    gcs.wait(lambda: emulator.flight.finished, 20, "the end of the flight")


def stopped(emulator: VehicleEmulator, gcs: Gcs) -> None:
    """The breach action was taken and the vehicle came to rest (holding, or on the ground)."""
    gcs.wait(
        lambda: (
            emulator.breach_action is not None
            and math.hypot(*emulator.flight.vel) < 1e-6
            and (emulator.flight.finished or emulator.mode in ("BRAKE", "LOITER"))
        ),
        20,
        "the breach action",
    )


def depth_in_square(track: list[tuple[float, float, float, float]], square: list[tuple[float, float]]) -> float:
    (e0, n0), (e1, n1) = square[0], square[2]
    inside = [min(e - e0, e1 - e, n - n0, n1 - n) for _, e, n, _ in track if e0 < e < e1 and n0 < n < n1]
    return max(inside, default=0.0)


def depth_in_circle(track: list[tuple[float, float, float, float]], circle: tuple) -> float:
    (ce, cn), radius = circle
    return max((radius - math.dist((e, n), (ce, cn)) for _, e, n, _ in track), default=0.0)


DIALECT_SETUP = {
    "ardupilot": {"FENCE_ENABLE": 1.0, "FENCE_ACTION": 4.0},  # brake
    "px4": {"GF_ACTION": 2.0},  # hold
}
HOLD = {"ardupilot": "BRAKE", "px4": "LOITER"}
# how far past the edge it may get: a check period at 5 m/s, then the stop (7.5 m/s² BRAKE; MPC_ACC_HOR 3)
MAX_DEPTH = {"ardupilot": 5.0 * 0.04 + 25 / (2 * 7.5) + 0.3, "px4": 5.0 * 0.2 + 25 / (2 * 3.0) + 0.3}
EXCLUSIONS = fence([(POLY_OUT, SQUARE)], [(CIRCLE_OUT, *CIRCLE)])


def assert_reported(emulator: VehicleEmulator, gcs: Gcs, dialect: str, text: str) -> None:
    """ArduPilot: FENCE_STATUS with the breach counted; PX4: its STATUSTEXT. Both: the mode in HEARTBEAT."""
    gcs.wait(lambda: gcs.mode_is(HOLD[dialect]), 5, f"HEARTBEAT in {HOLD[dialect]}")
    if dialect == "ardupilot":
        gcs.wait(lambda: any(s.breach_count >= 1 and s.breach_status for s in gcs.seen.fence_status), 5, "FENCE_STATUS")
        status = gcs.seen.fence_status[-1]
        assert status.breach_type == mav.FENCE_BREACH_BOUNDARY and status.breach_count == emulator.fence_breaches
        gcs.wait(lambda: text in gcs.seen.texts, 5, f"STATUSTEXT {text!r}")
    else:
        # PX4 b765769f50's text, cut at STATUSTEXT's 50 characters as the real SITL sends it
        texted = "Geofence violation: approaching or outside geofenc"
        gcs.wait(lambda: texted in gcs.seen.texts, 5, "the geofence STATUSTEXT")
    assert emulator.fence_breaches >= 1 and emulator.breach_action == HOLD[dialect]


# ---- both dialects -----------------------------------------------------------------------------


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_legs_clear_of_the_zones_fly_to_the_end(dialect: str) -> None:
    with vehicle(dialect) as (emulator, gcs):
        arm_fence(gcs, EXCLUSIONS, DIALECT_SETUP[dialect])
        fly(emulator, gcs, mission(dialect, (0.0, 40.0), (30.0, 40.0)))
        finished(emulator, gcs)
        gcs.recv([], 0.3)
        reached = emulator.reached
    assert emulator.fence_breaches == 0 and emulator.breach_action is None and emulator.breach_log == []
    assert len(reached) == 4, reached  # take-off, both waypoints, the landing
    if dialect == "ardupilot":  # an enabled fence is reported, unbreached
        assert gcs.seen.fence_status and all(s.breach_count == 0 for s in gcs.seen.fence_status)


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_a_leg_through_the_exclusion_polygon_is_stopped_at_its_edge(dialect: str) -> None:
    with vehicle(dialect) as (emulator, gcs):
        arm_fence(gcs, EXCLUSIONS, DIALECT_SETUP[dialect])
        fly(emulator, gcs, mission(dialect, (70.0, 0.0)))
        stopped(emulator, gcs)
        assert_reported(emulator, gcs, dialect, "Polygon fence breached")
        track, index = emulator.track, emulator.flight.index
        gcs.recv([], 0.5)  # it holds there: the mission does not go on
        assert emulator.flight.index == index and not emulator.flight.finished
    depth = depth_in_square(track, SQUARE)
    assert 0.0 < depth < MAX_DEPTH[dialect], depth
    assert emulator.breach_log[0].at[0] == pytest.approx(25.0, abs=1.2), "caught at the edge"


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_a_leg_through_the_exclusion_circle_is_stopped_at_its_edge(dialect: str) -> None:
    with vehicle(dialect) as (emulator, gcs):
        arm_fence(gcs, EXCLUSIONS, DIALECT_SETUP[dialect])
        fly(emulator, gcs, mission(dialect, (-70.0, 0.0)))
        stopped(emulator, gcs)
        assert_reported(emulator, gcs, dialect, "Polygon fence breached")  # circles are polygon-type fences
        track = emulator.track
    assert 0.0 < depth_in_circle(track, CIRCLE) < MAX_DEPTH[dialect]


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_leaving_the_inclusion_polygon_is_a_breach(dialect: str) -> None:
    with vehicle(dialect) as (emulator, gcs):
        arm_fence(gcs, fence([(POLY_IN, BIG)], []), DIALECT_SETUP[dialect])
        fly(emulator, gcs, mission(dialect, (80.0, 0.0)))
        stopped(emulator, gcs)
        assert_reported(emulator, gcs, dialect, "Polygon fence breached")
        track = emulator.track
    outside = max(e - 50.0 for _, e, _, _ in track)
    assert 0.0 < outside < MAX_DEPTH[dialect], outside


@pytest.mark.parametrize(
    ("dialect", "params", "mode"),
    [
        ("ardupilot", {"FENCE_ENABLE": 1.0, "FENCE_ACTION": 1.0}, "RTL"),
        ("ardupilot", {"FENCE_ENABLE": 1.0, "FENCE_ACTION": 2.0}, "LAND"),
        ("px4", {"GF_ACTION": 3.0}, "RTL"),
        ("px4", {"GF_ACTION": 5.0}, "LAND"),
    ],
)
def test_return_and_land_actions(dialect: str, params: dict[str, float], mode: str) -> None:
    """RTL goes home from where it stopped and lands there; LAND comes down where it stopped."""
    with vehicle(dialect) as (emulator, gcs):
        arm_fence(gcs, EXCLUSIONS, params)
        fly(emulator, gcs, mission(dialect, (70.0, 0.0)))
        gcs.wait(lambda: emulator.breach_action == mode and gcs.mode_is(mode), 10, f"the switch to {mode}")
        finished(emulator, gcs)
        f = emulator.flight
    assert f.u == 0.0 and emulator.fence_breaches == 1, (f, emulator.breach_log)
    if mode == "RTL":
        assert math.hypot(f.e, f.n) < 0.1, "landed at home"
    else:
        decel = 2.5 if dialect == "ardupilot" else 3.0  # LAND stops at WPNAV_ACCEL / MPC_ACC_HOR
        assert 25.0 < f.e < 25.0 + 5.0 * 0.2 + 25 / (2 * decel) + 0.3 and abs(f.n) < 0.5, "landed where it stopped"


# ---- ArduPilot ---------------------------------------------------------------------------------


def test_ardupilot_fence_disabled_acts_on_nothing() -> None:
    with vehicle("ardupilot") as (emulator, gcs):
        arm_fence(gcs, EXCLUSIONS, {"FENCE_ENABLE": 0.0, "FENCE_ACTION": 4.0})
        fly(emulator, gcs, mission("ardupilot", (70.0, 0.0)))
        finished(emulator, gcs)
        gcs.recv([], 0.3)
    assert emulator.fence_breaches == 0 and emulator.breach_action is None
    assert gcs.seen.fence_status == [], "send_fence_status: nothing while no fence is enabled"
    assert emulator.flight.e == pytest.approx(70.0, abs=0.1), "flew through the zone to the end"


def test_ardupilot_do_fence_enable_and_the_ceiling() -> None:
    """MAV_CMD_DO_FENCE_ENABLE switches the fence on without FENCE_ENABLE; FENCE_ALT_MAX is bit 1."""
    with vehicle("ardupilot") as (emulator, gcs):
        arm_fence(gcs, EXCLUSIONS, {"FENCE_ACTION": 4.0, "FENCE_ALT_MAX": 6.0})
        assert gcs.command(mav.MAV_CMD_DO_FENCE_ENABLE, 1) == mav.MAV_RESULT_ACCEPTED
        fly(emulator, gcs, mission("ardupilot", (0.0, 40.0)))
        stopped(emulator, gcs)
        gcs.wait(lambda: "Max Alt fence breached" in gcs.seen.texts, 5, "the ceiling's STATUSTEXT")
        gcs.wait(lambda: any(s.breach_type == mav.FENCE_BREACH_MAXALT for s in gcs.seen.fence_status), 5, "MAXALT")
        assert gcs.command(mav.MAV_CMD_DO_FENCE_ENABLE, 7) == mav.MAV_RESULT_FAILED
    heights = [u for _, _, _, u in emulator.track]
    assert emulator.breach_action == "BRAKE" and 6.0 <= max(heights) < 6.0 + 2.5 * 0.04 + 2.5**2 / 15 + 0.1


def test_ardupilot_fence_status_rate_follows_set_message_interval() -> None:
    with vehicle("ardupilot") as (_, gcs):
        gcs.set_param("FENCE_ENABLE", 1.0)
        fence_status = 162
        assert gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, fence_status, 20_000) == mav.MAV_RESULT_ACCEPTED
        gcs.seen.fence_status.clear()
        gcs.recv([], 0.5)
        fast = len(gcs.seen.fence_status)
        assert gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, fence_status, -1) == mav.MAV_RESULT_ACCEPTED
        gcs.recv([], 0.1)
        gcs.seen.fence_status.clear()
        gcs.recv([], 0.5)
    assert fast >= 5 and gcs.seen.fence_status == []


# ---- PX4 ---------------------------------------------------------------------------------------


def test_px4_drops_a_zone_that_home_breaks_and_warns_only_with_action_1() -> None:
    """checkHomeRequirementsForGeofence; GF_ACTION 1 is a warning: the mission goes on."""
    around_home = fence([(POLY_OUT, SQUARE)], [(CIRCLE_OUT, (0.0, 0.0), 15.0)])
    with vehicle("px4") as (emulator, gcs):
        arm_fence(gcs, around_home, {"GF_ACTION": 1.0})
        fly(emulator, gcs, mission("px4", (70.0, 0.0)))
        finished(emulator, gcs)
        gcs.recv([], 0.3)
    assert "Geofence invalid, doesn't contain Home position" in gcs.seen.texts
    assert "Geofence violation: approaching or outside geofenc" in gcs.seen.texts
    assert emulator.fence_breaches == 1 and emulator.breach_action is None
    assert emulator.breach_log[0].at[0] == pytest.approx(25.0, abs=1.2), "the square was kept, the circle not"


def test_px4_checks_nothing_with_gf_action_0() -> None:
    with vehicle("px4") as (emulator, gcs):
        arm_fence(gcs, EXCLUSIONS, {"GF_ACTION": 0.0})
        fly(emulator, gcs, mission("px4", (70.0, 0.0)))
        finished(emulator, gcs)
    assert emulator.fence_breaches == 0 and emulator.breach_action is None


# ---- the geometry --------------------------------------------------------------------------------


def test_geometry_crossing_number_and_strict_circles() -> None:
    assert inside_polygon((35.0, 0.0), SQUARE) and not inside_polygon((46.0, 0.0), SQUARE)
    notch = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (5.0, 2.0), (0.0, 10.0)]  # concave
    assert inside_polygon((2.0, 5.0), notch) and not inside_polygon((5.0, 5.0), notch)
    ring = Zone(False, center=(0.0, 0.0), radius=10.0)
    assert breaks(ring, (9.99, 0.0)) and not breaks(ring, (10.0, 0.0)), "insideCircle: strictly within"
    stored = [
        Item(i, 5, POLY_IN, 0, 0, 4.0, 0, 0, 0, *xy(e, n), 0.0, 1) for i, (e, n) in enumerate(BIG)
    ]  # one polygon: its first vertex says how many follow
    found = zones(stored, FRAME)
    assert len(found) == 1 and found[0].inclusion and len(found[0].vertices) == 4
    assert found[0].vertices[0] == pytest.approx((-50.0, -50.0), abs=1e-2)

"""The emulator's corners follow each autopilot's rule (sitl.cornering), at any radius and speed.

Each case flies takeoff, A, W, B on the FlightModel directly (as sitl.emulator builds it, with a
radio that only collects what is sent) and looks at the corner W:

- cut: how close the track passes to W. ArduPilot only blends into the next leg while the turn's
  mid point is within WPNAV_RADIUS of W, so the track passes within R of W: the cut is at most R.
  PX4 switches to B within R of W and steers at the L1 point max(R, 5 m) along the new leg; a
  vehicle that turned at once would fly that pursuit curve, and inertia only keeps the track
  nearer W, so the cut is at most where the pursuit curve crosses the corner's bisector.
  (A fillet tangent to both legs at R, the turn PX4's corner speed is sized for, would cut
  R·tan(a/2)·(1/sin(a/2) − 1); both autopilots cut more, and so did the real SITLs.)
- overshoot: how far the track leaves the wedge between the legs on the outside.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import shapely

from geo.frame import LocalFrame
from sitl.flight import FlightModel
from sitl.params import DEFAULTS, Parameters
from sitl.wire import Item, mav

HOME = (47.37, 8.54, 400.0)
FRAME = LocalFrame(HOME[0], HOME[1])
ALT = 10.0
TURNS = (30, 60, 90, 135)
RADII = (1.0, 2.0, 5.0, 10.0)
SPEEDS = (3.0, 5.0, 10.0, 15.0)
# ArduPilot's vehicle is on its target; the next leg starts one step after the mid point was
# predicted (as in SCurve, at 400 Hz there, 50 Hz here), which moves the apex a few centimetres
AP_TOLERANCE = 0.1
PX4_CUT_TOLERANCE = 0.1  # the switch comes within a 20 ms step of R, a little off the leg
# PX4's point mass chasing the L1 point at MPC_ACC_HOR (3 m/s²) swings up to ~0.13 m past the
# new leg (a 30° turn at 1 m, 10 m/s); PX4 allows its trajectory 2 m (MPC_XY_ERR_MAX) of error
PX4_OVERSHOOT = 0.25


class Collector:
    """A stand-in Radio: encodes with pymavlink's encoder and keeps what is sent."""

    def __init__(self) -> None:
        self.mav: Any = mav.MAVLink(None)
        self.sent: list[Any] = []

    def send(self, msg: Any) -> None:
        self.sent.append(msg)


def item(seq: int, command: int, e: float, n: float, u: float, param1: float = 0.0, param2: float = 0.0) -> Item:
    lat, lon, _ = FRAME.to_lla([[e, n, 0.0]])[0]
    return Item(
        seq,
        int(mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
        command,
        0,
        1,
        param1,
        param2,
        0.0,
        0.0,
        round(lat * 1e7),
        round(lon * 1e7),
        u,
    )


def corner(turn: float, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, W, B: long enough a first leg to reach the speed, 25 m on after the turn."""
    first = max(20.0, speed * speed / (2 * 2.5) + 10.0)
    th = math.radians(turn)
    return np.array([0.0, 0.0]), np.array([first, 0.0]), np.array([first + 25 * math.cos(th), 25 * math.sin(th)])


_MODELS: dict[str, tuple[FlightModel, Collector, list[Item]]] = {}


def model_of(dialect: str) -> tuple[FlightModel, Collector, list[Item]]:
    """One FlightModel per dialect, built as sitl.emulator builds it, flying whatever ``mission`` holds."""
    if dialect not in _MODELS:
        radio = Collector()
        mission: list[Item] = []
        model = FlightModel(
            radio,
            Parameters(radio, dialect),
            HOME,
            lambda: mission,  # type: ignore[arg-type]
            first_item=1 if dialect == "ardupilot" else 0,
            cruise_speed=5.0,
            climb_rate=2.5,
            max_accel=8.0,
        )
        _MODELS[dialect] = model, radio, mission
    return _MODELS[dialect]


def fly(
    dialect: str, turn: float, speed: float, params: dict[str, float], param2: float = 0.0, hold: float = 0.0
) -> np.ndarray:
    """The horizontal track (metres east, north) of takeoff, A, W, B on that dialect; ``hold`` seconds at W."""
    model, radio, mission = model_of(dialect)
    model.params.values = {**DEFAULTS[dialect], **params}
    model.cruise_speed = speed
    radio.sent.clear()
    wps = corner(turn, speed)
    mission[:] = [item(0, int(mav.MAV_CMD_NAV_TAKEOFF), 0.0, 0.0, ALT)]
    mission += [
        item(i + 1, int(mav.MAV_CMD_NAV_WAYPOINT), *p, ALT, param1=hold if i == 1 else 0.0, param2=param2)
        for i, p in enumerate(wps)
    ]
    if dialect == "ardupilot":
        mission.insert(0, item(0, int(mav.MAV_CMD_NAV_WAYPOINT), 0.0, 0.0, 0.0))  # index 0 is home
        mission[1:] = [replace(it, seq=it.seq + 1) for it in mission[1:]]
    assert model.start() == mav.MAV_RESULT_ACCEPTED
    for _ in range(20000):
        model.step(model.step_s)
        if model.state.finished:
            break
    assert model.state.finished, "the mission ends"
    reached = [m.seq for m in radio.sent if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [it.seq for it in mission[model.first_item :]], "every item reached, in order"
    track = np.array([(e, n) for _, e, n, _ in model.track])
    assert np.hypot(*(track[-1] - wps[2])) < 0.06, "at rest on the last waypoint"
    return track


def cut_and_overshoot(track: np.ndarray, turn: float, speed: float) -> tuple[float, float]:
    """Closest pass to W, and the farthest the track goes outside the wedge between the legs."""
    _, w, _ = corner(turn, speed)
    th = math.radians(turn)
    back, on = np.array([-1.0, 0.0]), np.array([math.cos(th), math.sin(th)])
    p = track - w
    # the closest pass over the segments between integration steps (a step at 15 m/s is 0.3 m long);
    # the farthest outside is at a point: the distance outside a convex wedge is convex along a segment
    cut = float(shapely.distance(shapely.linestrings(track), shapely.Point(w)))
    coeffs = np.linalg.solve(np.column_stack([back, on]), p.T).T
    inside = (coeffs >= 0).all(axis=1)

    def to_ray(u: np.ndarray) -> np.ndarray:
        return np.hypot(*(p - np.clip(p @ u, 0, None)[:, None] * u).T)

    outside = np.where(inside, 0.0, np.minimum(to_ray(back), to_ray(on)))
    return cut, float(outside.max())


def px4_cut_bound(turn: float, radius: float) -> float:
    """Where the pursuit of PX4's L1 point, from R before W, crosses the corner's bisector (W at 0)."""
    th = math.radians(turn)
    ox, oy = math.cos(th), math.sin(th)  # the new leg's direction
    bx, by = 25.0 * ox, 25.0 * oy
    nx, ny = -oy, ox - 1.0  # normal to the bisector (ox - 1, oy)
    x, y, l1 = -radius, 0.0, max(radius, 5.0)
    for _ in range(200000):
        along = x * ox + y * oy
        cx, cy = along * ox, along * oy
        cross = math.hypot(cx - x, cy - y)
        ahead = math.sqrt(max(l1 * l1 - cross * cross, 0.0))
        hx, hy = cx + ahead * ox - x, cy + ahead * oy - y
        h = math.hypot(hx, hy) or 1.0
        hx, hy = hx / h, hy / h
        gx, gy = bx - x, by - y
        g = math.hypot(gx, gy)
        if hx * gx / g + hy * gy / g >= 0.98:  # no longer _isTurning: straight for B
            hx, hy = gx / g, gy / g
        nxt_x, nxt_y = x + 0.005 * hx, y + 0.005 * hy
        if (x * nx + y * ny) * (nxt_x * nx + nxt_y * ny) <= 0:
            return math.hypot(nxt_x, nxt_y)
        x, y = nxt_x, nxt_y
    raise AssertionError("the pursuit never crossed the bisector")


def fillet_cut(turn: float, radius: float) -> float:
    a = math.radians(180.0 - turn)  # interior angle
    return radius * math.tan(a / 2) * (1 / math.sin(a / 2) - 1)


@pytest.mark.parametrize("radius", RADII)
@pytest.mark.parametrize("turn", TURNS)
def test_ardupilot_turns_within_wpnav_radius_and_never_outward(turn: float, radius: float) -> None:
    for speed in SPEEDS:
        track = fly("ardupilot", turn, speed, {"WPNAV_RADIUS": radius * 100.0})
        cut, out = cut_and_overshoot(track, turn, speed)
        assert cut <= radius + AP_TOLERANCE, (speed, cut)
        assert out <= AP_TOLERANCE, (speed, out)


@pytest.mark.parametrize("radius", RADII)
@pytest.mark.parametrize("turn", TURNS)
def test_px4_turns_at_the_acceptance_radius_and_barely_outward(turn: float, radius: float) -> None:
    bound = px4_cut_bound(turn, radius)
    for speed in SPEEDS:
        track = fly("px4", turn, speed, {"NAV_ACC_RAD": radius})
        cut, out = cut_and_overshoot(track, turn, speed)
        assert cut <= bound + PX4_CUT_TOLERANCE, (speed, cut, bound)
        assert out <= PX4_OVERSHOOT, (speed, out)


def test_px4_cut_bound_is_the_pursuit_not_the_fillet() -> None:
    """The bound is geometry: past the fillet for a tight radius (the L1 circle is at least 5 m)."""
    assert px4_cut_bound(90, 2.0) > fillet_cut(90, 2.0) + 0.5
    assert px4_cut_bound(90, 10.0) < px4_cut_bound(90, 2.0) * 5  # grows slower than R once l1 = R


def test_the_cut_grows_with_the_radius() -> None:
    """A larger radius turns earlier on both: the rule, not a fixed offset, sets the corner."""
    for dialect, name, scale in (("ardupilot", "WPNAV_RADIUS", 100.0), ("px4", "NAV_ACC_RAD", 1.0)):
        small = cut_and_overshoot(fly(dialect, 90, 10.0, {name: 1.0 * scale}), 90, 10.0)[0]
        large = cut_and_overshoot(fly(dialect, 90, 10.0, {name: 10.0 * scale}), 90, 10.0)[0]
        assert large > small + 1.0, (dialect, small, large)


def test_ardupilot_ignores_param2_and_flies_wpnav_radius() -> None:
    """At 10 m/s the radius, not the speed, holds the turn back."""
    base = cut_and_overshoot(fly("ardupilot", 90, 10.0, {}), 90, 10.0)[0]
    with_param2 = cut_and_overshoot(fly("ardupilot", 90, 10.0, {}, param2=8.0), 90, 10.0)[0]
    wide = cut_and_overshoot(fly("ardupilot", 90, 10.0, {"WPNAV_RADIUS": 800.0}), 90, 10.0)[0]
    assert with_param2 == pytest.approx(base, abs=1e-9)
    assert base <= 2.0 + AP_TOLERANCE  # WPNAV_RADIUS default 200 cm
    assert wide > base + 0.5


def test_px4_flies_param2_else_nav_acc_rad() -> None:
    default = cut_and_overshoot(fly("px4", 90, 5.0, {}), 90, 5.0)[0]  # NAV_ACC_RAD 2 m
    by_item = cut_and_overshoot(fly("px4", 90, 5.0, {}, param2=8.0), 90, 5.0)[0]
    by_param = cut_and_overshoot(fly("px4", 90, 5.0, {"NAV_ACC_RAD": 8.0}), 90, 5.0)[0]
    assert by_item > default + 0.5
    assert by_item == pytest.approx(by_param, abs=1e-6)
    assert default <= px4_cut_bound(90, 2.0) + PX4_CUT_TOLERANCE


def test_px4_holds_from_inside_the_acceptance_radius_so_a_wide_one_cuts_a_held_corner() -> None:
    """navigator/mission_block.cpp counts a hold down from the moment the vehicle is inside the radius,
    braking onto the waypoint, and flies on when the time is up: on real PX4 SIH a 1 s hold at a
    90° corner at radius 10 m and 12 m/s cut it by 1.8 m. The mission builder gives held waypoints
    a radius of HOLD_RADIUS_M, inside which PX4 has all but stopped."""
    from missionplan.mission.items import HOLD_RADIUS_M

    wide = cut_and_overshoot(fly("px4", 90, 12.0, {}, param2=10.0, hold=1.0), 90, 12.0)[0]
    tight = cut_and_overshoot(fly("px4", 90, 12.0, {}, param2=HOLD_RADIUS_M, hold=1.0), 90, 12.0)[0]
    arducopter = cut_and_overshoot(fly("ardupilot", 90, 12.0, {"WPNAV_RADIUS": 1000.0}, hold=1.0), 90, 12.0)[0]
    assert wide > 1.0, f"a 1 s hold from 10 m out is not a stop: cut {wide:.2f} m"
    assert tight < 0.75, f"held inside {HOLD_RADIUS_M} m: cut {tight:.2f} m"
    assert arducopter < 0.1, "ArduCopter stops at the waypoint before its hold, whatever WPNAV_RADIUS"

"""How the emulated vehicle flies its stored mission: a point mass, like a multicopter.

It has a speed and an acceleration limit and steers at its current target. It turns toward the
next waypoint once within the acceptance radius and slows before sharp corners, so it cuts
corners: on a 90° zigzag at 5 m/s about 1.0 m (ArduPilot) and 1.2 m (PX4) inside the planned
legs, as real SITLs strayed 1.0 and 1.3 m (the default accelerations are chosen for that). RTL
climbs to the return-altitude parameter, flies straight home and lands, as both autopilots do.

It flies what the vehicle stored, so a value the autopilot dropped is not flown: ArduPilot
Copter keeps no acceptance radius in NAV_WAYPOINT and flies WPNAV_RADIUS.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from geo.frame import LocalFrame
from sitl.faults import Radio
from sitl.params import Parameters
from sitl.wire import Item, mav

ABSOLUTE_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT}


@dataclass
class FlightState:
    e: float = 0.0
    n: float = 0.0
    u: float = 0.0
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    active: bool = False
    index: int = 0  # index into the stored mission
    finished: bool = False
    speed: float = 5.0
    rtl: bool = False  # flying a commanded or failsafe RTL


@dataclass
class Leg:
    target: tuple[float, float, float]
    radius: float  # reached within this many metres
    stop: bool = False  # come to rest there (else carry the speed into the next leg)
    hold: float = 0.0  # seconds to hover once there
    corner_speed: float = 0.0
    vertical: bool = False
    holding: float = 0.0


class FlightModel:
    step_s = 0.02  # simulated seconds per integration step

    def __init__(self, radio: Radio, params: Parameters, home: tuple[float, float, float],
                 mission: Callable[[], list[Item]], *, first_item: int, cruise_speed: float,
                 climb_rate: float, max_accel: float) -> None:  # fmt: skip
        self.radio = radio
        self.params = params
        self.home = home
        self.frame = LocalFrame(home[0], home[1])
        self.mission = mission  # the vehicle's stored mission, read as it is now
        self.first_item = first_item  # ArduPilot's index 0 is home: it flies from 1
        self.cruise_speed = cruise_speed
        self.climb_rate = climb_rate
        self.max_accel = max_accel
        self.state = FlightState(speed=cruise_speed)
        self.track: list[tuple[float, float, float, float]] = []  # (sim time, e, n, u)
        self.reached: list[int] = []
        self.sim_time = 0.0
        self._legs: list[Leg] = []

    def start(self) -> int:
        """MAV_CMD_MISSION_START: the MAV_RESULT."""
        if len(self.mission()) <= self.first_item or self.state.active:
            return int(mav.MAV_RESULT_DENIED)
        self.state = FlightState(speed=self.cruise_speed, active=True, index=self.first_item)
        self._legs = self._legs_of(self.state.index)
        self.track = [(self.sim_time, 0.0, 0.0, 0.0)]
        self.reached = []
        self.send_current()
        return int(mav.MAV_RESULT_ACCEPTED)

    def return_to_launch(self) -> int:
        """A commanded (or failsafe) RTL from wherever the vehicle is."""
        if not self.state.active:
            return int(mav.MAV_RESULT_DENIED)
        self._legs = self._rtl_legs()
        self.state.rtl = True
        return int(mav.MAV_RESULT_ACCEPTED)

    def send_current(self) -> None:
        total = len(self.mission()) - self.first_item  # ArduPilot does not count home
        state = mav.MISSION_STATE_ACTIVE if self.state.active else mav.MISSION_STATE_COMPLETE
        self.radio.send(self.radio.mav.mission_current_encode(self.state.index, max(total, 0), state, 0))

    def step(self, dt: float) -> None:
        self.sim_time += dt
        f = self.state
        if not f.active or dt <= 0:
            return
        remaining = dt
        while f.active and remaining > 1e-9:
            step = min(self.step_s, remaining)
            remaining -= step
            self._integrate(step)
        self.track.append((self.sim_time, f.e, f.n, f.u))

    # ---- legs ----------------------------------------------------------------------------

    def _up(self, item: Item) -> float:
        """Metres above home: absolute frames hold altitudes above sea level."""
        return item.z - self.home[2] if item.frame in ABSOLUTE_FRAMES else item.z

    def _target(self, item: Item) -> tuple[float, float, float]:
        e, n, _ = self.frame.to_enu([[item.lat, item.lon, 0.0]])[0]
        return float(e), float(n), self._up(item)

    def _acceptance(self, item: Item) -> float:
        return float(item.param2) if item.param2 > 0 else self.params.acceptance_radius

    def _legs_of(self, index: int) -> list[Leg]:
        """The straight pieces the vehicle flies for the mission item at ``index``."""
        f = self.state
        item = self.mission()[index]
        if item.command == mav.MAV_CMD_NAV_TAKEOFF:
            return [Leg((f.e, f.n, self._up(item)), 0.05, stop=True, vertical=True)]
        if item.command == mav.MAV_CMD_NAV_WAYPOINT:
            at = self._target(item)
            stop = item.param1 > 0 or not self._next_is_waypoint(index)
            corner = self._corner_speed(index, at)
            return [Leg(at, 0.05 if stop else self._acceptance(item), stop=stop, hold=item.param1,
                        corner_speed=0.0 if stop else corner)]  # fmt: skip
        if item.command == mav.MAV_CMD_NAV_LAND:
            e, n, _ = self._target(item) if (item.x or item.y) else (f.e, f.n, 0.0)
            return [Leg((e, n, f.u), 0.05, stop=True), Leg((e, n, 0.0), 0.02, stop=True, vertical=True)]
        if item.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._rtl_legs()
        return []

    def _rtl_legs(self) -> list[Leg]:
        f = self.state
        h = max(f.u, self.params.rtl_altitude)
        return [Leg((f.e, f.n, h), 0.05, stop=True, vertical=True), Leg((0.0, 0.0, h), 0.05, stop=True),
                Leg((0.0, 0.0, 0.0), 0.02, stop=True, vertical=True)]  # fmt: skip

    def _next_is_waypoint(self, index: int) -> bool:
        for item in self.mission()[index + 1 :]:
            if item.command == mav.MAV_CMD_DO_CHANGE_SPEED:
                continue
            return bool(item.command == mav.MAV_CMD_NAV_WAYPOINT)
        return False

    def _corner_speed(self, index: int, at: tuple[float, float, float]) -> float:
        """Speed through the corner at this waypoint: full on a straight, slower the sharper the turn."""
        f = self.state
        nxt = next((it for it in self.mission()[index + 1 :] if it.command == mav.MAV_CMD_NAV_WAYPOINT), None)
        if nxt is None:
            return 0.0
        e, n, u = self._target(nxt)
        a = (at[0] - f.e, at[1] - f.n, at[2] - f.u)
        b = (e - at[0], n - at[1], u - at[2])
        na, nb = math.sqrt(sum(x * x for x in a)), math.sqrt(sum(x * x for x in b))
        if na < 1e-6 or nb < 1e-6:
            return f.speed
        cos = sum(x * y for x, y in zip(a, b, strict=True)) / (na * nb)
        return f.speed * max(0.25, (1.0 + cos) / 2.0)

    # ---- integration ---------------------------------------------------------------------

    def _integrate(self, dt: float) -> None:
        f = self.state
        if not self._legs:
            self._item_done()
            return
        leg = self._legs[0]
        if leg.holding > 0:
            leg.holding -= dt
            if leg.holding <= 0:
                self._legs.pop(0)
            return
        d = (leg.target[0] - f.e, leg.target[1] - f.n, leg.target[2] - f.u)
        dist = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if dist <= leg.radius:
            if leg.stop:  # at rest on the target (on the ground, for a landing)
                f.vel = (0.0, 0.0, 0.0)
                f.e, f.n, f.u = leg.target
            if leg.hold > 0 and leg.holding == 0.0:
                leg.holding = leg.hold
                return
            self._legs.pop(0)
            return
        cruise = self.climb_rate if leg.vertical else f.speed
        braking = math.sqrt(leg.corner_speed**2 + 2 * self.max_accel * max(0.0, dist - leg.radius))
        speed = min(cruise, max(braking, 0.3))  # never stall short of the target
        want = [x / dist * speed for x in d]
        dv = [w - v for w, v in zip(want, f.vel, strict=True)]
        norm = math.sqrt(sum(x * x for x in dv))
        limit = self.max_accel * dt
        if norm > limit:
            dv = [x * limit / norm for x in dv]
        f.vel = (f.vel[0] + dv[0], f.vel[1] + dv[1], f.vel[2] + dv[2])
        f.e += f.vel[0] * dt
        f.n += f.vel[1] * dt
        f.u = max(0.0, f.u + f.vel[2] * dt)

    def _item_done(self) -> None:
        f = self.state
        if f.rtl:
            f.active, f.finished = False, True
            self.send_current()
            return
        mission = self.mission()
        item = mission[f.index]
        if item.command == mav.MAV_CMD_DO_CHANGE_SPEED:
            f.speed = item.param2 if item.param2 > 0 else f.speed
        elif item.command in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND,
                              mav.MAV_CMD_NAV_RETURN_TO_LAUNCH):  # fmt: skip
            self.reached.append(item.seq)
            self.radio.send(self.radio.mav.mission_item_reached_encode(item.seq))
        f.index += 1
        if f.index >= len(mission):
            f.active, f.finished, f.index = False, True, 0
        else:
            self._legs = self._legs_of(f.index)
        self.send_current()

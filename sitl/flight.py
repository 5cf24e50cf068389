"""How the emulated vehicle flies its stored mission, like a multicopter of each autopilot.

Through a waypoint it does not stop at, each dialect follows its autopilot's rule (``sitl.cornering``
has them, from PX4's PositionSmoothing / TrajectoryConstraints / TrajMath and ArduPilot's
AC_WPNav / SCurve): PX4 slows so the turn fits a circle tangent to both legs at the acceptance
radius, switches to the next waypoint within that radius and steers at the L1 point on the new
leg; ArduPilot blends the next leg's profile into this one's deceleration only while the turn's
mid point stays within WPNAV_RADIUS of the waypoint. Neither overshoots outward (PX4 by at most
~0.13 m, chasing the L1 point). On a 40 m, 90° zigzag at 5 m/s (default radii, 2 m) the track
strays about 1.1 m (PX4) and 1.25 m (ArduPilot) from the legs, passing 1.35 and 1.8 m from the
corner; the real SITLs strayed 1.3 and 1.0 m. Waypoint legs accelerate at MPC_ACC_HOR or
WPNAV_ACCEL; takeoff, landing and RTL are a point mass at ``max_accel`` steering at its target.
RTL climbs to the return-altitude parameter, flies straight home and lands, as both autopilots do.
A failsafe (``take_over``, the fence's breach action from ``sitl.geofence``) first stops the vehicle at
the mode's deceleration, then holds there, lands there or returns; the mission no longer advances.
The mode flown is ``FlightState.mode`` (the emulator's HEARTBEAT custom_mode).

It flies what the vehicle stored, so a value the autopilot dropped is not flown: ArduPilot
Copter keeps no acceptance radius in NAV_WAYPOINT and flies WPNAV_RADIUS; PX4 flies the item's
param2, or NAV_ACC_RAD when that is 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sitl.cornering import ArduPilotTrack, Px4Guidance, Px4Limits, Vec
from sitl.faults import Radio
from sitl.frame import EnuFrame
from sitl.params import Parameters
from sitl.wire import Item, mav

ABSOLUTE_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT}
MISSION_MODES = ("AUTO", "MISSION")  # ArduCopter's and PX4's name of the mode that flies the mission
HOLD_MODES = ("BRAKE", "LOITER")  # stop and hover where it is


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
    mode: str = ""  # the autopilot's mode: "" before any flight, then AUTO / MISSION, RTL, BRAKE ...


@dataclass
class Leg:
    target: tuple[float, float, float]
    radius: float  # reached within this many metres
    stop: bool = False  # come to rest there (else carry the speed into the next leg)
    hold: float = 0.0  # seconds to hover once there
    vertical: bool = False
    holding: float = 0.0
    waypoint: bool = False  # flown by the dialect's corner rule (sitl.cornering)
    origin: Vec = (0.0, 0.0, 0.0)  # the waypoint before (where the leg starts)
    following: Vec | None = None  # the next waypoint, when the vehicle flies on through this one
    accept: float = 0.0  # the waypoint's acceptance radius (PX4's _target_acceptance_radius)
    # PX4 (navigator/mission_block.cpp): the hold counts down from the moment the vehicle is inside
    # the acceptance radius; it keeps braking onto the waypoint meanwhile (mission.cpp's
    # brake_for_hold leaves the triplet's next invalid) and flies on from wherever it is at the end
    hold_inside: bool = False
    brake: float = 0.0  # a failsafe's stop: decelerate at this many m/s² to rest, then fly what follows


class FlightModel:
    step_s = 0.02  # simulated seconds per integration step

    def __init__(
        self,
        radio: Radio,
        params: Parameters,
        home: tuple[float, float, float],
        mission: Callable[[], list[Item]],
        *,
        first_item: int,
        cruise_speed: float,
        climb_rate: float,
        max_accel: float,
        ground: Callable[[float, float], float] | None = None,
    ) -> None:
        self.radio = radio
        self.params = params
        self.home = home
        self.frame = EnuFrame(home[0], home[1])
        self.mission = mission  # the vehicle's stored mission, read as it is now
        self.first_item = first_item  # ArduPilot's index 0 is home: it flies from 1
        self.cruise_speed = cruise_speed
        self.climb_rate = climb_rate
        self.max_accel = max_accel
        self.ground = ground  # the world's ground, metres above home at (e, n); None: flat at home's level
        self.state = FlightState(speed=cruise_speed)
        # (sim time, e, n, u) after every integration step of a flight: the track as simulated, however
        # fast the clock runs (the GLOBAL_POSITION_INT stream samples it at the telemetry rate only)
        self.track: list[tuple[float, float, float, float]] = []
        self.reached: list[int] = []
        self.sim_time = 0.0
        self._legs: list[Leg] = []
        self._track = ArduPilotTrack(0.0, 0.0)  # ArduPilot: the legs AC_WPNav blends
        self._guidance: Px4Guidance | None = None  # PX4: PositionSmoothing's turn state
        self._last_waypoint: Vec | None = None  # where the previous waypoint leg ended
        self._after_brake: Callable[[], list[Leg]] | None = None  # a failsafe's legs from where it stopped
        # called after every integration step with (sim time, e, n, u): the fence check (sitl.geofence)
        self.monitor: Callable[[float, float, float, float], None] | None = None

    def start(self) -> int:
        """MAV_CMD_MISSION_START: the MAV_RESULT."""
        if len(self.mission()) <= self.first_item or self.state.active:
            return int(mav.MAV_RESULT_DENIED)
        mode = MISSION_MODES[0] if self.params.dialect == "ardupilot" else MISSION_MODES[1]
        self.state = FlightState(speed=self.cruise_speed, active=True, index=self.first_item, mode=mode)
        self._track, self._guidance, self._last_waypoint = ArduPilotTrack(0.0, 0.0), None, None
        self._after_brake = None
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
        self.state.rtl, self.state.mode = True, "RTL"
        return int(mav.MAV_RESULT_ACCEPTED)

    def take_over(self, mode: str, decel: float) -> None:
        """A failsafe switches to ``mode`` wherever the vehicle is: it stops at ``decel`` m/s², then holds
        (BRAKE, LOITER), lands (LAND) or returns (RTL) from there; TERMINATION drops it where it is."""
        f = self.state
        if not f.active or f.mode == mode:  # set_mode to the mode it is in changes nothing
            return
        f.mode, f.rtl = mode, mode == "RTL"
        if mode == "TERMINATION":  # motors off: it falls (the fall itself is not modelled)
            f.u, f.vel = self._floor(f.e, f.n), (0.0, 0.0, 0.0)
            f.active, f.finished = False, True
            self._legs = []
            self.send_current()
            return

        def after() -> list[Leg]:
            here = (f.e, f.n, f.u)
            if mode in HOLD_MODES:
                return [Leg(here, 0.05, stop=True, hold=math.inf)]
            if mode == "LAND":
                return [Leg((f.e, f.n, self._floor(f.e, f.n)), 0.02, stop=True, vertical=True)]
            return self._rtl_legs()

        self._after_brake = after
        self._legs = [Leg((f.e, f.n, f.u), 0.0, stop=True, brake=max(decel, 0.1))]

    def landing(self) -> bool:
        """Landing or landed (ArduCopter's is_landing_or_landed): LAND, or a vertical leg down to the ground."""
        f = self.state
        if not f.active or f.mode == "LAND":
            return True
        leg = self._legs[0] if self._legs else None
        return leg is not None and leg.vertical and leg.target[2] <= self._floor(leg.target[0], leg.target[1]) < f.u

    def send_current(self) -> None:
        total = len(self.mission()) - self.first_item  # ArduPilot does not count home
        state = mav.MISSION_STATE_ACTIVE if self.state.active else mav.MISSION_STATE_COMPLETE
        self.radio.send(self.radio.mav.mission_current_encode(self.state.index, max(total, 0), state, 0))

    def step(self, dt: float) -> None:
        """Advance the clock by ``dt`` simulated seconds, in integration steps of at most ``step_s``."""
        f = self.state
        if not f.active or dt <= 0:
            self.sim_time += max(dt, 0.0)
            return
        end = self.sim_time + dt
        while f.active and end - self.sim_time > 1e-9:
            step = min(self.step_s, end - self.sim_time)
            self._integrate(step)
            self.sim_time += step
            self.track.append((self.sim_time, f.e, f.n, f.u))
            if self.monitor is not None and f.active:
                self.monitor(self.sim_time, f.e, f.n, f.u)
        self.sim_time = end

    # ---- legs ----------------------------------------------------------------------------

    def _up(self, item: Item) -> float:
        """Metres above home: absolute frames hold altitudes above sea level."""
        return item.z - self.home[2] if item.frame in ABSOLUTE_FRAMES else item.z

    def _target(self, item: Item) -> tuple[float, float, float]:
        e, n, _ = self.frame.to_enu(item.lat, item.lon)
        return e, n, self._up(item)

    def _acceptance(self, item: Item) -> float:
        """PX4: the item's param2, else NAV_ACC_RAD. Copter: always WPNAV_RADIUS (AC_WPNav never reads the item)."""
        if self.params.dialect == "ardupilot":
            return self.params.acceptance_radius
        return float(item.param2) if item.param2 > 0 else self.params.acceptance_radius

    def _legs_of(self, index: int) -> list[Leg]:
        """The straight pieces the vehicle flies for the mission item at ``index``."""
        f = self.state
        item = self.mission()[index]
        if item.command == mav.MAV_CMD_NAV_TAKEOFF:
            return [Leg((f.e, f.n, self._up(item)), 0.05, stop=True, vertical=True)]
        if item.command == mav.MAV_CMD_NAV_WAYPOINT:
            return [self._waypoint_leg(index, item)]
        if item.command == mav.MAV_CMD_NAV_LAND:
            e, n, _ = self._target(item) if (item.x or item.y) else (f.e, f.n, 0.0)
            return [Leg((e, n, f.u), 0.05, stop=True), Leg((e, n, self._floor(e, n)), 0.02, stop=True, vertical=True)]
        if item.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._rtl_legs()
        return []

    def _waypoint_leg(self, index: int, item: Item) -> Leg:
        f = self.state
        at = self._target(item)
        stop = item.param1 > 0 or not self._next_is_waypoint(index)
        following = None if stop else self._following(index)
        origin = self._last_waypoint if self._last_waypoint is not None else (f.e, f.n, f.u)
        radius = self._acceptance(item)
        if self.params.dialect == "ardupilot":
            corner = self.params.values["WPNAV_ACCEL_C"] / 100.0 or 2.0 * self.params.waypoint_accel
            self._track.radius, self._track.corner_accel = radius, corner
            self._track.fly_to((f.e, f.n, f.u), at, following, f.speed, self.params.waypoint_accel)
        hold_inside = self.params.dialect == "px4" and item.param1 > 0
        reached = radius if hold_inside or not stop else 0.05
        return Leg(
            at,
            reached,
            stop=stop,
            hold=item.param1,
            waypoint=True,
            origin=origin,
            following=following,
            accept=radius,
            hold_inside=hold_inside,
        )

    def _rtl_legs(self) -> list[Leg]:
        f = self.state
        h = max(f.u, self.params.rtl_altitude)
        return [
            Leg((f.e, f.n, h), 0.05, stop=True, vertical=True),
            Leg((0.0, 0.0, h), 0.05, stop=True),
            Leg((0.0, 0.0, 0.0), 0.02, stop=True, vertical=True),
        ]

    def _next_is_waypoint(self, index: int) -> bool:
        for item in self.mission()[index + 1 :]:
            if item.command == mav.MAV_CMD_DO_CHANGE_SPEED:
                continue
            return bool(item.command == mav.MAV_CMD_NAV_WAYPOINT)
        return False

    def _following(self, index: int) -> Vec | None:
        nxt = next((it for it in self.mission()[index + 1 :] if it.command == mav.MAV_CMD_NAV_WAYPOINT), None)
        return None if nxt is None else self._target(nxt)

    # ---- integration ---------------------------------------------------------------------

    def _integrate(self, dt: float) -> None:
        f = self.state
        if not self._legs:
            self._item_done()
            return
        leg = self._legs[0]
        if leg.brake > 0:
            self._brake(leg, dt)
            return
        if leg.holding > 0:
            leg.holding -= dt
            if leg.hold_inside:  # PX4: still braking onto the waypoint while the hold runs
                here = math.dist(leg.target, (f.e, f.n, f.u))
                want = self._px4_velocity(leg, here) if here > 0.05 else (0.0, 0.0, 0.0)
                self._accelerate(want, self.params.waypoint_accel, dt)
            if leg.holding <= 0:
                self._last_waypoint = leg.target
                self._legs.pop(0)
            return
        d = (leg.target[0] - f.e, leg.target[1] - f.n, leg.target[2] - f.u)
        dist = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if leg.waypoint and self.params.dialect == "ardupilot":
            if self._fly_ardupilot(dt):
                self._arrive(leg)
            return
        if dist <= leg.radius:
            self._arrive(leg)
            return
        if leg.waypoint:
            want = self._px4_velocity(leg, dist)
            self._accelerate(want, self.params.waypoint_accel, dt)
            return
        cruise = self.climb_rate if leg.vertical else f.speed
        braking = math.sqrt(2 * self.max_accel * max(0.0, dist - leg.radius))
        speed = min(cruise, max(braking, 0.3))  # never stall short of the target
        self._accelerate((d[0] / dist * speed, d[1] / dist * speed, d[2] / dist * speed), self.max_accel, dt)

    def _brake(self, leg: Leg, dt: float) -> None:
        """Decelerate to rest at the leg's rate; then the failsafe's own legs, from where it stopped."""
        f = self.state
        speed = math.sqrt(sum(v * v for v in f.vel))
        if speed > leg.brake * dt:
            self._accelerate((0.0, 0.0, 0.0), leg.brake, dt)
            return
        f.vel = (0.0, 0.0, 0.0)
        self._legs.pop(0)
        if self._after_brake is not None:
            self._legs = self._after_brake()
            self._after_brake = None

    def _arrive(self, leg: Leg) -> None:
        f = self.state
        if leg.stop and not leg.hold_inside:  # at rest on the target (on the ground, for a landing)
            f.vel = (0.0, 0.0, 0.0)
            f.e, f.n, f.u = leg.target
        self._last_waypoint = leg.target if leg.waypoint else None
        if leg.hold > 0 and leg.holding == 0.0:
            leg.holding = leg.hold
            return
        self._legs.pop(0)

    def _floor(self, e: float, n: float) -> float:
        """Where the vehicle stands on the ground (a landing stops there, as the land detector does)."""
        return 0.0 if self.ground is None else float(self.ground(e, n))

    def _accelerate(self, want: Vec, accel: float, dt: float) -> None:
        """Steer the point mass toward the velocity ``want``, at most ``accel``."""
        f = self.state
        dv = [w - v for w, v in zip(want, f.vel, strict=True)]
        norm = math.sqrt(sum(x * x for x in dv))
        limit = accel * dt
        if norm > limit:
            dv = [x * limit / norm for x in dv]
        f.vel = (f.vel[0] + dv[0], f.vel[1] + dv[1], f.vel[2] + dv[2])
        f.e += f.vel[0] * dt
        f.n += f.vel[1] * dt
        f.u = max(self._floor(f.e, f.n), f.u + f.vel[2] * dt)

    def _px4_velocity(self, leg: Leg, dist: float) -> Vec:
        """PositionSmoothing's velocity setpoint for the triplet (origin, target, following)."""
        f = self.state
        v = self.params.values
        limits = Px4Limits(v["MPC_ACC_HOR"], v["MPC_JERK_AUTO"], v["MPC_XY_TRAJ_P"], f.speed)
        if self._guidance is None:
            self._guidance = Px4Guidance(limits)
        self._guidance.lim = limits
        want = self._guidance.velocity((f.e, f.n, f.u), f.vel, leg.origin, leg.target, leg.following, leg.accept)
        speed = math.sqrt(sum(x * x for x in want))
        if leg.stop and speed < 0.3:  # never stall short of the target
            d = (leg.target[0] - f.e, leg.target[1] - f.n, leg.target[2] - f.u)
            want = (d[0] / dist * 0.3, d[1] / dist * 0.3, d[2] / dist * 0.3)
        return want

    def _fly_ardupilot(self, dt: float) -> bool:
        """The vehicle on AC_WPNav's target; True once this waypoint is passed (half way round the corner)."""
        f = self.state
        pos, vel, finished = self._track.advance(dt)
        f.e, f.n, f.u = pos[0], pos[1], max(self._floor(pos[0], pos[1]), pos[2])
        f.vel = vel
        return finished

    def _item_done(self) -> None:
        f = self.state
        if f.rtl or f.mode not in MISSION_MODES:  # a commanded or failsafe mode has done its job
            f.active, f.finished = False, True
            self.send_current()
            return
        mission = self.mission()
        item = mission[f.index]
        if item.command == mav.MAV_CMD_DO_CHANGE_SPEED:
            f.speed = item.param2 if item.param2 > 0 else f.speed
        elif item.command in (
            mav.MAV_CMD_NAV_WAYPOINT,
            mav.MAV_CMD_NAV_TAKEOFF,
            mav.MAV_CMD_NAV_LAND,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        ):
            self.reached.append(item.seq)
            self.radio.send(self.radio.mav.mission_item_reached_encode(item.seq))
        f.index += 1
        if f.index >= len(mission):
            f.active, f.finished, f.index = False, True, 0
        else:
            self._legs = self._legs_of(f.index)
        self.send_current()

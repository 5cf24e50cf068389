"""When the vehicle is where: a mission's timeline, estimated from its plan and the autopilot's kinematics.

The mission ``workflow.sequence.mission_for`` builds from a plan is flown as: a vertical take-off at home to
the first waypoint's altitude, each leg in a straight line, a stop (and a hover) at the waypoints it holds at,
the end action (a vertical landing at the goal, the autopilot's RTL, or a hover). ``timeline`` times that
flight piece by piece with the limits each autopilot applies in its mission mode, read from its source:

- A leg: a trapezoidal speed profile along the line, capped so that its horizontal speed stays under the
  cruise speed and its vertical speed under the climb or descent speed (ArduPilot's ``kinematic_limit``
  in ``AP_Math/control.cpp``; PX4's PositionSmoothing limits xy and z apart), at the horizontal
  acceleration. Both autopilots shape it with a jerk limit (PX4 MPC_JERK_AUTO; ArduPilot WPNAV_JERK and its
  SCurve): a speed change dv under jerk j and acceleration a takes dv/a + a/j (2 sqrt(dv/j) when short),
  and covers what a constant acceleration of dv over that time covers, so the trapezoid is flown at that
  effective acceleration (exact for a full speed change, slightly slow for partial ones).
- Through a waypoint it does not stop at, as ``sitl.cornering`` writes each autopilot's rule: PX4 keeps
  the speed of a circle tangent to both legs at the acceptance radius, ``sqrt(MPC_XY_TRAJ_P * MPC_ACC_HOR *
  R * tan(alpha / 2))`` (TrajMath ``computeMaxSpeedInWaypoint``; alpha the interior angle), and reports the
  waypoint reached on entering its radius R; ArduPilot starts the next leg's profile during this one's
  deceleration, ``T = min(deceleration, next acceleration, sqrt(4 R / (a sin(theta / 2))))`` seconds early
  (the longest overlap whose mid-turn point stays within WPNAV_RADIUS: both legs are then ``a T^2 / 8`` from
  the corner, ``theta`` the heading change) and reports it half way through the turn. Without a known
  autopilot every waypoint is a full stop, the slowest of both.
- Take-off and landing: a point mass at the vertical acceleration toward the autopilot's speed at that
  height (PX4 climbs at MPC_TKO_SPEED below MPC_LAND_ALT1 and lands at MPC_LAND_SPEED below MPC_LAND_ALT2,
  interpolating up to MPC_Z_VEL_MAX_DN at MPC_LAND_ALT1; ArduCopter climbs at WPNAV_SPEED_UP and lands at
  LAND_SPEED below LAND_ALT_LOW, LAND_SPEED_HIGH or WPNAV_SPEED_DN above it).

Left out: the spool-up and the land detector (a second or two at each end), the position controller's lag
behind its setpoint, wind. ``TOLERANCE`` says how far the estimate may be from the flight: measured against
the emulator (``sitl.flight``) and both real SITLs (tests/test_timing.py, tests/test_real_sitl_timing.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from missionplan.mission.items import HOLD_RADIUS_M

FloatArray = npt.NDArray[np.float64]


class Timed(Protocol):
    """What a timeline reads of a plan: a ``planning.pipeline.PlanResult``, or a route read back from its
    document (``traffic.route.PlannedRoute``). A ``terrain`` attribute (a PlanResult's DEM) is used if there."""

    @property
    def waypoints(self) -> FloatArray: ...  # (N, 3) ENU metres, home at the origin, altitudes above home

    @property
    def stops(self) -> list[int]: ...  # where it holds (a round trip's goal)


# PX4 multicopter defaults, SI units: src/modules/mc_pos_control/multicopter_autonomous_params.c (MPC_XY_CRUISE,
# MPC_ACC_HOR, MPC_JERK_AUTO, MPC_XY_TRAJ_P, MPC_Z_V_AUTO_UP/DN), multicopter_position_control_limits_params.c
# (MPC_Z_VEL_MAX_DN), multicopter_altitude_mode_params.c (MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX),
# multicopter_takeoff_land_params.c (MPC_TKO_*, MPC_LAND_*), navigator (NAV_ACC_RAD 10 m, but
# ROMFS rc.mc_defaults sets 2 m on every multicopter; RTL_RETURN_ALT 30 m), commander_params.c (COM_SPOOLUP_TIME)
# and multicopter_position_control_gain_params.c (MPC_Z_VEL_P_ACC, which sets the take-off ramp's start)
PX4_DEFAULTS: dict[str, float] = {
    "MPC_XY_CRUISE": 5.0,
    "MPC_ACC_HOR": 3.0,
    "MPC_JERK_AUTO": 4.0,
    "MPC_XY_TRAJ_P": 0.5,
    "MPC_Z_V_AUTO_UP": 3.0,
    "MPC_Z_V_AUTO_DN": 1.5,
    "MPC_Z_VEL_MAX_DN": 1.5,
    "MPC_ACC_UP_MAX": 4.0,
    "MPC_ACC_DOWN_MAX": 3.0,
    "MPC_TKO_SPEED": 1.5,
    "MPC_TKO_RAMP_T": 3.0,
    "MPC_LAND_SPEED": 0.7,
    "MPC_LAND_ALT1": 10.0,
    "MPC_LAND_ALT2": 5.0,
    "NAV_ACC_RAD": 2.0,
    "RTL_RETURN_ALT": 30.0,
    "COM_SPOOLUP_TIME": 1.0,
    "MPC_Z_VEL_P_ACC": 4.0,
}
# ArduCopter defaults in its own units: libraries/AC_WPNav/AC_WPNav.cpp (WPNAV_SPEED 1000 cm/s, WPNAV_ACCEL
# 250 cm/s/s, WPNAV_JERK 1 m/s/s/s, WPNAV_ACCEL_C 0 = twice WPNAV_ACCEL, WPNAV_SPEED_UP 250 and _DN 150 cm/s,
# WPNAV_ACCEL_Z 100 cm/s/s, WPNAV_RADIUS 200 cm), ArduCopter/config.h and Parameters.cpp (LAND_SPEED 50 cm/s,
# LAND_SPEED_HIGH 0 = WPNAV_SPEED_DN, LAND_ALT_LOW 1000 cm, RTL_ALT 1500 cm, TKOFF_SLEW_TIME 2 s), AP_Motors
# (MOT_SPOOL_TIME 0.5 s)
ARDUPILOT_DEFAULTS: dict[str, float] = {
    "WPNAV_SPEED": 1000.0,
    "WPNAV_ACCEL": 250.0,
    "WPNAV_JERK": 1.0,
    "WPNAV_ACCEL_C": 0.0,
    "WPNAV_SPEED_UP": 250.0,
    "WPNAV_SPEED_DN": 150.0,
    "WPNAV_ACCEL_Z": 100.0,
    "WPNAV_RADIUS": 200.0,
    "LAND_SPEED": 50.0,
    "LAND_SPEED_HIGH": 0.0,
    "LAND_ALT_LOW": 1000.0,
    "RTL_ALT": 1500.0,
    "MOT_SPOOL_TIME": 0.5,
    "TKOFF_SLEW_TIME": 2.0,
}
CORNERING = ("px4", "ardupilot", "stop")
SAMPLE_S = 0.25  # the timeline's points are at most this far apart in time (position() interpolates them)
ARRIVED_M = 0.05  # a take-off or landing ends this close to its altitude (as the autopilots' own checks)
CRAWL_MPS = 0.3  # the slowest a vertical approach is flown, so that it ends


@dataclass(frozen=True)
class Tolerance:
    """How far a flown time may be from the estimate: ``constant_s + fraction * t``."""

    fraction: float
    constant_s: float

    def __call__(self, t: float | FloatArray) -> float | FloatArray:
        return (
            self.constant_s + self.fraction * np.abs(t)
            if isinstance(t, np.ndarray)
            else self.constant_s + self.fraction * abs(t)
        )


# The stated uncertainty of an estimate: 10% of the elapsed time plus 3 s for ArduCopter, 25% plus 3 s for PX4
# and for an autopilot not known. Measured (the tests print the figures): on the emulator within 3% + 1 s over
# 3-12 m/s, straight, zigzag, city and round trips; on the real SITLs (the example city at 5 and 10 m/s) the
# vehicles were always late, never early: ArduCopter by up to 3.4 s (8.7% of the elapsed time), PX4 by up to
# 6.9 s (21% of it, at 10 m/s, where it corners slower than its setpoints promise).
TOLERANCE = Tolerance(fraction=0.10, constant_s=3.0)
PX4_TOLERANCE = Tolerance(fraction=0.25, constant_s=3.0)


@dataclass(frozen=True)
class Kinematics:
    """The limits a multicopter flies its mission with, SI units."""

    speed: float  # cruise, m/s horizontal (PX4 MPC_XY_CRUISE, ArduCopter WPNAV_SPEED; a mission's DO_CHANGE_SPEED)
    accel: float  # horizontal m/s² on waypoint legs (MPC_ACC_HOR, WPNAV_ACCEL)
    climb: float  # m/s up between waypoints and above the take-off's slow part (MPC_Z_V_AUTO_UP, WPNAV_SPEED_UP)
    descent: float  # m/s down between waypoints (MPC_Z_V_AUTO_DN, WPNAV_SPEED_DN)
    jerk: float = math.inf  # horizontal m/s³ (MPC_JERK_AUTO, WPNAV_JERK); inf: a plain trapezoid
    accel_z: float = 1.0  # vertical m/s² (MPC_ACC_DOWN_MAX, the lower of PX4's two; WPNAV_ACCEL_Z)
    takeoff_speed: float = 2.5  # m/s up while below takeoff_slow_alt (PX4 MPC_TKO_SPEED)
    takeoff_slow_alt: float = 0.0  # m (PX4 MPC_LAND_ALT1: the take-off climbs slowly below it)
    takeoff_accel: float = 1.0  # m/s² up while below takeoff_slow_alt (PX4 MPC_TKO_SPEED / MPC_TKO_RAMP_T)
    land_speed: float = 0.5  # m/s down below land_alt_low (MPC_LAND_SPEED, LAND_SPEED)
    land_speed_high: float = 1.5  # m/s down above land_alt_high (MPC_Z_VEL_MAX_DN, LAND_SPEED_HIGH or WPNAV_SPEED_DN)
    land_alt_high: float = 10.0  # m above the ground (MPC_LAND_ALT1, LAND_ALT_LOW)
    land_alt_low: float = 10.0  # m above the ground (MPC_LAND_ALT2; ArduCopter: LAND_ALT_LOW, a step)
    acceptance_radius: float = 2.0  # m (NAV_ACC_RAD or the item's, WPNAV_RADIUS)
    corner_accel: float = 1.5  # m/s² through a turn (MPC_XY_TRAJ_P * MPC_ACC_HOR; WPNAV_ACCEL_C or 2 WPNAV_ACCEL)
    cornering: str = "stop"  # through a waypoint it does not stop at: "px4", "ardupilot", or "stop" (conservative)
    return_alt: float = 30.0  # the RTL's altitude, m above home (RTL_RETURN_ALT, RTL_ALT)
    # PX4: how near a waypoint it stops at (the goal) it is reported reached, m: NAV_ACC_RAD
    # (mission_block.cpp takes the item's radius); the emulator waits until it is 0.05 m from it
    stop_radius: float = 2.0
    # seconds from the take-off command to the climb: PX4 spools up (COM_SPOOLUP_TIME) and starts its take-off
    # ramp at g / MPC_Z_VEL_P_ACC downwards (TakeoffHandling); ArduCopter spools up (MOT_SPOOL_TIME) and slews
    # the throttle over TKOFF_SLEW_TIME until it detects the lift-off (both measured on the real SITLs)
    start_delay: float = 0.0
    tolerance: Tolerance = PX4_TOLERANCE  # how far the real vehicle may be from the estimate (see TOLERANCE)

    def __post_init__(self) -> None:
        for name in ("speed", "accel", "climb", "descent", "accel_z", "takeoff_speed", "takeoff_accel"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"Kinematics.{name} must be positive, got {value!r}")
        if self.cornering not in CORNERING:
            raise ValueError(f"cornering must be one of {CORNERING}, not {self.cornering!r}")

    @classmethod
    def of(
        cls, dialect: str | None, speed: float | None = None, params: Mapping[str, float] | None = None
    ) -> Kinematics:
        """The autopilot's defaults (``PX4_DEFAULTS``, ``ARDUPILOT_DEFAULTS``: each from its source, in its
        units) overridden by ``params`` read from the vehicle (the same names and units), and ``speed``
        (--speed, the mission's DO_CHANGE_SPEED) for the cruise. Another autopilot (``None``, generic): the
        slower of the two defaults wherever they differ, and a full stop at every waypoint."""
        if dialect == "px4":
            p = {**PX4_DEFAULTS, **(params or {})}
            ramp_start, ramp_time = 9.80665 / max(p["MPC_Z_VEL_P_ACC"], 0.01), max(p["MPC_TKO_RAMP_T"], 1e-3)
            return cls(
                speed=float(speed or p["MPC_XY_CRUISE"]),
                accel=p["MPC_ACC_HOR"],
                climb=p["MPC_Z_V_AUTO_UP"],
                descent=p["MPC_Z_V_AUTO_DN"],
                jerk=p["MPC_JERK_AUTO"] if p["MPC_JERK_AUTO"] > 0 else math.inf,
                accel_z=min(p["MPC_ACC_UP_MAX"], p["MPC_ACC_DOWN_MAX"]),
                takeoff_speed=p["MPC_TKO_SPEED"],
                takeoff_slow_alt=p["MPC_LAND_ALT1"],
                # TakeoffHandling: the upward speed limit ramps from -ramp_start to MPC_TKO_SPEED over MPC_TKO_RAMP_T
                takeoff_accel=min(p["MPC_ACC_UP_MAX"], (ramp_start + p["MPC_TKO_SPEED"]) / ramp_time),
                start_delay=p["COM_SPOOLUP_TIME"] + ramp_time * ramp_start / (ramp_start + p["MPC_TKO_SPEED"]),
                land_speed=p["MPC_LAND_SPEED"],
                land_speed_high=p["MPC_Z_VEL_MAX_DN"],
                land_alt_high=max(p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]),
                land_alt_low=p["MPC_LAND_ALT2"],
                acceptance_radius=p["NAV_ACC_RAD"],
                stop_radius=p["NAV_ACC_RAD"],
                corner_accel=p["MPC_XY_TRAJ_P"] * p["MPC_ACC_HOR"],
                cornering="px4",
                return_alt=p["RTL_RETURN_ALT"],
            )
        if dialect == "ardupilot":
            p = {**ARDUPILOT_DEFAULTS, **(params or {})}
            accel = p["WPNAV_ACCEL"] / 100.0
            return cls(
                speed=float(speed or p["WPNAV_SPEED"] / 100.0),
                accel=accel,
                climb=p["WPNAV_SPEED_UP"] / 100.0,
                descent=p["WPNAV_SPEED_DN"] / 100.0,
                jerk=p["WPNAV_JERK"] if p["WPNAV_JERK"] > 0 else math.inf,
                accel_z=p["WPNAV_ACCEL_Z"] / 100.0,
                takeoff_speed=p["WPNAV_SPEED_UP"] / 100.0,
                takeoff_slow_alt=0.0,
                takeoff_accel=p["WPNAV_ACCEL_Z"] / 100.0,
                start_delay=p["MOT_SPOOL_TIME"] + p["TKOFF_SLEW_TIME"],
                land_speed=abs(p["LAND_SPEED"]) / 100.0,
                land_speed_high=(p["LAND_SPEED_HIGH"] or p["WPNAV_SPEED_DN"]) / 100.0,
                land_alt_high=max(p["LAND_ALT_LOW"], 100.0) / 100.0,  # Mode::land_run_vertical_control: at least 1 m
                land_alt_low=max(p["LAND_ALT_LOW"], 100.0) / 100.0,
                acceptance_radius=p["WPNAV_RADIUS"] / 100.0,
                corner_accel=(p["WPNAV_ACCEL_C"] / 100.0) or 2.0 * accel,
                cornering="ardupilot",
                return_alt=p["RTL_ALT"] / 100.0,
                tolerance=TOLERANCE,
            )
        px4, ardupilot = cls.of("px4", speed), cls.of("ardupilot", speed)
        return cls(
            speed=float(speed or min(px4.speed, ardupilot.speed)),
            accel=min(px4.accel, ardupilot.accel),
            climb=min(px4.climb, ardupilot.climb),
            descent=min(px4.descent, ardupilot.descent),
            jerk=min(px4.jerk, ardupilot.jerk),
            accel_z=min(px4.accel_z, ardupilot.accel_z),
            takeoff_speed=min(px4.takeoff_speed, ardupilot.takeoff_speed),
            takeoff_slow_alt=px4.takeoff_slow_alt,
            takeoff_accel=min(px4.takeoff_accel, ardupilot.takeoff_accel),
            land_speed=min(px4.land_speed, ardupilot.land_speed),
            land_speed_high=min(px4.land_speed_high, ardupilot.land_speed_high),
            land_alt_high=max(px4.land_alt_high, ardupilot.land_alt_high),
            land_alt_low=max(px4.land_alt_low, ardupilot.land_alt_low),
            acceptance_radius=max(px4.acceptance_radius, ardupilot.acceptance_radius),
            cornering="stop",
            return_alt=max(px4.return_alt, ardupilot.return_alt),
            start_delay=max(px4.start_delay, ardupilot.start_delay),
        )

    def landing_speed(self, above_ground: float) -> float:
        """The descent speed of a landing at this height above the ground (PX4 interpolates between its
        two altitudes, ``FlightTaskAuto::_prepareLandSetpoints``; ArduCopter steps at LAND_ALT_LOW)."""
        if above_ground >= self.land_alt_high:
            return self.land_speed_high
        if above_ground <= self.land_alt_low or self.land_alt_high <= self.land_alt_low:
            return self.land_speed
        k = (above_ground - self.land_alt_low) / (self.land_alt_high - self.land_alt_low)
        return self.land_speed + k * (self.land_speed_high - self.land_speed)


@dataclass(frozen=True)
class Timeline:
    """A mission's flight in time, seconds after the departure (arming and the take-off command)."""

    points: FloatArray  # (M, 3) ENU: home on the ground, each waypoint (0: the take-off's top), the end point
    times: FloatArray  # (M,) when each point is reached (a waypoint: on arrival, as ``waypoint_times``)
    waypoint_times: FloatArray  # (N,) arrival at each plan waypoint (PX4: entering its radius when it flies on)
    holds: FloatArray  # (N,) seconds hovered at each
    tolerance: Tolerance = TOLERANCE
    # the flight sampled at most SAMPLE_S apart (speed-up, corners, holds), for ``position``
    track_times: FloatArray | None = None
    track_points: FloatArray | None = None

    def uncertainty(self, t: float | FloatArray) -> float | FloatArray:
        """Seconds either side of an estimated time ``t`` within which the vehicle really gets there."""
        return self.tolerance(t)

    @property
    def reached_times(self) -> FloatArray:
        """When the autopilot reports each waypoint (MISSION_ITEM_REACHED): after its hold, if any."""
        return self.waypoint_times + self.holds

    @property
    def duration(self) -> float:
        """Until the end action is done: on the ground (or, ending with ``none``, leaving the goal)."""
        return float(self.times[-1])

    @property
    def landing_time(self) -> float:
        return self.duration

    def position(self, t: float | npt.ArrayLike) -> FloatArray:
        """ENU at time(s) ``t``: on the ground at home before 0, at the end point after the end."""
        ts = np.asarray(t, float)
        times = self.times if self.track_times is None else self.track_times
        points = self.points if self.track_points is None else self.track_points
        out = np.stack([np.interp(ts, times, points[:, k]) for k in range(3)], axis=-1)
        return np.asarray(out, float)


# ---- the pieces -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Profile:
    """Distance along a leg of ``length`` from speed ``v0`` to ``v1``, at most ``vmax``, at ``accel``:
    accelerate, cruise, decelerate (a trapezoid; a triangle when the leg is too short to cruise)."""

    length: float
    v0: float
    v1: float
    vmax: float
    accel: float

    @property
    def peak(self) -> float:
        a, v0, v1 = self.accel, self.v0, self.v1
        return min(self.vmax, math.sqrt(max(0.0, a * self.length + 0.5 * (v0 * v0 + v1 * v1))))

    def _phases(self) -> tuple[float, float, float, float, float]:
        """(t accelerating, t cruising, t decelerating, distance accelerating, distance cruising)."""
        a, vp = self.accel, self.peak
        t1, t3 = max(vp - self.v0, 0.0) / a, max(vp - self.v1, 0.0) / a
        d1 = (vp * vp - self.v0 * self.v0) / (2 * a)
        d3 = (vp * vp - self.v1 * self.v1) / (2 * a)
        d2 = max(self.length - d1 - d3, 0.0)
        return t1, d2 / vp if vp > 0 else 0.0, t3, d1, d2

    @property
    def duration(self) -> float:
        t1, t2, t3, _, _ = self._phases()
        return t1 + t2 + t3

    @property
    def decel_time(self) -> float:
        return self._phases()[2]

    @property
    def accel_time(self) -> float:
        return self._phases()[0]

    def distance(self, t: float) -> float:
        """Distance covered after ``t`` seconds."""
        a, vp, v0 = self.accel, self.peak, self.v0
        t1, t2, t3, d1, d2 = self._phases()
        t = min(max(t, 0.0), t1 + t2 + t3)
        if t <= t1:
            return v0 * t + 0.5 * a * t * t
        if t <= t1 + t2:
            return d1 + vp * (t - t1)
        u = t - t1 - t2
        return min(self.length, d1 + d2 + vp * u - 0.5 * a * u * u)

    def time_at(self, s: float) -> float:
        """When ``s`` metres are covered."""
        a, vp, v0 = self.accel, self.peak, self.v0
        t1, t2, _, d1, d2 = self._phases()
        s = min(max(s, 0.0), self.length)
        if s <= d1:
            return (-v0 + math.sqrt(v0 * v0 + 2 * a * s)) / a
        if s <= d1 + d2:
            return t1 + (s - d1) / vp
        left = s - d1 - d2
        return t1 + t2 + (vp - math.sqrt(max(vp * vp - 2 * a * left, 0.0))) / a


class Px4Profile:
    """A PX4 leg along its line, integrated over distance: the speed at each point is the least of the cap,
    what the effective acceleration reaches from ``v0``, and what PX4 brakes to ``v1`` with
    (TrajMath ``computeMaxSpeedFromDistance``: ``0.5 (-b + sqrt(b^2 + 8 a d + 4 v1^2))``, ``b = 4 a^2 / j``, the
    jerk's delay; it creeps onto a waypoint it stops at). Same interface as ``Profile``."""

    def __init__(
        self, length: float, v0: float, v1: float, vmax: float, accel: float, brake: float, jerk: float
    ) -> None:
        self.length = length
        count = max(2, math.ceil(length / 0.02) + 1)
        s = np.linspace(0.0, length, count)
        b = 4.0 * brake * brake / jerk if math.isfinite(jerk) else 0.0
        d = length - s
        braking = 0.5 * (-b + np.sqrt(b * b + 8.0 * brake * d + 4.0 * v1 * v1))
        speed = np.minimum(np.minimum(vmax, np.sqrt(v0 * v0 + 2.0 * accel * s)), np.maximum(braking, v1))
        speed = np.maximum(speed, CRAWL_MPS)  # the controller never stalls short of its target
        mid = 0.5 * (speed[1:] + speed[:-1])
        self._s = s
        self._t = np.concatenate([[0.0], np.cumsum(np.diff(s) / mid)])

    @property
    def duration(self) -> float:
        return float(self._t[-1])

    def distance(self, t: float) -> float:
        return float(np.interp(t, self._t, self._s))

    def time_at(self, s: float) -> float:
        return float(np.interp(s, self._s, self._t))


def effective_accel(accel: float, jerk: float, change: float) -> float:
    """The constant acceleration that changes speed by ``change`` in the time a jerk-limited profile takes
    (``change / accel + accel / jerk``, or ``2 sqrt(change / jerk)`` when it never reaches ``accel``), and so
    covers the same distance (its speed is symmetric about the mean)."""
    if not math.isfinite(jerk) or change <= 0:
        return accel
    duration = change / accel + accel / jerk if change >= accel * accel / jerk else 2.0 * math.sqrt(change / jerk)
    return change / duration


def vertical(
    h0: float, h1: float, cap: Callable[[float], float], accel: Callable[[float], float], dt: float = 0.01
) -> list[tuple[float, float]]:
    """(time, height) of a climb or descent from rest to rest: a point mass at most ``accel(h)``, steering
    toward ``cap(h)`` but slow enough to stop at ``h1``, never under ``CRAWL_MPS`` (as the emulator does)."""
    out = [(0.0, h0)]
    sign = 1.0 if h1 >= h0 else -1.0
    h, v, t = h0, 0.0, 0.0
    while sign * (h1 - h) > ARRIVED_M and t < 3600.0:
        a = accel(h)
        remaining = sign * (h1 - h) - ARRIVED_M
        want = min(cap(h), max(math.sqrt(2 * a * max(remaining, 0.0)), CRAWL_MPS))
        v += max(-a * dt, min(a * dt, want - v))
        h += sign * v * dt
        t += dt
        out.append((t, h))
    out[-1] = (t, h1)
    return out


def _leg_cap(direction: FloatArray, k: Kinematics) -> tuple[float, float]:
    """The speed and acceleration along a unit direction: horizontal and vertical parts under their limits."""
    horizontal, up = math.hypot(direction[0], direction[1]), float(direction[2])
    speed, accel = math.inf, math.inf
    if horizontal > 1e-9:
        speed, accel = k.speed / horizontal, k.accel / horizontal
    if abs(up) > 1e-9:
        speed = min(speed, (k.climb if up > 0 else k.descent) / abs(up))
        accel = min(accel, k.accel_z / abs(up))
    return speed, accel


def _interior_angle(before: FloatArray, at: FloatArray, after: FloatArray) -> float:
    """The angle at ``at`` between the legs (pi: straight on), as TrajectoryConstraints takes it."""
    u, w = at - before, at - after
    cos = float(np.dot(u, w) / (np.linalg.norm(u) * np.linalg.norm(w)))
    return min(math.acos(max(-1.0, min(1.0, cos))), math.pi - 1e-6)


# ---- the timeline -----------------------------------------------------------------------------


def timeline(
    result: Timed,
    kinematics: Kinematics,
    *,
    stops: Sequence[int] = (),
    holds: Mapping[int, float] | None = None,
    end: str = "land",
    tolerance: Tolerance | None = None,
) -> Timeline:
    """The mission's flight in time (see the module's docstring for the model).

    ``stops``: waypoint indices the vehicle comes to rest at (corner stops; a round trip's goal, in
    ``result.stops``, always is one); ``holds``: seconds hovered there (each held waypoint is a stop).
    ``end``: ``land`` at the last waypoint (also ``home`` and ``rtl``, whose way home is in the plan),
    ``rtl-direct`` (climb to the return altitude, straight home, land), or ``none`` (hover at the goal).
    """
    k = kinematics
    wps = np.asarray(result.waypoints, float)
    n = len(wps)
    if wps.ndim != 2 or wps.shape[1] != 3 or n < 1:
        raise ValueError("a timeline needs the plan's (N, 3) waypoints")
    hold = np.zeros(n)
    for i, seconds in (holds or {}).items():
        if 0 < i < n:  # item 0 is the take-off: a plan's start holds nothing
            hold[i] = max(float(seconds), 0.0)
    stop = np.zeros(n, bool)
    stop[[0, n - 1]] = True
    stop[[i for i in (*stops, *result.stops) if 0 <= i < n]] = True
    stop |= hold > 0
    ground = _ground(result)
    samples: list[tuple[float, FloatArray]] = [(0.0, np.array([wps[0, 0], wps[0, 1], ground(wps[0])]))]
    arrival = np.zeros(n)

    # the take-off: straight up from home's ground to the first waypoint's altitude
    base = ground(wps[0])
    climb = vertical(
        base,
        float(wps[0, 2]),
        lambda h: k.takeoff_speed if h - base < k.takeoff_slow_alt else k.climb,
        lambda h: k.takeoff_accel if h - base < k.takeoff_slow_alt else k.accel_z,
    )
    samples.append((k.start_delay, samples[0][1].copy()))  # on the ground until the climb starts
    _sample_vertical(samples, k.start_delay, wps[0], climb)
    arrival[0] = samples[-1][0]
    clock = arrival[0]

    if n > 1:
        clock = _legs(samples, arrival, wps, stop, hold, k, clock)

    # the end action
    last = wps[-1]
    key = [(0.0, samples[0][1]), *((float(arrival[i]), wps[i].copy()) for i in range(n))]
    clock = max(clock, float(arrival[-1] + hold[-1]))
    if end == "rtl-direct":
        top = max(float(last[2]), k.return_alt)
        up = vertical(float(last[2]), top, lambda h: k.climb, lambda h: k.accel_z)
        _sample_vertical(samples, clock, last, up)
        clock = samples[-1][0]
        home_top = np.array([wps[0, 0], wps[0, 1], top])
        at_top = np.array([last[0], last[1], top])
        key.append((clock, at_top))
        length = float(np.linalg.norm(home_top - at_top))
        if length > 1e-6:
            cap, accel = _leg_cap((home_top - at_top) / length, k)
            profile = Profile(length, 0.0, 0.0, cap, effective_accel(accel, k.jerk, min(cap, k.speed)))
            _sample_leg(samples, clock, at_top, home_top, profile, 0.0, profile.duration)
            clock += profile.duration
        key.append((clock, home_top))
        last = home_top
    if end != "none":
        floor = ground(last)
        down = vertical(float(last[2]), floor, lambda h: k.landing_speed(h - floor), lambda h: k.accel_z)
        _sample_vertical(samples, clock, last, down)
        clock = samples[-1][0]
        key.append((clock, np.array([last[0], last[1], floor])))
    else:
        key.append((clock, last.copy()))  # hovering at the goal: it leaves after its hold
    times = np.array([t for t, _ in samples])
    points = np.array([p for _, p in samples])
    keep = np.concatenate([np.diff(times) > 1e-9, [True]])  # np.interp wants increasing times
    keep[0] = True
    return Timeline(
        np.array([p for _, p in key]),
        np.maximum.accumulate(np.array([t for t, _ in key])),
        arrival,
        hold,
        tolerance or kinematics.tolerance,
        np.maximum.accumulate(times[keep]),
        points[keep],
    )


def _ground(result: Timed) -> Callable[[FloatArray], float]:
    """The ground under a point, metres above home's (flat at home's level without a DEM)."""
    terrain = getattr(result, "terrain", None)
    if terrain is None:
        return lambda p: 0.0
    return lambda p: float(np.asarray(terrain.ground.at([p[0]], [p[1]]))[0])


def _sample_vertical(
    samples: list[tuple[float, FloatArray]], start: float, at: FloatArray, profile: list[tuple[float, float]]
) -> None:
    step = max(1, round(SAMPLE_S / 0.01))
    chosen = profile[step::step] if len(profile) > step else []
    for t, h in [*chosen, profile[-1]]:
        samples.append((start + t, np.array([at[0], at[1], h])))


def _sample_leg(
    samples: list[tuple[float, FloatArray]],
    start: float,
    a: FloatArray,
    b: FloatArray,
    profile: Profile | Px4Profile,
    t_from: float,
    t_to: float,
) -> None:
    """Points along the leg a -> b between its own times ``t_from`` and ``t_to``, ``start`` its time 0."""
    direction = (b - a) / max(profile.length, 1e-9)
    count = max(1, math.ceil((t_to - t_from) / SAMPLE_S))
    for t in np.linspace(t_from, t_to, count + 1)[1:]:
        samples.append((start + float(t), a + direction * profile.distance(float(t))))


def _legs(
    samples: list[tuple[float, FloatArray]],
    arrival: FloatArray,
    wps: FloatArray,
    stop: npt.NDArray[np.bool_],
    hold: FloatArray,
    k: Kinematics,
    clock: float,
) -> float:
    """Every planned leg after the take-off; fills ``arrival``, returns the time at the goal after its hold."""
    n = len(wps)
    vec = np.diff(wps, axis=0)
    lengths = np.linalg.norm(vec, axis=1)
    caps, accels, raw_accels = [], [], []
    for d, length in zip(vec, lengths, strict=True):
        cap, accel = _leg_cap(d / length, k) if length > 1e-9 else (k.speed, k.accel)
        effective = accel
        for _ in range(4):  # the speed change a rest-to-rest profile of this leg makes, at its effective rate
            effective = effective_accel(accel, k.jerk, min(cap, math.sqrt(effective * length)))
        caps.append(cap)
        raw_accels.append(accel)
        accels.append(effective)
    passing = [0 < i < n - 1 and not stop[i] and lengths[i - 1] > 1e-9 and lengths[i] > 1e-9 for i in range(n)]
    mode = k.cornering
    radius = k.acceptance_radius
    if mode == "ardupilot":
        # every leg a profile from rest to rest; the next starts T seconds before this one ends
        profiles = [Profile(float(length), 0.0, 0.0, caps[j], accels[j]) for j, length in enumerate(lengths)]
        overlap = np.zeros(n)
        for i in range(1, n - 1):
            if passing[i]:
                turn = math.pi - _interior_angle(wps[i - 1], wps[i], wps[i + 1])
                a = min(accels[i - 1], accels[i])
                s = math.sin(turn / 2)
                fits = math.sqrt(4 * radius / (a * s)) if s > 1e-9 else math.inf
                overlap[i] = min(profiles[i - 1].decel_time, profiles[i].accel_time, fits)
        for j, leg in enumerate(profiles):
            i = j + 1
            start = clock
            _sample_leg(samples, start, wps[j], wps[i], leg, overlap[j] / 2, leg.duration - overlap[i] / 2)
            arrival[i] = start + leg.duration - overlap[i] / 2  # half way through the turn
            clock = start + leg.duration - overlap[i]
            if hold[i] > 0:
                samples.append((arrival[i] + hold[i], wps[i].copy()))
                clock = arrival[i] + hold[i]
        return max(clock, float(arrival[-1] + hold[-1]))
    # PX4 (and "stop"): the speed at each waypoint, then a profile per leg between them
    corner = np.zeros(n)
    if mode == "px4":
        for i in range(1, n - 1):
            if passing[i] and lengths[i] >= radius:  # else the waypoints overlap: PX4 stops
                alpha = _interior_angle(wps[i - 1], wps[i], wps[i + 1])
                turn = math.sqrt(max(0.0, k.corner_accel * radius * math.tan(alpha / 2)))
                corner[i] = min(turn, caps[i - 1], caps[i])
    for i in range(1, n):  # forward: no faster than it can accelerate to
        corner[i] = min(corner[i], math.sqrt(corner[i - 1] ** 2 + 2 * accels[i - 1] * lengths[i - 1]))
    for i in range(n - 2, -1, -1):  # backward: slow enough to brake for the next
        corner[i] = min(corner[i], math.sqrt(corner[i + 1] ** 2 + 2 * accels[i] * lengths[i]))
    for j in range(n - 1):
        i = j + 1
        profile: Profile | Px4Profile
        if mode == "px4":
            # accelerating: the jerk-limited effective rate; braking: TrajMath's own curve, jerk delay included
            profile = Px4Profile(
                float(lengths[j]), float(corner[j]), float(corner[i]), caps[j], accels[j], raw_accels[j], k.jerk
            )
        else:
            profile = Profile(float(lengths[j]), float(corner[j]), float(corner[i]), caps[j], accels[j])
        start = clock
        _sample_leg(samples, start, wps[j], wps[i], profile, 0.0, profile.duration)
        clock = start + profile.duration
        if corner[i] > 0:  # flying on: reported on entering the acceptance radius
            arrival[i] = start + profile.time_at(profile.length - radius)
            # it turns on the circle tangent to both legs R from the corner, not through it: that saves
            # 2 R - r (pi - alpha), r = R tan(alpha / 2), at the corner's speed
            alpha = _interior_angle(wps[j], wps[i], wps[i + 1])
            saved = 2 * radius - radius * math.tan(alpha / 2) * (math.pi - alpha)
            clock -= min(max(saved, 0.0), radius) / corner[i]
        elif mode == "px4" and hold[i] == 0:
            # a stop: reported within stop_radius, still creeping in; the next item (the landing) starts then
            arrival[i] = start + profile.time_at(profile.length - k.stop_radius)
            samples[:] = [(t, p) for t, p in samples if t < arrival[i]]
            clock = arrival[i]
            samples.append((clock, wps[i].copy()))
        elif hold[i] > 0 and mode == "px4":
            # PX4 counts the hold down from inside the item's radius (at most HOLD_RADIUS_M), creeping onto
            # the waypoint meanwhile, and flies on when it is up, from where it is (all but at rest)
            arrival[i] = start + profile.time_at(profile.length - min(radius, HOLD_RADIUS_M))
            samples[:] = [(t, p) for t, p in samples if t < arrival[i] + hold[i]]
            clock = arrival[i] + hold[i]
            samples.append((clock, wps[i].copy()))
        else:
            arrival[i] = clock
            if hold[i] > 0:
                clock += hold[i]
                samples.append((clock, wps[i].copy()))
    return clock


__all__ = [
    "ARDUPILOT_DEFAULTS",
    "PX4_DEFAULTS",
    "PX4_TOLERANCE",
    "TOLERANCE",
    "Kinematics",
    "Profile",
    "Timed",
    "Timeline",
    "Tolerance",
    "effective_accel",
    "timeline",
    "vertical",
]

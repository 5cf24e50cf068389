"""How each autopilot flies through a waypoint it does not stop at, written from its source.

PX4 multicopter (``src/lib/motion_planning/PositionSmoothing.cpp``, ``TrajectoryConstraints.hpp``,
``src/lib/mathlib/math/TrajMath.hpp``): the velocity setpoint points at the target at a speed
``computeXYSpeedFromWaypoints`` allows. The speed through the waypoint is that of a circle tangent
to both legs where they cross the acceptance radius R, at the centripetal acceleration
MPC_XY_TRAJ_P * MPC_ACC_HOR: ``computeMaxSpeedInWaypoint(alpha, a, R) = sqrt(a * R * tan(alpha / 2))``
(alpha the interior angle), and the approach brakes for it with ``computeMaxSpeedFromDistance``
(MPC_JERK_AUTO). Navigator switches to the next waypoint once within R. While the velocity points
more than about 11° away from the new target (``_isTurning``: cos < 0.98), the crossing point is
the L1 point on the new leg, ``max(R, 5 m)`` from the vehicle (``_getL1Point``), and the speed is
held at what it was before the turn (``_max_speed_previous``).

ArduPilot Copter (``libraries/AC_WPNav/AC_WPNav.cpp``, ``libraries/AP_Math/SCurve.cpp``): every leg
is a speed profile from rest to rest along its straight line; the target is the sum of the leg
being finished, this leg and the next. ``SCurve::advance_target_along_track`` starts the next leg
during this leg's deceleration, when its remaining time is no longer than the next leg's
acceleration, and only if at the turn's mid point (half the remaining time on) the target is
within ``wp_radius`` (WPNAV_RADIUS) of the waypoint, slower than both legs' speeds and its
horizontal acceleration under the corner acceleration (WPNAV_ACCEL_C, 0: twice WPNAV_ACCEL). The
waypoint counts as passed half way through the turn. Copter keeps no acceptance radius per item.

Simplified: the profiles here are trapezoids at WPNAV_ACCEL (SCurve's are jerk- and snap-limited),
PX4's trajectory is a point mass limited to MPC_ACC_HOR without its jerk limit, and ArduPilot's
vehicle is on its target (its position controller's tracking error is left out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec = tuple[float, float, float]


def _sub(a: Vec, b: Vec) -> Vec:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _add(a: Vec, b: Vec) -> Vec:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


def _scale(a: Vec, k: float) -> Vec:
    return a[0] * k, a[1] * k, a[2] * k


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm(a: Vec) -> float:
    return math.sqrt(_dot(a, a))


def _unit(a: Vec) -> Vec:
    n = _norm(a)
    return _scale(a, 1.0 / n) if n > 1e-9 else (0.0, 0.0, 0.0)


# ---- PX4 ----------------------------------------------------------------------------------


def max_speed_in_waypoint(alpha: float, accel: float, radius: float) -> float:
    """TrajMath ``computeMaxSpeedInWaypoint``: a circle tangent to both legs at ``radius`` from the corner."""
    return math.sqrt(max(0.0, accel * radius * math.tan(alpha / 2.0)))


def max_speed_from_distance(jerk: float, accel: float, distance: float, final_speed: float) -> float:
    """TrajMath ``computeMaxSpeedFromDistance``: brake to ``final_speed`` with a 2*accel/jerk delay."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * max(distance, 0.0) - final_speed * final_speed
    return max(0.5 * (-b + math.sqrt(b * b - 4.0 * c)), final_speed)


@dataclass
class Px4Limits:
    accel: float  # MPC_ACC_HOR
    jerk: float  # MPC_JERK_AUTO
    traj_p: float  # MPC_XY_TRAJ_P
    cruise: float


def px4_speed(pos: Vec, target: Vec, nxt: Vec | None, radius: float, lim: Px4Limits) -> float:
    """TrajectoryConstraints ``computeXYSpeedFromWaypoints`` over (position, target, next)."""
    exit_speed = 0.0
    at_target = 0.0
    if nxt is not None and _norm(_sub(nxt, target)) >= radius:  # else the waypoints overlap: stop
        exit_speed = min(lim.cruise, max_speed_from_distance(lim.jerk, lim.accel, _norm(_sub(nxt, target)), 0.0))
        cos = _dot(_unit(_sub(target, pos)), _unit(_sub(target, nxt)))
        alpha = min(math.acos(max(-1.0, min(1.0, cos))), math.pi - 1e-6)
        turn = max_speed_in_waypoint(alpha, lim.traj_p * lim.accel, radius)
        at_target = min(turn, exit_speed, lim.cruise)
    return min(lim.cruise, max_speed_from_distance(lim.jerk, lim.accel, _norm(_sub(pos, target)), at_target))


@dataclass
class Px4Guidance:
    """PositionSmoothing's velocity setpoint toward a target, with the L1 crossing point in turns."""

    lim: Px4Limits
    speed_before_turn: float = 0.0  # _max_speed_previous

    def turning(self, pos: Vec, vel: Vec, target: Vec, radius: float) -> bool:
        """``_isTurning``: moving, pointing over ~11° off the target, outside its radius."""
        to_target = _sub(target, pos)
        horizontal = math.hypot(vel[0], vel[1])
        return horizontal > 0.2 and _dot(_unit(vel), _unit(to_target)) < 0.98 and _norm(to_target) > radius

    def l1_point(self, pos: Vec, prev: Vec, target: Vec, radius: float) -> Vec:
        """``_getL1Point``: where a circle of max(R, 5 m) round the vehicle meets the leg prev -> target."""
        u = _unit(_sub(target, prev))
        closest = _add(prev, _scale(u, _dot(_sub(pos, prev), u)))
        crosstrack = _norm(_sub(closest, pos))
        l1 = max(radius, 5.0)
        along = math.sqrt(l1 * l1 - crosstrack * crosstrack) if l1 > crosstrack else 0.0
        return _add(closest, _scale(u, along))

    def velocity(self, pos: Vec, vel: Vec, prev: Vec, target: Vec, nxt: Vec | None, radius: float) -> Vec:
        speed = px4_speed(pos, target, nxt, radius, self.lim)
        if self.turning(pos, vel, target, radius):
            crossing = self.l1_point(pos, prev, target, radius)
            speed = min(self.speed_before_turn, speed)
        else:
            crossing = target
            self.speed_before_turn = speed
        return _scale(_unit(_sub(crossing, pos)), speed)


# ---- ArduPilot ----------------------------------------------------------------------------


@dataclass
class Profile:
    """A leg's speed along its line, from rest to rest: accelerate, cruise, decelerate (trapezoid)."""

    length: float
    speed: float
    accel: float

    def __post_init__(self) -> None:
        self.peak = min(self.speed, math.sqrt(self.accel * self.length))
        self.t_accel = self.peak / self.accel if self.accel > 0 else 0.0
        cruise = (self.length - self.peak * self.t_accel) / self.peak if self.peak > 0 else 0.0
        self.duration = 2.0 * self.t_accel + max(cruise, 0.0)

    @property
    def decel_start(self) -> float:
        return self.duration - self.t_accel

    def at(self, t: float) -> tuple[float, float, float]:
        """Distance, speed and acceleration along the leg at time ``t``."""
        t = min(max(t, 0.0), self.duration)
        a, ta, v = self.accel, self.t_accel, self.peak
        if t < ta:
            return 0.5 * a * t * t, a * t, a
        if t < self.duration - ta:
            return 0.5 * v * ta + v * (t - ta), v, 0.0
        left = self.duration - t
        return self.length - 0.5 * a * left * left, a * left, -a


@dataclass
class Segment:
    """One SCurve leg: origin, the line to its destination and the time along its profile."""

    origin: Vec
    destination: Vec
    profile: Profile
    time: float = 0.0

    @classmethod
    def between(cls, origin: Vec, destination: Vec, speed: float, accel: float) -> Segment:
        return cls(origin, destination, Profile(_norm(_sub(destination, origin)), speed, accel))

    @property
    def direction(self) -> Vec:
        return _unit(_sub(self.destination, self.origin))

    @property
    def remaining(self) -> float:
        return self.profile.duration - self.time

    def state(self, t: float) -> tuple[Vec, Vec, Vec]:
        """Offset from the origin, velocity and acceleration at time ``t``."""
        s, v, a = self.profile.at(t)
        u = self.direction
        return _scale(u, s), _scale(u, v), _scale(u, a)


class ArduPilotTrack:
    """AC_WPNav's three legs (before, this, next) and SCurve's rule for blending into the next."""

    def __init__(self, radius: float, corner_accel: float) -> None:
        self.radius = radius
        self.corner_accel = corner_accel
        self.prev: Segment | None = None
        self.this: Segment | None = None
        self.next: Segment | None = None

    def advance(self, dt: float) -> tuple[Vec, Vec, bool]:
        """``advance_target_along_track``: the target (position, velocity) and whether this leg is done."""
        this = self.this
        assert this is not None
        if self.prev is not None:
            self.prev.time = min(self.prev.time + dt, self.prev.profile.duration)
        this.time = min(this.time + dt, this.profile.duration)
        finished = this.time >= this.profile.duration
        nxt = self.next
        if nxt is not None and nxt.time == 0.0:
            if this.time >= this.profile.decel_start and this.remaining <= nxt.profile.t_accel and self._may_turn():
                nxt.time = dt
        elif nxt is not None:
            nxt.time = min(nxt.time + dt, nxt.profile.duration)
            finished = finished or nxt.time >= this.remaining  # half way through the turn
        return (*self._target(), finished)

    def _may_turn(self) -> bool:
        """The turn's mid point: within the radius, slower than both legs, under the corner acceleration."""
        this, nxt = self.this, self.next
        assert this is not None and nxt is not None
        half = this.remaining * 0.5
        p1, v1, a1 = this.state(this.time + half)
        p2, v2, a2 = nxt.state(half)
        turn_pos = _add(_sub(p1, _sub(this.destination, this.origin)), p2)
        turn_vel, turn_acc = _add(v1, v2), _add(a1, a2)
        slowest = min(this.profile.speed, nxt.profile.speed)  # get_speed_along_track: the legs' vel_max
        return (
            _norm(turn_pos) < self.radius
            and _norm(turn_vel) < slowest
            and math.hypot(turn_acc[0], turn_acc[1]) < self.corner_accel
        )

    def _target(self) -> tuple[Vec, Vec]:
        this = self.this
        assert this is not None
        pos, vel, _ = this.state(this.time)
        pos = _add(this.origin, pos)
        if self.prev is not None:  # what is left of the leg before, relative to its destination
            p, v, _ = self.prev.state(self.prev.time)
            pos = _add(pos, _sub(p, _sub(self.prev.destination, self.prev.origin)))
            vel = _add(vel, v)
        if self.next is not None and self.next.time > 0.0:
            p, v, _ = self.next.state(self.next.time)
            pos, vel = _add(pos, p), _add(vel, v)
        return pos, vel

    def fly_to(self, origin: Vec, destination: Vec, following: Vec | None, speed: float, accel: float) -> None:
        """``set_wp_destination`` (and the next destination if it is a fast waypoint)."""
        nxt = self.next
        if nxt is not None and _norm(_sub(nxt.destination, destination)) < 1e-6 and self.this is not None:
            self.prev, self.this = self.this, nxt  # the leg already blended into becomes this leg
        else:
            self.prev, self.this = None, Segment.between(origin, destination, speed, accel)
        self.next = Segment.between(destination, following, speed, accel) if following is not None else None
        if self.next is not None and self.next.profile.length < 1e-6:
            self.next = None

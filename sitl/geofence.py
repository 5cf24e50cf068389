"""The stored fence enforced in flight, as each autopilot does it (the storage is ``sitl.protocol``'s).

Geometry is in the emulator's own frame (``sitl.frame``: metres east and north of home): a polygon by
the crossing-number test both autopilots use (PX4's PNPOLY, ArduPilot's ``Polygon_outside``), a circle
by the distance to its centre. Both autopilots test lat/lon; over a fence's few hundred metres the
projection's straight edges are the same to well under a centimetre.

ArduPilot (Copter), from ArduPilot/ardupilot as stored:

- ``libraries/AC_Fence/AC_Fence.cpp``: ``update`` (a change of FENCE_ENABLE enables the fences of
  FENCE_TYPE but the floor, or none), ``enable`` (MAV_CMD_DO_FENCE_ENABLE, via GCS_Common.cpp
  ``handle_command_do_fence_enable``: 0 off, 1 on, 2 floor off; param2 a mask of types), ``present``
  and ``get_enabled_fences`` (the polygon bit counts only with a fence stored), ``check`` with
  ``check_fence_alt_max`` (FENCE_ALT_MAX, a backup fence 20 m higher for a fresh breach),
  ``check_fence_alt_min`` and ``auto_enable_fence_floor`` (FENCE_ALT_MIN, enabled once above it by
  FENCE_MARGIN, disabled while landing), ``check_fence_circle`` (FENCE_RADIUS around home, backup
  20 m further), ``check_fence_polygon``; ``record_breach`` (breach_count, breach_time, one
  FENCE_STATUS at once), ``print_fence_message`` ("Polygon fence breached"), ``get_breach_distance``.
  FENCE_TYPE bits: 1 max altitude, 2 circle around home, 4 polygons and circles, 8 min altitude.
- ``libraries/AC_Fence/AC_PolyFence_loader.cpp`` ``breached(loc)``: inside any exclusion polygon or
  circle, or outside any inclusion polygon or circle (their intersection: FENCE_OPTIONS bit 1, the
  union, is not modelled).
- ``ArduCopter/fence.cpp`` ``fence_checks_async`` (25 Hz) and ``fence_check``: only armed; a new breach
  is announced (not when landed, "Fence breach cleared" once it is over) and FENCE_ACTION taken: more
  than 100 m out (AC_FENCE_GIVE_UP_DISTANCE) LAND, else 1 RTL, 2 LAND, 3 SmartRTL or RTL, 4 BRAKE,
  5 SmartRTL or LAND. ``GCS_Common.cpp`` ``send_fence_status``: FENCE_STATUS only while a fence is
  enabled, in the EXTENDED_STATUS stream (here 1 Hz, or as MAV_CMD_SET_MESSAGE_INTERVAL asks).
  BRAKE stops at BRAKE_MODE_DECEL_RATE 7.5 m/s² (``ArduCopter/config.h``), RTL and LAND from their
  stopping point at WPNAV_ACCEL.

PX4, from PX4/PX4-Autopilot as stored:

- ``src/modules/navigator/geofence.cpp``: ``_updateFence`` with ``checkHomeRequirementsForGeofence``
  (a polygon or circle that home breaks is dropped: "Geofence invalid, doesn't contain Home
  position") and ``checkCurrentPositionRequirementsForGeofence`` (likewise the vehicle's position, when
  one is uploaded in flight with GF_ACTION set); ``isInsidePolygonOrCircle`` and
  ``checkPointAgainstPolygonCircle`` (inside every inclusion, outside every exclusion; ``insideCircle``
  is strict), ``isBelowMaxAltitude`` (GF_MAX_VER_DIST above home, when > 0), ``isCloserThanMaxDistToHome``
  (GF_MAX_HOR_DIST).
- ``src/modules/navigator/navigator_main.cpp`` ``geofence_breach_check``: every 200 ms, only with
  GF_ACTION not 0. ``src/modules/commander/HealthAndArmingChecks/checks/geofenceCheck.cpp``: the
  STATUSTEXTs ("Geofence violation: approaching or outside geofence", "... exceeding maximum altitude above
  Home", "... exceeding maximum distance to Home"). ``src/modules/commander/failsafe/failsafe.cpp``
  ``fromGfActParam``: 1 warning, 2 Hold (AUTO.LOITER), 3 RTL, 4 flight termination, 5 Land. Hold and
  the others stop first at MPC_ACC_HOR.

Not modelled: predictive breach avoidance (PX4's GF_PREDICT and ``geofence_breach_avoidance``,
ArduPilot's AC_Avoid and FENCE_MARGIN's margin breaches), SmartRTL (the emulator takes the source's
fallback, as ArduCopter does when SmartRTL cannot start), the pre-arm fence checks, disarming on a
breach while landed, PX4's GF_SOURCE and the vertical limits of a fence file. Flight termination
(PX4 GF_ACTION 4) cuts the motors: the emulated vehicle drops to the ground where it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sitl.faults import Radio
from sitl.frame import EnuFrame
from sitl.params import Parameters
from sitl.protocol import (
    CIRCLE_EXCLUSION,
    CIRCLE_INCLUSION,
    HOME_CIRCLE,
    POLYGON_INCLUSION,
    POLYGONS,
)
from sitl.wire import Item, mav

Point = tuple[float, float]

# AC_Fence.h's FENCE_TYPE bits
ALT_MAX, CIRCLE, POLYGON, ALT_MIN = 1, 2, 4, 8
ALL_FENCES = ALT_MAX | CIRCLE | POLYGON | ALT_MIN
FENCE_NAMES = ((ALT_MAX, "Max Alt"), (CIRCLE, "Circle"), (POLYGON, "Polygon"), (ALT_MIN, "Min Alt"))
BACKUP_DISTANCE_M = 20.0  # AC_FENCE_ALT_MAX/ALT_MIN/CIRCLE_RADIUS_BACKUP_DISTANCE (Copter)
GIVE_UP_DISTANCE_M = 100.0  # AC_FENCE_GIVE_UP_DISTANCE: further out than this, just land
AP_CHECK_S = 0.04  # fence_checks_async: 25 Hz
AP_BRAKE_DECEL = 7.5  # BRAKE_MODE_DECEL_RATE, 750 cm/s²
PX4_CHECK_S = 0.2  # GEOFENCE_CHECK_INTERVAL_US
FENCE_STATUS_ID = 162  # MAVLINK_MSG_ID_FENCE_STATUS
NOTICE, CRITICAL = int(mav.MAV_SEVERITY_NOTICE), int(mav.MAV_SEVERITY_CRITICAL)


# ---- geometry ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Zone:
    """One polygon or circle of the stored fence, in metres east/north of home."""

    inclusion: bool
    vertices: tuple[Point, ...] = ()  # a polygon's, in order
    center: Point = (0.0, 0.0)
    radius: float = 0.0  # a circle's (0 for a polygon)

    @property
    def circle(self) -> bool:
        return not self.vertices

    def contains(self, p: Point) -> bool:
        """Inside: strictly within a circle's radius; by the crossing number for a polygon."""
        if self.circle:
            return math.dist(p, self.center) < self.radius
        return inside_polygon(p, self.vertices)


def inside_polygon(p: Point, vertices: Sequence[Point]) -> bool:
    """PNPOLY (W. R. Franklin), as PX4's ``Geofence::insidePolygon``: an odd number of edge crossings."""
    x, y = p
    inside = False
    j = len(vertices) - 1
    for i in range(len(vertices)):
        (xi, yi), (xj, yj) = vertices[i], vertices[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


def zones(items: Sequence[Item], frame: EnuFrame) -> list[Zone]:
    """The stored fence items as zones: a polygon's first vertex says how many follow (its param1),
    as both autopilots read their storage; return points are skipped."""
    found: list[Zone] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in POLYGONS:
            count = max(1, int(it.param1))
            run = [v for v in items[i : i + count] if v.command == it.command]
            points = tuple(frame.to_enu(v.lat, v.lon)[:2] for v in run)
            if len(points) >= 3:
                found.append(Zone(it.command == POLYGON_INCLUSION, points))
            i += count
            continue
        if it.command in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION, HOME_CIRCLE):
            center = (0.0, 0.0) if it.command == HOME_CIRCLE else frame.to_enu(it.lat, it.lon)[:2]
            found.append(Zone(it.command != CIRCLE_EXCLUSION, center=center, radius=float(it.param1)))
        i += 1
    return found


def breaks(zone: Zone, p: Point) -> bool:
    """The point is where the zone forbids: outside an inclusion, inside an exclusion."""
    return zone.contains(p) != zone.inclusion


# ---- the monitor -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Breach:
    """A new breach as the vehicle saw it: sim time, where (east, north, up), what, and the mode taken."""

    t: float
    at: tuple[float, float, float]
    what: str
    mode: str | None


class FenceMonitor:
    """Checks the flown position against the stored fence at the autopilot's rate and takes its action.

    ``fence_items`` reads the stored fence as it is now; ``take_over(mode, decel)`` switches the flight
    (sitl.flight) to a failsafe mode; ``landing()`` says whether it is landing.
    """

    def __init__(
        self,
        dialect: str,
        radio: Radio,
        params: Parameters,
        frame: EnuFrame,
        fence_items: Callable[[], list[Item]],
        take_over: Callable[[str, float], None],
        landing: Callable[[], bool],
    ) -> None:
        self.dialect = dialect
        self.radio = radio
        self.params = params
        self.frame = frame
        self.fence_items = fence_items
        self.take_over = take_over
        self.landing = landing
        self.breaches: list[Breach] = []
        self.breach_count = 0  # FENCE_STATUS breach_count (PX4: counted the same way, for tests)
        self.breach_time_ms = 0
        self.breached = 0  # ArduPilot: bitmask of breached types; PX4: 1 while any check fails
        self.mode: str | None = None  # the mode the last action switched to
        self._next_check = 0.0
        self._loaded_from: list[Item] | None = None
        self._zones: list[Zone] = []
        self._last_status_ms = -10_000
        # ArduPilot's AC_Fence state
        self.enabled_fences = 0
        self._last_enable: float | None = None
        self._auto_mask = ALL_FENCES
        self._alt_max_backup = self._alt_min_backup = self._circle_backup = 0.0
        self._distance = {ALT_MAX: 0.0, ALT_MIN: 0.0, CIRCLE: 0.0}
        self._update()

    # ---- what tests and telemetry read ---------------------------------------------------------

    @property
    def enabled(self) -> bool:
        """ArduPilot: a fence type is enabled (FENCE_STATUS is sent). PX4: GF_ACTION is not 0."""
        if self.dialect == "px4":
            return int(self.params.values["GF_ACTION"]) != 0
        self._update()
        return bool(self.enabled_fences & self._present())

    def fence_status(self) -> object:
        """FENCE_STATUS as ``GCS_MAVLINK::send_fence_status`` fills it."""
        kind = mav.FENCE_BREACH_NONE
        if self.breached & ALT_MIN:
            kind = mav.FENCE_BREACH_MINALT
        if self.breached & ALT_MAX:
            kind = mav.FENCE_BREACH_MAXALT
        if self.breached & (CIRCLE | POLYGON):
            kind = mav.FENCE_BREACH_BOUNDARY
        mitigation = int(getattr(mav, "FENCE_MITIGATE_NONE", 1))  # Copter's AC_Avoid, not limiting
        return self.radio.mav.fence_status_encode(
            int(self.breached != 0), min(self.breach_count, 65535), kind, self.breach_time_ms, mitigation
        )

    # ---- commands ------------------------------------------------------------------------------

    def do_fence_enable(self, action: float, types: float) -> int:
        """MAV_CMD_DO_FENCE_ENABLE on ArduPilot: the MAV_RESULT."""
        self._update()
        fences = int(types) & 0xFF or ALL_FENCES
        if int(action) == 0:
            self._enable(False, fences)
        elif int(action) == 1:
            if not self._present() & fences:
                return int(mav.MAV_RESULT_FAILED)
            self._enable(True, fences)
        elif int(action) == 2:
            self._enable(False, ALT_MIN)
        else:
            return int(mav.MAV_RESULT_FAILED)
        return int(mav.MAV_RESULT_ACCEPTED)

    # ---- the check, each integration step --------------------------------------------------------

    def step(self, t: float, e: float, n: float, u: float) -> None:
        """Called after every integration step of an (armed) flight, at sim time ``t``."""
        if t + 1e-9 < self._next_check:
            return
        if self.dialect == "ardupilot":
            self._next_check = t + AP_CHECK_S
            self._ardupilot(t, e, n, u)
        else:
            self._next_check = t + PX4_CHECK_S
            self._px4(t, e, n, u)

    def refresh(self, at: Point | None) -> None:
        """Load a newly stored fence now (PX4 reports a zone it drops as it loads); ``at``: where the
        vehicle is when it flies, else None."""
        self._zones_now(at)

    def _zones_now(self, at: Point | None) -> list[Zone]:
        """The fence as loaded from storage; loaded again when a new one was stored."""
        items = self.fence_items()
        if items is not self._loaded_from:
            self._loaded_from = items
            self._zones = self._load(zones(items, self.frame), at)
        return self._zones

    def _load(self, found: list[Zone], at: Point | None) -> list[Zone]:
        if self.dialect != "px4":
            return found
        kept = []
        for zone in found:  # _updateFence: drop a zone that home, or the flying vehicle, already breaks
            if breaks(zone, (0.0, 0.0)):
                self.radio.status("Geofence invalid, doesn't contain Home position", CRITICAL)
            elif at is not None and self.enabled and breaks(zone, at):
                self.radio.status("Geofence invalid, doesn't contain current vehicle position", CRITICAL)
            else:
                kept.append(zone)
        return kept

    # ---- ArduPilot -----------------------------------------------------------------------------

    def _update(self) -> None:
        """AC_Fence::update: a change of FENCE_ENABLE (re)enables the configured fences but the floor."""
        value = self.params.values["FENCE_ENABLE"] if self.dialect == "ardupilot" else 0.0
        if value != self._last_enable:
            self._last_enable = value
            self._auto_mask = ALL_FENCES
            self.enabled_fences = (self._configured() & ~ALT_MIN) if value else 0

    def _configured(self) -> int:
        return int(self.params.values["FENCE_TYPE"]) & 0xFF

    def _present(self) -> int:
        mask = CIRCLE | ALT_MIN | ALT_MAX
        if self.fence_items():  # _poly_loader.total_fence_count() > 0
            mask |= POLYGON
        return self._configured() & mask

    def _enable(self, value: bool, fences: int, update_auto_mask: bool = True) -> None:
        fences &= self._configured()
        if update_auto_mask:
            self._auto_mask &= ~fences
        before = self.enabled_fences
        self.enabled_fences = (before | fences) if value else (before & ~fences)
        if not value:
            self.breached &= ~(before ^ self.enabled_fences)

    def _ardupilot(self, t: float, e: float, n: float, u: float) -> None:
        self._update()
        before = self.breached
        new = self._ardupilot_check(t, e, n, u)
        if new:
            self._ardupilot_action(t, (e, n, u), new)
        elif before and not self.breached and not self.landing():
            self.radio.status("Fence breach cleared", NOTICE)

    def _ardupilot_check(self, t: float, e: float, n: float, u: float) -> int:
        """AC_Fence::check: the bitmask of fresh breaches."""
        v = self.params.values
        self.breached &= self._configured()
        if self.landing():  # get_auto_disable_fences: the floor goes off while landing
            self._enable(False, self._auto_mask & ALT_MIN, update_auto_mask=False)
        if not self.enabled_fences and not self._configured() & ALT_MIN:
            return 0
        active = self.enabled_fences & self._present()
        new = 0
        alt_max, alt_min = float(v["FENCE_ALT_MAX"]), float(v.get("FENCE_ALT_MIN", -10.0))
        if active & ALT_MAX:
            if u >= alt_max:
                self._distance[ALT_MAX] = u - alt_max
                if not self.breached & ALT_MAX or (self._alt_max_backup and u >= self._alt_max_backup):
                    new |= self._record(t, ALT_MAX)
                    self._alt_max_backup = u + BACKUP_DISTANCE_M
            elif self.breached & ALT_MAX:
                self.breached &= ~ALT_MAX
                self._alt_max_backup = self._distance[ALT_MAX] = 0.0
        if active & ALT_MIN:
            if u <= alt_min:
                self._distance[ALT_MIN] = alt_min - u
                if not self.breached & ALT_MIN or (self._alt_min_backup and u <= self._alt_min_backup):
                    new |= self._record(t, ALT_MIN)
                    self._alt_min_backup = u - BACKUP_DISTANCE_M
            elif self.breached & ALT_MIN:
                self.breached &= ~ALT_MIN
                self._alt_min_backup = self._distance[ALT_MIN] = 0.0
        self._auto_enable_floor(u, alt_min)
        if active & CIRCLE:
            home = math.hypot(e, n)
            radius = float(v["FENCE_RADIUS"])
            if home >= radius:
                self._distance[CIRCLE] = home - radius
                if not self.breached & CIRCLE or (self._circle_backup and home >= self._circle_backup):
                    new |= self._record(t, CIRCLE)
                    self._circle_backup = home + BACKUP_DISTANCE_M
            elif self.breached & CIRCLE:
                self.breached &= ~CIRCLE
                self._circle_backup = self._distance[CIRCLE] = 0.0
        if active & POLYGON:
            if self._polygon_breached((e, n)):
                if not self.breached & POLYGON:
                    new |= self._record(t, POLYGON)
            else:
                self.breached &= ~POLYGON
        else:
            self.breached &= ~POLYGON
        return new

    def _auto_enable_floor(self, u: float, alt_min: float) -> None:
        """auto_enable_fence_floor: the floor comes on once the vehicle is FENCE_MARGIN above it."""
        if (
            not self._configured() & ALT_MIN
            or self.enabled_fences & ALT_MIN
            or not self._auto_mask & ALT_MIN
            or not self.params.values["FENCE_ENABLE"]
            or self.landing()
        ):
            return
        if u >= alt_min + float(self.params.values["FENCE_MARGIN"]):
            self._enable(True, ALT_MIN, update_auto_mask=False)
            self.radio.status("Min Alt fence enabled (auto enable)", NOTICE)

    def _polygon_breached(self, p: Point) -> bool:
        """AC_PolyFence_loader::breached: inside an exclusion, or outside any inclusion (intersection)."""
        return any(breaks(zone, p) for zone in self._zones_now(p))

    def _record(self, t: float, fence: int) -> int:
        """record_breach: the time of the first, the count, and one FENCE_STATUS straight away."""
        now_ms = int(t * 1000)
        notify = False
        if not self.breached:
            self.breach_time_ms = now_ms
            notify = now_ms - self._last_status_ms > 1000  # "but not too often"
        self.breach_count = min(self.breach_count + 1, 65500)
        self.breached |= fence
        if notify:  # GCS_SEND_MESSAGE queues it: it goes out with the breach recorded
            self._last_status_ms = now_ms
            self.radio.send(self.fence_status())
        return fence

    def _ardupilot_action(self, t: float, at: tuple[float, float, float], new: int) -> None:
        """Copter::fence_check: announce, then FENCE_ACTION (the emulated flight is always armed)."""
        what = _names(new)
        if not self.landing():
            self.radio.status(f"{what} breached", NOTICE)
        action = int(self.params.values["FENCE_ACTION"])
        mode: str | None = None
        if action != 0:
            distance = max((self._distance[f] for f in (ALT_MAX, ALT_MIN, CIRCLE) if new & f), default=0.0)
            # beyond the give-up distance it lands; SmartRTL (3, 5) is not modelled: its fallbacks RTL, LAND
            far = distance > GIVE_UP_DISTANCE_M
            mode = "LAND" if far else {2: "LAND", 4: "BRAKE", 5: "LAND"}.get(action, "RTL")
        self._act(t, at, what, mode)

    # ---- PX4 -----------------------------------------------------------------------------------

    def _px4(self, t: float, e: float, n: float, u: float) -> None:
        """geofence_breach_check, then the failsafe on the rising edge of a violation."""
        v = self.params.values
        if int(v["GF_ACTION"]) == 0:
            self.breached = 0
            return
        max_dist = float(v["GF_MAX_HOR_DIST"]) > 1.1920929e-07 and math.hypot(e, n) >= float(v["GF_MAX_HOR_DIST"])
        max_alt = float(v["GF_MAX_VER_DIST"]) > 1.1920929e-07 and u >= float(v["GF_MAX_VER_DIST"])
        custom = any(breaks(zone, (e, n)) for zone in self._zones_now((e, n)))
        was, self.breached = self.breached, int(max_dist or max_alt or custom)
        if not self.breached or was:
            return
        self.breach_count += 1
        self.breach_time_ms = int(t * 1000)
        texts = [
            (max_dist, "Geofence violation: exceeding maximum distance to Home"),
            (max_alt, "Geofence violation: exceeding maximum altitude above Home"),
            (custom, "Geofence violation: approaching or outside geofence"),
        ]
        for _, text in filter(lambda x: x[0], texts):
            self.radio.status(text, CRITICAL)
        what = ", ".join(text.removeprefix("Geofence violation: ") for hit, text in texts if hit)
        mode = {2: "LOITER", 3: "RTL", 4: "TERMINATION", 5: "LAND"}.get(int(v["GF_ACTION"]))  # 1: warning only
        self._act(t, (e, n, u), what, mode)

    # ---- both ----------------------------------------------------------------------------------

    def _act(self, t: float, at: tuple[float, float, float], what: str, mode: str | None) -> None:
        if mode is not None:  # the flight ignores a switch to the mode it is in, as set_mode does
            if self.dialect == "ardupilot":
                decel = AP_BRAKE_DECEL if mode == "BRAKE" else self.params.waypoint_accel
            else:
                decel = self.params.values["MPC_ACC_HOR"]
            self.mode = mode
            self.take_over(mode, decel)
        self.breaches.append(Breach(t, at, what, mode))

    def reset(self) -> None:
        """A new flight (MISSION_START): the vehicle is in its mission mode again."""
        self.mode = None
        self._next_check = 0.0


def _names(fences: int) -> str:
    """AC_Fence::get_fence_names: "Polygon fence", "Max Alt and Polygon fences"."""
    names = [name for bit, name in FENCE_NAMES if fences & bit]
    text = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return text + (" fences" if len(names) > 1 else " fence")


__all__ = ["Breach", "FenceMonitor", "Zone", "breaks", "inside_polygon", "zones"]

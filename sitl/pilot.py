"""A test pilot for real autopilots: arm, fly the stored mission, steer, and record the flown track.

The tests fly what the product uploaded with this, so it shares no code with ``missionplan``:
it speaks pymavlink (``sitl.wire``) and knows each autopilot's modes from its source.

- ArduCopter (``ArduCopter/mode.h``): GUIDED 4 arms on the ground; ``MAV_CMD_MISSION_START``
  switches to AUTO and sets ``auto_armed`` (``GCS_Mavlink.cpp``), so NAV_TAKEOFF climbs without
  a throttle stick. RTL is mode 6, BRAKE 17. A fence breach (``AP_Fence``) is reported in
  FENCE_STATUS and switches the mode to RTL or LAND (``FENCE_ACTION``).
- PX4 (``px4_custom_mode.h``): main mode AUTO (4) with sub modes LOITER 3, MISSION 4, RTL 5;
  ``MAV_CMD_MISSION_START`` switches to the mission (``Commander.cpp``). A geofence breach
  (``navigator/geofence.cpp``) triggers ``GF_ACTION`` and says so in a STATUSTEXT.

Every wait is bounded in wall-clock seconds. Positions come from GLOBAL_POSITION_INT, asked for
at ``POSITION_HZ`` of the autopilot's clock (sim time on a SITL), and carry its ``time_boot_ms``.
"""

from __future__ import annotations

import functools
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sitl.wire import mav, mavutil

POSITION_HZ = 20.0
ARDUCOPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17}
PX4_AUTO = 4  # main mode AUTO; its sub modes:
PX4_SUB_MODES = {"LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
PX4_OFFBOARD = 6  # main mode: setpoints from the ground station, which navigator does not pre-screen


class PilotError(AssertionError):
    """The vehicle did not do what was asked within its time: the message says what was seen."""


@dataclass(frozen=True)
class Sample:
    t: float  # the autopilot's clock (time_boot_ms), seconds
    lat: float
    lon: float
    amsl: float  # metres above mean sea level
    rel: float  # metres above home


@dataclass
class Flight:
    """What the vehicle reported while it flew."""

    track: list[Sample] = field(default_factory=list)
    reached: list[tuple[float, int]] = field(default_factory=list)  # (autopilot time of the last sample, seq)
    modes: list[str] = field(default_factory=list)  # each mode change, in order
    texts: list[str] = field(default_factory=list)  # STATUSTEXT
    fence_breaches: int = 0  # FENCE_STATUS breach_count at its highest (ArduPilot)
    landed: bool = False

    @property
    def duration(self) -> float:
        return self.track[-1].t - self.track[0].t if len(self.track) > 1 else 0.0

    def rate_hz(self) -> float:
        """Samples a second of the autopilot's clock, over the flight."""
        return (len(self.track) - 1) / self.duration if self.duration > 0 else 0.0


class Pilot:
    """One ground-station link to a vehicle (``kind`` "ardupilot" or "px4"); ``close()`` frees it."""

    def __init__(self, url: str, kind: str, connect_timeout: float = 30.0) -> None:
        if kind not in ("ardupilot", "px4"):
            raise ValueError(f"unknown autopilot {kind!r}")
        self.kind = kind
        self.conn: Any = mavutil.mavlink_connection(url, source_system=246, source_component=190)
        heartbeat = self.conn.wait_heartbeat(timeout=connect_timeout)
        if heartbeat is None:
            raise PilotError(f"no heartbeat on {url} within {connect_timeout:g} s")
        self.target = (self.conn.target_system, self.conn.target_component or 1)
        self.flight = Flight()
        self.armed = False
        self.mode = ""
        self._acks: dict[int, int] = {}
        self._heartbeat_due = 0.0
        self._params: dict[str, float] = {}
        self.param_types: dict[str, int] = {}  # MAV_PARAM_TYPE of each parameter read
        self.home: tuple[float, float, float] | None = None
        for msg_id in (
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            mav.MAVLINK_MSG_ID_MISSION_CURRENT,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        ):
            self.set_rate(msg_id, POSITION_HZ if msg_id == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT else 5.0)
        if kind == "ardupilot":
            self.set_rate(mav.MAVLINK_MSG_ID_FENCE_STATUS, 5.0)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Pilot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- the link --------------------------------------------------------------------------

    def _take(self, msg: Any) -> None:
        """Keep what every message says about the vehicle, whoever is waiting."""
        kind = msg.get_type()
        f = self.flight
        if kind == "GLOBAL_POSITION_INT":
            f.track.append(
                Sample(
                    msg.time_boot_ms / 1000.0, msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, msg.relative_alt / 1000.0
                )
            )
        elif kind == "HEARTBEAT" and msg.get_srcSystem() == self.target[0] and msg.get_srcComponent() == 1:
            self.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = self._mode_name(msg.custom_mode)
            if mode != self.mode:
                self.mode = mode
                f.modes.append(mode)
        elif kind == "MISSION_ITEM_REACHED":
            f.reached.append((f.track[-1].t if f.track else 0.0, msg.seq))
        elif kind == "STATUSTEXT":
            f.texts.append(msg.text)
        elif kind == "FENCE_STATUS":
            f.fence_breaches = max(f.fence_breaches, msg.breach_count)
        elif kind == "EXTENDED_SYS_STATE":
            f.landed = msg.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
        elif kind == "COMMAND_ACK":
            self._acks[msg.command] = msg.result
        elif kind == "PARAM_VALUE":
            value = float(msg.param_value)
            if self.kind == "px4" and msg.param_type == mav.MAV_PARAM_TYPE_INT32:  # PX4 sends an integer's bytes
                value = float(struct.unpack("<i", struct.pack("<f", value))[0])
            self._params[msg.param_id] = value
            self.param_types[msg.param_id] = int(msg.param_type)
        elif kind == "HOME_POSITION":
            self.home = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)

    def _mode_name(self, custom_mode: int) -> str:
        if self.kind == "ardupilot":
            names = {v: k for k, v in ARDUCOPTER_MODES.items()}
            return names.get(custom_mode, f"mode {custom_mode}")
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        if main == PX4_AUTO:
            names = {v: k for k, v in PX4_SUB_MODES.items()}
            return names.get(sub, f"AUTO {sub}")
        return {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", PX4_OFFBOARD: "OFFBOARD", 8: "STABILIZED"}.get(
            main, f"mode {main}"
        )

    def pump(self, seconds: float) -> None:
        """Read and keep everything for ``seconds`` of wall time."""
        self.wait_for(lambda: False, seconds, "", raise_on_timeout=False)

    def wait_for(self, done: Callable[[], object], timeout: float, what: str, *, raise_on_timeout: bool = True) -> bool:
        deadline = time.monotonic() + timeout
        while not done():
            self._heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                if raise_on_timeout:
                    raise PilotError(
                        f"{what}: not within {timeout:g} s; modes {self.flight.modes}, armed "
                        f"{self.armed}, last texts {self.flight.texts[-5:]}"
                    )
                return False
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.5))
            if msg is not None:
                self._take(msg)
        return True

    def _heartbeat(self) -> None:
        """A ground station's HEARTBEAT each second: PX4 sends STATUSTEXT only while a GCS is
        connected (``MavlinkStreamStatustext::send``: ``is_gcs_connected()``)."""
        if time.monotonic() >= self._heartbeat_due:
            self._heartbeat_due = time.monotonic() + 1.0
            self.conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(self, command: int, *params: float, timeout: float = 3.0, tries: int = 3) -> int:
        """COMMAND_LONG, resent until acknowledged; returns MAV_RESULT."""
        values = [*params, *[0.0] * (7 - len(params))]
        for _ in range(tries):
            self._acks.pop(command, None)
            self.conn.mav.command_long_send(*self.target, command, 0, *values)
            if self.wait_for(lambda: command in self._acks, timeout, "", raise_on_timeout=False):
                return self._acks[command]
        raise PilotError(f"command {command} not acknowledged after {tries} tries")

    def set_rate(self, msg_id: int, hz: float) -> None:
        self.conn.mav.command_long_send(
            *self.target, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0
        )

    def param(self, name: str, timeout: float = 5.0) -> float:
        """A parameter's value as the vehicle reports it."""
        ask = functools.partial(self.conn.mav.param_request_read_send, *self.target, name.encode(), -1)
        return self._param_answer(name, ask, lambda: name in self._params, timeout, "not read")

    def set_param(self, name: str, value: float, timeout: float = 5.0) -> float:
        """Set a (REAL32 or ArduPilot-encoded) parameter and return the value read back."""
        real32 = mav.MAV_PARAM_TYPE_REAL32
        ask = functools.partial(self.conn.mav.param_set_send, *self.target, name.encode(), float(value), real32)
        return self._param_answer(name, ask, lambda: self._params.get(name) == value, timeout, f"not set to {value:g}")

    def _param_answer(
        self, name: str, ask: Callable[[], object], answered: Callable[[], bool], timeout: float, failure: str
    ) -> float:
        """Ask up to three times, each a third of ``timeout``, until ``answered``; the value the vehicle gave."""
        self._params.pop(name, None)
        for _ in range(3):
            ask()
            if self.wait_for(answered, timeout / 3, "", raise_on_timeout=False):
                return self._params[name]
        raise PilotError(f"parameter {name} {failure}")

    # ---- flying ----------------------------------------------------------------------------

    def set_mode(self, name: str, timeout: float = 10.0) -> None:
        if self.kind == "ardupilot":
            params = (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ARDUCOPTER_MODES[name])
        elif name == "OFFBOARD":
            params = (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_OFFBOARD)
        else:
            params = (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_AUTO, PX4_SUB_MODES[name])
        deadline = time.monotonic() + timeout
        while self.mode != name:
            self.command(mav.MAV_CMD_DO_SET_MODE, *params)
            self.wait_for(lambda: self.mode == name, 1.0, "", raise_on_timeout=False)
            if time.monotonic() > deadline:
                raise PilotError(f"mode {name} not taken (mode {self.mode}); texts {self.flight.texts[-5:]}")

    def arm(self, timeout: float = 90.0) -> None:
        """Arm once the pre-arm checks pass (GPS, EKF, home): tried every second until ``timeout``."""
        if self.kind == "ardupilot":
            self.set_mode("GUIDED", timeout)
        deadline = time.monotonic() + timeout
        while not self.armed:
            result = self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if result == mav.MAV_RESULT_ACCEPTED and self.wait_for(lambda: self.armed, 3.0, "", raise_on_timeout=False):
                return
            if time.monotonic() > deadline:
                raise PilotError(
                    f"not armed within {timeout:g} s (last result {result}); texts {self.flight.texts[-8:]}"
                )
            self.pump(1.0)

    def start_mission(self) -> None:
        result = self.command(mav.MAV_CMD_MISSION_START, 0, 0)
        if result != mav.MAV_RESULT_ACCEPTED:
            raise PilotError(f"MISSION_START refused ({result}); texts {self.flight.texts[-5:]}")

    def fly_mission(self, timeout: float = 300.0) -> Flight:
        """Arm, start the stored mission and record until the vehicle has landed and disarmed."""
        self.arm()
        self.start_mission()
        self.wait_for(lambda: self.flight.track and self.flight.track[-1].rel > 1.0, 60.0, "take-off")
        self.wait_until_disarmed(timeout)
        return self.flight

    def wait_until_disarmed(self, timeout: float = 300.0) -> None:
        self.wait_for(lambda: not self.armed, timeout, "landing and disarming")
        self.pump(0.5)  # the last positions, on the ground

    def take_off(self, alt_rel: float, timeout: float = 60.0) -> None:
        """Arm where the vehicle stands and climb to ``alt_rel`` above home (GUIDED or AUTO.TAKEOFF)."""
        self.arm()
        if self.kind == "ardupilot":
            result = self.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_rel)
        else:  # PX4 takes the take-off altitude above mean sea level
            self.conn.mav.command_long_send(
                *self.target, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
            )
            self.wait_for(lambda: self.home is not None, 10.0, "a home position")
            assert self.home is not None
            amsl = self.home[2] + alt_rel
            result = self.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, amsl)
        if result != mav.MAV_RESULT_ACCEPTED:
            raise PilotError(f"take-off refused ({result}); texts {self.flight.texts[-5:]}")
        self.wait_for(
            lambda: bool(self.flight.track) and self.flight.track[-1].rel > alt_rel - 1.0,
            timeout,
            f"climb to {alt_rel:g} m",
        )
        if self.kind == "px4":  # AUTO.TAKEOFF hands over to a hold (AUTO.LOITER) once it is up
            self.wait_for(lambda: self.mode == "LOITER", timeout, "the hold after take-off")

    def push_towards(
        self,
        lat: float,
        lon: float,
        until: Callable[[], object],
        timeout: float = 60.0,
        speed: float = 3.0,
        give_up: bool = True,
    ) -> None:
        """Fly level towards a point by velocity setpoints until ``until()`` holds. Both autopilots
        refuse a position target outside an enabled fence before flying it (ArduCopter's
        ``ModeGuided::set_destination``; PX4's navigator: "Reposition is outside geofence"), but
        not a velocity: ArduCopter takes it in GUIDED, PX4 in OFFBOARD once setpoints stream.
        Without ``give_up`` the push simply ends at ``timeout``."""
        deadline = time.monotonic() + timeout
        streamed = 0
        while not until():
            if time.monotonic() > deadline:
                if not give_up:
                    return
                raise PilotError(
                    f"pushed towards {lat:.6f}, {lon:.6f} for {timeout:g} s: nothing happened; "
                    f"modes {self.flight.modes}, texts {self.flight.texts[-5:]}"
                )
            here = self.flight.track[-1]
            north = (lat - here.lat) * 111_320.0
            east = (lon - here.lon) * 111_320.0 * math.cos(math.radians(here.lat))
            norm = max(math.hypot(north, east), 1e-6)
            mask = 0b110111000111  # velocity only
            self.conn.mav.set_position_target_local_ned_send(
                0,
                *self.target,
                mav.MAV_FRAME_LOCAL_NED,
                mask,
                0,
                0,
                0,
                speed * north / norm,
                speed * east / norm,
                0,
                0,
                0,
                0,
                0,
                0,
            )
            streamed += 1
            if streamed == 10:  # PX4 takes OFFBOARD only once setpoints arrive (COM_OF_LOSS_T)
                self.set_mode("GUIDED" if self.kind == "ardupilot" else "OFFBOARD")
            self.wait_for(until, 0.1, "", raise_on_timeout=False)

    def return_to_launch(self) -> None:
        self.set_mode("RTL")


__all__ = ["ARDUCOPTER_MODES", "POSITION_HZ", "Flight", "Pilot", "PilotError", "Sample"]

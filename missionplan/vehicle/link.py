"""A ground-station link to one vehicle over pymavlink: connect, find the autopilot, read home.

Connection strings are pymavlink's (``udp:`` / ``udpin:`` listen, ``udpout:`` send, ``tcp:``,
serial ``/dev/ttyUSB0,57600``). The link speaks MAVLink 2 (mission types, signing), sends a
GCS heartbeat once a second while it waits, and only listens to the vehicle it found.
"""

from __future__ import annotations

import contextlib
import os
import struct
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink reads it

from pymavlink import mavutil as mavutil  # re-exported: MAVLink 2 whoever imported pymavlink first

from missionplan.errors import ExitCode, MissionPlanError
from missionplan.mission import autopilots

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    # pymavlink was imported before MAVLINK20 was set: reload its dialect as MAVLink 2
    mavutil.set_dialect(mavutil.current_dialect)
mavlink = mavutil.mavlink
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER


class LinkError(MissionPlanError):
    """The vehicle could not be reached or did not answer."""

    exit_code = ExitCode.NO_VEHICLE


@dataclass(frozen=True)
class Vehicle:
    system: int
    component: int
    autopilot: int
    vehicle_type: int

    @property
    def autopilot_name(self) -> str:
        return autopilots.label(self.autopilot)


@dataclass(frozen=True)
class Home:
    lat: float
    lon: float
    alt_amsl: float
    source: str  # HOME_POSITION, or the fallback message it came from


class Link:
    def __init__(self, url: str, *, baud: int = 57600, signing_key: bytes | None = None) -> None:
        self.url = url
        try:
            # pymavlink prints its TCP retries ("[Errno 111] Connection refused sleeping") to stdout,
            # which is the --json - document's: they go to stderr with the other progress lines
            with contextlib.redirect_stdout(sys.stderr):
                self.conn: Any = mavutil.mavlink_connection(
                    url, baud=baud, source_system=GCS_SYSTEM_ID, source_component=GCS_COMPONENT_ID, autoreconnect=False
                )
        except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors...
            raise LinkError(f"cannot open {url}: {exc}") from None
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.vehicle: Vehicle | None = None
        self._last_heartbeat = 0.0

    def close(self) -> None:
        with contextlib.suppress(Exception):  # closing a dead link must not hide the real error
            self.conn.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def now(self) -> float:
        """The clock the mission protocol's timers run on (a test's fake link brings its own)."""
        return time.monotonic()

    @property
    def target(self) -> tuple[int, int]:
        if self.vehicle is None:
            raise LinkError("no vehicle found yet")
        return self.vehicle.system, self.vehicle.component

    def heartbeat(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_heartbeat >= 1.0:
            self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._last_heartbeat = now

    def recv(self, types: Iterable[str], timeout: float) -> Any:
        """The next message of one of these types from the vehicle, or None after ``timeout`` s."""
        wanted = list(types)
        deadline = time.monotonic() + timeout
        while True:
            self.heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(type=wanted, blocking=True, timeout=min(left, 0.05))
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if self.vehicle is not None and msg.get_srcSystem() != self.vehicle.system:
                continue
            return msg

    def wait_vehicle(self, timeout: float = 10.0) -> Vehicle:
        """The first autopilot that sends a HEARTBEAT (GCS and companion heartbeats are ignored)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.heartbeat()
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            if msg is None:
                continue
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                continue
            self.vehicle = Vehicle(msg.get_srcSystem(), msg.get_srcComponent(), msg.autopilot, msg.type)
            self.conn.target_system, self.conn.target_component = self.target
            return self.vehicle
        hint = ""
        if self.url.startswith("udpout:"):
            hint = (
                " (a PX4 answers only the first ground station it heard from over UDP: close the other one, "
                "or listen with udp:HOST:PORT where the vehicle sends)"
            )
        raise LinkError(f"no vehicle heartbeat on {self.url} within {timeout:g} s{hint}")

    def read_home(self, timeout: float = 5.0, warn: Any = None) -> Home:
        """HOME_POSITION, asked for with MAV_CMD_REQUEST_MESSAGE; else the vehicle's GPS position."""
        ts, tc = self.target
        deadline = time.monotonic() + timeout
        asked = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() - asked > 1.0:
                self.mav.command_long_send(
                    ts, tc, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
                )
                asked = time.monotonic()
            msg = self.recv(["HOME_POSITION"], 0.2)
            if msg is not None and (msg.latitude or msg.longitude):
                return Home(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0, "HOME_POSITION")
        msg = self.recv(["GLOBAL_POSITION_INT", "GPS_RAW_INT"], 2.0)
        if msg is not None and (msg.lat or msg.lon):
            if warn:
                warn(f"vehicle sent no HOME_POSITION; using its current {msg.get_type()} position as home")
            return Home(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, msg.get_type())
        raise LinkError("the vehicle reported no home position (HOME_POSITION) nor a GPS position")

    def read_param(self, name: str, timeout: float = 3.0) -> float | None:
        """A parameter's value (PARAM_REQUEST_READ), or None when the vehicle does not answer."""
        held = self._read_param(name, timeout)
        return None if held is None else held[0]

    def _read_param(self, name: str, timeout: float) -> tuple[float, int] | None:
        """The value and MAV_PARAM_TYPE of a parameter, decoded as the autopilot encodes it."""
        ts, tc = self.target
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.mav.param_request_read_send(ts, tc, name.encode(), -1)
            msg = self.recv(["PARAM_VALUE"], min(0.5, max(0.0, deadline - time.monotonic())))
            if msg is not None and _param_name(msg) == name:
                return self._decode(msg), int(msg.param_type)
        return None

    def set_param(self, name: str, value: float, timeout: float = 3.0) -> float:
        """Set a parameter (PARAM_SET) and return the value the vehicle reads back.

        The parameter is read first for its type: PX4 ignores a PARAM_SET of another type than
        the parameter's, and takes an integer's bytes, not its value (docs/autopilots.md)."""
        ts, tc = self.target
        deadline = time.monotonic() + timeout
        held = self._read_param(name, min(timeout / 2, 1.5))
        kind = held[1] if held is not None else mavlink.MAV_PARAM_TYPE_REAL32
        wire = _encode_param(value, kind, self._bytewise)
        answer: float | None = None
        while time.monotonic() < deadline:
            self.mav.param_set_send(ts, tc, name.encode(), wire, kind)
            resend = min(deadline, time.monotonic() + 0.5)
            while (left := resend - time.monotonic()) > 0:
                msg = self.recv(["PARAM_VALUE"], left)
                if msg is None or _param_name(msg) != name:
                    continue
                answer = self._decode(msg)
                # a late answer to the read above still carries the old value: wait for the new one
                if abs(answer - value) <= 1e-3 * max(1.0, abs(value)):
                    return answer
        if answer is not None:
            return answer  # what the vehicle holds, which the caller compares with what was asked
        raise LinkError(f"the vehicle did not confirm {name} = {value:g} within {timeout:g} s")

    @property
    def _bytewise(self) -> bool:
        return autopilots.param_bytewise(self.vehicle.autopilot if self.vehicle is not None else None)

    def _decode(self, msg: Any) -> float:
        return _decode_param(float(msg.param_value), int(msg.param_type), self._bytewise)


# MAV_PARAM_TYPE of the integers, and their struct codes
_INT_TYPES = {1: "B", 2: "b", 3: "H", 4: "h", 5: "I", 6: "i"}


def _decode_param(value: float, kind: int, bytewise: bool) -> float:
    """PARAM_VALUE's float as the parameter's value: an integer's bytes when ``bytewise``."""
    code = _INT_TYPES.get(kind)
    if not bytewise or code is None:
        return value
    raw = struct.pack("<f", value)
    return float(struct.unpack_from("<" + code, raw)[0])


def _encode_param(value: float, kind: int, bytewise: bool) -> float:
    """PARAM_SET's float for a value: an integer's bytes, zero-padded, when ``bytewise``."""
    code = _INT_TYPES.get(kind)
    if not bytewise or code is None:
        return float(value)
    raw = struct.pack("<" + code, round(value)).ljust(4, b"\x00")
    return float(struct.unpack("<f", raw)[0])


def _param_name(msg: Any) -> str:
    name = msg.param_id
    return (name.decode(errors="replace") if isinstance(name, bytes) else str(name)).rstrip("\x00")

"""A MAVLink vehicle emulator that speaks the mission protocol as real autopilots were seen to.

Two dialects, from what real ArduPilot Copter and PX4 SIH SITLs did (research notes §8):

ArduPilot: seq 0 is home (written items there are dropped; reading it gives home); asks with
MISSION_REQUEST; a wrong-sequence item gets INVALID_SEQUENCE and the upload goes on; bad items
end it with an error ACK; storage is not atomic (MISSION_COUNT cuts the mission at once, items
are written as they come); re-asks every 1 s and cancels after 8 s; frames and unused fields are
normalised on storage; a download during an upload, or an upload from another GCS, is DENIED.

PX4: no home item; asks with MISSION_REQUEST or _INT after what the GCS last used; a
wrong-sequence item is ignored; storage is atomic (a failed upload keeps the old mission) with a
new opaque_id per accepted plan; re-asks every 250 ms and gives up 5 s after the GCS's last
message with STATUSTEXT "Operation timeout" and no ACK, rejecting everything with
MAV_MISSION_ERROR until then; RTL only in frame 2; no range checks.

Both send HEARTBEAT and HOME_POSITION (also on MAV_CMD_REQUEST_MESSAGE), stream
GLOBAL_POSITION_INT, and fly the stored mission kinematically on MAV_CMD_MISSION_START, sending
MISSION_CURRENT and MISSION_ITEM_REACHED. Faults (loss, duplication, reordering, delay, a
rejected item, silence mid-upload) can be injected to test ground stations against them.
"""

from __future__ import annotations

import contextlib
import math
import random
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

from geo.frame import LocalFrame
from missionplan.mission import Cmd, Frame, MissionItem, to_e7
from missionplan.vehicle.link import mavutil  # MAVLink 2, whichever module imported pymavlink first
from missionplan.vehicle.opaque_id import with_opaque_id
from missionplan.vehicle.transfer import item_from_message

mav = mavutil.mavlink
DIALECTS = ("ardupilot", "px4")
KNOWN_COMMANDS = {int(c) for c in Cmd} | {177, 183, 184, 189, 193, 195, 197, 201, 203, 206, 2000, 2500, 2501}


@dataclass
class Faults:
    loss_in: float = 0.0  # chance that a message from the GCS is dropped
    loss_out: float = 0.0  # chance that a message to the GCS is dropped
    duplicate: float = 0.0  # chance that a message to the GCS is sent twice
    reorder: float = 0.0  # chance that a message to the GCS is held back behind the next one
    delay: float = 0.0  # seconds added to every message to the GCS
    reject_seq: int | None = None  # refuse this upload item ...
    reject_result: int = mav.MAV_MISSION_ERROR  # ... with this MAV_MISSION_RESULT
    silent_after_item: int | None = None  # stop answering the mission protocol once this item came
    seed: int = 0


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
class _Upload:
    owner: tuple[int, int]
    count: int
    mission_type: int
    expected: int = 0
    staging: list[MissionItem] = field(default_factory=list)
    last_rx: float = 0.0
    last_request: float = 0.0


class VehicleEmulator:
    """Run with ``start()`` (a thread) or ``run()``; ``stop()`` ends it."""

    def __init__(
        self,
        url: str,
        dialect: str = "px4",
        home: tuple[float, float, float] = (47.3769, 8.5417, 488.0),
        *,
        system_id: int = 1,
        component_id: int = 1,
        faults: Faults | None = None,
        speedup: float = 1.0,
        cruise_speed: float = 5.0,
        climb_rate: float = 2.5,
        max_accel: float | None = None,
        rtl_altitude: float | None = None,
        signing_key: bytes | None = None,
        sends_home: bool = True,
    ) -> None:
        if dialect not in DIALECTS:
            raise ValueError(f"dialect must be one of {DIALECTS}")
        self.url = url
        self.dialect = dialect
        self.home = home
        self.faults = faults or Faults()
        self.speedup = speedup
        self.cruise_speed = cruise_speed
        self.climb_rate = climb_rate
        # tuned so that a 90° corner at 5 m/s is cut by about what the real SITLs showed
        self.max_accel = max_accel if max_accel is not None else (8.0 if dialect == "ardupilot" else 10.0)
        self.flight_step = 0.02  # simulated seconds per integration step
        # the parameters the autopilots use for this (ArduPilot: centimetres; PX4: metres)
        self.params: dict[str, float] = (
            {"RTL_ALT": 1500.0, "WPNAV_RADIUS": 200.0} if dialect == "ardupilot"
            else {"RTL_RETURN_ALT": 30.0, "NAV_ACC_RAD": 2.0}
        )  # fmt: skip
        if rtl_altitude is not None:
            self.params["RTL_ALT" if dialect == "ardupilot" else "RTL_RETURN_ALT"] = (
                rtl_altitude * 100.0 if dialect == "ardupilot" else rtl_altitude
            )
        self._legs: list[_Leg] = []
        self.frame = LocalFrame(home[0], home[1])
        self.conn: Any = mavutil.mavlink_connection(url, source_system=system_id, source_component=component_id)
        if signing_key is not None:  # then unsigned messages, and those signed with another key, are dropped
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.rng = random.Random(self.faults.seed)
        self.sends_home = sends_home  # False: a vehicle with no HOME_POSITION (GCS must fall back to GPS)
        self._first_client: Any = None
        self.mission: list[MissionItem] = [self._home_item()] if dialect == "ardupilot" else []
        self.opaque_id = 0
        self.upload: _Upload | None = None
        self.gcs_uses_int = True  # PX4 starts in int mode (_int_mode{true}); MAVSDK relies on it
        self.silenced = False
        self.flight = FlightState(speed=cruise_speed)
        self.track: list[tuple[float, float, float, float]] = []  # (sim time, e, n, u)
        self.reached: list[int] = []
        self.received_items: list[MissionItem] = []  # every item as it arrived, for tests
        self.statustexts: list[str] = []
        self._outbox: list[tuple[float, Any]] = []
        self._held: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.sim_time = 0.0

    # ---- running -------------------------------------------------------------------------

    def start(self) -> VehicleEmulator:
        self._thread = threading.Thread(target=self.run, name=f"emulator-{self.dialect}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with contextlib.suppress(Exception):
            self.conn.close()

    def __enter__(self) -> VehicleEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def run(self) -> None:
        next_heartbeat = next_home = next_position = 0.0
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            dt, last = (now - last) * self.speedup, now
            self.sim_time += dt
            while (msg := self.conn.recv_match(blocking=False)) is not None:
                self._latch_first_client()
                if msg.get_type() != "BAD_DATA" and self.rng.random() >= self.faults.loss_in:
                    with self._lock:
                        self._handle(msg)
            with self._lock:
                self._mission_timers(now)
                self._fly(dt)
            if now >= next_heartbeat:
                self._heartbeat()
                next_heartbeat = now + 1.0
            if now >= next_home:
                self._send_home()
                next_home = now + 2.0
            if now >= next_position:
                self._send_position()
                next_position = now + max(0.1 / max(self.speedup, 1.0), 0.02)
            self._flush(now)
            time.sleep(0.002)

    def _latch_first_client(self) -> None:
        """PX4 over UDP answers only the first ground station it heard from, for its lifetime."""
        clients = getattr(self.conn, "clients", None)
        if self.dialect != "px4" or not clients:
            return
        if self._first_client is None:
            self._first_client = next(iter(clients))
        if len(clients) > 1:
            self.conn.clients = {self._first_client}

    # ---- output with faults --------------------------------------------------------------

    def _send(self, msg: Any) -> None:
        f = self.faults
        if self.rng.random() < f.loss_out:
            return
        copies = 2 if self.rng.random() < f.duplicate else 1
        for _ in range(copies):
            if self._held is None and self.rng.random() < f.reorder:
                self._held = msg
                continue
            self._outbox.append((time.monotonic() + f.delay, msg))
            if self._held is not None:
                self._outbox.append((time.monotonic() + f.delay, self._held))
                self._held = None

    def _flush(self, now: float) -> None:
        due = [m for t, m in self._outbox if t <= now]
        self._outbox = [(t, m) for t, m in self._outbox if t > now]
        for msg in due:
            with contextlib.suppress(OSError):  # no GCS address yet (udpin) or the GCS went away
                self.conn.mav.send(msg)  # no GCS address yet (udpin) or the GCS went away

    def _heartbeat(self) -> None:
        autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA if self.dialect == "ardupilot" else mav.MAV_AUTOPILOT_PX4
        state = mav.MAV_STATE_ACTIVE if self.flight.active else mav.MAV_STATE_STANDBY
        self._send(self.conn.mav.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, autopilot, 0, 0, state))

    def _send_home(self) -> None:
        if not self.sends_home:
            return
        lat, lon, alt = self.home
        q = [1.0, 0.0, 0.0, 0.0]
        self._send(self.conn.mav.home_position_encode(to_e7(lat), to_e7(lon), int(alt * 1000), 0, 0, 0, q, 0, 0, 0))

    def _send_position(self) -> None:
        lat, lon, rel = self.frame.to_lla([[self.flight.e, self.flight.n, self.flight.u]])[0]
        amsl = self.home[2] + rel
        self._send(
            self.conn.mav.global_position_int_encode(
                int(self.sim_time * 1000) & 0xFFFFFFFF,
                to_e7(lat),
                to_e7(lon),
                int(amsl * 1000),
                int(rel * 1000),
                0,
                0,
                0,
                65535,
            )
        )

    def _status(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        self.statustexts.append(text)
        self._send(self.conn.mav.statustext_encode(severity, text.encode()[:50]))

    def _ack(self, target: tuple[int, int], result: int, mission_type: int, opaque_id: int = 0) -> None:
        msg = self.conn.mav.mission_ack_encode(target[0], target[1], result, mission_type)
        self._send(with_opaque_id(msg, opaque_id) if opaque_id else msg)

    # ---- the mission protocol ------------------------------------------------------------

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind in ("MISSION_REQUEST_INT", "MISSION_ITEM_INT"):
            self.gcs_uses_int = True
        elif kind in ("MISSION_REQUEST", "MISSION_ITEM"):
            self.gcs_uses_int = False
        if self.silenced and kind.startswith("MISSION"):
            return
        handler = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_CLEAR_ALL": self._on_clear,
            "COMMAND_LONG": self._on_command,
            "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_SET": self._on_param_set,
        }.get(kind)
        if handler is not None:
            handler(msg, src)

    def _on_count(self, msg: Any, src: tuple[int, int]) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self.upload is not None:
            if self.dialect == "px4":
                self._status("WPM: REJ. CMD: Busy", mav.MAV_SEVERITY_ERROR)
                self._ack(src, mav.MAV_MISSION_ERROR, mission_type)
                return
            if src != self.upload.owner:
                self._ack(src, mav.MAV_MISSION_DENIED, mission_type)
                return
        if mission_type not in (0, 1, 2):
            result = mav.MAV_MISSION_UNSUPPORTED if self.dialect == "ardupilot" else mav.MAV_MISSION_NO_SPACE
            self._ack(src, result, mission_type)
            return
        if mission_type != 0:  # fences and rally points: accepted, not stored here
            self._ack(src, mav.MAV_MISSION_ACCEPTED, mission_type)
            return
        if msg.count == 0:
            self.mission = [self._home_item()] if self.dialect == "ardupilot" else []
            self.opaque_id += 1
            self.upload = None
            self._ack(src, mav.MAV_MISSION_ACCEPTED, 0, self._plan_id())
            return
        if self.dialect == "ardupilot":
            self.mission = self.mission[: msg.count]  # not atomic: cut at once
        now = time.monotonic()
        self.upload = _Upload(owner=src, count=int(msg.count), mission_type=mission_type, last_rx=now)
        self._request(0, now)

    def _request(self, seq: int, now: float) -> None:
        assert self.upload is not None
        self.upload.last_request = now
        ts, tc = self.upload.owner
        if self.dialect == "ardupilot" or not self.gcs_uses_int:
            self._send(self.conn.mav.mission_request_encode(ts, tc, seq, self.upload.mission_type))
        else:
            self._send(self.conn.mav.mission_request_int_encode(ts, tc, seq, self.upload.mission_type))

    def _on_item(self, msg: Any, src: tuple[int, int]) -> None:
        up = self.upload
        if up is None or src != up.owner:
            return
        now = time.monotonic()
        up.last_rx = now
        item = item_from_message(msg)
        self.received_items.append(item)
        if item.seq != up.expected:
            if self.dialect == "ardupilot":
                self._ack(src, mav.MAV_MISSION_INVALID_SEQUENCE, up.mission_type)
            return
        if self.faults.silent_after_item is not None and item.seq >= self.faults.silent_after_item:
            self.silenced = True
            return
        if self.faults.reject_seq == item.seq:
            self._fail_upload(src, self.faults.reject_result)
            return
        problem = self._check(item)
        if problem is not None:
            self._fail_upload(src, problem)
            return
        if self.dialect == "ardupilot":
            if item.seq > 0:  # seq 0 is home: whatever is written there is dropped
                stored = _as_ardupilot_stores(item)
                if item.seq < len(self.mission):
                    self.mission[item.seq] = stored
                else:
                    self.mission.append(stored)
        else:
            up.staging.append(item)
        up.expected += 1
        if up.expected < up.count:
            self._request(up.expected, now)
            return
        if self.dialect == "px4":
            self.mission = up.staging  # atomic: switch only on success
        self.opaque_id += 1
        self.upload = None
        self._ack(src, mav.MAV_MISSION_ACCEPTED, up.mission_type, self._plan_id())

    def _fail_upload(self, src: tuple[int, int], result: int) -> None:
        assert self.upload is not None
        mission_type = self.upload.mission_type
        self.upload = None
        self._ack(src, result, mission_type)

    def _check(self, item: MissionItem) -> int | None:
        """The error a real autopilot would answer for this item, or None."""
        if self.dialect == "px4":
            if item.frame in (Frame.LOCAL_NED, Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT):
                return int(mav.MAV_MISSION_UNSUPPORTED_FRAME)
            if item.command == Cmd.NAV_RETURN_TO_LAUNCH and item.frame != Frame.MISSION:
                return int(mav.MAV_MISSION_UNSUPPORTED)
            return None  # PX4 checks no ranges (latitude 95°, NaN: accepted)
        if item.command not in KNOWN_COMMANDS:
            return int(mav.MAV_MISSION_UNSUPPORTED)
        if item.frame == Frame.LOCAL_NED:
            return int(mav.MAV_MISSION_UNSUPPORTED_FRAME)
        if not math.isfinite(item.param1):
            return int(mav.MAV_MISSION_INVALID_PARAM1)
        if item.frame != Frame.MISSION:
            if abs(item.x) > 900_000_000:
                return int(mav.MAV_MISSION_INVALID_PARAM5_X)
            if abs(item.y) > 1_800_000_000:
                return int(mav.MAV_MISSION_INVALID_PARAM6_Y)
        if not math.isfinite(item.z) or abs(item.z) > 83_000:
            return int(mav.MAV_MISSION_INVALID_PARAM7)
        return None

    def _mission_timers(self, now: float) -> None:
        up = self.upload
        if up is None or self.silenced:
            return
        if self.dialect == "ardupilot":
            if now - up.last_rx > 8.0:
                self.upload = None
                self._ack(up.owner, mav.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            elif now - up.last_request > 1.0:
                self._request(up.expected, now)
        else:
            if now - up.last_rx > 5.0:
                self.upload = None
                self._status("Operation timeout", mav.MAV_SEVERITY_ERROR)
            elif now - up.last_request > 0.25:
                self._request(up.expected, now)

    def _on_request_list(self, msg: Any, src: tuple[int, int]) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self.upload is not None:
            if self.dialect == "ardupilot":
                self._ack(src, mav.MAV_MISSION_DENIED, mission_type)
            return  # PX4 ignores it while busy
        count = len(self.mission) if mission_type == 0 else 0
        msg = self.conn.mav.mission_count_encode(src[0], src[1], count, mission_type)
        self._send(with_opaque_id(msg, self._plan_id()) if self._plan_id() else msg)

    def _on_request(self, msg: Any, src: tuple[int, int]) -> None:
        if self.upload is not None:
            return
        mission_type = int(getattr(msg, "mission_type", 0))
        if mission_type != 0 or not 0 <= msg.seq < len(self.mission):
            return
        item = self.mission[msg.seq]
        if self.dialect == "ardupilot" and msg.seq == 0:
            item = self._home_item()
        integer = msg.get_type() == "MISSION_REQUEST_INT"
        if not integer and self.dialect == "ardupilot":
            self._status("got MISSION_REQUEST; use MISSION_REQUEST_INT!", mav.MAV_SEVERITY_WARNING)
        # a float MISSION_ITEM carries degrees (about 0.2 m lost), MISSION_ITEM_INT degrees x 1e7
        x, y = (item.x, item.y) if integer else (item.x / 1e7, item.y / 1e7)
        encode = self.conn.mav.mission_item_int_encode if integer else self.conn.mav.mission_item_encode
        self._send(encode(src[0], src[1], item.seq, item.frame, item.command, 0, item.autocontinue,
                          item.param1, item.param2, item.param3, item.param4, x, y, item.z, 0))  # fmt: skip

    def _on_clear(self, msg: Any, src: tuple[int, int]) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self.dialect == "ardupilot" and mission_type == mav.MAV_MISSION_TYPE_ALL:
            self._ack(src, mav.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        if self.dialect == "px4" and self.upload is not None:
            self._ack(src, mav.MAV_MISSION_ERROR, mission_type)
            return
        self.mission = [self._home_item()] if self.dialect == "ardupilot" else []
        self.opaque_id += 1
        self._ack(src, mav.MAV_MISSION_ACCEPTED, mission_type)

    def _on_command(self, msg: Any, src: tuple[int, int]) -> None:
        result = mav.MAV_RESULT_ACCEPTED
        if msg.command == mav.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == mav.MAVLINK_MSG_ID_HOME_POSITION:
            self._send_home()
        elif msg.command == mav.MAV_CMD_MISSION_START:
            result = self._start_flight()
        elif msg.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self._start_rtl()
        else:
            result = mav.MAV_RESULT_UNSUPPORTED
        self._send(self.conn.mav.command_ack_encode(msg.command, result, 0, 0, src[0], src[1]))

    def _plan_id(self) -> int:
        return self.opaque_id if self.dialect == "px4" else 0

    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.home
        return MissionItem(0, int(Frame.GLOBAL), int(Cmd.NAV_WAYPOINT), 0, 1, 0, 0, 0, 0, to_e7(lat), to_e7(lon), alt)

    # ---- parameters ----------------------------------------------------------------------

    @property
    def rtl_altitude(self) -> float:
        """The return altitude RTL climbs to, metres above home, from the dialect's parameter."""
        if self.dialect == "ardupilot":
            return self.params["RTL_ALT"] / 100.0  # centimetres
        return self.params["RTL_RETURN_ALT"]

    def _on_param_read(self, msg: Any, src: tuple[int, int]) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        names = list(self.params)
        if msg.param_index >= 0 and not name:
            name = names[msg.param_index] if msg.param_index < len(names) else ""
        if name in self.params:
            self._send_param(name)

    def _on_param_set(self, msg: Any, src: tuple[int, int]) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        if name in self.params and math.isfinite(msg.param_value):
            self.params[name] = float(msg.param_value)
            self._send_param(name)

    def _send_param(self, name: str) -> None:
        names = list(self.params)
        self._send(self.conn.mav.param_value_encode(name.encode(), self.params[name], mav.MAV_PARAM_TYPE_REAL32,
                                                    len(names), names.index(name)))  # fmt: skip

    # ---- flying ----------------------------------------------------------------------------
    #
    # A point mass with a speed and an acceleration limit, steering at its current target. It
    # turns toward the next waypoint once within the acceptance radius and slows before sharp
    # corners, so, like a multicopter, it cuts corners: on a 90° zigzag at 5 m/s about 1.0 m
    # (ArduPilot) and 1.2 m (PX4) inside the planned legs, as real SITLs strayed 1.0 and 1.3 m
    # (its default accelerations are chosen for that). RTL climbs to the
    # return-altitude parameter, flies straight home and lands, as both autopilots do.

    def _start_flight(self) -> int:
        first = 1 if self.dialect == "ardupilot" else 0
        if len(self.mission) <= first or self.flight.active:
            return int(mav.MAV_RESULT_DENIED)
        self.flight = FlightState(speed=self.cruise_speed, active=True, index=first)
        self._legs = self._legs_of(self.flight.index)
        self.track = [(self.sim_time, 0.0, 0.0, 0.0)]
        self.reached = []
        self._send_current()
        return int(mav.MAV_RESULT_ACCEPTED)

    def _start_rtl(self) -> int:
        """A failsafe or commanded RTL from wherever the vehicle is."""
        if not self.flight.active:
            return int(mav.MAV_RESULT_DENIED)
        self._legs = self._rtl_legs()
        self.flight.rtl = True
        return int(mav.MAV_RESULT_ACCEPTED)

    def _send_current(self) -> None:
        first = 1 if self.dialect == "ardupilot" else 0
        total = len(self.mission) - first
        state = mav.MISSION_STATE_ACTIVE if self.flight.active else mav.MISSION_STATE_COMPLETE
        self._send(self.conn.mav.mission_current_encode(self.flight.index, total, state, 0))

    def _target(self, item: MissionItem) -> tuple[float, float]:
        e, n, _ = self.frame.to_enu([[item.lat, item.lon, 0.0]])[0]
        return float(e), float(n)

    def _acceptance(self, item: MissionItem) -> float:
        if item.param2 > 0:
            return float(item.param2)
        return self.params["WPNAV_RADIUS"] / 100.0 if self.dialect == "ardupilot" else self.params["NAV_ACC_RAD"]

    def _legs_of(self, index: int) -> list[_Leg]:
        """The straight pieces the vehicle flies for the mission item at ``index``."""
        f = self.flight
        item = self.mission[index]
        here = (f.e, f.n, f.u)
        if item.command == Cmd.NAV_TAKEOFF:
            return [_Leg((here[0], here[1], item.z), 0.05, stop=True, vertical=True)]
        if item.command == Cmd.NAV_WAYPOINT:
            e, n = self._target(item)
            stop = item.param1 > 0 or not self._next_is_waypoint(index)
            corner = self._corner_speed(index, (e, n, item.z))
            return [_Leg((e, n, item.z), 0.05 if stop else self._acceptance(item), stop=stop, hold=item.param1,
                         corner_speed=0.0 if stop else corner)]  # fmt: skip
        if item.command == Cmd.NAV_LAND:
            e, n = self._target(item) if (item.x or item.y) else (f.e, f.n)
            return [_Leg((e, n, here[2]), 0.05, stop=True), _Leg((e, n, 0.0), 0.02, stop=True, vertical=True)]
        if item.command == Cmd.NAV_RETURN_TO_LAUNCH:
            return self._rtl_legs()
        return []

    def _rtl_legs(self) -> list[_Leg]:
        f = self.flight
        h = max(f.u, self.rtl_altitude)
        return [_Leg((f.e, f.n, h), 0.05, stop=True, vertical=True), _Leg((0.0, 0.0, h), 0.05, stop=True),
                _Leg((0.0, 0.0, 0.0), 0.02, stop=True, vertical=True)]  # fmt: skip

    def _next_is_waypoint(self, index: int) -> bool:
        for item in self.mission[index + 1 :]:
            if item.command == Cmd.DO_CHANGE_SPEED:
                continue
            return item.command == Cmd.NAV_WAYPOINT
        return False

    def _corner_speed(self, index: int, at: tuple[float, float, float]) -> float:
        """Speed through the corner at this waypoint: full on a straight, slower the sharper the turn."""
        f = self.flight
        nxt = next((it for it in self.mission[index + 1 :] if it.command == Cmd.NAV_WAYPOINT), None)
        if nxt is None:
            return 0.0
        e, n = self._target(nxt)
        a = (at[0] - f.e, at[1] - f.n, at[2] - f.u)
        b = (e - at[0], n - at[1], nxt.z - at[2])
        na, nb = math.sqrt(sum(x * x for x in a)), math.sqrt(sum(x * x for x in b))
        if na < 1e-6 or nb < 1e-6:
            return f.speed
        cos = sum(x * y for x, y in zip(a, b, strict=True)) / (na * nb)
        return f.speed * max(0.25, (1.0 + cos) / 2.0)

    def _fly(self, dt: float) -> None:
        f = self.flight
        if not f.active or dt <= 0:
            return
        remaining = dt
        while f.active and remaining > 1e-9:
            step = min(self.flight_step, remaining)
            remaining -= step
            self._integrate(step)
        self.track.append((self.sim_time, f.e, f.n, f.u))

    def _integrate(self, dt: float) -> None:
        f = self.flight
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
        want = tuple(x / dist * speed for x in d)
        dv = tuple(w - v for w, v in zip(want, f.vel, strict=True))
        norm = math.sqrt(sum(x * x for x in dv))
        limit = self.max_accel * dt
        if norm > limit:
            dv = tuple(x * limit / norm for x in dv)
        f.vel = tuple(v + x for v, x in zip(f.vel, dv, strict=True))  # type: ignore[assignment]
        f.e += f.vel[0] * dt
        f.n += f.vel[1] * dt
        f.u = max(0.0, f.u + f.vel[2] * dt)

    def _item_done(self) -> None:
        f = self.flight
        if f.rtl:
            f.active, f.finished = False, True
            self._send_current()
            return
        item = self.mission[f.index]
        if item.command == Cmd.DO_CHANGE_SPEED:
            f.speed = item.param2 if item.param2 > 0 else f.speed
        elif item.command in (Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH):
            self.reached.append(item.seq)
            self._send(self.conn.mav.mission_item_reached_encode(item.seq))
        f.index += 1
        if f.index >= len(self.mission):
            f.active, f.finished, f.index = False, True, 0
        else:
            self._legs = self._legs_of(f.index)
        self._send_current()


@dataclass
class _Leg:
    target: tuple[float, float, float]
    radius: float  # reached within this many metres
    stop: bool = False  # come to rest there (else carry the speed into the next leg)
    hold: float = 0.0  # seconds to hover once there
    corner_speed: float = 0.0
    vertical: bool = False
    holding: float = 0.0


def _as_ardupilot_stores(item: MissionItem) -> MissionItem:
    """What ArduPilot keeps of an item: its frames, whole-number waypoint params, cm altitudes."""
    frame = {
        Frame.GLOBAL_RELATIVE_ALT_INT: Frame.GLOBAL_RELATIVE_ALT,
        Frame.GLOBAL_INT: Frame.GLOBAL,
        Frame.GLOBAL_TERRAIN_ALT_INT: Frame.GLOBAL_TERRAIN_ALT,
    }.get(Frame(item.frame), Frame(item.frame))
    x, y, z = item.x, item.y, round(item.z * 100) / 100
    p1, p2, p3, p4 = item.param1, item.param2, item.param3, item.param4
    if item.command == Cmd.NAV_RETURN_TO_LAUNCH:
        frame, x, y, z = Frame.GLOBAL, 0, 0, 0.0
    if item.command == Cmd.NAV_TAKEOFF:
        x, y = 0, 0
    if item.command == Cmd.NAV_WAYPOINT:
        p1, p2 = float(max(0, min(255, int(p1)))), float(max(0, min(255, int(p2))))
    if item.command in (Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.NAV_LAND):
        p3, p4 = 0.0, 0.0
    return replace(item, frame=int(frame), current=0, x=x, y=y, z=z, param1=p1, param2=p2, param3=p3, param4=p4)

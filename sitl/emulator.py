"""A MAVLink vehicle to test against: a second opinion on how PX4 and ArduPilot take a mission.

It shares no code with missionplan: it reads pymavlink's message fields into its own item type
(``sitl.wire``) and stores each item the way the autopilot's source does, so a conversion bug
in the product shows up on read-back instead of cancelling out. The parts:

- ``sitl.ardupilot`` / ``sitl.px4``: each autopilot's mission manager, written from its source
  (their docstrings name the files and functions): what is stored, rounded, dropped, in which
  frame it comes back; the transfer state machines; PX4's storage being busy after an upload.
- ``sitl.protocol``: what both share, and the handler table that routes each message.
- ``sitl.params``: RTL altitude and acceptance radius parameters. ``sitl.flight``: the flight.
- ``sitl.geofence``: the stored fence enforced in flight, each autopilot's breach rule and action.
- ``sitl.faults``: loss, duplication, reordering, delay, refused items, silence, bad storage.

Both dialects send HEARTBEAT and HOME_POSITION (also on MAV_CMD_REQUEST_MESSAGE), stream
GLOBAL_POSITION_INT, and fly the stored mission on MAV_CMD_MISSION_START, sending
MISSION_CURRENT and MISSION_ITEM_REACHED. The HEARTBEAT carries the mode flown in custom_mode
(ArduCopter's mode number, ``ArduCopter/mode.h``; PX4's main and sub mode, ``get_px4_custom_mode`` in
``px4_custom_mode.h``), 0 before the first flight, and the armed flag while it flies. ArduPilot streams
FENCE_STATUS at 1 Hz while a fence is enabled (its EXTENDED_STATUS stream; MAV_CMD_SET_MESSAGE_INTERVAL
changes the rate) and takes MAV_CMD_DO_FENCE_ENABLE; PX4 has no FENCE_STATUS stream. Over UDP a PX4
answers only the first ground station it heard from. Messages are handled in the order they came;
while PX4's storage is busy none is, as in PX4's MAVLink receiver blocked on a dataman read.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from sitl.ardupilot import ArduPilotMissions
from sitl.faults import Faults, Radio
from sitl.flight import FlightModel, FlightState
from sitl.geofence import FENCE_STATUS_ID, Breach, FenceMonitor
from sitl.params import Parameters
from sitl.protocol import MISSION_MESSAGES, Missions, handler_table
from sitl.px4 import Px4Missions
from sitl.wire import Item, mav, mavutil

DIALECTS = ("ardupilot", "px4")
VEHICLES = ("copter", "plane")  # ArduPilot's NAV_WAYPOINT storage differs; both fly as a multicopter here
PX4_STORAGE_BUSY_S = 0.1  # seen on PX4 SIH right after storing a new mission (docs/autopilots.md)
ARDUCOPTER_MODES = {"AUTO": 3, "RTL": 6, "LAND": 9, "BRAKE": 17}  # ArduCopter/mode.h Mode::Number
PX4_MODES = {"MISSION": (4, 4), "LOITER": (4, 3), "RTL": (4, 5), "LAND": (4, 6), "TERMINATION": (1, 0)}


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
        vehicle: str = "copter",
        storage_busy_s: float | None = None,
        ground: Callable[[float, float], float] | None = None,
    ) -> None:
        if dialect not in DIALECTS:
            raise ValueError(f"dialect must be one of {DIALECTS}")
        if vehicle not in VEHICLES:
            raise ValueError(f"vehicle must be one of {VEHICLES}")
        self.url = url
        self.dialect = dialect
        self.vehicle = vehicle
        self.home = home
        self.speedup = speedup
        self.sends_home = sends_home  # False: a vehicle with no HOME_POSITION (GCS must fall back to GPS)
        self.conn: Any = mavutil.mavlink_connection(url, source_system=system_id, source_component=component_id)
        if signing_key is not None:  # then unsigned messages, and those signed with another key, are dropped
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.radio = Radio(self.conn, faults or Faults())
        system = (system_id, component_id)
        self.missions: Missions
        if dialect == "ardupilot":
            self.missions = ArduPilotMissions(self.radio, system, home, vehicle)
        else:
            busy = PX4_STORAGE_BUSY_S if storage_busy_s is None else storage_busy_s
            self.missions = Px4Missions(self.radio, system, home, busy)
        self.parameters = Parameters(self.radio, dialect, rtl_altitude)
        # takeoff, landing and RTL; waypoint corners follow each autopilot's own rule (sitl/cornering.py)
        accel = max_accel if max_accel is not None else (8.0 if dialect == "ardupilot" else 10.0)
        self.flight_model = FlightModel(
            self.radio,
            self.parameters,
            home,
            lambda: self.missions.mission,
            first_item=1 if dialect == "ardupilot" else 0,
            cruise_speed=cruise_speed,
            climb_rate=climb_rate,
            max_accel=accel,
            ground=ground,
        )
        self.missions.mission_running = lambda: self.flight_model.state.active
        self.fence = FenceMonitor(
            dialect,
            self.radio,
            self.parameters,
            self.flight_model.frame,
            lambda: self.missions.fence,
            self.flight_model.take_over,
            self.flight_model.landing,
        )
        self.flight_model.monitor = self.fence.step
        self.fence_status_interval: float | None = 1.0 if dialect == "ardupilot" else None  # sim seconds
        self.handlers = handler_table(self.missions, self.parameters, self._on_command)
        self._inbox: deque[Any] = deque()
        self._stalled_until = 0.0
        self._first_client: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    # ---- what tests look at --------------------------------------------------------------

    @property
    def faults(self) -> Faults:
        return self.radio.faults

    @faults.setter
    def faults(self, faults: Faults) -> None:
        self.radio.faults = faults

    @property
    def mission(self) -> list[Item]:
        """The stored mission as the vehicle holds it (ArduPilot: index 0 is what was written there)."""
        return self.missions.mission

    @mission.setter
    def mission(self, items: list[Item]) -> None:
        self.missions.mission = items

    @property
    def received_items(self) -> list[Item]:
        return self.missions.received_items

    @property
    def statustexts(self) -> list[str]:
        return self.radio.statustexts

    @property
    def params(self) -> dict[str, float]:
        return self.parameters.values

    @property
    def rtl_altitude(self) -> float:
        return self.parameters.rtl_altitude

    @property
    def opaque_id(self) -> int:
        return self.missions.opaque_id

    @property
    def flight(self) -> FlightState:
        return self.flight_model.state

    @property
    def track(self) -> list[tuple[float, float, float, float]]:
        """The flight as simulated: (sim time s, east, north, up m from home) after every integration
        step (``FlightModel.step_s``), from MISSION_START on; a copy, safe to read while it flies."""
        with self._lock:
            return list(self.flight_model.track)

    @property
    def reached(self) -> list[int]:
        return self.flight_model.reached

    @property
    def fence_breaches(self) -> int:
        """Fresh fence breaches this vehicle counted (ArduPilot's FENCE_STATUS breach_count; PX4 alike)."""
        return self.fence.breach_count

    @property
    def breach_action(self) -> str | None:
        """The mode a breach switched to (BRAKE, RTL, LAND / LOITER, RTL, LAND, TERMINATION), or None."""
        return self.fence.mode

    @property
    def breach_log(self) -> list[Breach]:
        """Every fresh breach: sim time, position (east, north, up), what was breached, the mode taken."""
        with self._lock:
            return list(self.fence.breaches)

    @property
    def mode(self) -> str:
        """The mode flown (AUTO or MISSION, then RTL, LAND, BRAKE, LOITER ...); "" before any flight."""
        return self.flight.mode

    @property
    def sim_time(self) -> float:
        return self.flight_model.sim_time

    @property
    def port(self) -> int:
        """The local UDP port of the vehicle's socket (what ``udpin:HOST:0`` was given by the kernel)."""
        return int(self.conn.port.getsockname()[1])

    @property
    def running(self) -> bool:
        return not self._stop.is_set()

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
        next_heartbeat = next_home = next_position = next_fence = 0.0
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            dt, last = (now - last) * self.speedup, now
            while (msg := self.conn.recv_match(blocking=False)) is not None:
                self._latch_first_client()
                if msg.get_type() != "BAD_DATA" and not self.radio.drops_incoming():
                    self._inbox.append(msg)
            with self._lock:
                self._handle_inbox(now)
                self.missions.tick(now)
                f = self.flight_model.state
                self.fence.refresh((f.e, f.n) if f.active else None)
                self.flight_model.step(dt)
            if now >= next_heartbeat:
                self._heartbeat()
                next_heartbeat = now + 1.0
            if now >= next_home:
                self._send_home()
                next_home = now + 2.0
            if now >= next_position:
                self._send_position()
                next_position = now + max(0.1 / max(self.speedup, 1.0), 0.02)
            if self.fence_status_interval is not None and now >= next_fence:
                if self.fence.enabled:  # send_fence_status: nothing while no fence is enabled
                    self.radio.send(self.fence.fence_status())
                next_fence = now + max(self.fence_status_interval / max(self.speedup, 1.0), 0.02)
            self.radio.flush(now)
            time.sleep(0.002)

    def _handle_inbox(self, now: float) -> None:
        """In arrival order; a message that finds storage busy waits, and all behind it."""
        while self._inbox and now >= self._stalled_until:
            msg = self._inbox[0]
            resume = self.missions.stall_until(msg, now)
            if resume > now:
                self._stalled_until = resume
                return
            self._inbox.popleft()
            self._dispatch(msg, now)

    def _dispatch(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        handler = self.handlers.get(kind)
        if handler is None:
            return
        if kind in MISSION_MESSAGES and (self.missions.silenced or not self.missions.addressed_to_us(msg)):
            if self.missions.silenced and kind in ("MISSION_ITEM", "MISSION_ITEM_INT"):
                self.missions.received_items.append(self.missions.decode_item(msg))  # heard, not answered
            return
        handler(msg, (msg.get_srcSystem(), msg.get_srcComponent()), now)

    def _latch_first_client(self) -> None:
        """PX4 over UDP answers only the first ground station it heard from, for its lifetime."""
        clients = getattr(self.conn, "clients", None)
        if self.dialect != "px4" or not clients:
            return
        if self._first_client is None:
            self._first_client = next(iter(clients))
        if len(clients) > 1:
            self.conn.clients = {self._first_client}

    # ---- commands and telemetry ----------------------------------------------------------

    def _on_command(self, msg: Any, src: tuple[int, int], now: float) -> None:
        if msg.command == mav.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == mav.MAVLINK_MSG_ID_HOME_POSITION:
            result = int(mav.MAV_RESULT_ACCEPTED)
            self._send_home()
        elif msg.command == mav.MAV_CMD_MISSION_START:
            result = self.flight_model.start()
            if result == mav.MAV_RESULT_ACCEPTED:
                self.fence.reset()
        elif msg.command == mav.MAV_CMD_DO_FENCE_ENABLE and self.dialect == "ardupilot":
            result = self.fence.do_fence_enable(msg.param1, msg.param2)
        elif msg.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL and self.dialect == "ardupilot":
            result = self._set_message_interval(int(msg.param1), float(msg.param2))
        elif msg.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self.flight_model.return_to_launch()
        else:
            result = int(mav.MAV_RESULT_UNSUPPORTED)
        self.radio.send(self.radio.mav.command_ack_encode(msg.command, result, 0, 0, src[0], src[1]))

    def _set_message_interval(self, message_id: int, interval_us: float) -> int:
        """GCS_MAVLINK::set_message_interval, for the one message streamed here that a GCS may tune."""
        if message_id != FENCE_STATUS_ID:
            return int(mav.MAV_RESULT_UNSUPPORTED)
        if interval_us < 0:  # -1: stop it
            self.fence_status_interval = None
        else:  # 0: the default rate
            self.fence_status_interval = interval_us / 1e6 if interval_us > 0 else 1.0
        return int(mav.MAV_RESULT_ACCEPTED)

    def custom_mode(self) -> int:
        """HEARTBEAT custom_mode of the mode flown: ArduCopter's number, PX4's main mode << 16 | sub << 24."""
        mode = self.flight.mode
        if self.dialect == "ardupilot":
            return ARDUCOPTER_MODES.get(mode, 0)
        main, sub = PX4_MODES.get(mode, (0, 0))
        return (main << 16) | (sub << 24)

    def _heartbeat(self) -> None:
        autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA if self.dialect == "ardupilot" else mav.MAV_AUTOPILOT_PX4
        kind = mav.MAV_TYPE_FIXED_WING if self.vehicle == "plane" else mav.MAV_TYPE_QUADROTOR
        state = mav.MAV_STATE_ACTIVE if self.flight.active else mav.MAV_STATE_STANDBY
        custom = self.custom_mode()
        base = (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED if custom else 0) | (
            mav.MAV_MODE_FLAG_SAFETY_ARMED if self.flight.active else 0
        )
        self.radio.send(self.radio.mav.heartbeat_encode(kind, autopilot, base, custom, state))

    def _send_home(self) -> None:
        if not self.sends_home:
            return
        lat, lon, alt = self.home
        q = [1.0, 0.0, 0.0, 0.0]
        self.radio.send(
            self.radio.mav.home_position_encode(
                round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0, 0, 0, q, 0, 0, 0
            )
        )

    def _send_position(self) -> None:
        f = self.flight
        lat, lon, rel = self.flight_model.frame.to_lla(f.e, f.n, f.u)
        amsl = self.home[2] + rel
        self.radio.send(
            self.radio.mav.global_position_int_encode(
                int(self.sim_time * 1000) & 0xFFFFFFFF,
                round(lat * 1e7),
                round(lon * 1e7),
                int(amsl * 1000),
                int(rel * 1000),
                0,
                0,
                0,
                65535,
            )
        )


__all__ = ["DIALECTS", "VEHICLES", "Faults", "VehicleEmulator"]

"""Fly a batch's missions at once, each at its departure time, and record every vehicle's track.

``fly_fleet`` takes the planned results lines (``missionplan batch``'s results.jsonl documents) and one
vehicle per mission (a URL, or a function that opens a ``Session``). One thread per vehicle opens it,
builds the mission from the document's waypoints (take-off, the waypoints, land at the last one: a
round trip's documents end at home), uploads it verified (``verified_upload.upload_mission``) and gets
it ready to arm. Once every vehicle is ready, the batch's clock starts (t = 0: the earliest departure);
each vehicle is armed and started at its own departure and its GLOBAL_POSITION_INT recorded until all
have landed or the timeout. The clock is one for all: wall seconds since t = 0 times the simulation
speed-up (every vehicle's); each vehicle's own ``time_boot_ms`` is not, as each booted at its own time.

Arming follows each autopilot's rules (written from their sources, as ``sitl.pilot`` does, with no code
shared with it): ArduCopter arms in GUIDED and ``MAV_CMD_MISSION_START`` switches to AUTO, which takes
off without a throttle stick; PX4 arms in a hold and MISSION_START switches to the mission. A vehicle
that answers the mode change with MAV_RESULT_UNSUPPORTED (the bundled emulator) flies on MISSION_START
alone. The summary is the smallest separation of any two vehicles at one instant while both are airborne.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from itertools import combinations
from typing import Any

import numpy as np

from geo import LocalFrame
from missionplan.errors import BadInput, ExitCode, MissionPlanError
from missionplan.mission.items import Autopilot, Mission, MissionError, build_mission
from missionplan.vehicle.link import Link, LinkError, mavlink
from missionplan.vehicle.protocol.common import TransferSettings
from missionplan.vehicle.session import LinkSession, Session, open_session
from missionplan.vehicle.verified_upload import UploadFailed, UploadReport, upload_mission
from missionplan.workflow.sequence import CRUISE_MPS, GOAL_HOLD_S

AIRBORNE_M = 1.0  # above home: airborne (the separation counts only while both are)
POSITION_HZ = 20.0  # GLOBAL_POSITION_INT asked for at this rate of the vehicle's clock
ARDUCOPTER_GUIDED = 4  # ArduCopter/mode.h Mode::Number::GUIDED
PX4_AUTO, PX4_LOITER = 4, 3  # px4_custom_mode.h: main mode AUTO, sub mode LOITER (a hold)
POLL_S = 0.01  # wall seconds between looks at the clock and the stop: a departure is this late at most
PREARM_CHECK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK in SYS_STATUS: the pre-arm checks pass
Vehicle = str | Callable[[], Session]
Progress = Callable[[str], None]


@dataclass(frozen=True)
class Sample:
    t: float  # seconds on the batch's clock
    lat: float
    lon: float
    alt_rel: float  # metres above home
    alt_amsl: float  # metres above mean sea level


@dataclass
class MissionFlight:
    """One mission as flown: its track on the batch's clock, and what happened."""

    id: str
    depart: float  # the planned departure, batch seconds
    samples: list[Sample] = field(default_factory=list)
    started: float | None = None  # MISSION_START accepted, batch seconds
    took_off: float | None = None  # the first airborne sample
    landed_at: float | None = None  # disarmed on the ground after flying
    error: str | None = None
    exit_code: int = ExitCode.OK
    upload: UploadReport | None = None
    sim_rate: float | None = None  # the vehicle's own clock over the batch's: 1 when it kept up

    @property
    def landed(self) -> bool:
        return self.landed_at is not None

    @property
    def duration(self) -> float | None:
        """Seconds from the start to the landing."""
        if self.started is None or self.landed_at is None:
            return None
        return self.landed_at - self.started

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "depart_s": self.depart,
            "started_s": _round(self.started),
            "took_off_s": _round(self.took_off),
            "landed_s": _round(self.landed_at),
            "duration_s": _round(self.duration),
            "landed": self.landed,
            "samples": len(self.samples),
            "sim_rate": _round(self.sim_rate, 3),
            "upload_verified": self.upload is not None and self.upload.verified,
            "error": self.error,
        }


@dataclass(frozen=True)
class Separation:
    metres: float
    pair: tuple[str, str]
    t: float  # batch seconds

    def to_dict(self) -> dict[str, Any]:
        return {"metres": round(self.metres, 3), "pair": list(self.pair), "t_s": round(self.t, 2)}


@dataclass(frozen=True)
class SeparationSummary:
    """The smallest separation of any two vehicles at one instant, both airborne (None: no two were)."""

    horizontal: Separation | None
    vertical: Separation | None
    three_d: Separation | None
    pairs: int  # pairs of vehicles airborne together at some time

    def to_dict(self) -> dict[str, Any]:
        return {
            "horizontal": self.horizontal.to_dict() if self.horizontal else None,
            "vertical": self.vertical.to_dict() if self.vertical else None,
            "3d": self.three_d.to_dict() if self.three_d else None,
            "pairs_airborne_together": self.pairs,
        }


@dataclass
class FleetFlight:
    missions: list[MissionFlight]
    separation: SeparationSummary
    speedup: float
    wall_seconds: float = 0.0

    @property
    def exit_code(self) -> int:
        return max((m.exit_code for m in self.missions), default=int(ExitCode.OK))

    def to_dict(self) -> dict[str, Any]:
        return {
            "speedup": self.speedup,
            "wall_seconds": round(self.wall_seconds, 2),
            "all_landed": all(m.landed for m in self.missions),
            "missions": [m.to_dict() for m in self.missions],
            "separation": self.separation.to_dict(),
        }


def _round(value: float | None, digits: int = 2) -> float | None:
    return None if value is None else round(value, digits)


def departure_offsets(docs: Sequence[Mapping[str, Any]], stagger: float | None = None) -> list[float]:
    """Each mission's departure in seconds after the earliest: ``stagger`` seconds apart in order when
    it is given (the lines' own times set aside), else from the lines' ``depart`` (RFC 3339), else all
    at once."""
    departs = [doc.get("depart") for doc in docs]
    if stagger is not None or all(d is None for d in departs):
        return [i * (stagger or 0.0) for i in range(len(docs))]
    if any(d is None for d in departs):
        missing = next(str(doc.get("id")) for doc in docs if doc.get("depart") is None)
        raise BadInput(f"mission {missing} has no departure time (depart) though others have")
    times = [_parse_time(str(d), str(doc.get("id"))) for d, doc in zip(departs, docs, strict=True)]
    first = min(times)
    return [(t - first).total_seconds() for t in times]


def _parse_time(text: str, ident: str) -> datetime:
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        raise BadInput(f"mission {ident}: departure {text!r} is not an RFC 3339 time") from None
    return when if when.tzinfo is not None else when.replace(tzinfo=UTC)


def fleet_mission(doc: Mapping[str, Any]) -> Mission:
    """The mission for a plan document, as the product flies a plan: take-off at home, the waypoints
    (holding at the stops), land at the last; at the plan's cruise speed, the one its timing assumed."""
    wps = [[w["lat"], w["lon"], w["alt"]] for w in doc["waypoints"]]
    speed = (doc.get("params") or {}).get("speed") or CRUISE_MPS
    holds = {int(i): GOAL_HOLD_S for i in doc.get("stops") or ()}
    try:
        return build_mission(wps, end="land", speed=float(speed), holds=holds)
    except MissionError as exc:
        raise BadInput(f"mission {doc.get('id')}: {exc}") from None


def default_timeout(docs: Sequence[Mapping[str, Any]], departures: Sequence[float], speedup: float) -> float:
    """Wall seconds after t = 0 that the fleet may fly: the last departure plus twice the longest
    mission at its cruise speed, its climbs and landing at 1 m/s, and a minute."""
    longest = 0.0
    for doc in docs:
        speed = (doc.get("params") or {}).get("speed") or CRUISE_MPS
        top = max(w["alt"] for w in doc["waypoints"])
        longest = max(longest, doc["metrics"]["path_length_m"] / speed + 2 * top + GOAL_HOLD_S * len(doc["stops"]))
    return (max(departures, default=0.0) + 2 * longest + 60.0) / speedup


def fly_fleet(
    docs: Sequence[Mapping[str, Any]],
    vehicles: Sequence[Vehicle],
    *,
    departures: Sequence[float] | None = None,
    speedup: float = 1.0,
    timeout: float | None = None,
    connect_timeout: float = 30.0,
    ready_timeout: float = 120.0,
    settings: TransferSettings | None = None,
    progress: Progress | None = None,
) -> FleetFlight:
    """Upload, arm and fly each mission on its vehicle at its departure; every wait is bounded.

    ``departures``: batch seconds after t = 0 (default ``departure_offsets(docs)``); ``speedup``: how
    much faster than the wall clock the vehicles' simulation runs (1 for real vehicles); ``timeout``:
    wall seconds the flight may take after t = 0 (default ``default_timeout``); ``ready_timeout``: wall
    seconds for connecting, uploading and the pre-arm checks. ``progress`` sees one line per event.
    """
    if len(docs) != len(vehicles):
        raise BadInput(f"{len(docs)} missions for {len(vehicles)} vehicles")
    if speedup <= 0:
        raise BadInput(f"the speed-up must be positive, not {speedup:g}")
    offsets = list(departures) if departures is not None else departure_offsets(docs)
    if timeout is None:
        timeout = default_timeout(docs, offsets, speedup)
    say = _serialised(progress)
    clock = _Clock(speedup)
    pilots = [
        _FleetPilot(doc, vehicle, offset, clock, connect_timeout, ready_timeout, settings or TransferSettings(), say)
        for doc, vehicle, offset in zip(docs, vehicles, offsets, strict=True)
    ]
    threads = [threading.Thread(target=p.run, name=f"fleet-{p.flight.id}", daemon=True) for p in pilots]
    for thread in threads:
        thread.start()
    began = time.monotonic()
    try:
        # t = 0 once every vehicle is ready (or has failed): a slow pre-arm check must not shift the schedule
        for p in pilots:
            p.settled.wait(max(0.0, began + ready_timeout + connect_timeout - time.monotonic()))
        clock.start(timeout)
        say(f"fleet: t = 0, {sum(p.ready for p in pilots)} of {len(pilots)} vehicles ready")
        for thread in threads:
            thread.join(max(0.0, clock.deadline - time.monotonic()) + 10.0)
    finally:
        clock.abort.set()  # a timeout or Ctrl-C: every thread stops waiting and closes its link
        for thread in threads:
            thread.join(10.0)
    for p in pilots:
        if p.flight.error is None and not p.flight.landed:
            p.flight.error = f"not landed within the timeout ({timeout:.0f} s)"
            p.flight.exit_code = ExitCode.FAILURE
    flights = [p.flight for p in pilots]
    return FleetFlight(flights, separation(flights), speedup, time.monotonic() - began)


def _serialised(progress: Progress | None) -> Progress:
    lock = threading.Lock()

    def say(line: str) -> None:
        if progress is not None:
            with lock:  # one line at a time, from every vehicle's thread
                progress(line)

    return say


class _Clock:
    """The batch's clock: wall seconds since t = 0 times the speed-up."""

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self.go = threading.Event()
        self.abort = threading.Event()
        self.t0 = 0.0
        self.deadline = math.inf

    def start(self, timeout: float) -> None:
        self.t0 = time.monotonic()
        self.deadline = self.t0 + timeout
        self.go.set()

    def now(self) -> float:
        return (time.monotonic() - self.t0) * self.speedup

    def wall_until(self, batch_t: float) -> float:
        return self.t0 + batch_t / self.speedup


class _Stop(Exception):
    """The fleet was stopped (timeout or interrupt) while this vehicle waited."""


class _FleetPilot:
    """One vehicle's thread: prepare, wait for t = 0, fly at the departure, record until landed."""

    def __init__(
        self,
        doc: Mapping[str, Any],
        vehicle: Vehicle,
        depart: float,
        clock: _Clock,
        connect_timeout: float,
        ready_timeout: float,
        settings: TransferSettings,
        say: Progress,
    ) -> None:
        self.doc = doc
        self.vehicle = vehicle
        self.clock = clock
        self.connect_timeout = connect_timeout
        self.ready_timeout = ready_timeout
        self.settings = settings
        self.say = say
        self.flight = MissionFlight(str(doc["id"]), depart)
        self.settled = threading.Event()  # ready, or failed
        self.ready = False
        self.link: Link | None = None
        self.armed = False
        self.custom_mode: int | None = None
        self.acks: dict[int, int] = {}
        self.prearm: bool | None = None  # None: the vehicle does not report its pre-arm checks
        self.needs_arming = True
        self.flew_armed = False  # a heartbeat said armed while it flew
        self.boot_times: list[tuple[float, float]] = []  # (batch t, the vehicle's own clock)

    def run(self) -> None:
        session: Session | None = None
        try:
            session = self._open()
            self._prepare(session)
            self.ready = True
            self.settled.set()
            self._fly()
        except _Stop:
            if self.flight.error is None and not self.flight.landed:
                self.flight.error = "stopped before landing"
                self.flight.exit_code = ExitCode.FAILURE
        except MissionPlanError as exc:
            self.flight.error, self.flight.exit_code = str(exc), exc.exit_code
            self.say(f"fleet: {self.flight.id}: error: {exc}")
        except Exception as exc:  # a thread's failure must reach the report, not vanish with the thread
            self.flight.error, self.flight.exit_code = f"{type(exc).__name__}: {exc}", ExitCode.FAILURE
            self.say(f"fleet: {self.flight.id}: error: {self.flight.error}")
        finally:
            self.settled.set()
            self._finish_rate()
            if session is not None:
                with contextlib.suppress(Exception):
                    session.close()

    # ---- before t = 0 --------------------------------------------------------------------

    def _open(self) -> Session:
        if isinstance(self.vehicle, str):
            return open_session(self.vehicle, connect_timeout=self.connect_timeout, settings=self.settings)
        return self.vehicle()

    def _prepare(self, session: Session) -> None:
        if not isinstance(session, LinkSession):
            raise LinkError(f"flying a fleet needs the pymavlink back end, not {session.backend}")
        self.link = session.link
        mission = fleet_mission(self.doc)
        home = session.read_home(10.0)
        try:
            report = upload_mission(session, mission, home_alt_amsl=home.alt_amsl, settings=self.settings)
        except UploadFailed as exc:
            self.flight.upload = exc.report
            raise
        self.flight.upload = report
        self.say(f"fleet: {self.flight.id}: {report.vehicle_holds} ({session.vehicle.autopilot_name})")
        for msg_id, hz in (
            (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, POSITION_HZ),
            (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2.0),
        ):
            self._send_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        deadline = time.monotonic() + self.ready_timeout
        self.needs_arming = self._hold_mode(session.vehicle.autopilot, deadline)
        if self.needs_arming:
            # the pre-arm checks (GPS lock, EKF, home) must pass before t = 0, or the arm waits for them
            self._pump_until(lambda: self.prearm is not None, min(5.0, self._left(deadline)))
            if self.prearm is False and not self._pump_until(lambda: bool(self.prearm), self._left(deadline)):
                raise LinkError(f"the pre-arm checks did not pass within {self.ready_timeout:g} s")
        self.say(f"fleet: {self.flight.id}: ready, departs at t = {self.flight.depart:.1f} s")

    def _hold_mode(self, autopilot: int, deadline: float) -> bool:
        """Switch to the mode the autopilot arms in; False when the vehicle takes no mode changes
        (it flies on MISSION_START alone)."""
        if autopilot == Autopilot.ARDUPILOTMEGA:
            params: tuple[float, ...] = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ARDUCOPTER_GUIDED)
            wanted = ARDUCOPTER_GUIDED
        else:
            params = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_AUTO, PX4_LOITER)
            wanted = (PX4_AUTO << 16) | (PX4_LOITER << 24)
        while True:
            result = self._command(mavlink.MAV_CMD_DO_SET_MODE, *params)
            if result == mavlink.MAV_RESULT_UNSUPPORTED:
                return False
            if result == mavlink.MAV_RESULT_ACCEPTED and self._pump_until(lambda: self.custom_mode == wanted, 2.0):
                return True
            if time.monotonic() > deadline:
                raise LinkError(f"the vehicle did not take its arming mode within {self.ready_timeout:g} s")
            self._pump(1.0)  # e.g. GUIDED refused until the EKF has a position

    # ---- from t = 0 ----------------------------------------------------------------------

    def _fly(self) -> None:
        while not self.clock.go.is_set():  # keep reading while the others get ready
            self._pump_until(self.clock.go.is_set, 1.0)
        wall_depart = self.clock.wall_until(self.flight.depart)
        self._pump_until(lambda: False, wall_depart - time.monotonic())
        ident = self.flight.id
        if self.needs_arming:
            self._arm()
        result = self._command(mavlink.MAV_CMD_MISSION_START, 0, 0)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise LinkError(f"MISSION_START refused (MAV_RESULT {result})")
        self.flight.started = self.clock.now()
        self.say(f"fleet: {ident}: started at t = {self.flight.started:.1f} s")
        if not self._pump_until(lambda: self.flight.took_off is not None, 60.0):
            raise LinkError("did not take off within 60 s of MISSION_START")
        self.say(f"fleet: {ident}: airborne at t = {self.flight.took_off:.1f} s")
        if not self._pump_until(lambda: self.flight.landed, self.clock.deadline - time.monotonic()):
            return  # fly_fleet reports the timeout
        self.say(f"fleet: {ident}: landed at t = {self.flight.landed_at:.1f} s")
        self._pump(0.5)  # the last positions, on the ground

    def _arm(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        result: int | None = None
        while not self.armed:
            result = self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if result == mavlink.MAV_RESULT_ACCEPTED and self._pump_until(lambda: self.armed, 3.0):
                return
            if time.monotonic() > deadline:
                raise LinkError(f"not armed within {timeout:g} s (last MAV_RESULT {result})")
            self._pump(0.5)

    # ---- the link ------------------------------------------------------------------------

    def _take(self, msg: Any) -> None:
        kind = msg.get_type()
        link = self.link
        assert link is not None and link.vehicle is not None
        if kind == "GLOBAL_POSITION_INT":
            if self.clock.go.is_set():
                self._record(msg)
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == link.vehicle.component:
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = int(msg.custom_mode)
            flying = self.flight.took_off is not None and self.flight.landed_at is None
            self.flew_armed |= flying and self.armed
            # a heartbeat sent before the take-off still says disarmed: only one after an armed one,
            # or on the ground, says landed
            on_ground = bool(self.flight.samples) and self.flight.samples[-1].alt_rel < AIRBORNE_M
            if flying and not self.armed and (self.flew_armed or on_ground):
                self.flight.landed_at = self.clock.now()
        elif kind == "COMMAND_ACK":
            self.acks[int(msg.command)] = int(msg.result)
        elif kind == "SYS_STATUS" and msg.onboard_control_sensors_present & PREARM_CHECK:
            self.prearm = bool(msg.onboard_control_sensors_health & PREARM_CHECK)

    def _record(self, msg: Any) -> None:
        t = self.clock.now()
        if t < 0:
            return
        sample = Sample(t, msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0, msg.alt / 1000.0)
        self.flight.samples.append(sample)
        self.boot_times.append((t, msg.time_boot_ms / 1000.0))
        if self.flight.took_off is None and self.flight.started is not None and sample.alt_rel > AIRBORNE_M:
            self.flight.took_off = t

    def _finish_rate(self) -> None:
        times = [(t, b) for t, b in self.boot_times if self.flight.started is None or t >= self.flight.started]
        if len(times) > 1 and times[-1][0] > times[0][0] and times[-1][1] > times[0][1]:
            self.flight.sim_rate = (times[-1][1] - times[0][1]) / (times[-1][0] - times[0][0])

    def _pump(self, seconds: float) -> None:
        self._pump_until(lambda: False, seconds)

    def _pump_until(self, done: Callable[[], bool], seconds: float) -> bool:
        """Read and keep everything until ``done()`` or ``seconds`` of wall time; raises _Stop if the fleet stops."""
        link = self.link
        assert link is not None
        deadline = time.monotonic() + max(0.0, seconds)
        while not done():
            if self.clock.abort.is_set():
                raise _Stop
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            msg = link.recv(["GLOBAL_POSITION_INT", "HEARTBEAT", "COMMAND_ACK", "SYS_STATUS"], min(left, POLL_S))
            if msg is not None:
                self._take(msg)
        return True

    def _send_command(self, command: int, *params: float) -> None:
        link = self.link
        assert link is not None
        values = [*params, *[0.0] * (7 - len(params))]
        link.mav.command_long_send(*link.target, command, 0, *values)

    def _command(self, command: int, *params: float, timeout: float = 2.0, tries: int = 3) -> int:
        """COMMAND_LONG, resent until acknowledged; the MAV_RESULT."""
        for _ in range(tries):
            self.acks.pop(command, None)
            self._send_command(command, *params)
            if self._pump_until(lambda: command in self.acks, timeout):
                return self.acks[command]
        raise LinkError(f"command {command} not acknowledged after {tries} tries")

    @staticmethod
    def _left(deadline: float) -> float:
        return max(0.0, deadline - time.monotonic())


def separation(flights: Sequence[MissionFlight]) -> SeparationSummary:
    """The smallest horizontal, vertical (AMSL) and 3-D distance of any two vehicles at one instant,
    over the times both are airborne; positions interpolated linearly at both tracks' sample times."""
    tracks = [_airborne(f) for f in flights]
    origin = next((t for t in tracks if t is not None), None)
    if origin is None:
        return SeparationSummary(None, None, None, 0)
    frame = LocalFrame(float(origin[0, 1]), float(origin[0, 2]))
    enu = [None if t is None else _project(frame, t) for t in tracks]
    best: dict[str, Separation] = {}
    pairs = 0
    for (i, a), (j, b) in combinations(enumerate(enu), 2):
        if a is None or b is None:
            continue
        lo, hi = max(a[0, 0], b[0, 0]), min(a[-1, 0], b[-1, 0])
        if lo > hi:
            continue
        pairs += 1
        times = np.unique(np.concatenate([[lo, hi], a[:, 0], b[:, 0]]))
        times = times[(times >= lo) & (times <= hi)]
        pa = np.column_stack([np.interp(times, a[:, 0], a[:, k]) for k in (1, 2, 3)])
        pb = np.column_stack([np.interp(times, b[:, 0], b[:, k]) for k in (1, 2, 3)])
        d = pa - pb
        figures = {
            "horizontal": np.hypot(d[:, 0], d[:, 1]),
            "vertical": np.abs(d[:, 2]),
            "3d": np.linalg.norm(d, axis=1),
        }
        for kind, values in figures.items():
            k = int(np.argmin(values))
            if kind not in best or values[k] < best[kind].metres:
                best[kind] = Separation(float(values[k]), (flights[i].id, flights[j].id), float(times[k]))
    return SeparationSummary(best.get("horizontal"), best.get("vertical"), best.get("3d"), pairs)


def _airborne(flight: MissionFlight) -> np.ndarray[Any, np.dtype[np.float64]] | None:
    """(t, lat, lon, amsl) from the first airborne sample to the last."""
    rows = np.array([(s.t, s.lat, s.lon, s.alt_amsl, s.alt_rel) for s in flight.samples], float).reshape(-1, 5)
    up = np.flatnonzero(rows[:, 4] > AIRBORNE_M)
    if len(up) == 0:
        return None
    rows = rows[up[0] : up[-1] + 1, :4]
    _, first = np.unique(rows[:, 0], return_index=True)  # np.interp needs increasing times
    return rows[np.sort(first)]


def _project(frame: LocalFrame, track: np.ndarray[Any, np.dtype[np.float64]]) -> np.ndarray[Any, np.dtype[np.float64]]:
    """(t, e, n, amsl) in one frame for all vehicles."""
    e, n = frame.lonlat_to_en(track[:, 2], track[:, 1])
    return np.column_stack([track[:, 0], e, n, track[:, 3]])


__all__ = [
    "AIRBORNE_M",
    "FleetFlight",
    "MissionFlight",
    "Sample",
    "Separation",
    "SeparationSummary",
    "default_timeout",
    "departure_offsets",
    "fleet_mission",
    "fly_fleet",
    "separation",
]

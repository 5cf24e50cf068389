"""The mission protocol over MAVProxy's own vehicle link, unchanged, from a worker thread.

MAVProxy owns the connection: it reads the socket in its main loop and hands each message to
the modules' ``mavlink_packet``. So ``MavproxyBridge.on_message`` (called there) puts the
messages into an inbox while a job listens, and what ``transfer`` sends is queued and written
by ``MavproxyBridge.flush`` in the module's ``idle_task``, in MAVProxy's thread too: pymavlink's
sender (sequence numbers, signing) is then only ever used from one thread. ``MavproxyLink`` is
the ``Link`` that ``transfer.upload`` / ``download`` and ``Link.read_home`` / ``read_param`` /
``set_param`` use: ``mav`` (its ``*_send`` calls queued), ``target``, ``recv``, ``heartbeat``
(a no-op: MAVProxy sends the ground station's heartbeat) and ``conn`` (MAVProxy's master).
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import AbstractContextManager
from typing import Any

from missionplan.errors import MissionPlanError
from missionplan.mission.items import MissionItem
from missionplan.vehicle.link import Home, Link, LinkError, Vehicle, mavlink
from missionplan.vehicle.protocol.common import ProgressFn, TransferSettings, UploadOutcome, quirks_for
from missionplan.vehicle.session import LinkSession

INBOX_LIMIT = 20_000  # messages kept for a listening job that has stopped reading (then the oldest go)
MAIN_CALL_TIMEOUT_S = 5.0


class MavproxyBridge:
    """Between MAVProxy's thread (``on_message``, ``flush``) and the worker's (everything else)."""

    def __init__(self, master: Callable[[], Any], url: str = "MAVProxy's link") -> None:
        self._master = master
        self.url = url
        self.link = MavproxyLink(self)
        self._outbox: queue.SimpleQueue[tuple[Any, bool]] = queue.SimpleQueue()
        self._calls: queue.SimpleQueue[tuple[Callable[[], Any], threading.Event, list[Any]]] = queue.SimpleQueue()
        self._vehicle: Vehicle | None = None
        self._seen_vehicle = threading.Event()
        self.home: Home | None = None  # the last HOME_POSITION, as MAVProxy passed it on
        self.main_thread: threading.Thread | None = None

    def master(self) -> Any:
        master = self._master()
        if master is None:
            raise LinkError("MAVProxy has no vehicle link (--master)")
        return master

    # ---- MAVProxy's thread ----------------------------------------------------------------

    def on_message(self, msg: Any) -> None:
        """Every message from the target vehicle (the module's ``mavlink_packet``)."""
        kind = msg.get_type()
        if kind == "HEARTBEAT" and self._vehicle is None and _is_autopilot(msg):
            self._vehicle = Vehicle(msg.get_srcSystem(), msg.get_srcComponent(), msg.autopilot, msg.type)
            self._seen_vehicle.set()
        elif kind == "HOME_POSITION" and (msg.latitude or msg.longitude):
            self.home = Home(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0, "HOME_POSITION")
        self.link.feed(msg)

    def flush(self) -> None:
        """Send what the worker queued, and run the calls it asked to run here (the module's ``idle_task``)."""
        self.main_thread = threading.current_thread()
        while True:
            try:
                msg, mavlink1 = self._outbox.get_nowait()
            except queue.Empty:
                break
            self.master().mav.send(msg, force_mavlink1=mavlink1)
        while True:
            try:
                fn, done, box = self._calls.get_nowait()
            except queue.Empty:
                break
            try:
                box.append(fn())
            except Exception as exc:  # handed back to the worker, never into MAVProxy's loop
                box.append(exc)
            done.set()

    # ---- the worker's thread ----------------------------------------------------------------

    def post(self, msg: Any, mavlink1: bool = False) -> None:
        self._outbox.put((msg, mavlink1))

    def in_main(self, fn: Callable[[], Any], timeout: float = MAIN_CALL_TIMEOUT_S) -> Any:
        """Run ``fn`` in MAVProxy's thread (it touches other modules' state) and return its result."""
        if self.main_thread is None or threading.current_thread() is self.main_thread:
            return fn()  # MAVProxy's loop has not run yet (--cmd at start-up): nothing to race with
        done, box = threading.Event(), list[Any]()
        self._calls.put((fn, done, box))
        if not done.wait(timeout):
            raise LinkError(f"MAVProxy's main loop did not answer within {timeout:g} s")
        if isinstance(box[0], Exception):
            raise box[0]
        return box[0]

    def wait_vehicle(self, timeout: float) -> Vehicle:
        if not self._seen_vehicle.wait(timeout) or self._vehicle is None:
            raise LinkError(f"no vehicle heartbeat on {self.url} within {timeout:g} s")
        return self._vehicle

    @property
    def vehicle(self) -> Vehicle | None:
        return self._vehicle


def _is_autopilot(msg: Any) -> bool:
    return bool(msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID)


class _QueuedMav:
    """pymavlink's ``mav`` whose ``*_send`` calls are encoded here and written in MAVProxy's thread."""

    def __init__(self, bridge: MavproxyBridge) -> None:
        self._bridge = bridge

    def send(self, msg: Any, force_mavlink1: bool = False) -> None:
        self._bridge.post(msg, force_mavlink1)

    def __getattr__(self, name: str) -> Any:
        real = self._bridge.master().mav
        if not name.endswith("_send"):
            return getattr(real, name)
        encode = getattr(real, name.removesuffix("_send") + "_encode")

        def send(*args: Any, force_mavlink1: bool = False, **kwargs: Any) -> None:
            self._bridge.post(encode(*args, **kwargs), force_mavlink1)

        return send


class MavproxyLink(Link):
    """``Link`` over MAVProxy's master connection: no socket of its own."""

    def __init__(self, bridge: MavproxyBridge) -> None:  # Link.__init__ would open a connection
        self.url = bridge.url
        self.bridge = bridge
        self.vehicle = None
        self._last_heartbeat = 0.0
        self._mav = _QueuedMav(bridge)
        self._inbox: queue.Queue[Any] = queue.Queue(INBOX_LIMIT)
        self._listeners = 0
        self._lock = threading.Lock()
        self.conn: Any = None  # MAVProxy's master, once a session is opened (the fence upload asks it mavlink20())

    @property
    def mav(self) -> Any:
        return self._mav

    def close(self) -> None:
        """MAVProxy's link stays open: it is MAVProxy's."""

    def heartbeat(self, force: bool = False) -> None:
        """MAVProxy sends the ground station's heartbeat already."""

    @contextlib.contextmanager
    def listening(self) -> Iterator[None]:
        """Keep the vehicle's messages for ``recv`` meanwhile (what came before is not this job's)."""
        with self._lock:
            self._listeners += 1
            if self._listeners == 1:
                _drain(self._inbox)
        try:
            yield
        finally:
            with self._lock:
                self._listeners -= 1

    def feed(self, msg: Any) -> None:
        if self._listeners == 0 or msg.get_type() == "BAD_DATA":
            return
        while True:
            try:
                self._inbox.put_nowait(msg)
                return
            except queue.Full:  # nobody is reading: the oldest are stale
                with contextlib.suppress(queue.Empty):
                    self._inbox.get_nowait()

    def recv(self, types: Iterable[str], timeout: float) -> Any:
        """The next message of one of these types from the vehicle, or None after ``timeout`` s."""
        wanted = set(types)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                msg = self._inbox.get(timeout=min(left, 0.05))
            except queue.Empty:
                continue
            if msg.get_type() not in wanted:
                continue
            if self.vehicle is not None and msg.get_srcSystem() != self.vehicle.system:
                continue
            return msg

    def wait_vehicle(self, timeout: float = 10.0) -> Vehicle:
        self.vehicle = self.bridge.wait_vehicle(timeout)
        self.conn = self.bridge.master()
        return self.vehicle


def _drain(inbox: queue.Queue[Any]) -> None:
    with contextlib.suppress(queue.Empty):
        while True:
            inbox.get_nowait()


class MavproxySession(LinkSession):
    """The ``Session`` protocol over MAVProxy's link; ``last_held`` is the mission last read back."""

    backend = "mavproxy"
    link: MavproxyLink

    def __init__(self, bridge: MavproxyBridge, timeout: float = 30.0) -> None:
        self.bridge = bridge
        self.link = bridge.link
        self.url = bridge.url
        self.vehicle = self.link.wait_vehicle(timeout)
        self.quirks = quirks_for(self.vehicle.autopilot)  # how this vehicle speaks the protocol
        self.last_held: list[MissionItem] | None = None

    def _exchange(self) -> AbstractContextManager[object]:
        return self.link.listening()  # the vehicle's messages come to us meanwhile

    def download(
        self, settings: TransferSettings, progress: ProgressFn | None = None, after_upload: UploadOutcome | None = None
    ) -> tuple[list[MissionItem], int]:
        held, plan_id = super().download(settings, progress, after_upload)
        self.last_held = held
        return held, plan_id

    def read_home(self, timeout: float = 5.0, warn: Callable[[str], None] | None = None) -> Home:
        return self.bridge.home if self.bridge.home is not None else super().read_home(timeout, warn)

    def close(self) -> None:
        """MAVProxy's link stays open."""


def open_mavproxy_session(bridge: MavproxyBridge, timeout: float) -> MavproxySession:
    try:
        return MavproxySession(bridge, timeout)
    except MissionPlanError:
        raise
    except Exception as exc:  # MAVProxy's master missing or closed
        raise LinkError(f"cannot use MAVProxy's link: {exc}") from None


__all__ = ["MavproxyBridge", "MavproxyLink", "MavproxySession", "open_mavproxy_session"]

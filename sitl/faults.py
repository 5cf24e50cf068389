"""Faults to test ground stations against, and the vehicle's radio that applies them.

The link faults (loss, duplication, reordering, delay) act on every message; the mission faults
(a refused item, silence mid-upload, a stored value that changes) act in the mission protocol.
"""

from __future__ import annotations

import contextlib
import random
import time
from dataclasses import dataclass
from typing import Any

from sitl.wire import mav


@dataclass
class Faults:
    loss_in: float = 0.0  # chance that a message from the GCS is dropped
    loss_out: float = 0.0  # chance that a message to the GCS is dropped
    duplicate: float = 0.0  # chance that a message to the GCS is sent twice
    reorder: float = 0.0  # chance that a message to the GCS is held back behind the next one
    delay: float = 0.0  # seconds added to every message to the GCS
    reject_seq: int | None = None  # refuse this upload item ...
    reject_result: int = mav.MAV_MISSION_ERROR  # ... with this MAV_MISSION_RESULT
    reject_once: bool = False  # ... the first time only (ArduPilot's ERROR for an item outside a transfer)
    # hear nothing from the GCS for deaf_s seconds once this upload item came (a link that loses what
    # the GCS sends for longer than ArduPilot's 8 s upload timeout, while the vehicle's requests get out)
    deaf_after_item: int | None = None
    deaf_s: float = 9.0
    silent_after_item: int | None = None  # stop answering the mission protocol once this item came
    # store the whole upload, then answer its last item with MAV_MISSION_ERROR instead of ACCEPTED
    # (seen once on real PX4 SIH: its first upload after boot)
    error_after_storing: bool = False
    # a vehicle whose storage changes a value: this field of the stored item seq ``corrupt_seq``
    # is off by ``corrupt_by`` (to prove that a read-back comparison notices)
    corrupt_seq: int | None = None
    corrupt_field: str = "param1"
    corrupt_by: float = 1.0
    seed: int = 0


INFO = int(mav.MAV_SEVERITY_INFO)


class Radio:
    """Sends to the ground station through the faults; records every STATUSTEXT it sends."""

    def __init__(self, conn: Any, faults: Faults) -> None:
        self.conn = conn
        self.faults = faults
        self.rng = random.Random(faults.seed)
        self.statustexts: list[str] = []
        self._outbox: list[tuple[float, Any]] = []
        self._held: Any = None
        self.deaf_until = 0.0  # the deaf_after_item fault: hear nothing from the GCS until then

    @property
    def mav(self) -> Any:
        """pymavlink's encoder for this connection (``radio.mav.heartbeat_encode(...)``)."""
        return self.conn.mav

    def drops_incoming(self) -> bool:
        return time.monotonic() < self.deaf_until or self.rng.random() < self.faults.loss_in

    def send(self, msg: Any) -> None:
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

    def status(self, text: str, severity: int = INFO) -> None:
        self.statustexts.append(text)
        self.send(self.conn.mav.statustext_encode(severity, text.encode()[:50]))

    def flush(self, now: float) -> None:
        due = [m for t, m in self._outbox if t <= now]
        self._outbox = [(t, m) for t, m in self._outbox if t > now]
        for msg in due:
            with contextlib.suppress(OSError):  # no GCS address yet (udpin), or the GCS went away
                self.conn.mav.send(msg)

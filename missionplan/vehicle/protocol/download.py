"""Download (read-back), ground-station side: we pull, and a stalled transfer is started again.

``Download.run`` makes up to ``retries + 1`` attempts; each asks for the list
(``_ask_count``) and then the items (``_fetch``). An attempt ends early, to be restarted with
MISSION_REQUEST_LIST after a short wait, when the vehicle ends its side (any MISSION_ACK that is
not ACCEPTED: PX4's MAV_MISSION_ERROR, ArduPilot's DENIED) or stays silent for two timeouts
while we keep asking. Only when every attempt failed does the download fail, saying why each
one ended. See ``transfer.py`` for why PX4 needs one request in flight.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from missionplan.mission.items import MissionItem
from missionplan.vehicle.link import Link
from missionplan.vehicle.opaque_id import opaque_id_of, with_opaque_id
from missionplan.vehicle.protocol.common import (
    ACCEPTED,
    MIN_RESEND_S,
    NO_QUIRKS,
    ProgressFn,
    Quirks,
    RetransmitTimer,
    TransferError,
    TransferSettings,
    describe_result,
)

RESTART_WAIT_S = 0.3  # listen this long before asking for the list again (lets stale items drain)
ITEM_TYPES = ["MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"]
Decode = Callable[[Any], MissionItem]


class Restart(Exception):
    """The vehicle ended its side of this attempt (or went silent); ask for the list again."""


class Download:
    def __init__(
        self,
        link: Link,
        settings: TransferSettings,
        decode: Decode,
        *,
        mission_type: int = 0,
        progress: ProgressFn | None = None,
        quirks: Quirks = NO_QUIRKS,
        round_trip_s: float | None = None,
        just_uploaded: bool = False,
    ) -> None:
        self.link, self.settings, self.decode = link, settings, decode
        self.mission_type, self.progress, self.quirks = mission_type, progress, quirks
        # right after an upload the vehicle may be busy storing it: no resend before that is over
        busy_floor = 2 * quirks.busy_after_upload_s if just_uploaded else 0.0
        self.timer = RetransmitTimer(settings.retry_interval, settings.timeout, max(busy_floor, MIN_RESEND_S))
        if round_trip_s is not None:
            self.timer.progressed(round_trip_s)
        self.window = 1 if quirks.download_in_order else max(1, settings.window)
        self.got: dict[int, MissionItem] = {}
        self._list: tuple[int, int] | None = None  # (count, opaque_id) of the last MISSION_COUNT
        self.restarts: list[str] = []
        self.requests = 0  # MISSION_REQUEST_INTs sent, all attempts

    def run(self) -> tuple[list[MissionItem], int]:
        """The vehicle's mission and its opaque_id (0 when the vehicle gives none)."""
        for attempt in range(self.settings.retries + 1):
            if attempt:
                self._drain(RESTART_WAIT_S)
            try:
                count, opaque_id = self._ask_count()
                items = self._fetch(count)
            except Restart as why:
                self.restarts.append(str(why))
                continue
            self._send_ack(opaque_id)
            return items, opaque_id
        raise TransferError(
            f"read-back failed {len(self.restarts)} times, restarted each time: " + "; ".join(self.restarts)
        )

    # ---- the list --------------------------------------------------------------------------

    def _ask_count(self) -> tuple[int, int]:
        """MISSION_REQUEST_LIST until MISSION_COUNT, backing off, for at least the spec's patience
        (``timeout * (retries + 1)``); a refusal is waited out and asked again."""
        ts, tc = self.link.target
        patience = self.settings.timeout * (self.settings.retries + 1)
        until = self.link.now() + patience
        refusal: str | None = None
        resends = 0
        while resends <= self.settings.retries or self.link.now() < until:
            self.link.mav.mission_request_list_send(ts, tc, self.mission_type)
            msg = self._recv_own(["MISSION_COUNT", "MISSION_ACK"], self.timer.after(resends))
            resends += 1
            if msg is None:
                continue
            if msg.get_type() == "MISSION_COUNT":
                return self._new_list(int(msg.count), opaque_id_of(msg))
            refusal = describe_result(int(msg.type))
            self._drain(self.timer.after(resends))
        if refusal is not None:
            raise Restart(f"the vehicle refused the list request ({refusal})")
        raise TransferError(f"the vehicle did not say how many items it holds ({resends} requests in {patience:g} s)")

    def _new_list(self, count: int, opaque_id: int) -> tuple[int, int]:
        if self.quirks.download_in_order or self._list != (count, opaque_id):
            self.got.clear()  # a sequence is asked again from 0; a new list is a new mission
        self._list = (count, opaque_id)
        return count, opaque_id

    # ---- the items -------------------------------------------------------------------------

    def _fetch(self, count: int) -> list[MissionItem]:
        asked: dict[int, tuple[float, int]] = {}  # seq -> (when last asked, resends)
        quiet_since = self.link.now()
        while len(self.got) < count:
            self._ask_due(count, asked)
            msg = self._recv_own(ITEM_TYPES, self._next_due(asked))
            if msg is None:
                self._check_silence(quiet_since, asked)
                continue
            if msg.get_type() == "MISSION_ACK" and msg.type != ACCEPTED:
                raise Restart(
                    f"the vehicle ended the download at item {len(self.got)} of {count}: "
                    f"{describe_result(int(msg.type))}"
                )
            if self._take(msg, count, asked):
                quiet_since = self.link.now()
        return [self.got[i] for i in range(count)]

    def _wanted(self, count: int) -> list[int]:
        """The next seqs to have in flight: one at a time for a vehicle that serves a sequence."""
        missing = (seq for seq in range(count) if seq not in self.got)
        return [seq for _, seq in zip(range(self.window), missing, strict=False)]

    def _ask_due(self, count: int, asked: dict[int, tuple[float, int]]) -> None:
        ts, tc = self.link.target
        now = self.link.now()
        for seq in self._wanted(count):
            when, resends = asked.get(seq, (None, -1))
            if when is not None and now - when < self.timer.after(resends):
                continue
            self.link.mav.mission_request_int_send(ts, tc, seq, self.mission_type)
            asked[seq] = (now, resends + 1)
            self.requests += 1

    def _next_due(self, asked: dict[int, tuple[float, int]]) -> float:
        now = self.link.now()
        waits = [when + self.timer.after(resends) - now for when, resends in asked.values()]
        return max(MIN_RESEND_S, min(waits, default=self.timer.rto))

    def _take(self, msg: Any, count: int, asked: dict[int, tuple[float, int]]) -> bool:
        """Keep an item that was asked for; True when it is new."""
        if msg.get_type() == "MISSION_ACK" or not self._expected(int(msg.seq), count):
            return False
        seq = int(msg.seq)
        when, resends = asked.pop(seq, (self.link.now(), 1))
        self.timer.floor = MIN_RESEND_S  # it answered: whatever kept it busy is over
        self.timer.progressed(self.link.now() - when if resends == 0 else None)  # Karn: none from resends
        self.got[seq] = self.decode(msg)
        if self.progress:
            self.progress("download", len(self.got), count)
        return True

    def _expected(self, seq: int, count: int) -> bool:
        """A missing item; from an in-order vehicle only the one asked for (a stale answer must
        not let us skip a request, or the vehicle would see the next one as out of sequence)."""
        if not 0 <= seq < count or seq in self.got:
            return False
        return not self.quirks.download_in_order or seq == self._wanted(count)[0]

    def _check_silence(self, quiet_since: float, asked: dict[int, tuple[float, int]]) -> None:
        quiet = self.link.now() - quiet_since
        if quiet > 2 * self.settings.timeout:
            resends = max((r for _, r in asked.values()), default=0)
            raise Restart(f"no item for {quiet:.1f} s ({resends} resends) at item {len(self.got)}")

    # ---- helpers ---------------------------------------------------------------------------

    def _recv_own(self, types: list[str], timeout: float) -> Any:
        """The next message of these types for this mission type, or None after ``timeout``."""
        deadline = self.link.now() + timeout
        while (left := deadline - self.link.now()) > 0:
            msg = self.link.recv(types, left)
            if msg is None:
                return None
            if getattr(msg, "mission_type", 0) == self.mission_type:
                return msg
        return None

    def _drain(self, seconds: float) -> None:
        """Wait, reading (and dropping) what the vehicle still sends."""
        deadline = self.link.now() + seconds
        while (left := deadline - self.link.now()) > 0:
            self.link.recv([*ITEM_TYPES, "MISSION_COUNT"], left)

    def _send_ack(self, opaque_id: int) -> None:
        ts, tc = self.link.target
        ack = self.link.mav.mission_ack_encode(ts, tc, ACCEPTED, self.mission_type)
        self.link.mav.send(with_opaque_id(ack, opaque_id) if opaque_id else ack)

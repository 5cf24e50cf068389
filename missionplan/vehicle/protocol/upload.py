"""Upload, ground-station side: the vehicle pulls, we answer; silence and a busy vehicle handled apart.

``Upload.run`` is the loop; ``_on_request`` answers requests, ``_on_ack`` ends (or not) the
transfer, ``_on_silence`` resends, and ``_wait_out_busy`` lets a busy PX4 time out its other
transfer. See ``transfer.py`` for the protocol rules they follow.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from missionplan.mission.items import MissionItem
from missionplan.vehicle.link import Link
from missionplan.vehicle.opaque_id import opaque_id_of
from missionplan.vehicle.protocol.common import (
    ACCEPTED,
    CANCELLED,
    ERROR,
    INVALID_SEQUENCE,
    NO_QUIRKS,
    PX4_TRANSFER_TIMEOUT,
    ProgressFn,
    Quirks,
    RetransmitTimer,
    TransferError,
    TransferSettings,
    UploadOutcome,
    cancel,
    describe_result,
    send_item,
)

SEND_AHEAD = 2  # items sent unasked after the one the vehicle is waiting for
TYPES = ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "STATUSTEXT"]


class Upload:
    def __init__(
        self,
        link: Link,
        items: Sequence[MissionItem],
        settings: TransferSettings,
        progress: ProgressFn | None = None,
        quirks: Quirks = NO_QUIRKS,
    ) -> None:
        self.link, self.items, self.settings, self.progress, self.quirks = link, items, settings, progress, quirks
        self.count = len(items)
        self.mission_type = items[0].mission_type if items else 0
        self.timer = RetransmitTimer(settings.retry_interval, settings.timeout)
        self.outcome = UploadOutcome(0.0, 0, 0)
        self.started = link.now()
        self._restart()
        self.busy_since: float | None = None
        self.start_overs = 0  # uploads begun again: the vehicle was in another transfer, or gave this one up
        self.error_at: int | None = None  # the item a mid-transfer ERROR last came after

    def _restart(self) -> None:
        self.current: int | None = None  # the item the vehicle asked for last
        self.sent_at = 0.0
        self.retried = False  # the current item was resent (no round-trip sample from it)
        self.sent_last = False  # the final item has gone out (asked for, or sent ahead)
        self.resent_after_last = False  # items went out again after the final one: an ACK may be to them
        self.requested: set[int] = set()
        self.silence = 0  # whole timeouts without a word from the vehicle
        self.last_heard = self.link.now()

    def run(self) -> UploadOutcome:
        self._send_count()
        while True:
            msg = self.link.recv(TYPES, self._patience())
            done = self._on_silence() if msg is None else self._on_message(msg)
            if done:
                self.outcome.seconds = self.link.now() - self.started
                self.outcome.round_trip_s = self.timer.srtt
                return self.outcome

    def _quick(self) -> bool:
        # Unless it restarts cleanly, COUNT is only repeated after a full timeout (PX4 says busy)
        return self.current is not None or self.quirks.count_restarts

    def _patience(self) -> float:
        return self.timer.rto if self._quick() else self.settings.timeout

    def _send_count(self) -> None:
        ts, tc = self.link.target
        self.link.mav.mission_count_send(ts, tc, self.count, self.mission_type)

    def _resend(self) -> None:
        self.outcome.resends += 1
        self.resent_after_last = self.resent_after_last or self.sent_last
        if self.current is None:
            self._send_count()
        else:
            send_item(self.link, self.items[self.current])

    # ---- silence ---------------------------------------------------------------------------

    def _on_silence(self) -> bool:
        """Nothing came: resend quickly within a timeout, count whole timeouts; True ends the upload."""
        if self.link.now() - self.last_heard < self.settings.timeout and self._quick():
            self._fast_retransmit()
            return False
        self.silence += 1
        self.last_heard = self.link.now()
        if self.sent_last:
            # Every item has gone out and the vehicle has been quiet for a whole timeout (it would
            # have asked again for a missing one): its ACK was probably lost; the read-back decides.
            self.outcome.ack_missing = True
            return True
        if self.silence > self.settings.retries:
            cancel(self.link, self.mission_type)
            where = f"after item {max(self.requested)} of {self.count}" if self.requested else "before any request"
            raise TransferError(
                f"the vehicle stopped answering {where} ({self.settings.retries} resends, "
                f"{self.settings.timeout:g} s apart); upload cancelled"
            )
        self._resend()
        return False

    def _fast_retransmit(self) -> None:
        self._resend()
        self.timer.back_off()
        if self.current is None:
            return
        self.retried = True
        if self.quirks.send_ahead:
            ahead = range(self.current + 1, min(self.current + 1 + SEND_AHEAD, self.count))
            for seq in ahead:
                send_item(self.link, self.items[seq])
            self.sent_last = self.sent_last or (len(ahead) > 0 and ahead[-1] == self.count - 1)

    # ---- messages --------------------------------------------------------------------------

    def _on_message(self, msg: Any) -> bool:
        if msg.get_type() == "STATUSTEXT":
            self.outcome.vehicle_said.append(str(msg.text))
            return False
        if getattr(msg, "mission_type", 0) != self.mission_type:
            return False
        self.last_heard, self.silence = self.link.now(), 0
        if msg.get_type() == "MISSION_ACK":
            return self._on_ack(msg)
        self._on_request(int(msg.seq))
        return False

    def _on_request(self, seq: int) -> None:
        """Answer what was asked (duplicates and repeats too), with MISSION_ITEM_INT."""
        if not 0 <= seq < self.count:
            self._start_over(f"the vehicle asked for item {seq} of {self.count}")
            return
        self.busy_since = None
        now = self.link.now()
        if self.current is not None and seq > self.current:
            # moved on (past items sent ahead, too): the backed-off timer resets; a round-trip
            # sample only from a request answered once, for the very next item (Karn)
            clean = seq == self.current + 1 and not self.retried
            self.timer.progressed(now - self.sent_at if clean else None)
        self.retried = False
        self.current, self.sent_at = seq, now
        send_item(self.link, self.items[seq])
        self.sent_last = self.sent_last or seq + 1 == self.count
        if seq not in self.requested:
            self.requested.add(seq)
            if self.progress:
                self.progress("upload", len(self.requested), self.count)

    def _on_ack(self, msg: Any) -> bool:
        if msg.type == ACCEPTED and not self.sent_last:
            self._start_over(f"the vehicle accepted the upload before item {self.count - 1} was asked for")
            return False
        if msg.type == ACCEPTED:
            self.outcome.opaque_id = opaque_id_of(msg)
            return True
        if msg.type == INVALID_SEQUENCE:
            return False  # ArduPilot: the transfer goes on, it asks again
        if msg.type == ERROR and self.resent_after_last:
            # after its ACCEPTED was lost, a vehicle answers an item resent outside any transfer with
            # ERROR (ArduPilot: not receiving; PX4: "IGN MISSION_ITEM: No transfer"): the read-back decides
            self.outcome.ack_missing = True
            self.outcome.notes.append(
                "the vehicle answered a resent item with MAV_MISSION_ERROR after the last "
                "one: taken as a lost ACK, the read-back decided"
            )
            return True
        if self._busy(int(msg.type)):
            self._wait_out_busy()
            return False
        last = max(self.requested) if self.requested else None
        if last is not None and self._given_up(int(msg.type), last):
            return False
        raise TransferError(
            "the vehicle rejected the upload"
            + (f" at item {last}" if last is not None else "")
            + f": {describe_result(msg.type)}",
            result=int(msg.type),
            seq=last,
        )

    def _given_up(self, result: int, last: int) -> bool:
        """The vehicle gave the transfer up mid-way, not the mission: ArduPilot cancels an upload it
        has heard nothing of for 8 s (``MissionItemProtocol::update``: OPERATION_CANCELLED) and,
        that ACK lost, answers the next item with ERROR (``GCS_MAVLINK::handle_mission_item``: not
        receiving). Start again; an ERROR at the same item twice is the item's, and is raised."""
        if result == CANCELLED or (result == ERROR and last != self.error_at):
            self.error_at = last if result == ERROR else None
            given_up = f"the vehicle gave the upload up at item {last} ({describe_result(result)})"
            self._start_over(given_up, "its link lost what we sent", "the link loses too much")
            return True
        return False

    def _start_over(
        self,
        why: str,
        cause: str = "another transfer of another length",
        exhausted: str = "another transfer keeps the vehicle busy",
    ) -> None:
        """Cancel the transfer and send the count again: the vehicle is in a transfer of another
        length (an unfinished upload with our ids: PX4 takes a new MISSION_COUNT before item 0 as a
        repeat of the old one and keeps the old count; or a late ACK of the previous upload), or
        it gave this one up (``_given_up``). At most ``settings.retries`` times."""
        self.start_overs += 1
        if self.start_overs > self.settings.retries:
            raise TransferError(f"{why}, {self.start_overs} times: {exhausted}")
        self.outcome.notes.append(f"{why} ({cause}); started again")
        cancel(self.link, self.mission_type)
        self._restart()
        self._send_count()

    # ---- a busy vehicle --------------------------------------------------------------------

    def _busy(self, result: int) -> bool:
        # PX4's "busy" ERROR comes before it asks for an item; once it has asked in this attempt,
        # ERROR refuses that item (a fence of under 3 vertices, say) and must end the upload
        if not (self.quirks.error_means_busy and result == ERROR) or self.current is not None:
            return False
        now = self.link.now()
        self.busy_since = self.busy_since if self.busy_since is not None else now
        return now - self.busy_since < self.settings.busy_wait

    def _wait_out_busy(self) -> None:
        """PX4 answers MAV_MISSION_ERROR to everything while another (or a stalled) transfer runs,
        and drops that one 5 s after its last message: stop answering, wait that long, start again."""
        self.outcome.vehicle_said.append("vehicle busy (MAV_MISSION_ERROR); waiting for its transfer to time out")
        deadline = self.link.now() + PX4_TRANSFER_TIMEOUT + 0.5
        while (left := deadline - self.link.now()) > 0:
            msg = self.link.recv(["STATUSTEXT"], left)
            if msg is not None and "timeout" in str(msg.text).lower():
                break
        self._restart()
        self._send_count()


def upload(
    link: Link,
    items: Sequence[MissionItem],
    settings: TransferSettings,
    progress: ProgressFn | None = None,
    quirks: Quirks = NO_QUIRKS,
) -> UploadOutcome:
    return Upload(link, items, settings, progress, quirks).run()

"""The MAVLink mission protocol, ground-station side, over a ``Link``.

Upload: the vehicle pulls (MISSION_COUNT, then it requests each item). Both MISSION_REQUEST
(ArduPilot asks with it) and MISSION_REQUEST_INT are answered with MISSION_ITEM_INT; duplicate
and out-of-order requests are answered as asked. Not every ACK ends a transfer: ArduPilot sends
INVALID_SEQUENCE and carries on. A PX4 that is still busy with a stalled transfer answers
MAV_MISSION_ERROR to everything for about 5 s, so an error before the first request is waited
out and retried. When the vehicle says nothing for ``timeout`` s the last message is sent again,
up to ``retries`` times (the spec's and QGroundControl's 1.5 s and 5), then the upload is
cancelled with MISSION_ACK(OPERATION_CANCELLED).

Download: we pull, keeping a few requests in flight and asking again for any item that has not
come within ``retry_interval`` (QGroundControl's 250 ms), then ACK the vehicle.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from missionplan.errors import MissionPlanError
from missionplan.mission import MissionItem, to_e7
from missionplan.vehicle.link import Link, mavlink
from missionplan.vehicle.opaque_id import opaque_id_of, with_opaque_id

ProgressFn = Callable[[str, int, int], None]  # (what, done, total)

RESULTS = {
    0: "accepted",
    1: "generic error (PX4 says this while it is busy with another transfer)",
    2: "coordinate frame not supported",
    3: "command not supported",
    4: "mission does not fit in the vehicle's storage",
    5: "an item is invalid",
    6: "param1 invalid",
    7: "param2 invalid",
    8: "param3 invalid",
    9: "param4 invalid",
    10: "x / latitude invalid",
    11: "y / longitude invalid",
    12: "z / altitude invalid",
    13: "item received out of sequence",
    14: "denied (the vehicle is busy or another ground station is transferring)",
    15: "operation cancelled",
}
ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
ERROR = mavlink.MAV_MISSION_ERROR
INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED


def describe_result(code: int) -> str:
    name = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    label = name.name if name is not None else f"MAV_MISSION_RESULT {code}"
    return f"{label}: {RESULTS.get(code, 'unknown result')}"


class TransferError(MissionPlanError):
    """The vehicle refused the transfer or stopped answering; ``result`` is its MAV_MISSION_RESULT."""

    exit_code = 6

    def __init__(self, message: str, result: int | None = None, seq: int | None = None) -> None:
        super().__init__(message)
        self.result = result
        self.seq = seq


@dataclass(frozen=True)
class TransferSettings:
    timeout: float = 1.5  # seconds of vehicle silence before we send again
    retries: int = 5
    retry_interval: float = 0.25  # download: ask again for an item after this long
    busy_wait: float = 12.0  # how long to wait out a busy PX4 (its stalled transfers time out at 5 s)
    window: int = 5  # download: requests in flight


@dataclass
class UploadOutcome:
    seconds: float
    opaque_id: int
    resends: int
    vehicle_said: list[str] = field(default_factory=list)
    ack_missing: bool = False  # no ACK came after the last item; only the read-back can confirm
    round_trip_s: float | None = None  # smoothed request-to-request time, None when never measured


def send_item(link: Link, item: MissionItem) -> None:
    ts, tc = link.target
    link.mav.mission_item_int_send(
        ts, tc, item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, item.mission_type,
    )  # fmt: skip


def cancel(link: Link, mission_type: int = 0) -> None:
    ts, tc = link.target
    link.mav.mission_ack_send(ts, tc, CANCELLED, mission_type)


class _RetransmitTimer:
    """Adaptive retry timer (TCP-style smoothed round trip): quick on loopback, patient on radios."""

    def __init__(self, initial: float, ceiling: float) -> None:
        self.rto = initial
        self.ceiling = ceiling
        self.srtt: float | None = None

    def progressed(self, rtt: float | None) -> None:
        """The exchange moved on; ``rtt`` is its round trip when it needed no resend."""
        if rtt is not None:
            self.srtt = rtt if self.srtt is None else 0.875 * self.srtt + 0.125 * rtt
        if self.srtt is not None:
            self.rto = min(max(3.0 * self.srtt, 0.02), self.ceiling)

    def back_off(self) -> None:
        self.rto = min(self.rto * 2.0, self.ceiling)


@dataclass(frozen=True)
class Quirks:
    """What a vehicle tolerates, which lets a lossy upload recover faster than its own retries.

    ``send_ahead``: an item out of sequence is ignored (PX4) or answered INVALID_SEQUENCE with the
    transfer going on (ArduPilot), so when the vehicle goes quiet the next items are sent unasked
    too, covering its lost requests instead of waiting for its re-request (250 ms PX4, 1 s
    ArduPilot). ``count_restarts``: a repeated MISSION_COUNT restarts cleanly (ArduPilot), where
    PX4 would answer busy, so a lost COUNT is repeated quickly. ``error_means_busy``: PX4's
    MAV_MISSION_ERROR says "busy" (wait and retry); elsewhere it is a real refusal.
    """

    send_ahead: bool = False
    count_restarts: bool = False
    error_means_busy: bool = False  # PX4 answers MAV_MISSION_ERROR while another transfer runs


SEND_AHEAD = 2  # items sent unasked after the one the vehicle is waiting for
PX4_TRANSFER_TIMEOUT = 5.0  # PX4 drops a transfer this long after its last message


def _wait_quietly(link: Link, seconds: float) -> None:
    """Listen without answering (a busy vehicle's requests belong to another transfer)."""
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        msg = link.recv(["STATUSTEXT"], left)
        if msg is not None and "timeout" in str(msg.text).lower():
            return


def upload(
    link: Link,
    items: Sequence[MissionItem],
    settings: TransferSettings,
    progress: ProgressFn | None = None,
    quirks: Quirks = Quirks(),
) -> UploadOutcome:
    ts, tc = link.target
    mission_type = items[0].mission_type if items else 0
    count = len(items)
    started = time.monotonic()
    outcome = UploadOutcome(0.0, 0, 0)
    timer = _RetransmitTimer(settings.retry_interval, settings.timeout)

    def send_count() -> None:
        link.mav.mission_count_send(ts, tc, count, mission_type)

    send_count()
    current: int | None = None  # the item the vehicle asked for last
    sent_at = 0.0
    retried = False
    sent_last = False  # the final item has gone out (asked for, or sent ahead)
    requested: set[int] = set()
    silence = 0
    last_heard = time.monotonic()
    busy_since: float | None = None
    types = ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "STATUSTEXT"]
    while True:
        # Unless it restarts cleanly, COUNT is only repeated after a full timeout (PX4 says busy)
        quick = current is not None or quirks.count_restarts
        msg = link.recv(types, timer.rto if quick else settings.timeout)
        now = time.monotonic()
        if msg is None:
            if now - last_heard < settings.timeout and quick:
                outcome.resends += 1
                if current is None:
                    send_count()
                    timer.back_off()
                    continue
                send_item(link, items[current])  # fast retransmit
                if quirks.send_ahead:
                    ahead = range(current + 1, min(current + 1 + SEND_AHEAD, count))
                    for seq in ahead:
                        send_item(link, items[seq])
                    sent_last = sent_last or (len(ahead) > 0 and ahead[-1] == count - 1)
                retried = True
                timer.back_off()
                continue
            silence += 1
            last_heard = now
            if sent_last and silence >= 1:
                # Every item has gone out and the vehicle has been quiet for a whole timeout (it would
                # have asked again for a missing one): its ACK was probably lost. The read-back that
                # follows every upload decides.
                outcome.seconds = now - started
                outcome.ack_missing = True
                outcome.round_trip_s = timer.srtt
                return outcome
            if silence > settings.retries:
                cancel(link, mission_type)
                where = f"after item {max(requested)} of {count}" if requested else "before asking for any item"
                raise TransferError(
                    f"the vehicle stopped answering {where} ({settings.retries} resends, "
                    f"{settings.timeout:g} s apart); upload cancelled"
                )
            outcome.resends += 1
            if current is None:
                send_count()
            else:
                send_item(link, items[current])
            continue
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            outcome.vehicle_said.append(str(msg.text))
            continue
        if getattr(msg, "mission_type", 0) != mission_type:
            continue
        last_heard, silence = now, 0
        if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            if not 0 <= msg.seq < count:
                continue
            busy_since = None
            if current is not None and msg.seq == current + 1:
                timer.progressed(None if retried else now - sent_at)  # Karn: no samples from resends
            retried = False
            current = int(msg.seq)
            send_item(link, items[current])
            sent_at = now
            sent_last = sent_last or current + 1 == count
            if current not in requested:
                requested.add(current)
                if progress:
                    progress("upload", len(requested), count)
            continue
        # MISSION_ACK
        if msg.type == ACCEPTED:
            outcome.seconds = now - started
            outcome.opaque_id = opaque_id_of(msg)
            outcome.round_trip_s = timer.srtt
            return outcome
        if msg.type == INVALID_SEQUENCE:
            continue  # ArduPilot: the transfer goes on, it asks again
        busy = quirks.error_means_busy and msg.type == ERROR
        if busy and (busy_since is None or now - busy_since < settings.busy_wait):
            # PX4 answers MAV_MISSION_ERROR to everything while another (or a stalled) transfer
            # runs, and times that one out 5 s after its last message: stop answering its
            # requests, wait that long, then start again.
            busy_since = busy_since if busy_since is not None else now
            outcome.vehicle_said.append("vehicle busy (MAV_MISSION_ERROR); waiting for its transfer to time out")
            _wait_quietly(link, PX4_TRANSFER_TIMEOUT + 0.5)
            current, sent_last, retried = None, False, False
            requested.clear()
            last_heard = time.monotonic()
            send_count()
            continue
        raise TransferError(
            "the vehicle rejected the upload"
            + (f" at item {max(requested)}" if requested else "")
            + f": {describe_result(msg.type)}",
            result=int(msg.type),
            seq=max(requested) if requested else None,
        )


def download(
    link: Link,
    settings: TransferSettings,
    mission_type: int = 0,
    progress: ProgressFn | None = None,
    round_trip_s: float | None = None,
) -> tuple[list[MissionItem], int]:
    """The vehicle's mission and its opaque_id (0 when the vehicle gives none).

    A vehicle still busy with a transfer (ArduPilot says DENIED, PX4 says nothing) is asked
    again until ``timeout * (retries + 1)`` has passed without an answer.
    """
    ts, tc = link.target
    patience = settings.timeout * (settings.retries + 1)
    deadline = time.monotonic() + patience
    # ask again after settings.retry_interval, or sooner on a link measured to be quick
    retry = (
        settings.retry_interval if round_trip_s is None else min(settings.retry_interval, max(0.03, 4 * round_trip_s))
    )
    count_msg = None
    refused: int | None = None
    while count_msg is None and time.monotonic() < deadline:
        link.mav.mission_request_list_send(ts, tc, mission_type)
        msg = link.recv(["MISSION_COUNT", "MISSION_ACK"], retry * 2)
        if msg is None or getattr(msg, "mission_type", 0) != mission_type:
            continue
        if msg.get_type() == "MISSION_ACK":
            refused = int(msg.type)
            time.sleep(retry)
            continue
        count_msg = msg
    if count_msg is None:
        why = f": {describe_result(refused)}" if refused is not None else ""
        raise TransferError(f"the vehicle did not say how many items it holds within {patience:g} s{why}", refused)
    count, opaque_id = int(count_msg.count), opaque_id_of(count_msg)

    got: dict[int, MissionItem] = {}
    asked: dict[int, float] = {}
    last_progress = time.monotonic()
    while len(got) < count:
        now = time.monotonic()
        outstanding = [seq for seq in asked if seq not in got]
        fresh = (seq for seq in range(count) if seq not in asked)
        due = [seq for seq in outstanding if now - asked[seq] >= retry]
        due += [seq for _, seq in zip(range(settings.window - len(outstanding)), fresh, strict=False)]
        for seq in due:
            link.mav.mission_request_int_send(ts, tc, seq, mission_type)
            asked[seq] = now
        msg = link.recv(["MISSION_ITEM_INT", "MISSION_ITEM"], retry)
        if msg is not None and getattr(msg, "mission_type", 0) == mission_type and 0 <= msg.seq < count:
            if msg.seq not in got:
                got[msg.seq] = item_from_message(msg)
                last_progress = time.monotonic()
                if progress:
                    progress("download", len(got), count)
            continue
        if time.monotonic() - last_progress > patience:
            raise TransferError(f"download stalled at {len(got)} of {count} items")
    ack = link.mav.mission_ack_encode(ts, tc, ACCEPTED, mission_type)
    link.mav.send(with_opaque_id(ack, opaque_id) if opaque_id else ack)
    return [got[i] for i in range(count)], opaque_id


def clear(link: Link, settings: TransferSettings, mission_type: int = 0) -> None:
    ts, tc = link.target
    for _ in range(settings.retries + 1):
        link.mav.mission_clear_all_send(ts, tc, mission_type)
        msg = link.recv(["MISSION_ACK"], settings.timeout)
        if msg is not None:
            if msg.type != ACCEPTED:
                raise TransferError(f"the vehicle refused to clear its mission: {describe_result(msg.type)}", msg.type)
            return
    raise TransferError("the vehicle did not answer MISSION_CLEAR_ALL")


def item_from_message(msg: Any) -> MissionItem:
    """A MISSION_ITEM_INT or (float, degrees) MISSION_ITEM as a MissionItem."""
    integer = msg.get_type() == "MISSION_ITEM_INT"
    return MissionItem(
        seq=int(msg.seq),
        frame=int(msg.frame),
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x=int(msg.x) if integer else to_e7(msg.x),
        y=int(msg.y) if integer else to_e7(msg.y),
        z=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", 0)),
    )

"""What both directions of the mission protocol share: results, settings, quirks, the resend timer.

See ``transfer.py`` for how uploads and downloads use them and why.
"""

from __future__ import annotations

import statistics
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from missionplan.errors import ExitCode, MissionPlanError
from missionplan.mission.items import ITEM_FIELDS, Autopilot, MissionItem
from missionplan.vehicle.link import Link, mavlink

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
PX4_TRANSFER_TIMEOUT = 5.0  # PX4 drops a transfer this long after its last message
PX4_RETRY_S = 0.25  # PX4's own MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
MIN_RESEND_S = 0.02  # never resend faster than this, however quick the link


def describe_result(code: int) -> str:
    name = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    label = name.name if name is not None else f"MAV_MISSION_RESULT {code}"
    return f"{label}: {RESULTS.get(code, 'unknown result')}"


class TransferError(MissionPlanError):
    """The vehicle refused the transfer or stopped answering; ``result`` is its MAV_MISSION_RESULT."""

    exit_code = ExitCode.UPLOAD_FAILED

    def __init__(self, message: str, result: int | None = None, seq: int | None = None) -> None:
        super().__init__(message)
        self.result = result
        self.seq = seq


@dataclass(frozen=True)
class TransferSettings:
    timeout: float = 1.5  # seconds of vehicle silence before we send again
    retries: int = 5
    retry_interval: float = 0.25  # download: first resend of an item request (then adaptive)
    busy_wait: float = 12.0  # how long to wait out a busy PX4 (its stalled transfers time out at 5 s)
    window: int = 5  # download: requests in flight, where the vehicle answers them in any order


@dataclass(frozen=True)
class Quirks:
    """What a vehicle tolerates, which lets a transfer recover faster than the vehicle's own retries.

    ``send_ahead``: during an upload an item out of sequence is ignored (PX4) or answered
    INVALID_SEQUENCE with the transfer going on (ArduPilot), so when the vehicle goes quiet the
    next items are sent unasked too. ``count_restarts``: a repeated MISSION_COUNT restarts cleanly
    (ArduPilot), where PX4 would answer busy. ``error_means_busy``: PX4's MAV_MISSION_ERROR says
    "busy" (wait and retry); elsewhere it is a real refusal. ``download_in_order``: the vehicle
    serves a download as a sequence and ends it on any other request (PX4; and so, to be safe,
    any vehicle we know nothing of), so one request is in flight; ArduPilot answers any item
    asked for. ``busy_after_upload_s``: how long the vehicle is slow to answer right after
    storing a mission (PX4: about 100 ms).
    """

    send_ahead: bool = False
    count_restarts: bool = False
    error_means_busy: bool = False
    download_in_order: bool = True
    busy_after_upload_s: float = 0.0


NO_QUIRKS = Quirks()  # a vehicle we know nothing of: strict about sequence, no shortcuts


def quirks_for(autopilot: int) -> Quirks:
    if autopilot == Autopilot.ARDUPILOTMEGA:
        return Quirks(send_ahead=True, count_restarts=True, download_in_order=False)
    if autopilot == Autopilot.PX4:
        return Quirks(send_ahead=True, error_means_busy=True, busy_after_upload_s=0.15)
    return Quirks()


@dataclass
class UploadOutcome:
    seconds: float
    opaque_id: int
    resends: int
    vehicle_said: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what the transfer had to work around
    ack_missing: bool = False  # no ACK came after the last item; only the read-back can confirm
    round_trip_s: float | None = None  # smoothed request-to-request time, None when never measured

    @property
    def accepted(self) -> bool:
        """The vehicle acknowledged the whole mission (MAV_MISSION_ACCEPTED)."""
        return not self.ack_missing


class RetransmitTimer:
    """Adaptive resend timer: three times the median of the last round trips, backed off on resends.

    A median, not TCP's smoothed mean: on a lossy link many samples hide the vehicle's own
    re-request (ArduPilot's 1 s), and a mean of them would hold the timer near its ceiling.
    """

    def __init__(self, initial: float, ceiling: float, floor: float = MIN_RESEND_S) -> None:
        self.rto = self.initial = initial
        self.ceiling = ceiling
        self.floor = floor
        self.samples: deque[float] = deque(maxlen=9)

    @property
    def srtt(self) -> float | None:
        """The round trip the timer works from (None before the first sample)."""
        return statistics.median(self.samples) if self.samples else None

    def progressed(self, rtt: float | None) -> None:
        """The exchange moved on; ``rtt`` is its round trip when it needed no resend (Karn)."""
        if rtt is not None:
            self.samples.append(rtt)
        estimate = 3.0 * statistics.median(self.samples) if self.samples else self.initial
        self.rto = min(max(estimate, self.floor), self.ceiling)  # progress undoes the back-off

    def back_off(self) -> None:
        self.rto = min(max(self.rto, self.floor) * 2.0, self.ceiling)

    def after(self, resends: int) -> float:
        """How long to wait for an answer to a request already sent ``resends`` times again."""
        return min(max(self.rto, self.floor) * 1.5 ** min(resends, 10), self.ceiling)


def send_item(link: Link, item: MissionItem) -> None:
    ts, tc = link.target
    link.mav.mission_item_int_send(ts, tc, *(getattr(item, name) for name in ITEM_FIELDS))


def cancel(link: Link, mission_type: int = 0) -> None:
    ts, tc = link.target
    link.mav.mission_ack_send(ts, tc, CANCELLED, mission_type)

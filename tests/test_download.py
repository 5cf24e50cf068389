"""The read-back (download) against scripted vehicles on a virtual clock: PX4's trace from
px4-readback-stall.md replayed, and the restart that recovers from it.

The clock advances only while the code under test waits (``FakeLink.recv``), so nothing here
depends on wall-clock time; bounds are on requests and restarts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from missionplan.mission.items import Autopilot, MissionItem, build_mission, for_autopilot
from missionplan.vehicle.link import mavlink
from missionplan.vehicle.protocol import transfer
from missionplan.vehicle.protocol.transfer import TransferError, TransferSettings
from missionplan.vehicle.verify import compare

HOME = (47.3769, 8.5417, 488.0)
WPS = np.array([[HOME[0], HOME[1], 10.0]] + [[HOME[0] + 1e-4 * i, HOME[1] + 1.3e-4 * i, 10.0 + i] for i in range(1, 6)])


class ScriptedPx4:
    """PX4's download side (handle_mission_request_list / _request_both), on a virtual clock.

    Messages are handled in the order they came; while ``busy_s`` lasts (storing the mission just
    uploaded) none is, as in PX4's MAVLink receiver blocked in a dataman read. Scripted faults:
    end the first (or every) transfer after that many items with MISSION_ACK(ERROR), or silently.
    """

    def __init__(
        self,
        items: list[MissionItem],
        busy_s: float = 0.0,
        end_after: int | None = None,
        every_transfer: bool = False,
        ack_the_end: bool = True,
    ) -> None:
        self.items, self.busy_until = items, busy_s
        self.end_after, self.every_transfer, self.ack_the_end = end_after, every_transfer, ack_the_end
        self.enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.inbox: list[tuple[float, tuple[Any, ...]]] = []  # (arrival, what the GCS sent)
        self.outbox: list[tuple[float, Any]] = []
        self.clock = 0.0  # when the vehicle handled its last message
        self.sending, self.seq, self.sent_in_transfer = False, 0, 0
        self.list_requests = self.errors_sent = self.acks_received = self.max_requests_queued = 0

    def receive(self, what: tuple[Any, ...], at: float) -> None:
        self.inbox.append((at + 0.0005, what))
        queued = sum(1 for arrival, w in self.inbox if w[0] == "request" and arrival <= self.busy_until)
        self.max_requests_queued = max(self.max_requests_queued, queued)

    def run_until(self, t: float) -> None:
        while self.inbox and self._start(*self.inbox[0]) <= t:
            arrival, what = self.inbox.pop(0)
            self.clock = self._start(arrival, what)
            getattr(self, "on_" + what[0])(*what[1:])

    def _start(self, arrival: float, what: tuple[Any, ...]) -> float:
        """In order; an item request waits for storage (``send_mission_item``'s blocking readSync)."""
        start = max(arrival, self.clock)
        return max(start, self.busy_until) if what[0] == "request" else start

    def send(self, msg: Any) -> None:
        self.outbox.append((self.clock + 0.0005, msg))

    def on_list(self) -> None:
        self.list_requests += 1
        self.sending, self.seq, self.sent_in_transfer = True, 0, 0
        self.send(self.enc.mission_count_encode(255, 190, len(self.items), 0))

    def on_request(self, seq: int) -> None:
        if not self.sending:
            return  # idle: "silently ignored"
        if seq == self.seq:
            self.seq += 1
        elif seq != self.seq - 1:
            self._end(True)  # "WPM: REJ. CMD: Req. WP was unexpected"
            return
        it = self.items[seq]
        self.send(
            self.enc.mission_item_int_encode(
                255,
                190,
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                0,
            )
        )
        self.sent_in_transfer += 1
        scripted = self.every_transfer or self.list_requests == 1
        if scripted and self.sent_in_transfer == self.end_after:
            self._end(self.ack_the_end)

    def on_ack(self, result: int) -> None:
        self.acks_received += 1
        self.sending = False

    def _end(self, ack: bool) -> None:
        self.sending = False
        if ack:
            self.errors_sent += 1
            self.send(self.enc.mission_ack_encode(255, 190, mavlink.MAV_MISSION_ERROR, 0))


class FakeLink:
    """The part of ``Link`` the transfer uses; its clock moves only while the code under test waits."""

    target = (1, 1)

    def __init__(self, vehicle: ScriptedPx4) -> None:
        self.vehicle, self.t = vehicle, 0.0
        self.mav = self

    def now(self) -> float:
        return self.t

    def recv(self, types: list[str], timeout: float) -> Any:
        deadline = self.t + timeout
        while True:
            self.vehicle.run_until(deadline)
            out = self.vehicle.outbox
            if not out or out[0][0] > deadline:
                self.t = deadline
                return None
            when, msg = out.pop(0)
            self.t = max(self.t, when)
            if msg.get_type() in types:
                return msg

    # what the transfer sends (pymavlink's ``mav`` methods)
    def mission_request_list_send(self, ts: int, tc: int, mission_type: int) -> None:
        self.vehicle.receive(("list",), self.t)

    def mission_request_int_send(self, ts: int, tc: int, seq: int, mission_type: int) -> None:
        self.vehicle.receive(("request", seq), self.t)

    def mission_ack_encode(self, ts: int, tc: int, result: int, mission_type: int) -> Any:
        return mavlink.MAVLink_mission_ack_message(ts, tc, result, mission_type)

    def send(self, msg: Any) -> None:
        self.vehicle.receive(("ack", msg.type), self.t)


SEVEN = for_autopilot(build_mission(WPS), Autopilot.PX4)  # 7 items, as in px4-readback-stall.md


def read_back(vehicle: ScriptedPx4, settings: TransferSettings | None = None) -> Any:
    """A download as ``PymavlinkSession.download`` makes one right after an upload to PX4."""
    return transfer.Download(
        FakeLink(vehicle),
        settings or TransferSettings(),
        transfer.item_from_message,  # type: ignore[arg-type]
        quirks=transfer.quirks_for(Autopilot.PX4),
        round_trip_s=0.001,
        just_uploaded=True,
    )


def test_the_px4_trace_ending_in_mav_mission_error_is_restarted_and_recovers() -> None:
    px4 = ScriptedPx4(SEVEN, busy_s=0.1, end_after=5)  # answers 0-4, then ACK ERROR
    download = read_back(px4)
    items, _ = download.run()
    assert compare(SEVEN, items, Autopilot.PX4) == []
    assert px4.list_requests == 2, "one MISSION_REQUEST_LIST more, after the ERROR"
    assert len(download.restarts) == 1 and "MAV_MISSION_ERROR" in download.restarts[0]
    assert download.requests <= 3 * len(SEVEN), "a bounded number of requests"
    px4.run_until(download.link.t + 1.0)
    assert px4.acks_received == 1, "and the finished download is ACKed"


def test_a_download_never_sends_ahead_to_px4_so_its_busy_time_ends_nothing() -> None:
    px4 = ScriptedPx4(SEVEN, busy_s=0.1)  # PX4's own rules: only the next seq or the last one again
    download = read_back(px4)
    items, _ = download.run()
    assert compare(SEVEN, items, Autopilot.PX4) == []
    assert download.restarts == [] and px4.errors_sent == 0
    assert px4.max_requests_queued == 1, "one request in flight while PX4 was busy"


def test_the_scripted_px4_reproduces_the_trace_when_requests_are_sent_ahead() -> None:
    px4 = ScriptedPx4(SEVEN, busy_s=0.1)
    ahead = transfer.Quirks(download_in_order=False)  # the old behaviour: 5 requests in flight, quick resends
    once = TransferSettings(retries=0)
    with pytest.raises(TransferError, match="ended the download at item 5 of 7: MAV_MISSION_ERROR"):
        transfer.Download(FakeLink(px4), once, transfer.item_from_message, quirks=ahead, round_trip_s=0.001).run()  # type: ignore[arg-type]
    assert px4.errors_sent == 1 and px4.max_requests_queued > 5, "resent requests queued behind the busy read"


def test_a_vehicle_that_goes_quiet_mid_download_is_asked_for_the_list_again() -> None:
    px4 = ScriptedPx4(SEVEN, end_after=5, ack_the_end=False)  # its ERROR ACK was lost
    download = read_back(px4)
    items, _ = download.run()
    assert compare(SEVEN, items, Autopilot.PX4) == []
    assert px4.list_requests == 2 and "no item for" in download.restarts[0]


def test_a_download_that_never_completes_fails_after_its_restarts() -> None:
    px4 = ScriptedPx4(SEVEN, end_after=5, every_transfer=True)
    settings = TransferSettings(retries=2)
    download = read_back(px4, settings)
    with pytest.raises(TransferError, match="read-back failed 3 times"):
        download.run()
    assert px4.list_requests == settings.retries + 1

"""Upload, read back and verify against the bundled emulator in both dialects: real UDP on
loopback, with faults. (The download's recovery against scripted vehicles: test_download.py.)

No test here is decided by wall-clock time: bounds are on resends and outcomes; timings are in
benchmarks/bench_upload.py.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from missionplan.mission.items import Autopilot, Mission, build_mission
from missionplan.vehicle.link import Link, LinkError, Vehicle
from missionplan.vehicle.protocol import transfer
from missionplan.vehicle.protocol.common import UploadOutcome
from missionplan.vehicle.protocol.transfer import TransferError, TransferSettings
from missionplan.vehicle.verified_upload import UploadFailed, UploadReport, open_session, upload_mission
from sitl import Faults, VehicleEmulator
from tests.conftest import free_udp_port

HOME = (47.3769, 8.5417, 488.0)
WPS = np.array(
    [[HOME[0], HOME[1], 10.0]] + [[HOME[0] + 1e-4 * i, HOME[1] + 1.3e-4 * i, 10.0 + i] for i in range(1, 48)]
)
MISSION = build_mission(WPS, end="land", speed=5.0, acceptance_radius=1.0)  # 50 items (51 on ArduPilot)
FAST = TransferSettings(timeout=0.5, retries=3)
SHORT = WPS[:6]
ROUND_TRIP = np.vstack([SHORT, SHORT[-2::-1]])  # --end home: the planned way back, a hold at the goal
OPTIONS = {  # what each CLI option puts in the mission (cli._mission_step)
    "plain": build_mission(SHORT),
    "acceptance-radius 2.5": build_mission(SHORT, acceptance_radius=2.5),
    "speed 9": build_mission(SHORT, speed=9.0),
    "end home": build_mission(ROUND_TRIP, holds={len(SHORT) - 1: 2.0}),
    "end rtl-direct": build_mission(SHORT, end="rtl-direct"),
    "hold times 2.5": build_mission(SHORT, holds={2: 2.5, 4: 1.0}),
}
VEHICLES = [("px4", "copter"), ("ardupilot", "copter"), ("ardupilot", "plane")]


class Emulated:
    def __init__(self, dialect: str, faults: Faults | None = None, **kw: object) -> None:
        port = free_udp_port()
        self.emulator = VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, faults=faults, **kw)  # type: ignore[arg-type]
        self.url = f"udpin:127.0.0.1:{port}"


@pytest.fixture
def vehicle(request: pytest.FixtureRequest) -> Iterator[Emulated]:
    v = Emulated(request.param)
    v.emulator.start()
    yield v
    v.emulator.stop()


def upload_to(v: Emulated, mission: Mission = MISSION, backend: str = "pymavlink", **kw: object) -> UploadReport:
    """Upload to the emulator through a session of its own."""
    session = open_session(v.url, backend, connect_timeout=10)
    try:
        return upload_mission(session, mission, home_alt_amsl=HOME[2], **kw)  # type: ignore[arg-type]
    finally:
        session.close()


def stored_mission(v: Emulated) -> list:
    return v.emulator.mission[1:] if v.emulator.dialect == "ardupilot" else v.emulator.mission


# ---- every option, both dialects ---------------------------------------------------------------


@pytest.mark.parametrize(("dialect", "kind"), VEHICLES)
@pytest.mark.parametrize("option", list(OPTIONS))
def test_every_option_verifies_on_each_autopilot(dialect: str, kind: str, option: str) -> None:
    v = Emulated(dialect, vehicle=kind)
    with v.emulator:
        report = upload_to(v, OPTIONS[option])
    assert report.verified and not report.mismatches, report.mismatches
    assert [it.command for it in stored_mission(v)] == [it.command for it in OPTIONS[option].items]
    if (dialect, kind, option) == ("ardupilot", "copter", "acceptance-radius 2.5"):
        assert any("WPNAV_RADIUS" in w for w in report.warnings), "said before sending"
        assert all(it.param2 == 0 for it in stored_mission(v)), "ArduCopter really dropped the radius"


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_eight_consecutive_uploads_with_mixed_options_on_one_vehicle(dialect: str) -> None:
    sequence = [
        "plain",
        "acceptance-radius 2.5",
        "end rtl-direct",
        "plain",
        "speed 9",
        "end home",
        "acceptance-radius 2.5",
        "speed 9",
    ]
    v = Emulated(dialect)
    with v.emulator:
        session = open_session(v.url, connect_timeout=10)
        try:
            reports = [upload_mission(session, OPTIONS[name], home_alt_amsl=HOME[2]) for name in sequence[:-1]]
        finally:
            session.close()
        reports.append(upload_to(v, OPTIONS[sequence[-1]], backend="mavsdk"))
    assert [r.verified for r in reports] == [True] * 8
    assert [r.backend for r in reports][-2:] == ["pymavlink", "mavsdk"]
    assert [it.command for it in stored_mission(v)] == [it.command for it in OPTIONS[sequence[-1]].items]
    if dialect == "px4":
        ids = [r.opaque_id for r in reports[:-1]]
        assert all(ids) and ids[0] == ids[3], "the same mission gets the same plan id (PX4's CRC32)"


# ---- links with faults -------------------------------------------------------------------------


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_thirty_percent_loss_each_way_still_completes_and_verifies(dialect: str) -> None:
    v = Emulated(dialect, Faults(loss_in=0.3, loss_out=0.3, seed=7))
    with v.emulator:
        report = upload_to(v)
    assert report.verified
    assert 0 < report.resends <= 4 * report.items_sent, "recovered, with a bounded number of resends"


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_duplicates_reordering_and_delay(dialect: str) -> None:
    v = Emulated(dialect, Faults(duplicate=0.3, reorder=0.2, delay=0.05, seed=3))
    with v.emulator:
        report = upload_to(v)
    assert report.verified


def test_nack_mid_upload_on_ardupilot_reports_the_mixed_mission() -> None:
    v = Emulated("ardupilot")
    with v.emulator:
        session = open_session(v.url, connect_timeout=5)
        try:
            old = build_mission(WPS[:12], end="none")  # an earlier mission of 12 items
            upload_mission(session, old, home_alt_amsl=HOME[2])
            v.emulator.faults = Faults(reject_seq=6, reject_result=5)  # MAV_MISSION_INVALID at item 6
            with pytest.raises(UploadFailed) as failure:
                upload_mission(session, MISSION, home_alt_amsl=HOME[2])
        finally:
            session.close()
    message = str(failure.value)
    assert "MAV_MISSION_INVALID" in message and "at item 6" in message
    assert "the first 5 from this mission" in message and "not atomic" in message
    # 12 old items (takeoff + 11 waypoints) after home; the upload overwrote 1-5, then stopped
    assert failure.value.report.vehicle_holds.startswith("The vehicle now holds 12 items: the first 5")
    assert failure.value.exit_code == 6 and not failure.value.report.accepted


def test_nack_on_px4_keeps_the_old_mission() -> None:
    v = Emulated("px4")
    with v.emulator:
        session = open_session(v.url, connect_timeout=5)
        try:
            old = build_mission(WPS[:12], end="none")
            upload_mission(session, old)
            before = list(v.emulator.mission)
            v.emulator.faults = Faults(reject_seq=3, reject_result=10)  # INVALID_PARAM5_X
            with pytest.raises(UploadFailed, match="MAV_MISSION_INVALID_PARAM5_X") as failure:
                upload_mission(session, MISSION)
        finally:
            session.close()
    assert v.emulator.mission == before
    assert failure.value.report.vehicle_holds.startswith("The vehicle kept its previous mission of 12 items")


def test_vehicle_going_silent_mid_upload_gives_up_after_its_retries() -> None:
    v = Emulated("px4", Faults(silent_after_item=4))
    with v.emulator:
        session = open_session(v.url, connect_timeout=5, settings=FAST)
        try:
            with pytest.raises(UploadFailed, match=r"stopped answering after item 4 .*\(3 resends, 0.5 s apart\)") as e:
                upload_mission(session, MISSION, settings=FAST)
        finally:
            session.close()
    assert not e.value.report.accepted and "treat its mission as unknown" in str(e.value), "still silent: no guess"


def test_no_vehicle_at_all_is_a_clear_link_error() -> None:
    with pytest.raises(LinkError, match=r"no vehicle heartbeat on udpin:127.0.0.1:\d+ within 1 s"):
        open_session(f"udpin:127.0.0.1:{free_udp_port()}", connect_timeout=1.0)


def test_a_stale_upload_with_our_ids_is_finished_off_and_the_mission_sent_again() -> None:
    v = Emulated("px4")
    with v.emulator:
        stray = Link(v.url)  # same system/component ids as the session: PX4 takes our COUNT as its repeat
        stray.wait_vehicle(5)
        stray.mav.mission_count_send(1, 1, 10, 0)  # a 10-item upload that is never finished
        stray.close()
        report = upload_to(v)
    assert report.verified and len(stored_mission(v)) == len(MISSION.items)
    assert any("started again" in n for n in report.notes)


def test_px4_busy_with_another_ground_station_is_waited_out() -> None:
    v = Emulated("px4")
    with v.emulator:
        other = Link(v.url)
        other.wait_vehicle(5)
        other.conn.mav.srcSystem = 200  # another GCS: PX4 answers our COUNT with MAV_MISSION_ERROR
        other.mav.mission_count_send(1, 1, 10, 0)
        other.close()
        report = upload_to(v)
    assert report.verified
    assert any("vehicle busy" in t for t in report.vehicle_said), "waited, then uploaded"


def test_ardupilot_invalid_sequence_ack_does_not_end_the_upload() -> None:
    v = Emulated("ardupilot", Faults(duplicate=0.5, seed=11))
    with v.emulator:
        report = upload_to(v)
    assert report.verified
    assert len(v.emulator.received_items) > report.items_sent, "duplicated requests were answered again"


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_read_back_catches_a_changed_item(dialect: str) -> None:
    v = Emulated(dialect, Faults(corrupt_seq=5, corrupt_field="z", corrupt_by=3.0))
    with v.emulator, pytest.raises(UploadFailed, match="verification failed: item 5: altitude") as failure:
        upload_to(v)
    assert failure.value.report.mismatches == [failure.value.report.mismatches[0]], "only item 5 differs"


def test_a_planted_decoding_bug_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    real = transfer.item_from_message
    monkeypatch.setattr(transfer, "item_from_message", lambda msg: replace(real(msg), x=real(msg).x + (msg.seq == 2)))
    v = Emulated("px4")
    with v.emulator, pytest.raises(UploadFailed, match="item 2: position"):
        upload_to(v)


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"], indirect=True)
def test_home_position_from_the_vehicle(vehicle: Emulated) -> None:
    session = open_session(vehicle.url, connect_timeout=5)
    try:
        home = session.read_home(5)
    finally:
        session.close()
    assert (home.lat, home.lon, home.alt_amsl, home.source) == (HOME[0], HOME[1], HOME[2], "HOME_POSITION")


@pytest.mark.parametrize(
    ("vehicle", "name"), [("px4", "NAV_ACC_RAD"), ("ardupilot", "WPNAV_RADIUS")], indirect=["vehicle"]
)
@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_parameters_through_either_back_end(vehicle: Emulated, name: str, backend: str) -> None:
    session = open_session(vehicle.url, backend, connect_timeout=10)
    try:
        assert session.set_param(name, 3.0) == 3.0
        assert session.read_param(name) == 3.0 == vehicle.emulator.params[name]
    finally:
        session.close()


def test_signed_link_uploads_and_a_wrong_key_hears_nothing() -> None:
    key = bytes(range(32))
    v = Emulated("px4", signing_key=key)
    with v.emulator:
        with pytest.raises(LinkError, match="no vehicle heartbeat"):
            open_session(v.url, connect_timeout=1.5, signing_key=bytes(32))
        session = open_session(v.url, connect_timeout=5, signing_key=key)
        try:
            report = upload_mission(session, MISSION)
        finally:
            session.close()
    assert report.verified


def test_px4_answers_only_the_first_udp_client() -> None:
    port = free_udp_port()
    with VehicleEmulator(f"udpin:127.0.0.1:{port}", "px4", HOME):
        first = open_session(f"udpout:127.0.0.1:{port}", connect_timeout=5)
        try:
            with pytest.raises(LinkError, match="only the first ground station"):
                open_session(f"udpout:127.0.0.1:{port}", connect_timeout=1.5)
            assert upload_mission(first, MISSION).verified
        finally:
            first.close()


def test_home_falls_back_to_the_gps_position_with_a_warning() -> None:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "ardupilot", HOME, sends_home=False):
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        warnings: list[str] = []
        try:
            home = session.read_home(1.0, warnings.append)
        finally:
            session.close()
    assert home.source == "GLOBAL_POSITION_INT" and home.lat == pytest.approx(HOME[0], abs=1e-7)
    assert warnings and "no HOME_POSITION" in warnings[0]


def test_an_ardupilot_error_is_a_refusal_not_a_busy_wait() -> None:
    v = Emulated("ardupilot", Faults(reject_seq=2, reject_result=1))  # MAV_MISSION_ERROR, as for DO_JUMP to 0
    with v.emulator, pytest.raises(UploadFailed, match="MAV_MISSION_ERROR") as failure:
        upload_to(v)
    assert not any("busy" in t for t in failure.value.report.vehicle_said), "only PX4's ERROR means busy"


def test_an_ardupilot_upload_given_up_after_8_s_of_lost_items_is_started_again_and_verifies() -> None:
    """ArduPilot cancels an upload it has heard nothing of for 8 s (MissionItemProtocol::update):
    here every item after item 5 is lost for 9 s while the vehicle's requests still get through."""
    v = Emulated("ardupilot", Faults(deaf_after_item=5, deaf_s=9.0))
    with v.emulator:
        report = upload_to(v)
    assert report.verified
    assert any("gave the upload up at item" in n and "started again" in n for n in report.notes), report.notes
    assert "Mission upload timeout" in v.emulator.statustexts


def test_an_ardupilot_error_once_mid_transfer_is_started_again_but_twice_at_one_item_is_raised() -> None:
    """The ERROR ArduPilot gives an item outside a transfer (its cancel lost) is not the item's."""
    v = Emulated("ardupilot", Faults(reject_seq=4, reject_result=1, reject_once=True))
    with v.emulator:
        report = upload_to(v)
    assert report.verified and report.accepted and len(stored_mission(v)) == report.items_sent - 1  # home is seq 0
    assert any("item 4 (MAV_MISSION_ERROR" in n for n in report.notes), report.notes


class AcceptedButUnreadable:
    """A session whose upload is ACKed (plan 42) and whose read-back always fails."""

    backend, url = "fake", "fake://"
    vehicle = Vehicle(1, 1, int(Autopilot.PX4), 2)

    def upload(self, items: object, settings: object, progress: object = None) -> UploadOutcome:
        return UploadOutcome(0.1, 42, 0)

    def download(self, settings: object, progress: object = None, after_upload: object = None) -> tuple:
        raise TransferError("read-back failed 6 times, restarted each time: ...")


def test_an_acknowledged_upload_whose_read_back_fails_says_the_vehicle_holds_the_new_mission() -> None:
    with pytest.raises(UploadFailed) as failure:
        upload_mission(AcceptedButUnreadable(), MISSION)  # type: ignore[arg-type]
    message = str(failure.value)
    assert "acknowledged the upload as plan 42, so it holds the new mission" in message
    assert "previous mission" not in message and failure.value.report.accepted
    assert not failure.value.report.verified

"""Upload, read back and verify against the bundled emulator in both dialects, with faults.

Real UDP on loopback; every loop in the code under test is bounded by its timeouts.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from missionplan.mission import Autopilot, Cmd, build_mission, for_autopilot
from missionplan.vehicle import transfer
from missionplan.vehicle.link import Link, LinkError
from missionplan.vehicle.transfer import TransferSettings
from missionplan.vehicle.upload import UploadFailed, UploadReport, open_session, upload_mission
from missionplan.vehicle.verify import compare
from sitl import Faults, VehicleEmulator
from tests.conftest import free_udp_port

HOME = (47.3769, 8.5417, 488.0)
WPS = np.array(
    [[HOME[0], HOME[1], 10.0]] + [[HOME[0] + 1e-4 * i, HOME[1] + 1.3e-4 * i, 10.0 + i] for i in range(1, 48)]
)
MISSION = build_mission(WPS, end="land", speed=5.0, acceptance_radius=1.0)  # 50 items (51 on ArduPilot)
FAST = TransferSettings(timeout=0.5, retries=3)


class Vehicle:
    def __init__(self, dialect: str, faults: Faults | None = None, **kw: object) -> None:
        port = free_udp_port()
        self.emulator = VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, faults=faults, **kw)  # type: ignore[arg-type]
        self.url = f"udpin:127.0.0.1:{port}"


@pytest.fixture
def vehicle(request: pytest.FixtureRequest) -> Iterator[Vehicle]:
    dialect, faults = request.param if isinstance(request.param, tuple) else (request.param, None)
    v = Vehicle(dialect, faults)
    v.emulator.start()
    yield v
    v.emulator.stop()


def upload_to(v: Vehicle, **settings: object) -> UploadReport:
    """Upload MISSION to the emulator through a session of its own."""
    session = open_session(v.url, connect_timeout=10)
    try:
        return upload_mission(session, MISSION, home_alt_amsl=HOME[2], **settings)  # type: ignore[arg-type]
    finally:
        session.close()


def stored_mission(v: Vehicle) -> list:
    return v.emulator.mission[1:] if v.emulator.dialect == "ardupilot" else v.emulator.mission


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"], indirect=True)
def test_upload_reads_back_and_verifies(vehicle: Vehicle) -> None:
    session = open_session(vehicle.url, connect_timeout=5)
    try:
        report = upload_mission(session, MISSION, home_alt_amsl=HOME[2])
    finally:
        session.close()
    assert report.verified and not report.mismatches
    dialect = Autopilot.ARDUPILOTMEGA if vehicle.emulator.dialect == "ardupilot" else Autopilot.PX4
    sent = for_autopilot(MISSION, dialect, HOME[2])
    assert report.items_sent == len(sent)
    # what the vehicle stored, checked on its side too (it normalises on ArduPilot)
    assert [it.command for it in stored_mission(vehicle)] == [it.command for it in MISSION.items]
    assert stored_mission(vehicle)[0].command == Cmd.NAV_TAKEOFF, "the takeoff is never lost to ArduPilot's home"
    if dialect == Autopilot.PX4:
        assert report.opaque_id == vehicle.emulator.opaque_id > 0
        assert compare(sent, stored_mission(vehicle), Autopilot.PX4) == []  # what PX4 stored, field by field
    else:
        assert vehicle.emulator.mission[1].frame == 3, "ArduPilot keeps frame 6 as 3"


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_thirty_percent_loss_each_way_still_completes_and_verifies(dialect: str) -> None:
    v = Vehicle(dialect, Faults(loss_in=0.3, loss_out=0.3, seed=7))
    with v.emulator:
        session = open_session(v.url, connect_timeout=10)
        try:
            started = time.monotonic()
            report = upload_mission(session, MISSION, home_alt_amsl=HOME[2])
            elapsed = time.monotonic() - started
        finally:
            session.close()
    assert report.verified
    assert report.resends > 0
    assert elapsed < 60


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_duplicates_reordering_and_delay(dialect: str) -> None:
    v = Vehicle(dialect, Faults(duplicate=0.3, reorder=0.2, delay=0.05, seed=3))
    with v.emulator:
        report = upload_to(v)
    assert report.verified


def test_nack_mid_upload_on_ardupilot_reports_the_mixed_mission() -> None:
    v = Vehicle("ardupilot")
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
    assert failure.value.exit_code == 6


def test_nack_on_px4_keeps_the_old_mission() -> None:
    v = Vehicle("px4")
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


def test_vehicle_going_silent_mid_upload_fails_in_bounded_time() -> None:
    v = Vehicle("px4", Faults(silent_after_item=4))
    with v.emulator:
        session = open_session(v.url, connect_timeout=5, settings=FAST)
        try:
            started = time.monotonic()
            with pytest.raises(UploadFailed, match="stopped answering after item 4"):
                upload_mission(session, MISSION, settings=FAST)
            elapsed = time.monotonic() - started
        finally:
            session.close()
    assert elapsed < FAST.timeout * (FAST.retries + 2) * 3 + 5


def test_no_vehicle_at_all_is_a_clear_link_error() -> None:
    started = time.monotonic()
    with pytest.raises(LinkError, match="no vehicle heartbeat"):
        open_session(f"udpin:127.0.0.1:{free_udp_port()}", connect_timeout=1.0)
    assert time.monotonic() - started < 5


def test_px4_busy_window_is_waited_out() -> None:
    v = Vehicle("px4")
    with v.emulator:
        stray = Link(v.url)
        stray.wait_vehicle(5)
        stray.mav.mission_count_send(1, 1, 10, 0)  # a transfer that is never finished: PX4 is busy 5 s
        time.sleep(0.3)
        stray.close()
        session = open_session(v.url, connect_timeout=5)
        try:
            report = upload_mission(session, MISSION)
        finally:
            session.close()
    assert report.verified
    assert any("Busy" in text for text in v.emulator.statustexts)


def test_ardupilot_invalid_sequence_ack_does_not_end_the_upload() -> None:
    v = Vehicle("ardupilot", Faults(duplicate=0.5, seed=11))
    with v.emulator:
        report = upload_to(v)
    assert report.verified
    assert len(v.emulator.received_items) > report.items_sent, "duplicated requests were answered again"


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"], indirect=True)
def test_read_back_catches_a_changed_item(vehicle: Vehicle) -> None:
    link = Link(vehicle.url)
    try:
        found = link.wait_vehicle(5)
        items = for_autopilot(MISSION, found.autopilot, HOME[2])
        transfer.upload(link, items, TransferSettings())
        with vehicle.emulator._lock:
            vehicle.emulator.mission[5] = replace(vehicle.emulator.mission[5], z=vehicle.emulator.mission[5].z + 3)
        held, _ = transfer.download(link, TransferSettings())
    finally:
        link.close()
    problems = compare(items, held, found.autopilot)
    assert len(problems) == 1 and problems[0].startswith("item 5")


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"], indirect=True)
def test_home_position_from_the_vehicle(vehicle: Vehicle) -> None:
    session = open_session(vehicle.url, connect_timeout=5)
    try:
        home = session.read_home(5)
    finally:
        session.close()
    assert (home.lat, home.lon, home.alt_amsl, home.source) == (HOME[0], HOME[1], HOME[2], "HOME_POSITION")


def test_signed_link_uploads_and_a_wrong_key_hears_nothing() -> None:
    key = bytes(range(32))
    v = Vehicle("px4", signing_key=key)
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
    v = Vehicle("ardupilot", Faults(reject_seq=2, reject_result=1))  # MAV_MISSION_ERROR, as for DO_JUMP to 0
    with v.emulator:
        session = open_session(v.url, connect_timeout=5)
        try:
            started = time.monotonic()
            with pytest.raises(UploadFailed, match="MAV_MISSION_ERROR"):
                upload_mission(session, MISSION, home_alt_amsl=HOME[2])
            assert time.monotonic() - started < 4, "no 5 s busy wait: only PX4's ERROR means busy"
        finally:
            session.close()

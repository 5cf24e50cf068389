"""The emulator's autopilot models, each driven with raw pymavlink messages from here.

No missionplan in this file: messages are built and read with pymavlink alone, and the expected
values come from the autopilots' source (``sitl/ardupilot.py`` and ``sitl/px4.py`` cite the
functions). Real UDP on loopback.
"""

from __future__ import annotations

import math
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from sitl import Faults, VehicleEmulator
from sitl.wire import mavutil
from tests.conftest import free_udp_port

mav = mavutil.mavlink
HOME = (47.3769, 8.5417, 488.0)
LAT, LON = 473772000, 85420900  # a point about 40 m from home
NAN = float("nan")
WP, RTL, LAND, TAKEOFF, SPEED = 16, 20, 21, 22, 178
F_GLOBAL, F_MISSION, F_REL, F_REL_INT, F_GLOBAL_INT, F_TERRAIN_INT = 0, 2, 3, 6, 5, 11


def item(
    seq: int, frame: int, command: int, *params: float, x: int = LAT, y: int = LON, z: float = 10.0, current: int = 0
) -> Any:
    p = [*params, 0.0, 0.0, 0.0, 0.0][:4]
    return mav.MAVLink_mission_item_int_message(1, 1, seq, frame, command, current, 1, *p, x, y, z, 0)


def opaque_id(msg: Any) -> int:
    """The uint32 after the fields pymavlink knows (MAVLink 2 trims trailing zeros)."""
    buf = bytes(msg.get_msgbuf())
    payload = buf[10 : 10 + buf[1]]
    offset = {"MISSION_ACK": 4, "MISSION_COUNT": 5}[msg.get_type()]
    return int(struct.unpack("<I", payload[offset : offset + 4].ljust(4, b"\0"))[0])


class Gcs:
    """A ground station in a few lines of pymavlink."""

    def __init__(self, port: int) -> None:
        self.conn: Any = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        assert self.recv(["HEARTBEAT"], 10) is not None, "the emulator never sent a heartbeat"

    def send(self, msg: Any) -> None:
        self.conn.mav.send(msg)

    def recv(self, types: list[str], timeout: float = 5.0) -> Any:
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(type=types, blocking=True, timeout=min(left, 0.1))
            if msg is not None:
                return msg
        return None

    def upload(self, items: list[Any]) -> Any:
        """Answer each request with the item asked for; the vehicle's final MISSION_ACK."""
        self.conn.mav.mission_count_send(1, 1, len(items), 0)
        while True:
            msg = self.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"])
            assert msg is not None, "the vehicle stopped answering the upload"
            if msg.get_type() == "MISSION_ACK":
                return msg
            self.send(items[msg.seq])

    def count(self) -> Any:
        self.conn.mav.mission_request_list_send(1, 1, 0)
        msg = self.recv(["MISSION_COUNT"])
        assert msg is not None, "no MISSION_COUNT"
        return msg

    def download(self) -> list[Any]:
        """One request at a time, as any vehicle takes it."""
        held = []
        for seq in range(self.count().count):
            self.conn.mav.mission_request_int_send(1, 1, seq, 0)
            msg = self.recv(["MISSION_ITEM_INT"])
            assert msg is not None and msg.seq == seq, f"no item {seq}"
            held.append(msg)
        self.conn.mav.mission_ack_send(1, 1, 0, 0)
        return held

    def close(self) -> None:
        self.conn.close()


@contextmanager
def vehicle(dialect: str, **kw: Any) -> Iterator[tuple[VehicleEmulator, Gcs]]:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, **kw) as emulator:
        gcs = Gcs(port)
        try:
            yield emulator, gcs
        finally:
            gcs.close()


def home_item() -> Any:
    return item(0, F_GLOBAL, WP, x=473769000, y=85417000, z=HOME[2], current=1)


# ---- ArduPilot ---------------------------------------------------------------------------


def test_ardupilot_returns_non_location_commands_in_frame_0() -> None:
    """mission_cmd_to_mavlink_int sets no frame for commands not stored_in_location."""
    sent = [
        home_item(),
        item(1, F_REL_INT, TAKEOFF, z=12.0),
        item(2, F_MISSION, SPEED, 1, 5.5, -1, x=0, y=0, z=0),
        item(3, F_REL_INT, SPEED, 1, 7.0, -1, x=0, y=0, z=0),
        item(4, F_REL_INT, WP, z=15.0),
        item(5, F_MISSION, RTL, x=0, y=0, z=0),
        item(6, F_GLOBAL_INT, WP, z=500.0),
    ]
    with vehicle("ardupilot") as (_, gcs):
        assert gcs.upload(sent).type == mav.MAV_MISSION_ACCEPTED
        held = gcs.download()
    assert [m.frame for m in held[1:]] == [F_REL, F_GLOBAL, F_GLOBAL, F_REL, F_GLOBAL, F_GLOBAL]
    speed = held[2]
    assert (speed.param1, speed.param2, speed.param3, speed.param4) == (1.0, 5.5, -1.0, 0.0)
    assert (speed.x, speed.y, speed.z) == (0, 0, 0.0), "no position kept for a DO command"
    assert held[3].frame == F_GLOBAL, "frame 6 sent with DO_CHANGE_SPEED: 0 back all the same"
    assert (held[5].x, held[5].y, held[5].z) == (0, 0, 0.0)


def test_copter_keeps_whole_hold_seconds_and_no_acceptance_radius() -> None:
    sent = [
        home_item(),
        item(1, F_REL_INT, WP, 2.7, 2.5, 1.0, 45.0, z=12.349),
        item(2, F_REL_INT, WP, 300.0, 0, 0, NAN, z=-1.009),
    ]
    with vehicle("ardupilot") as (emulator, gcs):
        assert gcs.upload(sent).type == mav.MAV_MISSION_ACCEPTED
        held = gcs.download()
        flown = emulator.mission[1]
    wp = held[1]
    assert (wp.param1, wp.param2, wp.param3, wp.param4) == (2.0, 0.0, 0.0, 0.0), "p1 in whole seconds, rest dropped"
    assert wp.z == pytest.approx(12.34, abs=1e-6), "altitude truncated to whole cm, not rounded (12.35)"
    assert held[2].param1 == 300.0, "a uint16, not a byte: 300 s stays 300 s"
    assert held[2].z == pytest.approx(-1.0, abs=1e-6), "truncated toward zero (-1.01 if rounded)"
    assert flown.param2 == 0.0, "what it flies has no acceptance radius either (WPNAV_RADIUS)"


def test_ardupilot_reads_whole_centimetres_back_as_real_arducopter_does() -> None:
    """Real ArduCopter gave 15.022337 m back as 15.019999504089355: 1502 cm times 0.01f, where
    a division by 100 gives 15.020000457763672 (the emulator's first answer, found by the
    differential test against the real SITL)."""
    sent = [home_item(), item(1, F_REL_INT, WP, z=15.022337913513184)]
    with vehicle("ardupilot") as (_, gcs):
        assert gcs.upload(sent).type == mav.MAV_MISSION_ACCEPTED
        held = gcs.download()
    assert held[1].z == 15.019999504089355


def test_ardupilot_refuses_nan_hold_and_what_its_source_refuses() -> None:
    cases = [
        (item(1, F_REL_INT, WP, NAN), mav.MAV_MISSION_INVALID_PARAM1),
        (item(1, F_REL_INT, WP, 0, 0, 0, math.inf), mav.MAV_MISSION_INVALID_PARAM4),
        (item(1, F_REL_INT, 31999), mav.MAV_MISSION_UNSUPPORTED),
        (item(1, 1, WP), mav.MAV_MISSION_UNSUPPORTED_FRAME),  # MAV_FRAME_LOCAL_NED
        (item(1, F_REL_INT, WP, x=950_000_000), mav.MAV_MISSION_INVALID_PARAM5_X),
        (item(1, F_REL_INT, WP, z=90_000.0), mav.MAV_MISSION_INVALID_PARAM7),
        (item(1, F_MISSION, 177, 0, 1, x=0, y=0, z=0), mav.MAV_MISSION_ERROR),  # DO_JUMP to 0
        (item(1, 1, SPEED, 1, 5, x=0, y=0, z=0), mav.MAV_MISSION_ACCEPTED),  # frame of a DO command: not checked
        (item(1, F_REL_INT, WP, 0, 0, 0, NAN), mav.MAV_MISSION_ACCEPTED),  # NaN only in param4
    ]
    with vehicle("ardupilot") as (_, gcs):
        results = [gcs.upload([home_item(), bad]).type for bad, _ in cases]
    assert results == [expected for _, expected in cases]


def test_plane_packs_acceptance_and_pass_by_in_whole_metres_up_to_255() -> None:
    with vehicle("ardupilot", vehicle="plane") as (_, gcs):
        hb = gcs.recv(["HEARTBEAT"])
        assert gcs.upload([home_item(), item(1, F_REL_INT, WP, 4.0, 2.5, 300.0)]).type == mav.MAV_MISSION_ACCEPTED
        wp = gcs.download()[1]
    assert hb.type == mav.MAV_TYPE_FIXED_WING
    assert (wp.param1, wp.param2, wp.param3) == (0.0, 2.0, 255.0), "hold dropped, radius truncated, pass-by capped"


def test_ardupilot_seq_0_reads_back_as_home_whatever_was_written() -> None:
    with vehicle("ardupilot") as (_, gcs):
        assert gcs.count().count == 0, "a fresh vehicle holds no mission"
        gcs.conn.mav.mission_request_int_send(1, 1, 0, 0)
        fresh = gcs.recv(["MISSION_ITEM_INT"])
        written = item(0, F_REL_INT, TAKEOFF, x=LAT, y=LON, z=20.0, current=1)  # not a home at all
        assert gcs.upload([written, item(1, F_REL_INT, WP)]).type == mav.MAV_MISSION_ACCEPTED
        held = gcs.download()
        gcs.conn.mav.mission_request_int_send(1, 1, 5, 0)  # beyond the mission
        count, refusal = gcs.recv(["MISSION_COUNT"]), gcs.recv(["MISSION_ACK"])
    for home in (fresh, held[0]):
        assert (home.command, home.frame, home.x, home.y) == (WP, F_GLOBAL, 473769000, 85417000)
        assert home.z == pytest.approx(HOME[2])
    assert len(held) == 2 and held[1].command == WP
    assert count.count == 2 and refusal.type == mav.MAV_MISSION_ERROR, "get_item educates the GCS, then refuses"


def test_ardupilot_float_request_gets_float_degrees_and_one_warning() -> None:
    with vehicle("ardupilot") as (emulator, gcs):
        gcs.upload([home_item(), item(1, F_REL_INT, WP, z=10.0)])
        for _ in range(2):
            gcs.conn.mav.mission_request_send(1, 1, 1, 0)
            msg = gcs.recv(["MISSION_ITEM"])
        warnings = [t for t in emulator.statustexts if "MISSION_REQUEST_INT" in t]
    assert msg.get_type() == "MISSION_ITEM" and msg.x == pytest.approx(LAT / 1e7, abs=1e-5)
    assert warnings == ["got MISSION_REQUEST; use MISSION_REQUEST_INT!"]


def test_ardupilot_upload_is_not_atomic_and_a_second_uploader_is_denied() -> None:
    with vehicle("ardupilot") as (emulator, gcs):
        gcs.upload([home_item()] + [item(i, F_REL_INT, WP, z=10.0 + i) for i in range(1, 5)])
        gcs.conn.mav.mission_count_send(1, 1, 3, 0)  # a new upload, never finished
        assert gcs.recv(["MISSION_REQUEST"]).seq == 0
        other = mavutil.mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
        gcs.conn.write(other.mission_count_encode(1, 1, 2, 0).pack(other))
        denied = gcs.recv(["MISSION_ACK"])
        assert len(emulator.mission) == 3, "MISSION_COUNT cut the stored mission at once"
    assert denied.type == mav.MAV_MISSION_DENIED


# ---- PX4 ---------------------------------------------------------------------------------


def px4_mission() -> list[Any]:
    return [
        item(0, F_REL_INT, TAKEOFF, 0, 0, 0, NAN, x=473769000, y=85417000, z=10.0, current=1),
        item(1, F_MISSION, SPEED, 1, 6.5, -1, x=0, y=0, z=0),
        item(2, F_REL_INT, WP, 2.5, 1.5, 3.0, -90.0, z=12.0),
        item(3, F_REL, WP, 0, 0, 0, NAN, z=13.0),
        item(4, F_REL_INT, LAND, 7.0, 0, 0, NAN, z=0.0),
        item(5, F_MISSION, RTL, x=0, y=0, z=0),
    ]


def test_px4_frames_come_back_as_sent_and_params_per_command() -> None:
    with vehicle("px4", storage_busy_s=0.0) as (_, gcs):
        assert gcs.upload(px4_mission()).type == mav.MAV_MISSION_ACCEPTED
        held = gcs.download()
    assert [m.frame for m in held] == [F_REL_INT, F_MISSION, F_REL_INT, F_REL_INT, F_REL_INT, F_MISSION]
    speed, wp, land = held[1], held[2], held[4]
    assert (speed.param1, speed.param2, speed.param3) == (1.0, 6.5, -1.0), "frame 2: all params kept"
    assert (wp.param1, wp.param2, wp.param3) == (2.5, 1.5, 0.0), "hold and radius kept, param3 dropped"
    assert wp.param4 == pytest.approx(270.0, abs=1e-4), "yaw through wrap_2pi: -90 comes back as 270"
    assert math.isnan(held[3].param4), "NaN yaw stays NaN"
    assert held[3].frame == F_REL_INT, "frame 3 is rebuilt as 6 in an int-mode read-back"
    assert land.param1 == 0.0, "NAV_LAND's abort altitude is not kept"
    assert [(m.x, m.y) for m in held[2:4]] == [(LAT, LON)] * 2 and held[0].current == 1


def test_px4_refuses_by_frame_and_command_but_checks_no_ranges() -> None:
    cases = [
        (item(0, F_REL_INT, RTL, x=0, y=0, z=0), mav.MAV_MISSION_UNSUPPORTED),
        (item(0, F_REL_INT, SPEED, 1, 5, x=0, y=0, z=0), mav.MAV_MISSION_UNSUPPORTED),
        (item(0, F_MISSION, WP), mav.MAV_MISSION_UNSUPPORTED),
        (item(0, F_TERRAIN_INT, WP), mav.MAV_MISSION_UNSUPPORTED_FRAME),
        (item(0, F_REL_INT, WP, x=950_000_000), mav.MAV_MISSION_ACCEPTED),
        (item(0, F_REL_INT, WP, NAN), mav.MAV_MISSION_ACCEPTED),
    ]
    with vehicle("px4", storage_busy_s=0.0) as (_, gcs):
        results = [gcs.upload([bad]).type for bad, _ in cases]
    assert results == [expected for _, expected in cases]


def test_px4_first_request_after_boot_is_float_then_follows_the_gcs() -> None:
    with vehicle("px4") as (_, gcs):
        gcs.conn.mav.mission_count_send(1, 1, 2, 0)
        first = gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"])
        gcs.send(px4_mission()[0])
        second = gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"])
    assert first.get_type() == "MISSION_REQUEST", "_int_mode{false} until an _INT message comes"
    assert second.get_type() == "MISSION_REQUEST_INT" and second.seq == 1


def test_px4_plan_id_is_a_checksum_of_the_plan() -> None:
    with vehicle("px4", storage_busy_s=0.0) as (emulator, gcs):
        first = gcs.upload(px4_mission())
        listed = gcs.count()
        gcs.conn.mav.mission_ack_send(1, 1, 0, 0)
        again = gcs.upload(px4_mission())
        other = gcs.upload(px4_mission()[:5])
    assert opaque_id(first) == opaque_id(listed) != 0, "MISSION_COUNT names the plan the ACK named"
    assert opaque_id(again) == opaque_id(first), "the same plan, the same id"
    assert opaque_id(other) not in (0, opaque_id(first)) and opaque_id(other) == emulator.opaque_id


def test_px4_download_takes_only_the_next_seq_or_the_last_again() -> None:
    with vehicle("px4", storage_busy_s=0.0) as (_, gcs):
        gcs.upload(px4_mission())
        assert gcs.count().count == 6
        for seq in (0, 0, 1):  # the next, the last again, the next
            gcs.conn.mav.mission_request_int_send(1, 1, seq, 0)
            assert gcs.recv(["MISSION_ITEM_INT"]).seq == seq
        gcs.conn.mav.mission_request_int_send(1, 1, 3, 0)  # ahead of the next (2)
        refusal = gcs.recv(["MISSION_ACK"])
        text = gcs.recv(["STATUSTEXT"])
    assert refusal.type == mav.MAV_MISSION_ERROR
    assert "Req. WP was unexpected" in text.text


def test_px4_busy_after_upload_ends_an_eager_download_then_a_new_list_recovers() -> None:
    busy = 2.0  # long, so that this test's own timing cannot matter (real PX4: about 0.1 s)
    with vehicle("px4", storage_busy_s=busy) as (_, gcs):
        assert gcs.upload(px4_mission()).type == mav.MAV_MISSION_ACCEPTED
        assert gcs.count().count == 6, "the list is answered at once: no storage read"
        for seq in range(3):
            gcs.conn.mav.mission_request_int_send(1, 1, seq, 0)
        early = gcs.recv(["MISSION_ITEM_INT"], busy / 4)
        for seq in range(3):  # a ground station's resend, while the first requests still queue
            gcs.conn.mav.mission_request_int_send(1, 1, seq, 0)
        answered = []
        while (msg := gcs.recv(["MISSION_ITEM_INT", "MISSION_ACK"], busy * 5)) is not None:
            answered.append(msg)
            if msg.get_type() == "MISSION_ACK":
                break
        text = gcs.recv(["STATUSTEXT"])
        gcs.conn.mav.mission_request_int_send(1, 1, 3, 0)  # idle now: ignored, no answer
        gcs.conn.mav.mission_request_list_send(1, 1, 0)  # handled after it: an answer to it would come first
        listed = gcs.recv(["MISSION_ITEM_INT", "MISSION_COUNT"])
        again = []
        for seq in range(listed.count):
            gcs.conn.mav.mission_request_int_send(1, 1, seq, 0)
            again.append(gcs.recv(["MISSION_ITEM_INT"]))
    assert early is None, "no item while PX4 stores the mission"
    assert [(m.get_type(), m.seq if m.get_type() != "MISSION_ACK" else m.type) for m in answered] == [
        ("MISSION_ITEM_INT", 0),
        ("MISSION_ITEM_INT", 1),
        ("MISSION_ITEM_INT", 2),
        ("MISSION_ACK", mav.MAV_MISSION_ERROR),
    ], "the queued requests in order: 0-2 answered, the resent 0 is unexpected"
    assert "Req. WP was unexpected" in text.text
    assert listed.get_type() == "MISSION_COUNT", "the request for 3 got no answer: PX4 was idle"
    assert listed.count == 6 and [m.seq for m in again if m is not None] == list(range(6)), "a new list starts afresh"


def test_px4_count_again_before_item_0_keeps_the_first_count() -> None:
    """handle_mission_count in GETLIST at seq 0 re-requests item 0 and keeps the count it had."""
    with vehicle("px4", storage_busy_s=0.0) as (emulator, gcs):
        gcs.conn.mav.mission_count_send(1, 1, 6, 0)
        gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"])
        gcs.conn.mav.mission_count_send(1, 1, 3, 0)  # a new upload of 3 items, from the same GCS
        asked = []
        while (msg := gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"])).get_type() != "MISSION_ACK":
            asked.append(msg.seq)
            gcs.send(px4_mission()[msg.seq])
    assert sorted(set(asked)) == list(range(6)), "asked for the 6 of the first count, not the 3 of the second"
    assert msg.type == mav.MAV_MISSION_ACCEPTED and len(emulator.mission) == 6


def test_px4_is_atomic_and_busy_to_a_restart_mid_upload() -> None:
    with vehicle("px4", storage_busy_s=0.0) as (emulator, gcs):
        gcs.upload(px4_mission())
        before = list(emulator.mission)
        gcs.conn.mav.mission_count_send(1, 1, 3, 0)
        gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"])
        gcs.send(px4_mission()[0])
        gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"])
        gcs.conn.mav.mission_count_send(1, 1, 3, 0)  # a restart after item 0
        busy = gcs.recv(["MISSION_ACK"])
        assert emulator.mission == before, "the old mission stays until an upload completes"
    assert busy.type == mav.MAV_MISSION_ERROR
    assert "WPM: REJ. CMD: Busy" in emulator.statustexts


def test_faults_a_refused_item_and_a_storage_that_changes_a_value() -> None:
    refused = Faults(reject_seq=2, reject_result=mav.MAV_MISSION_INVALID_PARAM5_X)
    with vehicle("px4", storage_busy_s=0.0, faults=refused) as (emulator, gcs):
        assert gcs.upload(px4_mission()).type == mav.MAV_MISSION_INVALID_PARAM5_X
        assert emulator.mission == [], "PX4 keeps its old (empty) mission"
        emulator.faults = Faults(corrupt_seq=2, corrupt_field="param1", corrupt_by=1.0)
        assert gcs.upload(px4_mission()).type == mav.MAV_MISSION_ACCEPTED
        held = gcs.download()
    assert held[2].param1 == 3.5, "sent 2.5, stored one more"


# ---- independence ------------------------------------------------------------------------


def test_the_emulator_imports_nothing_from_the_product() -> None:
    code = (
        "import sys, sitl, sitl.launch, sitl.__main__; "
        "print([m for m in sys.modules if m.split('.')[0] == 'missionplan'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_python_m_sitl_serves_a_vehicle_of_the_dialect_asked_for() -> None:
    port = free_udp_port()
    command = [
        sys.executable,
        "-m",
        "sitl",
        "--dialect",
        "ardupilot",
        "--vehicle",
        "plane",
        "--url",
        f"udpout:127.0.0.1:{port}",
        "--duration",
        "20",
    ]
    with subprocess.Popen(command, stderr=subprocess.PIPE) as process:
        try:
            gcs = Gcs(port)
            beat = gcs.recv(["HEARTBEAT"])
            gcs.close()
        finally:
            process.terminate()
        assert process.wait(10) == 0, "SIGTERM stops it cleanly"
    assert (beat.autopilot, beat.type) == (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, mav.MAV_TYPE_FIXED_WING)

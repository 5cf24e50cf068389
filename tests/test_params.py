"""Parameters as each autopilot encodes them: PX4 carries an integer's bytes in PARAM_VALUE's float
and ignores a PARAM_SET of the wrong type; ArduPilot casts. Found on real PX4: GF_ACTION, an
INT32, was sent as REAL32 and never confirmed, so ``--fence-enable`` failed there."""

from __future__ import annotations

import struct
import time

import pytest

from missionplan.vehicle.session import open_session
from sitl import VehicleEmulator
from sitl.gcs import free_udp_port
from sitl.wire import mav, mavutil


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
@pytest.mark.parametrize(
    ("dialect", "name", "value"),
    [
        ("px4", "GF_ACTION", 1.0),
        ("px4", "GF_MAX_VER_DIST", 80.5),
        ("ardupilot", "FENCE_ACTION", 4.0),
        ("ardupilot", "RTL_ALT", 2500.0),
        ("ardupilot", "WPNAV_RADIUS", 350.0),
    ],
)
def test_integer_and_float_parameters_are_set_and_read_back_as_values(
    dialect: str, name: str, value: float, backend: str
) -> None:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect) as emulator:
        session = open_session(f"udpin:127.0.0.1:{port}", backend, connect_timeout=10)
        try:
            assert session.set_param(name, value) == value
            assert session.read_param(name) == value
        finally:
            session.close()
        assert emulator.params[name] == value, "the vehicle holds the value, not its bytes read as a float"


def test_px4_ignores_a_param_set_of_the_wrong_type_and_sends_integers_bytewise() -> None:
    """The emulator's PX4 as mavlink_parameters.cpp behaves: no answer to a REAL32 GF_ACTION."""
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "px4") as emulator:
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)
        try:
            gcs.wait_heartbeat(timeout=5)
            gcs.mav.param_set_send(1, 1, b"GF_ACTION", 1.0, mav.MAV_PARAM_TYPE_REAL32)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                msg = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
                assert msg is None, f"answered a mismatched PARAM_SET: {msg}"
            assert emulator.params["GF_ACTION"] == 2.0, "and kept its value"
            bits = struct.unpack("<f", struct.pack("<i", 1))[0]
            gcs.mav.param_set_send(1, 1, b"GF_ACTION", bits, mav.MAV_PARAM_TYPE_INT32)
            msg = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
            assert msg is not None and msg.param_type == mav.MAV_PARAM_TYPE_INT32
            assert struct.unpack("<i", struct.pack("<f", msg.param_value))[0] == 1
            assert emulator.params["GF_ACTION"] == 1.0
        finally:
            gcs.close()


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_a_late_answer_to_the_type_read_is_not_taken_for_the_set(dialect: str) -> None:
    """Seen on real ArduCopter: "WPNAV_RADIUS reads back 200, not 1000". The set reads the parameter's
    type first; on a slow link a second answer to that read, with the old value, came in after the
    PARAM_SET went out and was taken for its confirmation."""
    from sitl import Faults

    name = "WPNAV_RADIUS" if dialect == "ardupilot" else "NAV_ACC_RAD"
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, faults=Faults(delay=0.7)) as emulator:
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=10)
        try:
            assert session.set_param(name, 1000.0) == 1000.0
        finally:
            session.close()
        assert emulator.params[name] == 1000.0

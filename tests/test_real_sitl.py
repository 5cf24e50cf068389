"""Against real ArduPilot / PX4 SITL binaries, when the environment names one (else skipped, saying why)."""

from __future__ import annotations

from pathlib import Path

import pytest

import missionplan
from missionplan.mission import build_mission
from missionplan.vehicle.upload import open_session, upload_mission
from sitl.launch import ARDUPILOT_ENV, PX4_ENV, binary_from_env, start_ardupilot, start_px4


@pytest.mark.parametrize(("kind", "env"), [("ardupilot", ARDUPILOT_ENV), ("px4", PX4_ENV)])
def test_upload_and_verify_on_a_real_sitl(kind: str, env: str, example_city: Path) -> None:
    binary = binary_from_env(kind)
    if binary is None:
        pytest.skip(f"no {kind} SITL binary: set {env} to its path to run this test")
    result = missionplan.plan(example_city)
    home = (result.frame.lat0, result.frame.lon0, 400.0)
    start = start_ardupilot if kind == "ardupilot" else start_px4
    with start(binary, home) as sitl:
        session = open_session(sitl.url, connect_timeout=30)
        try:
            report = upload_mission(session, build_mission(result.waypoints_lla), home_alt_amsl=home[2])
        finally:
            session.close()
    assert report.verified, report.mismatches

"""MAVSDK's MissionRawServer as the vehicle: an independent implementation of the protocol."""

from __future__ import annotations

import time

import numpy as np
import pytest

from missionplan.mission import Autopilot, build_mission
from missionplan.vehicle.upload import open_session, upload_mission
from missionplan.vehicle.verify import compare

WPS = np.array([[47.3769, 8.5417, 12.0], [47.3772, 8.5421, 20.0], [47.3775, 8.5419, 18.0], [47.3779, 8.5425, 15.0]])
MISSION = build_mission(WPS, end="land", speed=4.0, acceptance_radius=1.5)


def received_items(vehicle, timeout: float = 5.0) -> list:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not vehicle.received and time.monotonic() < deadline:
        time.sleep(0.05)
    assert vehicle.received, "the MAVSDK vehicle never reported an incoming mission"
    result, plan = vehicle.received[-1]
    assert int(result) == 1  # MissionRawServerResult.SUCCESS
    return list(plan.mission_items)


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_upload_to_mavsdk_mission_server(mavsdk_vehicle, backend: str) -> None:  # type: ignore[no-untyped-def]
    session = open_session(mavsdk_vehicle.url, backend, connect_timeout=10)
    try:
        assert session.vehicle.autopilot == Autopilot.GENERIC, "MAVSDK's server says MAV_AUTOPILOT_GENERIC"
        report = upload_mission(session, MISSION)
    finally:
        session.close()
    assert report.verified and report.backend == backend
    got = received_items(mavsdk_vehicle)
    assert len(got) == len(MISSION.items), "no home item for a spec-following vehicle"
    # what the other implementation received, field by field, is what we planned
    from missionplan.mission import MissionItem

    as_items = [MissionItem(**{f: getattr(g, f) for f in MissionItem.__dataclass_fields__}) for g in got]
    assert compare(MISSION.items, as_items, Autopilot.GENERIC) == []

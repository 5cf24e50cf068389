"""The exported files open in the tools they are for: pymavlink's loader and MAVSDK's importer."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavwp

from missionplan.mission.files import write_plan, write_waypoints
from missionplan.mission.items import Autopilot, build_mission
from missionplan.vehicle.mavsdk_backend import MavsdkSession

WPS = np.array([[47.37, 8.54, 12.0], [47.3705123, 8.5405456, 20.25], [47.371, 8.541, 15.0]])


def test_waypoints_file_loads_in_pymavlink(tmp_path: Path) -> None:
    mission = build_mission(WPS, speed=6.0, acceptance_radius=1.5)
    path = tmp_path / "m.waypoints"
    write_waypoints(path, mission, home_alt_amsl=408.5)
    lines = path.read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    assert all(len(line.split("\t")) == 12 for line in lines[1:])
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(mission.items) + 1
    home = loader.wp(0)
    assert (home.frame, home.x, home.y, home.z) == (0, pytest.approx(47.37), pytest.approx(8.54), 408.5)
    for i, item in enumerate(mission.items, start=1):
        wp = loader.wp(i)
        assert (wp.seq, wp.command) == (i, item.command)
        assert wp.frame == (3 if item.frame == 6 else item.frame)
        if item.frame != 2:
            assert abs(wp.x - item.lat) < 1e-8 and abs(wp.y - item.lon) < 1e-8
        assert wp.z == pytest.approx(item.z)
        assert wp.param2 == pytest.approx(item.param2)


def test_plan_file_schema_and_mavsdk_import(tmp_path: Path, mavsdk_vehicle) -> None:  # type: ignore[no-untyped-def]
    mission = build_mission(WPS, end="rtl", speed=6.0)
    path = tmp_path / "m.plan"
    write_plan(path, mission, Autopilot.PX4, home_alt_amsl=408.5)
    doc = json.loads(path.read_text())
    assert (doc["fileType"], doc["version"], doc["mission"]["version"]) == ("Plan", 1, 2)
    assert doc["mission"]["plannedHomePosition"] == [47.37, 8.54, 408.5]
    assert doc["mission"]["firmwareType"] == 12 and doc["mission"]["vehicleType"] == 2
    first = doc["mission"]["items"][0]
    assert first["type"] == "SimpleItem" and len(first["params"]) == 7 and first["params"][3] is None  # NaN yaw

    session = MavsdkSession(mavsdk_vehicle.url, timeout=10)
    try:
        imported = session._mission.import_qgroundcontrol_mission(str(path)).mission_items
    finally:
        session.close()
    assert len(imported) == len(mission.items)
    for got, item in zip(imported, mission.items, strict=True):
        assert got.command == item.command
        assert got.frame in (item.frame, 3 if item.frame == 6 else item.frame)
        assert (got.x, got.y) == (item.x, item.y)
        assert got.z == pytest.approx(item.z, abs=1e-3)
        assert got.param2 == pytest.approx(item.param2) or math.isnan(item.param2)

"""Plan → upload → fly on the emulator: the track the vehicle reports keeps the safety distance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import missionplan
from geo import LocalFrame, load_city, point_clearance
from missionplan.mission.items import build_mission
from missionplan.vehicle.verified_upload import open_session, upload_mission
from sitl import VehicleEmulator
from tests.conftest import free_udp_port
from tests.helpers import fly_and_record


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_flown_track_keeps_the_safety_distance(example_city: Path, dialect: str) -> None:
    result = missionplan.plan(example_city)
    assert result.ok
    mission = build_mission(result.waypoints_lla, end="land")
    port = free_udp_port()
    home = (result.frame.lat0, result.frame.lon0, 400.0)
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home, speedup=25.0):
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        try:
            assert upload_mission(session, mission, home_alt_amsl=400.0).verified
            track = fly_and_record(session)
        finally:
            session.close()
    frame = LocalFrame(result.frame.lat0, result.frame.lon0)
    enu = frame.to_enu(np.array(track))
    buildings = load_city(example_city).buildings.projected(frame)
    airborne = enu[enu[:, 2] > 0.5]
    assert len(airborne) > 50, "the vehicle reported its flight"
    clearance, _ = point_clearance(airborne, buildings)
    assert clearance.min() >= result.params.safety_distance
    goal = result.waypoints[-1]
    assert np.hypot(*(enu[-1, :2] - goal[:2])) < 0.5 and enu[-1, 2] < 0.1, "landed at the goal"
    assert enu[:, 2].max() <= result.metrics.max_altitude_m + 0.1


def corner_miss(dialect: str, acceptance_radius: float) -> float:
    """How far the flown track passes from the first corner of a 40 m zigzag (horizontal, metres)."""
    home = (47.37, 8.54, 400.0)
    frame = LocalFrame(home[0], home[1])
    route = frame.to_lla(np.array([[0, 0, 10.0], [40, 0, 10.0], [40, 40, 10.0], [80, 40, 10.0]]))
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home, speedup=25.0) as emulator:
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        try:
            mission = build_mission(route, end="land", acceptance_radius=acceptance_radius)
            assert upload_mission(session, mission, home_alt_amsl=home[2]).verified
            fly_and_record(session)
        finally:
            session.close()
        track = np.array([(e, n) for _, e, n, _ in emulator.track])
    corner = np.array([40.0, 0.0])
    a, b = track[:-1], track[1:]
    t = np.clip(np.einsum("ij,ij->i", corner - a, b - a) / np.maximum(np.einsum("ij,ij->i", b - a, b - a), 1e-12), 0, 1)
    return float(np.hypot(*(a + t[:, None] * (b - a) - corner).T).min())


def test_the_vehicle_flies_what_it_stored_of_the_acceptance_radius() -> None:
    """PX4 keeps NAV_WAYPOINT's param2 and turns that far before the corner; ArduCopter drops it and
    flies its WPNAV_RADIUS (2 m), so a 6 m acceptance radius changes nothing there."""
    px4, ardupilot = corner_miss("px4", 6.0), corner_miss("ardupilot", 6.0)
    assert px4 > 2.8, "PX4 turns from 6 m before the corner (at its L1 point, 6 m on)"
    assert ardupilot < 2.1 and px4 > ardupilot + 1.0, "ArduCopter's turn stays within its 2 m WPNAV_RADIUS"

"""``--fence zones``: the zones the route goes round as exclusion fences the vehicle holds.

Judged on their own: each fence, as stored at 1e-7 degree and projected with the tests' own
pyproj projection, must contain its zone's exact outline and keep the plan's clearance from the
route; a zone the route flies under is not fenced (a 2-D fence would stop the flight); the items
go up to both emulated autopilots, come back equal, and share the storage with the corridor.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

import missionplan
from missionplan.mission.autopilots import vertex_limit
from missionplan.mission.items import Autopilot
from missionplan.safety.fence import corridor_fence
from missionplan.safety.zone_fence import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    corridor_vertices,
    exclusion_items,
    zone_fence,
)
from sitl import VehicleEmulator
from tests.conftest import EXAMPLE, free_udp_port
from tests.helpers import cli, points_en
from tests.test_airspace import circle_zone, on_route, zone_file

DIALECTS = {"ardupilot": Autopilot.ARDUPILOTMEGA, "px4": Autopilot.PX4}


def polygon_zone(identifier: str, ring_lonlat: np.ndarray, upper: float | None = 120.0) -> dict[str, Any]:  # type: ignore[type-arg]
    return {
        "identifier": identifier,
        "restriction": "PROHIBITED",
        "geometry": [
            {
                "uomDimensions": "M",
                "lowerLimit": None,
                "lowerVerticalReference": "AGL",
                "upperLimit": upper,
                "upperVerticalReference": "AGL",
                "horizontalProjection": {"type": "Polygon", "coordinates": [ring_lonlat.tolist()]},
            }
        ],
    }


@pytest.fixture(scope="module")
def plain() -> missionplan.PlanResult:
    return missionplan.plan(EXAMPLE)


def beside_route(plain: missionplan.PlanResult, offset: float, radius: float, sides: int) -> np.ndarray:  # type: ignore[type-arg]
    """A ring of ``sides`` vertices (lon, lat), of ``radius`` metres, ``offset`` metres to the side of the
    route's middle leg."""
    a, b = plain.waypoints[len(plain.waypoints) // 2 - 1, :2], plain.waypoints[len(plain.waypoints) // 2, :2]
    d = (b - a) / np.linalg.norm(b - a)
    centre = (a + b) / 2 + np.array([-d[1], d[0]]) * offset
    t = np.linspace(0, 2 * math.pi, sides, endpoint=False)
    e, n = centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)
    lon, lat = plain.frame.en_to_lonlat(e, n)
    ring = np.column_stack([lon, lat])
    return np.vstack([ring, ring[:1]])


def held_polygon(lla: list[tuple[float, float]], origin: tuple[float, float]) -> shapely.Polygon:
    ring = np.array(lla)
    return shapely.Polygon(points_en(ring[:, 0], ring[:, 1], *origin))


def test_a_zone_of_many_vertices_is_fenced_outward_within_the_limit(
    plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    ring = beside_route(plain, offset=30.0, radius=20.0, sides=200)
    zones = zone_file(tmp_path, polygon_zone("ROUND", ring))
    result = missionplan.plan(EXAMPLE, airspace=zones)
    fence = zone_fence(result, autopilot=Autopilot.PX4)
    assert [e.identifier for e in fence.exclusions] == ["ROUND"] and not fence.skipped
    held = fence.exclusions[0]
    assert 3 <= len(held.polygon_lla) <= 16 and held.vertices_before >= 199
    origin = (result.frame.lat0, result.frame.lon0)
    exact = shapely.Polygon(points_en(ring[:, 1], ring[:, 0], *origin))
    fenced = held_polygon(held.polygon_lla, origin)
    assert fenced.covers(exact), "the fence contains the zone"
    track = shapely.LineString(result.waypoints[:, :2])
    assert fenced.distance(track) >= result.params.clearance_needed - 1e-6
    items = exclusion_items(fence, Autopilot.PX4)
    assert {it.command for it in items} == {MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
    assert [it.seq for it in items] == list(range(len(items))) and {it.param1 for it in items} == {len(items)}


def test_a_circle_zone_is_a_circle_exclusion_that_contains_it(plain: missionplan.PlanResult, tmp_path: Path) -> None:
    ring = beside_route(plain, offset=30.0, radius=1.0, sides=8)
    lon, lat = ring[:-1].mean(axis=0)
    zone = circle_zone("DISC", float(lat), float(lon), 12.3)
    result = missionplan.plan(EXAMPLE, airspace=zone_file(tmp_path, zone))
    fence = zone_fence(result, autopilot=Autopilot.ARDUPILOTMEGA)
    circle = fence.exclusions[0].circle
    assert circle is not None
    c_lat, c_lon, radius = circle
    moved = float(np.hypot(*(points_en([c_lat], [c_lon], lat, lon)[0])))
    assert radius == math.ceil(radius) and radius >= 12.3 + moved
    items = exclusion_items(fence, Autopilot.ARDUPILOTMEGA, first_seq=5)
    assert [(it.seq, it.command, it.param1) for it in items] == [(5, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, radius)]


def test_a_zone_the_route_flies_under_is_not_fenced_and_says_why(plain: missionplan.PlanResult, tmp_path: Path) -> None:
    lat, lon, _ = on_route(plain)
    high = circle_zone("HIGH", lat, lon, 20.0, lower=float(plain.waypoints[:, 2].max()) + 10.0, upper=None)
    result = missionplan.plan(EXAMPLE, airspace=zone_file(tmp_path, high))
    fence = zone_fence(result)
    assert fence.exclusions == [] and "flies under or over it" in fence.skipped[0]


def test_zones_and_the_corridor_share_the_storage(plain: missionplan.PlanResult, tmp_path: Path) -> None:
    zones = [polygon_zone(f"Z{i}", beside_route(plain, 30.0 + 45 * i, 15.0, 100)) for i in range(6)]
    result = missionplan.plan(EXAMPLE, airspace=zone_file(tmp_path, *zones))
    for autopilot in (Autopilot.ARDUPILOTMEGA, Autopilot.PX4):
        limit = vertex_limit(autopilot)
        fence = zone_fence(result, autopilot=autopilot, with_corridor=True)
        room = corridor_vertices(fence)
        corridor = corridor_fence(result, max_vertices=room, autopilot=autopilot)
        # ArduPilot's bytes (4 + 2 + 8 a vertex a polygon, 13 a circle, 1 end marker) and PX4's items
        polygons = [len(e.polygon_lla) for e in fence.exclusions]
        if autopilot == Autopilot.ARDUPILOTMEGA:
            assert 4 + 2 + 8 * corridor.vertices + sum(2 + 8 * n for n in polygons) + 1 <= 560
        else:
            assert corridor.vertices + sum(polygons) <= limit
        assert fence.exclusions and corridor.vertices >= 3


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_the_zones_and_corridor_go_up_and_read_back_from_each_autopilot(
    dialect: str, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    ring = beside_route(plain, offset=30.0, radius=15.0, sides=40)
    lon, lat = beside_route(plain, offset=-30.0, radius=1.0, sides=8)[:-1].mean(axis=0)
    zones = zone_file(tmp_path, polygon_zone("POLY", ring), circle_zone("DISC", float(lat), float(lon), 10.0))
    port = free_udp_port()
    home = (plain.frame.lat0, plain.frame.lon0, 30.0)
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home) as vehicle:
        fences = ["--fence", "corridor", "--fence", "zones"]
        upload = ["--upload", f"udpin:127.0.0.1:{port}", "--json", str(tmp_path / "doc.json")]
        run = cli("--geojson", str(EXAMPLE), "--airspace", zones, *fences, *upload)
        assert run.returncode == 0, run.stderr
        stored = list(vehicle.missions.fence)
    doc = json.loads((tmp_path / "doc.json").read_text())
    assert doc["fence_upload"]["verified"], doc["fence_upload"]
    kinds = [e["kind"] for e in doc["zone_fence"]["exclusions"]]
    assert sorted(kinds) == ["circle", "polygon"]
    commands = [s.command for s in stored]
    corridor = len(doc["fence"]["polygon"])
    assert commands[:corridor] == [5001] * corridor, "the corridor's inclusion polygon first"
    assert MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION in commands and MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION in commands
    origin = (plain.frame.lat0, plain.frame.lon0)
    exact = shapely.Polygon(points_en(ring[:, 1], ring[:, 0], *origin))
    polygon = [s for s in stored if s.command == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION]
    held = held_polygon([(s.x / 1e7, s.y / 1e7) for s in polygon], origin)
    assert held.covers(exact), "what the vehicle stores contains the zone"


def _start_and_wait(vehicle: VehicleEmulator, url: str, until: Any, timeout: float = 30.0) -> None:
    """MAV_CMD_MISSION_START, then up to ``timeout`` seconds until ``until()`` holds."""
    import time

    from missionplan.vehicle.session import open_session

    session = open_session(url, connect_timeout=10)
    try:
        ts, tc = session.link.target
        session.link.mav.command_long_send(ts, tc, 300, 0, 0, 0, 0, 0, 0, 0, 0)  # MAV_CMD_MISSION_START
        deadline = time.monotonic() + timeout
        while not until() and time.monotonic() < deadline:
            session.link.recv(["HEARTBEAT"], 0.2)
    finally:
        session.close()


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_the_route_flies_clear_of_its_zone_fences_and_a_mission_into_one_meets_the_breach_action(
    dialect: str, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    zones = zone_file(tmp_path, circle_zone("NFZ", lat, lon, 10.0))
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}"
    home = (plain.frame.lat0, plain.frame.lon0, 30.0)
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home, speedup=10.0) as vehicle:
        args = ["--geojson", str(EXAMPLE), "--airspace", zones, "--fence", "zones", "--fence-enable", "--upload", url]
        run = cli(*args)
        assert run.returncode == 0, run.stderr
        assert [s.command for s in vehicle.missions.fence] == [MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION]
        _start_and_wait(vehicle, url, lambda: vehicle.flight.finished)
        assert vehicle.flight.finished and vehicle.fence_breaches == 0 and vehicle.breach_action is None
        # the plain route through the zone, uploaded alone: the fence stays and the vehicle meets it
        run = cli("--geojson", str(EXAMPLE), "--upload", url)
        assert run.returncode == 0, run.stderr
        assert len(vehicle.missions.fence) == 1, "a mission upload leaves the fence as it was"
        _start_and_wait(vehicle, url, lambda: vehicle.breach_action is not None)
        assert vehicle.fence_breaches >= 1
        assert vehicle.breach_action == ("BRAKE" if dialect == "ardupilot" else "LOITER")
        e, n, _ = vehicle.breach_log[0].at
        origin = (plain.frame.lat0, plain.frame.lon0)
        centre = points_en([lat], [lon], *origin)[0]
        radius = vehicle.missions.fence[0].param1  # the zone's 10 m, rounded up to whole metres
        assert 10.0 <= radius <= 11.0
        assert math.hypot(e - centre[0], n - centre[1]) <= radius, "breached at the fence's edge, on the way in"

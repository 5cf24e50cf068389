"""Shared fixtures: the bundled example city and the bundled real cities (examples/cities)."""

from __future__ import annotations

import itertools
import json
import os
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "city.geojson"
CITIES = Path(os.environ.get("MISSIONPLAN_CITIES", ROOT / "examples" / "cities"))


# Loopback UDP ports for tests, each pytest-xdist worker in its own block below the kernel's ephemeral
# range (32768-60999 on Linux). A port from bind(0) is free only until released: the kernel may then
# hand it to another worker's implicit bind (a udpout socket, MAVSDK, Dask), and pymavlink's udpin
# binds with SO_REUSEADDR, so two ground stations could share it silently. A block of our own cannot be.
PORT_BASE, PORTS_PER_WORKER, BLOCKS = 20000, 200, 60  # 20000..31999


def _worker_index() -> int:
    name = os.environ.get("PYTEST_XDIST_WORKER", "gw0")  # "gw3"; unset when not under xdist
    return int(name[2:]) if name[2:].isdigit() else 0


_next_port = itertools.count()


def free_udp_port() -> int:
    """A loopback UDP port in this worker's block that nothing holds now (checked with a bind)."""
    first = PORT_BASE + _worker_index() % BLOCKS * PORTS_PER_WORKER
    for _ in range(PORTS_PER_WORKER):
        port = first + next(_next_port) % PORTS_PER_WORKER
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue  # held by a process outside the suite: the next one
            return port
    raise RuntimeError(f"no free UDP port in {first}..{first + PORTS_PER_WORKER - 1}")


# Modules whose tests run on one xdist worker, in order (--dist loadgroup): the real SITLs share fixed
# ports (5760, 14550); the Dask worker-death tests wait on worker restarts that a flight on the other
# core slowed past the cluster's 120 s patience, so they take turns with the flights instead
SERIAL_MODULES = ("test_real_sitl", "test_batch_chunks", "test_real_sitl_fleet", "test_real_sitl_timing")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "xdist_group(name): run on one xdist worker with the others of its group")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.module is not None and item.module.__name__.rpartition(".")[2] in SERIAL_MODULES:
            item.add_marker(pytest.mark.xdist_group("serial"))


@pytest.fixture(autouse=True)
def _every_json_document_matches_the_schema(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Each ``--json`` document written in this process (the CLI, batch's results.jsonl, the MAVProxy
    module's save: all through ``jsonio.document_dumps``) is checked against the schema as it is
    written. A mismatch fails there (pytest.fail is no Exception, so no ``except Exception`` in the
    product hides it) and again at teardown (in case a thread swallowed it)."""
    from missionplan.document import jsonio
    from tests.document_schema import problems

    original = jsonio.document_dumps
    found: list[str] = []

    def checked(doc: dict[str, Any], indent: int | None = 2) -> str:
        text = original(doc, indent)
        wrong = problems(json.loads(text))
        if wrong:
            found.extend(wrong)
            pytest.fail("a --json document does not match its schema:\n  " + "\n  ".join(wrong), pytrace=False)
        return text

    monkeypatch.setattr(jsonio, "document_dumps", checked)
    yield
    assert not found, "a --json document did not match its schema:\n  " + "\n  ".join(found)


def _city(relative: str) -> Path:
    path = CITIES / relative
    if not path.exists():
        pytest.skip(f"real city file {path} not found (set MISSIONPLAN_CITIES to the cities folder)")
    return path


@pytest.fixture
def example_city() -> Path:
    return EXAMPLE


@pytest.fixture
def boston() -> Path:
    return _city("boston-overture/boston_repaired.geojson")


@pytest.fixture
def boston_truncated() -> Path:
    return _city("boston-overture/boston.geojson")


@pytest.fixture
def busan() -> Path:
    return _city("busan-osm/export.geojson")


def square(lon: float, lat: float, size_deg: float = 0.0002) -> list[list[float]]:
    """A closed counter-clockwise ring, about 20 m across at mid latitudes."""
    return [[lon, lat], [lon + size_deg, lat], [lon + size_deg, lat + size_deg], [lon, lat + size_deg], [lon, lat]]


def feature(geometry: dict, **props: object) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": props}


def collection(*features: dict) -> dict:
    return {"type": "FeatureCollection", "features": list(features)}


@pytest.fixture
def mavsdk_vehicle():  # type: ignore[no-untyped-def]
    """MAVSDK's own vehicle-side mission server (MissionRawServer): an implementation not ours."""
    from types import SimpleNamespace

    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    from missionplan.vehicle.mavsdk_backend import silence_mavsdk_logs

    silence_mavsdk_logs()
    port = free_udp_port()
    vehicle = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    assert int(vehicle.add_any_connection(f"udpout://127.0.0.1:{port}")) == 0
    server = MissionRawServer(vehicle.server_component())
    received: list = []
    server.subscribe_incoming_mission(lambda result, plan, *_: received.append((result, plan)))
    yield SimpleNamespace(url=f"udpin:127.0.0.1:{port}", received=received)
    vehicle.destroy()

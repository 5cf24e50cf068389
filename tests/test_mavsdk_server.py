"""MAVSDK's MissionRawServer as the vehicle: an independent implementation of the protocol."""

from __future__ import annotations

import random
import select
import socket
import threading
import time

import numpy as np
import pytest

from missionplan.mission.items import Autopilot, build_mission
from missionplan.vehicle.protocol.transfer import TransferSettings
from missionplan.vehicle.verified_upload import open_session, upload_mission
from missionplan.vehicle.verify import compare
from tests.conftest import free_udp_port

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
    from missionplan.mission.items import MissionItem

    as_items = [MissionItem(**{f: getattr(g, f) for f in MissionItem.__dataclass_fields__}) for g in got]
    assert compare(MISSION.items, as_items, Autopilot.GENERIC) == []


class LossyRelay:
    """UDP between a vehicle sending to ``vehicle_port`` and a GCS listening on ``gcs_port``,
    dropping each datagram (either way) with probability ``loss``, which may change on the way."""

    def __init__(self, vehicle_port: int, gcs_port: int, seed: int) -> None:
        self.loss, self.gcs_port, self.rng = 0.0, gcs_port, random.Random(seed)
        self.from_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.from_vehicle.bind(("127.0.0.1", vehicle_port))
        self.to_gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_addr: tuple[str, int] | None = None
        self.dropped = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._pump, daemon=True)

    def _pump(self) -> None:
        while not self.stop.is_set():
            ready, _, _ = select.select([self.from_vehicle, self.to_gcs], [], [], 0.05)
            for sock in ready:
                data, addr = sock.recvfrom(65536)
                if sock is self.from_vehicle:
                    self.vehicle_addr = addr
                if self.rng.random() < self.loss:
                    self.dropped += 1
                elif sock is self.from_vehicle:
                    self.to_gcs.sendto(data, ("127.0.0.1", self.gcs_port))
                elif self.vehicle_addr is not None:
                    self.from_vehicle.sendto(data, self.vehicle_addr)

    def __enter__(self) -> LossyRelay:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(2)
        self.from_vehicle.close()
        self.to_gcs.close()


def test_read_back_through_a_thirty_percent_lossy_relay_to_mavsdks_server() -> None:
    """The issue saw the read-back give up here too. (MAVSDK's server takes any item it is sent as
    the next one, so the upload goes over a clean link; the read-backs then over 30 % loss.)"""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    relay_port, gcs_port = free_udp_port(), free_udp_port()
    vehicle = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    try:
        assert int(vehicle.add_any_connection(f"udpout://127.0.0.1:{relay_port}")) == 0
        server = MissionRawServer(vehicle.server_component())
        server.subscribe_incoming_mission(lambda *_: None)
        with LossyRelay(relay_port, gcs_port, seed=5) as relay:
            session = open_session(f"udpin:127.0.0.1:{gcs_port}", connect_timeout=10)
            try:
                assert upload_mission(session, MISSION).verified
                relay.loss = 0.3
                read_backs = [session.download(TransferSettings())[0] for _ in range(5)]
            finally:
                session.close()
    finally:
        vehicle.destroy()
    assert relay.dropped > 0
    assert all(compare(MISSION.items, held, Autopilot.GENERIC) == [] for held in read_backs)

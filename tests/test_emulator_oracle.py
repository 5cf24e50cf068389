"""The emulator is a second opinion, not a mirror: a bug planted in the product fails against it.

The emulator decodes and stores items with its own code (``sitl/wire.py``, ``sitl/ardupilot.py``,
``sitl/px4.py``). So a decoder that swaps param1 and param2, which used to cancel out on the
round trip through the emulator, now fails the upload; and a comparison that ignores params no
longer notices a vehicle that changed a hold time or a speed. Both on each dialect, through the
product's own upload path; the unpatched product verifies.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from missionplan.mission.items import Autopilot, Cmd, MissionItem, build_mission, for_autopilot
from missionplan.vehicle import verify
from missionplan.vehicle.protocol import transfer
from missionplan.vehicle.verified_upload import UploadFailed, UploadReport, open_session, upload_mission
from sitl import Faults, VehicleEmulator
from tests.conftest import free_udp_port

HOME = (47.3769, 8.5417, 488.0)
WPS = np.array([[HOME[0], HOME[1], 10.0]] + [[HOME[0] + 1e-4 * i, HOME[1] + 1.3e-4 * i, 10.0 + i] for i in range(1, 6)])
MISSION = build_mission(WPS, end="land", speed=6.0, holds={2: 3.0, 4: 5.0})  # hold times and a speed
DIALECTS = ["px4", "ardupilot"]
AUTOPILOT = {"px4": Autopilot.PX4, "ardupilot": Autopilot.ARDUPILOTMEGA}


def upload(dialect: str, faults: Faults | None = None) -> UploadReport:
    """MISSION through open_session + upload_mission (pymavlink), to a fresh emulator."""
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, faults=faults):
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=10)
        try:
            return upload_mission(session, MISSION, home_alt_amsl=HOME[2])
        finally:
            session.close()


def fails(dialect: str, faults: Faults | None = None) -> str | None:
    """Why the upload did not verify, or None when it did."""
    try:
        report = upload(dialect, faults)
    except UploadFailed as exc:
        return str(exc)
    return None if report.verified else "; ".join(report.mismatches) or "not verified"


def plant(monkeypatch: pytest.MonkeyPatch, original: Callable[..., Any], bug: Callable[..., Any]) -> None:
    """Replace a product function wherever it is reachable by name (modules that imported it too)."""
    name = original.__name__
    for module in list(sys.modules.values()):
        if getattr(module, name, None) is original:
            monkeypatch.setattr(module, name, bug)


def seq_of(dialect: str, wanted: Callable[[MissionItem], bool]) -> int:
    return next(it.seq for it in for_autopilot(MISSION, AUTOPILOT[dialect], HOME[2]) if wanted(it))


@pytest.mark.parametrize("dialect", DIALECTS)
def test_the_unpatched_product_verifies_hold_times_and_speed(dialect: str) -> None:
    assert fails(dialect) is None


@pytest.mark.parametrize("dialect", DIALECTS)
def test_a_decoder_that_swaps_param1_and_param2_fails_the_upload(dialect: str, monkeypatch: pytest.MonkeyPatch) -> None:
    real = transfer.item_from_message

    def swapped(msg: Any) -> MissionItem:
        item = real(msg)
        return replace(item, param1=item.param2, param2=item.param1)

    plant(monkeypatch, real, swapped)
    why = fails(dialect)
    assert why is not None, "the swap went unnoticed: the emulator mirrors the product's decoder"
    assert "param1" in why or "param2" in why


@pytest.mark.parametrize("dialect", DIALECTS)
@pytest.mark.parametrize(
    ("what", "field", "item"),
    [
        ("a hold time", "param1", lambda it: it.command == Cmd.NAV_WAYPOINT and it.param1 > 0),
        ("a speed", "param2", lambda it: it.command == Cmd.DO_CHANGE_SPEED),
    ],
)
def test_a_compare_that_ignores_params_misses_a_vehicle_that_changed_one(
    dialect: str, what: str, field: str, item: Callable[[MissionItem], bool], monkeypatch: pytest.MonkeyPatch
) -> None:
    changed = Faults(corrupt_seq=seq_of(dialect, item), corrupt_field=field, corrupt_by=1.0)
    why = fails(dialect, changed)
    assert why is not None and field in why, f"the product did not notice {what} changed in storage"

    real = verify.compare

    def ignoring_params(sent: Sequence[MissionItem], held: Sequence[MissionItem], *args: Any) -> list[str]:
        if len(sent) != len(held):
            return real(sent, held, *args)
        same = [
            replace(b, param1=a.param1, param2=a.param2, param3=a.param3, param4=a.param4)
            for a, b in zip(sent, held, strict=True)
        ]
        return real(sent, same, *args)

    plant(monkeypatch, real, ignoring_params)
    assert fails(dialect, changed) is None, "with the planted bug the same upload passes: the check above catches it"

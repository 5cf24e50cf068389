"""Is what the vehicle holds what we sent? Item by item, as each autopilot stores items.

The storage rules (which fields a vehicle drops, rounds or re-encodes, per command and vehicle
type) are in ``storage.py``, written from ArduPilot's and PX4's source. A field the vehicle
keeps must read back as sent; a changed command, position, altitude or kept parameter is always
a mismatch. ArduPilot's seq 0 is its home: it reads back as the vehicle's own home and is skipped.
"""

from __future__ import annotations

from collections.abc import Sequence

from missionplan.mission.autopilots import MAV_TYPE_QUADROTOR
from missionplan.mission.items import Autopilot, MissionItem
from missionplan.vehicle import storage


def compare(
    sent: Sequence[MissionItem], held: Sequence[MissionItem], autopilot: int, vehicle_type: int = MAV_TYPE_QUADROTOR
) -> list[str]:
    """Every difference that matters, as sentences; empty when the vehicle holds the mission."""
    if len(sent) != len(held):
        return [f"the vehicle holds {len(held)} items, {len(sent)} were sent"]
    skip_home = autopilot == Autopilot.ARDUPILOTMEGA
    problems = []
    for a, b in zip(sent, held, strict=True):
        if not (skip_home and a.seq == 0):
            problems += [f"item {a.seq}: {p}" for p in differences(a, b, autopilot, vehicle_type)]
    return problems


def differences(a: MissionItem, b: MissionItem, autopilot: int, vehicle_type: int = MAV_TYPE_QUADROTOR) -> list[str]:
    """How ``b`` (held) differs from ``a`` (sent) in what this vehicle keeps."""
    if a.command != b.command:
        return [f"command sent {a.command}, held {b.command}"]
    rule = storage.kept(autopilot, vehicle_type, a.command)
    out = [
        f"{name} sent {getattr(a, name)}, held {getattr(b, name)}"
        for name in ("seq", "autocontinue", "mission_type")
        if getattr(a, name) != getattr(b, name)
    ]
    if storage.stored_frame(autopilot, a.frame, rule.located) != storage.stored_frame(autopilot, b.frame, rule.located):
        out.append(f"frame sent {a.frame}, held {b.frame}")
    for i, same in enumerate(rule.params, start=1):
        name = f"param{i}"
        if not same(getattr(a, name), getattr(b, name)):
            out.append(f"{name} sent {getattr(a, name)}, held {getattr(b, name)}")
    return out + _position(a, b, rule)


def _position(a: MissionItem, b: MissionItem, rule: storage.Kept) -> list[str]:
    if not rule.located:
        return []
    out = []
    if (a.x, a.y) != (b.x, b.y) and not (rule.zero_position_ok and (b.x, b.y) == (0, 0)):
        out.append(f"position sent {a.x},{a.y}, held {b.x},{b.y}")
    if not rule.altitude(a.z, b.z):
        out.append(f"altitude sent {a.z:.2f}, held {b.z:.2f}")
    return out

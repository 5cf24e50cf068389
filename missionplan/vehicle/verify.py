"""Is what the vehicle holds what we sent? Item by item, with each autopilot's known equivalences.

ArduPilot stores only the fields it uses, in its own encoding (research notes §1.4, §8): seq 0
reads back as its current home; frame 6 comes back as 3 and 5 as 0; RTL as frame 0;
NAV_TAKEOFF with lat/lon 0; NAV_WAYPOINT's delay and acceptance radius as whole numbers up to
255; altitudes in centimetres; param3/param4 are not kept. Those are equivalences, not
mismatches. PX4 and spec-following vehicles return what they were sent (floats as float32).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from missionplan.mission import Autopilot, Cmd, Frame, MissionItem

_ARDUPILOT_FRAME = {
    Frame.GLOBAL_RELATIVE_ALT_INT: Frame.GLOBAL_RELATIVE_ALT,
    Frame.GLOBAL_INT: Frame.GLOBAL,
    Frame.GLOBAL_TERRAIN_ALT_INT: Frame.GLOBAL_TERRAIN_ALT,
}


def _float32_equal(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-6 * max(1.0, abs(a))


def _ardupilot_byte(value: float) -> int:
    return 0 if not math.isfinite(value) else max(0, min(255, int(value)))


def compare(sent: Sequence[MissionItem], held: Sequence[MissionItem], autopilot: int) -> list[str]:
    """Every difference that matters, as sentences; empty when the vehicle holds the mission."""
    if len(sent) != len(held):
        return [f"the vehicle holds {len(held)} items, {len(sent)} were sent"]
    ardupilot = autopilot == Autopilot.ARDUPILOTMEGA
    problems = []
    for a, b in zip(sent, held, strict=True):
        if ardupilot and a.seq == 0:
            continue  # home: the vehicle reports its own
        problems += [f"item {a.seq}: {p}" for p in (_ardupilot_diff(a, b) if ardupilot else _exact_diff(a, b))]
    return problems


def _exact_diff(a: MissionItem, b: MissionItem) -> list[str]:
    out = []
    for name in ("seq", "frame", "command", "autocontinue", "x", "y", "mission_type"):
        if getattr(a, name) != getattr(b, name):
            out.append(f"{name} sent {getattr(a, name)}, held {getattr(b, name)}")
    for name in ("param1", "param2", "param3", "param4", "z"):
        if not _float32_equal(getattr(a, name), getattr(b, name)):
            out.append(f"{name} sent {getattr(a, name)}, held {getattr(b, name)}")
    return out


def _ardupilot_diff(a: MissionItem, b: MissionItem) -> list[str]:
    out = []
    if a.command != b.command:
        return [f"command sent {a.command}, held {b.command}"]
    frame = Frame.GLOBAL if a.command == Cmd.NAV_RETURN_TO_LAUNCH else _ARDUPILOT_FRAME.get(Frame(a.frame), a.frame)
    if b.frame not in (a.frame, frame):
        out.append(f"frame sent {a.frame}, held {b.frame}")
    if a.command == Cmd.NAV_TAKEOFF:
        position_ok = (b.x, b.y) in ((0, 0), (a.x, a.y))
    else:
        position_ok = (a.x, a.y) == (b.x, b.y) or a.frame == Frame.MISSION
    if not position_ok:
        out.append(f"position sent {a.x},{a.y}, held {b.x},{b.y}")
    if a.command != Cmd.NAV_RETURN_TO_LAUNCH and abs(a.z - b.z) > 0.011:  # stored in cm
        out.append(f"altitude sent {a.z:.2f}, held {b.z:.2f}")
    if a.command == Cmd.NAV_WAYPOINT:
        for name in ("param1", "param2"):
            if _ardupilot_byte(getattr(a, name)) != _ardupilot_byte(getattr(b, name)):
                out.append(f"{name} sent {getattr(a, name)}, held {getattr(b, name)}")
    if a.command == Cmd.DO_CHANGE_SPEED and not _float32_equal(a.param2, b.param2):
        out.append(f"speed sent {a.param2}, held {b.param2}")
    return out

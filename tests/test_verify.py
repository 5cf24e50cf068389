"""The read-back comparison and the warnings before sending, per autopilot, from their source.

Each held item here is written out by hand from what the autopilot's code reads back (see
``missionplan/vehicle/storage.py``), not taken from the emulator.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from missionplan.mission.autopilots import wp_radius_param
from missionplan.mission.items import Autopilot, Cmd, Frame, MissionItem, build_mission, for_autopilot
from missionplan.vehicle.advice import storage_warnings
from missionplan.vehicle.verify import compare, differences

AP, PX4, GENERIC = int(Autopilot.ARDUPILOTMEGA), int(Autopilot.PX4), int(Autopilot.GENERIC)
QUAD, FIXED_WING = 2, 1
NAN = math.nan
WPS = np.array([[47.3769, 8.5417, 10.0], [47.3772, 8.5421, 20.37], [47.3775, 8.5419, 18.0]])


def item(
    command: int,
    frame: int = Frame.GLOBAL_RELATIVE_ALT_INT,
    *params: float,
    x: int = 473772000,
    y: int = 85421000,
    z: float = 20.0,
    seq: int = 1,
) -> MissionItem:
    p = [*params, 0.0, 0.0, 0.0, 0.0][:4]
    return MissionItem(seq, int(frame), int(command), 0, 1, *p, x, y, z)


def waypoint(hold: float = 0.0, radius: float = 0.0, yaw: float = NAN, **kw: float) -> MissionItem:
    return item(Cmd.NAV_WAYPOINT, Frame.GLOBAL_RELATIVE_ALT_INT, hold, radius, 0.0, yaw, **kw)  # type: ignore[arg-type]


SPEED = item(Cmd.DO_CHANGE_SPEED, Frame.MISSION, 1.0, 9.0, -1.0, 0.0, x=0, y=0, z=0.0)
RTL = item(Cmd.NAV_RETURN_TO_LAUNCH, Frame.MISSION, x=0, y=0, z=0.0)
LAND = item(Cmd.NAV_LAND, Frame.GLOBAL_RELATIVE_ALT_INT, 0.0, 0.0, 0.0, NAN, z=0.0)
TAKEOFF = item(Cmd.NAV_TAKEOFF, Frame.GLOBAL_RELATIVE_ALT_INT, 0.0, 0.0, 0.0, NAN, z=10.0)


# ---- equivalences: what each autopilot reads back for what was sent --------------------------

EQUIVALENT = [
    # ArduCopter: NAV_WAYPOINT keeps only the hold time, whole seconds; frame 6 reads back as 3
    (AP, QUAD, waypoint(radius=2.5), replace(waypoint(), frame=3, param4=0.0)),
    (AP, QUAD, waypoint(hold=2.5), replace(waypoint(hold=2.0), frame=3, param4=0.0)),
    (AP, QUAD, waypoint(z=20.37), replace(waypoint(z=20.369998931884766), frame=3, param4=0.0)),  # cm, float32
    # DO commands come back in frame 0 with no position; the speed type is a whole number
    (AP, QUAD, SPEED, replace(SPEED, frame=0)),
    (AP, QUAD, RTL, replace(RTL, frame=0)),
    # NAV_LAND keeps the sign of param4 only (NaN is not negative: reads back 1)
    (AP, QUAD, LAND, replace(LAND, frame=3, param4=1.0)),
    # NAV_TAKEOFF: lat/lon may read back as 0 (seen on Copter SITL), yaw dropped
    (AP, QUAD, TAKEOFF, replace(TAKEOFF, frame=3, x=0, y=0, param4=0.0)),
    # ArduPlane: radius and pass-by in whole metres up to 255, hold time dropped
    (AP, FIXED_WING, waypoint(hold=2.0, radius=2.5), replace(waypoint(radius=2.0), frame=3, param4=0.0)),
    (AP, FIXED_WING, waypoint(radius=300.0), replace(waypoint(radius=255.0), frame=3, param4=0.0)),
    # PX4: param3 dropped, yaw wrapped into [0, 360), relative frame in int or float mode
    (PX4, QUAD, replace(waypoint(yaw=-90.0), param3=4.0), waypoint(yaw=270.0)),
    (PX4, QUAD, waypoint(radius=2.5, hold=2.5), replace(waypoint(radius=2.5, hold=2.5), frame=3)),
    (PX4, QUAD, replace(TAKEOFF, param1=15.0), TAKEOFF),
    (PX4, QUAD, replace(LAND, param1=30.0), LAND),
    (PX4, QUAD, SPEED, SPEED),
    (GENERIC, QUAD, waypoint(radius=2.5), waypoint(radius=2.5)),
]


@pytest.mark.parametrize(("autopilot", "kind", "sent", "held"), EQUIVALENT)
def test_each_autopilots_storage_is_accepted(autopilot: int, kind: int, sent: MissionItem, held: MissionItem) -> None:
    assert differences(sent, held, autopilot, kind) == []


# ---- real differences: always caught ---------------------------------------------------------

DIFFERENT = [
    (AP, QUAD, waypoint(hold=0.0, radius=2.5), replace(waypoint(hold=2.0), frame=3), "param1"),  # swapped
    (AP, QUAD, waypoint(), replace(waypoint(z=23.0), frame=3), "altitude"),
    (AP, QUAD, waypoint(), replace(waypoint(), frame=0), "frame"),  # relative became absolute
    (AP, QUAD, waypoint(), replace(waypoint(x=473772100), frame=3), "position"),
    (AP, QUAD, SPEED, replace(SPEED, frame=0, param2=5.0), "param2"),
    (AP, QUAD, SPEED, replace(SPEED, frame=0, param1=0.0), "param1"),  # ground speed became airspeed
    (AP, QUAD, LAND, replace(LAND, frame=3, param4=-1.0), "param4"),
    (AP, QUAD, TAKEOFF, replace(TAKEOFF, command=int(Cmd.NAV_WAYPOINT), frame=3), "command"),
    (AP, FIXED_WING, waypoint(radius=2.5), replace(waypoint(), frame=3), "param2"),
    (AP, FIXED_WING, waypoint(radius=2.5), replace(waypoint(radius=2.0), frame=3, param3=3.0), "param3"),
    (PX4, QUAD, waypoint(hold=2.0, radius=2.5), waypoint(hold=2.5, radius=2.0), "param1"),  # swapped
    (PX4, QUAD, waypoint(), waypoint(z=23.0), "altitude"),
    (PX4, QUAD, waypoint(), waypoint(yaw=0.0), "param4"),  # NaN (vehicle's choice) became north
    (PX4, QUAD, replace(LAND, param2=1.0), LAND, "param2"),
    (PX4, QUAD, SPEED, replace(SPEED, param3=0.0), "param3"),
    (PX4, QUAD, RTL, replace(RTL, frame=0), "frame"),
    (GENERIC, QUAD, waypoint(), replace(waypoint(), param3=1.0), "param3"),
    (GENERIC, QUAD, waypoint(), replace(waypoint(), autocontinue=0), "autocontinue"),
]


@pytest.mark.parametrize(("autopilot", "kind", "sent", "held", "field"), DIFFERENT)
def test_real_differences_are_caught(
    autopilot: int, kind: int, sent: MissionItem, held: MissionItem, field: str
) -> None:
    problems = differences(sent, held, autopilot, kind)
    assert problems and problems[0].startswith(field), problems


def test_whole_missions_skip_ardupilots_home_and_count_items() -> None:
    mission = build_mission(WPS, end="rtl", speed=9.0, acceptance_radius=2.5)
    sent = for_autopilot(mission, AP, 488.0)
    held = [replace(sent[0], x=1, y=2, z=400.0)] + [_ardupilot_copter_holds(it) for it in sent[1:]]
    assert compare(sent, held, AP, QUAD) == []
    assert compare(sent, held[:-1], AP, QUAD) == [f"the vehicle holds {len(sent) - 1} items, {len(sent)} were sent"]
    moved = [*held[:3], replace(held[3], z=held[3].z + 3), *held[4:]]
    assert [p.split(":")[0] for p in compare(sent, moved, AP, QUAD)] == ["item 3"]


def _ardupilot_copter_holds(it: MissionItem) -> MissionItem:
    """What ArduCopter reads back, written out for the commands build_mission makes."""
    if it.command in (Cmd.DO_CHANGE_SPEED, Cmd.NAV_RETURN_TO_LAUNCH):
        return replace(it, frame=0, param4=0.0, x=0, y=0, z=0.0)
    hold = float(math.trunc(it.param1)) if it.command != Cmd.NAV_LAND else it.param1
    p4 = 1.0 if it.command == Cmd.NAV_LAND else 0.0
    return replace(it, frame=3, param1=hold, param2=0.0, param3=0.0, param4=p4, z=math.trunc(it.z * 100) / 100)


# ---- warnings before sending -----------------------------------------------------------------


def _warnings(autopilot: int, kind: int, **options: object) -> list[str]:
    mission = build_mission(WPS, **options)  # type: ignore[arg-type]
    return storage_warnings(for_autopilot(mission, autopilot, 488.0), autopilot, kind)


def test_a_plain_mission_warns_of_nothing() -> None:
    for autopilot, kind in ((AP, QUAD), (AP, FIXED_WING), (PX4, QUAD), (PX4, FIXED_WING), (GENERIC, QUAD)):
        assert _warnings(autopilot, kind) == [], (autopilot, kind)


def test_acceptance_radius_on_arducopter_names_wpnav_radius() -> None:
    (text,) = _warnings(AP, QUAD, acceptance_radius=2.5)
    assert "--acceptance-radius 2.5" in text and "WPNAV_RADIUS" in text and "250" in text
    assert _warnings(PX4, QUAD, acceptance_radius=2.5) == [], "a PX4 multicopter flies the item's radius"
    (fw,) = _warnings(PX4, FIXED_WING, acceptance_radius=2.5)
    assert "NAV_ACC_RAD" in fw
    (plane,) = _warnings(AP, FIXED_WING, acceptance_radius=2.5)
    assert "whole metres" in plane and "2 m" in plane
    assert _warnings(AP, FIXED_WING, acceptance_radius=3.0) == []


def test_hold_times_are_whole_seconds_on_ardupilot() -> None:
    (text,) = _warnings(AP, QUAD, holds={1: 2.5})
    assert "2.5 s hold" in text and "holds 2 s" in text
    assert _warnings(AP, QUAD, holds={1: 2.0}) == []
    assert "does not store" in _warnings(AP, FIXED_WING, holds={1: 2.0})[0]
    assert _warnings(PX4, QUAD, holds={1: 2.5}) == []


def test_speed_type_and_throttle() -> None:
    assert _warnings(AP, QUAD, speed=9.0) == [], "ground speed and throttle -1: as ArduCopter flies it"
    assert _warnings(PX4, QUAD, speed=9.0) == []
    assert any("MIN_GROUNDSPEED" in t for t in _warnings(AP, FIXED_WING, speed=9.0))
    assert any("airspeed" in t for t in _warnings(PX4, FIXED_WING, speed=9.0))


def test_land_and_rtl_items() -> None:
    assert _warnings(AP, QUAD, end="land") == [] and _warnings(PX4, QUAD, end="land") == []
    assert any("RTL_ALT" in t for t in _warnings(AP, QUAD, end="rtl-direct"))
    assert any("RTL_RETURN_ALT" in t for t in _warnings(PX4, QUAD, end="rtl-direct"))
    land = replace(build_mission(WPS).items[-1], param1=20.0)
    assert any("abort altitude" in t for t in storage_warnings([land], PX4, QUAD))


def test_wp_radius_parameter_per_vehicle() -> None:
    assert wp_radius_param(AP, QUAD) == ("WPNAV_RADIUS", 100.0)
    assert wp_radius_param(AP, FIXED_WING) == ("WP_RADIUS", 1.0)
    assert wp_radius_param(PX4, QUAD) == ("NAV_ACC_RAD", 1.0)
    assert wp_radius_param(GENERIC, QUAD) is None

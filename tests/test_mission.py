import math

import numpy as np
import pytest

from missionplan.mission.items import Autopilot, Cmd, Frame, MissionError, build_mission, for_autopilot, validate

WPS = np.array([[47.37, 8.54, 12.0], [47.3705, 8.5405, 20.0], [47.371, 8.541, 15.0]])


def test_portable_layout_takeoff_waypoints_land() -> None:
    m = build_mission(WPS)
    cmds = [it.command for it in m.items]
    assert cmds == [Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT, Cmd.NAV_WAYPOINT, Cmd.NAV_LAND]
    takeoff, *_, land = m.items
    assert (takeoff.lat, takeoff.lon, takeoff.z) == (pytest.approx(47.37), pytest.approx(8.54), 12.0)
    assert takeoff.x != 0 and takeoff.y != 0, "PX4 flies a takeoff at 0,0 towards 0°N 0°E"
    assert (land.lat, land.lon, land.z) == (pytest.approx(47.371), pytest.approx(8.541), 0.0)
    assert all(it.frame == Frame.GLOBAL_RELATIVE_ALT_INT for it in m.items)
    assert [it.seq for it in m.items] == [0, 1, 2, 3]
    assert [it.current for it in m.items] == [1, 0, 0, 0]
    assert m.items[1].x == round(47.3705 * 1e7) and m.items[1].z == 20.0


def test_rtl_in_frame_2_speed_and_acceptance_radius() -> None:
    m = build_mission(WPS, end="rtl", speed=7.5, acceptance_radius=2.0)
    assert [it.command for it in m.items] == [22, 178, 16, 16, 20]
    assert m.items[1].param2 == 7.5 and m.items[1].frame == Frame.MISSION
    assert m.items[2].param2 == 2.0
    assert m.items[-1].frame == Frame.MISSION
    assert [it.command for it in build_mission(WPS, end="none").items] == [22, 16, 16]


def test_ardupilot_home_at_seq_0_keeps_the_takeoff() -> None:
    m = build_mission(WPS)
    ap = for_autopilot(m, Autopilot.ARDUPILOTMEGA, home_alt_amsl=488.0)
    assert len(ap) == len(m.items) + 1
    assert ap[0].command == Cmd.NAV_WAYPOINT and ap[0].z == 488.0 and ap[0].lat == pytest.approx(47.37)
    assert ap[1].command == Cmd.NAV_TAKEOFF
    assert [it.seq for it in ap] == list(range(len(ap)))
    assert sum(it.current for it in ap) == 1
    validate(ap)
    assert for_autopilot(m, Autopilot.PX4) == m.items
    assert for_autopilot(m, Autopilot.GENERIC) == m.items


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"x": 950_000_000}, "latitude 95"),
        ({"y": -1_900_000_000}, "longitude -190"),
        ({"param1": math.nan}, "param1 is nan"),
        ({"z": math.nan}, "altitude nan"),
        ({"x": 0, "y": 0}, "0°N 0°E"),
        ({"frame": 1}, "local frames"),
        ({"frame": 42}, "unknown frame"),
    ],
)
def test_every_item_is_checked_before_sending(change: dict, message: str) -> None:
    from dataclasses import replace

    items = build_mission(WPS).items
    items[1] = replace(items[1], **change)
    with pytest.raises(MissionError, match=message):
        validate(items)


def test_numbering_current_and_rtl_frame_rules() -> None:
    from dataclasses import replace

    items = build_mission(WPS, end="rtl").items
    with pytest.raises(MissionError, match="numbered"):
        validate([items[1], items[0]])
    with pytest.raises(MissionError, match="exactly one"):
        validate([replace(it, current=1) for it in items])
    with pytest.raises(MissionError, match="RTL must be in frame 2"):
        validate([*items[:-1], replace(items[-1], frame=3)])
    with pytest.raises(MissionError, match="at least a start and a goal"):
        build_mission(WPS[:1])
    with pytest.raises(MissionError, match="unknown end action"):
        build_mission(WPS, end="crash")


def test_one_field_list_in_wire_order() -> None:
    from pymavlink.dialects.v20 import common

    from missionplan.mission.items import FLOAT_FIELDS, ITEM_FIELDS, PARAM_FIELDS

    wire = [f for f in common.MAVLink_mission_item_int_message.fieldnames if not f.startswith("target_")]
    assert list(ITEM_FIELDS) == wire, "send_item passes the fields positionally in this order"
    assert PARAM_FIELDS == ("param1", "param2", "param3", "param4", "x", "y", "z")
    assert set(FLOAT_FIELDS) == {"param1", "param2", "param3", "param4", "z"}

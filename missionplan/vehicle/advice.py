"""What a vehicle will not hold or fly as the mission says, said before the mission is sent.

From the same sources as ``storage.py`` (ArduPilot/ardupilot, PX4/PX4-Autopilot), plus how the
autopilots use what they keep:

- ArduCopter flies every waypoint to its WPNAV_RADIUS parameter (cm); the item's radius is not
  stored (``AP_Mission::mavlink_int_to_mission_cmd``). Rover's radius is WP_RADIUS (m). ArduPlane
  keeps the radius in whole metres up to 255 but drops the hold time.
- DO_CHANGE_SPEED on ArduCopter: speed types 0 and 1 both set the horizontal speed, throttle is
  ignored (``ModeAuto::do_change_speed``); on ArduPlane type 1 sets MIN_GROUNDSPEED, not the
  cruise speed, and throttle -1 means no change (``Plane::do_change_speed``).
- PX4 uses a waypoint's radius and hold time only on multicopters
  (``MissionBlock::is_mission_item_reached``, ``MissionBlock::get_time_inside`` in
  ``src/modules/navigator/mission_block.cpp``); its navigator takes DO_CHANGE_SPEED's speed as
  the cruise speed whatever the speed type ("not differentiating ground and airspeed yet",
  ``navigator_main.cpp``); NAV_LAND's abort altitude (param1) is not stored
  (``format_mavlink_mission_item``: "TODO: abort alt").
- The RTL item keeps no altitude on either autopilot: ArduPilot returns at RTL_ALT, PX4 at
  RTL_RETURN_ALT along the path RTL_TYPE chooses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from missionplan.mission.autopilots import (
    MAV_TYPE_FIXED_WING,
    MAV_TYPE_GROUND_ROVER,
    MAV_TYPE_SURFACE_BOAT,
    MAV_TYPE_VTOL,
    is_arduplane,
    wp_radius_param,
)
from missionplan.mission.items import Autopilot, Cmd, MissionItem


def storage_warnings(items: Sequence[MissionItem], autopilot: int, vehicle_type: int) -> list[str]:
    """One sentence per thing in ``items`` the vehicle drops, rounds or flies differently."""
    if autopilot == Autopilot.ARDUPILOTMEGA:
        found = _ardupilot(items, vehicle_type)
    elif autopilot == Autopilot.PX4:
        found = _px4(items, vehicle_type)
    else:
        found = []
    return list(dict.fromkeys(found))  # one of each, in mission order


def _ardupilot(items: Sequence[MissionItem], vehicle_type: int) -> list[str]:
    plane = is_arduplane(vehicle_type)
    build = "ArduPlane" if plane else "ArduPilot " + ("Rover" if _rover(vehicle_type) else "Copter")
    out = []
    for it in items:
        if it.seq == 0 and it.command == Cmd.NAV_WAYPOINT:
            continue  # home
        if it.command == Cmd.NAV_WAYPOINT:
            out += _ap_waypoint(it, plane, build, vehicle_type)
        elif it.command == Cmd.DO_CHANGE_SPEED:
            out += _ap_speed(it, plane, build)
        elif it.command == Cmd.NAV_RETURN_TO_LAUNCH:
            out.append(
                "the RTL item keeps no altitude on ArduPilot: the vehicle climbs to its RTL_ALT parameter "
                "and flies straight home"
            )
    return out


def _ap_waypoint(it: MissionItem, plane: bool, build: str, vehicle_type: int) -> list[str]:
    out = []
    radius, hold = it.param2, it.param1
    if radius > 0 and not plane and hold == 0:  # a held waypoint's radius is the stop's own (HOLD_RADIUS_M)
        param = wp_radius_param(Autopilot.ARDUPILOTMEGA, vehicle_type)
        assert param is not None, "ArduPilot has a waypoint radius parameter in the autopilot table"
        name, scale = param
        unit = "cm" if scale == 100.0 else "m"
        out.append(
            f"--acceptance-radius {radius:g}: {build} does not store a waypoint's radius (only its hold "
            f"time); it flies every waypoint to its {name} parameter, in {unit} (--set-wp-radius sets it to "
            f"{radius * scale:g})"
        )
    if radius > 0 and plane and _truncated(radius, 255) != radius:
        out.append(
            f"--acceptance-radius {radius:g}: ArduPlane stores it in whole metres up to 255: "
            f"it flies {_truncated(radius, 255)} m"
        )
    if hold > 0 and plane:
        out.append(f"the {hold:g} s hold at item {it.seq}: ArduPlane does not store waypoint hold times")
    if hold > 0 and not plane and _truncated(hold, 65535) != hold:
        out.append(
            f"the {hold:g} s hold at item {it.seq}: {build} stores whole seconds, it holds {_truncated(hold, 65535)} s"
        )
    return out


def _ap_speed(it: MissionItem, plane: bool, build: str) -> list[str]:
    kind, speed, throttle = it.param1, it.param2, it.param3
    out = []
    if kind != math.trunc(kind) or not 0 <= kind <= 3:
        out.append(f"--speed: speed type {kind:g} is not one ArduPilot knows (0 air, 1 ground, 2 climb, 3 descent)")
    if plane and int(kind) == 1:
        out.append(
            f"--speed {speed:g}: on ArduPlane a ground-speed DO_CHANGE_SPEED sets MIN_GROUNDSPEED, "
            "not the cruise speed (use speed type 0, airspeed)"
        )
    if plane and throttle > 100:
        out.append(f"--speed: throttle {throttle:g} % is out of range and ignored")
    if not plane and throttle > 0:
        out.append(f"--speed: {build} ignores DO_CHANGE_SPEED's throttle")
    return out


def _px4(items: Sequence[MissionItem], vehicle_type: int) -> list[str]:
    fixed_wing = vehicle_type == MAV_TYPE_FIXED_WING
    vtol = vehicle_type in MAV_TYPE_VTOL
    out = []
    for it in items:
        if it.command == Cmd.NAV_WAYPOINT and it.param2 > 0 and (fixed_wing or vtol):
            out.append(
                f"--acceptance-radius {it.param2:g}: PX4 uses a waypoint's own radius only when flying as a "
                "multicopter; as a fixed-wing it flies NAV_ACC_RAD and its path controller's switch "
                "distance"
            )
        if it.command == Cmd.NAV_WAYPOINT and it.param1 > 0 and (fixed_wing or vtol):
            out.append(f"the {it.param1:g} s hold at item {it.seq}: PX4 holds at waypoints only as a multicopter")
        if it.command == Cmd.DO_CHANGE_SPEED and it.param2 > 0 and int(it.param1) != 1:
            out.append(f"--speed {it.param2:g}: PX4's navigator takes it as the cruise speed whatever the speed type")
        if it.command == Cmd.DO_CHANGE_SPEED and fixed_wing and it.param2 > 0:
            out.append(f"--speed {it.param2:g}: a PX4 fixed-wing flies it as airspeed, within FW_AIRSPD_MIN..MAX")
        if it.command == Cmd.NAV_LAND and it.param1 != 0:
            out.append(f"item {it.seq}: PX4 does not store NAV_LAND's abort altitude (param1)")
        if it.command == Cmd.NAV_RETURN_TO_LAUNCH:
            out.append(
                "the RTL item keeps no altitude on PX4: the vehicle returns at RTL_RETURN_ALT, along the "
                "path its RTL_TYPE parameter chooses (home or the nearest rally point by default)"
            )
    return out


def _rover(vehicle_type: int) -> bool:
    return vehicle_type in (MAV_TYPE_GROUND_ROVER, MAV_TYPE_SURFACE_BOAT)


def _truncated(value: float, limit: int) -> int:
    return 0 if not math.isfinite(value) or value <= 0 else min(limit, math.trunc(value))

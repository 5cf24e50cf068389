"""What each autopilot keeps of a mission item, field by field, from the autopilots' own source.

A read-back is the vehicle's storage put back into MISSION_ITEM_INT, so a field the vehicle
drops comes back as its default and a field it rounds comes back rounded. Each field of each
command has a comparison saying when a held value is the same as the sent one; anything not
listed here is compared exactly (float32 precision). Written from these sources, not from the
bundled emulator:

ArduPilot (ArduPilot/ardupilot), ``libraries/AP_Mission/AP_Mission.cpp`` (``AP_Mission::mavlink_int_to_mission_cmd``
stores, ``AP_Mission::mission_cmd_to_mavlink_int`` reads back; ``stored_in_location`` says which
commands keep a position) and ``libraries/GCS_MAVLink/MissionItemProtocol_Waypoints.cpp``
(``get_item``: autocontinue always 1):

- location commands (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND): lat/lon as sent; altitude as int32
  centimetres (``packet.z * 100.0f``, truncated); frame by its relative_alt / terrain_alt bits, so
  6 and 3 read back as 3, 5, 0 and 2 as 0, 11 and 10 as 10;
- every other command (DO_CHANGE_SPEED, NAV_RETURN_TO_LAUNCH): frame 0 and no position
  (``packet.frame = 0``), whatever was sent;
- NAV_WAYPOINT: ArduPlane packs the acceptance radius (param2) and pass-by distance (param3) in
  one uint16 as whole metres up to 255 and drops the hold time; every other build (the ``#else``
  branch: Copter, Rover, Sub) keeps only param1, the hold time, as a uint16 of whole seconds;
- NAV_TAKEOFF: param1 (minimum pitch) as a uint16; NAV_LAND: param1 (abort altitude) as a uint16
  and only the sign of param4 (``loiter_ccw = is_negative(param4)``, read back as -1 or 1);
- DO_CHANGE_SPEED: speed type as a uint8, speed and throttle as floats (``Change_Speed_Command``
  in ``AP_Mission.h``), param4 dropped; NAV_RETURN_TO_LAUNCH keeps nothing.

Observed on Copter SITL 4.7 (docs/autopilots.md): NAV_TAKEOFF may read back with lat/lon 0, so
both are accepted for it.

PX4 (PX4/PX4-Autopilot), ``src/modules/mavlink/mavlink_mission.cpp`` (``MavlinkMissionManager::
parse_mavlink_mission_item`` stores, ``format_mavlink_mission_item`` reads back):

- items in a global frame keep lat/lon (as doubles), altitude (float) and whether it is
  relative; the read-back frame is rebuilt from that (6 or 3 for relative, 5 or 0 for absolute,
  after the int mode of the transfer), and param1-4 are rebuilt per command: NAV_WAYPOINT keeps
  hold time, acceptance radius and yaw, NAV_LAND land-precision mode and yaw, NAV_TAKEOFF only
  yaw; everything else reads back 0. Yaw is stored as ``wrap_2pi(radians(param4))``: it comes
  back in degrees in [0, 360), NaN stays NaN;
- items in MAV_FRAME_MISSION (DO_CHANGE_SPEED, NAV_RETURN_TO_LAUNCH) keep all seven parameters.

A spec-following vehicle (MAVSDK's MissionRawServer) keeps everything.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from missionplan.mission.autopilots import is_arduplane
from missionplan.mission.items import Autopilot, Cmd, Frame

Same = Callable[[float, float], bool]  # is the held value the sent one, as this vehicle keeps it?


def exact(sent: float, held: float) -> bool:
    """Equal as float32 (the wire type); NaN equals NaN."""
    if math.isnan(sent) or math.isnan(held):
        return math.isnan(sent) and math.isnan(held)
    return bool(np.float32(sent) == np.float32(held)) or abs(sent - held) <= 1e-6 * max(1.0, abs(sent))


def dropped(sent: float, held: float) -> bool:
    """The vehicle keeps nothing of this field: any read-back is its default."""
    return True


def whole(limit: int) -> Same:
    """Kept as an unsigned integer up to ``limit`` (C++ float-to-unsigned: truncated)."""

    def same(sent: float, held: float) -> bool:
        return _unsigned(sent, limit) == _unsigned(held, limit)

    return same


def sign_only(sent: float, held: float) -> bool:
    """Only ``is_negative(value)`` is kept (NaN is not negative)."""
    return (sent < 0) == (held < 0)


def centimetres(sent: float, held: float) -> bool:
    """Kept in whole centimetres (ArduPilot truncates, so the read-back may be up to 1 cm lower)."""
    return math.isfinite(held) and abs(sent - held) <= 0.0101


def heading(sent: float, held: float) -> bool:
    """Kept as an angle: -90 and 270 are the same yaw; NaN (the vehicle's choice) stays NaN."""
    if math.isnan(sent) or math.isnan(held):
        return math.isnan(sent) and math.isnan(held)
    gap = (sent - held) % 360.0
    return min(gap, 360.0 - gap) <= 1e-3


def _unsigned(value: float, limit: int) -> int:
    if not math.isfinite(value) or value <= 0:
        return 0
    return min(limit, math.trunc(value))


@dataclass(frozen=True)
class Kept:
    """How one command is stored: its four params, and whether x/y/z are kept as a position."""

    params: tuple[Same, Same, Same, Same]
    located: bool  # x, y, z kept as a position; otherwise the vehicle keeps none of them
    altitude: Same = exact
    zero_position_ok: bool = False  # may read back with lat/lon 0


EXACT = Kept((exact, exact, exact, exact), located=True)
UINT16 = whole(65535)
_AP_NONE = Kept((dropped, dropped, dropped, dropped), located=False)
ARDUPILOT: dict[int, Kept] = {
    Cmd.NAV_TAKEOFF: Kept((UINT16, dropped, dropped, dropped), True, centimetres, zero_position_ok=True),
    Cmd.NAV_LAND: Kept((UINT16, dropped, dropped, sign_only), True, centimetres),
    Cmd.NAV_RETURN_TO_LAUNCH: _AP_NONE,
    Cmd.DO_CHANGE_SPEED: Kept((whole(255), exact, exact, dropped), located=False),
}
ARDUPLANE_WAYPOINT = Kept((dropped, whole(255), whole(255), dropped), True, centimetres)
ARDUPILOT_WAYPOINT = Kept((UINT16, dropped, dropped, dropped), True, centimetres)
PX4: dict[int, Kept] = {
    Cmd.NAV_WAYPOINT: Kept((exact, exact, dropped, heading), located=True),
    Cmd.NAV_TAKEOFF: Kept((dropped, dropped, dropped, heading), located=True),
    Cmd.NAV_LAND: Kept((dropped, exact, dropped, heading), located=True),
}

_AP_FRAME: dict[int, int] = {
    Frame.GLOBAL_RELATIVE_ALT_INT: Frame.GLOBAL_RELATIVE_ALT,
    Frame.GLOBAL_INT: Frame.GLOBAL,
    Frame.MISSION: Frame.GLOBAL,  # a location in frame 2 is stored as absolute altitude
    Frame.GLOBAL_TERRAIN_ALT_INT: Frame.GLOBAL_TERRAIN_ALT,
}
_PX4_FRAME: dict[int, int] = {Frame.GLOBAL_RELATIVE_ALT: Frame.GLOBAL_RELATIVE_ALT_INT, Frame.GLOBAL: Frame.GLOBAL_INT}


def kept(autopilot: int, vehicle_type: int, command: int) -> Kept:
    """How this vehicle stores this command (exactly, when nothing says otherwise)."""
    if autopilot == Autopilot.ARDUPILOTMEGA:
        if command == Cmd.NAV_WAYPOINT:
            return ARDUPLANE_WAYPOINT if is_arduplane(vehicle_type) else ARDUPILOT_WAYPOINT
        return ARDUPILOT.get(command, EXACT)
    if autopilot == Autopilot.PX4:
        return PX4.get(command, EXACT)
    return EXACT


def stored_frame(autopilot: int, frame: int, located: bool) -> int:
    """The frame this vehicle reads back for an item sent in ``frame``."""
    if autopilot == Autopilot.ARDUPILOTMEGA:
        return int(_AP_FRAME.get(frame, frame)) if located else int(Frame.GLOBAL)
    if autopilot == Autopilot.PX4 and located:
        return int(_PX4_FRAME.get(frame, frame))
    return frame

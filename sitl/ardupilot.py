"""ArduPilot's mission manager: what it keeps of each item, what it returns, how it transfers.

Written from ArduPilot/ardupilot as stored (AP_Mission.cpp at 000acc46, checked against a later
copy that sets ``packet.frame = 0`` explicitly; MissionItemProtocol.cpp at 018d33dc;
MissionItemProtocol_Waypoints.cpp at 08b63b03), file and function:

libraries/AP_Mission/AP_Mission.cpp
- ``AP_Mission::sanity_check_params``: NaN only in param4 of NAV_WAYPOINT/LAND/TAKEOFF, no inf.
- ``AP_Mission::mavlink_int_to_mission_cmd``: per command, what is kept. Copter's NAV_WAYPOINT
  keeps only param1, the hold time, as a uint16 of whole seconds (the ``#else`` of
  ``APM_BUILD_TYPE(APM_BUILD_ArduPlane)``): its acceptance radius is WPNAV_RADIUS, not param2.
  Plane's keeps acceptance radius and pass-by, whole metres capped at 255, in the two bytes of
  p1, and drops the hold time. NAV_TAKEOFF and NAV_LAND keep param1 as uint16, NAV_LAND the
  sign of param4; DO_CHANGE_SPEED the speed type as uint8, speed and throttle as float; RTL
  nothing. Location commands (``stored_in_location``): latitude/longitude checks, |alt| < 83 km,
  the altitude as ``packet.z * 100.0f`` truncated to whole centimetres, and the frame reduced to
  absolute (0, 2, 5), relative (3, 6) or terrain (10, 11); other frames UNSUPPORTED_FRAME. The
  frame of other commands is not looked at.
- ``AP_Mission::mission_cmd_to_mavlink_int``: what is not kept reads back 0. Location commands
  come back in frame 0, 3 or 10; every other command in frame 0 (MAV_FRAME_GLOBAL) with x/y/z 0,
  whatever frame was sent (the packet is zeroed; newer code sets ``packet.frame = 0``).
- ``AP_Mission::read_cmd_from_storage``: index 0 is always home, from the AHRS.
- ``convert_MISSION_ITEM_to_MISSION_ITEM_INT`` / ``convert_MISSION_ITEM_INT_to_MISSION_ITEM``:
  float MISSION_ITEM degrees times 1e7 in float (and back), checking the latitude.

libraries/GCS_MAVLink/MissionItemProtocol.cpp
- ``handle_mission_count``: DENIED to a second uploader, a clean restart for the same one; the
  mission is truncated to the new count at once (uploads are not atomic).
- ``handle_mission_item``: INVALID_SEQUENCE for a wrong seq and the upload goes on; DENIED from
  another sender; a refused item ACKs its error and ends the upload.
- ``handle_mission_request_list`` / ``handle_mission_request_int`` / ``handle_mission_request``:
  DENIED while receiving; one warning the first time MISSION_REQUEST is used.
- ``update``: asks again 1 s after the last request, cancels 8 s after the last item.
- ``handle_mission_clear_all``: ERROR while receiving or while the mission runs.
libraries/GCS_MAVLink/MissionItemProtocol_Waypoints.cpp: ``get_item`` (MISSION_COUNT, then
ERROR, for a seq beyond the mission), ``append_item`` / ``replace_item`` (DO_JUMP checks),
``complete`` ("Flight plan received"), ``timeout`` ("Mission upload timeout").
libraries/GCS_MAVLink/GCS_Common.cpp ``GCS_MAVLINK::handle_mission_item``: an item when no
upload runs gets ERROR; a float MISSION_ITEM one warning.

Fences: ``libraries/GCS_MAVLink/MissionItemProtocol_Fence.cpp`` and
``libraries/AC_Fence/AC_PolyFence_loader.cpp`` (see ``sitl.protocol``): items are converted as
they arrive, checked and stored only on the last one, read back with frame 0 and only the
command, param1 and x/y. Rally points are kept as sent.

Not modelled: mission storage capacity (NO_SPACE), the packing of commands this planner never sends
(they keep their params as float, frame 0), guided-mode items (current 2 and 3), partial
writes, and the ``current`` flag of read-back items (always 0 here). NAV_TAKEOFF keeps the
lat/lon it was sent, as the source does (docs/autopilots.md: 0,0 was seen to come back on Copter 4.7,
likely because 0,0 was sent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sitl.protocol import (
    AP_FENCE_BYTES,
    FENCE,
    MISSION,
    PLAN_TYPES,
    Missions,
    ardupilot_fence_item,
    ardupilot_fence_problem,
    mission_type,
)
from sitl.wire import Item, decode, encode, f32, mav, to_int32, to_unsigned

FLT_EPSILON = 1.1920929e-07
LOCATION_ALT_MAX_M = 83000.0
# AC_Fence.cpp var_info defaults (Copter) for the parameter table: disabled; max altitude, circle
# around home and polygons configured; RTL or land on a breach
FENCE_PARAMETERS = {
    "FENCE_ENABLE": 0.0,
    "FENCE_TYPE": 7.0,
    "FENCE_ACTION": 1.0,
    "FENCE_ALT_MAX": 100.0,
    "FENCE_RADIUS": 300.0,
    "FENCE_MARGIN": 2.0,
    "FENCE_ALT_MIN": -10.0,  # the floor (FENCE_TYPE bit 8), only once the vehicle is above it
}
UPLOAD_TIMEOUT_S = 8.0  # MissionItemProtocol::upload_timeout_ms
REREQUEST_S = 1.0  # wp_recv_timeout_ms without stream slowdown


def _ids(*names: str) -> frozenset[int]:
    return frozenset(int(getattr(mav, f"MAV_CMD_{n}")) for n in names if hasattr(mav, f"MAV_CMD_{n}"))


# the cases of mavlink_int_to_mission_cmd's switch; anything else is UNSUPPORTED
KNOWN_COMMANDS = _ids(
    "NAV_WAYPOINT",
    "NAV_LOITER_UNLIM",
    "NAV_LOITER_TURNS",
    "NAV_LOITER_TIME",
    "NAV_RETURN_TO_LAUNCH",
    "NAV_LAND",
    "NAV_TAKEOFF",
    "NAV_CONTINUE_AND_CHANGE_ALT",
    "NAV_LOITER_TO_ALT",
    "NAV_SPLINE_WAYPOINT",
    "NAV_GUIDED_ENABLE",
    "NAV_DELAY",
    "CONDITION_DELAY",
    "CONDITION_DISTANCE",
    "CONDITION_YAW",
    "DO_SET_MODE",
    "DO_JUMP",
    "DO_CHANGE_SPEED",
    "DO_SET_HOME",
    "DO_SET_RELAY",
    "DO_REPEAT_RELAY",
    "DO_SET_SERVO",
    "DO_REPEAT_SERVO",
    "DO_LAND_START",
    "DO_GO_AROUND",
    "DO_SET_ROI",
    "DO_DIGICAM_CONFIGURE",
    "DO_DIGICAM_CONTROL",
    "DO_MOUNT_CONTROL",
    "DO_SET_CAM_TRIGG_DIST",
    "DO_FENCE_ENABLE",
    "DO_PARACHUTE",
    "DO_INVERTED_FLIGHT",
    "DO_GRIPPER",
    "DO_GUIDED_LIMITS",
    "DO_AUTOTUNE_ENABLE",
    "NAV_ALTITUDE_WAIT",
    "NAV_VTOL_TAKEOFF",
    "NAV_VTOL_LAND",
    "DO_VTOL_TRANSITION",
    "DO_SET_REVERSE",
    "DO_ENGINE_CONTROL",
    "NAV_PAYLOAD_PLACE",
    "NAV_SET_YAW_SPEED",
    "DO_WINCH",
    "DO_SET_RESUME_REPEAT_DIST",
)
# AP_Mission::stored_in_location: these keep lat/lon/alt and a frame
LOCATION_COMMANDS = _ids(
    "NAV_WAYPOINT",
    "NAV_LOITER_UNLIM",
    "NAV_LOITER_TURNS",
    "NAV_LOITER_TIME",
    "NAV_LAND",
    "NAV_TAKEOFF",
    "NAV_CONTINUE_AND_CHANGE_ALT",
    "NAV_LOITER_TO_ALT",
    "NAV_SPLINE_WAYPOINT",
    "NAV_GUIDED_ENABLE",
    "DO_SET_HOME",
    "DO_LAND_START",
    "DO_GO_AROUND",
    "DO_SET_ROI",
    "NAV_VTOL_TAKEOFF",
    "NAV_VTOL_LAND",
    "NAV_PAYLOAD_PLACE",
)
RAW_XY_COMMANDS = _ids("DO_DIGICAM_CONTROL", "DO_DIGICAM_CONFIGURE")  # x/y are not degrees
ABSOLUTE_FRAMES = {mav.MAV_FRAME_MISSION, mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT}
RELATIVE_FRAMES = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
TERRAIN_FRAMES = {mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
NAN_PARAM4 = _ids("NAV_WAYPOINT", "NAV_LAND", "NAV_TAKEOFF", "NAV_VTOL_TAKEOFF")


def sanity_check_params(item: Item) -> int | None:
    """AP_Mission::sanity_check_params: the MAV_MISSION_INVALID_PARAMn of a NaN or inf, else None."""
    nan_ok = [False, False, False, item.command in NAN_PARAM4]
    if item.command == mav.MAV_CMD_NAV_VTOL_LAND:
        nan_ok[2] = nan_ok[3] = True
    for i, value in enumerate(item.params):
        if math.isinf(value) or (math.isnan(value) and not nan_ok[i]):
            return int(mav.MAV_MISSION_INVALID_PARAM1) + i
    return None


def _kept_params(item: Item, vehicle: str) -> tuple[float, float, float, float]:
    """The params mavlink_int_to_mission_cmd stores and mission_cmd_to_mavlink_int returns."""
    p1, p2, p3, p4 = item.params
    cmd = item.command
    if cmd == mav.MAV_CMD_NAV_WAYPOINT:
        if vehicle == "plane":  # cmd.p1 = (passby << 8) | acp, each MIN(0xFF, (uint16_t)param)
            return 0.0, float(min(0xFF, to_unsigned(p2, 16))), float(min(0xFF, to_unsigned(p3, 16))), 0.0
        return float(to_unsigned(p1, 16)), 0.0, 0.0, 0.0  # cmd.p1 = packet.param1: whole seconds
    if cmd == mav.MAV_CMD_NAV_TAKEOFF:
        return float(to_unsigned(p1, 16)), 0.0, 0.0, 0.0  # minimum pitch (Plane)
    if cmd == mav.MAV_CMD_NAV_LAND:
        ccw = not math.isnan(p4) and p4 <= -FLT_EPSILON  # is_negative(param4) -> loiter_ccw
        return float(to_unsigned(p1, 16)), 0.0, 0.0, -1.0 if ccw else 1.0
    if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return 0.0, 0.0, 0.0, 0.0
    if cmd == mav.MAV_CMD_DO_CHANGE_SPEED:  # uint8_t speed_type; float target_ms, throttle_pct
        return float(to_unsigned(p1, 8)), f32(p2), f32(p3), 0.0
    if cmd == mav.MAV_CMD_DO_JUMP:  # uint16_t target; int16_t num_times
        times = to_unsigned(p2, 16)
        return float(to_unsigned(p1, 16)), float(times - 0x10000 if times >= 0x8000 else times), 0.0, 0.0
    return f32(p1), f32(p2), f32(p3), f32(p4)  # not modelled: kept as sent


def store(item: Item, vehicle: str = "copter") -> Item | int:
    """The item as ArduPilot returns it once stored, or the MAV_MISSION_RESULT that refuses it."""
    problem = sanity_check_params(item)
    if problem is not None:
        return problem
    if item.command in (0, 1):  # reserved for 16-bit command ids in storage
        return int(mav.MAV_MISSION_INVALID)
    if item.command not in KNOWN_COMMANDS:
        return int(mav.MAV_MISSION_UNSUPPORTED)
    params = _kept_params(item, vehicle)
    frame, x, y, z = int(mav.MAV_FRAME_GLOBAL), 0, 0, 0.0
    if item.command in LOCATION_COMMANDS:
        if abs(item.x) > 900_000_000:
            return int(mav.MAV_MISSION_INVALID_PARAM5_X)
        if abs(item.y) > 1_800_000_000:
            return int(mav.MAV_MISSION_INVALID_PARAM6_Y)
        if math.isnan(item.z) or abs(f32(item.z)) >= LOCATION_ALT_MAX_M:
            return int(mav.MAV_MISSION_INVALID_PARAM7)
        if item.frame in RELATIVE_FRAMES:
            frame = int(mav.MAV_FRAME_GLOBAL_RELATIVE_ALT)
        elif item.frame in TERRAIN_FRAMES:
            frame = int(mav.MAV_FRAME_GLOBAL_TERRAIN_ALT)
        elif item.frame not in ABSOLUTE_FRAMES:
            return int(mav.MAV_MISSION_UNSUPPORTED_FRAME)
        alt_cm = to_int32(float(np.float32(item.z) * np.float32(100.0)))  # cmd alt in cm
        x, y, z = item.x, item.y, centimetres_to_z(alt_cm)
    return Item(item.seq, frame, item.command, 0, 1, *params, x, y, z, item.mission_type)


def centimetres_to_z(alt_cm: int) -> float:
    """``packet.z = cmd.content.location.alt * 0.01f`` (``AP_Mission::mission_cmd_to_mavlink_int``):
    a float multiply by 0.01f, not a division by 100, so 1502 cm reads back as 15.0199995 m. Seen on
    real ArduCopter; a division gave 15.0200005."""
    return float(np.float32(alt_cm) * np.float32(0.01))


def home_item(home: tuple[float, float, float]) -> Item:
    """What reading index 0 returns: home from the AHRS, absolute altitude in whole cm."""
    lat, lon, alt = home
    z = centimetres_to_z(round(alt * 100))
    return Item(
        0,
        int(mav.MAV_FRAME_GLOBAL),
        int(mav.MAV_CMD_NAV_WAYPOINT),
        0,
        1,
        0.0,
        0.0,
        0.0,
        0.0,
        round(lat * 1e7),
        round(lon * 1e7),
        z,
    )


def _degrees_problem(command: int, x: float, y: float) -> int | None:
    """check_lat / check_lng on a float MISSION_ITEM's degrees (NaN fails too)."""
    if command in RAW_XY_COMMANDS:
        return None
    if not abs(x) <= 90:
        return int(mav.MAV_MISSION_INVALID_PARAM5_X)
    if not abs(y) <= 180:
        return int(mav.MAV_MISSION_INVALID_PARAM6_Y)
    return None


def _float_degrees_to_e7(degrees: float) -> int:
    return to_int32(float(np.float32(degrees) * np.float32(1.0e7)))  # mav_cmd.x = packet.x * 1.0e7f


@dataclass
class _Upload:
    owner: tuple[int, int]
    count: int
    expected: int = 0  # request_i
    last_rx: float = 0.0
    last_request: float = 0.0
    staging: list[Item] = field(default_factory=list)  # fence and rally are replaced on completion


class ArduPilotMissions(Missions):
    dialect = "ardupilot"

    def __init__(
        self, radio: Any, system: tuple[int, int], home: tuple[float, float, float], vehicle: str = "copter"
    ) -> None:
        super().__init__(radio, system, home)
        self.vehicle = vehicle
        self.uploads: dict[int, _Upload] = {}  # one MissionItemProtocol per plan type
        self._warned_request = self._warned_item = False

    def decode_item(self, msg: Any) -> Item:
        """convert_MISSION_ITEM_to_MISSION_ITEM_INT for a float MISSION_ITEM (x/y raw for DIGICAM)."""
        return decode(msg, to_int32 if msg.command in RAW_XY_COMMANDS else _float_degrees_to_e7)

    def on_count(self, msg: Any, src: tuple[int, int], now: float) -> None:
        t = mission_type(msg)
        if t not in PLAN_TYPES:
            self.ack(src, mav.MAV_MISSION_UNSUPPORTED, t)
            return
        up = self.uploads.get(t)
        if up is not None and src != up.owner:
            self.ack(src, mav.MAV_MISSION_DENIED, t)
            return
        count = int(msg.count)
        if t == FENCE and count > AP_FENCE_BYTES[self.vehicle] // 8:  # max_items(): storage bytes / 8
            self.ack(src, mav.MAV_MISSION_NO_SPACE, t)
            self.radio.status(f"Only {AP_FENCE_BYTES[self.vehicle] // 8} items are supported", mav.MAV_SEVERITY_WARNING)
            return
        if t == MISSION:
            del self.mission[count:]  # truncate(): at once, before any item came
        if count == 0:
            self.uploads.pop(t, None)
            self._complete(src, t, [])
            return
        self.uploads[t] = _Upload(owner=src, count=count, last_rx=now)
        self._request(t, now)

    def on_item(self, msg: Any, src: tuple[int, int], now: float) -> None:
        t = mission_type(msg)
        integer = msg.get_type() == "MISSION_ITEM_INT"
        problem = None if integer else _degrees_problem(msg.command, msg.x, msg.y)
        if problem is not None:
            self.ack(src, problem, t)
            return
        item = self.decode_item(msg)
        self.received_items.append(item)
        if t not in PLAN_TYPES:
            self.ack(src, mav.MAV_MISSION_UNSUPPORTED, t)
            return
        if not integer and not self._warned_item:
            self._warned_item = True
            self.radio.status("got MISSION_ITEM; GCS should send MISSION_ITEM_INT", mav.MAV_SEVERITY_WARNING)
        up = self.uploads.get(t)
        if up is None:
            self.ack(src, mav.MAV_MISSION_ERROR, t)
            return
        if item.seq != up.expected:
            self.ack(src, mav.MAV_MISSION_INVALID_SEQUENCE, t)
            return
        if src != up.owner:
            self.ack(src, mav.MAV_MISSION_DENIED, t)
            return
        fault = self.mission_fault(item)
        if fault == "silent":
            return
        result = self._write(t, up, item) if fault is None else int(self.radio.faults.reject_result)
        if result != mav.MAV_MISSION_ACCEPTED:
            self.uploads.pop(t, None)
            self.ack(src, result, t)
            return
        up.last_rx = now
        up.expected += 1
        if up.expected >= up.count:
            self.uploads.pop(t, None)
            self._complete(src, t, up.staging)
        else:
            self._request(t, now)

    def _write(self, t: int, up: _Upload, item: Item) -> int:
        """replace_item / append_item: store it, or say why not."""
        if t == FENCE:  # converted now, validated and written on the last item
            fence_item = ardupilot_fence_item(item)
            if isinstance(fence_item, int):
                return fence_item
            up.staging.append(fence_item)
            return int(mav.MAV_MISSION_ACCEPTED)
        if t != MISSION:
            up.staging.append(item)
            return int(mav.MAV_MISSION_ACCEPTED)
        stored = store(item, self.vehicle)
        if isinstance(stored, int):
            return stored
        if stored.command == mav.MAV_CMD_DO_JUMP:
            target = int(stored.param1)
            if target == 0 or (target >= len(self.mission) and target > up.count - 1):
                return int(mav.MAV_MISSION_ERROR)
        stored = self.corrupted(stored)
        if item.seq < len(self.mission):
            self.mission[item.seq] = stored
        elif item.seq == len(self.mission):
            self.mission.append(stored)
        else:
            return int(mav.MAV_MISSION_ERROR)
        return int(mav.MAV_MISSION_ACCEPTED)

    def _complete(self, src: tuple[int, int], t: int, staged: list[Item]) -> None:
        if t == MISSION:
            self.radio.status("Flight plan received")
        elif t == FENCE and (problem := ardupilot_fence_problem(staged, self.vehicle)) is not None:
            self.radio.status(problem, mav.MAV_SEVERITY_WARNING)  # write_fence: the old fence stays
            if problem != "Fence exceeds storage size":
                self.radio.status("Fence validation failed", mav.MAV_SEVERITY_WARNING)
            self.ack(src, mav.MAV_MISSION_ERROR, t)
            return
        else:
            self.plans[t] = list(staged)
        self.ack(src, mav.MAV_MISSION_ACCEPTED, t)

    def _request(self, t: int, now: float) -> None:
        up = self.uploads[t]
        up.last_request = now
        self.send_request(up.owner, up.expected, t, integer=False)  # queued_request_send: MISSION_REQUEST

    def on_request_list(self, msg: Any, src: tuple[int, int], now: float) -> None:
        t = mission_type(msg)
        if t not in PLAN_TYPES:
            self.ack(src, mav.MAV_MISSION_UNSUPPORTED, t)
        elif t in self.uploads:
            self.ack(src, mav.MAV_MISSION_DENIED, t)
        else:
            self.send_count(src, len(self.plans[t]), t)

    def on_request(self, msg: Any, src: tuple[int, int], now: float) -> None:
        t = mission_type(msg)
        if t not in PLAN_TYPES:
            return
        if t in self.uploads:
            self.ack(src, mav.MAV_MISSION_DENIED, t)
            return
        seq, plan = int(msg.seq), self.plans[t]
        if not (seq == 0 and t == MISSION) and seq >= len(plan):
            self.send_count(src, len(plan), t)  # "educate the GCS on the actual size"
            self.ack(src, mav.MAV_MISSION_ERROR, t)
            return
        item = home_item(self.home) if (seq == 0 and t == MISSION) else plan[seq]
        if msg.get_type() == "MISSION_REQUEST_INT":
            self.radio.send(encode(self.radio.mav, src, item))
            return
        if item.command in RAW_XY_COMMANDS:
            x, y = float(item.x), float(item.y)
        else:  # item.x = item_int.x * 1.0e-7f
            x = float(np.float32(item.x) * np.float32(1.0e-7))
            y = float(np.float32(item.y) * np.float32(1.0e-7))
        problem = _degrees_problem(item.command, x, y)
        if problem is not None:
            self.ack(src, problem, t)
            return
        if not self._warned_request:
            self._warned_request = True
            self.radio.status("got MISSION_REQUEST; use MISSION_REQUEST_INT!", mav.MAV_SEVERITY_WARNING)
        self.radio.send(encode(self.radio.mav, src, item, x, y))

    def on_clear(self, msg: Any, src: tuple[int, int], now: float) -> None:
        t = mission_type(msg)
        if t not in PLAN_TYPES:  # no protocol for MAV_MISSION_TYPE_ALL (255) or others
            self.ack(src, mav.MAV_MISSION_UNSUPPORTED, t)
        elif t in self.uploads or (t == MISSION and self.mission_running()):
            self.ack(src, mav.MAV_MISSION_ERROR, t)
        else:
            self.plans[t] = []
            self.ack(src, mav.MAV_MISSION_ACCEPTED, t)

    def on_ack(self, msg: Any, src: tuple[int, int], now: float) -> None:
        """ArduPilot takes no action on a ground station's MISSION_ACK (a cancel waits for the timeout)."""

    def tick(self, now: float) -> None:
        if self.silenced:
            return
        for t, up in list(self.uploads.items()):
            if now - up.last_rx > UPLOAD_TIMEOUT_S:
                del self.uploads[t]
                what = {MISSION: "Mission", FENCE: "Fence"}.get(t, "Rally")
                self.radio.status(f"{what} upload timeout", mav.MAV_SEVERITY_WARNING)
                self.ack(up.owner, mav.MAV_MISSION_OPERATION_CANCELLED, t)
            elif now - up.last_request > REREQUEST_S:
                self._request(t, now)

"""PX4's mission manager (MavlinkMissionManager): what it keeps of each item and how it transfers.

Written from PX4/PX4-Autopilot as stored, src/modules/mavlink/mavlink_mission.cpp (at 002f10c5)
and mavlink_mission.h (at dd0e187e), ``MavlinkMissionManager``:

- ``parse_mavlink_mission_item``: frames 0 and 3, and 5 and 6 only in int mode (the last item
  was MISSION_ITEM_INT), take NAV_WAYPOINT (hold time param1, acceptance radius param2, yaw
  param4 as ``wrap_2pi(radians())``; param3 is dropped), NAV_TAKEOFF (yaw only), NAV_LAND
  (precision param2, yaw) and a few other position commands; anything else is UNSUPPORTED,
  RTL and DO_CHANGE_SPEED included. Frame 2 (MAV_FRAME_MISSION) takes DO_CHANGE_SPEED, RTL,
  DO_JUMP... with all seven params kept as float; other frames are UNSUPPORTED_FRAME.
- ``format_mavlink_mission_item``: a frame-2 item comes back as stored; a position item with
  params 1-4 as kept (0 for the dropped ones), lat/lon ``round(lat * 1e7)``, and its frame
  rebuilt from ``altitude_is_relative`` and the read-back's mode: 6 (relative) or 5 in int
  mode, 3 or 0 in float mode. Frames 6 and 2 sent with MISSION_ITEM_INT come back exactly.
- ``handle_mission_count``: IDLE starts an upload into the inactive storage (atomic: the old
  mission stays until the last item); a COUNT again before item 0 is "again" (re-request, the
  count is not updated); later, "WPM: REJ. CMD: Busy" and ERROR; during a download "WPM: IGN
  MISSION_COUNT: Busy" and ERROR; count 0 clears; too many items NO_SPACE (type 7: NO_SPACE).
- ``handle_mission_item_both``: a wrong seq is ignored; the last item switches the mission (only
  if its CRC32 changed) and ACKs with the CRC as opaque_id; the last item again when idle is
  ACKed again; other items when idle get "IGN MISSION_ITEM: No transfer" and ERROR.
- ``handle_mission_request_list``: SENDLIST from IDLE, or a restart by the same partner; ignored
  ("Mission download request ignored, already active") during an upload.
- ``handle_mission_request_both``: only the next seq or the last one again is answered; any
  other request ends the download with MISSION_ACK ERROR and "WPM: REJ. CMD: Req. WP was
  unexpected"; requests when idle are ignored without a word.
- ``handle_mission_ack``, ``handle_mission_clear_all`` ("WPM: IGN CLEAR CMD: Busy", no ACK),
  ``send`` (re-request 250 ms after the last message sent, "Operation timeout" 5 s after the last
  one received, MAVLINK_MISSION_*_TIMEOUT_DEFAULT), ``crc32_for_mission_item`` (the opaque_id;
  here a CRC32 over the same fields, not bit-identical to PX4's ``crc32part``). The header
  starts ``_int_mode`` false: the first request after boot is a float MISSION_REQUEST.

Fences (``handle_mission_item_both``, ``send_mission_item``; see ``sitl.protocol``): each item
is kept as a ``mission_fence_point_s`` and read back in an absolute frame with only param1.

Busy after an upload: ``send_mission_item`` reads each item with a blocking ``readSync`` from
dataman in the MAVLink receiver, so while storage is busy nothing the ground station sends is
handled; it queues and is handled in order afterwards. Real PX4 SIH was seen busy about 100 ms
after storing a new mission (docs/autopilots.md, "The read-back stall"): requests repeated in that time queue behind
the first, and once it is answered they are "unexpected", so the download ends in ERROR. Why
storage is busy (most likely navigator reading the new mission) is not in this file; the 100 ms
is the observed figure, ``storage_busy_s``.
"""

from __future__ import annotations

import math
import struct
import zlib
from typing import Any

import numpy as np

from sitl.protocol import (
    FENCE,
    MISSION,
    PLAN_TYPES,
    PX4_FENCE_MAX,
    Missions,
    mission_type,
    px4_fence_point,
    px4_fence_read_back,
)
from sitl.wire import Item, decode, encode, f32, mav

IDLE, SENDLIST, GETLIST = "idle", "sendlist", "getlist"
# navigator/geofence_params.yaml defaults for the parameter table: hold on a breach, no ceiling or radius
FENCE_PARAMETERS = {"GF_ACTION": 2.0, "GF_MAX_VER_DIST": 0.0, "GF_MAX_HOR_DIST": 0.0}
RETRY_S = 0.25  # MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
PROTOCOL_TIMEOUT_S = 5.0  # MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
# MAX_COUNT: DM_KEY_FENCE_POINTS_MAX 64 and DM_KEY_SAFE_POINTS_MAX 32 (src/modules/dataman/dataman.h);
# the mission's 1000 is a stand-in for CONFIG_NUM_MISSION_ITMES_SUPPORTED
MAX_COUNT = {0: 1000, 1: PX4_FENCE_MAX, 2: 32}


def _ids(*names: str) -> frozenset[int]:
    return frozenset(int(getattr(mav, f"MAV_CMD_{n}")) for n in names if hasattr(mav, f"MAV_CMD_{n}"))


POSITION_COMMANDS = _ids(
    "NAV_WAYPOINT",
    "NAV_LOITER_UNLIM",
    "NAV_LOITER_TIME",
    "NAV_LAND",
    "NAV_TAKEOFF",
    "NAV_LOITER_TO_ALT",
    "NAV_ROI",
    "DO_SET_ROI",
    "DO_SET_ROI_LOCATION",
    "NAV_VTOL_TAKEOFF",
    "NAV_VTOL_LAND",
    "CONDITION_GATE",
    "NAV_FENCE_RETURN_POINT",
    "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
    "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
    "NAV_FENCE_CIRCLE_INCLUSION",
    "NAV_FENCE_CIRCLE_EXCLUSION",
    "NAV_RALLY_POINT",
)
MISSION_FRAME_COMMANDS = _ids(
    "DO_JUMP",
    "NAV_ROI",
    "DO_SET_ROI",
    "DO_WINCH",
    "DO_GRIPPER",
    "DO_CHANGE_SPEED",
    "DO_SET_HOME",
    "DO_LAND_START",
    "DO_TRIGGER_CONTROL",
    "DO_DIGICAM_CONTROL",
    "DO_MOUNT_CONFIGURE",
    "DO_MOUNT_CONTROL",
    "DO_GIMBAL_MANAGER_PITCHYAW",
    "SET_CAMERA_FOCUS",
    "DO_GIMBAL_MANAGER_CONFIGURE",
    "IMAGE_START_CAPTURE",
    "IMAGE_STOP_CAPTURE",
    "VIDEO_START_CAPTURE",
    "VIDEO_STOP_CAPTURE",
    "DO_CONTROL_VIDEO",
    "DO_SET_CAM_TRIGG_DIST",
    "OBLIQUE_SURVEY",
    "DO_SET_CAM_TRIGG_INTERVAL",
    "SET_CAMERA_MODE",
    "SET_CAMERA_SOURCE",
    "DO_VTOL_TRANSITION",
    "NAV_DELAY",
    "NAV_RETURN_TO_LAUNCH",
    "DO_SET_ROI_WPNEXT_OFFSET",
    "DO_SET_ROI_NONE",
    "CONDITION_DELAY",
    "CONDITION_DISTANCE",
    "DO_SET_ACTUATOR",
)
PLAN_COMMANDS = _ids(  # refused in a mission upload (check_failed)
    "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
    "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
    "NAV_FENCE_CIRCLE_INCLUSION",
    "NAV_FENCE_CIRCLE_EXCLUSION",
    "NAV_RALLY_POINT",
)
RELATIVE = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
INT_FRAMES = {mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_F = np.float32


def yaw_round_trip(degrees: float) -> float:
    """param4 through ``yaw = wrap_2pi(radians(p4))`` and back ``degrees(yaw)``, in float."""
    if not math.isfinite(degrees):
        return math.nan
    x = _F(degrees) * (_F(math.pi) / _F(180))
    two_pi = _F(2 * math.pi)
    if not (_F(0) <= x < two_pi):  # matrix::wrap
        x = x - two_pi * np.floor(x * (_F(1) / two_pi))
    return float(x * (_F(180) / _F(math.pi)))


def _roi_mode(p1: float) -> int:
    return int(p1) if math.isfinite(p1) else -1


def parse(item: Item, int_mode: bool) -> Item | int:
    """The item as PX4 stores it (format_mavlink_mission_item's view of it), or the refusal."""
    p1, p2, p3, p4 = (f32(p) for p in item.params)
    frame, cmd = item.frame, item.command
    global_frames = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT} | (INT_FRAMES if int_mode else set())
    if frame in global_frames:
        if cmd not in POSITION_COMMANDS:
            return int(mav.MAV_MISSION_UNSUPPORTED)
        if cmd in (mav.MAV_CMD_NAV_ROI, mav.MAV_CMD_DO_SET_ROI) and _roi_mode(p1) not in (mav.MAV_ROI_LOCATION, 0):
            return int(mav.MAV_MISSION_INVALID_PARAM1)
        if cmd == mav.MAV_CMD_NAV_WAYPOINT:  # time_inside, acceptance_radius, yaw
            p1, p2, p3, p4 = p1, p2, 0.0, yaw_round_trip(p4)
        elif cmd == mav.MAV_CMD_NAV_TAKEOFF:  # yaw only
            p1, p2, p3, p4 = 0.0, 0.0, 0.0, yaw_round_trip(p4)
        elif cmd == mav.MAV_CMD_NAV_LAND:  # land_precision, yaw; "TODO: abort alt param1"
            p1, p2, p3, p4 = 0.0, p2, 0.0, yaw_round_trip(p4)
        # the frame is stored as sent; read-back rebuilds it from relative/absolute
        return Item(
            item.seq, frame, cmd, 0, item.autocontinue, p1, p2, p3, p4, item.x, item.y, f32(item.z), item.mission_type
        )
    if frame == mav.MAV_FRAME_MISSION:
        if cmd not in MISSION_FRAME_COMMANDS:
            return int(mav.MAV_MISSION_UNSUPPORTED)
        if cmd in (mav.MAV_CMD_NAV_ROI, mav.MAV_CMD_DO_SET_ROI) and _roi_mode(p1) not in (0, 1, 2):
            return int(mav.MAV_MISSION_INVALID_PARAM1)
        x, y = round(f32(item.x)), round(f32(item.y))  # params[4..5] are floats
        return Item(item.seq, frame, cmd, 0, item.autocontinue, p1, p2, p3, p4, x, y, f32(item.z), item.mission_type)
    return int(mav.MAV_MISSION_UNSUPPORTED_FRAME)


def read_back_frame(item: Item, int_mode: bool) -> int:
    if item.frame == mav.MAV_FRAME_MISSION:
        return int(item.frame)
    if item.frame in RELATIVE:
        return int(mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if int_mode else mav.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    return int(mav.MAV_FRAME_GLOBAL_INT if int_mode else mav.MAV_FRAME_GLOBAL)


def item_crc(item: Item, previous: int) -> int:
    raw = struct.pack(
        "<BHB7f",
        item.frame & 0xFF,
        item.command & 0xFFFF,
        item.autocontinue & 0xFF,
        *item.params,
        float(item.x),
        float(item.y),
        item.z,
    )
    return zlib.crc32(raw, previous)


class Px4Missions(Missions):
    dialect = "px4"

    def __init__(
        self, radio: Any, system: tuple[int, int], home: tuple[float, float, float], storage_busy_s: float = 0.1
    ) -> None:
        super().__init__(radio, system, home)
        self.storage_busy_s = storage_busy_s
        self.state = IDLE
        self.int_mode = False  # _int_mode{false}
        self.plan_type = MISSION  # _mission_type of the current transfer
        self.crc = dict.fromkeys(PLAN_TYPES, 0)
        self.current_seq = 0
        self.partner: tuple[int, int] = (0, 0)
        self.transfer_seq = self.transfer_count = 0
        self.transfer_crc = 0
        self.transfer_current = -1
        self.staging: list[Item] = []
        self.last_recv = self.last_sent = 0.0
        self.busy_until = 0.0  # storage (dataman) busy until then

    @property
    def opaque_id(self) -> int:
        return self.crc[MISSION]

    def addressed_to_us(self, msg: Any) -> bool:  # CHECK_SYSID_COMPID_MISSION
        component = getattr(msg, "target_component", 0)
        return bool(getattr(msg, "target_system", 0) == self.system[0] and component in (self.system[1], 190, 0))

    def stall_until(self, msg: Any, now: float) -> float:
        if now >= self.busy_until:
            return 0.0
        kind = msg.get_type()
        reads = self.state == SENDLIST and kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT")
        writes = self.state == GETLIST and kind in ("MISSION_ITEM", "MISSION_ITEM_INT")
        return self.busy_until if reads or writes else 0.0

    def _count_of(self, t: int) -> int:
        return len(self.plans[t]) if t in PLAN_TYPES else 0

    def _idle(self) -> None:
        self.state = IDLE

    def _ack(self, target: tuple[int, int], result: int, opaque_id: int = 0) -> None:
        self.ack(target, result, self.plan_type, opaque_id)

    def _request(self, now: float) -> None:
        if self.transfer_seq < MAX_COUNT.get(self.plan_type, 0):
            self.last_sent = now
            self.send_request(self.partner, self.transfer_seq, self.plan_type, self.int_mode)

    def decode_item(self, msg: Any) -> Item:
        """A float MISSION_ITEM's lat is ``(double)x``; frame-2 params[4..5] are not degrees at all."""
        scale = 1.0 if msg.frame == mav.MAV_FRAME_MISSION else 1e7
        return decode(msg, lambda d: round(d * scale) if math.isfinite(d) else 0)

    def on_count(self, msg: Any, src: tuple[int, int], now: float) -> None:
        count, t = int(msg.count), mission_type(msg)
        if self.state == IDLE:
            self.last_recv = now
            self.partner, self.plan_type, self.transfer_crc = src, t, 0
            if count > MAX_COUNT.get(t, 0):
                self._ack(src, mav.MAV_MISSION_NO_SPACE)
                return
            if count == 0:
                if t in PLAN_TYPES:
                    self.plans[t], self.crc[t] = [], 0
                self._ack(src, mav.MAV_MISSION_ACCEPTED)
                return
            self.state, self.transfer_seq, self.transfer_count = GETLIST, 0, count
            self.transfer_current, self.staging = -1, []
        elif self.state == GETLIST:
            self.last_recv = now
            if src != self.partner:
                self._ack(src, mav.MAV_MISSION_ERROR)
                return
            if self.transfer_seq != 0:  # at seq 0 it is "again": our request was lost
                self.radio.status("WPM: REJ. CMD: Busy", mav.MAV_SEVERITY_CRITICAL)
                self._ack(self.partner, mav.MAV_MISSION_ERROR)
                return
        else:
            self.radio.status("WPM: IGN MISSION_COUNT: Busy", mav.MAV_SEVERITY_CRITICAL)
            self._ack(src, mav.MAV_MISSION_ERROR)
            return
        self._request(now)

    def on_item(self, msg: Any, src: tuple[int, int], now: float) -> None:
        self.int_mode = msg.get_type() == "MISSION_ITEM_INT"
        item = self.decode_item(msg)
        self.received_items.append(item)
        if src != self.partner:
            self.radio.status("REJ. MIS ITEM: partner id mismatch", mav.MAV_SEVERITY_CRITICAL)
            return
        if item.mission_type != self.plan_type:
            self._ack(self.partner, mav.MAV_MISSION_ERROR)
            return
        if self.state == IDLE:
            if self.transfer_seq == item.seq + 1:  # the GCS missed our ACK and sent the last item again
                self._ack(self.partner, mav.MAV_MISSION_ACCEPTED, self.transfer_crc)
            else:
                self.radio.status("IGN MISSION_ITEM: No transfer", mav.MAV_SEVERITY_CRITICAL)
                self._ack(self.partner, mav.MAV_MISSION_ERROR)
            return
        if self.state == SENDLIST:
            self.radio.status("IGN MISSION_ITEM: Busy", mav.MAV_SEVERITY_CRITICAL)
            self._ack(self.partner, mav.MAV_MISSION_ERROR)
            return
        self.last_recv = now
        if item.seq != self.transfer_seq:
            return  # "Item sequence not expected, ignore item"
        fault = self.mission_fault(item)
        if fault == "silent":
            return
        stored = parse(item, self.int_mode) if fault is None else int(self.radio.faults.reject_result)
        if isinstance(stored, int):
            self.radio.status("IGN MISSION_ITEM: Invalid item", mav.MAV_SEVERITY_CRITICAL)
            self._ack(self.partner, stored)
            self._idle()
            return
        if self.plan_type == MISSION and stored.command in PLAN_COMMANDS:
            self._ack(self.partner, mav.MAV_MISSION_ERROR)
            self._idle()
            return
        if self.plan_type == FENCE:  # a mission_fence_point_s; too few vertices fails the check
            stored = px4_fence_point(stored)
            if isinstance(stored, int):
                self._ack(self.partner, stored)
                self._idle()
                return
        self.transfer_crc = item_crc(item, self.transfer_crc)
        self.staging.append(self.corrupted(stored))
        if item.current:
            self.transfer_current = item.seq
        self.transfer_seq = item.seq + 1
        if self.transfer_seq < self.transfer_count:
            self._request(now)
            return
        t = self.plan_type
        if self.transfer_crc != self.crc[t]:  # "Only need to update if the mission actually changed"
            self.plans[t], self.crc[t] = self.staging, self.transfer_crc
            if t == MISSION:
                self.current_seq = self.transfer_current
                self.busy_until = now + self.storage_busy_s
        self._idle()
        if self.radio.faults.error_after_storing and t == MISSION:
            self._ack(self.partner, mav.MAV_MISSION_ERROR)
            return
        self._ack(self.partner, mav.MAV_MISSION_ACCEPTED, self.transfer_crc)

    def on_request_list(self, msg: Any, src: tuple[int, int], now: float) -> None:
        t = mission_type(msg)
        if self.transfer_seq == self._count_of(self.plan_type):
            self._idle()  # all sent: a new list request may start even without the GCS's ACK
        if self.state == IDLE or (self.state == SENDLIST and self.plan_type == t and src == self.partner):
            self.last_recv = now
            self.state, self.plan_type, self.partner = SENDLIST, t, src
            self.transfer_seq, self.transfer_count = 0, self._count_of(t)
            self.last_sent = now
            self.send_count(src, self.transfer_count, t, self.crc.get(t, 0))
        else:
            self.radio.status("Mission download request ignored, already active")

    def on_request(self, msg: Any, src: tuple[int, int], now: float) -> None:
        self.int_mode = msg.get_type() == "MISSION_REQUEST_INT"
        if src != self.partner:
            self.radio.status("WPM: REJ. CMD: partner id mismatch", mav.MAV_SEVERITY_CRITICAL)
            return
        if self.state == IDLE:
            return  # silently ignored ("some OSDs have buggy mission protocol implementations")
        if self.state == GETLIST:
            self.radio.status("WPM: REJ. CMD: Busy", mav.MAV_SEVERITY_CRITICAL)
            return
        if mission_type(msg) != self.plan_type:
            return
        self.last_recv = now
        seq = int(msg.seq)
        if seq == self.transfer_seq and self.transfer_seq < self.transfer_count:
            self.transfer_seq += 1
        elif seq != self.transfer_seq - 1 or seq >= self._count_of(self.plan_type):
            self._idle()
            self._ack(self.partner, mav.MAV_MISSION_ERROR)
            self.radio.status("WPM: REJ. CMD: Req. WP was unexpected", mav.MAV_SEVERITY_CRITICAL)
            return
        self._send_item(seq, now)

    def _send_item(self, seq: int, now: float) -> None:
        stored = self.plans[self.plan_type][seq]
        self.last_sent = now
        if self.plan_type == FENCE:
            item = px4_fence_read_back(stored, seq, seq == self.current_seq, self.int_mode)
        else:
            item = Item(
                seq,
                read_back_frame(stored, self.int_mode),
                stored.command,
                int(seq == self.current_seq),
                stored.autocontinue,
                *stored.params,
                stored.x,
                stored.y,
                stored.z,
                self.plan_type,
            )
        if self.int_mode:
            self.radio.send(encode(self.radio.mav, self.partner, item))
        elif stored.frame == mav.MAV_FRAME_MISSION:
            self.radio.send(encode(self.radio.mav, self.partner, item, f32(stored.x), f32(stored.y)))
        else:  # (float)lat
            self.radio.send(encode(self.radio.mav, self.partner, item, f32(stored.x * 1e-7), f32(stored.y * 1e-7)))

    def on_clear(self, msg: Any, src: tuple[int, int], now: float) -> None:
        t = mission_type(msg)
        if self.state != IDLE:
            self.radio.status("WPM: IGN CLEAR CMD: Busy", mav.MAV_SEVERITY_CRITICAL)
            return
        self.last_recv, self.plan_type = now, t
        for cleared in PLAN_TYPES if t == mav.MAV_MISSION_TYPE_ALL else (t,) if t in PLAN_TYPES else ():
            self.plans[cleared], self.crc[cleared] = [], 0
        self.ack(src, mav.MAV_MISSION_ACCEPTED, t)

    def on_ack(self, msg: Any, src: tuple[int, int], now: float) -> None:
        if src != self.partner:
            self.radio.status("REJ. WP CMD: partner id mismatch", mav.MAV_SEVERITY_CRITICAL)
            return
        if self.state == SENDLIST and self.plan_type == mission_type(msg):
            self.last_recv = now
            self._idle()
        elif self.state == GETLIST:
            if msg.type == mav.MAV_MISSION_UNSUPPORTED:  # the GCS does not do this mode: try the other
                self.int_mode = not self.int_mode
                self._request(now)
            elif msg.type == mav.MAV_MISSION_OPERATION_CANCELLED:
                self._idle()

    def tick(self, now: float) -> None:
        if self.silenced:
            return
        if self.state == GETLIST and self.last_sent > 0 and now - self.last_sent > RETRY_S:
            self._request(now)
        elif self.state != IDLE and self.last_recv > 0 and now - self.last_recv > PROTOCOL_TIMEOUT_S:
            self.radio.status("Operation timeout", mav.MAV_SEVERITY_CRITICAL)
            self._idle()
        elif self.state == IDLE:
            self.last_sent = self.last_recv = 0.0

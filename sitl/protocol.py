"""The mission protocol's common ground, the handler table that routes every message, and how
each autopilot stores a fence.

Each autopilot's mission manager (``sitl.ardupilot``, ``sitl.px4``) subclasses ``Missions``: it
holds the plans (mission, fence, rally), records what arrived, and answers through the radio.
``handler_table`` maps a message type to the component that handles it; the emulator feeds it.

Fences (mission_type 1), from the autopilots' source as stored:

- ArduPilot: ``libraries/GCS_MAVLink/MissionItemProtocol_Fence.cpp``
  (``convert_MISSION_ITEM_INT_to_AC_PolyFenceItem``: global, relative or terrain frames, param1
  finite, a polygon's vertex count 0-255 kept as uint8, a circle's radius as float, other
  commands UNSUPPORTED; ``get_item_as_mission_item``: the read-back is the command, param1 and
  x/y, every other field 0, frame 0 included; ``max_items``: storage bytes / 8, more in
  MISSION_COUNT is NO_SPACE) and ``libraries/AC_Fence/AC_PolyFence_loader.cpp``
  (``validate_fence`` and ``fence_storage_space_required``, run on the last item: on failure
  the old fence stays and the ACK is MAV_MISSION_ERROR). Storage bytes from
  ``libraries/StorageManager/StorageManager.cpp`` (boards of 16 KB or more): Copter 560, Plane 672.
  A fence that leaves no byte for the end-of-storage marker is refused here; real SITL panics.
- PX4: ``src/modules/mavlink/mavlink_mission.cpp`` (``handle_mission_item_both`` stores a
  ``mission_fence_point_s``: command, lat/lon, altitude, frame, and ``(uint16_t)(param1 + 0.5f)``
  vertices or a circle radius; fewer than 3 vertices is MAV_MISSION_ERROR; ``send_mission_item``
  and ``format_mavlink_mission_item`` read it back with an absolute frame, GLOBAL_INT in int
  mode, params 2-4 and autocontinue 0). At most 64 items (``dataman.h`` DM_KEY_FENCE_POINTS_MAX).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from sitl.faults import Radio
from sitl.wire import Item, decode, f32, mav, to_unsigned, with_opaque_id

Handler = Callable[[Any, tuple[int, int], float], None]  # (message, (sysid, compid) of its sender, now)
MISSION, FENCE, RALLY = 0, 1, 2
PLAN_TYPES = (MISSION, FENCE, RALLY)
GCS_MISSION_PLANNER = 190  # MAV_COMP_ID_MISSIONPLANNER, which PX4 also takes as addressed to it


def mission_type(msg: Any) -> int:
    return int(getattr(msg, "mission_type", 0))


class Missions:
    """A vehicle's mission manager: the part both autopilots share."""

    dialect = ""

    def __init__(self, radio: Radio, system: tuple[int, int], home: tuple[float, float, float]) -> None:
        self.radio = radio
        self.system = system
        self.home = home
        self.plans: dict[int, list[Item]] = {t: [] for t in PLAN_TYPES}
        self.received_items: list[Item] = []  # every item as it arrived, for tests
        self.silenced = False  # the silent_after_item fault has struck
        self.deafened = False  # the deaf_after_item fault has struck
        self.rejected = False  # the reject_seq fault has struck
        self.mission_running: Callable[[], bool] = lambda: False  # set by the emulator (its flight)

    # the stored mission, as the vehicle holds it
    @property
    def mission(self) -> list[Item]:
        return self.plans[MISSION]

    @mission.setter
    def mission(self, items: list[Item]) -> None:
        self.plans[MISSION] = items

    @property
    def fence(self) -> list[Item]:
        """The stored fence items, as the vehicle returns them."""
        return self.plans[FENCE]

    @property
    def opaque_id(self) -> int:
        """The id of the stored mission the vehicle reports (0: it reports none)."""
        return 0

    def decode_item(self, msg: Any) -> Item:
        """A MISSION_ITEM(_INT) as this autopilot reads it (float degrees converted its way)."""
        return decode(msg, lambda degrees: round(degrees * 1e7) if math.isfinite(degrees) else 0)

    def addressed_to_us(self, msg: Any) -> bool:
        target = getattr(msg, "target_system", 0)
        return target in (0, self.system[0])

    # ---- the handlers (message, sender, now); subclasses answer --------------------------

    def on_count(self, msg: Any, src: tuple[int, int], now: float) -> None: ...
    def on_item(self, msg: Any, src: tuple[int, int], now: float) -> None: ...
    def on_request_list(self, msg: Any, src: tuple[int, int], now: float) -> None: ...
    def on_request(self, msg: Any, src: tuple[int, int], now: float) -> None: ...
    def on_clear(self, msg: Any, src: tuple[int, int], now: float) -> None: ...
    def on_ack(self, msg: Any, src: tuple[int, int], now: float) -> None: ...

    def tick(self, now: float) -> None:
        """Timers: re-requests and timeouts."""

    def stall_until(self, msg: Any, now: float) -> float:
        """When the vehicle would block before handling ``msg`` (storage busy), the time it resumes."""
        return 0.0

    # ---- answering ---------------------------------------------------------------------

    def ack(self, target: tuple[int, int], result: int, plan_type: int, opaque_id: int = 0) -> None:
        msg = self.radio.mav.mission_ack_encode(target[0], target[1], result, plan_type)
        self.radio.send(with_opaque_id(msg, opaque_id))

    def send_count(self, target: tuple[int, int], count: int, plan_type: int, opaque_id: int = 0) -> None:
        msg = self.radio.mav.mission_count_encode(target[0], target[1], count, plan_type)
        self.radio.send(with_opaque_id(msg, opaque_id))

    def send_request(self, target: tuple[int, int], seq: int, plan_type: int, integer: bool) -> None:
        encode = self.radio.mav.mission_request_int_encode if integer else self.radio.mav.mission_request_encode
        self.radio.send(encode(target[0], target[1], seq, plan_type))

    def corrupted(self, item: Item) -> Item:
        """The item as a faulty storage keeps it (Faults.corrupt_seq), else unchanged."""
        f = self.radio.faults
        if f.corrupt_seq != item.seq or item.mission_type != MISSION:
            return item
        value = getattr(item, f.corrupt_field)
        return replace(item, **{f.corrupt_field: type(value)(value + f.corrupt_by)})

    def mission_fault(self, item: Item) -> str | None:
        """'silent' or 'reject' when a mission fault strikes this upload item."""
        f = self.radio.faults
        if f.silent_after_item is not None and item.seq >= f.silent_after_item:
            self.silenced = True
            return "silent"
        if f.deaf_after_item == item.seq and not self.deafened:
            self.deafened = True
            self.radio.deaf_until = time.monotonic() + f.deaf_s
        if f.reject_seq == item.seq and not (f.reject_once and self.rejected):
            self.rejected = True
            return "reject"
        return None


MISSION_MESSAGES = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_CLEAR_ALL",
        "MISSION_ACK",
    }
)


def handler_table(missions: Missions, params: Any, command: Handler) -> dict[str, Handler]:
    """Which component handles which message type."""
    return {
        "MISSION_COUNT": missions.on_count,
        "MISSION_ITEM_INT": missions.on_item,
        "MISSION_ITEM": missions.on_item,
        "MISSION_REQUEST_LIST": missions.on_request_list,
        "MISSION_REQUEST_INT": missions.on_request,
        "MISSION_REQUEST": missions.on_request,
        "MISSION_CLEAR_ALL": missions.on_clear,
        "MISSION_ACK": missions.on_ack,
        "COMMAND_LONG": command,
        "PARAM_REQUEST_READ": params.on_read,
        "PARAM_REQUEST_LIST": params.on_list,
        "PARAM_SET": params.on_set,
    }


# ---- fences --------------------------------------------------------------------------------------

POLYGON_INCLUSION = int(mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
POLYGON_EXCLUSION = int(mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
CIRCLE_INCLUSION = int(mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)
CIRCLE_EXCLUSION = int(mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
RETURN_POINT = int(mav.MAV_CMD_NAV_FENCE_RETURN_POINT)
HOME_CIRCLE = int(getattr(mav, "MAV_CMD_NAV_FENCE_HOME_CIRCLE_INCLUSION", 5005))
POLYGONS = (POLYGON_INCLUSION, POLYGON_EXCLUSION)
CIRCLES = (CIRCLE_INCLUSION, CIRCLE_EXCLUSION, HOME_CIRCLE)
# AC_PolyFenceType, as validate_fence's messages print them
AP_FENCE_TYPE = {
    POLYGON_INCLUSION: 98,
    POLYGON_EXCLUSION: 97,
    CIRCLE_EXCLUSION: 96,
    RETURN_POINT: 95,
    CIRCLE_INCLUSION: 94,
    HOME_CIRCLE: 93,
}
AP_FENCE_BYTES = {"copter": 48 + 256 + 256, "plane": 160 + 256 + 256}
AP_FENCE_FRAMES = {
    mav.MAV_FRAME_GLOBAL,
    mav.MAV_FRAME_GLOBAL_INT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
PX4_FENCE_MAX = 64


def ardupilot_fence_item(item: Item) -> Item | int:
    """The fence item as ArduPilot returns it once stored, or the MAV_MISSION_RESULT refusing it."""
    if item.frame not in AP_FENCE_FRAMES:
        return int(mav.MAV_MISSION_UNSUPPORTED_FRAME)
    if not math.isfinite(item.param1):
        return int(mav.MAV_MISSION_INVALID_PARAM1)
    if item.command in POLYGONS:
        if not 0 <= item.param1 <= 255:
            return int(mav.MAV_MISSION_INVALID_PARAM1)
        kept = float(int(item.param1))  # static_cast<uint8_t>
    elif item.command in CIRCLES:
        kept = f32(item.param1)
    elif item.command == RETURN_POINT:
        kept = 0.0
    else:
        return int(mav.MAV_MISSION_UNSUPPORTED)
    x, y = (0, 0) if item.command == HOME_CIRCLE else (item.x, item.y)  # a home circle keeps no position
    return Item(item.seq, int(mav.MAV_FRAME_GLOBAL), item.command, 0, 0, kept, 0.0, 0.0, 0.0, x, y, 0.0, FENCE)


def ardupilot_fence_problem(items: list[Item], vehicle: str) -> str | None:
    """``validate_fence`` then the storage check: the STATUSTEXT that refuses the fence, or None."""
    want, left, first, seen_return = 0, 0, 0, False
    for it in items:
        kind = AP_FENCE_TYPE[it.command]
        if it.command in POLYGONS:
            count = int(it.param1)
            if count < 3:
                return f"Invalid vertex count ({count})"
            if left == 0:
                want, left = count, count
                first = kind
            elif kind != first:
                return f"Received incorrect vertex type (want={first} got={kind})"
            elif count != want:
                return f"Unexpected vertex count want={want} got={count}"
            left -= 1
        elif left:
            return f"Received incorrect type (want={first} got={kind})"
        elif it.command in CIRCLES and not it.param1 > 0:
            return "Non-positive circle radius"
        elif it.command == RETURN_POINT:
            if seen_return:
                return "Multiple return points"
            seen_return = True
        if it.command != HOME_CIRCLE and not (abs(it.x) <= 900_000_000 and abs(it.y) <= 1_800_000_000):
            return "Bad lat or lon"
    if left:
        return "Incorrect item count"
    return "Fence exceeds storage size" if ardupilot_fence_bytes(items) + 1 > AP_FENCE_BYTES[vehicle] else None


def ardupilot_fence_bytes(items: list[Item]) -> int:
    """``fence_storage_space_required``: a 4-byte header, then per fence its type and data."""
    total, i = 4, 0
    while i < len(items):
        it = items[i]
        if it.command in POLYGONS:
            total += 2 + 8 * int(it.param1)  # type, count, then 4 lat + 4 lon a vertex
            i += max(1, int(it.param1))
            continue
        total += 1 + (4 if it.command == HOME_CIRCLE else 12 if it.command in CIRCLES else 8)
        i += 1
    return total


def px4_fence_point(item: Item) -> Item | int:
    """The mission_fence_point_s PX4 keeps of an item ``px4.parse`` accepted, or MAV_MISSION_ERROR."""
    if item.command in POLYGONS:
        kept = float(to_unsigned(f32(f32(item.param1) + f32(0.5)), 16))  # (uint16_t)(param1 + 0.5f)
        if kept < 3:  # "Fence: too few vertices"
            return int(mav.MAV_MISSION_ERROR)
    elif item.command in CIRCLES:
        kept = f32(item.param1)
    else:
        kept = 0.0
    return Item(item.seq, item.frame, item.command, 0, 0, kept, 0.0, 0.0, 0.0, item.x, item.y, f32(item.z), FENCE)


def px4_fence_read_back(stored: Item, seq: int, current: bool, int_mode: bool) -> Item:
    """A fence point through send_mission_item: no relative flag, so an absolute frame."""
    frame = int(mav.MAV_FRAME_GLOBAL_INT if int_mode else mav.MAV_FRAME_GLOBAL)
    return Item(
        seq, frame, stored.command, int(current), 0, stored.param1, 0.0, 0.0, 0.0, stored.x, stored.y, stored.z, FENCE
    )


__all__ = [
    "FENCE",
    "MISSION",
    "MISSION_MESSAGES",
    "PLAN_TYPES",
    "RALLY",
    "Handler",
    "Missions",
    "ardupilot_fence_item",
    "ardupilot_fence_problem",
    "handler_table",
    "mav",
    "mission_type",
    "px4_fence_point",
    "px4_fence_read_back",
]

"""The emulator's own view of the wire: MAVLink 2 pymavlink, its item type, C number conversions.

Nothing here comes from missionplan. The emulator is a second opinion on the product, so it
reads pymavlink's message fields into its own ``Item`` and writes the ``opaque_id`` extension
itself: a conversion bug in the product cannot cancel out on the round trip through it.

Autopilots are C/C++ on x86-64 SITL: floats are IEEE single, ``float -> integer`` truncates
toward zero, and an out-of-range conversion to a narrow unsigned type (undefined in C++) goes
through a 32-bit signed integer and keeps the low bits, as gcc's ``cvttss2si`` does. The
helpers below reproduce that, so stored values round and wrap the way a real vehicle's do.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")  # pymavlink reads it when first imported

from pymavlink import mavutil  # after MAVLINK20

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    # someone imported pymavlink as MAVLink 1 first: reload the dialect as MAVLink 2
    mavutil.set_dialect(mavutil.current_dialect)
mav: Any = mavutil.mavlink

__all__ = ["Item", "f32", "mav", "mavutil", "to_int32", "to_unsigned", "with_opaque_id"]


@dataclass(frozen=True)
class Item:
    """A mission item as the emulator holds it: MISSION_ITEM_INT's fields, x/y in degrees x 1e7."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    @property
    def params(self) -> tuple[float, float, float, float]:
        return self.param1, self.param2, self.param3, self.param4


def decode(msg: Any, degrees_to_e7: Callable[[float], int]) -> Item:
    """A MISSION_ITEM_INT, or a float MISSION_ITEM whose degrees the autopilot converts its way."""
    integer = msg.get_type() == "MISSION_ITEM_INT"
    return Item(
        seq=int(msg.seq),
        frame=int(msg.frame),
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x=int(msg.x) if integer else degrees_to_e7(float(msg.x)),
        y=int(msg.y) if integer else degrees_to_e7(float(msg.y)),
        z=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", 0)),
    )


def encode(conn_mav: Any, target: tuple[int, int], item: Item, x: float | None = None, y: float | None = None) -> Any:
    """MISSION_ITEM_INT of the item, or a float MISSION_ITEM when its x/y (degrees) are given."""
    fields = (
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
    )
    if x is None or y is None:
        return conn_mav.mission_item_int_encode(*target, *fields, item.x, item.y, item.z, item.mission_type)
    return conn_mav.mission_item_encode(*target, *fields, x, y, item.z, item.mission_type)


def f32(value: float) -> float:
    """The value as a C ``float`` holds it."""
    return float(np.float32(value))


def to_int32(value: float) -> int:
    """C ``(int32_t)value``: truncation toward zero (the callers keep it in range)."""
    return math.trunc(value) if math.isfinite(value) else 0


def to_unsigned(value: float, bits: int) -> int:
    """C ``(uint8_t)`` / ``(uint16_t)`` of a float on x86-64: via int32, keeping the low bits."""
    whole = math.trunc(value) if math.isfinite(value) else -(2**31)
    if not -(2**31) <= whole < 2**31:
        whole = -(2**31)  # cvttss2si's "integer indefinite"
    return whole & ((1 << bits) - 1)


def with_opaque_id(msg: Any, opaque_id: int) -> Any:
    """MISSION_ACK / MISSION_COUNT with the MAVLink 2 ``opaque_id`` extension (uint32) appended.

    pymavlink 2.4 does not define the field, so the payload is packed here: the base fields as
    pymavlink packs them, then the extension. A zero id is left off, as MAVLink 2 would trim it.
    """
    if not opaque_id:
        return msg
    payload = msg.unpacker.pack(*(getattr(msg, name) for name in msg.ordered_fieldnames))
    payload += struct.pack("<I", opaque_id & 0xFFFFFFFF)

    def pack(link: Any, force_mavlink1: bool = False) -> bytes:
        return bytes(msg._pack(link, msg.crc_extra, payload, force_mavlink1=force_mavlink1))

    msg.pack = pack
    return msg

"""MISSION_COUNT and MISSION_ACK's ``opaque_id`` extension, which pymavlink 2.4 does not define.

PX4 names each accepted plan with it (MAVLink 2 extension field, uint32, after
``mission_type``). We read it from the raw payload and append it when sending, so the
field works with the pymavlink that is installed rather than waiting for a new dialect.
"""

from __future__ import annotations

import struct
from typing import Any

_OFFSET = {"MISSION_COUNT": 5, "MISSION_ACK": 4}  # bytes of the fields before opaque_id


def opaque_id_of(msg: Any) -> int:
    """The opaque_id a MISSION_COUNT or MISSION_ACK carried (0 when it carried none)."""
    offset = _OFFSET.get(msg.get_type())
    payload = _payload(bytes(msg.get_msgbuf() or b""))
    if offset is None or len(payload) <= offset:
        return 0
    return int(struct.unpack("<I", payload[offset : offset + 4].ljust(4, b"\0"))[0])


def _payload(frame: bytes) -> bytes:
    """The payload as it came on the wire (MAVLink 2 strips trailing zero bytes)."""
    if not frame:
        return b""
    header = 10 if frame[0] == 0xFD else 6
    return frame[header : header + frame[1]]


def with_opaque_id(msg: Any, opaque_id: int) -> Any:
    """The same message, packed with opaque_id appended (MAVLink 2 drops it if it is zero)."""
    fields = msg.unpacker.pack(*(getattr(msg, name) for name in msg.ordered_fieldnames))
    payload = fields + struct.pack("<I", opaque_id & 0xFFFFFFFF)

    def pack(mav: Any, force_mavlink1: bool = False) -> bytes:
        return bytes(msg._pack(mav, msg.crc_extra, payload, force_mavlink1=force_mavlink1))

    msg.pack = pack
    return msg

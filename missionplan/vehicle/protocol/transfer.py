"""The MAVLink mission protocol, ground-station side, over a ``Link``: upload, download, clear.

Upload (``upload.py``): the vehicle pulls (MISSION_COUNT, then it requests each item). Both
MISSION_REQUEST (ArduPilot asks with it) and MISSION_REQUEST_INT are answered with
MISSION_ITEM_INT; duplicate and out-of-order requests are answered as asked. Not every ACK ends a
transfer: ArduPilot sends INVALID_SEQUENCE and carries on. A PX4 that is still busy with a stalled
transfer answers MAV_MISSION_ERROR to everything for about 5 s, so an error before the first
request is waited out and retried. When the vehicle says nothing for ``timeout`` s the last
message is sent again, up to ``retries`` times (the spec's and QGroundControl's 1.5 s and 5),
then the upload is cancelled with MISSION_ACK(OPERATION_CANCELLED). A request beyond the count, or
an ACCEPTED before the last item was asked for, means the vehicle is in a transfer of another
length: PX4 takes a MISSION_COUNT before item 0 as a repeat of an unfinished upload from the same
ids and keeps that count (``handle_mission_count``, GETLIST with ``_transfer_seq == 0``), so the
transfer is cancelled and the upload begins again. After the last item has gone out, a
MAV_MISSION_ERROR to a resent item means the ACCEPTED was lost (ArduPilot answers an item outside
an upload with ERROR, PX4 with "IGN MISSION_ITEM: No transfer"): the read-back decides.

Download (``download.py``): we pull. Why a read-back right after an upload stalled on PX4
(docs/autopilots.md, "The read-back stall"), from PX4/PX4-Autopilot ``src/modules/mavlink/mavlink_mission.cpp``:

- PX4 serves a download as a strict sequence. ``MavlinkMissionManager::handle_mission_request_both``
  in state SENDLIST accepts only ``seq == _transfer_seq`` (the next item; it then advances) or
  ``seq == _transfer_seq - 1`` (the last one again); any other seq does ``switch_to_idle_state()``,
  sends ``MISSION_ACK(MAV_MISSION_ERROR)`` and "WPM: REJ. CMD: Req. WP was unexpected". Once idle,
  requests are "silently ignored" (the IDLE branch): only a new MISSION_REQUEST_LIST starts again.
- Right after an upload PX4 is slow. Every item it sends is read with a blocking
  ``_dataman_client.readSync(_mission_dataman_id, seq, ...)`` in ``send_mission_item``, on the
  MAVLink receive thread. The upload has just switched the active mission
  (``update_active_mission``: ``writeSync`` of DM_KEY_MISSION_STATE, then the ``mission`` topic),
  and the navigator answers that topic (``src/modules/navigator/mission_base.cpp``,
  ``MissionBase::updateMavlinkMission`` -> ``onMissionUpdate`` -> ``check_mission_valid``, the
  feasibility checker) by reading every item of the new mission from dataman, which serves one
  request at a time: our reads queue behind those (~100 ms on SIH) while our requests pile up in
  the socket, to be handled in a burst. The navigator's MISSION_CURRENT, not yet updated, plays
  no part: ``send()`` only reports it. Nor does the request rate as such: PX4 takes a repeat of
  the item in flight (``seq == _transfer_seq - 1``) as "again".
- We sent requests 0-4 at once and resent all five every 35-40 ms. PX4, unblocked, answered 0-4
  in order (``_transfer_seq`` reached 5), then met our resent request for 0: neither 5 nor 4, so
  it ended the transfer with MAV_MISSION_ERROR. We ignored that ACK and asked for 5 and 6 until
  our patience ran out, and then said the vehicle had kept its old mission, though it had ACKed
  the new one (PX4 replaces its mission only on a complete upload, and this one was complete).

So a download keeps one request in flight unless the vehicle is known to answer any seq
(ArduPilot/ardupilot ``libraries/GCS_MAVLink/MissionItemProtocol.cpp``,
``MissionItemProtocol::handle_mission_request_int``, is stateless); an answer to
anything but the request in flight is not taken from an in-order vehicle; the resend timer
starts no lower than twice the vehicle's known busy time after an upload, then adapts to the
measured round trip and backs off; a MISSION_ACK error, or two timeouts of silence, restarts
the list after a short wait; only after ``retries`` restarts does the download fail.
"""

from __future__ import annotations

from typing import Any

from missionplan.mission.items import FLOAT_FIELDS, ITEM_FIELDS, MissionItem, to_e7
from missionplan.vehicle.link import Link
from missionplan.vehicle.protocol.common import (
    ACCEPTED,
    CANCELLED,
    ERROR,
    INVALID_SEQUENCE,
    NO_QUIRKS,
    RESULTS,
    ProgressFn,
    Quirks,
    RetransmitTimer,
    TransferError,
    TransferSettings,
    UploadOutcome,
    cancel,
    describe_result,
    quirks_for,
    send_item,
)
from missionplan.vehicle.protocol.download import Download
from missionplan.vehicle.protocol.upload import upload

__all__ = [
    "ACCEPTED",
    "CANCELLED",
    "ERROR",
    "INVALID_SEQUENCE",
    "RESULTS",
    "Download",
    "ProgressFn",
    "Quirks",
    "RetransmitTimer",
    "TransferError",
    "TransferSettings",
    "UploadOutcome",
    "cancel",
    "clear",
    "describe_result",
    "download",
    "item_from_message",
    "quirks_for",
    "send_item",
    "upload",
]


def download(
    link: Link,
    settings: TransferSettings,
    mission_type: int = 0,
    progress: ProgressFn | None = None,
    round_trip_s: float | None = None,
    *,
    quirks: Quirks = NO_QUIRKS,
    just_uploaded: bool = False,
) -> tuple[list[MissionItem], int]:
    """The vehicle's mission and its opaque_id (0 when the vehicle gives none)."""
    return Download(
        link,
        settings,
        lambda msg: item_from_message(msg),  # looked up here at each call
        mission_type=mission_type,
        progress=progress,
        quirks=quirks,
        round_trip_s=round_trip_s,
        just_uploaded=just_uploaded,
    ).run()


def clear(link: Link, settings: TransferSettings, mission_type: int = 0) -> None:
    ts, tc = link.target
    for _ in range(settings.retries + 1):
        link.mav.mission_clear_all_send(ts, tc, mission_type)
        msg = link.recv(["MISSION_ACK"], settings.timeout)
        if msg is not None:
            if msg.type != ACCEPTED:
                raise TransferError(f"the vehicle refused to clear its mission: {describe_result(msg.type)}", msg.type)
            return
    raise TransferError("the vehicle did not answer MISSION_CLEAR_ALL")


def item_from_message(msg: Any) -> MissionItem:
    """A MISSION_ITEM_INT or (float, degrees) MISSION_ITEM as a MissionItem."""
    values: dict[str, Any] = {name: getattr(msg, name, 0) for name in ITEM_FIELDS}
    if msg.get_type() != "MISSION_ITEM_INT":
        values["x"], values["y"] = to_e7(msg.x), to_e7(msg.y)
    typed: dict[str, Any] = {name: float(v) if name in FLOAT_FIELDS else int(v) for name, v in values.items()}
    return MissionItem(**typed)

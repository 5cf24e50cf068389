"""Put a fence on the vehicle and prove it is there; the parameters that switch it on.

``upload_fence`` sends the fence items (mission_type 1, one inclusion-polygon vertex each: built
from the fence's geometry by ``missionplan.safety.fence.fence_items`` before this layer sees them) with
the mission protocol, reads them back and compares them as each autopilot stores a fence vertex;
it raises FenceUploadFailed (with the report) unless the vehicle holds exactly that polygon.
The parameters' names are the autopilot table's (``missionplan.mission.autopilots``). Both autopilots replace a fence
only once the whole upload checks out (ArduPilot stages the items and writes them in
``MissionItemProtocol_Fence::complete`` after ``AC_PolyFence_loader::validate_fence``; PX4 writes
into its inactive dataman slot and switches in ``update_geofence_count``), so a failed upload
leaves the previous fence, which the report reads back and names.

What a fence vertex reads back as (the comparison in ``compare_fence``):

- ArduPilot (``MissionItemProtocol_Fence::get_item_as_mission_item``): the command, param1 the
  vertex count (a uint8), x/y as sent; everything else zero: frame 0 (MAV_FRAME_GLOBAL),
  autocontinue 0, params 2-4 and z 0. Fences need MAVLink 2 ("Need mavlink2 for item transfer",
  ACK UNSUPPORTED: ``MissionItemProtocol::mavlink2_requirement_met``).
- PX4 (``MavlinkMissionManager::send_mission_item``, ``format_mavlink_mission_item``): the
  command, param1 ``(uint16_t)(param1 + 0.5f)``, lat/lon, altitude as sent; the frame rebuilt as
  absolute (a fence point keeps no relative flag): GLOBAL_INT in int mode, else GLOBAL;
  autocontinue 0; ``current`` is whether the seq is the mission's current item.
- A spec-following vehicle (MAVSDK's MissionRawServer) keeps every field.

The MAVSDK back end uses ``MissionRaw.upload_geofence`` / ``download_geofence`` (MAVSDK 4).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from missionplan.errors import ExitCode, MissionPlanError
from missionplan.mission import autopilots
from missionplan.mission.autopilots import MAV_TYPE_QUADROTOR, fence_params, is_arduplane, vertex_limit
from missionplan.mission.items import MAV_MISSION_TYPE_FENCE, Autopilot, Frame, MissionItem
from missionplan.vehicle.protocol import transfer
from missionplan.vehicle.protocol.common import ProgressFn, TransferError, TransferSettings, UploadOutcome
from missionplan.vehicle.session import Session

UNSUPPORTED = 3  # MAV_MISSION_UNSUPPORTED
_ABSOLUTE = {Frame.GLOBAL, Frame.GLOBAL_INT, Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT}


class FenceUploadFailed(MissionPlanError):
    """The fence is not (exactly) on the vehicle; the report says what is."""

    exit_code = ExitCode.UPLOAD_FAILED

    def __init__(self, message: str, report: FenceReport) -> None:
        super().__init__(message)
        self.report = report


@dataclass
class FenceReport:
    backend: str
    url: str
    autopilot: str
    vertices: int = 0
    items_sent: int = 0
    seconds: float = 0.0  # upload and read-back
    accepted: bool = False
    verified: bool = False
    opaque_id: int = 0
    mismatches: list[str] = field(default_factory=list)
    vehicle_holds: str = ""
    vehicle_said: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def upload_fence(
    session: Session,
    items: Sequence[MissionItem],
    autopilot: int | None = None,
    settings: TransferSettings | None = None,
    progress: ProgressFn | None = None,
) -> FenceReport:
    """Send the fence items (one polygon's vertices, laid out for ``autopilot``, else for the
    vehicle's own), read them back and compare; raises FenceUploadFailed unless all matches."""
    settings = settings or TransferSettings()
    vehicle = session.vehicle
    dialect = vehicle.autopilot if autopilot is None else autopilot
    items = list(items)
    vertices = len(items)
    report = FenceReport(
        backend=session.backend,
        url=session.url,
        autopilot=autopilots.label(dialect),
        vertices=vertices,
        items_sent=len(items),
    )
    small = [n for n in _polygon_sizes(items) if n < 3]
    if small or not items:  # both refuse it (validate_fence; "Fence: too few vertices")
        report.vehicle_holds = "unchanged: nothing was sent"
        has = small[0] if small else 0
        raise FenceUploadFailed(f"a fence polygon needs at least 3 vertices, this one has {has}", report)
    limit = vertex_limit(dialect, vehicle.vehicle_type)
    if vertices > limit:
        report.warnings.append(f"the fence has {vertices} vertices; {report.autopilot} stores at most {limit}")
    started = time.monotonic()
    try:
        outcome = _upload(session, items, settings, progress)
    except TransferError as exc:
        report.vehicle_holds = describe_fence_holdings(session, items, dialect, settings)
        raise FenceUploadFailed(
            f"fence upload failed: {_explain(exc, dialect)}. {report.vehicle_holds}", report
        ) from None
    report.accepted, report.opaque_id = outcome.accepted, outcome.opaque_id
    report.vehicle_said, report.notes = list(outcome.vehicle_said), list(outcome.notes)
    try:
        held = _download(session, settings, progress, outcome)
    except TransferError as exc:
        report.vehicle_holds = (
            "the vehicle acknowledged the fence, so it holds it; only the read-back failed: read it back before flying"
            if outcome.accepted
            else "unknown: the upload got no final ACK and the read-back failed"
        )
        raise FenceUploadFailed(f"fence read-back failed: {exc}. {report.vehicle_holds}", report) from None
    report.seconds = time.monotonic() - started
    report.mismatches = compare_fence(items, held, dialect)
    if report.mismatches:
        report.vehicle_holds = f"the vehicle holds {len(held)} fence items that differ from the fence sent"
        shown = "; ".join(report.mismatches[:3]) + (" ..." if len(report.mismatches) > 3 else "")
        raise FenceUploadFailed(f"fence verification failed: {shown}", report)
    report.verified = True
    report.vehicle_holds = f"the vehicle holds exactly the {vertices}-vertex fence sent"
    return report


POLYGON_VERTICES = (5001, 5002)  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, _EXCLUSION


def _polygon_sizes(items: Sequence[MissionItem]) -> list[int]:
    """The vertex count of each polygon in the fence items: a run of vertices of one command."""
    sizes: list[int] = []
    previous = None
    left = 0
    for it in items:
        if it.command in POLYGON_VERTICES and (left == 0 or it.command != previous):
            sizes.append(0)
            left = max(round(it.param1), 1)
        if it.command in POLYGON_VERTICES:
            sizes[-1] += 1
            left -= 1
        else:
            left = 0
        previous = it.command
    return sizes


def compare_fence(sent: Sequence[MissionItem], held: Sequence[MissionItem], autopilot: int) -> list[str]:
    """Every difference in what this vehicle keeps of a fence vertex, as sentences."""
    if len(sent) != len(held):
        return [f"the vehicle holds {len(held)} fence items, {len(sent)} were sent"]
    kept_by_all = autopilot not in (Autopilot.ARDUPILOTMEGA, Autopilot.PX4)
    problems = []
    for a, b in zip(sent, held, strict=True):
        where = f"fence item {a.seq}"
        for name in ("seq", "command", "mission_type", "x", "y"):
            if getattr(a, name) != getattr(b, name):
                problems.append(f"{where}: {name} sent {getattr(a, name)}, held {getattr(b, name)}")
        if round(a.param1) != round(b.param1):
            problems.append(f"{where}: param1 (vertex count or radius) sent {a.param1:g}, held {b.param1:g}")
        if _frame_kind(a.frame, autopilot) != _frame_kind(b.frame, autopilot):
            problems.append(f"{where}: frame sent {a.frame}, held {b.frame}")
        if autopilot != Autopilot.ARDUPILOTMEGA and abs(a.z - b.z) > 1e-3:  # ArduPilot keeps no altitude
            problems.append(f"{where}: altitude sent {a.z:g}, held {b.z:g}")
        if kept_by_all:
            for name in ("param2", "param3", "param4", "autocontinue", "current"):
                if getattr(a, name) != getattr(b, name):
                    problems.append(f"{where}: {name} sent {getattr(a, name)}, held {getattr(b, name)}")
    return problems


def describe_fence_holdings(
    session: Session, sent: Sequence[MissionItem], autopilot: int, settings: TransferSettings
) -> str:
    """What fence the vehicle holds after a failed upload, read back and put in words."""
    quick = TransferSettings(timeout=settings.timeout, retries=2, retry_interval=settings.retry_interval)
    try:
        held = _download(session, quick, None, None)
    except (MissionPlanError, RuntimeError) as exc:
        return f"What fence the vehicle holds now could not be read back ({exc}); treat it as unknown."
    if not held:
        return "The vehicle now holds no fence."
    if not compare_fence(sent, held, autopilot):
        return f"The vehicle holds this fence of {len(held)} vertices after all (read back and compared)."
    return (
        f"The vehicle kept its previous fence of {len(held)} items (a fence is replaced only by a complete, "
        "valid upload)."
    )


# ---- parameters --------------------------------------------------------------------------------

# ArduPilot AC_Fence.cpp var_info: FENCE_TYPE bits 0 max altitude, 1 circle around home, 2
# inclusion/exclusion polygons, 3 min altitude. FENCE_ACTION values, each with what it risks:
# "nothing" (the breach is only reported), "rtl" (a straight climb-and-return), None (it stops or lands).
AP_FENCE_TYPE_ALT_MAX, AP_FENCE_TYPE_POLYGON = 1, 4
AP_BRAKE = 4
AP_COPTER_ACTIONS: dict[int, tuple[str, str | None]] = {
    0: ("report only", "nothing"),
    1: ("RTL or land", "rtl"),
    2: ("always land", None),
    3: ("SmartRTL or RTL or land", "rtl"),  # falls back to RTL when SmartRTL has no path
    4: ("brake or land", None),
    5: ("SmartRTL or land", None),  # SmartRTL retraces the flown path
}
AP_PLANE_ACTIONS: dict[int, tuple[str, str | None]] = {
    0: ("report only", "nothing"),
    1: ("RTL", "rtl"),
    6: ("guided", None),
    7: ("guided, throttle pass-through", None),
    8: ("autoland or RTL", "rtl"),
}
# PX4 navigator/geofence_params.yaml: GF_ACTION (default 2); GF_MAX_VER_DIST metres above home, 0 disables it.
PX4_HOLD = 2
PX4_ACTIONS: dict[int, tuple[str, str | None]] = {
    0: ("none", "nothing"),
    1: ("warning", "nothing"),
    2: ("hold", None),
    3: ("return", "rtl"),
    4: ("flight termination", "terminate"),
    5: ("land", None),
}
_RISKS = {
    "nothing": "the vehicle only reports a breach and flies on",
    "terminate": "the vehicle cuts its motors and falls where it is",
    "rtl": "on a breach the vehicle climbs to its return altitude and flies straight home, blind to the "
    "buildings the route avoids (on a real ArduCopter at its default 15 m, a straight return passed "
    "0.41 m from a building: docs/autopilots.md)",
}


def fence_parameters(
    autopilot: int, ceiling_m: float, *, vehicle_type: int = MAV_TYPE_QUADROTOR, set_action: bool = True
) -> list[tuple[str, float]]:
    """What ``--fence-enable`` sets, in order (enable last, once the rest is set).

    ArduPilot: FENCE_TYPE to the polygon and the altitude ceiling only (the circle around home,
    FENCE_RADIUS 300 m by default, would end any longer route), FENCE_ALT_MAX the fence ceiling
    (``ceiling_m``, metres above home),
    FENCE_ACTION brake or land (Copter; ``set_action``), FENCE_ENABLE 1. PX4 has no enable
    parameter: an uploaded fence acts unless GF_ACTION is 0, so GF_ACTION hold (2) switches it
    on; GF_MAX_VER_DIST the ceiling. Other autopilots: none known.
    """
    names = fence_params(autopilot)
    if autopilot == Autopilot.ARDUPILOTMEGA and names is not None:
        assert names.kind is not None and names.enable is not None
        out = [(names.kind, float(AP_FENCE_TYPE_POLYGON | AP_FENCE_TYPE_ALT_MAX)), (names.ceiling, float(ceiling_m))]
        if set_action and not is_arduplane(vehicle_type):  # Plane has no brake
            out.append((names.action, float(AP_BRAKE)))
        return [*out, (names.enable, 1.0)]
    if autopilot == Autopilot.PX4 and names is not None:
        return [(names.ceiling, float(ceiling_m)), (names.action, float(PX4_HOLD))]
    return []


def breach_action_warning(
    autopilot: int, params: Mapping[str, float], vehicle_type: int = MAV_TYPE_QUADROTOR
) -> str | None:
    """A warning when the vehicle's breach action is a blind RTL, or does nothing; None when it
    brakes, holds or lands, or when the action was not read (``params`` lacks it)."""
    names = fence_params(autopilot)
    name = names.action if names is not None else ""
    if autopilot == Autopilot.ARDUPILOTMEGA and name in params:
        plane = is_arduplane(vehicle_type)
        table = AP_PLANE_ACTIONS if plane else AP_COPTER_ACTIONS
        value = round(params[name])
        better = f"{name} 6 (guided: loiter at the return point)" if plane else f"{name} {AP_BRAKE} (brake)"
    elif autopilot == Autopilot.PX4 and name in params:
        table, value = PX4_ACTIONS, round(params[name])
        better = f"{name} {PX4_HOLD} (hold)"
    else:
        return None
    label, risk = table.get(value, (f"unknown value {value}", "nothing"))
    if risk is None:
        return None
    return f"fence breach action is {name} {value} ({label}): {_RISKS[risk]}; prefer {better}"


# ---- transfer, either back end -----------------------------------------------------------------


def _upload(
    session: Session, items: list[MissionItem], settings: TransferSettings, progress: ProgressFn | None
) -> UploadOutcome:
    link = getattr(session, "link", None)
    if link is not None:
        if not link.conn.mavlink20():
            raise TransferError("the link speaks MAVLink 1, and fences travel only over MAVLink 2")
        return transfer.upload(link, items, settings, progress, getattr(session, "quirks", transfer.Quirks()))
    raw, error = _mission_raw(session)
    started = time.monotonic()
    try:
        raw.upload_geofence([_raw_item(it) for it in items])
    except error as exc:
        raise TransferError(f"MAVSDK geofence upload failed: {_result_name(exc)}") from None
    return UploadOutcome(time.monotonic() - started, 0, 0)


def _download(
    session: Session, settings: TransferSettings, progress: ProgressFn | None, after: UploadOutcome | None
) -> list[MissionItem]:
    link = getattr(session, "link", None)
    if link is not None:
        rtt = after.round_trip_s if after is not None else None
        held, _ = transfer.download(
            link,
            settings,
            MAV_MISSION_TYPE_FENCE,
            progress,
            rtt,
            quirks=getattr(session, "quirks", transfer.Quirks()),
            just_uploaded=after is not None,
        )
        return held
    raw, error = _mission_raw(session)
    try:
        got = raw.download_geofence()
    except error as exc:
        raise TransferError(f"MAVSDK geofence download failed: {_result_name(exc)}") from None
    return [MissionItem(**{f.name: getattr(r, f.name) for f in fields(MissionItem)}) for r in got]


def _mission_raw(session: Session) -> tuple[Any, type[Exception]]:
    """The MAVSDK session's mission_raw plugin, which has the geofence calls in MAVSDK 4."""
    from mavsdk.plugins.mission_raw import MissionRawError

    raw = getattr(session, "mission_raw", None) or getattr(session, "_mission", None)
    if raw is None or not hasattr(raw, "upload_geofence"):
        raise TransferError(
            f"the {session.backend} back end offers no geofence upload (MAVSDK 4's "
            "MissionRaw.upload_geofence); use --backend pymavlink"
        )
    return raw, MissionRawError


def _result_name(exc: Exception) -> str:
    result = getattr(exc, "result", None)
    return str(getattr(result, "name", exc))


def _raw_item(item: MissionItem) -> Any:
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return RawItem(**{f.name: getattr(item, f.name) for f in fields(MissionItem)})


def _frame_kind(frame: int, autopilot: int) -> int:
    """The frame as this vehicle gives it back: ArduPilot always 0, PX4 absolute (0 or 5)."""
    if autopilot == Autopilot.ARDUPILOTMEGA and frame in _ABSOLUTE | {
        Frame.GLOBAL_TERRAIN_ALT,
        Frame.GLOBAL_TERRAIN_ALT_INT,
    }:
        return int(Frame.GLOBAL)
    if autopilot == Autopilot.PX4 and frame in _ABSOLUTE:
        return int(Frame.GLOBAL)
    return frame


def _explain(exc: TransferError, autopilot: int) -> str:
    if autopilot == Autopilot.ARDUPILOTMEGA and exc.result == UNSUPPORTED:
        return (
            f"{exc} (ArduPilot answers UNSUPPORTED to fence transfers over a MAVLink 1 link: "
            "set the port's SERIALn_PROTOCOL to 2)"
        )
    return str(exc)


__all__ = [
    "FenceReport",
    "FenceUploadFailed",
    "breach_action_warning",
    "compare_fence",
    "describe_fence_holdings",
    "fence_parameters",
    "upload_fence",
]

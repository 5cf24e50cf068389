"""The mission workflow every front end shares: plan → mission → failsafe-RTL check → upload → verify.

The CLI (``missionplan --upload``), the scripting API (``missionplan.connect(...).upload``) and
the MAVProxy module (``missionplan upload``) hand ``run_mission`` a plan, the vehicle when there
is one, and the mission options; it does what ``missionplan --upload`` does, in the same order,
and returns what the CLI shows: the ``--json`` document, the exit code, the report lines and the
errors. Nothing is printed here: the ``say``, ``warn`` and ``error`` callbacks see each line as
it comes (so a terminal shows the report before a slow link is opened), and the outcome keeps them.

The steps, as the CLI takes them:

1. The failsafe RTL (``steps.failsafe_rtl_step``): the return altitude from ``rtl_alt``,
   else the vehicle's parameter, else the autopilot's default (``safety.rtl.return_altitude``); an RTL
   from every point of the route is checked at it; ``set_rtl_alt`` raises the parameter.
2. The mission (``_mission_step``): the items, the corridor fence (``fence="corridor"``), the
   files (``.plan`` with the fence, ``.waypoints``, the operational volumes); with a vehicle,
   a mission that breaks its constraints is refused unless ``force``; ``set_wp_radius``; the
   upload, read back and compared; then the fence, read back too, and ``fence_enable``.

A step that fails says so (``error``) and gives its exit code; the plan and mission stay in the
document. The vehicle may be a ``Session`` or a function opening one on first use (the CLI opens
its link only when a step needs it, after the report is printed).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from missionplan.document.jsonio import dumps
from missionplan.errors import BadInput, ExitCode, Infeasible, MissionPlanError
from missionplan.mission.autopilots import OPTIONS as AUTOPILOTS
from missionplan.mission.files import plan_document, write_plan, write_waypoints
from missionplan.mission.items import Autopilot, Mission, MissionError, build_mission
from missionplan.vehicle.link import Home
from missionplan.vehicle.protocol.common import ProgressFn
from missionplan.vehicle.session import Session
from missionplan.vehicle.verified_upload import UploadFailed, UploadReport, upload_mission
from missionplan.workflow.options import FENCES as FENCES  # the API has them here too
from missionplan.workflow.options import MissionOptions as MissionOptions
from missionplan.workflow.report import format_report, format_upload
from missionplan.workflow.steps import (
    CORNER_HOLD_S,
    VehicleAccess,
    WorkflowRecord,
    altitude_frame_step,
    corner_stops_step,
    failsafe_rtl_step,
    fence_step,
    fence_upload_step,
    refuse_fence,
    set_wp_radius,
)

if TYPE_CHECKING:
    from missionplan.planning.pipeline import PlanResult
    from missionplan.safety.geofence import Geofence
    from missionplan.safety.rtl import RTLCheck

GOAL_HOLD_S = 2.0  # a round trip hovers this long at the goal before it turns back
CRUISE_MPS = 5.0  # the volumes' time windows without --speed: a multicopter's usual mission speed
Say = Callable[[str], None]


@dataclass
class MissionOutcome:
    document: dict[str, Any]  # the --json document: the plan, failsafe_rtl, mission, upload, fence...
    exit_code: int  # what the CLI exits with
    lines: list[str] = field(default_factory=list)  # the report, each entry one print()
    errors: list[str] = field(default_factory=list)  # one line each; the CLI prefixes "missionplan: error: "
    first_error: MissionPlanError | None = None  # the first error, for callers that raise
    mission: Mission | None = None
    rtl: RTLCheck | None = None
    fence: Geofence | None = None
    upload: UploadReport | None = None

    @property
    def uploaded(self) -> bool:
        """The vehicle holds exactly the mission (read back and compared)."""
        return self.upload is not None and self.upload.verified


def run_mission(
    result: PlanResult,
    vehicle: Session | Callable[[], Session] | None = None,
    options: MissionOptions | None = None,
    *,
    home: Home | None = None,
    report: bool = True,
    progress: ProgressFn | None = None,
    say: Say | None = None,
    warn: Say | None = None,
    error: Say | None = None,
) -> MissionOutcome:
    """Everything ``missionplan --upload`` does after planning; returns what it would show.

    ``vehicle``: an open ``Session``, a function that opens one when first needed, or None (no
    upload: the failsafe check takes the autopilot's default altitude; files are still written).
    ``home``: the vehicle's home when the plan started from it (its altitude goes into
    ArduPilot's seq-0 item and the files); otherwise it is read when the upload needs it.
    ``report``: begin with the plan report (``format_report``), as the CLI prints it.
    """
    options = options or MissionOptions()
    record = WorkflowRecord(
        result,
        VehicleAccess(vehicle, options.autopilot if options.autopilot in AUTOPILOTS else "auto", home, warn),
        options,
        result.to_dict(),
        say,
        warn,
        error,
    )
    code: int = ExitCode.OK if result.ok else ExitCode.INFEASIBLE
    try:
        options.check()
        if report:
            record.say(format_report(result))
        code = max(code, failsafe_rtl_step(record))
        if record.vehicle.has_vehicle or options.wants_mission:
            code = max(code, _mission_step(record, progress))
    except MissionPlanError as exc:  # a bad option; or the vehicle link (opened on first use) failing
        code = max(code, record.fail(exc))
    return MissionOutcome(
        record.doc,
        code,
        record.lines,
        record.errors,
        record.first_error,
        record.mission,
        record.rtl,
        record.fence,
        record.upload,
    )


def check_failsafe(
    result: PlanResult,
    vehicle: Session | Callable[[], Session] | None = None,
    options: MissionOptions | None = None,
    *,
    say: Say | None = None,
    warn: Say | None = None,
    error: Say | None = None,
) -> MissionOutcome:
    """Step 1 alone, before anything is sent: the failsafe RTL checked at the vehicle's return
    altitude (as ``run_mission`` does first); nothing is changed on the vehicle."""
    options = options or MissionOptions()
    quiet = MissionOptions(**{**asdict(options), "set_rtl_alt": False})
    record = WorkflowRecord(
        result,
        VehicleAccess(vehicle, options.autopilot if options.autopilot in AUTOPILOTS else "auto", None, warn),
        quiet,
        result.to_dict(),
        say,
        warn,
        error,
    )
    code: int = ExitCode.OK if result.ok else ExitCode.INFEASIBLE
    try:
        code = max(code, failsafe_rtl_step(record))
    except MissionPlanError as exc:
        code = max(code, record.fail(exc))
    return MissionOutcome(record.doc, code, record.lines, record.errors, record.first_error, rtl=record.rtl)


def mission_for(
    result: PlanResult,
    end: str,
    acceptance_radius: float | None = None,
    speed: float | None = None,
    corner_stops: Sequence[int] = (),
    alt_frame: str = "relative",
    home_amsl: float | None = None,
) -> Mission:
    """The items for a plan, as the CLI builds them: a planned way home ends with a landing there;
    the vehicle stops (a short hold) at ``corner_stops``, corners it must not cut. ``alt_frame``:
    altitudes relative to home, above mean sea level (home's ground at ``home_amsl``), or above
    the terrain under each waypoint (the plan's DEM)."""
    holds = {i: CORNER_HOLD_S for i in corner_stops} | {i: GOAL_HOLD_S for i in result.stops}
    altitudes = None
    if alt_frame == "amsl":
        if home_amsl is None:
            raise BadInput(
                "--alt-frame amsl needs home's altitude above sea level: --upload (the vehicle's home) or --dem"
            )
        altitudes = result.waypoints[:, 2] + home_amsl
    elif alt_frame == "terrain":
        if result.terrain is None:
            raise BadInput("--alt-frame terrain needs --dem: the altitudes above the terrain come from it")
        altitudes = result.waypoints[:, 2] - result.terrain.ground.at(result.waypoints[:, 0], result.waypoints[:, 1])
    return build_mission(
        result.waypoints_lla,
        end="land" if end in ("home", "rtl") else end,
        acceptance_radius=acceptance_radius,
        speed=speed,
        holds=holds,
        alt_frame=alt_frame,
        altitudes=altitudes,
    )


def write_mission_file(
    path: str | Path, mission: Mission, layout: int, home_alt: float = 0.0, fence: Geofence | None = None
) -> None:
    """``.plan`` (with the fence's geoFence) or ``.waypoints`` by the file's extension."""
    if str(path).endswith(".waypoints"):
        write_waypoints(path, mission, home_alt)
    elif fence is None:
        write_plan(path, mission, layout, home_alt)
    else:
        doc = plan_document(mission, layout, home_alt)
        doc["geoFence"] = fence.plan_section()
        Path(path).write_text(json.dumps(doc, indent=4) + "\n")


def start_from_home(home: Home, city: Any, default_alt: float, warn: Say | None = None) -> list[float]:
    """Where a plan from the vehicle's home starts: its lat/lon, at the file's start altitude
    (else ``default_alt``); warns when the file's own start point is more than 5 m away."""
    import math

    from geo import LocalFrame

    start = getattr(city, "start", None)
    alt = start.alt if start is not None and start.alt is not None else default_alt
    if start is not None:
        e, n, _ = LocalFrame(home.lat, home.lon).to_enu([[start.lat, start.lon, 0.0]])[0]
        if math.hypot(e, n) > 5.0 and warn is not None:
            warn(f"the file's start point is {math.hypot(e, n):.0f} m from the vehicle's home; planning from home")
    return [home.lat, home.lon, float(alt)]


def _mission_step(record: WorkflowRecord, progress: ProgressFn | None) -> int:
    """Build the mission, write its files, and upload it if there is a vehicle; returns the exit code."""
    options, result = record.options, record.result
    stops = corner_stops_step(record)
    home_amsl = altitude_frame_step(record)
    try:
        mission = mission_for(
            result, options.end, options.acceptance_radius, options.speed, stops, options.alt_frame, home_amsl
        )
    except MissionError as exc:
        return record.fail(BadInput(f"mission: {exc}"))
    record.mission = mission
    record.doc["mission"] = {"end": options.end, "items": [asdict(it) for it in mission.items]}
    outside = fence_step(record) if options.fence else []
    autopilot = AUTOPILOTS[options.autopilot]
    layout = autopilot if autopilot is not None else Autopilot.PX4
    for path in (options.plan_out, options.waypoints_out):
        if path:
            write_mission_file(path, mission, layout, record.vehicle.home_alt, record.fence)
    if options.volumes_out:
        _write_volumes(record, options.volumes_out)
    code = refuse_fence(record, outside) if outside else ExitCode.OK
    if not record.vehicle.has_vehicle:
        for flag, wanted in (("--set-wp-radius", options.set_wp_radius), ("--fence-enable", options.fence_enable)):
            if wanted:  # never silently ignored
                return max(code, record.fail(BadInput(f"{flag} needs --upload to an ArduPilot or PX4 vehicle")))
        return code
    if code != ExitCode.OK and not options.force:
        return code
    if not result.ok and not options.force:
        return record.fail(
            Infeasible("not uploaded: the mission violates its constraints (above); --force uploads it anyway")
        )
    if not result.ok:
        record.warn("uploading a mission that violates its constraints (--force)")
    return max(code, _upload_step(record, mission, autopilot, progress))


def _upload_step(record: WorkflowRecord, mission: Mission, autopilot: int | None, progress: ProgressFn | None) -> int:
    options = record.options
    report: UploadReport | None = None
    try:
        session = record.vehicle.session()
        record.vehicle.learn_home_alt()
        if options.set_wp_radius and (code := set_wp_radius(record)) != ExitCode.OK:
            return code
        report = upload_mission(
            session,
            mission,
            autopilot=autopilot,
            home_alt_amsl=record.vehicle.home_alt,
            settings=options.settings,
            progress=progress,
            warn=record.warn,
        )
    except UploadFailed as exc:
        report = exc.report
        return record.fail(exc)
    except MissionPlanError as exc:
        return record.fail(exc)
    finally:
        if report is not None:
            record.doc["upload"] = report.to_dict()
            record.upload = report
    record.say(format_upload(report))
    return fence_upload_step(record, progress) if record.fence is not None else ExitCode.OK


def _write_volumes(record: WorkflowRecord, path: str) -> None:
    corners = [int(i) for i in record.doc.get("corners", {}).get("stops", [])]
    doc = mission_volumes(record.result, record.options, record.vehicle.dialect(), corners)
    Path(path).write_text(dumps(doc) + "\n")


def mission_volumes(
    result: PlanResult, options: MissionOptions, dialect: str | None, corner_stops: Sequence[int] = ()
) -> dict[str, Any]:
    """The operational volumes (``--volumes-out``), timed by the mission's own timing (climb,
    accelerations, corner stops and holds, the autopilot's limits) and widened by its uncertainty."""
    from missionplan.safety.volumes import operational_volumes
    from missionplan.traffic.timing import Kinematics, timeline

    holds = {i: CORNER_HOLD_S for i in corner_stops} | {i: GOAL_HOLD_S for i in result.stops}
    speed = options.speed or CRUISE_MPS
    when = timeline(result, Kinematics.of(dialect, speed), stops=sorted(holds), holds=holds)
    return operational_volumes(result, speed, options.fence_width, holds=holds, timeline=when)


__all__ = [
    "GOAL_HOLD_S",
    "MissionOptions",
    "MissionOutcome",
    "check_failsafe",
    "mission_for",
    "mission_volumes",
    "run_mission",
    "start_from_home",
    "write_mission_file",
]

"""The workflow's vehicle steps: the failsafe-RTL check and the parameters and fence that go with it.

``sequence.run_mission`` calls these in the CLI's order. Each says what it did through the run
(``WorkflowRecord.say``, ``WorkflowRecord.warn``), records it in the ``--json`` document, and returns an exit code; a
parameter is only ever changed when its option asks for it, and always read back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from missionplan.errors import BadInput, ExitCode, Infeasible, MissionPlanError
from missionplan.mission import autopilots
from missionplan.mission.autopilots import MAV_TYPE_QUADROTOR, fence_params, wp_radius_param
from missionplan.mission.items import Autopilot
from missionplan.workflow.options import MissionOptions

if TYPE_CHECKING:
    from missionplan.mission.items import Mission
    from missionplan.planning.pipeline import PlanResult
    from missionplan.safety.geofence import Geofence
    from missionplan.safety.rtl import RTLCheck
    from missionplan.vehicle.link import Home
    from missionplan.vehicle.protocol.common import ProgressFn
    from missionplan.vehicle.session import Session
    from missionplan.vehicle.verified_upload import UploadReport

Say = Callable[[str], None]


class ParamNotSet(MissionPlanError):
    """A parameter reads back other than it was set to."""

    exit_code = ExitCode.UPLOAD_FAILED


class VehicleAccess:
    """The vehicle of one record: a ``Session``, or a function that opens one when a step first needs it."""

    def __init__(
        self,
        vehicle: Session | Callable[[], Session] | None,
        autopilot: str,
        home: Home | None,
        warn: Say | None = None,
    ) -> None:
        self._given = vehicle
        self._session: Session | None = None
        self.option = autopilot  # --autopilot: auto, px4, ardupilot, generic
        self.home = home
        self.home_alt = home.alt_amsl if home is not None else 0.0  # AMSL, for ArduPilot's seq 0 and the files
        self.warn = warn

    @property
    def has_vehicle(self) -> bool:
        return self._given is not None

    def session(self) -> Session:
        if self._session is None:
            if self._given is None:
                raise BadInput("no vehicle: give --upload URL")
            opener = self._given
            self._session = opener() if callable(opener) else opener
        return self._session

    def autopilot(self) -> int | None:
        """MAV_AUTOPILOT: from --autopilot, else the vehicle's HEARTBEAT when there is one."""
        chosen = autopilots.OPTIONS[self.option]
        if chosen is None and self.has_vehicle:
            chosen = int(self.session().vehicle.autopilot)
        return chosen

    def dialect(self) -> str | None:
        return autopilots.dialect(self.autopilot())

    def vehicle_type(self) -> int | None:
        return int(self.session().vehicle.vehicle_type) if self.has_vehicle else None

    def read_param(self, name: str) -> float | None:
        return self.session().read_param(name)

    def set_param(self, name: str, value: float) -> float:
        return float(self.session().set_param(name, value))

    def learn_home_alt(self) -> None:
        """The home altitude for ArduPilot's seq-0 item, when the plan did not start from the vehicle's home."""
        if self.home is not None:
            return
        try:
            self.home = self.session().read_home(3.0, self.warn)
            self.home_alt = self.home.alt_amsl
        except MissionPlanError:
            self.home_alt = 0.0


@dataclass
class WorkflowRecord:
    """One run of the workflow: what it says, the document it fills, and the first error."""

    result: PlanResult
    vehicle: VehicleAccess
    options: MissionOptions
    doc: dict[str, Any]
    on_say: Say | None = None
    on_warn: Say | None = None
    on_error: Say | None = None
    lines: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    first_error: MissionPlanError | None = None
    rtl: RTLCheck | None = None
    fence: Geofence | None = None
    mission: Mission | None = None
    upload: UploadReport | None = None

    def say(self, text: str) -> None:
        self.lines.append(text)
        if self.on_say is not None:
            self.on_say(text)

    def warn(self, text: str) -> None:
        if self.on_warn is not None:
            self.on_warn(text)

    def fail(self, exc: MissionPlanError) -> int:
        """Say the error (the CLI prints it as ``missionplan: error: ...``); returns its exit code."""
        self.errors.append(str(exc))
        if self.first_error is None:
            self.first_error = exc
        if self.on_error is not None:
            self.on_error(str(exc))
        return exc.exit_code


def failsafe_rtl_step(record: WorkflowRecord) -> int:
    """Would the autopilot's own RTL, started anywhere on the route, hit a building? Say so; fix it if asked."""
    from missionplan.planning.terrain import rtl_over_ground
    from missionplan.safety.rtl import (
        buildings_in_the_way,
        check_failsafe_rtl,
        return_altitude,
        rtl_path,
        zones_on_the_way_home,
    )

    result, options, vehicle = record.result, record.options, record.vehicle
    buildings, safety = result.buildings, result.params.safety_distance
    alt = return_altitude(vehicle.dialect(), options.rtl_alt, vehicle.read_param if vehicle.has_vehicle else None)
    check = check_failsafe_rtl(result.waypoints, buildings, alt.metres, safety, alt.source)
    check = rtl_over_ground(check, result.waypoints, result.terrain, safety)
    zones = result.airspace.obstacles.solids if result.airspace is not None else None
    if zones is not None and len(zones):
        crossed = zones_on_the_way_home(result.waypoints, zones, alt.metres, safety)
        needed = max([check.needed_alt_m, *(c.clear_above_m for c in crossed if c.clear_above_m is not None)])
        check = replace(check, zones=tuple(crossed), safe=check.safe and not crossed, needed_alt_m=needed)
    record.rtl = check
    record.doc["failsafe_rtl"] = check.to_dict()
    verdict = (
        "clears every building"
        if check.worst_clearance_m >= safety
        else (
            f"would pass {check.worst_clearance_m:.1f} m from {check.building} (from the route point at "
            f"{check.worst_point[0]:.0f} m E, {check.worst_point[1]:.0f} m N, {check.worst_point[2]:.0f} m up)"
        )
    )
    unclearable = [c.zone for c in check.zones if c.clear_above_m is None]
    safe_alt = (
        f"no return altitude clears {'; '.join(unclearable)}"
        if unclearable
        else f"a safe return altitude is {check.needed_alt_m:.0f} m"
    )
    record.say(
        f"\nfailsafe RTL at {alt.metres:g} m ({alt.source}): {verdict}; {safe_alt}"
        + "".join(f"\n  zone: {c.describe()}" for c in check.zones)
    )
    if options.end == "rtl-direct":
        way = rtl_path(result.goal, alt.metres)
        crossed_here = buildings_in_the_way(way, buildings, safety)
        if zones is not None and len(zones):
            crossed_here += [c.zone for c in zones_on_the_way_home(result.goal[None, :], zones, alt.metres, safety)]
        record.warn(
            "--end rtl-direct sends the autopilot's blind RTL: from the goal it climbs to "
            f"{alt.metres:g} m and flies straight home"
            + (f", through {'; '.join(crossed_here)}" if crossed_here else ", which clears the buildings today")
        )
    if options.set_rtl_alt and not check.safe and unclearable:
        return record.fail(
            Infeasible(f"--set-rtl-alt: {safe_alt}; plan the way home instead (--end home), which goes round it")
        )
    if options.set_rtl_alt and not check.safe:
        return _raise_rtl_alt(record, check.needed_alt_m, alt.param)
    return ExitCode.OK


def _raise_rtl_alt(record: WorkflowRecord, needed: float, param: tuple[str, float] | None) -> int:
    if param is None or not record.vehicle.has_vehicle:
        return record.fail(BadInput("--set-rtl-alt needs --upload to an ArduPilot or PX4 vehicle"))
    target = math.ceil(needed)
    ceiling = record.result.params.max_alt
    if target > ceiling:
        return record.fail(
            Infeasible(
                f"--set-rtl-alt: a safe return needs {target} m, above the {ceiling:g} m "
                "ceiling; plan the way home instead (--end home)"
            )
        )
    name, scale = param
    held = record.vehicle.set_param(name, target * scale)
    record.doc["failsafe_rtl"]["set_to_m"] = held / scale
    if abs(held / scale - target) > 0.01:
        return record.fail(ParamNotSet(f"{name} reads back {held:g}, not {target * scale:g}"))
    record.say(f"set {name} to {held:g} (read back): a failsafe RTL now returns at {target} m")
    return ExitCode.OK


def set_wp_radius(record: WorkflowRecord) -> int:
    """--set-wp-radius: the vehicle's own radius parameter to --acceptance-radius, set and read back."""
    autopilot = record.vehicle.session().vehicle.autopilot
    param = wp_radius_param(autopilot, record.vehicle.vehicle_type() or 0)
    if record.options.acceptance_radius is None or param is None:
        return record.fail(
            BadInput("--set-wp-radius needs --acceptance-radius and --upload to an ArduPilot or PX4 vehicle")
        )
    name, scale = param
    target = float(record.options.acceptance_radius) * scale
    held = record.vehicle.set_param(name, target)
    record.doc["wp_radius"] = {"param": name, "set_to_m": held / scale}
    if abs(held - target) > 1e-3 * max(1.0, target):
        return record.fail(ParamNotSet(f"{name} reads back {held:g}, not {target:g}"))
    record.say(f"set {name} to {held:g} (read back): waypoints are reached within {held / scale:g} m")
    return ExitCode.OK


def fence_step(record: WorkflowRecord) -> list[str]:
    """The fence the options ask for: the corridor around the route and the zones' exclusions, for
    the vehicle's storage, in the document and the report; returns where the route breaks it (it
    should not: said, and refused like a broken constraint). A width that leaves no room raises BadInput."""
    from missionplan.safety.fence import corridor_fence, fence_violations
    from missionplan.safety.geofence import Geofence
    from missionplan.safety.zone_fence import corridor_vertices, zone_fence, zone_fence_violations

    result, options = record.result, record.options
    autopilot, kind = record.vehicle.autopilot(), record.vehicle.vehicle_type() or MAV_TYPE_QUADROTOR
    found: list[str] = []
    zones = None
    if "zones" in options.fences:
        if result.airspace is None:
            raise BadInput("--fence zones needs --airspace: there are no zones to fence")
        zones = zone_fence(result, autopilot=autopilot, vehicle_type=kind, with_corridor="corridor" in options.fences)
        found += zone_fence_violations(zones, result)
        record.doc["zone_fence"] = {**zones.to_dict(), "violations": list(found)}
        record.say(
            f"\nfence (zones): {len(zones.exclusions)} exclusion(s), {zones.cost} of {zones.limit} slots; held in "
            "2-D (each zone's whole column, not its floor or ceiling)"
            + "".join(
                f"\n  {e.zone}: {'circle' if e.circle else f'{len(e.polygon_lla)} vertices'}" for e in zones.exclusions
            )
            + "".join(f"\n  not uploaded: {why}" for why in zones.skipped)
        )
    corridor = None
    if "corridor" in options.fences:
        room = corridor_vertices(zones) if zones is not None and zones.exclusions else None
        corridor = corridor_fence(
            result,
            options.fence_width,
            room,
            autopilot=autopilot,
            vehicle_type=kind,
            direct_return=options.end == "rtl-direct",
        )
        outside = fence_violations(corridor, result)
        found += outside
        record.doc["fence"] = {**corridor.to_dict(), "violations": outside}
        record.say(
            f"\nfence (corridor): {corridor.vertices} vertices (limit {corridor.vertex_limit}), {corridor.width_m:g} m "
            f"to each side of the route, ceiling {corridor.ceiling_m:g} m above home"
            + "".join(f"\n  note: {n}" for n in corridor.notes)
        )
    record.fence = Geofence(corridor, zones, float(result.params.max_alt))
    return found


def fence_upload_step(record: WorkflowRecord, progress: ProgressFn | None) -> int:
    """After the mission: the fence, read back and compared; ``fence_enable`` switches it on."""
    from missionplan.vehicle.fence_upload import FenceUploadFailed, breach_action_warning, upload_fence

    assert record.fence is not None
    if record.fence.empty:
        record.say("  no fence to upload: no zone could be fenced (see above)")
        return ExitCode.OK
    session = record.vehicle.session()
    layout = autopilots.OPTIONS[record.options.autopilot]
    # the vehicle layer takes mission items, never geometry: the fence is laid out here
    items = record.fence.items(layout if layout is not None else int(session.vehicle.autopilot))
    try:
        report = upload_fence(session, items, layout, record.options.settings, progress)
    except FenceUploadFailed as exc:
        record.doc["fence_upload"] = exc.report.to_dict()
        return record.fail(exc)
    record.doc["fence_upload"] = report.to_dict()
    record.say(f"  fence read back and compared: {report.vehicle_holds}")
    autopilot = layout if layout is not None else int(session.vehicle.autopilot)
    kind = int(session.vehicle.vehicle_type)
    held: dict[str, float] = {}
    if record.options.fence_enable and (code := _enable_fence(record, autopilot, kind, held)) != ExitCode.OK:
        return code
    names = fence_params(autopilot)
    action = names.action if names is not None else None
    if action is not None and action not in held and (value := session.read_param(action)) is not None:
        held[action] = value
    warning = breach_action_warning(autopilot, held, kind)
    if warning is not None:
        record.warn(warning)
    if not record.options.fence_enable and names is not None and names.enable is not None:
        record.say(f"  the fence is not switched on: {names.enable} is as it was (--fence-enable sets it)")
    return ExitCode.OK


def _enable_fence(record: WorkflowRecord, autopilot: int, kind: int, held: dict[str, float]) -> int:
    from missionplan.vehicle.fence_upload import fence_parameters

    assert record.fence is not None
    wanted = fence_parameters(autopilot, record.fence.ceiling_m, vehicle_type=kind)
    if not wanted:
        return record.fail(BadInput("--fence-enable needs an ArduPilot or PX4 vehicle"))
    for name, value in wanted:
        held[name] = record.vehicle.set_param(name, value)
        record.doc["fence_params"] = dict(held)
        if abs(held[name] - value) > 1e-3 * max(1.0, abs(value)):
            return record.fail(ParamNotSet(f"{name} reads back {held[name]:g}, not {value:g}"))
    record.say("  fence switched on: " + ", ".join(f"{n} {v:g}" for n, v in held.items()) + " (set and read back)")
    return ExitCode.OK


def refuse_fence(record: WorkflowRecord, found: list[str]) -> int:
    """The route leaves its own fence: an error without a vehicle, a refusal (unless forced) with one."""
    shown = "; ".join(found[:3]) + (" ..." if len(found) > 3 else "")
    if not record.vehicle.has_vehicle:
        return record.fail(Infeasible(f"the route breaks its own fence: {shown}"))
    if record.options.force:
        record.warn(f"uploading a route that breaks its own fence (--force): {shown}")
        return ExitCode.INFEASIBLE
    return record.fail(Infeasible(f"not uploaded: the route breaks its own fence: {shown}; --force uploads it anyway"))


__all__ = [
    "ParamNotSet",
    "VehicleAccess",
    "WorkflowRecord",
    "failsafe_rtl_step",
    "fence_step",
    "fence_upload_step",
    "refuse_fence",
    "set_wp_radius",
]


# What each autopilot flies when nothing else says: ArduCopter's WPNAV_RADIUS default (200 cm,
# AC_WPNav.cpp) and PX4's NAV_ACC_RAD for multicopters (navigator_params.c says 10 m, but
# ROMFS/px4fmu_common/init.d/rc.mc_defaults sets 2 m on every multicopter airframe)
DEFAULT_WP_RADIUS = {int(Autopilot.ARDUPILOTMEGA): 2.0, int(Autopilot.PX4): 2.0}
CORNER_HOLD_S = 1.0  # the shortest hold ArduPilot stores (whole seconds): a stop, no hover
CORNER_TRACKING_M = 0.3  # a position controller's error about its turn (the emulator's PX4 model: 0.13 m)


def flown_radius(record: WorkflowRecord) -> tuple[float, str]:
    """The acceptance radius the vehicle will fly at each waypoint, and where that comes from.

    PX4 multicopters fly the item's radius, else NAV_ACC_RAD; ArduCopter always flies WPNAV_RADIUS
    (it does not store the item's). The parameter is read when there is a vehicle, else the
    autopilot's default is taken; with no autopilot known, the largest of what either would fly.
    """
    item = record.options.acceptance_radius
    autopilot = record.vehicle.autopilot()
    if autopilot == Autopilot.PX4 and item:
        return float(item), "the waypoints' radius (--acceptance-radius)"
    if autopilot == Autopilot.ARDUPILOTMEGA and item and record.options.set_wp_radius:
        return float(item), "--set-wp-radius"
    if autopilot not in DEFAULT_WP_RADIUS:
        radius = max([item or 0.0, *DEFAULT_WP_RADIUS.values()])
        return radius, "the largest either autopilot would fly (autopilot unknown: give --autopilot)"
    param = wp_radius_param(autopilot, record.vehicle.vehicle_type() or MAV_TYPE_QUADROTOR)
    name, scale = param if param is not None else ("", 1.0)
    if record.vehicle.has_vehicle and name and (held := record.vehicle.read_param(name)) is not None and held > 0:
        return held / scale, f"{name} read from the vehicle"
    return DEFAULT_WP_RADIUS[autopilot], f"{autopilots.label(autopilot)}'s default {name}"


def corner_stops_step(record: WorkflowRecord) -> list[int]:
    """The waypoints the vehicle must stop at, so that no corner it cuts at its radius comes
    nearer a building than the safety distance; recorded in the document and said."""
    from missionplan.safety.corners import corners_to_stop

    result = record.result
    radius, source = flown_radius(record)
    # the hull holds the turn; the controller's error on top of it comes out of the tracking margin
    needed = result.params.safety_distance + min(result.params.tracking_margin, CORNER_TRACKING_M)
    ground = result.terrain.ground if result.terrain is not None else None
    check = corners_to_stop(
        result.waypoints, radius, source, result.buildings, needed, result.stops, record.vehicle.dialect(), ground
    )
    record.doc["corners"] = check.to_dict()
    legs = np.linalg.norm(np.diff(result.waypoints, axis=0), axis=1)
    if radius > result.params.min_leg and (short := np.flatnonzero(legs < radius)).size:
        listed = ", ".join(f"{i}-{i + 1} ({legs[i]:.1f} m)" for i in short[:5]) + (" ..." if len(short) > 5 else "")
        record.warn(
            f"leg(s) {listed} are shorter than the {radius:g} m acceptance radius ({source}) the plan did not "
            f"know of (it kept legs of {result.params.min_leg:g} m and more): plan with --acceptance-radius "
            f"{radius:g}"
        )
    if check.stops:
        listed = ", ".join(str(i) for i in check.stops)
        record.say(
            f"corners: at a {radius:g} m acceptance radius ({source}) the vehicle would cut waypoint(s) "
            f"{listed} within {check.needed_m:g} m (the safety distance and a tracking allowance); it stops there "
            f"({CORNER_HOLD_S:g} s hold)"
        )
    return list(check.stops)


def altitude_frame_step(record: WorkflowRecord) -> float | None:
    """Home's ground above mean sea level, for the amsl frame and the report: the vehicle's home
    when there is a vehicle (what it flies relative altitudes from), else the DEM's; refuses the
    terrain frame on PX4, which does not fly it."""
    options, terrain = record.options, record.result.terrain
    if options.alt_frame == "terrain":
        autopilot = record.vehicle.autopilot()
        if autopilot == Autopilot.PX4:
            raise BadInput("--alt-frame terrain: PX4 does not fly GLOBAL_TERRAIN_ALT items; use relative or amsl")
        if autopilot is None:
            record.warn(
                "--alt-frame terrain: only ArduPilot flies GLOBAL_TERRAIN_ALT items (PX4 does not), and only "
                "with its own terrain data loaded"
            )
    if record.vehicle.has_vehicle and options.alt_frame == "amsl":
        record.vehicle.learn_home_alt()
        if record.vehicle.home is None:  # never guess a sea-level altitude
            if terrain is None:
                raise BadInput(
                    "--alt-frame amsl: the vehicle did not say where its home is (HOME_POSITION); "
                    "give --dem or use the relative frame"
                )
            record.warn("--alt-frame amsl: the vehicle did not send its home; altitudes follow the DEM's ground")
            return terrain.home_amsl
        home = record.vehicle.home_alt
        if terrain is not None and abs(home - terrain.home_amsl) > 10.0:
            record.warn(
                f"the vehicle's home is {home:.1f} m above sea level, the DEM says {terrain.home_amsl:.1f} m: "
                "amsl altitudes follow the vehicle's (check the DEM's datum and --geoid-offset)"
            )
        return home
    return terrain.home_amsl if terrain is not None else None

"""The human-readable plan report printed by the CLI."""

from __future__ import annotations

from missionplan.planning.pipeline import PlanResult
from missionplan.planning.terrain import altitudes
from missionplan.planning.terrain import describe as describe_ground
from missionplan.vehicle.verified_upload import UploadReport


def format_report(result: PlanResult) -> str:
    m = result.metrics
    info = result.map_info
    load = result.city.report
    p = result.params
    nx, ny, nz = info.shape
    how = "chosen automatically" if info.resolution_chosen else "as given"
    stats = result.planner_stats
    nearest = "ground" if result.ground_clearance.distance < result.clearance.distance else "buildings"
    if result.airspace is not None and result.airspace.clearance.distance < min(
        result.clearance.distance, result.ground_clearance.distance
    ):
        nearest = f"zone {result.airspace.nearest}"
    limits = "AGL" if result.terrain is not None else "above home"
    lines = [
        f"missionplan: {result.algorithm} over {result.city.source}",
        f"  buildings   {load.buildings} used of {load.features} features"
        + (
            f" ({load.file_format}: {load.read:,} read around the route, {load.read_s:.2f} s)"
            if load.region is not None
            else ("" if load.file_format == "GeoJSON" else f" ({load.file_format})")
        )
        + (f", {load.skipped_non_polygon} non-polygon skipped" if load.skipped_non_polygon else "")
        + (f", {len(load.rejected)} rejected" if load.rejected else "")
        + (f", {len(load.repaired)} repaired" if load.repaired else "")
        + (f", {len(load.height_unreadable)} with unreadable heights (kept)" if load.height_unreadable else "")
        + (f", {len(load.parts_used)} drawn by their parts" if load.parts_used else ""),
        *(f"  input       {note}" for note in load.notes),
        f"  frame       aeqd centred on home {result.frame.lat0:.7f}, {result.frame.lon0:.7f}; altitudes above home",
        f"  ground      {describe_ground(result.terrain).removeprefix('ground ')}",
        f"  map         {nx} x {ny} x {nz} voxels at {info.resolution:g} m ({how}), "
        f"{info.region.width:.0f} m x {info.region.height:.0f} m x {p.max_alt:g} m, built in {info.build_time_s:.2f} s",
        f"  planner     {_stats(stats)}",
        "",
        "metrics (pruned path)",
        f"  path length          {m.path_length_m:10.1f} m",
        f"  turning-angle sum    {m.turn_sum_rad:10.3f} rad over {m.turn_count} turn(s)",
        f"  smallest interior    {m.min_interior_angle_deg:10.1f} deg (limit {p.min_turn_angle:g})",
        f"  planning time        {m.planning_time_s:10.3f} s",
        f"  min clearance        {m.min_clearance_m:10.2f} m to the {nearest} (exact geometry): "
        f"safety {p.safety_distance:g} m + tracking margin {p.tracking_margin:g} m; "
        f"{m.min_clearance_m - p.safety_distance:.2f} m left for the vehicle's tracking error",
        f"  waypoints            {m.waypoint_count:10d}"
        + (f" ({result.merged_legs} leg(s) under {p.min_leg:g} m merged)" if result.merged_legs else ""),
        f"  max altitude         {m.max_altitude_m:10.1f} m above home (limits {p.min_alt:g}-{p.max_alt:g} m {limits})",
        "",
    ]
    if result.ok:
        lines.append(
            f"constraints: OK (turn >= {p.min_turn_angle:g} deg, range <= {p.max_range:g} m, altitude, clearance)"
        )
    else:
        lines.append("constraints: VIOLATED, the mission is infeasible:")
        lines += [f"  - {v}" for v in result.violations]
    if result.airspace is not None:
        lines += ["", *_airspace_lines(result)]
    if result.short_legs:
        lines += ["", f"short legs kept (under the {p.min_leg:g} m acceptance radius; the path needs them)"]
        lines += [f"  - leg {s.leg}-{s.leg + 1}, {s.length_m:.2f} m: {s.reason}" for s in result.short_legs]
    if result.warnings:
        lines += ["", "warnings"] + [f"  - {w}" for w in result.warnings]
    if result.terrain is None:
        lines += ["", "waypoints (lat, lon, alt above home; e, n, u in metres)"]
        for i, (g, e) in enumerate(zip(result.waypoints_lla, result.waypoints, strict=False)):
            lines.append(f"  {i:3d}  {g[0]:12.7f} {g[1]:12.7f} {g[2]:7.1f}   {e[0]:9.1f} {e[1]:9.1f} {e[2]:7.1f}")
    else:
        amsl, agl = altitudes(result.waypoints, result.terrain)
        lines += [
            "",
            "waypoints (lat, lon; altitude above home, above mean sea level, above the ground; e, n in metres)",
        ]
        for i, (g, e, h, a) in enumerate(zip(result.waypoints_lla, result.waypoints, amsl, agl, strict=False)):
            lines.append(
                f"  {i:3d}  {g[0]:12.7f} {g[1]:12.7f}  {g[2]:7.1f} {h:8.1f} {a:7.1f}   {e[0]:9.1f} {e[1]:9.1f}"
            )
    if load.rejected:
        lines += ["", "rejected features"] + [f"  feature {i}: {why}" for i, why in load.rejected[:20]]
        if len(load.rejected) > 20:
            lines.append(f"  ... and {len(load.rejected) - 20} more (all in --json)")
    if load.repaired:
        lines += ["", "repaired features"] + [f"  feature {i}: {why}" for i, why in load.repaired[:20]]
    if load.height_unreadable:
        unreadable = load.height_unreadable
        lines += ["", f"unreadable heights: {len(unreadable)} building(s) kept at a conservative height"]
        lines += [f"  feature {i}: {why}" for i, why, _, _ in unreadable[:20]]
        if len(unreadable) > 20:
            lines.append(f"  ... and {len(unreadable) - 20} more (all in --json)")
    if load.ignored_members:
        lines += ["", "ignored GeometryCollection members"]
        lines += [f"  feature {i}: {why}" for i, why in load.ignored_members[:20]]
        if len(load.ignored_members) > 20:
            lines.append(f"  ... and {len(load.ignored_members) - 20} more (all in --json)")
    return "\n".join(lines)


def _airspace_lines(result: PlanResult) -> list[str]:
    """Each zone near the route with what the route did there; the malformed ones by file and index."""
    use = result.airspace
    assert use is not None
    w = use.window
    lines = [
        f"airspace: {len(use.near)} zone(s) near the route, {use.elsewhere} elsewhere; flight window "
        f"{w.depart:%Y-%m-%d %H:%M:%S} to {w.until:%Y-%m-%d %H:%M:%S} UTC (the longest route at {w.speed:g} m/s)"
        + (f"; authorised {', '.join(use.authorised)}" if use.authorised else "")
    ]
    if use.nearest is not None:
        lines.append(f"  nearest kept-out zone: {use.nearest}, {use.clearance.distance:.2f} m (exact solid)")
    for v in use.verdicts:
        far = "" if v.distance_m is None or v.distance_m == float("inf") else f", {v.distance_m:.1f} m"
        lines.append(f"  {v.status:<15} {v.zone.describe()}{far}")
    lines += [f"  malformed: {m}" for m in use.malformed[:20]]
    if len(use.malformed) > 20:
        lines.append(f"  ... and {len(use.malformed) - 20} more malformed (all in --json)")
    return lines


def _stats(stats: dict[str, float | int | str]) -> str:
    parts = []
    for key, value in stats.items():
        unit = " m" if key.endswith("_m") else ""
        name = key.removesuffix("_m").replace("_", " ")
        if isinstance(value, float):
            parts.append(f"{name} {value:.1f}{unit}")
        elif isinstance(value, int):
            parts.append(f"{name} {value:,}{unit}")
        else:
            parts.append(f"{name} {value}")
    return ", ".join(parts)


def format_upload(report: UploadReport) -> str:
    lines = [
        "",
        f"upload ({report.backend}) to {report.autopilot} system {report.system_id} on {report.url}",
        f"  sent {report.items_sent} items in {report.seconds:.2f} s ({report.resends} resends)"
        + (f", plan id {report.opaque_id}" if report.opaque_id else ""),
        f"  read back and compared: {report.vehicle_holds}" if report.verified else f"  {report.vehicle_holds}",
    ]
    lines += [f"  note: {n}" for n in report.notes]
    lines += [f"  vehicle said: {t}" for t in report.vehicle_said]
    return "\n".join(lines)

"""The planning pipeline, one direction: city → frame → voxel map → planner → waypoints → checks.

``plan()`` is the Python API that the CLI and ground-station scripts share.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from geo.airspace.solids import Heights, with_zones
from geo.city import Buildings, City, GeoJSONError, LonLatBox, load_city
from geo.city.heights import HeightRules
from geo.clearance import Clearance, path_clearance, point_clearance
from geo.frame import LocalFrame
from geo.terrain.dem import Terrain
from geo.voxels import Region, build_voxel_map, choose_resolution
from missionplan.errors import BadInput, Infeasible, NoPath
from missionplan.planners import NoPathFound, Progress, foreign_options, make_planner
from missionplan.planning.airspace import (
    AirspaceInput,
    AirspaceUse,
    flight_window,
    judge_route,
    load_airspace,
    zones_for,
)
from missionplan.planning.airspace import violations as airspace_violations
from missionplan.planning.constraints import post_process, violations
from missionplan.planning.endpoints import (
    LatLonAlt,
    check_cell_free,
    check_end_point,
    covered_region,
    describe_region,
    end_point,
    ground_column_violations,
    mission_region,
    outside_data,
    reading_region,
)
from missionplan.planning.metrics import Metrics, compute_metrics
from missionplan.planning.params import PlanParams as PlanParams  # the API has it here too
from missionplan.planning.params import with_overrides
from missionplan.planning.short_legs import LegCheck, ShortLeg, map_and_clearance, merge_short_legs
from missionplan.planning.terrain import (
    GroundClearance,
    agl_violations,
    altitudes,
    ground_at,
    ground_clearance,
    load_terrain,
    on_the_ground,
)
from missionplan.planning.terrain import describe as describe_ground

FloatArray = npt.NDArray[np.float64]


@dataclass
class MapInfo:
    resolution: float
    resolution_chosen: bool  # True when picked automatically
    shape: tuple[int, int, int]
    region: Region
    build_time_s: float


@dataclass
class PlanResult:
    algorithm: str
    params: PlanParams
    frame: LocalFrame
    start: FloatArray  # ENU
    goal: FloatArray
    waypoints: FloatArray  # (N, 3) ENU, start and goal included
    raw_path: FloatArray  # the planner's own path, before pruning
    metrics: Metrics
    raw_metrics: Metrics  # of the planner's own path, before pruning (clearance not measured: NaN)
    clearance: Clearance
    violations: list[str]
    planner_stats: dict[str, float | int | str]
    map_info: MapInfo
    city: City
    buildings: Buildings  # the city's buildings in this plan's frame (metres)
    stops: list[int] = field(default_factory=list)  # waypoint indices where the vehicle holds (round trip: the goal)
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)  # things the operator should know, e.g. the data's edge
    terrain: Terrain | None = None  # the DEM's ground in this plan's frame; None: flat at home's level
    ground_clearance: GroundClearance = field(default_factory=lambda: GroundClearance(math.inf, -1))
    short_legs: list[ShortLeg] = field(default_factory=list)  # legs kept under params.min_leg, each with why
    merged_legs: int = 0  # legs under params.min_leg merged away (two waypoints replaced by one)
    airspace: AirspaceUse | None = None  # the UAS zones near the route and what it did with each
    obstacles: Buildings | None = None  # the buildings and the zones kept out of, as the checks take them

    @property
    def solids(self) -> Buildings:
        """Everything the route keeps the clearance from: the buildings, and the zones it avoids."""
        return self.obstacles if self.obstacles is not None else self.buildings

    @property
    def ok(self) -> bool:
        return not self.violations

    @property
    def min_clearance(self) -> float:
        """The route's smallest distance to a building, a zone it keeps out of or (with a DEM) the ground."""
        zone = self.airspace.clearance.distance if self.airspace is not None else math.inf
        return min(self.clearance.distance, self.ground_clearance.distance, zone)

    @property
    def waypoints_lla(self) -> FloatArray:
        """(N, 3) lat, lon, altitude above home."""
        return self.frame.to_lla(self.waypoints)

    def to_dict(self) -> dict[str, Any]:
        lla = self.waypoints_lla
        start_lla, goal_lla = self.frame.to_lla(np.vstack([self.start, self.goal]))
        building = self.clearance.building
        amsl, agl = altitudes(self.waypoints, self.terrain)
        ground_nearer = self.ground_clearance.distance < self.clearance.distance
        zone = self.airspace.clearance if self.airspace is not None else Clearance(math.inf, -1, -1)
        nearest = "ground" if ground_nearer else "building"
        if zone.distance < min(self.clearance.distance, self.ground_clearance.distance):
            nearest = "zone"
        segment = {"ground": self.ground_clearance.segment, "zone": zone.segment}.get(nearest, self.clearance.segment)
        return {
            "algorithm": self.algorithm,
            "params": self.params.as_dict(),
            "frame": {
                "origin": {"lat": self.frame.lat0, "lon": self.frame.lon0},
                "horizontal": self.frame.proj_string,
                "vertical": "metres above home's ground (MAVLink relative altitude)",
                "axes": "e = east, n = north, u = up, metres",
                "ground": describe_ground(self.terrain),
            },
            "start": _point_dict(start_lla, self.start),
            "goal": _point_dict(goal_lla, self.goal),
            "metrics": self.metrics.to_dict(),
            "raw_path_metrics": self.raw_metrics.to_dict(),
            "constraints": {"ok": self.ok, "violations": list(self.violations)},
            "waypoints": [
                {**_point_dict(g, e), "amsl": None if math.isnan(h) else round(float(h), 3), "agl": round(float(a), 3)}
                for g, e, h, a in zip(lla, self.waypoints, amsl, agl, strict=False)
            ],
            "clearance": {
                "min_m": round(self.min_clearance, 6),
                "nearest": nearest,
                "nearest_building": self.city.buildings.describe(building) if building >= 0 else None,
                "building_m": round(self.clearance.distance, 6),
                # with a DEM: None when the route stays farther than the clearance + 10 m everywhere
                "ground_m": None
                if not math.isfinite(self.ground_clearance.distance)
                else round(self.ground_clearance.distance, 6),
                "segment": segment,
                "safety_distance_m": self.params.safety_distance,
                "tracking_margin_m": self.params.tracking_margin,
                "left_for_tracking_m": round(self.min_clearance - self.params.safety_distance, 6),
            },
            "airspace": self.airspace.to_dict() if self.airspace is not None else None,
            "stops": list(self.stops),
            "min_leg_m": self.params.min_leg,
            "merged_short_legs": self.merged_legs,
            "short_legs": [leg.to_dict() for leg in self.short_legs],
            "warnings": list(self.warnings),
            "planner": dict(self.planner_stats),
            "map": {
                "resolution_m": self.map_info.resolution,
                "resolution_chosen_automatically": self.map_info.resolution_chosen,
                "shape": list(self.map_info.shape),
                "voxels": int(np.prod(self.map_info.shape)),
                "region_enu": asdict(self.map_info.region),
                "build_time_s": round(self.map_info.build_time_s, 6),
            },
            "input": {"source": self.city.source, **self.city.report.to_dict()},
            "timings_s": {k: round(v, 6) for k, v in self.timings.items()},
        }


def _point_dict(lla: FloatArray, enu: FloatArray) -> dict[str, float]:
    return {
        "lat": round(float(lla[0]), 9),
        "lon": round(float(lla[1]), 9),
        "alt": round(float(lla[2]), 3),
        "e": round(float(enu[0]), 3),
        "n": round(float(enu[1]), 3),
        "u": round(float(enu[2]), 3),
    }


def load(
    city: str | os.PathLike[str] | Mapping[str, Any],
    meters_per_level: float = 3.0,
    default_height: float = 10.0,
    *,
    region: LonLatBox | None = None,
) -> City:
    """Read a city file (any format ``geo.city`` reads) once, to plan many missions over it (``plan(city,
    ...)``); with ``region`` (lon/lat box) only the buildings there. Errors are BadInput."""
    try:
        return load_city(city, HeightRules(meters_per_level, default_height), region=region)
    except GeoJSONError as exc:
        raise BadInput(str(exc)) from None


def plan(
    geojson: str | os.PathLike[str] | Mapping[str, Any] | City,
    start: LatLonAlt | Any | None = None,
    goal: LatLonAlt | None = None,
    algo: str = "astar",
    *,
    params: PlanParams | None = None,
    progress: Progress | None = None,
    airspace: AirspaceInput = None,
    **overrides: Any,
) -> PlanResult:
    """Plan a verified path over a city (a file in any format ``geo.city`` reads, a parsed GeoJSON dict, or a
    City from ``load``: that keeps the height rules it was read with). Given a file with both ``start`` and
    ``goal``, only the buildings around the mission's region are read (``endpoints.reading_region``).

    ``start`` and ``goal`` are (lat, lon) or (lat, lon, alt above home), and ``start`` may be a
    vehicle's ``Home`` (its lat/lon, at ``default_alt``); when omitted they
    come from Point features with ``"role": "start"`` / ``"goal"``. Keyword overrides
    set ``PlanParams`` fields or a planner's options (``planners.OPTIONS``), e.g.
    ``plan(city, s, g, resolution=2, max_range=400)`` or ``plan(city, s, g, "pso", particles=60)``.
    ``airspace`` is UAS zones to respect: a file (ED-269 or GeoJSON), several, or an ``Airspace``
    read once with ``load_airspace`` to plan many missions with.
    Raises ``BadInput`` (exit 2), ``NoPath`` (3) or ``Infeasible`` (4, when no path can
    be tried at all); a path that breaks a constraint comes back with ``result.ok`` False.
    """
    params = with_overrides(params, overrides)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if isinstance(geojson, City):
        city = geojson
    else:  # with both ends known, only the buildings the mission's map and checks can meet are read
        read = reading_region(start, goal, params) if start is not None and goal is not None else None
        city = load(geojson, params.meters_per_level, params.default_height, region=read)
    start_lla = end_point("start", start, city, params)
    goal_lla = end_point("goal", goal, city, params)
    frame = LocalFrame(start_lla[0], start_lla[1])
    buildings = city.buildings.projected(frame)
    s, g = frame.to_enu(np.vstack([start_lla, goal_lla]))
    covered = covered_region(city, frame)
    # the map's region, with the range's reach; beyond the data the ground is unknown and taken as
    # free, up to --margin from it (with a warning)
    m = params.margin
    reach = Region(covered.xmin - m, covered.ymin - m, covered.xmax + m, covered.ymax + m)
    region = mission_region(s, g, params).intersection(reach).including(np.vstack([s, g])[:, :2], pad=1.0)
    terrain = load_terrain(params.dem, frame, region, params.geoid_offset)
    grounds = ground_at(terrain, np.vstack([s, g]))
    if terrain is not None:  # altitudes of the start and goal are above their own ground
        s[2], g[2] = s[2] + grounds[0], g[2] + grounds[1]
        buildings = on_the_ground(buildings, terrain.ground)
    timings["load_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    zones = _airspace(load_airspace(airspace), frame, region, terrain, params)
    obstacles = buildings if zones is None else with_zones(buildings, zones.obstacles)
    if zones is not None:
        timings["airspace_s"] = time.perf_counter() - t0
        for name, p in (("start", s), ("goal", g)):
            _outside_zones(name, p, zones, params.clearance_needed)

    warnings: list[str] = []
    for name, p, under in (("start", s, grounds[0]), ("goal", g, grounds[1])):
        check_end_point(name, p, covered, buildings, params, warnings, float(under))
    straight = float(np.linalg.norm(g - s))
    if straight > params.max_range:
        raise Infeasible(
            f"range: the goal is {straight:.1f} m from the start in a straight line, "
            f"beyond the {params.max_range:g} m flight range"
        )

    t0 = time.perf_counter()
    ground = terrain.ground if terrain is not None else None
    try:
        resolution = params.resolution or choose_resolution(region, params.max_alt, params.column_budget, ground=ground)
        # zones that reach above the map are its ceiling where they are; the rest are solids as buildings are
        highest = params.max_alt + (float(ground.z.max()) if ground is not None else 0.0)
        below, overhangs = (buildings, None) if zones is None else zones.for_map(buildings, highest)
        space = build_voxel_map(
            below, region, resolution, params.clearance_needed, params.min_alt, params.max_alt, ground, overhangs
        )
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    map_info = MapInfo(resolution, params.resolution is None, space.shape, region, time.perf_counter() - t0)
    timings["map_s"] = map_info.build_time_s
    for name, p in (("start", s), ("goal", g)):
        check_cell_free(name, p, space)

    try:
        planner = make_planner(algo, **params.as_dict())
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    for flag in foreign_options(algo, params.planner_options):
        warnings.append(f"--{flag} does nothing for {algo} (another planner's option)")
    legs = [(s, g), (g, s)] if params.return_home else [(s, g)]
    raw_paths: list[FloatArray] = []
    paths: list[FloatArray] = []
    stats: dict[str, float | int | str] = {}
    planning_time = 0.0
    for a, b in legs:
        t0 = time.perf_counter()
        try:
            output = planner.solve(space, a, b, progress)
        except NoPathFound as exc:
            leg = "the way back: " if a is g else ""
            raise NoPath(f"no path: {leg}{exc} (map {describe_region(region)}; a larger --margin may help)") from None
        planning_time += time.perf_counter() - t0
        t0 = time.perf_counter()
        paths.append(post_process(output.path, space, params.min_turn_angle))
        timings["prune_s"] = timings.get("prune_s", 0.0) + time.perf_counter() - t0
        raw_paths.append(output.path)
        stats = stats or dict(output.stats)
    timings["plan_s"] = planning_time
    # a round trip stops at the goal (it holds there), so the reversal there is not a turn
    waypoints = np.vstack([paths[0], *(p[1:] for p in paths[1:])])
    stops = [len(paths[0]) - 1] if len(paths) > 1 else []
    # with a DEM the altitude limits hold above the ground all along the route (agl_violations)
    limits = params.limits if terrain is None else replace(params.limits, min_alt_m=-math.inf, max_alt_m=math.inf)
    t0 = time.perf_counter()
    checks = [map_and_clearance(space, obstacles, limits), *_ground_checks(terrain, params)]
    merged = merge_short_legs(waypoints, params.min_leg, checks, limits, stops)
    waypoints, stops = merged.waypoints, merged.stops
    timings["prune_s"] += time.perf_counter() - t0

    t0 = time.perf_counter()
    clearance = path_clearance(waypoints, buildings)
    on_ground = ground_clearance(waypoints, terrain, reach=params.clearance_needed + 10.0)
    nearest = min(clearance.distance, on_ground.distance)
    found = violations(waypoints, limits, clearance.distance, stops, round_trip=params.return_home)
    found += agl_violations(waypoints, terrain, params.min_alt, params.max_alt)
    if on_ground.distance < params.clearance_needed - 1e-9:
        found.append(
            f"clearance: the path passes {on_ground.distance:.2f} m from the ground (the DEM), closer than "
            f"the {params.clearance_needed:g} m it must keep"
        )
    if not space.path_free(waypoints):
        found.append("map: a waypoint leg crosses an occupied voxel")
    found += ground_column_violations(s, g, buildings, params.safety_distance, (grounds[0], grounds[1]))
    if zones is not None:
        judge_route(zones, waypoints, params.clearance_needed)
        found += airspace_violations(zones, params.clearance_needed)
        nearest = min(nearest, zones.clearance.distance)
        warnings += zones.notes
    timings["verify_s"] = time.perf_counter() - t0
    beyond = max(outside_data(covered, p) for p in waypoints)
    if beyond > 0.5:
        warnings.append(
            f"the path runs up to {beyond:.0f} m beyond the edge of the data ({city.source} ends there); "
            "buildings there are unknown and the map takes that ground as free"
        )

    raw = np.vstack([raw_paths[0], *(p[1:] for p in raw_paths[1:])])
    return PlanResult(
        algorithm=algo,
        params=params,
        frame=frame,
        start=s,
        goal=g,
        waypoints=waypoints,
        raw_path=raw,
        metrics=compute_metrics(waypoints, planning_time, nearest, stops),
        raw_metrics=compute_metrics(raw, planning_time, math.nan, [len(raw_paths[0]) - 1] if stops else []),
        clearance=clearance,
        violations=found,
        planner_stats=stats,
        map_info=map_info,
        city=city,
        buildings=buildings,
        stops=stops,
        timings=timings,
        warnings=warnings,
        terrain=terrain,
        ground_clearance=on_ground,
        short_legs=merged.kept,
        merged_legs=merged.merged,
        airspace=zones,
        obstacles=obstacles if zones is not None else None,
    )


def _airspace(
    airspace: Any, frame: LocalFrame, region: Region, terrain: Terrain | None, params: PlanParams
) -> AirspaceUse | None:
    """The zones near the map's region and what applies in the flight's window; None without zones."""
    if airspace is None:
        return None
    longest = params.max_range * (2 if params.return_home else 1)
    window = flight_window(params.depart, params.speed, longest)
    home_amsl = terrain.home_amsl if terrain is not None else params.home_amsl
    heights = Heights(home_amsl, params.geoid_height, terrain.ground if terrain is not None else None)
    return zones_for(airspace, frame, region, window, params.authorised, heights)


def _outside_zones(name: str, p: FloatArray, zones: AirspaceUse, needed: float) -> None:
    """A start or goal inside a zone the route must keep out of cannot be planned: say which zone."""
    if not len(zones.obstacles):
        return
    d, i = point_clearance(p, zones.obstacles.solids)
    if d[0] < needed:
        where = "is inside" if d[0] <= 0 else f"is {d[0]:.1f} m from"
        zone = zones.obstacles.zone(int(i[0]))
        hint = " (--authorised names a zone you may enter)" if zone.restriction == "REQ_AUTHORISATION" else ""
        raise Infeasible(f"{name} {where} {zone.describe()}, closer than the {needed:g} m to keep{hint}")


def _ground_checks(terrain: Terrain | None, params: PlanParams) -> list[LegCheck]:
    """With a DEM, a merge's new legs keep the clearance from the ground and the limits above it."""
    if terrain is None:
        return []

    def check(legs: FloatArray) -> str | None:
        for why in agl_violations(legs, terrain, params.min_alt, params.max_alt):
            return "merging would break the " + why
        near = ground_clearance(legs, terrain, reach=params.clearance_needed + 10.0)
        if near.distance < params.clearance_needed - 1e-9:
            return (
                f"merging would pass {near.distance:.2f} m from the ground (the DEM), closer than the "
                f"{params.clearance_needed:g} m the path keeps"
            )
        return None

    return [check]

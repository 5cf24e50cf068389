"""The planning pipeline, one direction: city → frame → voxel map → planner → waypoints → checks.

``plan()`` is the Python API that the CLI and ground-station scripts share.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.clearance import Clearance, path_clearance, point_clearance
from geo.frame import LocalFrame
from geo.geojson import Buildings, City, GeoJSONError, load_city
from geo.heights import HeightRules
from geo.voxels import DEFAULT_COLUMN_BUDGET, Region, VoxelMap, build_voxel_map, choose_resolution
from missionplan.constraints import Limits, shorten, violations
from missionplan.errors import BadInput, Infeasible, NoPath
from missionplan.metrics import Metrics, compute_metrics
from missionplan.planners import PSO, AStar, NoPathFound, Progress, RRTStar, foreign_options, make_planner

FloatArray = npt.NDArray[np.float64]
LatLonAlt = Sequence[float]


@dataclass(frozen=True)
class PlanParams:
    """Every knob of a plan, with the paper's values as defaults (DESIGN.md)."""

    resolution: float | None = None  # metres; None: finest of 1, 2, 4, ... m within the voxel budget
    safety_distance: float = 1.0
    tracking_margin: float = 1.5  # added to the inflation: vehicles cut corners by about this much
    return_home: bool = False  # plan the way back from the goal too (a round trip, landing at home)
    min_turn_angle: float = 30.0
    max_range: float = 200.0
    min_alt: float = 2.0
    max_alt: float = 120.0
    default_height: float = 10.0
    meters_per_level: float = 3.0
    default_alt: float = 10.0  # altitude of a start or goal given without one
    margin: float = 60.0  # map extends this far around start and goal (within range and data)
    seed: int | None = None
    column_budget: int = DEFAULT_COLUMN_BUDGET  # the map's (nx * ny): 4 bytes a column
    # The planners' own options: their defaults (the paper's values) live with the planners.
    heuristic: str = AStar.heuristic
    goal_bias: float = RRTStar.goal_bias  # the paper's "random choosing rate"
    step: float | None = RRTStar.step  # steering step, metres; None: RRT*'s default for the map
    max_iter: int = RRTStar.max_iter
    time_budget: float = RRTStar.time_budget  # seconds
    informed: bool = RRTStar.informed
    particles: int = PSO.particles
    iterations: int = PSO.iterations
    c1: float = PSO.c1
    c2: float = PSO.c2
    w_start: float = PSO.w_start
    w_end: float = PSO.w_end
    v_max: float = PSO.v_max  # fraction of the map's span
    waypoints: int = PSO.waypoints  # intermediate waypoints per particle

    def check(self) -> None:
        positive = {"safety distance": self.safety_distance >= 0, "max range": self.max_range > 0}
        positive["tracking margin"] = self.tracking_margin >= 0
        positive["resolution"] = self.resolution is None or self.resolution > 0
        positive["meters per level"] = self.meters_per_level > 0
        positive["default height"] = self.default_height > 0
        positive["margin"] = self.margin >= 0
        for what, ok in positive.items():
            if not ok:
                raise BadInput(f"{what} must be positive")
        if not 0 <= self.min_turn_angle < 180:
            raise BadInput("min turn angle must be between 0 and 180 degrees")
        if not 0 <= self.goal_bias <= 1:
            raise BadInput("goal bias must be between 0 and 1")
        if self.particles < 1 or self.iterations < 0 or self.waypoints < 1 or self.max_iter < 1:
            raise BadInput("particles, iterations, waypoints and max iterations must be positive")
        if not 0 <= self.min_alt < self.max_alt:
            raise BadInput(
                f"min altitude {self.min_alt:g} m must be at least 0 and below max altitude {self.max_alt:g} m"
            )

    @property
    def clearance_needed(self) -> float:
        """What the planned path keeps from every building: the safety distance plus the margin."""
        return self.safety_distance + self.tracking_margin

    @property
    def limits(self) -> Limits:
        return Limits(self.min_turn_angle, self.max_range, self.min_alt, self.max_alt, self.clearance_needed)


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

    @property
    def ok(self) -> bool:
        return not self.violations

    @property
    def waypoints_lla(self) -> FloatArray:
        """(N, 3) lat, lon, altitude above home."""
        return self.frame.to_lla(self.waypoints)

    def to_dict(self) -> dict[str, Any]:
        lla = self.waypoints_lla
        start_lla, goal_lla = self.frame.to_lla(np.vstack([self.start, self.goal]))
        building = self.clearance.building
        return {
            "algorithm": self.algorithm,
            "params": asdict(self.params),
            "frame": {
                "origin": {"lat": self.frame.lat0, "lon": self.frame.lon0},
                "horizontal": self.frame.proj_string,
                "vertical": "metres above home's ground (MAVLink relative altitude)",
                "axes": "e = east, n = north, u = up, metres",
            },
            "start": _point_dict(start_lla, self.start),
            "goal": _point_dict(goal_lla, self.goal),
            "metrics": self.metrics.to_dict(),
            "raw_path_metrics": self.raw_metrics.to_dict(),
            "constraints": {"ok": self.ok, "violations": list(self.violations)},
            "waypoints": [_point_dict(g, e) for g, e in zip(lla, self.waypoints, strict=False)],
            "clearance": {
                "min_m": round(self.clearance.distance, 6),
                "nearest_building": self.city.buildings.describe(building) if building >= 0 else None,
                "segment": self.clearance.segment,
                "safety_distance_m": self.params.safety_distance,
                "tracking_margin_m": self.params.tracking_margin,
                "left_for_tracking_m": round(self.clearance.distance - self.params.safety_distance, 6),
            },
            "stops": list(self.stops),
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
    geojson: str | os.PathLike[str] | Mapping[str, Any], meters_per_level: float = 3.0, default_height: float = 10.0
) -> City:
    """Read a city once, to plan many missions over it (``plan(city, ...)``); errors are BadInput."""
    try:
        return load_city(geojson, HeightRules(meters_per_level, default_height))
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
    **overrides: Any,
) -> PlanResult:
    """Plan a verified path over a GeoJSON city (file path, parsed dict, or a City from ``load``:
    that keeps the height rules it was read with).

    ``start`` and ``goal`` are (lat, lon) or (lat, lon, alt above home), and ``start`` may be a
    vehicle's ``Home`` (its lat/lon, at ``default_alt``); when omitted they
    come from Point features with ``"role": "start"`` / ``"goal"``. Keyword overrides
    set ``PlanParams`` fields, e.g. ``plan(city, s, g, resolution=2, max_range=400)``.
    Raises ``BadInput`` (exit 2), ``NoPath`` (3) or ``Infeasible`` (4, when no path can
    be tried at all); a path that breaks a constraint comes back with ``result.ok`` False.
    """
    params = _params(params, overrides)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    city = geojson if isinstance(geojson, City) else load(geojson, params.meters_per_level, params.default_height)
    start_lla = _end_point("start", start, city, params)
    goal_lla = _end_point("goal", goal, city, params)
    frame = LocalFrame(start_lla[0], start_lla[1])
    buildings = city.buildings.projected(frame)
    s, g = frame.to_enu(np.vstack([start_lla, goal_lla]))
    timings["load_s"] = time.perf_counter() - t0

    covered = _covered_region(city, frame)
    warnings: list[str] = []
    for name, p in (("start", s), ("goal", g)):
        _check_end_point(name, p, covered, buildings, params, warnings)
    straight = float(np.linalg.norm(g - s))
    if straight > params.max_range:
        raise Infeasible(
            f"range: the goal is {straight:.1f} m from the start in a straight line, "
            f"beyond the {params.max_range:g} m flight range"
        )

    t0 = time.perf_counter()
    # Beyond the data the ground is unknown and taken as free, up to --margin from it (with a warning)
    m = params.margin
    reach = Region(covered.xmin - m, covered.ymin - m, covered.xmax + m, covered.ymax + m)
    region = _mission_region(s, g, params).intersection(reach).including(np.vstack([s, g])[:, :2], pad=1.0)
    resolution = params.resolution or choose_resolution(region, params.max_alt, params.column_budget)
    try:
        space = build_voxel_map(buildings, region, resolution, params.clearance_needed, params.min_alt, params.max_alt)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    map_info = MapInfo(resolution, params.resolution is None, space.shape, region, time.perf_counter() - t0)
    timings["map_s"] = map_info.build_time_s
    for name, p in (("start", s), ("goal", g)):
        _check_cell_free(name, p, space)

    try:
        planner = make_planner(algo, **asdict(params))
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    for name in dict.fromkeys(_FLAG.get(n, n) for n in foreign_options(algo, asdict(params))):
        warnings.append(f"--{name.replace('_', '-')} does nothing for {algo} (another planner's option)")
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
            raise NoPath(f"no path: {leg}{exc} (map {_describe_region(region)}; a larger --margin may help)") from None
        planning_time += time.perf_counter() - t0
        t0 = time.perf_counter()
        paths.append(shorten(output.path, space, params.min_turn_angle))
        timings["prune_s"] = timings.get("prune_s", 0.0) + time.perf_counter() - t0
        raw_paths.append(output.path)
        stats = stats or dict(output.stats)
    timings["plan_s"] = planning_time
    # a round trip stops at the goal (it holds there), so the reversal there is not a turn
    waypoints = np.vstack([paths[0], *(p[1:] for p in paths[1:])])
    stops = [len(paths[0]) - 1] if len(paths) > 1 else []

    t0 = time.perf_counter()
    clearance = path_clearance(waypoints, buildings)
    found = violations(waypoints, params.limits, clearance.distance, stops)
    if not space.path_free(waypoints):
        found.append("map: a waypoint leg crosses an occupied voxel")
    found += _ground_column_violations(s, g, buildings, params.safety_distance)
    timings["verify_s"] = time.perf_counter() - t0
    beyond = max(_outside(covered, p) for p in waypoints)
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
        metrics=compute_metrics(waypoints, planning_time, clearance.distance, stops),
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
    )


_FLAG = {"w_start": "inertia", "w_end": "inertia", "informed": "no_informed"}  # options named otherwise on the CLI


def _params(params: PlanParams | None, overrides: Mapping[str, Any]) -> PlanParams:
    params = params or PlanParams()
    known = set(PlanParams.__dataclass_fields__)
    unknown = set(overrides) - known
    if unknown:
        raise TypeError(f"unknown plan parameter(s): {', '.join(sorted(unknown))}")
    params = replace(params, **{k: v for k, v in overrides.items() if v is not None})
    params.check()
    return params


def _end_point(role: str, given: LatLonAlt | Any | None, city: City, params: PlanParams) -> FloatArray:
    if given is not None and hasattr(given, "alt_amsl"):  # a vehicle's Home: its lat/lon at default_alt
        given = (getattr(given, "lat"), getattr(given, "lon"))  # noqa: B009 (a Home, not a sequence)
    if given is not None:
        values = [float(v) for v in given]
        if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise BadInput(f"{role} must be LAT,LON or LAT,LON,ALT (finite numbers), got {given!r}")
        lat, lon = values[0], values[1]
        alt = values[2] if len(values) == 3 else params.default_alt
    else:
        end = city.start if role == "start" else city.goal
        if end is None:
            raise BadInput(
                f'no {role}: give --{role} LAT,LON[,ALT] or add a Point feature with "role": "{role}" to the GeoJSON'
            )
        lat, lon = end.lat, end.lon
        alt = end.alt if end.alt is not None else params.default_alt
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        raise BadInput(f"{role} {lat:g},{lon:g} is not a latitude,longitude in degrees")
    return np.array([lat, lon, alt])


def _covered_region(city: City, frame: LocalFrame) -> Region:
    lon0, lat0, lon1, lat1 = city.bbox
    outline = shapely.segmentize(shapely.box(lon0, lat0, lon1, lat1), 0.0005)
    x0, y0, x1, y1 = shapely.bounds(shapely.transform(outline, frame.transform_coords))
    return Region(float(x0), float(y0), float(x1), float(y1))


def _outside(covered: Region, p: FloatArray) -> float:
    """How far the point lies outside the area the data covers (0 inside)."""
    dx = max(covered.xmin - p[0], 0.0, p[0] - covered.xmax)
    dy = max(covered.ymin - p[1], 0.0, p[1] - covered.ymax)
    return math.hypot(dx, dy)


def _check_end_point(
    name: str, p: FloatArray, covered: Region, buildings: Buildings, params: PlanParams, warnings: list[str]
) -> None:
    outside = _outside(covered, p)
    if outside > params.margin:
        raise BadInput(
            f"{name} is off the map: {outside:.0f} m outside the area the GeoJSON covers, beyond the "
            f"{params.margin:g} m --margin within which unknown ground is taken as free"
        )
    if outside > 0:
        warnings.append(
            f"{name} is {outside:.0f} m beyond the edge of the data; buildings there are unknown "
            "and the map takes that ground as free"
        )
    if p[2] > params.max_alt:
        raise BadInput(f"{name} altitude {p[2]:g} m is above the {params.max_alt:g} m ceiling (--max-alt)")
    if p[2] < params.min_alt:
        raise BadInput(f"{name} altitude {p[2]:g} m is below the {params.min_alt:g} m minimum (--min-alt)")
    dist, nearest = point_clearance(p, buildings)
    if dist[0] <= 0.0:
        raise BadInput(f"{name} is inside {buildings.describe(int(nearest[0]))}")
    if dist[0] < params.clearance_needed:
        raise BadInput(
            f"{name} is {dist[0]:.2f} m from {buildings.describe(int(nearest[0]))}, closer than the "
            f"{params.safety_distance:g} m safety distance plus the {params.tracking_margin:g} m tracking margin"
        )


def _ground_column_violations(s: FloatArray, g: FloatArray, buildings: Buildings, safety: float) -> list[str]:
    """The mission climbs straight up from home to the start and lands straight down at the goal."""
    found = []
    for what, top in (("takeoff: the climb from the ground at home", s), ("landing: the descent at the goal", g)):
        column = np.array([[top[0], top[1], 0.0], top])
        near = path_clearance(column, buildings)
        if near.distance < safety:
            found.append(
                f"{what} passes {near.distance:.2f} m from {buildings.describe(near.building)}, "
                f"closer than the {safety:g} m safety distance"
            )
    return found


def _check_cell_free(name: str, p: FloatArray, space: VoxelMap) -> None:
    if not space.is_free(p)[0]:
        raise BadInput(
            f"{name} keeps the safety distance, but its {space.resolution:g} m voxel does not "
            "(the map inflates whole voxels); use a finer --resolution or move the point a little"
        )


def _mission_region(s: FloatArray, g: FloatArray, params: PlanParams) -> Region:
    """Start and goal plus the margin, cut to where a path within the flight range can reach.

    A path no longer than R stays inside the ellipsoid with foci s and g and major axis R.
    """
    lo = np.minimum(s, g)[:2] - params.margin
    hi = np.maximum(s, g)[:2] + params.margin
    a = params.max_range / 2
    c = float(np.linalg.norm(g - s)) / 2
    if a > c:
        b = math.sqrt(a * a - c * c)
        u = (g - s) / (2 * c) if c > 0 else np.zeros(3)
        centre = (s + g) / 2
        half = np.sqrt(a * a * u[:2] ** 2 + b * b * (1 - u[:2] ** 2))
        lo = np.maximum(lo, centre[:2] - half)
        hi = np.minimum(hi, centre[:2] + half)
    return Region(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _describe_region(region: Region) -> str:
    return f"{region.width:.0f} m x {region.height:.0f} m"

"""A plan's parameters, ``PlanParams``: every knob of ``pipeline.plan()``, with the paper's values as defaults.

Its own module so that the pipeline's helpers (``endpoints``, ...) can take the parameters without
importing the pipeline that calls them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from geo.voxels import DEFAULT_COLUMN_BUDGET
from missionplan.errors import BadInput
from missionplan.planners import OPTIONS
from missionplan.planning.constraints import Limits


@dataclass(frozen=True)
class PlanParams:
    """Every knob of a plan, with the paper's values as defaults (docs: how it works)."""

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
    # metres: no leg shorter (the acceptance radius the mission is flown with; 2 m is PX4's multicopter
    # NAV_ACC_RAD and ArduCopter's WPNAV_RADIUS default), unless the path needs it (short_legs)
    min_leg: float = 2.0
    margin: float = 60.0  # map extends this far around start and goal (within range and data)
    seed: int | None = None
    column_budget: int = DEFAULT_COLUMN_BUDGET  # the map's (nx * ny): 4 bytes a column
    dem: str | None = None  # a ground elevation raster (GeoTIFF, VRT...); None: the ground is flat at home's
    geoid_offset: float = 0.0  # metres added to the DEM's heights (an ellipsoidal DEM: minus the geoid height)
    # the sky's rules (planning.airspace): zones named here may be flown through though they require
    # an authorisation; the flight's departure (ISO 8601, None: now) and the speed its duration is
    # estimated at (None: 5 m/s) say which zones apply; AMSL and WGS84 zone limits need home's
    # elevation (a DEM gives it too) and the geoid's height there
    authorised: tuple[str, ...] = ()
    depart: str | None = None
    speed: float | None = None
    home_amsl: float | None = None
    geoid_height: float | None = None
    # the planners' own options that were set, by name; each planner declares its options and their
    # defaults itself (planners.OPTIONS), so a new planner's reach plan() without a line here
    planner_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        named = (self.authorised,) if isinstance(self.authorised, str) else tuple(self.authorised)
        object.__setattr__(self, "authorised", named)  # a list or one name from a front end, kept as a tuple

    def check(self) -> None:
        positive = {"safety distance": self.safety_distance >= 0, "max range": self.max_range > 0}
        positive["tracking margin"] = self.tracking_margin >= 0
        positive["resolution"] = self.resolution is None or self.resolution > 0
        positive["meters per level"] = self.meters_per_level > 0
        positive["default height"] = self.default_height > 0
        positive["margin"] = self.margin >= 0
        positive["min leg"] = self.min_leg >= 0
        positive["speed"] = self.speed is None or self.speed > 0
        for what, ok in positive.items():
            if not ok:
                raise BadInput(f"{what} must be positive")
        if not 0 <= self.min_turn_angle < 180:
            raise BadInput("min turn angle must be between 0 and 180 degrees")
        for name, value in self.planner_options.items():
            if name not in OPTIONS:
                raise TypeError(f"unknown plan parameter: {name}")
            problem = OPTIONS[name].check(value)
            if problem is not None:
                raise BadInput(problem)
        if not 0 <= self.min_alt < self.max_alt:
            raise BadInput(
                f"min altitude {self.min_alt:g} m must be at least 0 and below max altitude {self.max_alt:g} m"
            )

    def value(self, name: str) -> Any:
        """A parameter's value, a planner option's included (its default when it was not set)."""
        if name in OPTIONS:
            return self.planner_options.get(name, OPTIONS[name].default)
        return getattr(self, name)

    def as_dict(self) -> dict[str, Any]:
        """Every parameter as used, the planners' options with theirs: the --json document's params."""
        general = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "planner_options"}
        return {**general, **{name: self.value(name) for name in OPTIONS}}

    @property
    def clearance_needed(self) -> float:
        """What the planned path keeps from every building: the safety distance plus the margin."""
        return self.safety_distance + self.tracking_margin

    @property
    def limits(self) -> Limits:
        return Limits(self.min_turn_angle, self.max_range, self.min_alt, self.max_alt, self.clearance_needed)


# every keyword plan(**overrides) takes: the plan's own parameters and every planner's options
GENERAL = tuple(f.name for f in fields(PlanParams) if f.name != "planner_options")
PARAMETERS = (*GENERAL, *OPTIONS)


def with_overrides(params: PlanParams | None, overrides: Mapping[str, Any]) -> PlanParams:
    """``params`` (else the defaults) with ``overrides`` set, None meaning "leave it", checked."""
    params = params or PlanParams()
    unknown = set(overrides) - set(PARAMETERS)
    if unknown:
        raise TypeError(f"unknown plan parameter(s): {', '.join(sorted(unknown))}")
    given = {k: v for k, v in overrides.items() if v is not None}
    planner = {**params.planner_options, **{k: v for k, v in given.items() if k in OPTIONS}}
    params = replace(params, **{k: v for k, v in given.items() if k not in OPTIONS}, planner_options=planner)
    params.check()
    return params

"""A plan's parameters, ``PlanParams``: every knob of ``pipeline.plan()``, with the paper's values as defaults.

Its own module so that the pipeline's helpers (``endpoints``, ...) can take the parameters without
importing the pipeline that calls them.
"""

from __future__ import annotations

from dataclasses import dataclass

from geo.voxels import DEFAULT_COLUMN_BUDGET
from missionplan.errors import BadInput
from missionplan.planners import PSO, AStar, RRTStar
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
    # The planners' own options: their defaults (the paper's values) live with the planners.
    heuristic: str = AStar.heuristic
    max_expanded: int = AStar.max_expanded  # A* expansions before it turns to weighted A* (0: never)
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
        positive["min leg"] = self.min_leg >= 0
        for what, ok in positive.items():
            if not ok:
                raise BadInput(f"{what} must be positive")
        if not 0 <= self.min_turn_angle < 180:
            raise BadInput("min turn angle must be between 0 and 180 degrees")
        if not 0 <= self.goal_bias <= 1:
            raise BadInput("goal bias must be between 0 and 1")
        if self.max_expanded < 0:
            raise BadInput("max expanded must be 0 (no limit) or more")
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

"""missionplan: plan verified UAV paths through cities from GeoJSON buildings.

import missionplan
result = missionplan.plan("city.geojson", start=(47.37, 8.54, 10), goal=(47.371, 8.542, 20))
result.waypoints_lla, result.metrics, result.ok
"""

from missionplan.errors import BadInput, Infeasible, MissionPlanError, NoPath
from missionplan.metrics import Metrics
from missionplan.pipeline import PlanParams, PlanResult, load, plan

__version__ = "0.1.0"

__all__ = [
    "BadInput",
    "Infeasible",
    "Metrics",
    "MissionPlanError",
    "NoPath",
    "PlanParams",
    "PlanResult",
    "__version__",
    "load",
    "plan",
]

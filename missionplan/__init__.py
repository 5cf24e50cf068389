"""missionplan: plan verified UAV paths through cities from their buildings, upload them as missions.

import missionplan
result = missionplan.plan("city.geojson", start=(47.37, 8.54, 10), goal=(47.371, 8.542, 20))
result.waypoints_lla, result.metrics, result.ok
zones = missionplan.load_airspace("zones.json")                   # ED-269 or GeoJSON, read and indexed once
result = missionplan.plan("city.geojson", airspace=zones, authorised=["LSZH-H"], depart="2027-03-01T09:00Z")

with missionplan.connect("udp:127.0.0.1:14550") as vehicle:      # see missionplan.frontends.scripting.vehicle
    result = missionplan.plan("city.geojson", start=vehicle.home, goal=(47.371, 8.542, 20))
    report = vehicle.upload(result, end="land")                  # read back and compared
    report.verified, report.vehicle_holds

In MAVProxy: ``module load missionplan`` (see missionplan.frontends.mavproxy); MAVProxy is imported only then.
"""

from typing import Any

from missionplan.errors import BadInput, Infeasible, MissionPlanError, NoPath
from missionplan.planning.airspace import load_airspace
from missionplan.planning.metrics import Metrics
from missionplan.planning.pipeline import PlanParams, PlanResult, load, plan

__version__ = "0.1.0"

_LAZY = {  # these import the MAVLink layer (pymavlink): only when asked for
    "ConnectedVehicle": "missionplan.frontends.scripting.vehicle",
    "VehicleWarning": "missionplan.frontends.scripting.vehicle",
    "connect": "missionplan.frontends.scripting.vehicle",
    "MissionOptions": "missionplan.workflow.sequence",
    "MissionOutcome": "missionplan.workflow.sequence",
    "run_mission": "missionplan.workflow.sequence",
    "LinkError": "missionplan.vehicle.link",
    "UploadFailed": "missionplan.vehicle.verified_upload",
    "UploadReport": "missionplan.vehicle.verified_upload",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'missionplan' has no attribute {name!r}")


def init(mpstate: Any, **kwargs: Any) -> Any:
    """MAVProxy's entry point: ``module load missionplan`` imports this package and calls it."""
    from missionplan.frontends.mavproxy.module import init as module_init

    return module_init(mpstate, **kwargs)


__all__ = [
    "BadInput",
    "ConnectedVehicle",
    "Infeasible",
    "LinkError",
    "Metrics",
    "MissionOptions",
    "MissionOutcome",
    "MissionPlanError",
    "NoPath",
    "PlanParams",
    "PlanResult",
    "UploadFailed",
    "UploadReport",
    "VehicleWarning",
    "__version__",
    "connect",
    "init",
    "load",
    "load_airspace",
    "plan",
    "run_mission",
]

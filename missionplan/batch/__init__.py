"""Many missions over one city: ``plan_many`` (the API) and ``missionplan batch`` (the command).

from missionplan.batch import plan_many
for outcome in plan_many("city.geojson", [{"id": "a", "start": "47.37,8.54,10", "goal": ...}], engine="local"):
    outcome.id, outcome.ok, outcome.doc  # doc: PlanResult.to_dict() plus "id", or the error
"""

from missionplan.batch.engines import plan_many
from missionplan.batch.requests import Request, RequestError, iter_requests, read_requests
from missionplan.batch.task import CitySource, Outcome

__all__ = ["CitySource", "Outcome", "Request", "RequestError", "iter_requests", "plan_many", "read_requests"]

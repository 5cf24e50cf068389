"""One request's planning, the task every batch engine runs: ``plan_request(city, request, options)``.

The city is never shipped with a task: a task carries a ``CitySource`` (path and height rules, a
few hundred bytes) and each worker process loads the city the first time it sees it, keeping it
in a small per-process cache keyed by the file's path, size and modification time and the height
rules. What travels per task is the request row and the planning options. The engines that run
the task (``engines.py``, ``dask_engine.py``, ``chunks.py``) import it from here.
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from geo.city import City, LonLatBox
from missionplan.batch.requests import Request
from missionplan.document.jsonio import json_safe
from missionplan.errors import BadInput, ExitCode, MissionPlanError
from missionplan.planners import ALGORITHMS
from missionplan.planning.endpoints import reading_region
from missionplan.planning.params import with_overrides
from missionplan.planning.pipeline import PlanParams, load, plan

CACHED_CITIES = 2  # per process: a batch uses one; a second for a file replaced mid-batch
ENGINE_FAILURE = ExitCode.FAILURE  # in an error line: a failure that is not the request's own


@dataclass(frozen=True)
class CitySource:
    """How a worker finds the city: a file it can read, and the height rules to read it with."""

    path: str
    meters_per_level: float = PlanParams.meters_per_level
    default_height: float = PlanParams.default_height
    region: LonLatBox | None = None  # only the buildings the batch's missions can meet; None: the whole file


def requests_region(requests: Iterable[Request], params: Mapping[str, Any]) -> LonLatBox | None:
    """The box holding every request's reading region (``endpoints.reading_region``): what a batch reads of
    its city file. None without requests."""
    plan_params = with_overrides(None, params)
    found = []
    for r in requests:
        try:
            found.append(reading_region(r.start, r.goal, plan_params))
        except BadInput:  # a request with bad ends fails on its own line, not the batch
            continue
    boxes = np.array(found)
    if not len(boxes):
        return None
    return float(boxes[:, 0].min()), float(boxes[:, 1].min()), float(boxes[:, 2].max()), float(boxes[:, 3].max())


@dataclass(frozen=True)
class Options:
    """The batch's planning options, the same for every request (a row may override algo and seed)."""

    algo: str = "astar"
    params: tuple[tuple[str, Any], ...] = ()  # PlanParams fields given, as for plan(**overrides)

    @classmethod
    def make(cls, algo: str, params: Mapping[str, Any]) -> Options:
        """Checked now, so that a bad option fails the batch before any planning (BadInput)."""
        if algo not in ALGORITHMS:
            raise BadInput(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")
        with_overrides(None, params)  # unknown names: TypeError; bad values: BadInput
        given = {k: v for k, v in params.items() if v is not None}
        return cls(algo, tuple(sorted(given.items())))


@dataclass(frozen=True)
class Outcome:
    """One request's line of results.jsonl: ``PlanResult.to_dict()`` plus ``id``, or an error."""

    doc: dict[str, Any]

    @property
    def id(self) -> str:
        return str(self.doc["id"])

    @property
    def planned(self) -> bool:
        """A path came back (it may still break a constraint: see ``ok``)."""
        return "error" not in self.doc

    @property
    def ok(self) -> bool:
        """Planned and within every constraint: what the main command exits 0 for."""
        return self.planned and bool(self.doc["constraints"]["ok"])


# --- the task, as it runs in a worker process ---------------------------------------------------

_cities: OrderedDict[tuple[Any, ...], City] = OrderedDict()
_cities_lock = threading.Lock()  # a Dask worker may run tasks in several threads
_loads = 0


def city_for(source: CitySource) -> City:
    """The city, loaded once per process (again only if the file changes)."""
    global _loads
    try:
        st = os.stat(source.path)
    except OSError as exc:
        raise BadInput(f"cannot read {source.path} on this worker: {exc.strerror or exc}") from None
    key = (
        str(Path(source.path).resolve()),
        st.st_size,
        st.st_mtime_ns,
        source.meters_per_level,
        source.default_height,
        source.region,
    )
    with _cities_lock:
        city = _cities.get(key)
        if city is None:
            city = load(source.path, source.meters_per_level, source.default_height, region=source.region)
            _loads += 1
            _cities[key] = city
            while len(_cities) > CACHED_CITIES:
                _cities.popitem(last=False)
        return city


def cities_loaded() -> int:
    """How many times this process has loaded a city (the tests check it is once a worker)."""
    return _loads


def plan_request(city: City | CitySource, request: Request, options: Options) -> dict[str, Any]:
    """Plan one request; a planning failure is a result (an error line), never an exception."""
    overrides = dict(options.params)
    if request.seed is not None:
        overrides["seed"] = request.seed
    try:
        loaded = city if isinstance(city, City) else city_for(city)
        result = plan(loaded, request.start, request.goal, request.algo or options.algo, **overrides)
    except MissionPlanError as exc:
        return error_doc(request.id, exc, exc.exit_code)
    doc: dict[str, Any] = json_safe(result.to_dict())
    return {"id": request.id, **doc}


def error_doc(ident: str, exc: BaseException, exit_code: int = ENGINE_FAILURE) -> dict[str, Any]:
    """The error line, in the shape of the main command's ``--json`` error document."""
    return {"id": ident, "error": str(exc) or type(exc).__name__, "exit_code": exit_code, "kind": type(exc).__name__}


def options_param(options: Options, name: str) -> Any:
    return dict(options.params).get(name, PlanParams().value(name))

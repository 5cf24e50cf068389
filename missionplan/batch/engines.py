"""Where the missions of a batch are planned: in this process, in local processes, or on Dask.

Every engine runs the same task, ``plan_request(city, request, options)``, and yields one
``Outcome`` per request in completion order. The city is never shipped with a task: a task
carries a ``CitySource`` (path and height rules, a few hundred bytes) and each worker process
loads the city the first time it sees it, keeping it in a small per-process cache keyed by
the file's path, size and modification time and the height rules. What travels per task is
the request row and the planning options.

Maps are not reused between requests: each plan builds its map in a frame centred on its own
start, so only same-start requests could share one, and building it is about 1 % of a mission's
time (0.8 ms of 85 ms on the example city, benchmarks/bench_batch.py). Projecting the city into
that frame is more (26 %; 0.26 s a mission on a 55k-building city), but ``plan()`` does it
itself, so sharing it needs the pipeline's help.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections import OrderedDict
from collections.abc import Generator, Iterable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from geo.geojson import City
from missionplan.batch.requests import Request, parse_row
from missionplan.errors import BadInput, MissionPlanError
from missionplan.jsonio import json_safe
from missionplan.pipeline import PlanParams, load, plan
from missionplan.planners import ALGORITHMS

CACHED_CITIES = 2  # per process: a batch uses one; a second for a file replaced mid-batch
POOL_RESTARTS = 3  # local engine: how often a pool whose process died is rebuilt before giving up
ENGINE_FAILURE = 1  # exit code in an error line for a failure that is not the request's own


@dataclass(frozen=True)
class CitySource:
    """How a worker finds the city: a file it can read, and the height rules to read it with."""

    path: str
    meters_per_level: float = PlanParams.meters_per_level
    default_height: float = PlanParams.default_height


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
        unknown = set(params) - set(PlanParams.__dataclass_fields__)
        if unknown:
            raise TypeError(f"unknown plan parameter(s): {', '.join(sorted(unknown))}")
        given = {k: v for k, v in params.items() if v is not None}
        replace(PlanParams(), **given).check()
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
    key = (str(Path(source.path).resolve()), st.st_size, st.st_mtime_ns, source.meters_per_level, source.default_height)
    with _cities_lock:
        city = _cities.get(key)
        if city is None:
            city = load(source.path, source.meters_per_level, source.default_height)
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


# --- engines -------------------------------------------------------------------------------------


def plan_many(
    city: City | CitySource | str | os.PathLike[str],
    requests: Iterable[Request | Mapping[str, Any]],
    engine: Any = "local",
    *,
    algo: str = "astar",
    workers: int | None = None,
    in_flight: int | None = None,
    **params: Any,
) -> Generator[Outcome, None, None]:
    """Plan many missions over one city; yields an ``Outcome`` per request, in completion order.

    ``city`` is a path (each worker loads it once), a ``CitySource`` or a loaded ``City`` (sent
    to each worker once). ``requests`` are ``Request``s or rows as in a requests file
    (``{"id": .., "start": "LAT,LON,ALT", "goal": ..}``). ``engine`` is ``"serial"`` (this
    process, one after another), ``"local"`` (``workers`` processes), ``"dask"`` (a LocalCluster
    of ``workers`` processes) or a ``distributed.Client``. ``params`` are PlanParams fields.
    At most ``in_flight`` requests are submitted at a time (default: four per worker locally; on
    Dask, a chunk per worker thread, a chunk being about 0.75 s of work: ``batch/chunks.py``).
    """
    options = Options.make(algo, params)
    if isinstance(city, (str, os.PathLike)):
        city = CitySource(os.fspath(city), options_param(options, "meters_per_level"),
                          options_param(options, "default_height"))  # fmt: skip
    rows = (r if isinstance(r, Request) else parse_row(r, f"request {n}") for n, r in enumerate(requests, start=1))
    n_workers = max(1, workers or default_workers())
    if engine == "serial":
        return (Outcome(plan_request(city, r, options)) for r in rows)
    if engine == "local":
        return _local(city, rows, options, n_workers, in_flight or 4 * n_workers)
    from missionplan.batch.dask_engine import plan_on_dask

    return plan_on_dask(city, rows, options, engine, n_workers, in_flight)


def options_param(options: Options, name: str) -> Any:
    return dict(options.params).get(name, getattr(PlanParams(), name))


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


_process_city: City | CitySource | None = None


def _init_process(city: City | CitySource) -> None:
    global _process_city
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle; it stops the pool
    _process_city = city_for(city) if isinstance(city, CitySource) else city


def _plan_in_process(request: Request, options: Options) -> dict[str, Any]:
    assert _process_city is not None, "the pool's initializer sets the city"
    return plan_request(_process_city, request, options)


def _local(
    city: City | CitySource, rows: Iterator[Request], options: Options, workers: int, in_flight: int
) -> Generator[Outcome, None, None]:
    """A process pool whose initializer loads the city; a pool broken by a dead process is rebuilt
    and its lost requests resubmitted (POOL_RESTARTS times at most)."""
    # forkserver: a fork of this process could inherit a lock held by another thread (a Dask client's)
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)

    def new_pool() -> ProcessPoolExecutor:
        return ProcessPoolExecutor(workers, mp_context=context, initializer=_init_process, initargs=(city,))

    pool = new_pool()
    pending: dict[Future[dict[str, Any]], Request] = {}
    retry: list[Request] = []
    restarts = 0
    try:
        while True:
            while len(pending) < in_flight and (upcoming := retry.pop() if retry else next(rows, None)) is not None:
                pending[pool.submit(_plan_in_process, upcoming, options)] = upcoming
            if not pending:
                return
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            lost: list[Request] = []
            for future in done:
                request = pending.pop(future)
                try:
                    yield Outcome(future.result())
                except BrokenProcessPool:
                    lost.append(request)
                except Exception as exc:  # a bug in planning this one request: report it, go on
                    yield Outcome(error_doc(request.id, exc))
            if not lost:
                continue
            # every request in flight in the broken pool is lost with it
            wait(pending)
            for future, request in pending.items():
                if future.exception() is None:
                    yield Outcome(future.result())
                else:
                    lost.append(request)
            pending.clear()
            pool.shutdown(wait=False, cancel_futures=True)
            restarts += 1
            if restarts > POOL_RESTARTS:
                died = BrokenProcessPool(f"a worker process died {restarts} times while planning")
                for request in lost:
                    yield Outcome(error_doc(request.id, died))
                lost = []
            retry.extend(reversed(lost))
            pool = new_pool()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)

"""Where the missions of a batch are planned: in this process, in local processes, or on Dask.

Every engine runs the same task, ``plan_request(city, request, options)`` (``batch/task.py``:
the task and the per-process city cache), and yields one ``Outcome`` per request in completion
order.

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
from collections.abc import Generator, Iterable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from geo.city import City
from missionplan.batch.dask_engine import plan_on_dask
from missionplan.batch.requests import Request, parse_row
from missionplan.batch.task import CitySource, Options, Outcome, city_for, error_doc, options_param, plan_request

POOL_RESTARTS = 3  # local engine: how often a pool whose process died is rebuilt before giving up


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
        city = CitySource(
            os.fspath(city), options_param(options, "meters_per_level"), options_param(options, "default_height")
        )
    rows = (r if isinstance(r, Request) else parse_row(r, f"request {n}") for n, r in enumerate(requests, start=1))
    n_workers = max(1, workers or default_workers())
    if engine == "serial":
        return (Outcome(plan_request(city, r, options)) for r in rows)
    if engine == "local":
        return _local(city, rows, options, n_workers, in_flight or 4 * n_workers)
    return plan_on_dask(city, rows, options, engine, n_workers, in_flight)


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

"""The Dask engine: an existing cluster (``--scheduler``) or a LocalCluster of ``--workers`` processes.

Dask is an optional extra (``pip install 'missionplan[dask]'``); it is imported only here, and
its absence is a BadInput with the install line. A task is ``plan_request(source, row, options)``:
the city's path and height rules, never the city itself, so each worker loads the city once
(``engines.city_for``). A loaded City given to the API is scattered once to every worker instead.
A worker that dies loses only its in-flight tasks: the scheduler reruns them elsewhere (up to
``distributed.scheduler.allowed-failures`` times), and a task that raises is retried
``TASK_RETRIES`` times.
"""

from __future__ import annotations

import itertools
import logging
import time
import uuid
from collections.abc import Callable, Generator, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from geo.geojson import City
from missionplan.batch.engines import CitySource, Options, Outcome, error_doc, plan_request
from missionplan.batch.requests import Request
from missionplan.errors import BadInput, MissionPlanError

DASK_MISSING = (
    "--engine dask needs Dask distributed, which is not installed: pip install 'missionplan[dask]' "
    "(or pip install 'dask[distributed]')"
)
CONNECT_TIMEOUT_S = 10.0
NO_WORKERS_S = 120.0  # how long a batch waits for a cluster that has (or is left with) no workers
POLL_S = 5.0  # how often a batch with nothing coming back checks that the cluster still has workers
IDLE_POLL_S = 0.002  # between looks at the finished tasks when none is ready
TASK_RETRIES = 2


class ClusterLost(MissionPlanError):
    """The cluster went away mid-batch; what is done is written, --resume continues."""


def import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise BadInput(DASK_MISSING) from None
    return distributed


@contextmanager
def dask_client(scheduler: str | None, workers: int) -> Iterator[Any]:
    """A client of the cluster at ``scheduler``, or of a LocalCluster on loopback, closed on exit."""
    distributed = import_distributed()
    cluster = None
    try:
        if scheduler:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        else:
            # one thread a worker: planning is Python under the GIL, so processes give the parallelism
            # its workers' logs stay quiet (their shutdown races log errors): failures come back as error lines
            cluster = distributed.LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                               host="127.0.0.1", dashboard_address=None,
                                               silence_logs=logging.CRITICAL,
                                               preload=["missionplan.batch.dask_worker_setup"])  # fmt: skip
            client = distributed.Client(cluster)
    except (OSError, TimeoutError, RuntimeError) as exc:  # RuntimeError: "Nanny failed to start"
        if cluster is not None:
            cluster.close()
        where = f"reach the Dask scheduler at {scheduler}" if scheduler else "start a local Dask cluster"
        raise BadInput(f"cannot {where}: {exc}") from None
    try:
        try:
            client.wait_for_workers(1, timeout=NO_WORKERS_S)
        except TimeoutError:
            raise BadInput(f"the Dask cluster at {client.scheduler.address} has no workers "
                           f"({NO_WORKERS_S:g} s waited)") from None  # fmt: skip
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def plan_on_dask(
    city: City | CitySource, rows: Iterator[Request], options: Options, engine: Any, workers: int, in_flight: int | None
) -> Generator[Outcome, None, None]:
    if engine == "dask":
        import_distributed()  # now, so that a missing Dask fails the call, not the first result

        def on_local_cluster() -> Generator[Outcome, None, None]:
            with dask_client(None, workers) as client:
                yield from run_tasks(client, city, rows, options, in_flight)

        return on_local_cluster()
    if callable(getattr(engine, "submit", None)) and hasattr(engine, "scheduler_info"):
        return run_tasks(engine, city, rows, options, in_flight)
    raise ValueError(f"engine must be 'serial', 'local', 'dask' or a distributed.Client, not {engine!r}")


def total_threads(client: Any) -> int:
    return sum(int(n) for n in client.nthreads().values())


def run_tasks(
    client: Any,
    city: City | CitySource,
    rows: Iterator[Request],
    options: Options,
    in_flight: int | None,
    task: Callable[[Any, Request, Options], dict[str, Any]] = plan_request,
) -> Generator[Outcome, None, None]:
    """``task(city, row, options)`` for every row, at most ``in_flight`` at a time (default four a
    worker thread, so that a million rows are never all on the scheduler at once)."""
    distributed = import_distributed()
    # a loaded City goes to every worker once; tasks then name it by its key
    target = client.scatter(city, broadcast=True, hash=False) if isinstance(city, City) else city
    window = in_flight or max(16, 4 * total_threads(client))
    token = uuid.uuid4().hex[:12]
    # results are fetched by the client's own event loop (with_results): no thread hop per future
    done = distributed.as_completed(with_results=True, raise_errors=False)
    pending: dict[str, Request] = {}
    submitted = 0

    def refill() -> None:
        """Top the window up with one client.map call (one hop to the event loop, not one a task)."""
        nonlocal submitted
        chunk = list(itertools.islice(rows, window - len(pending)))
        if not chunk:
            return
        keys = [f"missionplan-plan-{token}-{submitted + i}" for i in range(len(chunk))]
        submitted += len(chunk)
        pending.update(zip(keys, chunk, strict=True))
        n = len(chunk)
        done.update(client.map(task, [target] * n, chunk, [options] * n, key=keys, pure=False, retries=TASK_RETRIES))

    refill()
    idle_since: float | None = None
    last = time.monotonic()  # when something last came back
    try:
        while pending:
            batch = done.next_batch(block=False)
            if not batch:
                time.sleep(IDLE_POLL_S)
                if time.monotonic() - last >= POLL_S:
                    idle_since, last = _check_workers(client, idle_since, len(pending)), time.monotonic()
                continue
            idle_since, last = None, time.monotonic()
            for future, result in batch:
                if future.status == "cancelled":  # not by us: the scheduler or the connection to it is gone
                    raise ClusterLost(f"the Dask cluster cancelled the batch's tasks ({result!r}); "
                                      "what is done is written, --resume continues")  # fmt: skip
                yield _outcome(future, result, pending.pop(future.key))
            del batch, future, result  # the last references: the cluster may now forget these results
            if len(pending) <= window // 2:
                refill()
    finally:
        if pending:  # interrupted: free the cluster of what this batch no longer wants
            client.cancel(list(done.futures))


def _outcome(future: Any, result: Any, request: Request) -> Outcome:
    if future.status == "error":  # KilledWorker (it killed workers again and again), a bug: (type, exc, tb)
        return Outcome(error_doc(request.id, result[1]))
    doc: dict[str, Any] = result
    return Outcome(doc)


def _check_workers(client: Any, idle_since: float | None, waiting: int) -> float | None:
    """Bounded patience: a cluster with no workers for NO_WORKERS_S ends the batch."""
    try:
        if client.nthreads():
            return None
    except Exception:  # the scheduler does not answer: as good as no workers
        pass
    now = time.monotonic()
    if idle_since is None:
        return now
    if now - idle_since > NO_WORKERS_S:
        raise ClusterLost(f"the Dask cluster has had no workers for {NO_WORKERS_S:g} s; {waiting} requests in "
                          "flight are not planned (--resume continues the batch)")  # fmt: skip
    return idle_since


def run_on_dask(client: Any, fn: Callable[..., Any], items: Sequence[Any],
                progress: Callable[[int], None] | None = None) -> list[Any]:  # fmt: skip
    """``[fn(x) for x in items]`` on the cluster (each a task, retried), in the order of ``items``."""
    distributed = import_distributed()
    futures = client.map(fn, items, pure=False, retries=TASK_RETRIES, key=[f"missionplan-{uuid.uuid4().hex}"
                                                                          for _ in items])  # fmt: skip
    try:
        for done, _ in enumerate(distributed.as_completed(futures), start=1):
            if progress:
                progress(done)
        return list(client.gather(futures))
    except Exception as exc:  # KilledWorker, a lost scheduler: one clear line, not a traceback
        raise ClusterLost(f"the study's runs failed on the Dask cluster: {type(exc).__name__}: {exc}") from None

"""The Dask engine: an existing cluster (``--scheduler``) or a LocalCluster of ``--workers`` processes.

Dask is an optional extra (``pip install 'missionplan[dask]'``); it is imported only here, and
its absence is a BadInput with the install line. A task plans a chunk of rows
(``chunks.plan_chunk``: ``plan_request(source, row, options)`` for each, about 0.75 s of work
in all) with the city's path and height rules, never the city itself, so each worker loads the
city once (``task.city_for``). A loaded City given to the API is scattered once to every
worker instead. A worker that dies loses only its in-flight chunks: the scheduler reruns them
elsewhere (up to ``distributed.scheduler.allowed-failures`` times); a chunk that still fails is
split into single-request tasks, so that only the request that kills workers is an error line.
A single task that raises is retried ``TASK_RETRIES`` times.
"""

from __future__ import annotations

import contextlib
import logging
import time
import uuid
from collections import deque
from collections.abc import Callable, Generator, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from geo.city import City
from missionplan.batch.chunks import ChunkSizer, Task, plan_chunk
from missionplan.batch.requests import Request
from missionplan.batch.task import CitySource, Options, Outcome, error_doc, plan_request
from missionplan.errors import BadInput, MissionPlanError

DASK_MISSING = (
    "--engine dask needs Dask distributed, which is not installed: pip install 'missionplan[dask]' "
    "(or pip install 'dask[distributed]')"
)
CONNECT_TIMEOUT_S = 10.0
NO_WORKERS_S = 120.0  # how long a batch waits for a cluster that has (or is left with) no workers
POLL_S = 5.0  # how often a batch with nothing coming back checks that the cluster still has workers
REFRESH_S = 1.0  # how often the number of worker threads is asked again
# a thread waits for the client between chunks (a few ms of a 0.75 s chunk), but a second chunk
# queued on a worker would share the blame when that worker dies (and make the tail coarser)
CHUNKS_PER_THREAD = 1
TASK_RETRIES = 2


class ClusterLost(MissionPlanError):
    """The cluster went away mid-batch; what is done is written, --resume continues."""


def import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise BadInput(DASK_MISSING) from None
    return distributed


# the LocalCluster's housekeeping, slowed or off: on 2 cores its defaults took 6 % of a core in
# this process (scheduler, nannies) and 4 % in each idle worker, mostly the workers' statistical
# profiler (a stack sample every 10 ms, which also takes the GIL from the planning thread) and
# the 20 ms event-loop health tick; with these, 1 % and 0.4 % (benchmarks/bench_batch.py)
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextmanager
def dask_client(scheduler: str | None, workers: int) -> Iterator[Any]:
    """A client of the cluster at ``scheduler``, or of a LocalCluster on loopback, closed on exit."""
    distributed = import_distributed()
    if scheduler:
        yield from _client(distributed, scheduler, workers)
        return
    import dask

    with dask.config.set(LOCAL_CLUSTER_CONFIG):  # read by the scheduler and nannies, passed to the workers
        yield from _client(distributed, scheduler, workers)


def _client(distributed: Any, scheduler: str | None, workers: int) -> Iterator[Any]:
    cluster = None
    try:
        if scheduler:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        else:
            # one thread a worker: planning is Python under the GIL, so processes give the parallelism
            # its workers' logs stay quiet (their shutdown races log errors): failures come back as error lines
            cluster = distributed.LocalCluster(
                n_workers=max(1, workers),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.CRITICAL,
                preload=["missionplan.batch.dask_worker_setup"],
            )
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
            raise BadInput(
                f"the Dask cluster at {client.scheduler.address} has no workers ({NO_WORKERS_S:g} s waited)"
            ) from None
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
    task: Task = plan_request,
    sizer: ChunkSizer | None = None,
) -> Generator[Outcome, None, None]:
    """``task(city, row, options)`` for every row, in chunks of rows a Dask task (``chunks.py``),
    yielded as each chunk comes back. One chunk a worker thread is in flight (CHUNKS_PER_THREAD),
    and at most ``in_flight`` rows when it is given, so that a million rows are never all on the
    scheduler at once; a worker that dies then takes only the chunk it was planning with it (the
    scheduler counts a death against every task it had given that worker). A chunk
    that fails (its worker died ``allowed-failures`` times: one of its requests may kill
    workers) is split, and its requests planned again one a task: only a request that fails
    alone is an error line."""
    distributed = import_distributed()
    sizer = sizer or ChunkSizer()
    # a loaded City goes to every worker once; tasks then name it by its key
    target = client.scatter(city, broadcast=True, hash=False) if isinstance(city, City) else city
    threads = _Threads(client)
    token = uuid.uuid4().hex[:12]
    # results are fetched by the client's own event loop (with_results): no thread hop per future
    done = distributed.as_completed(with_results=True, raise_errors=False)
    pending: dict[str, tuple[list[Request], bool]] = {}  # key -> the chunk's requests, alone
    ahead: deque[Request] = deque()  # rows read, not yet sent
    alone: deque[Request] = deque()  # requests of a failed chunk, to be sent one a task
    exhausted = False
    sent = 0

    def submit(chunk: list[Request], single: bool) -> None:
        nonlocal sent
        key = f"missionplan-plan-{token}-{sent}"
        sent += 1
        pending[key] = (chunk, single)
        done.add(
            client.submit(plan_chunk, task, target, chunk, options, single, key=key, pure=False, retries=TASK_RETRIES)
        )

    def refill() -> None:
        nonlocal exhausted
        n_threads = threads.get()
        while len(pending) < CHUNKS_PER_THREAD * n_threads:
            rows_out = sum(len(c) for c, _ in pending.values())
            if in_flight is not None and pending and rows_out >= in_flight:
                return
            if alone:
                submit([alone.popleft()], True)
                continue
            need = sizer.lookahead(n_threads)
            while not exhausted and len(ahead) < need:
                row = next(rows, None)
                if row is None:
                    exhausted = True
                else:
                    ahead.append(row)
            if not ahead:
                return
            cap = None if in_flight is None else in_flight - rows_out
            n = sizer.size(n_threads, len(ahead) if exhausted else None, cap)
            submit([ahead.popleft() for _ in range(min(n, len(ahead)))], False)

    idle_since: float | None = None
    try:
        refill()
        while pending:
            batch = _wait(done, POLL_S)
            if not batch:
                idle_since = _check_workers(client, idle_since, sum(len(c) for c, _ in pending.values()))
                continue
            idle_since = None
            for future, result in batch:
                if future.status == "cancelled":  # not by us: the scheduler or the connection to it is gone
                    raise ClusterLost(
                        f"the Dask cluster cancelled the batch's tasks ({result!r}); "
                        "what is done is written, --resume continues"
                    )
                chunk, single = pending.pop(future.key)
                if future.status == "error":  # KilledWorker (it killed workers again and again), a bug
                    if single or len(chunk) == 1:
                        yield Outcome(error_doc(chunk[0].id, result[1]))
                    else:
                        alone.extend(chunk)
                    continue
                docs, seconds = result
                sizer.observe(len(docs), seconds)
                for request, doc in zip(chunk, docs, strict=True):
                    if doc is None:  # it raised among others: alone, it has its retries
                        alone.append(request)
                    else:
                        yield Outcome(doc)
            del batch, future, result  # the last references: the cluster may now forget these results
            refill()
    finally:
        if pending:  # interrupted: free the cluster of what this batch no longer wants
            client.cancel(list(done.futures))


class _Threads:
    """The cluster's worker threads, asked of the scheduler at most once every REFRESH_S."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.value = max(1, total_threads(client))
        self.asked = time.monotonic()

    def get(self) -> int:
        if time.monotonic() - self.asked >= REFRESH_S:
            self.asked = time.monotonic()
            with contextlib.suppress(Exception):  # the scheduler does not answer: _check_workers deals with it
                self.value = max(1, total_threads(self.client))
        return self.value


def _wait(done: Any, timeout: float) -> list[tuple[Any, Any]]:
    """The finished tasks, waiting up to ``timeout`` for one: asleep on the condition the client's
    event loop notifies, not polling (a 2 ms poll took a few % of a core from the workers)."""
    with done.thread_condition:
        if not done.has_ready():
            done.thread_condition.wait(timeout)
    return list(done.next_batch(block=False))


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
        raise ClusterLost(
            f"the Dask cluster has had no workers for {NO_WORKERS_S:g} s; {waiting} requests in "
            "flight are not planned (--resume continues the batch)"
        )
    return idle_since


def run_on_dask(
    client: Any, fn: Callable[..., Any], items: Sequence[Any], progress: Callable[[int], None] | None = None
) -> list[Any]:
    """``[fn(x) for x in items]`` on the cluster (each a task, retried), in the order of ``items``."""
    distributed = import_distributed()
    futures = client.map(
        fn, items, pure=False, retries=TASK_RETRIES, key=[f"missionplan-{uuid.uuid4().hex}" for _ in items]
    )
    try:
        for done, _ in enumerate(distributed.as_completed(futures), start=1):
            if progress:
                progress(done)
        return list(client.gather(futures))
    except Exception as exc:  # KilledWorker, a lost scheduler: one clear line, not a traceback
        raise ClusterLost(f"the study's runs failed on the Dask cluster: {type(exc).__name__}: {exc}") from None

"""The Dask engine's chunks: several requests a task, sized from the measured per-mission time,
shrinking at the tail; results stay with their ids; a request that kills workers or raises is
isolated to its own error line while its chunk-mates are planned. The sizing is checked with
given timings; the engine runs on a real LocalCluster (worker processes under nannies, which
bring a killed worker back)."""

from __future__ import annotations

import itertools
import math
import os
import signal
import time
from collections.abc import Iterator
from typing import Any

import pytest

from missionplan.batch.chunks import GROWTH, ChunkSizer, plan_chunk
from missionplan.batch.requests import Request
from missionplan.batch.task import Options

distributed = pytest.importorskip("distributed")
dask = pytest.importorskip("dask")

WAIT_S = 60.0


def rows(n: int, killer: int | None = None, raiser: int | None = None) -> list[Request]:
    """``n`` requests, each with its own start and goal; one may be named "killer" or "raiser"."""
    out = []
    for i in range(n):
        name = "killer" if i == killer else "raiser" if i == raiser else f"q{i:03d}"
        out.append(Request(name, (47.0 + i / 1000, 8.0, 10.0 + i), (47.5, 8.0 + i / 1000, 20.0)))
    return out


# --- tasks the workers run (module level: the workers import them by reference) -------------------


def echo(city: Any, request: Request, options: Options) -> dict[str, Any]:
    """The request back, after a few ms that vary between requests (so chunks finish out of order)."""
    time.sleep(0.001 * (int(request.start[2]) % 7))
    return {"id": request.id, "start": list(request.start), "goal": list(request.goal), "pid": os.getpid()}


def killing(city: Any, request: Request, options: Options) -> dict[str, Any]:
    if request.id == "killer":
        os.kill(os.getpid(), signal.SIGKILL)
    return echo(city, request, options)


def raising(city: Any, request: Request, options: Options) -> dict[str, Any]:
    if request.id == "raiser":
        raise ValueError("a bug planning this one")
    return echo(city, request, options)


def assert_echoed(docs: dict[str, dict[str, Any]], requests: list[Request]) -> None:
    for request in requests:
        doc = docs[request.id]
        assert (doc["start"], doc["goal"]) == (list(request.start), list(request.goal)), request.id


class Recording(ChunkSizer):
    """A sizer that records each size it gives, with the rows left it was told of."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.given: list[tuple[int, int | None]] = []

    def size(self, threads: int, left: int | None, cap: int | None = None) -> int:
        n = super().size(threads, left, cap)
        self.given.append((n, left))
        return n


# --- the sizing, with given timings ---------------------------------------------------------------


def test_chunks_start_small_and_grow_to_the_target_at_most_doubling() -> None:
    sizer = ChunkSizer(target_s=0.8, first=1, most=256)
    assert sizer.size(2, None) == 1  # nothing measured yet
    sizes = []
    for _ in range(8):
        n = sizer.size(2, None)
        sizes.append(n)
        sizer.observe(n, 0.1 * n)  # 100 ms a mission: the target is 8 a chunk
    assert sizes[:4] == [1, 2, 4, 8]
    assert all(b <= GROWTH * a for a, b in itertools.pairwise(sizes))
    assert sizes[-1] == 8 and sizer.per_mission_s == pytest.approx(0.1)
    fast = ChunkSizer(target_s=0.8, most=50)
    for _ in range(20):
        fast.observe(fast.size(4, None), 1e-6)
    assert fast.wanted() == 50  # never above most, however fast


def test_the_estimate_follows_a_change_in_mission_time() -> None:
    sizer = ChunkSizer(target_s=1.0)
    for _ in range(10):
        sizer.observe(10, 1.0)  # 0.1 s a mission
    assert sizer.wanted() == 10
    for _ in range(10):
        sizer.observe(10, 5.0)  # now 0.5 s a mission
    assert sizer.wanted() == 2


@pytest.mark.parametrize(("total", "threads"), [(100, 2), (37, 2), (500, 8), (5, 2), (1, 1)])
def test_the_tail_shrinks_to_single_requests(total: int, threads: int) -> None:
    sizer = ChunkSizer(target_s=1.0)
    for _ in range(5):
        sizer.observe(10, 1.0)  # 10 a chunk wanted
    left, sizes = total, []
    while left:
        n = sizer.size(threads, left)
        assert 1 <= n <= math.ceil(left / (2 * threads)), (n, left)  # no chunk keeps a thread idle at the end
        sizes.append(n)
        left -= n
    assert sum(sizes) == total and sizes[-1] == 1
    assert sizes == sorted(sizes, reverse=True)  # the wanted size is steady here: only the tail shrinks them
    assert sum(sizer.used.values()) == len(sizes)
    if total >= 4 * threads * 10:
        assert sizes[0] == 10  # far from the end, the measured size


def test_a_chunk_reports_a_raising_request_as_none_and_a_single_one_raises() -> None:
    docs, seconds = plan_chunk(raising, None, rows(4, raiser=1), Options(), alone=False)
    assert [d and d["id"] for d in docs] == ["q000", None, "q002", "q003"] and seconds >= 0
    with pytest.raises(ValueError, match="a bug"):
        plan_chunk(raising, None, rows(2, raiser=1)[1:], Options(), alone=True)


# --- on a LocalCluster ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def two_workers() -> Iterator[Any]:
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        client.wait_for_workers(2, timeout=WAIT_S)
        yield client


def test_chunks_of_every_size_keep_each_result_with_its_id(two_workers: Any) -> None:
    from missionplan.batch.dask_engine import run_tasks

    requests = rows(120)
    sizer = Recording(target_s=0.05)  # a few ms a request: chunks grow from 1 past 10, then shrink
    docs: dict[str, dict[str, Any]] = {}
    for outcome in run_tasks(two_workers, None, iter(requests), Options(), None, task=echo, sizer=sizer):  # type: ignore[arg-type]
        assert outcome.id not in docs, "a result came back twice"
        docs[outcome.id] = outcome.doc
    assert docs.keys() == {r.id for r in requests}
    assert_echoed(docs, requests)
    sizes = [n for n, _ in sizer.given]
    assert sum(sizes) == len(requests) and max(sizes) > 1 and sizes[-1] == 1
    assert len({d["pid"] for d in docs.values()}) == 2, "one worker did all the work"


def test_a_request_that_raises_is_an_error_line_and_its_chunk_mates_are_planned(two_workers: Any) -> None:
    from missionplan.batch.dask_engine import run_tasks

    requests = rows(12, raiser=5)
    sizer = ChunkSizer(first=4, most=4)
    outcomes = list(run_tasks(two_workers, None, iter(requests), Options(), None, task=raising, sizer=sizer))  # type: ignore[arg-type]
    docs = {o.id: o.doc for o in outcomes}
    assert len(outcomes) == len(docs) == 12
    assert docs["raiser"]["kind"] == "ValueError" and docs["raiser"]["exit_code"] == 1
    assert [o.id for o in outcomes if not o.planned] == ["raiser"]
    assert_echoed(docs, [r for r in requests if r.id != "raiser"])


def test_a_request_that_kills_workers_is_isolated_to_one_error_line(tmp_path: Any) -> None:
    """One worker thread, so that the only task on the worker when it dies is the killing one's:
    its chunk fails (2 deaths, allowed-failures 1), is split, and only the killer fails alone."""
    from missionplan.batch.dask_engine import run_tasks

    requests = rows(12, killer=5)
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 1}),
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        client.wait_for_workers(1, timeout=WAIT_S)
        sizer = Recording(first=4, most=4)
        outcomes = list(run_tasks(client, None, iter(requests), Options(), None, task=killing, sizer=sizer))  # type: ignore[arg-type]
    docs = {o.id: o.doc for o in outcomes}
    assert len(outcomes) == len(docs) == 12
    assert [o.id for o in outcomes if not o.planned] == ["killer"]
    assert docs["killer"]["kind"] == "KilledWorker" and docs["killer"]["exit_code"] == 1  # --resume retries it
    assert_echoed(docs, [r for r in requests if r.id != "killer"])
    assert sizer.given[1][0] == 4, "the killer's chunk had chunk-mates"
    assert len({d["pid"] for d in docs.values() if "pid" in d}) >= 2, "the worker was not killed and brought back"


def worker_config() -> tuple[bool, str]:
    return dask.config.get("distributed.worker.profile.enabled"), dask.config.get("distributed.admin.tick.interval")


def test_the_local_cluster_is_one_thread_a_process_without_the_profiler() -> None:
    from missionplan.batch.dask_engine import LOCAL_CLUSTER_CONFIG, dask_client

    before = dask.config.get("distributed.worker.profile.enabled")
    with dask_client(None, 2) as client:
        client.wait_for_workers(2, timeout=WAIT_S)
        assert sorted(client.nthreads().values()) == [1, 1]
        tick = LOCAL_CLUSTER_CONFIG["distributed.admin.tick.interval"]
        assert set(client.run(worker_config).values()) == {(False, tick)}
        assert len(set(client.run(os.getpid).values())) == 2
    assert dask.config.get("distributed.worker.profile.enabled") == before, "the settings outlived the cluster"

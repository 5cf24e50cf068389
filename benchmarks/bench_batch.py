"""Many missions at once: throughput of the batch engines side by side (issue "missionplan batch").

    python benchmarks/bench_batch.py [--city PATH] [--missions 500] [--workers 2] [--repeats 3] [--unchunked]

Plans the same MISSIONS requests (between street points of the city, 60-150 m apart) with
  serial   one process, one mission after another, the city loaded once (plan_many "serial"), in a
           process of its own (not the one running the Dask client)
  local    --engine local: a process pool of --workers, started for the batch (its start counted)
  dask     a Dask LocalCluster of --workers one-thread processes, started once beforehand, as a
           standing cluster is (its start-up is printed separately: what --engine dask without
           --scheduler pays once per batch), requests sent in adaptive chunks (batch/chunks.py)
  dask 1/task  (--unchunked) the same cluster, one request a task: the engine before chunking
interleaved in each of --repeats rounds so that all see the same machine load, and prints
medians: missions/s, each engine's speed-up over serial and dask's over local (medians of the
per-round ratios), the chunk sizes used, and the CPU this process (the Dask client and the
LocalCluster's scheduler) spent a mission. Dask's per-mission overhead is measured twice:
trivial tasks (same chunking, same shipping of requests and the options, no planning) and
(dask time - local time) / missions. Then where one mission's time goes (the
pipeline's own timings), which is what a map shared between requests could save. The load
average is printed before and after: the target (both engines at least 1.7x serial on 2 cores)
needs the cores to be free.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import pickle
import statistics
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import missionplan  # noqa: E402
from geo.frame import LocalFrame  # noqa: E402
from missionplan.batch import plan_many  # noqa: E402
from missionplan.batch.chunks import ChunkSizer, plan_chunk  # noqa: E402
from missionplan.batch.dask_engine import dask_client, run_tasks  # noqa: E402
from missionplan.batch.requests import Request, parse_row  # noqa: E402
from missionplan.batch.task import CitySource, Options, plan_request  # noqa: E402


def street_requests(path: str, n: int, seed: int = 0, alt: float = 12.0) -> list[Request]:
    city = missionplan.load(path)
    lon0, lat0, lon1, lat1 = city.bbox
    frame = LocalFrame((lat0 + lat1) / 2, (lon0 + lon1) / 2)
    footprints = city.buildings.projected(frame).footprints
    (x0, y0, _), (x1, y1, _) = frame.to_enu([[lat0, lon0, 0.0], [lat1, lon1, 0.0]])
    grid = np.array([(x, y) for x in np.arange(x0 + 10, x1 - 10, 12.0) for y in np.arange(y0 + 10, y1 - 10, 12.0)])
    free = grid[shapely.distance(shapely.points(grid)[:, None], footprints[None, :]).min(axis=1) > 5.0]
    rng = np.random.default_rng(seed)
    rows: list[Request] = []
    while len(rows) < n:
        i, j = rng.integers(len(free), size=2)
        if 60 < np.linalg.norm(free[i] - free[j]) < 150:
            (la, lo, _), (lb, lob, _) = frame.to_lla(np.array([[*free[i], 0.0], [*free[j], 0.0]]))
            ends = {"start": f"{la:.7f},{lo:.7f},{alt:g}", "goal": f"{lb:.7f},{lob:.7f},{alt:g}"}
            rows.append(parse_row({"id": f"r{len(rows):04d}", **ends}, "generated"))
    return rows


def trivial(city: Any, request: Request, options: Options) -> dict[str, Any]:
    """A task that ships what a planning task ships and returns at once."""
    return {"id": request.id, "error": "trivial", "exit_code": 0, "kind": "none"}


CPU: dict[str, list[float]] = {}  # engine -> this process's CPU seconds in each run


def timed(outcomes: Any) -> tuple[float, dict[str, dict[str, Any]]]:
    t0 = time.perf_counter()
    docs = {o.id: o.doc for o in outcomes}
    return time.perf_counter() - t0, docs


def on_dask(client: Any, source: CitySource, rows: list[Request], sizer: ChunkSizer, task: Any = plan_request) -> Any:
    return run_tasks(client, source, iter(rows), Options(), None, task=task, sizer=sizer)


def one_run(
    name: str, client: Any, source: CitySource, rows: list[Request], workers: int, sizer: ChunkSizer | None
) -> tuple[float, dict[str, dict[str, Any]]]:
    if name == "serial":
        return serial_elsewhere(source, rows)
    if name == "local":
        return timed(plan_many(source, rows, "local", workers=workers))
    assert sizer is not None
    return timed(on_dask(client, source, rows, sizer, trivial if name == "dask trivial" else plan_request))


def sizes_text(used: Counter[int]) -> str:
    return ", ".join(f"{n}x{size}" for size, n in sorted(used.items(), reverse=True))


def _spin(n: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i % 7
    return time.perf_counter() - t0


def capacity(pool: ProcessPoolExecutor, workers: int, n: int = 3_000_000) -> float:
    """How many cores' worth of CPU ``workers`` processes get right now: ``workers`` on an idle
    machine, less while other jobs take a share. No speed-up can exceed it."""
    alone = pool.submit(_spin, n).result()
    together = [f.result() for f in [pool.submit(_spin, n) for _ in range(workers)]]
    return workers * alone / max(together)


def serial_elsewhere(source: CitySource, rows: list[Request]) -> tuple[float, dict[str, dict[str, Any]]]:
    """The serial run in a fresh process: this one runs the Dask client's event loop thread, which
    would take the GIL from the planning now and then and make the baseline look slower."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_serial, source, rows).result()


def _serial(source: CitySource, rows: list[Request]) -> tuple[float, dict[str, dict[str, Any]]]:
    missionplan.load(source.path)  # the imports and first load happen before the clock starts, as in a pool
    return timed(plan_many(source, rows, "serial"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--city", default=str(ROOT / "examples" / "city.geojson"))
    ap.add_argument("--missions", type=int, default=500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--unchunked", action="store_true", help="also run Dask with one request a task")
    args = ap.parse_args()

    rows = street_requests(args.city, args.missions)
    source = CitySource(args.city)
    n, w = len(rows), args.workers
    print(f"{n} missions over {args.city}, {w} workers, {args.repeats} rounds; {os.cpu_count()} CPUs")
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    engines = ["serial", "local", "dask"] + (["dask 1/task"] if args.unchunked else [])
    times: dict[str, list[float]] = {k: [] for k in [*engines, "dask trivial", "capacity"]}
    used: dict[str, Counter[int]] = {"dask": Counter(), "dask trivial": Counter()}
    reference: dict[str, dict[str, Any]] | None = None
    probe = ProcessPoolExecutor(w, mp_context=multiprocessing.get_context("spawn"))
    t0 = time.perf_counter()
    with dask_client(None, w) as client:
        client.wait_for_workers(w, timeout=60)
        startup = time.perf_counter() - t0
        for _ in range(args.repeats):
            times["capacity"].append(capacity(probe, w))
            sizers = {"dask": ChunkSizer(), "dask trivial": ChunkSizer(), "dask 1/task": ChunkSizer(first=1, most=1)}
            for name in [*engines, "dask trivial"]:
                cpu0 = time.process_time()
                seconds, docs = one_run(name, client, source, rows, w, sizers.get(name))
                CPU.setdefault(name, []).append(time.process_time() - cpu0)
                times[name].append(seconds)
                if name in used:
                    used[name] += sizers[name].used
                if name == "dask trivial":
                    continue
                assert len(docs) == n, (name, len(docs))
                if reference is None:
                    reference = docs
                assert all(docs[k]["waypoints"] == reference[k]["waypoints"] for k in reference), name
        times["capacity"].append(capacity(probe, w))
    probe.shutdown()
    assert reference is not None
    print("load average after:  {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))

    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"\n{'engine':14s} {'median s':>9s} {'missions/s':>11s} {'vs serial':>10s} {'driver CPU':>11s}   runs (s)")
    for name in engines:
        rate = n / med[name]
        runs_text = " ".join(f"{t:.2f}" for t in times[name])
        cpu = 1000 * statistics.median(CPU[name]) / n
        print(f"{name:14s} {med[name]:9.2f} {rate:11.2f} {med['serial'] / med[name]:9.2f}x {cpu:8.2f} ms   {runs_text}")
    print("  driver CPU: this process's CPU a mission (the Dask client and the LocalCluster's scheduler run here)")

    def ratio(a: str, b: str) -> float:
        return statistics.median(x / y for x, y in zip(times[a], times[b], strict=True))

    ratios = {k: ratio("serial", k) for k in engines[1:]}
    print(
        "speed-up over serial, median of the per-round ratios: "
        + ", ".join(f"{k} {v:.2f}x" for k, v in ratios.items())
        + f" (target 1.7x); dask / local {ratio('local', 'dask'):.2f}"
        + (f"; chunked / one a task {ratio('dask 1/task', 'dask'):.2f}" if args.unchunked else "")
    )
    cap = med["capacity"]
    print(
        f"CPU that {w} processes got (a spin loop before each round and at the end): median {cap:.2f} cores ("
        + " ".join(f"{c:.2f}" for c in times["capacity"])
        + "); "
        + ", ".join(f"{k} reached {v / cap:.0%}" for k, v in ratios.items())
        + " of that ceiling"
    )
    rounds = args.repeats
    print(f"dask chunk sizes, all {rounds} rounds (chunks x requests): {sizes_text(used['dask'])}")
    print(f"  trivial tasks: {sizes_text(used['dask trivial'])}")
    for k in sorted({1, max(used["dask"])}):
        shipped = len(pickle.dumps((plan_chunk, plan_request, source, rows[:k], Options(), False)))
        print(f"  shipped a task of {k} (functions, city source, requests, options): {shipped} bytes")
    print(f"Dask LocalCluster start-up ({w} workers): {startup:.2f} s, once per batch without --scheduler")
    print(
        f"Dask per-mission overhead: trivial tasks {1000 * med['dask trivial'] / n:.2f} ms of batch time each "
        f"({n / med['dask trivial']:.0f} missions/s); (dask - local) / missions "
        f"{1000 * (med['dask'] - med['local']) / n:+.2f} ms (target < 20 ms)"
    )

    stages = ("load_s", "map_s", "plan_s", "prune_s", "verify_s")
    per = {s: statistics.median(d["timings_s"].get(s, 0.0) for d in reference.values()) for s in stages}
    total = sum(per.values())
    print(
        "\none mission, median of each stage (serial run): "
        + ", ".join(f"{s[:-2]} {1000 * v:.1f} ms ({v / total:.0%})" for s, v in per.items())
    )
    print("  load = projecting the city into the mission's frame (the city itself is loaded once a process);")
    print("  map = building the voxel map: all a map shared between same-start requests could save")


if __name__ == "__main__":
    main()

"""Many missions at once: throughput of the batch engines side by side (issue "missionplan batch").

    python benchmarks/bench_batch.py [--city PATH] [--missions 500] [--workers 2] [--repeats 3]

Plans the same MISSIONS requests (between street points of the city, 60-150 m apart) with
  serial   one process, one mission after another, the city loaded once (plan_many "serial"), in a
           process of its own (not the one running the Dask client)
  local    --engine local: a process pool of --workers, started for the batch (its start counted)
  dask     a Dask LocalCluster of --workers one-thread processes, started once beforehand, as a
           standing cluster is (its start-up is printed separately: what --engine dask without
           --scheduler pays once per batch)
interleaved in each of --repeats rounds so that all see the same machine load, and prints
medians: missions/s, and each engine's speed-up over serial. Dask's per-mission overhead is
measured twice: trivial tasks (same window, same shipping of a request and the options, no
planning) and (dask time - local time) / missions. Then where one mission's time goes (the
pipeline's own timings), which is what a map shared between requests could save. The load
average is printed before and after: the target (both engines at least 1.7x serial on 2 cores)
needs the cores to be free.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import sys
import time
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
from missionplan.batch.dask_engine import dask_client, run_tasks  # noqa: E402
from missionplan.batch.engines import CitySource, Options  # noqa: E402
from missionplan.batch.requests import Request, parse_row  # noqa: E402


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


def timed(outcomes: Any) -> tuple[float, dict[str, dict[str, Any]]]:
    t0 = time.perf_counter()
    docs = {o.id: o.doc for o in outcomes}
    return time.perf_counter() - t0, docs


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
    args = ap.parse_args()

    rows = street_requests(args.city, args.missions)
    source = CitySource(args.city)
    n, w = len(rows), args.workers
    print(f"{n} missions over {args.city}, {w} workers, {args.repeats} rounds; {os.cpu_count()} CPUs")
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    times: dict[str, list[float]] = {"serial": [], "local": [], "dask": [], "dask trivial": [], "capacity": []}
    reference: dict[str, dict[str, Any]] | None = None
    probe = ProcessPoolExecutor(w, mp_context=multiprocessing.get_context("spawn"))
    t0 = time.perf_counter()
    with dask_client(None, w) as client:
        client.wait_for_workers(w, timeout=60)
        startup = time.perf_counter() - t0
        for _ in range(args.repeats):
            times["capacity"].append(capacity(probe, w))
            runs = {
                "serial": lambda: serial_elsewhere(source, rows),
                "local": lambda: timed(plan_many(source, rows, "local", workers=w)),
                "dask": lambda: timed(plan_many(source, rows, client)),
                "dask trivial": lambda: timed(run_tasks(client, source, iter(rows), Options(), None, task=trivial)),
            }
            for name, run in runs.items():
                seconds, docs = run()
                times[name].append(seconds)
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
    print(f"\n{'engine':14s} {'median s':>9s} {'missions/s':>11s} {'vs serial':>10s}   runs (s)")
    for name in ("serial", "local", "dask"):
        rate = n / med[name]
        runs_text = " ".join(f"{t:.2f}" for t in times[name])
        print(f"{name:14s} {med[name]:9.2f} {rate:11.2f} {med['serial'] / med[name]:9.2f}x   {runs_text}")
    ratios = {
        k: statistics.median(s / t for s, t in zip(times["serial"], times[k], strict=True)) for k in ("local", "dask")
    }
    print(
        f"speed-up over serial, median of the per-round ratios: local {ratios['local']:.2f}x, "
        f"dask {ratios['dask']:.2f}x (target 1.7x)"
    )
    cap = med["capacity"]
    print(
        f"CPU that {w} processes got (a spin loop before each round and at the end): median {cap:.2f} cores ("
        + " ".join(f"{c:.2f}" for c in times["capacity"])
        + f"); local reached {ratios['local'] / cap:.0%} and dask {ratios['dask'] / cap:.0%} of that ceiling"
    )
    print(f"Dask LocalCluster start-up ({w} workers): {startup:.2f} s, once per batch without --scheduler")
    print(
        f"Dask per-mission overhead: trivial tasks {1000 * med['dask trivial'] / n:.2f} ms of batch time each "
        f"({n / med['dask trivial']:.0f} tasks/s); (dask - local) / missions "
        f"{1000 * (med['dask'] - med['local']) / n:+.2f} ms (target < 20 ms)"
    )

    stages = ("load_s", "map_s", "plan_s", "prune_s", "verify_s")
    per = {s: statistics.median(d["timings_s"].get(s, 0.0) for d in reference.values()) for s in stages}
    total = sum(per.values())
    print("\none mission, median of each stage (serial run): "
          + ", ".join(f"{s[:-2]} {1000 * v:.1f} ms ({v / total:.0%})" for s, v in per.items()))  # fmt: skip
    print("  load = projecting the city into the mission's frame (the city itself is loaded once a process);")
    print("  map = building the voxel map: all a map shared between same-start requests could save")


if __name__ == "__main__":
    main()

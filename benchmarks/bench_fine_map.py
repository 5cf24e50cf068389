"""The 1 m map against the 2 m map on whole cities: whole-process time, stages, and what 1 m buys.

    python benchmarks/bench_fine_map.py [--routes 2,5,10] [--resolutions 1,2] [--repeat 3] [--cities synthetic,boston]

The real command in a fresh process, ``python -m missionplan --city CITY --start ... --goal ...
--algo astar --max-range 20000 --resolution R --json -``, over the two cities and the routes that
``bench_city_scale.py`` builds (the synthetic 8 km city of 55k buildings, and Boston's real
footprints tiled 6 x 7). Printed per case: the median wall time of ``--repeat`` runs, that run's
stages from ``timings_s`` (the rest is imports, reading the file, the failsafe-RTL check and writing), the A* stats
(expansions, and the weight when it turned to weighted A*), the path length next to the straight
line, and the least clearance to the real buildings; then, per route, what the finer map changes
in length and clearance.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_city_scale as city_scale

ROOT = city_scale.ROOT


def run(city: Path, start: list[float], goal: list[float], resolution: float) -> dict[str, Any]:
    """One run of the real command in a fresh process: its JSON plus wall time, peak RSS, exit code."""
    cmd = [
        sys.executable,
        "-m",
        "missionplan",
        "--city",
        str(city),
        "--start",
        ",".join(map(str, start)),
        "--goal",
        ",".join(map(str, goal)),
        "--algo",
        "astar",
        "--max-range",
        "20000",
        "--resolution",
        f"{resolution:g}",
        "--json",
        "-",
    ]
    # stdout to a file, not a pipe: os.wait4 gives this child's own peak RSS, and nothing can block
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        out.seek(0)
        err.seek(0)
        text, stderr = out.read().decode(), err.read().decode().strip()
    try:
        doc: dict[str, Any] = json.loads(text)
    except ValueError:
        doc = {}
    doc["_wall_s"], doc["_rss_mb"] = wall, usage.ru_maxrss / 1024.0
    doc["_exit"] = os.waitstatus_to_exitcode(status)
    doc["_stderr"] = stderr.splitlines()[-1:] if stderr else []
    return doc


def median_run(city: Path, start: list[float], goal: list[float], resolution: float, repeat: int) -> dict[str, Any]:
    """The run with the median wall time of ``repeat``, with the median wall time itself."""
    docs = sorted((run(city, start, goal, resolution) for _ in range(repeat)), key=lambda d: d["_wall_s"])
    doc = docs[len(docs) // 2]
    doc["_median_s"] = statistics.median(d["_wall_s"] for d in docs)
    doc["_walls"] = [d["_wall_s"] for d in docs]
    return doc


def straight(doc: dict[str, Any]) -> float:
    s, g = doc["start"], doc["goal"]
    return math.dist((s["e"], s["n"], s["u"]), (g["e"], g["n"], g["u"]))


HEADER = (
    f"  {'route':<6} {'res':>4} {'wall':>6} {'rss':>5} | {'load':>5} {'map':>5} {'plan':>5} {'prune':>5} "
    f"{'verify':>6} {'rest':>5} | {'expanded':>10} {'weight':>6} | {'length':>8} {'straight':>8} {'clear':>5}"
)


def row(route: str, resolution: float, doc: dict[str, Any]) -> str:
    if "metrics" not in doc:
        return f"  {route:<6} {resolution:>3g}m exit {doc['_exit']}: {' '.join(doc['_stderr'])}"
    t = doc["timings_s"]
    stages = [t.get(k, 0.0) for k in ("load_s", "map_s", "plan_s", "prune_s", "verify_s")]
    planner = doc.get("planner") or {}
    weight = planner.get("weight", 1.0)
    flag = "" if doc["constraints"]["ok"] else "  VIOLATED"
    return (
        f"  {route:<6} {doc['map']['resolution_m']:>3g}m {doc['_median_s']:5.2f}s {doc['_rss_mb']:5.0f} | "
        + " ".join(f"{s:5.2f}" for s in stages[:4])
        + f" {stages[4]:6.2f} {doc['_wall_s'] - sum(stages):5.2f} | "
        f"{planner.get('nodes_expanded', 0):>10,} {'' if weight == 1 else f'x{weight:g}':>6} | "
        f"{doc['metrics']['path_length_m']:8.1f} {straight(doc):8.1f} {doc['clearance']['min_m']:5.2f}{flag}"
    )


def compare(route: str, by_res: dict[float, dict[str, Any]]) -> str | None:
    """What the finest resolution buys over the coarsest, on one route."""
    ok = {r: d for r, d in by_res.items() if "metrics" in d}
    if len(ok) < 2:
        return None
    fine, coarse = ok[min(ok)], ok[max(ok)]
    dl = fine["metrics"]["path_length_m"] - coarse["metrics"]["path_length_m"]
    dc = fine["clearance"]["min_m"] - coarse["clearance"]["min_m"]
    dt = fine["_median_s"] - coarse["_median_s"]
    return (
        f"  {route:<6} {min(ok):g} m vs {max(ok):g} m: length {dl:+.1f} m "
        f"({100 * dl / coarse['metrics']['path_length_m']:+.2f} %), clearance {dc:+.2f} m, time {dt:+.2f} s"
    )


def as_parquet(geojson: Path) -> Path:
    """The city converted to GeoParquet once (beside its GeoJSON, in the benchmark's cache)."""
    out = geojson.with_suffix(".parquet")
    if not out.exists() or out.stat().st_mtime < geojson.stat().st_mtime:
        subprocess.run([sys.executable, "-m", "missionplan", "city", "convert", str(geojson), str(out)], check=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--routes", default="2,5,10", help="route lengths in km")
    ap.add_argument("--resolutions", default="1,2", help="map resolutions in metres")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case (the median is printed)")
    ap.add_argument("--cities", default="synthetic,boston", help="synthetic, boston, or both")
    ap.add_argument(
        "--format",
        choices=("geojson", "parquet"),
        default="geojson",
        help="plan from the GeoJSON, or from it converted to GeoParquet (missionplan city convert), read by region",
    )
    args = ap.parse_args()
    city_scale.CACHE.mkdir(parents=True, exist_ok=True)
    km = [float(k) for k in args.routes.split(",")]
    resolutions = [float(r) for r in args.resolutions.split(",")]
    cities = {
        "synthetic": ("synthetic 8 km x 8 km, 55k buildings", city_scale.synthetic_city, 30.0),
        "boston": ("Boston tiled 6 x 7, 38k real buildings", city_scale.tiled_city, 12.0),
    }
    summary: list[str] = []
    for key in args.cities.split(","):
        title, make, alt = cities[key]
        geojson = make()
        city = geojson if args.format == "geojson" else as_parquet(geojson)
        print(f"\n{title}, {city.name} ({city.stat().st_size / 1e6:.1f} MB); medians of {args.repeat}")
        print(HEADER)
        summary.append(title)
        for label, start, goal in city_scale.routes(geojson, km, alt):
            route = label.replace(" ", "")
            by_res = {}
            for resolution in resolutions:
                by_res[resolution] = median_run(city, start, goal, resolution, args.repeat)
                print(row(route, resolution, by_res[resolution]), flush=True)
            line = compare(route, by_res)
            if line:
                summary.append(line)
    print("\nWhat the finer map buys (length and least clearance to the real buildings; + is more):")
    print("\n".join(summary))
    print("\n(wall: median whole-process time; rss: peak MB; stages: --json timings_s; rest: imports, reading, RTL)")


if __name__ == "__main__":
    main()

"""City scale: whole-process time, stage times, peak memory and path quality over whole-city files.

    python benchmarks/bench_city_scale.py [--routes 2,5,10] [--skip-planners]

Two cities, each with routes of about 2, 5 and 10 km, planned by the real command in a fresh
process with the default options (``--max-range 20000`` so that range is not the limit):
- the issue's synthetic city: ``missionplan city --size 8000 8000 --coverage 0.4 --seed 3``
  (55,072 buildings, 14 MB);
- a real-data city: the bundled Boston Overture extract (918 real footprints, with its missing
  heights, float-noise heights, holes, tiny sheds and nested properties) tiled 6 x 7, about
  38,500 buildings over 5.5 km x 8.7 km, written by ``tiled_city``.

Printed per route: wall time and peak RSS of the whole process, the stages (load, map, plan,
prune, verify, failsafe: the remainder), the resolution, the path length next to the straight-
line distance (the lower bound), and the shortest path RRT* and PSO find on the same case.
Side by side in the same run: the map that today's 16 M-voxel dense budget allowed (8 m on the
10 km route), and the brute-force failsafe-RTL check on the 2 km routes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geo import LocalFrame, load_city  # noqa: E402
from missionplan.study.citygen import CitySpec, generate_city  # noqa: E402

CACHE = ROOT / "results" / "bench_city"
BOSTON = ROOT / "examples" / "cities" / "boston-overture" / "boston_repaired.geojson"
SYNTHETIC = CitySpec(width_m=8000, height_m=8000, coverage=0.4, seed=3)
OLD_DENSE_BUDGET = 16_000_000  # voxels: what the dense map allowed before the column map


def synthetic_city() -> Path:
    path = CACHE / "synthetic_8km.geojson"
    if not path.exists():
        path.write_text(json.dumps(generate_city(SYNTHETIC)))
    return path


def tiled_city(nx: int = 6, ny: int = 7) -> Path:
    """Boston's real footprints repeated on a grid of tiles, 20 m apart, properties kept."""
    path = CACHE / f"boston_tiled_{nx}x{ny}.geojson"
    if path.exists():
        return path
    doc = json.loads(BOSTON.read_text())
    geoms = shapely.from_geojson([json.dumps(f["geometry"]) for f in doc["features"]])
    lon0, lat0, lon1, lat1 = shapely.total_bounds(geoms)
    step_lon = (lon1 - lon0) * 1.02
    step_lat = (lat1 - lat0) * 1.02
    features = []
    for i in range(nx):
        for j in range(ny):
            moved = shapely.transform(geoms, lambda xy, i=i, j=j: xy + np.array([i * step_lon, j * step_lat]))
            for f, g in zip(doc["features"], moved, strict=True):
                props = dict(f["properties"])
                if "id" in props:
                    props["id"] = f"{props['id']}-{i}-{j}"
                features.append({"type": "Feature", "properties": props, "geometry": json.loads(shapely.to_geojson(g))})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def free_point(buildings: Any, tree: shapely.STRtree, frame: LocalFrame, e: float, n: float) -> tuple[float, float]:
    """The point nearest (e, n) on a spiral that is at least 6 m from every footprint, as lat, lon."""
    for radius in np.arange(0.0, 400.0, 2.0):
        for angle in np.linspace(0, 2 * math.pi, max(1, int(radius)), endpoint=False):
            x, y = e + radius * math.cos(angle), n + radius * math.sin(angle)
            if len(tree.query(shapely.Point(x, y), predicate="dwithin", distance=6.0)) == 0:
                lon, lat = frame.en_to_lonlat([x], [y])
                return float(lat[0]), float(lon[0])
    raise RuntimeError(f"no free point near {e:.0f}, {n:.0f}")


def routes(path: Path, km: list[float], alt: float) -> list[tuple[str, list[float], list[float]]]:
    """Routes of about ``km`` kilometres from near the south-west corner along the diagonal."""
    city = load_city(path)
    lon0, lat0, lon1, lat1 = city.bbox
    frame = LocalFrame((lat0 + lat1) / 2, (lon0 + lon1) / 2)
    footprints = city.buildings.projected(frame).footprints
    tree = shapely.STRtree(footprints)
    e, n = frame.lonlat_to_en([lon0, lon1], [lat0, lat1])
    x0, x1, y0, y1 = float(e[0]), float(e[1]), float(n[0]), float(n[1])
    start = (x0 + 150.0, y0 + 150.0)
    direction = np.array([x1 - x0, y1 - y0]) / math.hypot(x1 - x0, y1 - y0)
    s_lat, s_lon = free_point(city.buildings, tree, frame, *start)
    out = []
    for k in km:
        gx, gy = np.array(start) + direction * k * 1000.0
        g_lat, g_lon = free_point(city.buildings, tree, frame, gx, gy)
        out.append((f"{k:g} km", [s_lat, s_lon, alt], [g_lat, g_lon, alt]))
    return out


def run(city: Path, start: list[float], goal: list[float], *extra: str) -> dict[str, Any]:
    """The real command in a fresh process: its JSON, wall time and peak RSS."""
    out = CACHE / "run.json"
    ends = ["--start", ",".join(map(str, start)), "--goal", ",".join(map(str, goal))]
    cmd = [
        sys.executable,
        "-m",
        "missionplan.frontends.cli.command",
        "--geojson",
        str(city),
        "--max-range",
        "20000",
        "--quiet",
        *ends,
        "--json",
        str(out),
        *extra,
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    stderr = proc.stderr.read().decode() if proc.stderr else ""
    doc: dict[str, Any] = json.loads(out.read_text()) if out.exists() else {}
    out.unlink(missing_ok=True)
    doc["_wall_s"], doc["_rss_mb"] = wall, usage.ru_maxrss / 1024.0
    doc["_exit"] = os.waitstatus_to_exitcode(status)
    doc["_stderr"] = stderr.strip().splitlines()[-1:] if stderr.strip() else []
    return doc


def old_dense_resolution(doc: dict[str, Any]) -> float:
    """The resolution today's dense 16 M-voxel budget allowed over the same region."""
    region = doc["map"]["region_enu"]
    w, h = region["xmax"] - region["xmin"], region["ymax"] - region["ymin"]
    for r in (1.0, 2.0, 4.0, 5.0, 8.0, 10.0):
        if math.ceil(w / r) * math.ceil(h / r) * math.floor(120 / r) <= OLD_DENSE_BUDGET:
            return r
    return 10.0


def straight(doc: dict[str, Any]) -> float:
    s, g = doc["start"], doc["goal"]
    return math.dist((s["e"], s["n"], s["u"]), (g["e"], g["n"], g["u"]))


def describe(label: str, doc: dict[str, Any]) -> str:
    if "metrics" not in doc:
        return f"  {label:<22} exit {doc['_exit']}: {' '.join(doc['_stderr'])}"
    t = doc["timings_s"]
    staged = sum(t.get(k, 0.0) for k in ("load_s", "map_s", "plan_s", "prune_s", "verify_s"))
    m = doc["metrics"]
    return (
        f"  {label:<22} wall {doc['_wall_s']:5.2f} s  rss {doc['_rss_mb']:6.0f} MB | load {t['load_s']:.2f} "
        f"map {t['map_s']:.2f} plan {t['plan_s']:.2f} prune {t['prune_s']:.2f} verify {t['verify_s']:.2f} "
        f"failsafe+rest {doc['_wall_s'] - staged:.2f} | {doc['map']['resolution_m']:g} m | "
        f"length {m['path_length_m']:.1f} m (straight {straight(doc):.1f}) clearance {m['min_clearance_m']:.2f} m"
        + ("" if doc["constraints"]["ok"] else "  VIOLATED")
    )


def brute_force_failsafe(city: Path, doc: dict[str, Any]) -> float:
    """Seconds for the failsafe-RTL check the old way: every route point against every building."""
    from rtl_bruteforce import check_failsafe_rtl_bruteforce

    frame = LocalFrame(doc["frame"]["origin"]["lat"], doc["frame"]["origin"]["lon"])
    buildings = load_city(city).buildings.projected(frame)
    route = np.array([[w["e"], w["n"], w["u"]] for w in doc["waypoints"]])
    t0 = time.perf_counter()
    check_failsafe_rtl_bruteforce(route, buildings, 30.0, 1.0)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--routes", default="2,5,6,10", help="route lengths in km")
    ap.add_argument("--skip-planners", action="store_true", help="only A* (no RRT*/PSO comparison)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of the default A* command per route (median)")
    args = ap.parse_args()
    CACHE.mkdir(parents=True, exist_ok=True)
    km = [float(k) for k in args.routes.split(",")]
    cases = [
        ("synthetic 8 km x 8 km, 55k buildings", synthetic_city(), 30.0),
        ("Boston tiled 6 x 7, 38k real buildings", tiled_city(), 12.0),
    ]
    for title, city, alt in cases:
        print(f"\n{title} ({city.stat().st_size / 1e6:.1f} MB)")
        for label, start, goal in routes(city, km, alt):
            docs = [run(city, start, goal) for _ in range(args.repeat)]
            docs.sort(key=lambda d: d["_wall_s"])
            doc = docs[len(docs) // 2]
            print(describe(f"{label} A* (default)", doc))
            if "metrics" not in doc:
                continue
            lengths = {"astar": doc["metrics"]["path_length_m"]}
            if not args.skip_planners:
                for algo in ("rrtstar", "pso"):
                    other = run(city, start, goal, "--algo", algo, "--seed", "1")
                    print(describe(f"{label} {algo}", other))
                    if "metrics" in other and other["constraints"]["ok"]:
                        lengths[algo] = other["metrics"]["path_length_m"]
                best = min(lengths.values())
                print(
                    f"  {'':<22} A* is {100 * (lengths['astar'] / best - 1):+.2f} % from the best planner "
                    f"({min(lengths, key=lengths.__getitem__)}, {best:.1f} m)"
                )
            coarse = old_dense_resolution(doc)
            print(describe(f"{label} old budget {coarse:g} m", run(city, start, goal, "--resolution", str(coarse))))
            if label.startswith("2 km"):
                print(f"  {'':<22} brute-force failsafe-RTL check: {brute_force_failsafe(city, doc):.1f} s")
    print("\n(medians of --repeat runs; whole-process wall time and peak RSS from os.wait4)")


if __name__ == "__main__":
    main()

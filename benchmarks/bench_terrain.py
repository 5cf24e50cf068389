"""What a DEM costs: the whole process with and without --dem, at the paper's scale and city scale.

    python benchmarks/bench_terrain.py [--repeat 3] [--routes 2,10]

The example city and the issue's synthetic 8 km city (``bench_city_scale``'s), each over a
synthetic relief written by ``missionplan city --relief``'s generator (60 m of hills for the
example, 150 m for the city). Each case runs the real command in a fresh process, alternating
flat and DEM runs, and prints the medians of the stages (load includes reading the DEM; map,
plan, prune, verify; failsafe+rest is the remainder: the failsafe-RTL check, corners, report) and
the DEM's share of the whole. Ratios are from one run on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_city_scale import CACHE, SYNTHETIC, routes, run, synthetic_city  # noqa: E402

from missionplan.study.citygen import CitySpec, write_relief_tif  # noqa: E402

EXAMPLE = ROOT / "examples" / "city.geojson"
STAGES = ("load_s", "map_s", "plan_s", "prune_s", "verify_s")


def example_spec() -> CitySpec:
    """The example's extent as a CitySpec, so the generator's relief covers it."""
    doc = json.loads(EXAMPLE.read_text())
    lon0, lat0, lon1, lat1 = doc.get("bbox") or _bbox(doc)
    centre = ((lat0 + lat1) / 2, (lon0 + lon1) / 2)  # the generator centres its city on the origin
    return CitySpec(width_m=(lon1 - lon0) * 75_400.0, height_m=(lat1 - lat0) * 111_200.0, origin=centre)


def _bbox(doc: dict[str, Any]) -> tuple[float, float, float, float]:
    import shapely

    geoms = shapely.from_geojson([json.dumps(f["geometry"]) for f in doc["features"]])
    x0, y0, x1, y1 = shapely.total_bounds(geoms)
    return float(x0), float(y0), float(x1), float(y1)


def measure(city: Path, dem: Path | None, ends: tuple[list[float], list[float]] | None, repeat: int) -> list[dict]:
    extra = ["--dem", str(dem)] if dem else []
    out = []
    for _ in range(repeat):
        doc = _example_run(city, extra) if ends is None else run(city, ends[0], ends[1], *extra)
        if doc["_exit"] not in (0, 4):
            raise SystemExit(f"{city.name}: exit {doc['_exit']}: {doc['_stderr']}")
        out.append(doc)
    return out


def _example_run(city: Path, extra: list[str]) -> dict[str, Any]:
    import os
    import subprocess
    import time

    target = CACHE / "terrain_run.json"
    cmd = [
        sys.executable,
        "-m",
        "missionplan.frontends.cli.command",
        "--geojson",
        str(city),
        "--quiet",
        "--json",
        str(target),
        *extra,
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    doc: dict[str, Any] = json.loads(target.read_text()) if target.exists() else {}
    doc["_wall_s"], doc["_rss_mb"] = time.perf_counter() - t0, usage.ru_maxrss / 1024.0
    doc["_exit"] = os.waitstatus_to_exitcode(status)
    doc["_stderr"] = (proc.stderr.read().decode() if proc.stderr else "").strip().splitlines()[-1:]
    return doc


def line(label: str, docs: list[dict]) -> tuple[str, float]:
    wall = statistics.median(d["_wall_s"] for d in docs)
    stages = {k: statistics.median(d["timings_s"].get(k, 0.0) for d in docs) for k in STAGES}
    rest = wall - sum(stages.values())
    d = docs[0]
    text = (
        f"  {label:<22} wall {wall:6.2f} s  rss {statistics.median(x['_rss_mb'] for x in docs):6.0f} MB | "
        + " ".join(f"{k.removesuffix('_s')} {v:.2f}" for k, v in stages.items())
        + f" failsafe+rest {rest:.2f} | {d['map']['resolution_m']:g} m, {d['map']['shape'][2]} layers | "
        f"length {d['metrics']['path_length_m']:.1f} m, clearance {d['clearance']['min_m']:.2f} m "
        f"({d['clearance']['nearest']})"
    )
    return text, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--routes", default="2,10", help="city routes in km")
    args = ap.parse_args()
    CACHE.mkdir(parents=True, exist_ok=True)

    dem = CACHE / "example_relief.tif"
    if not dem.exists():
        write_relief_tif(dem, example_spec(), 60.0, seed=1)
    print(f"example city (paper scale), {args.repeat} runs each, over 60 m of relief ({dem.name})")
    flat_docs, dem_docs = measure(EXAMPLE, None, None, args.repeat), measure(EXAMPLE, dem, None, args.repeat)
    text, flat = line("flat", flat_docs)
    print(text)
    text, hilly = line("--dem", dem_docs)
    print(text)
    print(f"  the DEM adds {hilly - flat:+.2f} s ({(hilly / flat - 1) * 100:+.0f} % of the whole process)")

    city = synthetic_city()
    city_dem = CACHE / "synthetic_8km_relief.tif"
    if not city_dem.exists():
        write_relief_tif(city_dem, SYNTHETIC, 150.0, seed=3)
    print(f"\nsynthetic 8 km city, 55k buildings, over 150 m of relief ({city_dem.name})")
    for name, start, goal in routes(city, [float(k) for k in args.routes.split(",")], 30.0):
        flat_docs = measure(city, None, (start, goal), args.repeat)
        dem_docs = measure(city, city_dem, (start, goal), args.repeat)
        text, flat = line(f"{name} flat", flat_docs)
        print(text)
        text, hilly = line(f"{name} --dem", dem_docs)
        print(text)
        print(f"  the DEM adds {hilly - flat:+.2f} s ({(hilly / flat - 1) * 100:+.0f} % of the whole process)")


if __name__ == "__main__":
    main()

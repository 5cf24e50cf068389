"""City formats at 10^6 buildings: a whole plan's wall time, peak RSS and stages, GeoParquet against GeoJSON.

    python benchmarks/bench_city_formats.py [--repeat 3] [--repeat-geojson 1] [--routes 2,10]
        [--cities synthetic,boston] [--skip-geojson]

Two cities of about a million buildings (issue 21, item 5):
- synthetic: ``missionplan city --size 30000 30000 --coverage 0.75 --seed 3`` (30 km x 30 km; with the
  generator's 70 m blocks, 0.75 is the coverage that gives ~10^6 buildings: the streets narrow to 6 m);
- boston: the bundled Boston Overture extract (918 real footprints) tiled 33 x 33 as ``bench_city_scale``
  tiles it (999,702 buildings, about 30 km x 41 km), written feature by feature.

Each is planned from its generated GeoJSON and from the GeoParquet ``missionplan city convert`` makes of it
(Hilbert-sorted, bbox column, 5,000-row groups), over a ~2 km and a ~10 km route from near the south-west
corner along the diagonal, both ends in a street (at least 3 m from every footprint, checked by a plan).
Every run is the real command in a fresh process::

    python -m missionplan --city FILE --start LAT,LON,ALT --goal LAT,LON,ALT --algo astar --max-range 20000 --json -

timed from spawn to exit, its peak RSS from ``os.wait4``; the stages come from its JSON (``timings_s``,
``input.read_s``, ``input.features`` / ``read`` / ``buildings``). The table shows medians over ``--repeat``
runs (``--repeat-geojson`` for GeoJSON, whose 10^6-feature reads are slow), the targets beside them
(GeoParquet: 2 km < 2 s, 10 km < 5 s, RSS < 2 GB; GeoJSON: it works, time reported), and whether the
GeoParquet and GeoJSON plans of a route have the same waypoints.

Generated files, their GeoParquet and the picked routes are cached in ``results/bench_city_formats/``
(git-ignored) and reused; generation and conversion times are kept beside them and printed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geo import LocalFrame, load_city  # noqa: E402

CACHE = ROOT / "results" / "bench_city_formats"
META = CACHE / "meta.json"
BOSTON = ROOT / "examples" / "cities" / "boston-overture" / "boston_repaired.geojson"
ALT = 40.0  # metres above home, both ends
CLEAR_M = (6.0, 4.0, 3.0)  # an end's distance from every footprint: the first any nearby street point allows
TARGETS_S = {2.0: 2.0, 10.0: 5.0}  # GeoParquet whole-process seconds by route km
TARGET_RSS_MB = 2048.0
STAGES = ("load_s", "map_s", "plan_s", "prune_s", "verify_s")


@dataclass
class Proc:
    """One finished child process."""

    wall_s: float
    rss_mb: float
    exit: int
    stdout: bytes
    stderr: str


def run_child(cmd: list[str], cwd: Path | None = None) -> Proc:
    """Run ``cmd`` in a fresh process, its output to files: wall time from spawn to exit, and the child's own
    peak RSS from ``os.wait4`` (the rusage of that one child, not of every child so far)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    out_path, err_path = CACHE / f".child-{os.getpid()}.out", CACHE / f".child-{os.getpid()}.err"
    with out_path.open("wb") as out, err_path.open("wb") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=cwd)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped: keep Popen from waiting on it again
    stdout, stderr = out_path.read_bytes(), err_path.read_text(errors="replace").strip()
    out_path.unlink(missing_ok=True)
    err_path.unlink(missing_ok=True)
    return Proc(wall, usage.ru_maxrss / 1024.0, proc.returncode, stdout, stderr)


# --- cache bookkeeping -----------------------------------------------------------------------------------------


def meta() -> dict[str, Any]:
    return json.loads(META.read_text()) if META.exists() else {}


def remember(key: str, value: Any) -> None:
    doc = meta()
    doc[key] = value
    META.write_text(json.dumps(doc, indent=1))


# --- the cities ------------------------------------------------------------------------------------------------


def synthetic_city(size_m: float, coverage: float, seed: int) -> Path:
    """The generator's city as GeoJSON, written by the real command (timed once, then cached)."""
    path = CACHE / f"synthetic_{size_m / 1000:g}km_c{coverage:g}_s{seed}.geojson"
    if path.exists():
        return path
    tmp = path.with_suffix(".part.geojson")
    cmd = [sys.executable, "-m", "missionplan", "city", "--size", f"{size_m:g}", f"{size_m:g}"]
    cmd += ["--coverage", f"{coverage:g}", "--seed", str(seed), "-o", str(tmp)]
    print(f"generating {path.name}: {' '.join(cmd[1:])} ...", flush=True)
    proc = run_child(cmd)
    if proc.exit != 0:
        raise SystemExit(f"generation failed (exit {proc.exit}): {proc.stderr}")
    tmp.rename(path)
    made_by = " ".join([*cmd[1:-1], path.name])
    remember(path.name, {"made_by": made_by, "wall_s": proc.wall_s, "rss_mb": proc.rss_mb})
    return path


def boston_tiled(nx: int, ny: int) -> Path:
    """Boston's real footprints on an nx x ny grid of tiles, 2 % apart, properties kept (``bench_city_scale``'s
    ``tiled_city``), written one feature at a time so that 10^6 features need no 10^6-feature document."""
    path = CACHE / f"boston_tiled_{nx}x{ny}.geojson"
    if path.exists():
        return path
    print(f"writing {path.name} ({918 * nx * ny:,} buildings) ...", flush=True)
    t0 = time.perf_counter()
    doc = json.loads(BOSTON.read_text())
    geoms = shapely.from_geojson([json.dumps(f["geometry"]) for f in doc["features"]])
    lon0, lat0, lon1, lat1 = shapely.total_bounds(geoms)
    step_lon, step_lat = (lon1 - lon0) * 1.02, (lat1 - lat0) * 1.02
    tmp = path.with_suffix(".part.geojson")
    with tmp.open("w") as f:
        f.write('{"type": "FeatureCollection", "features": [\n')
        first = True
        for i in range(nx):
            for j in range(ny):
                moved = shapely.transform(geoms, lambda xy, i=i, j=j: xy + np.array([i * step_lon, j * step_lat]))
                for feature, text in zip(doc["features"], shapely.to_geojson(moved), strict=True):
                    props = dict(feature["properties"])
                    if "id" in props:
                        props["id"] = f"{props['id']}-{i}-{j}"
                    f.write(("" if first else ",\n") + f'{{"type": "Feature", "properties": {json.dumps(props)}, ')
                    f.write(f'"geometry": {text}}}')
                    first = False
        f.write("\n]}\n")
    tmp.rename(path)
    remember(path.name, {"made_by": f"boston_tiled({nx}, {ny})", "wall_s": time.perf_counter() - t0})
    return path


def converted(geojson: Path) -> Path:
    """``missionplan city convert`` of the file (timed once, then cached)."""
    path = geojson.with_suffix(".parquet")
    if path.exists():
        return path
    tmp = path.with_suffix(".part.parquet")
    cmd = [sys.executable, "-m", "missionplan", "city", "convert", str(geojson), str(tmp)]
    print(f"converting {geojson.name} -> {path.name} ...", flush=True)
    proc = run_child(cmd)
    if proc.exit != 0:
        raise SystemExit(f"convert failed (exit {proc.exit}): {' '.join(cmd)}\n{proc.stderr}")
    tmp.rename(path)
    remember(
        path.name,
        {"made_by": f"city convert {geojson.name}", "wall_s": proc.wall_s, "rss_mb": proc.rss_mb, "log": proc.stderr},
    )
    return path


# --- the routes ------------------------------------------------------------------------------------------------


def street_points(parquet: Path, frame: LocalFrame, e: float, n: float, count: int = 6) -> list[tuple[float, float]]:
    """Up to ``count`` points near (e, n) that are far from every footprint (lat, lon), nearest first, at the
    largest clearance of ``CLEAR_M`` that any point within 300 m has. Only that region of the file is read."""
    radius = 300.0
    lon, lat = frame.en_to_lonlat([e - radius - 20, e + radius + 20], [n - radius - 20, n + radius + 20])
    city = load_city(parquet, region=(float(lon[0]), float(lat[0]), float(lon[1]), float(lat[1])))
    footprints = city.buildings.projected(frame).footprints
    tree = shapely.STRtree(footprints)
    xs, ys = np.meshgrid(np.arange(-radius, radius + 0.1, 1.0), np.arange(-radius, radius + 0.1, 1.0))
    keep = np.hypot(xs, ys) <= radius
    px, py = e + xs[keep], n + ys[keep]
    order = np.argsort(np.hypot(px - e, py - n), kind="stable")
    px, py = px[order], py[order]
    points = shapely.points(px, py)
    for clear in CLEAR_M:
        near = tree.query(points, predicate="dwithin", distance=clear)[0]
        free = np.setdiff1d(np.arange(len(points)), near)
        if len(free):
            picked: list[int] = []
            for k in free:  # spread the candidates: at least 10 m apart
                if all(math.hypot(px[k] - px[p], py[k] - py[p]) >= 10.0 for p in picked):
                    picked.append(int(k))
                if len(picked) == count:
                    break
            lons, lats = frame.en_to_lonlat(px[picked], py[picked])
            return [(float(a), float(o)) for a, o in zip(lats, lons, strict=True)]
    raise RuntimeError(f"no point {min(CLEAR_M)} m from every footprint within {radius:.0f} m of {e:.0f}, {n:.0f}")


def plan_cmd(city: Path, start: list[float], goal: list[float]) -> list[str]:
    ends = ["--start", ",".join(f"{v:.7f}" for v in start[:2]) + f",{start[2]:g}"]
    ends += ["--goal", ",".join(f"{v:.7f}" for v in goal[:2]) + f",{goal[2]:g}"]
    return [sys.executable, "-m", "missionplan", "--city", str(city), *ends, "--algo", "astar"]


def plan(city: Path, start: list[float], goal: list[float]) -> dict[str, Any]:
    """The real command in a fresh process: its JSON, wall time, peak RSS and exit code."""
    proc = run_child([*plan_cmd(city, start, goal), "--max-range", "20000", "--json", "-"], cwd=CACHE)
    try:
        doc: dict[str, Any] = json.loads(proc.stdout) if proc.stdout.strip() else {}
    except json.JSONDecodeError:
        doc = {"error": f"unreadable JSON on stdout ({len(proc.stdout)} bytes)"}
    doc["_wall_s"], doc["_rss_mb"], doc["_exit"] = proc.wall_s, proc.rss_mb, proc.exit
    doc["_stderr"] = proc.stderr.splitlines()[-1] if proc.stderr else ""
    return doc


def usable(doc: dict[str, Any]) -> bool:
    return bool(doc.get("waypoints")) and bool(doc.get("constraints", {}).get("ok"))


def routes(parquet: Path, km: list[float]) -> list[tuple[float, list[float], list[float]]]:
    """Routes of about ``km`` km from near the south-west corner along the diagonal, both ends in a street,
    each checked by one GeoParquet plan (the next candidate end is tried when an end is refused). Cached."""
    key = f"routes {parquet.name} alt {ALT:g}"
    cached = meta().get(key, {})
    out: list[tuple[float, list[float], list[float]]] = []
    lon0, lat0, lon1, lat1 = load_city(parquet, region=(0.0, 0.0, 1e-9, 1e-9)).bbox  # the whole file's box
    frame = LocalFrame((lat0 + lat1) / 2, (lon0 + lon1) / 2)
    e, n = frame.lonlat_to_en([lon0, lon1], [lat0, lat1])
    x0, x1, y0, y1 = float(e[0]), float(e[1]), float(n[0]), float(n[1])
    direction = np.array([x1 - x0, y1 - y0]) / math.hypot(x1 - x0, y1 - y0)
    start_xy = np.array([x0, y0]) + direction * 150.0 * math.sqrt(2)
    starts: list[tuple[float, float]] | None = None
    for k in km:
        if f"{k:g}" in cached:
            s, g = cached[f"{k:g}"]
            out.append((k, s, g))
            continue
        if starts is None:
            starts = street_points(parquet, frame, *start_xy)
        gx, gy = start_xy + direction * k * 1000.0
        goals = street_points(parquet, frame, float(gx), float(gy))
        si = gi = 0
        found = None
        for _ in range(8):
            if si >= len(starts) or gi >= len(goals):
                break
            s, g = [*starts[si], ALT], [*goals[gi], ALT]
            doc = plan(parquet, s, g)
            if usable(doc):
                found = (s, g)
                break
            why = str(doc.get("error") or doc.get("constraints", {}).get("violations") or doc["_stderr"])
            print(f"  {k:g} km route: candidate ends refused ({why[:160]}); trying others", flush=True)
            if "start" in why or "takeoff" in why or "home" in why:
                si += 1
            elif "goal" in why or "landing" in why:
                gi += 1
            else:
                si, gi = si + 1, gi + 1
        if found is None:
            print(f"  no usable {k:g} km route over {parquet.name}: skipped", flush=True)
            continue
        cached[f"{k:g}"] = [found[0], found[1]]
        remember(key, cached)
        out.append((k, found[0], found[1]))
    return out


# --- the table -------------------------------------------------------------------------------------------------


def median(docs: list[dict[str, Any]], get: Any) -> float | None:
    values = []
    for d in docs:
        with contextlib.suppress(KeyError, TypeError):
            values.append(float(get(d)))
    return statistics.median(values) if values else None


def fmt(v: float | None, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


HEADER = (
    f"{'city':<10} {'format':<10} {'route':>6} {'runs':>4} {'wall s':>7} {'RSS MB':>7} {'read_s':>7} {'load':>6} "
    f"{'map':>6} {'plan':>6} {'prune':>6} {'verify':>6} {'rest':>6} {'features':>9} {'read':>8} {'buildings':>9}  "
    f"target"
)


def row(city: str, fmt_name: str, km: float, docs: list[dict[str, Any]]) -> str:
    ok = [d for d in docs if "timings_s" in d]
    wall = median(docs, lambda d: d["_wall_s"])
    rss = median(docs, lambda d: d["_rss_mb"])
    stages = {s: median(ok, lambda d, s=s: d["timings_s"][s]) for s in STAGES}
    rest = None if not ok else median(ok, lambda d: d["_wall_s"] - sum(d["timings_s"].get(s, 0.0) for s in STAGES))
    read_s = median(ok, lambda d: d["input"]["read_s"])
    counts = [median(ok, lambda d, c=c: d["input"][c]) for c in ("features", "read", "buildings")]
    if fmt_name == "GeoParquet":
        limit = TARGETS_S.get(km)
        t_ok = limit is not None and wall is not None and wall < limit
        r_ok = rss is not None and rss < TARGET_RSS_MB
        target = (
            f"< {limit:g} s {'PASS' if t_ok else 'FAIL'}, " if limit else "(no time target), "
        ) + f"RSS < 2 GB {'PASS' if r_ok else 'FAIL'}"
    else:
        target = "it works: " + ("yes" if len(ok) == len(docs) and ok else "NO")
    if len(ok) < len(docs):
        bad = next(d for d in docs if "timings_s" not in d)
        target += f"  [exit {bad['_exit']}: {bad.get('error') or bad['_stderr']}]"
    elif not all(d.get("constraints", {}).get("ok") for d in ok):
        target += "  [constraints VIOLATED]"
    return (
        f"{city:<10} {fmt_name:<10} {km:>4g}km {len(docs):>4} {fmt(wall):>7} {fmt(rss, '.0f'):>7} {fmt(read_s):>7} "
        + " ".join(f"{fmt(stages[s]):>6}" for s in STAGES[:5])
        + f" {fmt(rest):>6} "
        + " ".join(f"{fmt(c, ',.0f'):>{w}}" for c, w in zip(counts, (9, 8, 9), strict=True))
        + f"  {target}"
    )


def same_plan(a: dict[str, Any], b: dict[str, Any]) -> str:
    """Whether two plans have the same waypoints (to a millimetre), and how far apart they are if not."""
    wa, wb = a.get("waypoints"), b.get("waypoints")
    if not wa or not wb:
        return "n/a (a run failed)"
    if len(wa) != len(wb):
        return f"no ({len(wa)} vs {len(wb)} waypoints)"
    gap = max(math.dist((p["e"], p["n"], p["u"]), (q["e"], q["n"], q["u"])) for p, q in zip(wa, wb, strict=True))
    la, lb = a["metrics"]["path_length_m"], b["metrics"]["path_length_m"]
    verdict = "yes" if gap <= 1e-3 else "no"
    return f"{verdict} ({len(wa)} waypoints, largest gap {gap:.3f} m; lengths {la:.1f} / {lb:.1f} m)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="GeoParquet runs per route (median)")
    ap.add_argument("--repeat-geojson", type=int, default=1, help="GeoJSON runs per route (median)")
    ap.add_argument("--routes", default="2,10", help="route lengths in km")
    ap.add_argument("--cities", default="synthetic,boston", help="synthetic, boston or both")
    ap.add_argument("--skip-geojson", action="store_true", help="only the GeoParquet runs")
    ap.add_argument("--synthetic-size", type=float, default=30000.0, help="synthetic city side, metres")
    ap.add_argument("--coverage", type=float, default=0.75, help="synthetic city coverage (0.75: ~10^6 at 30 km)")
    ap.add_argument("--tiles", default="33x33", help="Boston tiles, NXxNY (918 buildings each)")
    args = ap.parse_args()
    CACHE.mkdir(parents=True, exist_ok=True)
    km = [float(k) for k in args.routes.split(",")]
    nx, ny = (int(v) for v in args.tiles.lower().split("x"))

    cities: list[tuple[str, Path]] = []
    for name in args.cities.split(","):
        if name == "synthetic":
            cities.append((name, synthetic_city(args.synthetic_size, args.coverage, 3)))
        elif name == "boston":
            cities.append((name, boston_tiled(nx, ny)))
        else:
            raise SystemExit(f"unknown city {name!r} (synthetic, boston)")

    startup = run_child([sys.executable, "-m", "missionplan", "--version"])
    lines = [f"interpreter start + import (python -m missionplan --version): {startup.wall_s:.2f} s"]
    results: list[tuple[str, float, dict[str, list[dict[str, Any]]]]] = []
    for name, geojson in cities:
        parquet = converted(geojson)
        info = meta()
        for f in (geojson, parquet):
            made = info.get(f.name, {})
            how = (
                f"{made.get('made_by', '?')}: {made['wall_s']:.1f} s"
                + (f", peak RSS {made['rss_mb']:.0f} MB" if "rss_mb" in made else "")
                if "wall_s" in made
                else "made outside this script (time not recorded)"
            )
            lines.append(f"{name:<10} {f.name:<40} {f.stat().st_size / 1e6:8.1f} MB  {how}")
        for k, start, goal in routes(parquet, km):
            print(f"{name} {k:g} km: start {start}, goal {goal}", flush=True)
            runs: dict[str, list[dict[str, Any]]] = {"GeoParquet": []}
            for _ in range(args.repeat):
                runs["GeoParquet"].append(plan(parquet, start, goal))
                print(f"  GeoParquet {runs['GeoParquet'][-1]['_wall_s']:.2f} s", flush=True)
            if not args.skip_geojson:
                runs["GeoJSON"] = []
                for _ in range(args.repeat_geojson):
                    runs["GeoJSON"].append(plan(geojson, start, goal))
                    print(f"  GeoJSON {runs['GeoJSON'][-1]['_wall_s']:.2f} s", flush=True)
            results.append((name, k, runs))

    print("\n" + "\n".join(lines))
    print("\n" + HEADER)
    for name, k, runs in results:
        for fmt_name, docs in runs.items():
            print(row(name, fmt_name, k, docs))
    if not args.skip_geojson:
        print()
        for name, k, runs in results:
            verdict = same_plan(runs["GeoParquet"][0], runs["GeoJSON"][0])
            print(f"{name:<10} {k:g} km  same plan (GeoParquet vs GeoJSON): {verdict}")
    print(
        "\n(medians over the runs; wall: spawn to exit of `python -m missionplan ... --json -`, RSS: its peak from "
        "os.wait4; load..verify: timings_s; rest: wall minus those stages (interpreter, imports, failsafe check, "
        "JSON); read_s, features, read, buildings: the JSON's input)"
    )
    for name, k, runs in results:
        d = runs["GeoParquet"][0]
        if d.get("_exit") not in (0, None) or d.get("warnings"):
            print(f"{name} {k:g} km: exit {d['_exit']}; warnings: {d.get('warnings')}")


if __name__ == "__main__":
    main()

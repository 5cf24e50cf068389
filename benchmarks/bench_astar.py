"""A* speed and memory, side by side with two textbook references (issues: end-to-end planner, city scale).

    pip install -e '.[bench]'        # numba, for the compiled reference
    python benchmarks/bench_astar.py [--python-budget 120] [--repeats 3] [--skip-2km]
        [--old-so PATH] [--city PATH | --skip-city] [--skip-readme]

1. A 1 km x 1 km synthetic city, 60 % coverage, heights 10-120 m, 2 m voxels, start and
   goal at opposite corners at low altitude, range limit lifted. Runs missionplan's A*
   (octile and the paper's euclidean heuristic), a textbook A* compiled with numba (dense
   arrays, heapq binary heap, 26 neighbours, Euclidean heuristic), and a textbook pure-
   Python A* (heapq, dict, set) for at most --python-budget seconds. Prints medians and
   the ratio, and checks that every finished search has the same optimal grid cost.
   Then the compiled core alone, interleaved repeats: with dense state, with paged state
   (what grids above dense_limit get), and, given --old-so, an older build of _astar
   (the dense-occupancy signature) on the same map, for a before/after.
2. The same at 2 km x 2 km in a child process, for its wall time and peak memory.
3. City scale, in a child process: the 8 km synthetic city of the issue (--city, written by
   ``missionplan city -o big.geojson --size 8000 8000 --coverage 0.4 --seed 3 --start 200
   200 --goal 7600 7500 --alt 30``), its whole extent at 2 m up to 120 m, and A* (octile)
   from its start Point to its goal Point, 10 km apart: time, nodes expanded, peak RSS.
4. The README's main command on the example city, whole process, wall time.
"""

from __future__ import annotations

import argparse
import heapq
import importlib.util
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geo import HeightRules, LocalFrame, build_voxel_map, load_city  # noqa: E402
from geo.voxels import Region, VoxelMap  # noqa: E402
from missionplan.planners import _astar  # type: ignore[attr-defined]  # noqa: E402
from missionplan.planners.astar import HEURISTICS, AStar  # noqa: E402
from missionplan.study.citygen import CitySpec, generate_city  # noqa: E402

ALT = 6.0  # "low altitude": the third free layer of 2 m cells above the 2 m ground rule


def city_map(size_m: float, resolution: float = 2.0, seed: int = 1) -> tuple[VoxelMap, np.ndarray, np.ndarray]:
    spec = CitySpec(
        width_m=size_m, height_m=size_m, coverage=0.6, min_height_m=10, max_height_m=120, seed=seed, mixed_tags=False
    )
    city = load_city(generate_city(spec), HeightRules())
    frame = LocalFrame(*spec.origin)
    buildings = city.buildings.projected(frame)
    half = size_m / 2
    region = Region(-half, -half, half, half)
    space = build_voxel_map(buildings, region, resolution, 1.0, 2.0, 120.0)
    street = 0.5 * 8.0  # the generator's dense-city streets are at least 6 m; corners sit in them
    start = np.array([-half + street, -half + street, ALT])
    goal = np.array([half - street, half - street, ALT])
    for p in (start, goal):
        if not space.is_free(p)[0]:
            raise SystemExit(f"benchmark corner {p} is not free; pick another seed")
    return space, start, goal


def textbook_python(
    occ: np.ndarray, s: tuple[int, int, int], g: tuple[int, int, int], budget_s: float
) -> tuple[float | None, int, float]:
    """The plain A*: heapq open list, dict of g, set of closed, 26 neighbours, Euclidean h."""
    nx, ny, nz = occ.shape
    steps = [
        (dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz))
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if dx or dy or dz
    ]
    blocked = occ.astype(bool).tolist()

    def h(c: tuple[int, int, int]) -> float:
        return math.sqrt((c[0] - g[0]) ** 2 + (c[1] - g[1]) ** 2 + (c[2] - g[2]) ** 2)

    cost = {s: 0.0}
    closed: set[tuple[int, int, int]] = set()
    open_list = [(h(s), s)]
    expanded = 0
    t0 = time.perf_counter()
    while open_list:
        _, c = heapq.heappop(open_list)
        if c in closed:
            continue
        if c == g:
            return cost[c], expanded, time.perf_counter() - t0
        closed.add(c)
        expanded += 1
        if expanded % 4096 == 0 and time.perf_counter() - t0 > budget_s:
            return None, expanded, time.perf_counter() - t0
        gc = cost[c]
        x, y, z = c
        for dx, dy, dz, w in steps:
            n = (x + dx, y + dy, z + dz)
            if not (0 <= n[0] < nx and 0 <= n[1] < ny and 0 <= n[2] < nz) or blocked[n[0]][n[1]][n[2]]:
                continue
            if n in closed:
                continue
            ng = gc + w
            if ng < cost.get(n, math.inf):
                cost[n] = ng
                heapq.heappush(open_list, (ng + h(n), n))
    return None, expanded, time.perf_counter() - t0


def textbook_numba():  # type: ignore[no-untyped-def]
    import numba

    @numba.njit(cache=False)
    def search(occ, s, g):  # type: ignore[no-untyped-def]
        nx, ny, nz = occ.shape
        cost = np.full((nx, ny, nz), np.inf)
        closed = np.zeros((nx, ny, nz), np.bool_)
        cost[s[0], s[1], s[2]] = 0.0
        h0 = math.sqrt((s[0] - g[0]) ** 2 + (s[1] - g[1]) ** 2 + (s[2] - g[2]) ** 2)
        open_list = [(h0, s[0], s[1], s[2])]
        expanded = 0
        while len(open_list) > 0:
            _, x, y, z = heapq.heappop(open_list)
            if closed[x, y, z]:
                continue
            if x == g[0] and y == g[1] and z == g[2]:
                return cost[x, y, z], expanded
            closed[x, y, z] = True
            expanded += 1
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    for dz in range(-1, 2):
                        if dx == 0 and dy == 0 and dz == 0:
                            continue
                        a, b, c = x + dx, y + dy, z + dz
                        if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                            continue
                        if occ[a, b, c] or closed[a, b, c]:
                            continue
                        ng = cost[x, y, z] + math.sqrt(dx * dx + dy * dy + dz * dz)
                        if ng < cost[a, b, c]:
                            cost[a, b, c] = ng
                            hh = math.sqrt((a - g[0]) ** 2 + (b - g[1]) ** 2 + (c - g[2]) ** 2)
                            heapq.heappush(open_list, (ng + hh, a, b, c))
        return np.inf, expanded

    return search


def median_time(fn, repeats: int):  # type: ignore[no-untyped-def]
    """Medians of wall and CPU (this thread's) time, and the last result."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.thread_time() - c0)
    return statistics.median(walls), statistics.median(cpus), out


def run_missionplan(
    space: VoxelMap, start: np.ndarray, goal: np.ndarray, heuristic: str, repeats: int
) -> tuple[float, float, float, int]:
    planner = AStar(heuristic=heuristic)
    t, cpu, out = median_time(lambda: planner.solve(space, start, goal, None), repeats)
    return t, cpu, float(out.stats["grid_path_cost_m"]), int(out.stats["nodes_expanded"])


def load_old_core(path: str):  # type: ignore[no-untyped-def]
    """An older build of _astar (search(occupancy, shape, start, goal, ...)), for a before/after."""
    spec = importlib.util.spec_from_file_location("_astar", path)  # the init symbol comes from the name
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def core_comparison(
    space: VoxelMap, occ: np.ndarray, s_cell: tuple, g_cell: tuple, repeats: int, old_so: str | None
) -> None:
    """The compiled search alone, same map and cells; the variants take turns in each repeat."""
    variants = {
        "dense state": lambda h: _astar.search(
            space.lo, space.hi, space.shape, space.ground, s_cell, g_cell, h, None, 0
        ),
        "paged state (dense_limit=0)": lambda h: _astar.search(
            space.lo, space.hi, space.shape, space.ground, s_cell, g_cell, h, None, 0, 0
        ),
    }
    if old_so:
        old = load_old_core(old_so)
        variants = {
            "before (old core, dense occupancy)": lambda h: old.search(occ, occ.shape, s_cell, g_cell, h, None, 0),
            **variants,
        }
    print(f"\n  compiled core only, {repeats} runs taking turns: medians of wall and CPU (thread) time")
    print(f"  {'':38s} {'heuristic':>9s} {'wall s':>7s} {'cpu s':>7s} {'grid cost':>10s} {'expanded':>10s}")
    for heuristic in ("octile", "euclidean"):
        walls: dict[str, list[float]] = {name: [] for name in variants}
        cpus: dict[str, list[float]] = {name: [] for name in variants}
        out: dict[str, tuple] = {}
        for _ in range(repeats):
            for name, fn in variants.items():
                t0, c0 = time.perf_counter(), time.thread_time()
                out[name] = fn(HEURISTICS[heuristic])
                walls[name].append(time.perf_counter() - t0)
                cpus[name].append(time.thread_time() - c0)
        first = next(iter(out.values()))
        for name in variants:
            _, cost, expanded = out[name]
            same = "" if cost == first[1] and expanded == first[2] else "  DIFFERS"
            wall, cpu = statistics.median(walls[name]), statistics.median(cpus[name])
            print(f"  {name:38s} {heuristic:>9s} {wall:7.3f} {cpu:7.3f} {cost:10.3f} {expanded:10,d}{same}")


def rss_mb() -> float:
    """Resident set size now (Linux), MB."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return math.nan


def child_city(path: str) -> None:
    t0 = time.perf_counter()
    city = load_city(path, HeightRules())
    if city.start is None or city.goal is None:
        raise SystemExit(f"{path} has no start and goal Points (missionplan city --start ... --goal ...)")
    frame = LocalFrame(city.start.lat, city.start.lon)
    buildings = city.buildings.projected(frame)
    ends = [[p.lat, p.lon, p.alt if p.alt is not None else 30.0] for p in (city.start, city.goal)]
    start, goal = frame.to_enu(np.array(ends))
    load = time.perf_counter() - t0
    t0 = time.perf_counter()
    bounds = shapely.bounds(buildings.footprints)
    region = Region(
        float(bounds[:, 0].min()), float(bounds[:, 1].min()), float(bounds[:, 2].max()), float(bounds[:, 3].max())
    ).including(np.vstack([start, goal])[:, :2], pad=10.0)
    space = build_voxel_map(buildings, region, 2.0, 1.0, 2.0, 120.0)
    build = time.perf_counter() - t0
    rss_before = rss_mb()
    t0, c0 = time.perf_counter(), time.thread_time()
    out = AStar(heuristic="octile").solve(space, start, goal, None)
    t, cpu = time.perf_counter() - t0, time.thread_time() - c0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        json.dumps(
            {
                "buildings": len(buildings),
                "load_s": load,
                "build_s": build,
                "shape": space.shape,
                "straight_m": float(np.linalg.norm(goal - start)),
                "search_s": t,
                "search_cpu_s": cpu,
                "expanded": out.stats["nodes_expanded"],
                "cost_m": out.stats["grid_path_cost_m"],
                "rss_before_mb": rss_before,
                "peak_mb": peak_mb,
            }
        )
    )


def child_2km() -> None:
    t0 = time.perf_counter()
    space, start, goal = city_map(2000.0)
    build = time.perf_counter() - t0
    t, _, cost, expanded = run_missionplan(space, start, goal, "octile", 1)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{build:.3f} {t:.3f} {cost:.3f} {expanded} {peak_mb:.0f} {np.prod(space.shape)}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--python-budget", type=float, default=120.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-2km", action="store_true")
    ap.add_argument("--old-so", help="an older _astar build (dense-occupancy signature) to compare with")
    ap.add_argument("--city", default="/tmp/cities/big.geojson", help="the city-scale GeoJSON (with start/goal)")
    ap.add_argument("--skip-city", action="store_true")
    ap.add_argument("--skip-readme", action="store_true")
    ap.add_argument("--child-2km", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--child-city", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_2km:
        child_2km()
        return
    if args.child_city:
        child_city(args.child_city)
        return

    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"(load average {load} on {os.cpu_count()} cores: wall times stretch when the machine is shared)")
    print("== 1 km x 1 km, 60 % coverage, heights 10-120 m, 2 m voxels, opposite corners at 6 m")
    t0 = time.perf_counter()
    space, start, goal = city_map(1000.0)
    occ = space.occupied  # dense, for the textbook references and the old core
    print(
        f"map {space.shape} = {np.prod(space.shape) / 1e6:.1f} M voxels, "
        f"{occ.mean() * 100:.0f} % blocked, built in {time.perf_counter() - t0:.2f} s"
    )
    s_cell, g_cell = (tuple(int(v) for v in c) for c in space.cell_of(np.vstack([start, goal])))
    ends = float(np.linalg.norm(space.center_of(s_cell)[0] - start) + np.linalg.norm(goal - space.center_of(g_cell)[0]))

    rows = []
    for heuristic in ("octile", "euclidean"):
        t, cpu, cost, expanded = run_missionplan(space, start, goal, heuristic, args.repeats)
        rows.append((f"missionplan A* ({heuristic})", t, cpu, cost - ends, expanded))

    try:
        search = textbook_numba()
        tiny = np.zeros((4, 4, 4), np.uint8)
        search(tiny, np.array([0, 0, 0]), np.array([3, 3, 3]))  # compile outside the timing
        t, cpu, (cost_cells, expanded) = median_time(
            lambda: search(occ, np.array(s_cell), np.array(g_cell)), args.repeats
        )
        rows.append(("textbook A*, numba", t, cpu, float(cost_cells) * space.resolution, int(expanded)))
    except ImportError:
        print("numba not installed: pip install -e '.[bench]' for the compiled reference")

    c0 = time.thread_time()
    cost_cells, expanded, t = textbook_python(occ, s_cell, g_cell, args.python_budget)
    finished = cost_cells is not None
    rows.append(
        (
            "textbook A*, pure Python" + ("" if finished else f" (stopped at {args.python_budget:g} s)"),
            t,
            time.thread_time() - c0,
            float(cost_cells) * space.resolution if finished else math.nan,
            expanded,
        )
    )

    print(f"{'':42s} {'median s':>9s} {'cpu s':>7s} {'grid cost m':>12s} {'expanded':>10s} {'nodes/s':>10s}")
    for name, t, cpu, cost, expanded in rows:
        print(f"{name:42s} {t:9.3f} {cpu:7.3f} {cost:12.3f} {expanded:10,d} {expanded / t:10,.0f}")
    ours, ours_cpu, ours_cost = rows[0][1], rows[0][2], rows[0][3]
    for name, t, cpu, cost, _ in rows[1:]:
        same = (
            "same cost"
            if abs(cost - ours_cost) < 1e-6 * ours_cost
            else ("did not finish" if math.isnan(cost) else f"COST DIFFERS by {cost - ours_cost:+.6f} m")
        )
        print(f"  {name}: {t / ours:.1f}x the time ({cpu / ours_cpu:.1f}x the CPU) of missionplan A* (octile); {same}")
    core_comparison(space, occ, s_cell, g_cell, max(args.repeats, 5), args.old_so)

    if not args.skip_2km:
        print("\n== 2 km x 2 km, same city rules (child process, peak RSS)")
        out = subprocess.run([sys.executable, __file__, "--child-2km"], capture_output=True, text=True, check=True)
        build, t, cost, expanded, peak, voxels = out.stdout.split()
        print(
            f"map {int(float(voxels)) / 1e6:.0f} M voxels built in {float(build):.2f} s; "
            f"A* {float(t):.3f} s, {int(expanded):,} expanded, grid cost {float(cost):.1f} m; "
            f"peak memory {float(peak):.0f} MB (whole process)"
        )

    if not args.skip_city:
        print(f"\n== City scale: {args.city}, its whole extent at 2 m up to 120 m, A* (octile), start to goal")
        if not Path(args.city).exists():
            print(
                "  missing: missionplan city -o PATH --size 8000 8000 --coverage 0.4 --seed 3 "
                "--start 200 200 --goal 7600 7500 --alt 30"
            )
        else:
            cmd = [sys.executable, __file__, "--child-city", args.city]
            r = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
            nx, ny, nz = r["shape"]
            print(
                f"{r['buildings']:,} buildings loaded in {r['load_s']:.1f} s; map {nx} x {ny} x {nz} = "
                f"{nx * ny * nz / 1e9:.2f} G voxels (dense A* state would be {nx * ny * nz * 10 / 2**30:.1f} GiB), "
                f"built in {r['build_s']:.1f} s\n"
                f"route {r['straight_m'] / 1000:.2f} km straight: "
                f"A* {r['search_s']:.2f} s ({r['search_cpu_s']:.2f} s CPU), "
                f"{r['expanded']:,} nodes expanded, grid cost {r['cost_m']:.1f} m; "
                f"RSS {r['rss_before_mb']:.0f} MB before the search, peak {r['peak_mb']:.0f} MB (whole process)"
            )

    if args.skip_readme:
        return
    print("\n== README main command on the example city (whole process, imports included)")
    base = ["missionplan", "--geojson", str(ROOT / "examples" / "city.geojson"), "--algo", "astar", "--quiet"]
    for cmd in (base, [*base, "--upload", "sitl"]):
        walls = []
        for _ in range(5):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True)
            walls.append(time.perf_counter() - t0)
        print(f"{' '.join(cmd)}: median {statistics.median(walls):.2f} s wall over 5 runs")


if __name__ == "__main__":
    main()

"""A* speed and memory, side by side with two textbook references (issue: end-to-end planner).

    pip install -e '.[bench]'        # numba, for the compiled reference
    python benchmarks/bench_astar.py [--python-budget 120] [--repeats 3] [--skip-2km]

1. A 1 km x 1 km synthetic city, 60 % coverage, heights 10-120 m, 2 m voxels, start and
   goal at opposite corners at low altitude, range limit lifted. Runs missionplan's A*
   (octile and the paper's euclidean heuristic), a textbook A* compiled with numba (dense
   arrays, heapq binary heap, 26 neighbours, Euclidean heuristic), and a textbook pure-
   Python A* (heapq, dict, set) for at most --python-budget seconds. Prints medians and
   the ratio, and checks that every finished search has the same optimal grid cost.
2. The same at 2 km x 2 km in a child process, for its wall time and peak memory.
3. The README's main command on the example city, whole process, wall time.
"""

from __future__ import annotations

import argparse
import heapq
import math
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geo import HeightRules, LocalFrame, build_voxel_map, load_city  # noqa: E402
from geo.voxels import Region, VoxelMap  # noqa: E402
from missionplan.citygen import CitySpec, generate_city  # noqa: E402
from missionplan.planners.astar import AStar  # noqa: E402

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
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def run_missionplan(
    space: VoxelMap, start: np.ndarray, goal: np.ndarray, heuristic: str, repeats: int
) -> tuple[float, float, int]:
    planner = AStar(heuristic=heuristic)
    t, out = median_time(lambda: planner.solve(space, start, goal, None), repeats)
    return t, float(out.stats["grid_path_cost_m"]), int(out.stats["nodes_expanded"])


def child_2km() -> None:
    t0 = time.perf_counter()
    space, start, goal = city_map(2000.0)
    build = time.perf_counter() - t0
    t, cost, expanded = run_missionplan(space, start, goal, "octile", 1)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{build:.3f} {t:.3f} {cost:.3f} {expanded} {peak_mb:.0f} {np.prod(space.shape)}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--python-budget", type=float, default=120.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-2km", action="store_true")
    ap.add_argument("--child-2km", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_2km:
        child_2km()
        return

    print("== 1 km x 1 km, 60 % coverage, heights 10-120 m, 2 m voxels, opposite corners at 6 m")
    t0 = time.perf_counter()
    space, start, goal = city_map(1000.0)
    print(
        f"map {space.shape} = {np.prod(space.shape) / 1e6:.1f} M voxels, "
        f"{space.occupied.mean() * 100:.0f} % blocked, built in {time.perf_counter() - t0:.2f} s"
    )
    s_cell, g_cell = (tuple(int(v) for v in c) for c in space.cell_of(np.vstack([start, goal])))
    ends = float(np.linalg.norm(space.center_of(s_cell)[0] - start) + np.linalg.norm(goal - space.center_of(g_cell)[0]))

    rows = []
    for heuristic in ("octile", "euclidean"):
        t, cost, expanded = run_missionplan(space, start, goal, heuristic, args.repeats)
        rows.append((f"missionplan A* ({heuristic})", t, cost - ends, expanded))

    try:
        search = textbook_numba()
        tiny = np.zeros((4, 4, 4), np.uint8)
        search(tiny, np.array([0, 0, 0]), np.array([3, 3, 3]))  # compile outside the timing
        occ = space.occupied
        t, (cost_cells, expanded) = median_time(lambda: search(occ, np.array(s_cell), np.array(g_cell)), args.repeats)
        rows.append(("textbook A*, numba", t, float(cost_cells) * space.resolution, int(expanded)))
    except ImportError:
        print("numba not installed: pip install -e '.[bench]' for the compiled reference")

    cost_cells, expanded, t = textbook_python(space.occupied, s_cell, g_cell, args.python_budget)
    finished = cost_cells is not None
    rows.append(
        (
            "textbook A*, pure Python" + ("" if finished else f" (stopped at {args.python_budget:g} s)"),
            t,
            float(cost_cells) * space.resolution if finished else math.nan,
            expanded,
        )
    )

    print(f"{'':36s} {'median s':>9s} {'grid cost m':>12s} {'expanded':>10s} {'nodes/s':>10s}")
    for name, t, cost, expanded in rows:
        print(f"{name:36s} {t:9.3f} {cost:12.3f} {expanded:10,d} {expanded / t:10,.0f}")
    ours = rows[0][1]
    for name, t, cost, _ in rows[1:]:
        same = (
            "same cost"
            if abs(cost - rows[0][2]) < 1e-6 * rows[0][2]
            else ("did not finish" if math.isnan(cost) else f"COST DIFFERS by {cost - rows[0][2]:+.6f} m")
        )
        print(f"  {name}: {t / ours:.1f}x the time of missionplan A* (octile); {same}")

    if not args.skip_2km:
        print("\n== 2 km x 2 km, same city rules (child process, peak RSS)")
        out = subprocess.run([sys.executable, __file__, "--child-2km"], capture_output=True, text=True, check=True)
        build, t, cost, expanded, peak, voxels = out.stdout.split()
        print(
            f"map {int(float(voxels)) / 1e6:.0f} M voxels built in {float(build):.2f} s; "
            f"A* {float(t):.3f} s, {int(expanded):,} expanded, grid cost {float(cost):.1f} m; "
            f"peak memory {float(peak):.0f} MB (whole process)"
        )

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

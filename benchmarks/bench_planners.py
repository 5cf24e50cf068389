"""RRT* and PSO against OMPL and pyswarms, side by side in one run (issue: RRT*, PSO and the study).

    pip install -e '.[bench]'        # ompl 2.x, pyswarms, numba
    python benchmarks/bench_planners.py [--seeds 5] [--budgets 1,5] [--skip-2km]

The city: 1 km x 1 km, 60 % coverage, heights 10-120 m, 2 m voxels, start and goal at opposite
corners at low altitude, range limit lifted (the A* benchmark's map).

- RRT*: ours (goal bias 0.5, then the shared pruning) vs OMPL's RRTstar (goal bias 0.5, the
  same steering range, a Python validity checker over the same voxel map) + OMPL's
  PathSimplifier, at equal time budgets; median path length over the seeds; time to a first
  path. OMPL checks motions by sampling at its resolution, so its paths are re-checked on the
  voxel map (a path that clips an inflated cell is counted as colliding).
- PSO: ours (150 x 200, c1 = c2 = 1.9) vs pyswarms GlobalBestPSO with a straightforward fitness
  on the same encoding (5 intermediate waypoints; length + collision penalty, points sampled
  along each leg, one particle at a time); wall time and whether the best path is collision-free.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_astar import city_map  # noqa: E402

from geo.voxels import VoxelMap  # noqa: E402
from missionplan.planners import PSO, AStar, NoPathFound, RRTStar  # noqa: E402
from missionplan.planners.rrtstar import _default_step  # noqa: E402
from missionplan.planning.constraints import post_process  # noqa: E402
from missionplan.planning.metrics import path_length  # noqa: E402


def shared_pruning(path: np.ndarray, space: VoxelMap) -> np.ndarray:
    return post_process(path, space, 30.0)


def ours_rrt(space: VoxelMap, s: np.ndarray, g: np.ndarray, budget: float, seed: int) -> tuple[float, float, bool]:
    out = RRTStar(time_budget=budget, seed=seed).solve(space, s, g, None)
    pruned = shared_pruning(out.path, space)
    return path_length(pruned), float(out.stats["first_solution_s"]), space.path_free(pruned)


def ompl_rrt(
    space: VoxelMap, s: np.ndarray, g: np.ndarray, budget: float, seed: int, step: float, fine: bool = False
) -> tuple[float, float, bool]:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.RNG.setSeed(seed + 1)
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    lo, hi = space.bounds
    state_space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]) - 1e-6)
    state_space.setBounds(bounds)
    si = ob.SpaceInformation(state_space)
    occ, origin, res, shape = space.occupied, space.origin, space.resolution, space.shape

    def valid(state: object) -> bool:
        i = int((state[0] - origin[0]) / res)  # type: ignore[index]
        j = int((state[1] - origin[1]) / res)  # type: ignore[index]
        k = int((state[2] - origin[2]) / res)  # type: ignore[index]
        return 0 <= i < shape[0] and 0 <= j < shape[1] and 0 <= k < shape[2] and not occ[i, j, k]

    si.setStateValidityChecker(valid)
    if fine:  # motions checked every half cell, like our traversal; else OMPL's default (1 % of the extent)
        si.setStateValidityCheckingResolution(0.5 * res / state_space.getMaximumExtent())
    si.setup()
    start, goal = state_space.allocState(), state_space.allocState()
    state_space.copyFromReals(start, [float(v) for v in s])
    state_space.copyFromReals(goal, [float(v) for v in g])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.RRTstar(si)
    planner.setGoalBias(0.5)
    planner.setRange(step)
    planner.setProblemDefinition(pdef)
    planner.setup()
    first = math.nan
    t0 = time.perf_counter()
    # first solution time: a separate short solve loop on a clone would change the run; instead
    # solve in slices until an exact solution exists, then spend the rest of the budget
    while time.perf_counter() - t0 < budget:
        planner.solve(
            min(0.01, budget - (time.perf_counter() - t0)) if math.isnan(first) else budget - (time.perf_counter() - t0)
        )
        if math.isnan(first) and pdef.hasExactSolution():
            first = time.perf_counter() - t0
    if not pdef.hasExactSolution():
        return math.nan, first, False
    path = pdef.getSolutionPath()
    og.PathSimplifier(si).simplifyMax(path)
    pts = np.array([[path.getState(i)[d] for d in range(3)] for i in range(path.getStateCount())])
    return path_length(pts), first, space.path_free(pts)


def pyswarms_pso(space: VoxelMap, s: np.ndarray, g: np.ndarray, seed: int) -> tuple[float, bool, float]:
    import pyswarms as ps

    np.random.seed(seed)
    lo, hi = space.bounds
    lo = np.array([lo[0], lo[1], space.min_alt])
    hi = np.array([hi[0], hi[1], space.max_alt]) - 1e-6
    k = 5
    occ, origin, res = space.occupied, space.origin, space.resolution

    def cost(x: np.ndarray) -> np.ndarray:
        out = np.empty(len(x))
        for n, particle in enumerate(x):  # straightforward: one particle at a time
            pts = np.vstack([s, particle.reshape(k, 3), g])
            total, blocked = 0.0, 0
            for a, b in itertools.pairwise(pts):
                length = float(np.linalg.norm(b - a))
                total += length
                samples = a + np.linspace(0, 1, max(2, int(length / res) + 1))[:, None] * (b - a)
                cells = np.floor((samples - origin) / res).astype(int)
                inside = np.all((cells >= 0) & (cells < occ.shape), axis=1)
                blocked += int((~inside).sum()) + int(occ[tuple(cells[inside].T)].sum())
            out[n] = total + 100.0 * blocked * res
        return out

    optimizer = ps.single.GlobalBestPSO(
        n_particles=150,
        dimensions=3 * k,
        options={"c1": 1.9, "c2": 1.9, "w": 0.7},
        bounds=(np.tile(lo, k), np.tile(hi, k)),
    )
    t0 = time.perf_counter()
    _, best = optimizer.optimize(cost, iters=200, verbose=False)
    elapsed = time.perf_counter() - t0
    path = np.vstack([s, best.reshape(k, 3), g])
    return elapsed, space.path_free(path), path_length(path)


def ours_pso(space: VoxelMap, s: np.ndarray, g: np.ndarray, seed: int) -> tuple[float, bool, float]:
    t0 = time.perf_counter()
    try:
        out = PSO(seed=seed).solve(space, s, g, None)
    except NoPathFound:
        return time.perf_counter() - t0, False, math.nan
    return time.perf_counter() - t0, space.path_free(out.path), path_length(out.path)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budgets", default="1,5")
    ap.add_argument("--pyswarms-seeds", type=int, default=3)
    ap.add_argument("--skip-2km", action="store_true")
    args = ap.parse_args()
    seeds = range(args.seeds)
    budgets = [float(b) for b in args.budgets.split(",")]

    space, s, g = city_map(1000.0)
    step = _default_step(space)
    straight = float(np.linalg.norm(g - s))
    astar = AStar().solve(space, s, g, None)
    pruned = path_length(shared_pruning(astar.path, space))
    print(
        f"== 1 km x 1 km, 60 %, 2 m voxels; straight line {straight:.0f} m; "
        f"A* grid path {astar.stats['grid_path_cost_m']:.0f} m, pruned {pruned:.0f} m"
    )
    header = ("RRT*", "budget s", "median m", "min m", "max m", "first path s", "free")
    print("{:28s} {:>8s} {:>9s} {:>7s} {:>7s} {:>12s} {:>5s}".format(*header))
    rivals = (
        ("missionplan RRT* + pruning", lambda b, sd: ours_rrt(space, s, g, b, sd)),
        ("OMPL RRTstar + simplifier", lambda b, sd: ompl_rrt(space, s, g, b, sd, step)),
        ("  same, checks every half cell", lambda b, sd: ompl_rrt(space, s, g, b, sd, step, True)),
    )
    for budget in budgets:
        for name, run in rivals:
            results = [run(budget, seed) for seed in seeds]
            lengths = [r[0] for r in results if math.isfinite(r[0])]
            firsts = [r[1] for r in results if math.isfinite(r[1])]
            free = sum(r[2] for r in results)
            median = statistics.median(lengths) if lengths else math.nan
            first = statistics.median(firsts) if firsts else math.nan
            print(
                f"{name:28s} {budget:8g} {median:9.1f} {min(lengths, default=math.nan):7.1f} "
                f"{max(lengths, default=math.nan):7.1f} {first:12.3f} {free:>3d}/{len(results)}"
            )

    print(f"\n{'PSO, 150 x 200':28s} {'median s':>8s} {'collision-free':>15s} {'length m':>9s}")

    def row(name: str, runs: list[tuple[float, bool, float]]) -> float:
        seconds = statistics.median(t for t, _, _ in runs)
        lengths = [length for _, _, length in runs if math.isfinite(length)]
        free = sum(f for _, f, _ in runs)
        print(f"{name:28s} {seconds:8.3f} {free:>11d}/{len(runs)} {statistics.median(lengths):9.1f}")
        return seconds

    ours_s = row("missionplan PSO", [ours_pso(space, s, g, seed) for seed in seeds])
    try:
        theirs_s = row(
            "pyswarms GlobalBestPSO", [pyswarms_pso(space, s, g, seed) for seed in range(args.pyswarms_seeds)]
        )
        print(f"  ratio: pyswarms takes {theirs_s / ours_s:.1f}x the time of missionplan PSO")
    except ImportError:
        print("pyswarms not installed: pip install -e '.[bench]'")

    if not args.skip_2km:
        space2, s2, g2 = city_map(2000.0)
        ours2 = [ours_pso(space2, s2, g2, seed) for seed in seeds]
        print(
            f"\n== 2 km map: missionplan PSO median {statistics.median(t for t, _, _ in ours2):.3f} s, "
            f"collision-free {sum(f for _, f, _ in ours2)}/{len(ours2)}"
        )
    sys.stdout.flush()
    os._exit(0)  # OMPL's bindings report leaked objects at interpreter exit; nothing is left to do


if __name__ == "__main__":
    main()

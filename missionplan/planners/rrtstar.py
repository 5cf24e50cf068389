"""RRT* (Karaman & Frazzoli 2011) in the voxel map's continuous space, with optional informed sampling.

The paper's "random choosing rate" of 0.5 is the goal bias: half the samples are the goal. The
rewiring radius shrinks as gamma (log n / n)^(1/3), gamma from the free volume as Karaman and
Frazzoli give it, capped by the steering step. Every edge is checked on the map as a segment
(the same traversal that guarantees the safety distance), never only at its ends. After the
first solution, samples may be drawn from the prolate spheroid that can still improve it
(Informed RRT*, Gammell et al. 2014). The search runs until the time or iteration budget.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from geo.voxels import VoxelMap
from missionplan.planners.base import FloatArray, NoPathFound, PlannerOutput, Progress
from missionplan.planners.options import option


@dataclass
class RRTStar:
    title: ClassVar[str] = "RRT*"  # how help and reports name it
    goal_bias: float = option(
        0.5, "the paper's random choosing rate (0.5)", valid=lambda p: 0 <= p <= 1, rule="between 0 and 1"
    )
    step: float | None = option(  # None: _default_step()
        None, "steering step (default: a tenth of the map diagonal, at least 8 voxels and 8 m)", metavar="M"
    )
    max_iter: int = option(200_000, "iterations at most", metavar="N", valid=lambda n: n >= 1, rule="positive")
    time_budget: float = option(1.0, "seconds at most (default 1 s)", metavar="S")
    informed: bool = option(True, "keep sampling the whole map after the first solution (plain RRT*)")
    seed: int | None = None
    name: str = "rrtstar"

    def solve(self, space: VoxelMap, start: FloatArray, goal: FloatArray, progress: Progress | None) -> PlannerOutput:
        rng = np.random.default_rng(self.seed)
        step = self.step or _default_step(space)
        lo, hi = space.bounds
        lo = lo + 1e-6
        hi = hi - 1e-6
        gamma = _gamma(space)
        capacity = min(self.max_iter, 1_000_000) + 2
        pos = np.empty((capacity, 3))
        cost = np.empty(capacity)
        parent = np.empty(capacity, np.int64)
        children: list[list[int]] = [[]]
        pos[0], cost[0], parent[0] = start, 0.0, -1
        n = 1
        best_cost, best_parent = math.inf, -1
        if space.segment_free(start, goal):
            best_cost, best_parent = float(np.linalg.norm(goal - start)), 0
        c_min = float(np.linalg.norm(goal - start))
        rotation = _rotation_to(goal - start)
        centre = (start + goal) / 2
        started = time.perf_counter()
        first_solution_s = 0.0 if best_parent >= 0 else math.nan
        iterations = 0
        deadline = started + self.time_budget
        while iterations < self.max_iter and n < capacity:
            if iterations % 64 == 0 and time.perf_counter() > deadline:
                break
            iterations += 1
            if rng.random() < self.goal_bias:
                # the paper's goal bias; once the goal is reached, that share of samples refines
                # the best path instead (near it), where samples at the goal would do nothing
                sample = goal if best_parent < 0 else _near_path(rng, _branch(pos, parent, best_parent, goal), step)
            elif self.informed and math.isfinite(best_cost) and best_cost > c_min:
                sample = _informed_sample(rng, centre, rotation, best_cost, c_min)
                if np.any(sample < lo) or np.any(sample > hi):
                    continue
            else:
                sample = lo + rng.random(3) * (hi - lo)
            d2 = np.einsum("ij,ij->i", pos[:n] - sample, pos[:n] - sample)
            nearest = int(np.argmin(d2))
            dist = math.sqrt(float(d2[nearest]))
            if dist < 1e-9:
                continue
            # toward the goal, until it is reached, go as far as is free (RRT-Connect's greedy
            # connect: a first path fast); otherwise one step
            limit = dist if sample is goal and best_parent < 0 else min(step, dist)
            new = pos[nearest] + (sample - pos[nearest]) * (limit / dist)
            # extend only as far as the map is free ("extend until blocked", not "all or nothing")
            reach = float(space.segments_reach(pos[nearest], new)[0])
            if reach < 1.0:
                length = limit * reach - 0.05 * space.resolution
                if length < 0.5 * space.resolution:
                    continue
                new = pos[nearest] + (new - pos[nearest]) * (length / limit)
            radius = min(step, gamma * (math.log(n + 1) / (n + 1)) ** (1 / 3))
            d_new = np.sqrt(np.einsum("ij,ij->i", pos[:n] - new, pos[:n] - new))
            near = np.flatnonzero(d_new <= max(radius, 1e-9))
            if nearest not in near:
                near = np.append(near, nearest)
            through = cost[near] + d_new[near]
            order = np.argsort(through)
            free = space.segments_free(pos[near[order]], np.broadcast_to(new, (len(near), 3)))
            if not free.any():
                continue
            pick = int(np.flatnonzero(free)[0])
            chosen = int(near[order[pick]])
            k = n
            pos[k], cost[k], parent[k] = new, float(through[order[pick]]), chosen
            children.append([])
            children[chosen].append(k)
            n += 1
            # rewire: neighbours that are cheaper to reach through the new node
            better = near[(cost[k] + d_new[near] < cost[near] - 1e-9) & (near != chosen)]
            if len(better):
                ok = space.segments_free(np.broadcast_to(new, (len(better), 3)), pos[better])
                for j in better[ok]:
                    children[int(parent[j])].remove(int(j))
                    parent[j] = k
                    children[k].append(int(j))
                    _propagate(int(j), cost[k] + d_new[j] - cost[j], cost, children)
            # the goal, reached from the new node? (in sight, at any distance)
            to_goal = float(np.linalg.norm(goal - new))
            if cost[k] + to_goal < best_cost and space.segment_free(new, goal):
                if best_parent < 0:
                    first_solution_s = time.perf_counter() - started
                best_cost, best_parent = cost[k] + to_goal, k
            if progress and iterations % 2000 == 0:
                shown = f"{best_cost:.0f} m" if math.isfinite(best_cost) else "none yet"
                progress(f"RRT*: {iterations:,} iterations, {n:,} nodes, best {shown}")
        if best_parent < 0:
            raise NoPathFound(
                f"RRT* found no path in {iterations:,} iterations ({time.perf_counter() - started:.1f} s, "
                f"{n:,} nodes); a longer --time-budget may help"
            )
        # costs along the best branch may have dropped by rewiring since it was found
        best_cost = float(cost[best_parent] + np.linalg.norm(goal - pos[best_parent]))
        path = _branch(pos, parent, best_parent, goal)
        return PlannerOutput(
            path=path,
            stats={
                "iterations": iterations,
                "nodes": n,
                "tree_path_cost_m": best_cost,
                "first_solution_s": first_solution_s,
                "step_m": step,
            },
        )


def _branch(pos: FloatArray, parent: npt.NDArray[np.int64], leaf: int, goal: FloatArray) -> FloatArray:
    chain = [leaf]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    return np.vstack([pos[chain[::-1]], goal])


def _near_path(rng: np.random.Generator, path: FloatArray, spread: float) -> FloatArray:
    """A point near a random place along the path (Gaussian, ``spread`` / 2 across)."""
    legs = np.linalg.norm(np.diff(path, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(legs)])
    t = rng.uniform(0.0, along[-1])
    i = min(int(np.searchsorted(along, t, side="right") - 1), len(legs) - 1)
    point = path[i] + (path[i + 1] - path[i]) * ((t - along[i]) / max(float(legs[i]), 1e-12))
    sample: FloatArray = point + rng.normal(0.0, spread / 2, 3)
    return sample


def _propagate(node: int, delta: float, cost: npt.NDArray[np.float64], children: list[list[int]]) -> None:
    stack = [node]
    while stack:
        j = stack.pop()
        cost[j] += delta
        stack.extend(children[j])


def _gamma(space: VoxelMap) -> float:
    """Karaman & Frazzoli's lower bound on gamma for d = 3, with a 10 % margin."""
    free_volume = space.free_volume()
    unit_ball = 4.0 / 3.0 * math.pi
    return float(1.1 * 2.0 * (1.0 + 1.0 / 3.0) ** (1 / 3) * (free_volume / unit_ball) ** (1 / 3))


def _rotation_to(direction: FloatArray) -> FloatArray:
    """A rotation whose first column is the unit vector along ``direction``."""
    a = direction / max(float(np.linalg.norm(direction)), 1e-12)
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    b = np.cross(a, helper)
    b /= np.linalg.norm(b)
    return np.column_stack([a, b, np.cross(a, b)])


def _informed_sample(
    rng: np.random.Generator, centre: FloatArray, rotation: FloatArray, c_best: float, c_min: float
) -> FloatArray:
    """Uniform in the prolate spheroid of points whose start + goal distances sum to under c_best."""
    ball = rng.normal(size=3)
    ball *= rng.random() ** (1 / 3) / np.linalg.norm(ball)
    minor = math.sqrt(max(c_best**2 - c_min**2, 0.0)) / 2
    sample: FloatArray = centre + rotation @ (np.array([c_best / 2, minor, minor]) * ball)
    return sample


def _default_step(space: VoxelMap) -> float:
    """8 cells, at least 8 m, and at least a tenth of the map's horizontal diagonal (long legs on big maps)."""
    lo, hi = space.bounds
    return max(8.0, 8.0 * space.resolution, 0.1 * float(np.hypot(*(hi - lo)[:2])))

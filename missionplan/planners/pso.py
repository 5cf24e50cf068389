"""Particle swarm optimisation of a path (global-best PSO, the paper's 150 × 200, c1 = c2 = 1.9).

A particle is ``waypoints`` intermediate points between start and goal. Its fitness is the path
length plus penalties: metres of path inside blocked cells or off the map (the voxel map's own
traversal, in C, for all particles at once), degrees of turns sharper than the limit, and
altitude outside the allowed band. Inertia falls linearly from ``w_start`` to ``w_end``;
velocities are clamped to a fraction of the map's span. If the best particle still touches a
blocked cell, there is no feasible path: the planner says so rather than return it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from geo.voxels import VoxelMap
from missionplan.planners.base import FloatArray, NoPathFound, PlannerOutput, Progress
from missionplan.planners.options import option

COLLISION_WEIGHT = 200.0  # fitness per metre inside an obstacle: any collision outweighs a long detour
TURN_WEIGHT = 5.0  # per degree under the turn limit
ALTITUDE_WEIGHT = 50.0  # per metre outside [min_alt, max_alt]


@dataclass
class PSO:
    title: ClassVar[str] = "PSO"  # how help and reports name it
    particles: int = option(150, "swarm size (the paper's 150)", valid=lambda n: n >= 1, rule="positive")
    iterations: int = option(200, "iterations (the paper's 200)", valid=lambda n: n >= 0, rule="0 or more")
    c1: float = option(1.9, "cognitive coefficient, pull to a particle's own best (the paper's 1.9)")
    c2: float = option(1.9, "social coefficient, pull to the swarm's best (the paper's 1.9)")
    w_start: float = option(
        0.9, "inertia weight, falling linearly from W0 to W1 (default 0.9,0.4)", flag="inertia", metavar="W0,W1"
    )
    w_end: float = option(0.4, "the inertia weight at the last iteration (W1 of --inertia)", flag="inertia")
    v_max: float = option(0.1, "velocity limit, fraction of the map span")  # per iteration
    waypoints: int = option(5, "intermediate waypoints per particle", valid=lambda n: n >= 1, rule="positive")
    min_turn_angle: float = 30.0
    seed: int | None = None
    name: str = "pso"

    def solve(self, space: VoxelMap, start: FloatArray, goal: FloatArray, progress: Progress | None) -> PlannerOutput:
        rng = np.random.default_rng(self.seed)
        lo, hi = space.bounds
        lo = np.array([lo[0], lo[1], space.min_alt])
        hi = np.array([hi[0], hi[1], space.max_alt]) - 1e-6
        k, n = self.waypoints, self.particles
        span = np.tile(hi - lo, k)
        low, high = np.tile(lo, k), np.tile(hi, k)
        v_max = self.v_max * span

        x = self._initial_swarm(rng, start, goal, low, high)
        v = rng.uniform(-1, 1, x.shape) * v_max * 0.1
        fitness = self.fitness(space, start, goal, x)
        p_best, p_fit = x.copy(), fitness.copy()
        g = int(np.argmin(p_fit))
        started = time.perf_counter()
        for it in range(self.iterations):
            w = self.w_start + (self.w_end - self.w_start) * it / max(1, self.iterations - 1)
            r1, r2 = rng.random(x.shape), rng.random(x.shape)
            v = w * v + self.c1 * r1 * (p_best - x) + self.c2 * r2 * (p_best[g] - x)
            np.clip(v, -v_max, v_max, out=v)
            x = np.clip(x + v, low, high)
            fitness = self.fitness(space, start, goal, x)
            improved = fitness < p_fit
            p_best[improved], p_fit[improved] = x[improved], fitness[improved]
            g = int(np.argmin(p_fit))
            if progress:  # the terminal line throttles itself
                progress(f"PSO: iteration {it + 1}/{self.iterations}, best fitness {p_fit[g]:.1f}")
        elapsed = time.perf_counter() - started
        path = np.vstack([start, p_best[g].reshape(k, 3), goal])
        if not space.path_free(path):
            inside = float(space.segments_blocked(path[:-1], path[1:]).sum())
            raise NoPathFound(
                f"no feasible path: PSO's best particle still collides ({inside:.1f} m inside inflated "
                f"obstacles after {self.iterations} iterations of {n} particles); more --waypoints "
                "(a longer route needs more turns) or more --iterations may help"
            )
        return PlannerOutput(
            path=path,
            stats={
                "particles": n,
                "iterations": self.iterations,
                "best_fitness": float(p_fit[g]),
                "swarm_time_s": elapsed,
            },
        )

    def _initial_swarm(
        self, rng: np.random.Generator, start: FloatArray, goal: FloatArray, low: FloatArray, high: FloatArray
    ) -> FloatArray:
        """Half the swarm near the straight line (spread growing with the distance), half anywhere."""
        k, n = self.waypoints, self.particles
        t = np.linspace(0, 1, k + 2)[1:-1]
        line = (start[None, :] + t[:, None] * (goal - start)[None, :]).ravel()
        spread = 0.25 * float(np.linalg.norm(goal - start)) + 5.0
        near = line[None, :] + rng.normal(0.0, spread, (n - n // 2, 3 * k))
        anywhere = rng.uniform(low, high, (n // 2, 3 * k))
        return np.clip(np.vstack([near, anywhere]), low, high)

    def fitness(self, space: VoxelMap, start: FloatArray, goal: FloatArray, x: FloatArray) -> FloatArray:
        """Fitness of every particle at once (lower is better)."""
        n, k = len(x), self.waypoints
        pts = np.concatenate(
            [np.broadcast_to(start, (n, 1, 3)), x.reshape(n, k, 3), np.broadcast_to(goal, (n, 1, 3))], axis=1
        )
        legs = np.diff(pts, axis=1)
        norms = np.linalg.norm(legs, axis=2)
        length = norms.sum(axis=1)
        blocked = space.segments_blocked(pts[:, :-1].reshape(-1, 3), pts[:, 1:].reshape(-1, 3)).reshape(n, k + 1)
        blocked_m = blocked.sum(axis=1)
        a, b = -legs[:, :-1], legs[:, 1:]
        denom = norms[:, :-1] * norms[:, 1:]
        cos = np.einsum("ijk,ijk->ij", a, b) / np.where(denom > 0, denom, 1.0)
        interior = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        sharp = np.maximum(self.min_turn_angle - interior, 0.0).sum(axis=1)
        z = pts[:, 1:-1, 2]
        outside = (np.maximum(space.min_alt - z, 0) + np.maximum(z - space.max_alt, 0)).sum(axis=1)
        value: FloatArray = length + COLLISION_WEIGHT * blocked_m + TURN_WEIGHT * sharp + ALTITUDE_WEIGHT * outside
        return value

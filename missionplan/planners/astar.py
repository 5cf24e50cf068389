"""A* on the voxel map's 26-connected grid (compiled core in ``_astar.c``).

Optimal on the grid with either heuristic. ``euclidean`` is the paper's; ``octile`` (the
default) is the exact obstacle-free distance on the 26-grid, so it is still admissible
and consistent but tighter, and expands far fewer nodes for the same path cost.

Except past ``max_expanded`` nodes: where towers stand across the way the heuristic is weak and
an optimal search floods plateaus of equal cost (a 6 km route over tiled Boston expanded 33 M
nodes in half a minute, where the other routes measured take 0.2-2.2 M). Then the search goes
on as weighted A* (the heuristic times the first of ``fallback_weights``, then the next if that
too runs out), from where it stands rather than from the start again, so the expansions spent
are not lost: its path costs at most that factor more on the grid. The stats say so
(``weight``); ``max_expanded=0`` keeps A* optimal whatever it costs.

The core reads the map's column bounds (``lo``/``hi``/``ground``, and on terrain maps the
per-column ceiling ``top``) directly. Grids of up to
about 33 M cells keep the search state dense (10 bytes a cell); larger ones, city maps of
billions of cells, keep it in 8 x 8 x 8 bricks made as the search reaches them, so memory
follows the cells searched rather than the map.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from geo.voxels import VoxelMap
from missionplan.planners import _astar  # type: ignore[attr-defined]
from missionplan.planners.base import FloatArray, NoPathFound, PlannerOutput, Progress
from missionplan.planners.options import option

HEURISTICS = {"euclidean": 0, "octile": 1}


@dataclass
class AStar:
    title: ClassVar[str] = "A*"  # how help and reports name it
    heuristic: str = option(
        "octile",
        "A* heuristic: octile (default, fewer expansions) or euclidean (the paper's); both optimal",
        choices=("octile", "euclidean"),
    )
    max_expanded: int = option(
        4_000_000,
        "A* expansions before it turns to weighted A* (at most 1.05x, then 1.2x the grid optimum; 0: optimal)",
        metavar="N",
        valid=lambda n: n >= 0,
        rule="0 (no limit) or more",
    )
    fallback_weights: tuple[float, ...] = (1.05, 1.2)  # each but the last also stops at max_expanded
    progress_every: int = 1 << 18
    name: str = "astar"

    def __post_init__(self) -> None:
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"unknown A* heuristic {self.heuristic!r}; choose from {', '.join(HEURISTICS)}")
        if self.max_expanded < 0 or not self.fallback_weights or min(self.fallback_weights) < 1.0:
            raise ValueError("A* max_expanded must be at least 0 and every fallback weight at least 1")

    def solve(self, space: VoxelMap, start: FloatArray, goal: FloatArray, progress: Progress | None) -> PlannerOutput:
        s_cell, g_cell = space.cell_of(np.vstack([start, goal]))
        weights = (1.0, *self.fallback_weights) if self.max_expanded else (1.0,)

        def report(n: int) -> None:
            if progress is not None:
                # each weight but the last has max_expanded expansions, so the count says which one runs
                weight = weights[min((n - 1) // max(self.max_expanded, 1), len(weights) - 1)]
                progress(f"A*: {n:,} nodes expanded" + (f" (weighted {weight:g})" if weight > 1 else ""))

        found: tuple[list[int] | None, float, int, float] = _astar.search(
            space.lo,
            space.hi,
            space.shape,
            int(space.ground),
            tuple(int(v) for v in s_cell),
            tuple(int(v) for v in g_cell),
            HEURISTICS[self.heuristic],
            report,
            self.progress_every,
            top=space.top,
            max_expanded=self.max_expanded,
            fallback=weights[1:],
        )
        cells, cost, expanded, weight = found
        if cells is None:
            free_ends = space.is_free(np.vstack([start, goal]))
            where = [name for name, free in zip(("start", "goal"), free_ends, strict=True) if not free]
            if where:
                limits = "" if space.top is None else ", or above the ceiling of max_alt over the ground"
                raise NoPathFound(
                    f"the {' and '.join(where)} lies in a blocked cell of the map (within the safety distance of "
                    f"a building or the ground, below min_alt{limits})"
                )
            raise NoPathFound(f"A* expanded {expanded:,} nodes and no free path connects start and goal on the map")
        centres = space.center_of(np.asarray(cells, np.int64).reshape(-1, 3))
        # start -> its own cell centre stays inside that cell; likewise at the goal.
        path = np.vstack([start, centres, goal])
        grid_cost = float(cost) * space.resolution
        ends = float(np.linalg.norm(centres[0] - start) + np.linalg.norm(goal - centres[-1]))
        return PlannerOutput(
            path=path,
            stats={
                "heuristic": self.heuristic,
                "weight": weight,
                "nodes_expanded": int(expanded),
                "grid_path_cost_m": grid_cost + ends,
                "grid_path_cells": len(centres),
            },
        )

"""Planners behind one interface (``base.Planner``), chosen by name."""

from __future__ import annotations

from typing import Any

from missionplan.planners.astar import AStar
from missionplan.planners.base import NoPathFound, Planner, PlannerOutput, Progress
from missionplan.planners.pso import PSO
from missionplan.planners.rrtstar import RRTStar

ALGORITHMS = ("astar", "rrtstar", "pso")


def make_planner(algo: str, **options: Any) -> Planner:
    """The planner for ``algo``, configured from the options it knows (others are ignored)."""
    classes: dict[str, Any] = {"astar": AStar, "rrtstar": RRTStar, "pso": PSO}
    if algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")
    cls = classes[algo]
    known = {name for name in cls.__dataclass_fields__ if name != "name"}
    planner: Planner = cls(**{k: v for k, v in options.items() if k in known and v is not None})
    return planner


__all__ = ["ALGORITHMS", "PSO", "AStar", "NoPathFound", "Planner", "PlannerOutput", "Progress", "RRTStar",
           "make_planner"]  # fmt: skip

"""Planners behind one interface (``base.Planner``), chosen by name."""

from __future__ import annotations

from typing import Any

from missionplan.planners.astar import AStar
from missionplan.planners.base import NoPathFound, Planner, PlannerOutput, Progress

ALGORITHMS = ("astar",)


def make_planner(algo: str, **options: Any) -> Planner:
    if algo == "astar":
        return AStar(heuristic=options.get("heuristic") or "octile")
    raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")


__all__ = ["ALGORITHMS", "AStar", "NoPathFound", "Planner", "PlannerOutput", "Progress", "make_planner"]

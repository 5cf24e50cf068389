"""Planners behind one interface (``base.Planner``), chosen by name."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from missionplan.planners.astar import AStar
from missionplan.planners.base import NoPathFound, Planner, PlannerOutput, Progress
from missionplan.planners.options import PlannerOption, declared
from missionplan.planners.pso import PSO
from missionplan.planners.rrtstar import RRTStar

ALGORITHMS = ("astar", "rrtstar", "pso")
_CLASSES: dict[str, Any] = {"astar": AStar, "rrtstar": RRTStar, "pso": PSO}  # a new planner: one line here

# every planner's options by name, as each planner declares them (planners.options)
OPTIONS: dict[str, PlannerOption] = {o.name: o for algo in ALGORITHMS for o in declared(_CLASSES[algo], algo)}


def title_of(algo: str) -> str:
    """How help and reports name a planner: A*, RRT*, PSO."""
    return str(_CLASSES[algo].title)


def foreign_options(algo: str, options: Mapping[str, Any]) -> list[str]:
    """The flags of options set away from their defaults that belong to another planner: they do
    nothing for ``algo``."""
    found = []
    for name, value in options.items():
        o = OPTIONS.get(name)
        if o is not None and o.planner != algo and value is not None and value != o.default and o.flag not in found:
            found.append(o.flag)
    return found


def make_planner(algo: str, **options: Any) -> Planner:
    """The planner for ``algo``, configured from the options it knows (its own, and the plan's
    ``seed`` and ``min_turn_angle`` where it takes them); ``foreign_options`` names the others a
    caller set, so that it can say they do nothing."""
    if algo not in _CLASSES:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")
    cls = _CLASSES[algo]
    known = set(cls.__dataclass_fields__) - {"name"}
    planner: Planner = cls(**{k: v for k, v in options.items() if k in known and v is not None})
    return planner


__all__ = [
    "ALGORITHMS",
    "OPTIONS",
    "PSO",
    "AStar",
    "NoPathFound",
    "Planner",
    "PlannerOption",
    "PlannerOutput",
    "Progress",
    "RRTStar",
    "foreign_options",
    "make_planner",
    "title_of",
]

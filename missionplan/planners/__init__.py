"""Planners behind one interface (``base.Planner``), chosen by name."""

from __future__ import annotations

from typing import Any

from missionplan.planners.astar import AStar
from missionplan.planners.base import NoPathFound, Planner, PlannerOutput, Progress
from missionplan.planners.pso import PSO
from missionplan.planners.rrtstar import RRTStar

ALGORITHMS = ("astar", "rrtstar", "pso")
_CLASSES: dict[str, Any] = {"astar": AStar, "rrtstar": RRTStar, "pso": PSO}


def options_of(algo: str) -> set[str]:
    """The options a planner declares (its dataclass fields), as OMPL planners declare their params."""
    return {name for name in _CLASSES[algo].__dataclass_fields__ if name != "name"}


def foreign_options(algo: str, options: dict[str, Any]) -> list[str]:
    """Options set away from their defaults that belong to another planner: they do nothing for ``algo``."""
    own = options_of(algo)
    found = []
    for other, cls in _CLASSES.items():
        for name in sorted(options_of(other) - own):
            default = getattr(cls, name, None)
            if options.get(name) is not None and options[name] != default and name not in found:
                found.append(name)
    return found


def make_planner(algo: str, **options: Any) -> Planner:
    """The planner for ``algo``, configured from the options it knows; ``foreign_options`` names the
    others a caller set, so that it can say they do nothing."""
    if algo not in _CLASSES:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")
    cls = _CLASSES[algo]
    known = options_of(algo)
    planner: Planner = cls(**{k: v for k, v in options.items() if k in known and v is not None})
    return planner


__all__ = [
    "ALGORITHMS",
    "PSO",
    "AStar",
    "NoPathFound",
    "Planner",
    "PlannerOutput",
    "Progress",
    "RRTStar",
    "foreign_options",
    "make_planner",
    "options_of",
]  # fmt: skip

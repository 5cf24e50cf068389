"""Errors a user can act on, each with its own exit code (documented in docs/planning.md, "Exit codes")."""

from __future__ import annotations


class MissionPlanError(Exception):
    exit_code = 1


class BadInput(MissionPlanError):
    """The city, the end points or an option cannot be used."""

    exit_code = 2


class NoPath(MissionPlanError):
    """The planner found no collision-free path on the map."""

    exit_code = 3


class Infeasible(MissionPlanError):
    """A path exists (or might) but the mission cannot meet its constraints."""

    exit_code = 4


EXIT_OK = 0
EXIT_INFEASIBLE = Infeasible.exit_code

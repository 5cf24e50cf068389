"""Errors a user can act on, and the one table of exit codes (documented in docs/planning.md, "Exit codes").

Every exit code the commands return is an ``ExitCode``; each error class carries its own.
"""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    """What ``missionplan`` (and ``missionplan batch``) exit with; the README's table."""

    OK = 0
    """Planned, every constraint met (with ``--upload``: uploaded, read back and compared)."""
    FAILURE = 1
    """A failure that is not the input's: a bug, or a batch engine's worker that died."""
    BAD_INPUT = 2
    """Bad input: an unreadable file, an end point that cannot be used, a bad option."""
    NO_PATH = 3
    """No path: the map has no collision-free connection."""
    INFEASIBLE = 4
    """Infeasible: a path exists (or might) but the mission breaks a constraint."""
    NO_VEHICLE = 5
    """No vehicle: the link cannot be opened, or no autopilot heartbeat in time."""
    UPLOAD_FAILED = 6
    """Upload failed: refused, the vehicle went silent, the read-back differs, or a parameter did not take."""
    INTERRUPTED = 130
    """Interrupted (Ctrl-C): 128 + SIGINT, as shells report it."""


class MissionPlanError(Exception):
    exit_code: int = ExitCode.FAILURE


class BadInput(MissionPlanError):
    """The city, the end points or an option cannot be used."""

    exit_code = ExitCode.BAD_INPUT


class NoPath(MissionPlanError):
    """The planner found no collision-free path on the map."""

    exit_code = ExitCode.NO_PATH


class Infeasible(MissionPlanError):
    """A path exists (or might) but the mission cannot meet its constraints."""

    exit_code = ExitCode.INFEASIBLE

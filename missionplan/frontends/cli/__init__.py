"""The command-line front ends: ``missionplan`` (``command``), ``missionplan batch`` (``batch``), their
arguments (``args``), what they show while they work (``terminal``), the text report (``report``)
and the generated CLI reference (``docs``).

May import everything below it: the workflow, planning, the vehicle layer, batch, study, views.
Nothing else in ``missionplan`` imports it.
"""

from __future__ import annotations

from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """The ``missionplan`` console script; ``missionplan.frontends.cli.command`` is imported only when it runs."""
    from missionplan.frontends.cli.command import main as run

    return run(argv)

"""A planner's options, declared once on the planner itself (as OMPL planners declare their params).

A planner's dataclass marks a field as a user option with ``option(...)``: its default, a line
of help, and how it is checked. The CLI's flags, ``missionplan.plan()``'s keywords, the MAVProxy
module's settings, ``missionplan batch`` and the ``--json`` document's ``params`` all read
``planners.OPTIONS``, so a new planner's options reach every front end without another line.
Fields without ``option`` (a planner's name, its progress cadence, ``seed`` and
``min_turn_angle``, which the plan's own parameters hand in) are not options.
"""

from __future__ import annotations

import types
import typing
from collections.abc import Callable, Iterator
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

OPTION = "missionplan.option"  # the key of a field's metadata that makes it an option


@dataclass(frozen=True)
class Spec:
    help: str
    flag: str | None = None  # the CLI's flag (without --) when it is not the name's
    choices: tuple[str, ...] | None = None
    metavar: str | None = None
    valid: Callable[[Any], bool] | None = None
    rule: str = ""  # what valid asks, for the error: "must be <rule>"


def option(
    default: Any,
    help: str,
    *,
    flag: str | None = None,
    choices: tuple[str, ...] | None = None,
    metavar: str | None = None,
    valid: Callable[[Any], bool] | None = None,
    rule: str = "",
) -> Any:
    """A dataclass field that is a user option. Options of one planner that share a ``flag`` are
    given together on the command line, comma-separated in the order they are declared (PSO's
    ``--inertia W0,W1`` sets ``w_start`` and ``w_end``). A bool defaulting to True is turned off
    by ``--no-FLAG``."""
    spec = Spec(help, flag, choices, metavar, valid, rule)
    return field(default=default, metadata={OPTION: spec})


@dataclass(frozen=True)
class PlannerOption:
    """One planner option as every front end sees it."""

    name: str  # the keyword: plan(name=...), PlanParams.planner[name], the --json params key
    planner: str  # the algorithm that reads it
    default: Any
    kind: str  # bool, int, float or str
    optional: bool  # None is allowed (and means: the planner chooses)
    spec: Spec

    @property
    def flag(self) -> str:
        """The CLI's flag, without --: a bool that defaults to on is turned off by ``no-NAME``."""
        flag = self.spec.flag or self.name.replace("_", "-")
        return f"no-{flag}" if self.kind == "bool" and self.default is True else flag

    def check(self, value: Any) -> str | None:
        """What is wrong with ``value`` for this option (None: nothing)."""
        if value is None:
            return None if self.optional else f"--{self.flag} needs a value"
        if self.spec.choices is not None and value not in self.spec.choices:
            return f"--{self.flag} must be one of {', '.join(self.spec.choices)}, not {value!r}"
        if self.spec.valid is not None and not self.spec.valid(value):
            return f"--{self.flag} must be {self.spec.rule}"
        return None


def _kind(hint: Any) -> tuple[str, bool]:
    args = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    base = [a for a in args if a is not type(None)]
    if len(base) != 1 or base[0] not in (bool, int, float, str):
        raise TypeError(f"a planner option is a bool, int, float or str (or one of them or None), not {hint}")
    return base[0].__name__, len(base) < len(args)


def declared(cls: type, planner: str) -> Iterator[PlannerOption]:
    """The options a planner class declares, in declaration order."""
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        spec = f.metadata.get(OPTION)
        if spec is not None:
            kind, optional = _kind(hints[f.name])
            default = f.default if f.default is not MISSING else None
            yield PlannerOption(f.name, planner, default, kind, optional, spec)

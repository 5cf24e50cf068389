"""Write docs/cli.md, the command-line reference, from the argparse parsers themselves.

    python -m missionplan.frontends.cli.docs            # rewrite docs/cli.md
    python -m missionplan.frontends.cli.docs --check    # exit 1 when docs/cli.md is out of date

Each command's options are rendered as Markdown tables (option, argument, default, help) straight
from the parsers' actions, not from ``format_help()``: argparse's own layout depends on the
terminal's width (COLUMNS) and changes between Python versions, this does not. A default that
depends on the machine (batch's ``--workers``) is written as what it means, not as this machine's
number, so that the file is the same wherever it is generated.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from missionplan.errors import ExitCode

__all__ = ["COMMANDS", "DEFAULT_OUTPUT", "main", "render"]

DEFAULT_OUTPUT = Path(__file__).resolve().parents[3] / "docs" / "cli.md"

# defaults computed from the machine the parser is built on: (prog, dest) -> what they mean
MACHINE_DEPENDENT = {("missionplan batch", "workers"): "this machine's CPUs"}


def _plan() -> argparse.ArgumentParser:
    from missionplan.frontends.cli.args import plan_parser

    return plan_parser()


def _city() -> argparse.ArgumentParser:
    from missionplan.frontends.cli.args import city_parser

    return city_parser()


def _convert() -> argparse.ArgumentParser:
    from missionplan.frontends.cli.args import convert_parser

    return convert_parser()


def _scenario() -> argparse.ArgumentParser:
    from missionplan.frontends.cli.args import scenario_parser

    return scenario_parser()


def _compare() -> argparse.ArgumentParser:
    from missionplan.frontends.cli.args import compare_parser

    return compare_parser()


def _batch() -> argparse.ArgumentParser:
    from missionplan.frontends.cli.batch import batch_parser

    return batch_parser()


def _fly_batch() -> argparse.ArgumentParser:
    from missionplan.frontends.cli.fly_batch import fly_batch_parser

    return fly_batch_parser()


def _show() -> argparse.ArgumentParser:
    from missionplan.views.show import show_parser

    return show_parser()


# every command `missionplan.frontends.cli.command.main` dispatches to, in the order the reference lists them
COMMANDS: tuple[tuple[str, Callable[[], argparse.ArgumentParser]], ...] = (
    ("missionplan", _plan),
    ("missionplan city", _city),
    ("missionplan city convert", _convert),
    ("missionplan scenario", _scenario),
    ("missionplan compare", _compare),
    ("missionplan batch", _batch),
    ("missionplan fly-batch", _fly_batch),
    ("missionplan show", _show),
)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _value(value: object) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _default(prog: str, action: argparse.Action) -> str:
    if (prog, action.dest) in MACHINE_DEPENDENT:
        return MACHINE_DEPENDENT[(prog, action.dest)]
    if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction | argparse._VersionAction):
        return ""
    value = action.default
    if value is None or value == argparse.SUPPRESS or isinstance(action, argparse._AppendAction):
        return ""
    if isinstance(value, list | tuple):
        sep = " " if isinstance(action.nargs, int) else ","
        return sep.join(_value(v) for v in value)
    return _value(value)


def _argument(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ""
    if action.choices is not None:
        return "|".join(str(c) for c in action.choices)
    if action.metavar is not None:
        metavar = action.metavar
        return " ".join(metavar) if isinstance(metavar, tuple) else metavar
    name = action.dest.upper()
    return " ".join([name] * action.nargs) if isinstance(action.nargs, int) else name


def _help(action: argparse.Action) -> str:
    if not action.help:
        return ""
    params = {**vars(action), "prog": ""}
    return action.help % params if "%(" in action.help else action.help


def _table(prog: str, actions: Sequence[argparse.Action]) -> list[str]:
    lines = ["| option | argument | default | meaning |", "|---|---|---|---|"]
    for action in actions:
        if action.help == argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
            continue
        name = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.metavar or action.dest}`"
        if action.required and action.option_strings:
            name += " (required)"
        argument = _argument(action)
        cells = [name, f"`{argument}`" if argument else "", _default(prog, action), _help(action)]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return lines


def render_parser(prog: str, parser: argparse.ArgumentParser) -> list[str]:
    out = [f"## `{prog}`", ""]
    if parser.description:
        out += [parser.description, ""]
    for group in parser._action_groups:
        actions = [a for a in group._group_actions if not isinstance(a, argparse._HelpAction)]
        if not actions:
            continue
        title = group.title or ""
        if title in ("positional arguments", "options", "optional arguments"):
            title = "arguments" if title.startswith("positional") else "options"
        out += [f"### {title}", ""]
        out += _table(prog, actions)
        out.append("")
    return out


def render() -> str:
    """The whole reference, deterministic: the same parsers give the same text on any machine."""
    out = [
        "# Command-line reference",
        "",
        "<!-- Generated by `python -m missionplan.frontends.cli.docs` from the argparse parsers; do not edit. -->",
        "",
        "Every command and option `missionplan` accepts, with its default. Altitudes are metres above home "
        "(the start's ground) unless an option says otherwise. What the options do, with examples: "
        "[planning](planning.md), [vehicles](vehicles.md), [views](views.md), [batch and study](batch.md). "
        "Exit codes: [planning.md](planning.md#exit-codes).",
        "",
    ]
    out += [f"- [`{prog}`](#{prog.replace(' ', '-')})" for prog, _ in COMMANDS]
    out.append("")
    for prog, build in COMMANDS:
        out += render_parser(prog, build())
    return "\n".join(out).rstrip("\n") + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m missionplan.frontends.cli.docs", description="Write docs/cli.md.")
    p.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, metavar="FILE")
    p.add_argument("--check", action="store_true", help="only compare; exit 1 when the file differs")
    args = p.parse_args(argv)
    text = render()
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.exists() else ""
        if current != text:
            print(f"{args.output} is out of date: run python -m missionplan.frontends.cli.docs", file=sys.stderr)
            return ExitCode.FAILURE
        return ExitCode.OK
    args.output.write_text(text, encoding="utf-8")
    print(f"wrote {args.output}", file=sys.stderr)
    return ExitCode.OK


if __name__ == "__main__":
    raise SystemExit(main())

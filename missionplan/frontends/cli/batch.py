"""``missionplan batch``: many missions over one city, on this machine or a Dask cluster.

    missionplan batch --city CITY --requests FILE.csv|.jsonl --out DIR [planning options]
                      [--engine local|dask] [--scheduler tcp://HOST:PORT] [--workers N] [--resume] [--quiet]

The planning options are the main command's own argparse actions (same names, defaults and
help), taken from ``missionplan.frontends.cli.args.plan_parser()``. Exit 0 when every request was planned
within its constraints, 4 when some were not, 2 for a bad requests file, city or option.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from missionplan.batch.engines import default_workers
from missionplan.batch.run import run_batch_files
from missionplan.errors import ExitCode, MissionPlanError
from missionplan.frontends.cli.args import PLANNER_DESTS, plan_overrides, plan_parser
from missionplan.frontends.cli.terminal import TerminalProgress
from missionplan.planning.params import GENERAL

# the main command's options that shape a plan: the plan's parameters and the planners' options, and
# --end (home or rtl plans the way back: return_home); --algo and --city as they are there
PLANNING = (*GENERAL, *PLANNER_DESTS, "city", "algo", "end", "quiet")
ENGINES = ("local", "dask")


def batch_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="missionplan batch",
        description="Plan many missions over one city; writes DIR/results.jsonl (each line the --json "
        "document plus the request's id, or its error) and DIR/summary.csv as results come in.",
    )
    _copy_planning_options(plan_parser(), p)
    p.add_argument(
        "--requests",
        required=True,
        metavar="FILE",
        help="a .csv (with a header) or .jsonl file: id, and start_lat,start_lon,start_alt,goal_lat,goal_lon,goal_alt "
        "or start,goal as 'LAT,LON,ALT'; optional algo and seed override the options for that row",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="where results.jsonl and summary.csv go")
    e = p.add_argument_group("engine")
    e.add_argument(
        "--engine",
        choices=ENGINES,
        default="local",
        help="local processes (default), or Dask distributed (pip install 'missionplan[dask]')",
    )
    e.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="--engine dask: an existing cluster's scheduler (default: a local cluster of --workers)",
    )
    e.add_argument(
        "--workers",
        type=int,
        default=default_workers(),
        metavar="N",
        help="processes for --engine local, or for the local Dask cluster (default: this machine's CPUs)",
    )
    e.add_argument(
        "--resume",
        action="store_true",
        help="keep DIR/results.jsonl and plan only the requests it lacks (without it the files start anew)",
    )
    d = p.add_argument_group("deconfliction (ASTM F3548 strategic deconfliction)")
    d.add_argument(
        "--deconflict",
        action="store_true",
        help="accept the missions in priority order (requests' priority, depart_after, depart_before columns) so "
        "that no two operational intents intersect: a later departure, another cruise level, or another way "
        "round; writes DIR/deconflict.json",
    )
    d.add_argument(
        "--intents",
        action="append",
        default=[],
        metavar="FILE",
        help="other operators' operational intents (F3548 Volume4D JSON), kept clear of; repeatable",
    )
    d.add_argument(
        "--max-delay",
        type=float,
        metavar="S",
        help="the longest departure delay offered to a request without depart_before (default 600 s)",
    )
    return p


def _copy_planning_options(source: argparse.ArgumentParser, target: argparse.ArgumentParser) -> None:
    """The source's planning actions, the same Action objects (what ``parents=`` does, for a subset:
    argparse has no public way to take only some of a parser's options). A group that is all
    planning options (RRT*, PSO) keeps its title; the others' planning options join the main list."""
    wanted = set(PLANNING)
    for group in source._action_groups:
        actions = [a for a in group._group_actions if a.dest in wanted]
        whole = actions and len(actions) == len(group._group_actions)
        into: Any = target.add_argument_group(group.title, group.description) if whole else target
        for action in actions:
            into._add_action(action)


def plan_params(args: argparse.Namespace) -> dict[str, Any]:
    """PlanParams overrides from the options, exactly as the main command's ``run_plan`` builds them."""
    params = plan_overrides(args)
    params["return_home"] = args.end in ("home", "rtl")
    return params


def run_batch(args: argparse.Namespace) -> int:
    if args.workers < 1:
        return _fail(f"--workers must be at least 1, not {args.workers}", ExitCode.BAD_INPUT)
    if args.scheduler and args.engine != "dask":
        return _fail("--scheduler is for --engine dask", ExitCode.BAD_INPUT)
    progress = TerminalProgress(sys.stderr) if not args.quiet and sys.stderr.isatty() else None
    try:
        report = run_batch_files(
            args.city,
            args.requests,
            args.out,
            algo=args.algo,
            params=plan_params(args),
            engine=args.engine,
            scheduler=args.scheduler,
            workers=args.workers,
            resume=args.resume,
            progress=progress,
            deconflict=args.deconflict,
            intents=args.intents,
            max_delay_s=args.max_delay,
        )
    except MissionPlanError as exc:
        _clear(progress)  # first, so that the message does not land on the end of the progress line
        return _fail(str(exc), exc.exit_code)
    except KeyboardInterrupt:
        _clear(progress)
        print("missionplan batch: interrupted (the results so far are in --out; --resume continues)", file=sys.stderr)
        return ExitCode.INTERRUPTED
    _clear(progress)
    if not args.quiet:
        wrote = "results.jsonl, summary.csv, intents/" + (" and deconflict.json" if args.deconflict else "")
        print(f"{report.line()}; wrote {args.out}/ {wrote}", file=sys.stderr)
    return report.exit_code


def _clear(progress: Any) -> None:
    if progress is not None:
        progress.done()


def _fail(message: str, code: int) -> int:
    print(f"missionplan batch: error: {message}", file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m missionplan.batch ARGS``, the same as ``missionplan batch ARGS``."""
    return run_batch(batch_parser().parse_args(argv))

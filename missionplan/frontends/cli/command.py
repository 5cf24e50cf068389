"""The ``missionplan`` command: it parses arguments, calls the library, and prints.

    missionplan --city city.json --algo astar [options]         plan (and upload: --upload URL)
    missionplan city|scenario|compare|batch|show ...             the other commands

The workflow itself (plan, mission, failsafe-RTL check, upload, verify) is ``missionplan.workflow.sequence``,
shared with the MAVProxy module and scripts; the arguments are in ``missionplan.frontends.cli.args``.
Errors are one line on stderr and an exit code (docs/planning.md): 2 bad input, 3 no path, 4 infeasible
mission, 5 no vehicle, 6 upload failed; never a traceback for a user's mistake.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from missionplan.document import jsonio
from missionplan.document.jsonio import dumps
from missionplan.errors import BadInput, ExitCode, MissionPlanError
from missionplan.frontends.cli.args import (
    city_parser,
    compare_parser,
    convert_parser,
    plan_overrides,
    plan_parser,
    scenario_parser,
)
from missionplan.frontends.cli.terminal import TerminalProgress
from missionplan.planners import ALGORITHMS
from missionplan.planning.airspace import load_airspace
from missionplan.planning.pipeline import PlanResult, load, plan
from missionplan.study.citygen import CitySpec, add_end_points, generate_city
from missionplan.vehicle.connection import VehicleConnection, signing_key
from missionplan.vehicle.protocol.common import TransferSettings
from missionplan.workflow.sequence import MissionOptions, run_mission, start_from_home

__all__ = ["city_parser", "compare_parser", "main", "plan_parser", "scenario_parser"]


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if args[:2] == ["city", "convert"]:
            return run_convert(convert_parser().parse_args(args[2:]))
        if args and args[0] == "city":
            return run_city(city_parser().parse_args(args[1:]))
        if args and args[0] == "scenario":
            return run_scenario(scenario_parser().parse_args(args[1:]))
        if args and args[0] == "compare":
            return run_compare(compare_parser().parse_args(args[1:]))
        if args and args[0] == "batch":
            from missionplan.frontends.cli.batch import batch_parser, run_batch

            return run_batch(batch_parser().parse_args(args[1:]))
        if args and args[0] == "fly-batch":
            from missionplan.frontends.cli.fly_batch import fly_batch_parser, run_fly_batch

            return run_fly_batch(fly_batch_parser().parse_args(args[1:]))
        if args and args[0] == "show":
            from missionplan.views import show_main

            return show_main(args[1:])
        return run_plan(plan_parser().parse_args(args))
    except KeyboardInterrupt:
        print("\nmissionplan: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED


def run_plan(args: argparse.Namespace) -> int:
    to_stdout = args.json == "-"
    quiet = args.quiet or to_stdout
    progress = TerminalProgress(sys.stderr) if not quiet and sys.stderr.isatty() else None

    def warn(message: str) -> None:
        if not quiet:
            print(f"missionplan: warning: {message}", file=sys.stderr)

    def error(message: str) -> None:
        print(f"missionplan: error: {message}", file=sys.stderr)

    params = plan_overrides(args)
    options = _mission_options(args)
    params["return_home"] = options.return_home
    if options.acceptance_radius is not None:  # no leg shorter than the radius the waypoints are flown with
        params["min_leg"] = options.acceptance_radius
    with _connection(args, warn) as vehicle:
        home = None
        try:
            # with both ends given, plan() reads only the route's region of the file; else it is read whole,
            # once, also for the emulator's home and the vehicle's start
            regional = args.start is not None and args.goal is not None
            city = None if regional else load(args.city, args.meters_per_level, args.default_height)
            vehicle.launch = _emulator_launcher(args, city)
            start = args.start
            if start is None and args.upload:
                home = vehicle.read_home(5.0)
                start = start_from_home(home, city, args.default_alt, warn)
                if params.get("home_amsl") is None:
                    params["home_amsl"] = home.alt_amsl  # the vehicle's home, for AMSL zone limits
            airspace = load_airspace(args.airspace)
            source = city if city is not None else args.city
            result = plan(source, start, args.goal, args.algo, progress=progress, airspace=airspace, **params)
        except MissionPlanError as exc:
            if progress:
                progress.done()
            _fail(exc, args.json)
            return exc.exit_code
        if progress:
            progress.done()
        outcome = run_mission(
            result,
            vehicle.session if args.upload else None,
            options,
            home=home,
            progress=_upload_progress(progress),
            say=None if quiet else print,
            warn=warn,
            error=error,
        )
        if progress:
            progress.done()
        if args.json:
            _write_text(jsonio.document_dumps(outcome.document), args.json)
        code = outcome.exit_code
        if args.map_out or args.plot_out:
            code = max(code, _views_step(args, result, outcome.document))
    return code


def _mission_options(args: argparse.Namespace) -> MissionOptions:
    names = set(MissionOptions.__dataclass_fields__)
    return MissionOptions(**{name: getattr(args, name) for name in names if hasattr(args, name)})


def _views_step(args: argparse.Namespace, result: PlanResult, doc: dict[str, Any]) -> int:
    """--map-out / --plot-out, drawn from the finished --json document."""
    from missionplan.views import ViewError, render_view

    try:
        for target in (args.map_out, args.plot_out):
            if target:
                render_view(doc, result.city, target, tiles_url=args.map_tiles)
    except ViewError as exc:
        _fail(exc, None)
        return exc.exit_code
    return ExitCode.OK


def _upload_progress(progress: TerminalProgress | None) -> Any:
    if progress is None:
        return None
    return lambda what, done, total: progress(f"{what}: {done}/{total} items")


def _connection(args: argparse.Namespace, warn: Callable[[str], None]) -> VehicleConnection:
    return VehicleConnection(
        args.upload,
        backend=args.backend,
        connect_timeout=args.connect_timeout,
        settings=TransferSettings(timeout=args.timeout, retries=args.retries),
        signing_key=signing_key(args.signing_key) if args.signing_key else None,
        warn=warn,
    )


def _emulator_launcher(args: argparse.Namespace, city: Any) -> Callable[[str], tuple[str, Callable[[], None]]]:
    """--upload sitl: the bundled emulator (sitl.gcs), at --start or the file's start point."""

    def launch(url: str) -> tuple[str, Callable[[], None]]:
        from sitl.gcs import start_emulator

        if args.start is not None:
            home = (args.start[0], args.start[1])
        elif city is not None and city.start is not None:
            home = (city.start.lat, city.start.lon)
        else:
            raise BadInput("--upload sitl needs a home: give --start or a start Point in the city file")
        try:
            return start_emulator(url, home)
        except ValueError as exc:
            raise BadInput(str(exc)) from None

    return launch


def run_convert(args: argparse.Namespace) -> int:
    """``missionplan city convert IN OUT.parquet``."""
    from geo.city import GeoJSONError, convert_city  # GeoJSONError: the base of every city file's error

    def say(text: str) -> None:
        if not args.quiet:
            print(text, file=sys.stderr)

    if Path(args.output).suffix.lower() not in (".parquet", ".geoparquet"):
        _fail(BadInput(f"{args.output}: the output is GeoParquet; name it .parquet"), None)
        return BadInput.exit_code
    if args.rows_per_group is not None and args.rows_per_group < 1:
        _fail(BadInput(f"--rows-per-group {args.rows_per_group}: must be at least 1"), None)
        return BadInput.exit_code
    say(f"reading {', '.join(args.source)} ...")
    try:
        done = convert_city(args.source, args.output, args.rows_per_group)
    except GeoJSONError as exc:
        _fail(BadInput(str(exc)), None)
        return BadInput.exit_code
    except OSError as exc:
        _fail(BadInput(f"cannot write {args.output}: {exc.strerror or exc}"), None)
        return BadInput.exit_code
    say(done.summary())
    return ExitCode.OK


def run_scenario(args: argparse.Namespace) -> int:
    from missionplan.study.scenarios import SCENARIOS, scenario_city

    city = scenario_city(args.key, args.seed)
    _write_json(city, args.output, indent=None)
    sc = SCENARIOS[args.key]
    print(
        f"wrote {args.output}: scenario {args.key} ({sc.title}), seed {args.seed}; plan it with "
        f"missionplan --city {args.output} --max-range {sc.max_range:g}",
        file=sys.stderr,
    )
    return ExitCode.OK


def run_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from missionplan.study.compare import format_table, format_verdicts, run_study
    from missionplan.study.scenarios import SCENARIOS

    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    unknown = [s for s in scenarios if s not in SCENARIOS] + [a for a in algos if a not in ALGORITHMS]
    if unknown or not scenarios or not algos or args.seeds < 1:
        _fail(BadInput(f"unknown or empty scenarios/algorithms: {', '.join(unknown) or 'none given'}"), None)
        return BadInput.exit_code
    overrides = {
        k: v
        for k, v in (("time_budget", args.time_budget), ("iterations", args.iterations), ("particles", args.particles))
        if v is not None
    }
    if args.scheduler and args.engine != "dask":
        _fail(BadInput("--scheduler is for --engine dask"), None)
        return BadInput.exit_code
    progress = TerminalProgress(sys.stderr) if not args.quiet and sys.stderr.isatty() else None
    try:
        result = run_study(
            scenarios,
            algos,
            args.seeds,
            Path(args.out),
            workers=args.workers,
            overrides=overrides,
            progress=progress,
            engine=args.engine,
            scheduler=args.scheduler,
        )
    except MissionPlanError as exc:  # no Dask installed, a scheduler out of reach, a cluster lost
        if progress:
            progress.done()
        _fail(exc, None)
        return exc.exit_code
    if progress:
        progress.done()
    if not args.quiet:
        print(format_table(result["summary"]))
        print("\nthe paper's claims:")
        print(format_verdicts(result["verdicts"]).replace("**", ""))
        print(f"\nwrote {args.out}/: runs.csv, summary.csv, results.json, comparison.md, metrics.png, paths_*.png")
    return ExitCode.OK


def run_city(args: argparse.Namespace) -> int:
    try:
        spec = CitySpec(
            width_m=args.size[0],
            height_m=args.size[1],
            coverage=args.coverage,
            min_height_m=args.heights[0],
            max_height_m=args.heights[1],
            tower_fraction=args.towers,
            origin=(args.origin[0], args.origin[1]),
            seed=args.seed,
            mixed_tags=not args.numeric_heights,
        )
        city = generate_city(spec)
    except ValueError as exc:
        _fail(BadInput(str(exc)), None)
        return BadInput.exit_code
    if args.start and args.goal:
        add_end_points(city, spec, tuple(args.start), tuple(args.goal), alt=args.alt)
    _write_json(city, args.output, indent=None)
    print(f"wrote {args.output}: {len(city['features'])} features", file=sys.stderr)
    if args.relief is not None:
        from missionplan.study.citygen import write_relief_tif

        tif = Path(args.output).with_suffix(".tif")
        write_relief_tif(tif, spec, args.relief)
        print(f"wrote {tif}: {args.relief:g} m of relief under the city (use --dem {tif})", file=sys.stderr)
    return ExitCode.OK


def _fail(exc: MissionPlanError, json_target: str | None) -> None:
    print(f"missionplan: error: {exc}", file=sys.stderr)
    if json_target:
        error = {"error": str(exc), "exit_code": exc.exit_code, "kind": type(exc).__name__}
        _write_text(jsonio.document_dumps(error), json_target)


def _write_json(doc: dict[str, Any], target: str, indent: int | None = 2) -> None:
    _write_text(dumps(doc, indent), target)


def _write_text(text: str, target: str) -> None:
    if target == "-":
        sys.stdout.write(text + "\n")
        return
    try:
        with open(target, "w", encoding="utf-8") as out:
            out.write(text + "\n")
    except OSError as exc:
        print(f"missionplan: error: cannot write {target}: {exc.strerror or exc}", file=sys.stderr)
        raise SystemExit(BadInput.exit_code) from None


if __name__ == "__main__":
    raise SystemExit(main())

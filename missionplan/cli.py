"""The ``missionplan`` command: plan over a GeoJSON city, or write a synthetic city.

    missionplan --geojson city.json --algo astar [options]
    missionplan city -o city.geojson [options]

Errors are one line on stderr and an exit code (README): 2 bad input, 3 no path,
4 infeasible mission; never a traceback for a user's mistake.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any, TextIO

from missionplan import __version__
from missionplan.citygen import DEFAULT_ORIGIN, CitySpec, add_end_points, generate_city
from missionplan.errors import EXIT_INFEASIBLE, EXIT_OK, BadInput, Infeasible, MissionPlanError
from missionplan.jsonio import dumps
from missionplan.mission import END_ACTIONS, Autopilot, MissionError, build_mission
from missionplan.missionfiles import write_plan, write_waypoints
from missionplan.pipeline import PlanParams, PlanResult, plan
from missionplan.planners import ALGORITHMS
from missionplan.report import format_report, format_upload
from missionplan.vehicle.connection import VehicleConnection, signing_key
from missionplan.vehicle.transfer import TransferSettings
from missionplan.vehicle.upload import AUTOPILOTS, BACKENDS, UploadFailed, UploadReport, upload_mission


class TerminalProgress:
    """One status line on stderr, rewritten in place, at most ten times a second."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.last = 0.0
        self.shown = False

    def __call__(self, message: str) -> None:
        now = time.monotonic()
        if now - self.last >= 0.1:
            self.stream.write(f"\r\033[K{message}")
            self.stream.flush()
            self.last, self.shown = now, True

    def done(self) -> None:
        if self.shown:
            self.stream.write("\r\033[K")
            self.stream.flush()


def _point(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not LAT,LON or LAT,LON,ALT") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} is not LAT,LON or LAT,LON,ALT")
    return values


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not two numbers A,B") from None
    return a, b


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a non-negative number")
    return value


def plan_parser() -> argparse.ArgumentParser:
    d = PlanParams()
    p = argparse.ArgumentParser(
        prog="missionplan",
        description="Plan a verified, constraint-checked 3D path over a GeoJSON city. "
        "Other commands: 'missionplan city|scenario|compare --help'.",
    )
    p.add_argument("--version", action="version", version=f"missionplan {__version__}")
    p.add_argument("--geojson", required=True, metavar="FILE", help="building footprints with heights (lon/lat)")
    p.add_argument("--algo", choices=ALGORITHMS, default="astar", help="planner (default astar)")
    p.add_argument("--start", type=_point, metavar="LAT,LON[,ALT]", help="home; ALT in metres above home")
    p.add_argument("--goal", type=_point, metavar="LAT,LON[,ALT]", help="goal; ALT in metres above home")
    p.add_argument("--resolution", type=_positive, metavar="M", help="voxel size (default: 1 m, coarser for big maps)")
    p.add_argument("--safety-distance", type=_positive, default=d.safety_distance, metavar="M")
    p.add_argument(
        "--tracking-margin",
        type=_positive,
        default=d.tracking_margin,
        metavar="M",
        help="added to the safety distance: how far vehicles stray from the planned legs (default 1.5)",
    )
    p.add_argument("--min-turn-angle", type=_positive, default=d.min_turn_angle, metavar="DEG")
    p.add_argument("--max-range", type=_positive, default=d.max_range, metavar="M")
    p.add_argument("--min-alt", type=_positive, default=d.min_alt, metavar="M")
    p.add_argument("--max-alt", type=_positive, default=d.max_alt, metavar="M")
    p.add_argument("--default-height", type=_positive, default=d.default_height, metavar="M")
    p.add_argument("--meters-per-level", type=_positive, default=d.meters_per_level, metavar="M")
    p.add_argument(
        "--default-alt",
        type=_positive,
        default=d.default_alt,
        metavar="M",
        help="altitude of a start or goal given without one (default 10)",
    )
    p.add_argument(
        "--margin",
        type=_positive,
        default=d.margin,
        metavar="M",
        help="how far the map reaches around start and goal (default 60)",
    )
    p.add_argument(
        "--heuristic",
        choices=("octile", "euclidean"),
        default=d.heuristic,
        help="A* heuristic: octile (default, fewer expansions) or euclidean (the paper's); both optimal",
    )
    p.add_argument("--seed", type=int, help="random seed for RRT* and PSO (runs with a seed repeat exactly)")
    r = p.add_argument_group("RRT* (--algo rrtstar)")
    r.add_argument("--goal-bias", type=_positive, default=d.goal_bias, help="the paper's random choosing rate (0.5)")
    r.add_argument(
        "--step",
        type=_positive,
        metavar="M",
        help="steering step (default: a tenth of the map diagonal, at least 8 voxels and 8 m)",
    )
    r.add_argument("--max-iter", type=int, default=d.max_iter, metavar="N")
    r.add_argument("--time-budget", type=_positive, default=d.time_budget, metavar="S", help="default 1 s")
    r.add_argument(
        "--no-informed",
        dest="informed",
        action="store_false",
        help="keep sampling the whole map after the first solution (plain RRT*)",
    )
    o = p.add_argument_group("PSO (--algo pso)")
    o.add_argument("--particles", type=int, default=d.particles)
    o.add_argument("--iterations", type=int, default=d.iterations)
    o.add_argument("--c1", type=_positive, default=d.c1)
    o.add_argument("--c2", type=_positive, default=d.c2)
    o.add_argument(
        "--inertia",
        type=_pair,
        default=(d.w_start, d.w_end),
        metavar="W0,W1",
        help="inertia weight, falling linearly from W0 to W1 (default 0.9,0.4)",
    )
    o.add_argument("--v-max", type=_positive, default=d.v_max, help="velocity limit, fraction of the map span")
    o.add_argument("--waypoints", type=int, default=d.waypoints, help="intermediate waypoints per particle")
    p.add_argument("--json", metavar="PATH|-", help="write the result as JSON ('-' for stdout, report suppressed)")
    p.add_argument("--quiet", action="store_true", help="no report or progress, only errors")
    m = p.add_argument_group("mission and upload")
    m.add_argument(
        "--upload",
        metavar="URL",
        help="vehicle link (pymavlink syntax: udp:HOST:PORT, udpout:, tcp:, "
        "/dev/ttyUSB0,57600), or sitl / sitl:px4 / sitl:ardupilot for the bundled emulator",
    )
    m.add_argument("--backend", choices=BACKENDS, default="pymavlink", help="MAVLink library (default pymavlink)")
    m.add_argument(
        "--autopilot",
        choices=tuple(AUTOPILOTS),
        default="auto",
        help="mission layout; auto: from the vehicle's HEARTBEAT",
    )
    m.add_argument(
        "--end",
        choices=END_ACTIONS,
        default="land",
        help="land at the goal (default); home or rtl: plan the way back and land at home; "
        "rtl-direct: the autopilot's own blind RTL (warned about); none",
    )
    m.add_argument(
        "--rtl-alt",
        type=_positive,
        metavar="M",
        help="return altitude to check a failsafe RTL against (default: the vehicle's parameter, "
        "else the autopilot's default: ArduPilot 15 m, PX4 30 m)",
    )
    m.add_argument(
        "--set-rtl-alt",
        action="store_true",
        help="raise the vehicle's return altitude above the obstacles on the way home (PARAM_SET, read back)",
    )
    m.add_argument("--acceptance-radius", type=_positive, metavar="M", help="waypoint acceptance radius")
    m.add_argument("--speed", type=_positive, metavar="M/S", help="cruise speed (DO_CHANGE_SPEED)")
    m.add_argument(
        "--timeout",
        type=_positive,
        default=TransferSettings().timeout,
        metavar="S",
        help="seconds of vehicle silence before resending (default 1.5; raise it for slow radios)",
    )
    m.add_argument("--retries", type=int, default=TransferSettings().retries, metavar="N")
    m.add_argument("--connect-timeout", type=_positive, default=10.0, metavar="S")
    m.add_argument("--force", action="store_true", help="upload even if the mission violates a constraint")
    m.add_argument("--signing-key", metavar="KEY", help="MAVLink 2 signing: 64 hex digits, or a passphrase (SHA-256)")
    m.add_argument("--plan-out", metavar="FILE", help="write a QGroundControl .plan")
    m.add_argument("--waypoints-out", metavar="FILE", help="write a QGC WPL 110 .waypoints file")
    return p


def city_parser() -> argparse.ArgumentParser:
    d = CitySpec()
    p = argparse.ArgumentParser(prog="missionplan city", description="Write a synthetic city as GeoJSON.")
    p.add_argument("-o", "--output", required=True, metavar="FILE")
    p.add_argument("--size", type=float, nargs=2, default=(d.width_m, d.height_m), metavar=("W", "H"))
    p.add_argument("--coverage", type=float, default=d.coverage, help="fraction of ground built over")
    p.add_argument("--heights", type=float, nargs=2, default=(d.min_height_m, d.max_height_m), metavar=("MIN", "MAX"))
    p.add_argument("--towers", type=float, default=d.tower_fraction, help="fraction of tall buildings")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--origin", type=_point, default=list(DEFAULT_ORIGIN), metavar="LAT,LON")
    p.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), help="start near these city metres")
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="goal near these city metres")
    p.add_argument("--alt", type=float, default=10.0, help="start and goal altitude above home")
    p.add_argument("--numeric-heights", action="store_true", help="only numeric 'height' tags")
    return p


def scenario_parser() -> argparse.ArgumentParser:
    from missionplan.scenarios import SCENARIOS

    p = argparse.ArgumentParser(prog="missionplan scenario", description="Write one of the paper's six scenarios.")
    p.add_argument(
        "key", choices=tuple(SCENARIOS), help="a-f: " + "; ".join(f"{k} {v.title}" for k, v in SCENARIOS.items())
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True, metavar="FILE")
    return p


def compare_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="missionplan compare", description="Reproduce the paper's comparative study.")
    p.add_argument("--scenarios", default="a,b,c,d,e,f", help="comma-separated scenario keys (default all six)")
    p.add_argument("--algos", default=",".join(ALGORITHMS), help="comma-separated algorithms")
    p.add_argument("--seeds", type=int, default=10, help="seeds per scenario (0..N-1)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    p.add_argument("--time-budget", type=_positive, help="RRT* time budget per run (default 1 s)")
    p.add_argument("--iterations", type=int, help="PSO iterations (default 200)")
    p.add_argument("--particles", type=int, help="PSO particles (default 150)")
    p.add_argument("--quiet", action="store_true")
    return p


def run_scenario(args: argparse.Namespace) -> int:
    from missionplan.scenarios import SCENARIOS, scenario_city

    city = scenario_city(args.key, args.seed)
    _write_json(city, args.output, indent=None)
    sc = SCENARIOS[args.key]
    print(f"wrote {args.output}: scenario {args.key} ({sc.title}), seed {args.seed}; plan it with "
          f"missionplan --geojson {args.output} --max-range {sc.max_range:g}", file=sys.stderr)  # fmt: skip
    return EXIT_OK


def run_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from missionplan.scenarios import SCENARIOS
    from missionplan.study import format_table, format_verdicts, run_study

    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    unknown = [s for s in scenarios if s not in SCENARIOS] + [a for a in algos if a not in ALGORITHMS]
    if unknown or not scenarios or not algos or args.seeds < 1:
        _fail(BadInput(f"unknown or empty scenarios/algorithms: {', '.join(unknown) or 'none given'}"), None)
        return BadInput.exit_code
    overrides = {k: v for k, v in (("time_budget", args.time_budget), ("iterations", args.iterations),
                                   ("particles", args.particles)) if v is not None}  # fmt: skip
    progress = TerminalProgress(sys.stderr) if not args.quiet and sys.stderr.isatty() else None
    result = run_study(scenarios, algos, args.seeds, Path(args.out), workers=args.workers, overrides=overrides,
                       progress=progress)  # fmt: skip
    if progress:
        progress.done()
    if not args.quiet:
        print(format_table(result["summary"]))
        print("\nthe paper's claims:")
        print(format_verdicts(result["verdicts"]).replace("**", ""))
        print(f"\nwrote {args.out}/: runs.csv, summary.csv, results.json, comparison.md, metrics.png, paths_*.png")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if args and args[0] == "city":
            return run_city(city_parser().parse_args(args[1:]))
        if args and args[0] == "scenario":
            return run_scenario(scenario_parser().parse_args(args[1:]))
        if args and args[0] == "compare":
            return run_compare(compare_parser().parse_args(args[1:]))
        return run_plan(plan_parser().parse_args(args))
    except KeyboardInterrupt:
        print("\nmissionplan: interrupted", file=sys.stderr)
        return 130


def run_plan(args: argparse.Namespace) -> int:
    to_stdout = args.json == "-"
    quiet = args.quiet or to_stdout
    progress = TerminalProgress(sys.stderr) if not quiet and sys.stderr.isatty() else None

    def warn(message: str) -> None:
        if not quiet:
            print(f"missionplan: warning: {message}", file=sys.stderr)

    params = {name: getattr(args, name) for name in PlanParams.__dataclass_fields__ if hasattr(args, name)}
    params["w_start"], params["w_end"] = args.inertia
    params["return_home"] = args.end in ("home", "rtl")
    doc: dict[str, Any] = {}
    with _connection(args, warn) as vehicle:
        try:
            start = args.start if args.start is not None or not args.upload else _home_start(args, vehicle, warn)
            result = plan(args.geojson, start, args.goal, args.algo, progress=progress, **params)
        except MissionPlanError as exc:
            if progress:
                progress.done()
            _fail(exc, args.json)
            return exc.exit_code
        if progress:
            progress.done()
        if not quiet:
            print(format_report(result))
        doc = result.to_dict()
        code = EXIT_OK if result.ok else EXIT_INFEASIBLE
        try:
            code = max(code, _failsafe_rtl_step(args, result, vehicle, doc, quiet, warn))
            if args.upload or args.plan_out or args.waypoints_out:
                code = max(code, _mission_step(args, result, vehicle, doc, quiet, progress, warn))
        except MissionPlanError as exc:  # the vehicle link (opened on first use) may fail here
            _fail(exc, None)
            code = max(code, exc.exit_code)
        finally:
            if progress:
                progress.done()
            if args.json:
                _write_json(doc, args.json)
    return code


def _mission_step(
    args: argparse.Namespace,
    result: PlanResult,
    vehicle: VehicleConnection,
    doc: dict[str, Any],
    quiet: bool,
    progress: TerminalProgress | None,
    warn: Any,
) -> int:
    """Build the mission, write its files, and upload it if asked; returns the exit code."""
    holds = {i: GOAL_HOLD_S for i in result.stops}
    end = "land" if args.end in ("home", "rtl") else args.end
    try:
        mission = build_mission(result.waypoints_lla, end=end, acceptance_radius=args.acceptance_radius,
                                speed=args.speed, holds=holds)  # fmt: skip
    except MissionError as exc:
        _fail(BadInput(f"mission: {exc}"), None)
        return BadInput.exit_code
    doc["mission"] = {"end": args.end, "items": [asdict(it) for it in mission.items]}
    autopilot = AUTOPILOTS[args.autopilot]
    layout = autopilot if autopilot is not None else Autopilot.PX4
    if args.plan_out:
        write_plan(args.plan_out, mission, layout, vehicle.home_alt)
    if args.waypoints_out:
        write_waypoints(args.waypoints_out, mission, vehicle.home_alt)
    if not args.upload:
        return EXIT_OK
    if not result.ok and not args.force:
        refusal = Infeasible("not uploaded: the mission violates its constraints (above); --force uploads it anyway")
        _fail(refusal, None)
        return refusal.exit_code
    if not result.ok:
        warn("uploading a mission that violates its constraints (--force)")
    settings = TransferSettings(timeout=args.timeout, retries=args.retries)
    report: UploadReport | None = None
    try:
        session = vehicle.session()
        if args.start is not None:
            vehicle.learn_home_alt()
        report = upload_mission(session, mission, autopilot=autopilot, home_alt_amsl=vehicle.home_alt,
                                settings=settings, progress=_upload_progress(progress))  # fmt: skip
    except UploadFailed as exc:
        report = exc.report
        _fail(exc, None)
        return exc.exit_code
    except MissionPlanError as exc:
        _fail(exc, None)
        return exc.exit_code
    finally:
        if progress:
            progress.done()
        if report is not None:
            doc["upload"] = report.to_dict()
    if not quiet:
        print(format_upload(report))
    return EXIT_OK


GOAL_HOLD_S = 2.0  # a round trip hovers this long at the goal before it turns back


def _failsafe_rtl_step(
    args: argparse.Namespace,
    result: PlanResult,
    vehicle: VehicleConnection,
    doc: dict[str, Any],
    quiet: bool,
    warn: Any,
) -> int:
    """Would the autopilot's own RTL, started anywhere on the route, hit a building? Say so; fix it if asked."""
    from missionplan.rtl import (
        DEFAULT_RETURN_ALT_M,
        RETURN_ALT_PARAM,
        buildings_in_the_way,
        check_failsafe_rtl,
        rtl_path,
    )

    buildings = result.buildings
    safety = result.params.safety_distance
    dialect = vehicle.dialect()
    param: tuple[str, float] | None = RETURN_ALT_PARAM.get(dialect) if dialect else None
    if args.rtl_alt is not None:
        return_alt, source = float(args.rtl_alt), "--rtl-alt"
    elif dialect is not None and param is not None and vehicle.has_vehicle:
        value = vehicle.read_param(param[0])
        if value is None:
            return_alt, source = (
                DEFAULT_RETURN_ALT_M[dialect],
                f"{dialect} default (the vehicle did not say {param[0]})",
            )
        else:
            return_alt, source = value / param[1], f"vehicle parameter {param[0]}"
    else:
        key = dialect or "ardupilot"
        return_alt, source = DEFAULT_RETURN_ALT_M[key], f"{key} default {param[0] if param else 'RTL_ALT'}"
    check = check_failsafe_rtl(result.waypoints, buildings, return_alt, safety, source)
    doc["failsafe_rtl"] = check.to_dict()
    if not quiet:
        verdict = (
            "clears every building"
            if check.safe
            else (
                f"would pass {check.worst_clearance_m:.1f} m from {check.building} (from the route point at "
                f"{check.worst_point[0]:.0f} m E, {check.worst_point[1]:.0f} m N, {check.worst_point[2]:.0f} m up)"
            )
        )
        print(f"\nfailsafe RTL at {return_alt:g} m ({source}): {verdict}; a safe return altitude is "
              f"{check.needed_alt_m:.0f} m")  # fmt: skip
    if args.end == "rtl-direct":
        crossed = buildings_in_the_way(rtl_path(result.goal, return_alt), buildings, safety)
        warn("--end rtl-direct sends the autopilot's blind RTL: from the goal it climbs to "
             f"{return_alt:g} m and flies straight home" + (f", through {'; '.join(crossed)}" if crossed else
             ", which clears the buildings today"))  # fmt: skip
    if args.set_rtl_alt and not check.safe:
        return _raise_rtl_alt(args, vehicle, check.needed_alt_m, result.params.max_alt, param, doc, quiet)
    return EXIT_OK


def _raise_rtl_alt(
    args: argparse.Namespace,
    vehicle: VehicleConnection,
    needed: float,
    ceiling: float,
    param: tuple[str, float] | None,
    doc: dict[str, Any],
    quiet: bool,
) -> int:
    if param is None or not vehicle.has_vehicle:
        _fail(BadInput("--set-rtl-alt needs --upload to an ArduPilot or PX4 vehicle"), None)
        return BadInput.exit_code
    target = math.ceil(needed)
    if target > ceiling:
        _fail(Infeasible(f"--set-rtl-alt: a safe return needs {target} m, above the {ceiling:g} m ceiling; "
                         "plan the way home instead (--end home)"), None)  # fmt: skip
        return Infeasible.exit_code
    name, scale = param
    held = vehicle.set_param(name, target * scale)
    doc["failsafe_rtl"]["set_to_m"] = held / scale
    if abs(held / scale - target) > 0.01:
        _fail(MissionPlanError(f"{name} reads back {held:g}, not {target * scale:g}"), None)
        return 6
    if not quiet:
        print(f"set {name} to {held:g} (read back): a failsafe RTL now returns at {target} m")
    return EXIT_OK


def _upload_progress(progress: TerminalProgress | None) -> Any:
    if progress is None:
        return None
    return lambda what, done, total: progress(f"{what}: {done}/{total} items")


def _connection(args: argparse.Namespace, warn: Any) -> VehicleConnection:
    def emulator_home() -> tuple[float, float]:
        if args.start is not None:
            return args.start[0], args.start[1]
        start = _load_city(args).start
        if start is None:
            raise BadInput("--upload sitl needs a home: give --start or a start Point in the GeoJSON")
        return start.lat, start.lon

    return VehicleConnection(
        args.upload, backend=args.backend, autopilot=args.autopilot, connect_timeout=args.connect_timeout,
        settings=TransferSettings(timeout=args.timeout, retries=args.retries),
        signing_key=signing_key(args.signing_key) if args.signing_key else None, warn=warn,
        emulator_home=emulator_home,
    )  # fmt: skip


def _load_city(args: argparse.Namespace) -> Any:
    from geo import GeoJSONError, HeightRules, load_city

    try:
        return load_city(args.geojson, HeightRules(args.meters_per_level, args.default_height))
    except GeoJSONError as exc:
        raise BadInput(str(exc)) from None


def _home_start(args: argparse.Namespace, vehicle: VehicleConnection, warn: Any) -> list[float]:
    """Plan from the vehicle's home; the start altitude from the file's start point, else the default."""
    from geo import LocalFrame

    city = _load_city(args)
    home = vehicle.read_home(5.0)
    alt = city.start.alt if city.start is not None and city.start.alt is not None else args.default_alt
    if city.start is not None:
        e, n, _ = LocalFrame(home.lat, home.lon).to_enu([[city.start.lat, city.start.lon, 0.0]])[0]
        if math.hypot(e, n) > 5.0:
            warn(f"the file's start point is {math.hypot(e, n):.0f} m from the vehicle's home; planning from home")
    return [home.lat, home.lon, alt]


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
    return EXIT_OK


def _fail(exc: MissionPlanError, json_target: str | None) -> None:
    print(f"missionplan: error: {exc}", file=sys.stderr)
    if json_target:
        _write_json({"error": str(exc), "exit_code": exc.exit_code, "kind": type(exc).__name__}, json_target)


def _write_json(doc: dict[str, Any], target: str, indent: int | None = 2) -> None:
    text = dumps(doc, indent)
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

"""The ``missionplan`` command: plan over a GeoJSON city, or write a synthetic city.

    missionplan --geojson city.json --algo astar [options]
    missionplan city -o city.geojson [options]

Errors are one line on stderr and an exit code (README): 2 bad input, 3 no path,
4 infeasible mission; never a traceback for a user's mistake.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any, TextIO

from missionplan import __version__
from missionplan.citygen import DEFAULT_ORIGIN, CitySpec, add_end_points, generate_city
from missionplan.errors import EXIT_INFEASIBLE, EXIT_OK, BadInput, MissionPlanError
from missionplan.pipeline import PlanParams, plan
from missionplan.planners import ALGORITHMS
from missionplan.report import format_report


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
        "Other commands: 'missionplan city --help' writes a synthetic city.",
    )
    p.add_argument("--version", action="version", version=f"missionplan {__version__}")
    p.add_argument("--geojson", required=True, metavar="FILE", help="building footprints with heights (lon/lat)")
    p.add_argument("--algo", choices=ALGORITHMS, default="astar", help="planner (default astar)")
    p.add_argument("--start", type=_point, metavar="LAT,LON[,ALT]", help="home; ALT in metres above home")
    p.add_argument("--goal", type=_point, metavar="LAT,LON[,ALT]", help="goal; ALT in metres above home")
    p.add_argument("--resolution", type=_positive, metavar="M", help="voxel size (default: 1 m, coarser for big maps)")
    p.add_argument("--safety-distance", type=_positive, default=d.safety_distance, metavar="M")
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
    p.add_argument("--seed", type=int, help="random seed for the sampling planners")
    p.add_argument("--json", metavar="PATH|-", help="write the result as JSON ('-' for stdout, report suppressed)")
    p.add_argument("--quiet", action="store_true", help="no report or progress, only errors")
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


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if args and args[0] == "city":
            return run_city(city_parser().parse_args(args[1:]))
        return run_plan(plan_parser().parse_args(args))
    except KeyboardInterrupt:
        print("\nmissionplan: interrupted", file=sys.stderr)
        return 130


def run_plan(args: argparse.Namespace) -> int:
    to_stdout = args.json == "-"
    quiet = args.quiet or to_stdout
    progress = TerminalProgress(sys.stderr) if not quiet and sys.stderr.isatty() else None
    params = {name: getattr(args, name) for name in PlanParams.__dataclass_fields__ if hasattr(args, name)}
    try:
        result = plan(args.geojson, args.start, args.goal, args.algo, progress=progress, **params)
    except MissionPlanError as exc:
        if progress:
            progress.done()
        _fail(exc, args.json)
        return exc.exit_code
    if progress:
        progress.done()
    if not quiet:
        print(format_report(result))
    if args.json:
        _write_json(result.to_dict(), args.json)
    return EXIT_OK if result.ok else EXIT_INFEASIBLE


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
    text = json.dumps(_finite(doc), indent=indent, allow_nan=False, default=_jsonable)
    if target == "-":
        sys.stdout.write(text + "\n")
        return
    try:
        with open(target, "w", encoding="utf-8") as out:
            out.write(text + "\n")
    except OSError as exc:
        print(f"missionplan: error: cannot write {target}: {exc.strerror or exc}", file=sys.stderr)
        raise SystemExit(BadInput.exit_code) from None


def _finite(value: Any) -> Any:
    """JSON has no infinity or NaN: write them as null."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


if __name__ == "__main__":
    raise SystemExit(main())

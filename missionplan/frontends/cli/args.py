"""The command line's arguments: the main command's planning and mission options, and the subcommands'.

The names and defaults come from ``PlanParams`` and the planners, so the CLI, ``missionplan batch``
and the MAVProxy module's ``set`` agree.
"""

from __future__ import annotations

import argparse
import functools
import math
from collections.abc import Callable
from typing import Any

from missionplan import __version__
from missionplan.mission.autopilots import OPTIONS as AUTOPILOT_OPTIONS
from missionplan.mission.items import ALT_FRAMES, END_ACTIONS
from missionplan.planners import ALGORITHMS, OPTIONS, PlannerOption, title_of
from missionplan.planning.params import GENERAL, PlanParams
from missionplan.study.citygen import DEFAULT_ORIGIN, CitySpec
from missionplan.vehicle.protocol.common import TransferSettings
from missionplan.vehicle.session import BACKENDS
from missionplan.workflow.options import FENCES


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


_TYPES: dict[str, Callable[[str], Any]] = {"int": int, "float": _positive, "str": str}


@functools.cache  # one parser a count, so that every parser's --inertia has the same type
def _numbers(count: int) -> Callable[[str], tuple[float, ...]]:
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if len(values) != count:
            raise argparse.ArgumentTypeError(f"{text!r} is not {count} numbers separated by commas")
        return values

    return parse


def _by_flag(algo: str) -> dict[str, list[PlannerOption]]:
    """A planner's options by CLI flag: options that share a flag are given together."""
    found: dict[str, list[PlannerOption]] = {}
    for o in OPTIONS.values():
        if o.planner == algo:
            found.setdefault(o.flag, []).append(o)
    return found


# each planner's options by CLI flag, worked out once
PLANNER_FLAGS = {algo: _by_flag(algo) for algo in ALGORITHMS}


def _dest(flag: str, options: list[PlannerOption]) -> str:
    return options[0].name if len(options) == 1 else flag.replace("-", "_")


def add_planner_options(p: argparse.ArgumentParser) -> None:
    """Every planner's options, a group a planner, as the planners declare them (planners.OPTIONS)."""
    for algo in ALGORITHMS:
        group = p.add_argument_group(f"{title_of(algo)} (--algo {algo})")
        for flag, options in PLANNER_FLAGS[algo].items():
            o = options[0]
            if len(options) > 1:
                defaults = tuple(x.default for x in options)
                group.add_argument(
                    f"--{flag}",
                    dest=_dest(flag, options),
                    type=_numbers(len(options)),
                    default=defaults,
                    metavar=o.spec.metavar,
                    help=o.spec.help,
                )
            elif o.kind == "bool":
                action = "store_false" if o.default else "store_true"
                group.add_argument(f"--{flag}", dest=o.name, action=action, help=o.spec.help)
            else:
                group.add_argument(
                    f"--{flag}",
                    dest=o.name,
                    type=_TYPES[o.kind],
                    default=o.default,
                    choices=o.spec.choices,
                    metavar=o.spec.metavar,
                    help=o.spec.help,
                )


# the parsed options' names that carry planner options (a shared flag's, for its options together)
PLANNER_DESTS = tuple(_dest(flag, opts) for flags in PLANNER_FLAGS.values() for flag, opts in flags.items())


def plan_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """``plan()`` keywords from parsed options: the plan's own parameters and every planner's options."""
    params = {name: getattr(args, name) for name in GENERAL if hasattr(args, name)}
    for flags in PLANNER_FLAGS.values():
        for flag, options in flags.items():
            value = getattr(args, _dest(flag, options))
            if len(options) == 1:
                params[options[0].name] = value
            else:
                params.update(zip((o.name for o in options), value, strict=True))
    return params


def plan_parser() -> argparse.ArgumentParser:
    d = PlanParams()
    p = argparse.ArgumentParser(
        prog="missionplan",
        description="Plan a verified, constraint-checked 3D path over a city's buildings. "
        "Other commands: 'missionplan city|city convert|scenario|compare|batch|fly-batch|show --help'.",
    )
    p.add_argument("--version", action="version", version=f"missionplan {__version__}")
    p.add_argument(
        "--city",
        "--geojson",
        dest="city",
        required=True,
        metavar="FILE",
        help="building footprints with heights: GeoJSON, GeoParquet, GeoPackage, FlatGeobuf, Shapefile, GeoJSON "
        "sequence or OSM PBF (with --start and --goal, only the route's region is read)",
    )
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
        "--dem",
        metavar="FILE",
        help="ground elevation raster (GeoTIFF, VRT...; any CRS, heights in metres above mean sea level): "
        "buildings stand on it, altitude limits and start/goal altitudes are above it (default: flat ground)",
    )
    p.add_argument(
        "--geoid-offset",
        type=float,
        default=d.geoid_offset,
        metavar="M",
        help="added to the DEM's heights: for an ellipsoidal DEM, minus the geoid height at home (default 0)",
    )
    p.add_argument("--seed", type=int, help="random seed for RRT* and PSO (runs with a seed repeat exactly)")
    a = p.add_argument_group("airspace (UAS zones, ED-269)")
    a.add_argument(
        "--airspace",
        action="append",
        metavar="FILE",
        help="UAS zones to respect (ED-269 JSON, or GeoJSON with lower_m/upper_m/reference); repeatable",
    )
    a.add_argument(
        "--authorised",
        action="append",
        default=[],
        metavar="ZONE_ID",
        help="a REQ_AUTHORISATION zone the flight may enter; repeatable",
    )
    a.add_argument(
        "--depart",
        metavar="ISO8601",
        help="departure time, for the zones' schedules (default: now; without an offset: UTC)",
    )
    a.add_argument(
        "--home-amsl",
        type=float,
        metavar="M",
        help="home's ground above mean sea level, for AMSL zone limits (--dem gives it)",
    )
    a.add_argument(
        "--geoid-height",
        type=float,
        metavar="M",
        help="the geoid's height above the WGS 84 ellipsoid at home, for WGS84 zone limits",
    )
    add_planner_options(p)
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
        choices=tuple(AUTOPILOT_OPTIONS),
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
    m.add_argument(
        "--acceptance-radius",
        type=_positive,
        metavar="M",
        help="waypoint acceptance radius (ArduCopter ignores it in the items: see --set-wp-radius); also the "
        f"shortest leg the plan keeps unless it needs a shorter one (default {d.min_leg:g} m, both autopilots' "
        "default)",
    )
    m.add_argument(
        "--set-wp-radius",
        action="store_true",
        help="also set the vehicle's waypoint radius parameter to --acceptance-radius "
        "(WPNAV_RADIUS on ArduCopter, NAV_ACC_RAD on PX4; PARAM_SET, read back)",
    )
    m.add_argument("--speed", type=_positive, metavar="M/S", help="cruise speed (DO_CHANGE_SPEED)")
    m.add_argument(
        "--alt-frame",
        choices=ALT_FRAMES,
        default="relative",
        help="waypoint altitudes: relative to home (default, GLOBAL_RELATIVE_ALT_INT), amsl (GLOBAL_INT), or "
        "terrain (GLOBAL_TERRAIN_ALT_INT, ArduPilot with terrain data; needs --dem)",
    )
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
    v = p.add_argument_group("views")
    v.add_argument("--map-out", metavar="FILE.html", help="write an offline interactive map of the mission")
    v.add_argument(
        "--plot-out", metavar="FILE.png|svg|pdf", help="write the printable mission sheet: top view, profile, figures"
    )
    v.add_argument("--map-tiles", metavar="URL", help="base map tiles for --map-out ({z}/{x}/{y}; none by default)")
    m.add_argument("--plan-out", metavar="FILE", help="write a QGroundControl .plan")
    m.add_argument("--waypoints-out", metavar="FILE", help="write a QGC WPL 110 .waypoints file")
    f = p.add_argument_group("geofence and operational volumes")
    f.add_argument(
        "--fence",
        choices=FENCES,
        action="append",
        default=[],
        help="upload a fence, verified by read-back (into --plan-out too): corridor, an inclusion polygon around "
        "the flown route; zones, the --airspace zones the route goes round as exclusion polygons and circles; "
        "repeat it for both",
    )
    f.add_argument(
        "--fence-width", type=_positive, metavar="M", help="to each side (default: safety + tracking margin + 5 m)"
    )
    f.add_argument(
        "--fence-enable",
        action="store_true",
        help="switch the vehicle's fence on and set its breach action (PARAM_SET, read back)",
    )
    f.add_argument("--volumes-out", metavar="FILE.geojson", help="write the route as operational volumes (GeoJSON)")
    return p


def city_parser() -> argparse.ArgumentParser:
    d = CitySpec()
    p = argparse.ArgumentParser(
        prog="missionplan city",
        description="Write a synthetic city as GeoJSON. ('missionplan city convert IN OUT.parquet --help': "
        "a city file as GeoParquet, for fast regional reads.)",
    )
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
    p.add_argument(
        "--relief",
        type=_positive,
        metavar="M",
        help="also write city.tif beside the GeoJSON: a synthetic ground elevation model (GeoTIFF, EPSG:4326) "
        "with M metres of hills and valley, for --dem",
    )
    return p


def convert_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="missionplan city convert",
        description="Write a city file (any format --city reads) as GeoParquet sorted along a Hilbert curve, with "
        "a bbox covering column and small row groups: a plan then reads only its route's region of it.",
    )
    p.add_argument(
        "source",
        metavar="IN",
        nargs="+",
        help="the city file; several make one city (e.g. Overture's building and building_part downloads)",
    )
    p.add_argument("output", metavar="OUT.parquet", help="the GeoParquet file to write")
    p.add_argument("--rows-per-group", type=int, default=None, metavar="N", help="rows a row group (default 5000)")
    p.add_argument("--quiet", action="store_true", help="no report on the terminal")
    return p


def scenario_parser() -> argparse.ArgumentParser:
    from missionplan.study.scenarios import SCENARIOS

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
    p.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="where the runs go: local processes (default) or Dask distributed (pip install 'missionplan[dask]')",
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="--engine dask: an existing cluster's scheduler (default: a local cluster of --workers processes)",
    )
    p.add_argument("--time-budget", type=_positive, help="RRT* time budget per run (default 1 s)")
    p.add_argument("--iterations", type=int, help="PSO iterations (default 200)")
    p.add_argument("--particles", type=int, help="PSO particles (default 150)")
    p.add_argument("--quiet", action="store_true")
    return p

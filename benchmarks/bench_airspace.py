"""Airspace at national scale: what 5,000 ED-269 zones add to the 10 km city plan (budget: 0.5 s).

    python benchmarks/bench_airspace.py [--repeats 5] [--cli-repeats 3] [--zones 5000] [--profile]

The city and the route are bench_city_scale's: the synthetic city (``missionplan city --size 8000
8000 --coverage 0.4 --seed 3``, 55k buildings, cached under results/bench_city) and its 10 km route
along the diagonal at 30 m. The zone file is written (seeded, so every run gets the same one) to
results/bench_airspace/national_<N>.json, in ED-269's "features" form with the fields real files carry
(authority, reasons, messages), about 2.5 kB a zone:

- N - 22 national zones spread over a 600 km x 600 km box centred on the city (none within 12 km of
  it, so which zones are near is known): 20-vertex polygons (0.5-10 km across), 5 % with 200-500
  vertices (airports, CTRs, 3-15 km), circles of 100 m - 5 km; PROHIBITED 30 %, REQ_AUTHORISATION
  30 %, CONDITIONAL 25 %, NO_RESTRICTION 15 %; floors at the ground or 30-90 m AGL, ceilings 120 m
  AGL, unlimited, 500-2,500 m AMSL or 400 ft AGL (10 % in feet); 30 % with weekly schedules,
  10 % with a date window, the rest always;
- 21 zones in the city, 10 across the route (two to fly around, a floor above it, a ceiling under
  it, one applying on the flight's Monday morning and one only at weekends, one ended, conditional
  and unrestricted ones to fly through, a 300-vertex REQ_AUTHORISATION with its floor above the
  route), 6 beside it and 5 elsewhere in the city;
- a 30 km-radius, 300-vertex CONDITIONAL CTR over the whole city.

Measured in one process (the city read once; medians of --repeats, the cases interleaved so that
all see the same machine load):
  read       load_airspace(file): parse and build every zone (and JSON parsing alone);
  index      the first near() query, which builds the STRtree; a second query;
  plan       plan(city, 10 km route) with no zones, with the zones loaded and indexed before (the
             API's and MAVProxy's case), and with the file's path given to plan() (the CLI's):
             the whole call's time and its stages (result.timings), the added time (median with -
             median without, and the median of the paired differences), zones near the region,
             obstacles, solids, what the route did with each zone;
  CLI        ``python -m missionplan ... --json`` in a fresh process with and without --airspace
             (wall time and peak RSS, medians of --cli-repeats).
--profile: cProfile of one plan with the loaded zones, the top missionplan/geo functions by
cumulative time.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import statistics
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_city_scale import routes, synthetic_city  # noqa: E402

import missionplan  # noqa: E402
from geo.airspace import Airspace  # noqa: E402
from geo.frame import LocalFrame  # noqa: E402
from geo.geojson_read import read_json  # noqa: E402

OUT = ROOT / "results" / "bench_airspace"
BUDGET_S = 0.5
DEPART = "2027-03-01T10:00:00Z"  # a Monday; the window runs to 11:06:40 (20 km at 5 m/s)
HOME_AMSL = 410.0  # Zurich's ground, for the AMSL limits
ALT = 30.0  # the route's altitude, as bench_city_scale's synthetic city routes
M_PER_DEG = 111_320.0
STAGES = ("load_s", "airspace_s", "map_s", "plan_s", "prune_s", "verify_s")

Json = dict[str, Any]


# --- the zone file ------------------------------------------------------------------------------


def _ring_deg(lon: float, lat: float, radius: float, n: int, rng: np.random.Generator) -> list[list[float]]:
    """A star-shaped (hence simple) closed ring of ``n`` vertices about (lon, lat), radius in metres."""
    angles = np.sort((np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * math.pi / n)
    r = radius * rng.uniform(0.7, 1.0, n)
    x = lon + r * np.sin(angles) / (M_PER_DEG * math.cos(math.radians(lat)))
    y = lat + r * np.cos(angles) / M_PER_DEG
    ring = np.round(np.column_stack([x, y]), 7).tolist()
    return [*ring, ring[0]]


def _ring_enu(frame: LocalFrame, e: float, n: float, radius: float, k: int, rng: np.random.Generator) -> list[Any]:
    """As ``_ring_deg``, placed in the plan's frame (exact for zones the route must meet)."""
    angles = np.sort((np.arange(k) + rng.uniform(-0.3, 0.3, k)) * 2 * math.pi / k)
    r = radius * rng.uniform(0.75, 1.0, k)
    lon, lat = frame.en_to_lonlat(e + r * np.sin(angles), n + r * np.cos(angles))
    ring = np.round(np.column_stack([lon, lat]), 7).tolist()
    return [*ring, ring[0]]


def _volume(
    projection: Json, lower: tuple[float | None, str], upper: tuple[float | None, str], unit: str = "M"
) -> Json:
    return {
        "uomDimensions": unit,
        "lowerLimit": lower[0],
        "lowerVerticalReference": lower[1],
        "upperLimit": upper[0],
        "upperVerticalReference": upper[1],
        "horizontalProjection": projection,
    }


def _zone(identifier: str, restriction: str, name: str, volume: Json, applicability: list[Json]) -> Json:
    return {
        "identifier": identifier,
        "country": "CHE",
        "name": name,
        "type": "COMMON",
        "restriction": restriction,
        "restrictionConditions": None,
        "region": 0,
        "reason": ["AIR_TRAFFIC"] if "CTR" in name else ["SENSITIVE"],
        "otherReasonInfo": "synthetic benchmark zone",
        "regulationExemption": "NO",
        "uSpaceClass": "EUROCONTROL",
        "message": f"{name}: synthetic zone for benchmarks/bench_airspace.py",
        "zoneAuthority": [
            {
                "name": "Federal Office of Civil Aviation (synthetic)",
                "service": "UAS office",
                "email": "uas@example.org",
                "contactName": None,
                "siteURL": "https://example.org/uas",
                "phone": "+41 58 000 00 00",
                "purpose": "AUTHORIZATION",
                "intervalBefore": "P2D",
            }
        ],
        "applicability": applicability,
        "geometry": [volume],
    }


def _weekly(days: list[str], start: str, end: str) -> list[Json]:
    return [
        {
            "permanent": "NO",
            "startDateTime": "2024-01-01T00:00:00Z",
            "endDateTime": None,
            "schedule": [{"day": days, "startTime": start, "endTime": end}],
        }
    ]


def _window(start: str, end: str) -> list[Json]:
    return [{"permanent": "NO", "startDateTime": start, "endDateTime": end}]


def national_zones(count: int, lat0: float, lon0: float, rng: np.random.Generator) -> list[Json]:
    """``count`` zones over a 600 km x 600 km box centred on (lat0, lon0), none within 12 km of it."""
    half_lat = 300_000.0 / M_PER_DEG
    half_lon = 300_000.0 / (M_PER_DEG * math.cos(math.radians(lat0)))
    restrictions = np.array(["PROHIBITED", "REQ_AUTHORISATION", "CONDITIONAL", "NO_RESTRICTION"])
    days = np.array(["MON", "TUE", "WED", "THU", "FRI", "SAT", "SUN"])
    zones: list[Json] = []
    while len(zones) < count:
        kind = rng.choice(["polygon", "big polygon", "circle"], p=[0.55, 0.05, 0.40])
        radius = {
            "polygon": rng.uniform(250.0, 5_000.0),
            "big polygon": rng.uniform(1_500.0, 7_500.0),
            "circle": math.exp(rng.uniform(math.log(100.0), math.log(5_000.0))),
        }[str(kind)]
        lat = lat0 + rng.uniform(-half_lat, half_lat)
        lon = lon0 + rng.uniform(-half_lon, half_lon)
        dy, dx = (lat - lat0) * M_PER_DEG, (lon - lon0) * M_PER_DEG * math.cos(math.radians(lat0))
        if math.hypot(dx, dy) < 12_000.0 + radius:
            continue
        if kind == "circle":
            projection: Json = {"type": "Circle", "center": [round(lon, 7), round(lat, 7)], "radius": round(radius, 1)}
        else:
            n = 20 if kind == "polygon" else int(rng.integers(200, 501))
            projection = {"type": "Polygon", "coordinates": [_ring_deg(lon, lat, radius, n, rng)]}
        u = rng.uniform()
        lower: tuple[float | None, str] = (
            (0.0, "AGL") if u < 0.7 else ((None, "AGL") if u < 0.85 else (float(rng.integers(30, 91)), "AGL"))
        )
        u = rng.uniform()
        unit = "M"
        if u < 0.40:
            upper: tuple[float | None, str] = (120.0, "AGL")
        elif u < 0.65:
            upper = (None, "AGL")
        elif u < 0.90:
            upper = (float(rng.integers(500, 2501)), "AMSL")
        else:
            unit, upper = "FT", (400.0, "AGL")
            lower = (lower[0] and round(lower[0] / 0.3048), lower[1])
        u = rng.uniform()
        if u < 0.30:
            picked = sorted(rng.choice(7, size=int(rng.integers(1, 6)), replace=False).tolist())
            h = int(rng.integers(0, 20))
            applicability = _weekly(
                [str(days[d]) for d in picked], f"{h:02d}:00Z", f"{h + int(rng.integers(2, 5)):02d}:00Z"
            )
        elif u < 0.40:
            month = int(rng.integers(1, 13))
            applicability = _window(f"2027-{month:02d}-01T00:00:00Z", f"2027-{month:02d}-15T00:00:00Z")
        else:
            applicability = []
        restriction = str(restrictions[rng.choice(4, p=[0.30, 0.30, 0.25, 0.15])])
        k = len(zones)
        name = f"CTR {k}" if kind == "big polygon" else f"Zone {k}"
        zones.append(_zone(f"NAT-{k:05d}", restriction, name, _volume(projection, lower, upper, unit), applicability))
    return zones


@dataclass(frozen=True)
class Place:
    """A zone in the city: at fraction ``t`` along the route, ``d`` metres to its left."""

    ident: str
    t: float
    d: float
    shape: str  # circle | polygon (20 vertices) | big (300 vertices)
    radius: float
    restriction: str
    lower: tuple[float | None, str]
    upper: tuple[float | None, str]
    applicability: list[Json] = field(default_factory=list)
    unit: str = "M"
    what: str = ""


MON = _weekly(["MON"], "08:00Z", "12:00Z")  # applies during the flight (Monday 10:00-11:07 UTC)
WEEKEND = _weekly(["SAT", "SUN"], "06:00Z", "18:00Z")  # does not
ENDED = _window("2019-04-15T10:00:00Z", "2019-04-15T20:00:00Z")
CITY_ZONES = (  # the route flies at 30 m, between min_alt 2 and max_alt 120 m, 2.5 m from every solid
    Place("RT-01", 0.18, 0, "circle", 250, "PROHIBITED", (0, "AGL"), (120, "AGL"), what="across: fly around"),
    Place("RT-02", 0.28, 0, "polygon", 350, "PROHIBITED", (60, "AGL"), (None, "AGL"), what="across, floor 60 m"),
    Place("RT-03", 0.38, 0, "circle", 300, "REQ_AUTHORISATION", (0, "AGL"), (500, "AMSL"), what="ceiling 90 m"),
    Place("RT-04", 0.46, 0, "polygon", 250, "PROHIBITED", (None, "AGL"), (45, "AGL"), what="across, ceiling 45 m"),
    Place("RT-05", 0.52, 0, "circle", 300, "PROHIBITED", (0, "AGL"), (None, "AGL"), WEEKEND, what="weekends only"),
    Place("RT-06", 0.56, 0, "polygon", 300, "PROHIBITED", (0, "AGL"), (120, "AGL"), ENDED, what="ended in 2019"),
    Place("RT-07", 0.60, 0, "circle", 500, "CONDITIONAL", (0, "AGL"), (120, "AGL"), what="fly through"),
    Place("RT-08", 0.64, 0, "polygon", 400, "NO_RESTRICTION", (0, "AGL"), (150, "AGL"), what="fly through"),
    Place("RT-09", 0.70, 0, "circle", 200, "PROHIBITED", (0, "AGL"), (None, "AGL"), MON, what="Monday: fly around"),
    Place("RT-10", 0.76, 0, "big", 600, "REQ_AUTHORISATION", (80, "AGL"), (120, "AGL"), what="floor 80 m"),
    Place("RT-11", 0.15, 300, "circle", 100, "PROHIBITED", (0, "AGL"), (120, "AGL"), what="beside"),
    Place("RT-12", 0.25, -400, "polygon", 150, "PROHIBITED", (0, "AGL"), (120, "AGL"), what="beside"),
    Place("RT-13", 0.35, 600, "circle", 200, "REQ_AUTHORISATION", (0, "AGL"), (None, "AGL"), what="beside"),
    Place("RT-14", 0.50, -250, "circle", 80, "PROHIBITED", (0, "AGL"), (None, "AGL"), what="beside"),
    Place("RT-15", 0.67, 350, "polygon", 120, "PROHIBITED", (0, "AGL"), (120, "AGL"), MON, what="beside"),
    Place("RT-16", 0.82, -500, "circle", 300, "CONDITIONAL", (0, "AGL"), (120, "AGL"), what="beside"),
    Place("CT-01", 0.50, 2500, "circle", 400, "PROHIBITED", (0, "AGL"), (None, "AGL"), what="in the city"),
    Place("CT-02", 0.30, -2000, "polygon", 500, "PROHIBITED", (450, "AMSL"), (1000, "AMSL"), what="in the city"),
    Place("CT-03", 0.80, 1800, "circle", 150, "REQ_AUTHORISATION", (0, "AGL"), (400, "AGL"), [], "FT", "in the city"),
    Place("CT-04", 0.40, -3000, "big", 1000, "PROHIBITED", (0, "AGL"), (120, "AGL"), what="in the city"),
    Place("CT-05", 0.90, 1200, "polygon", 300, "NO_RESTRICTION", (0, "AGL"), (120, "AGL"), WEEKEND, what="in the city"),
)


def city_zones(start: list[float], goal: list[float], rng: np.random.Generator) -> list[Json]:
    """CITY_ZONES placed along the route, and the 30 km CTR over the whole city."""
    frame = LocalFrame(start[0], start[1])  # the plan's frame: its origin is the start
    ge, gn = (float(v[0]) for v in frame.lonlat_to_en([goal[1]], [goal[0]]))
    length = math.hypot(ge, gn)
    left = (-gn / length, ge / length)
    zones = []
    for p in CITY_ZONES:
        e, n = p.t * ge + p.d * left[0], p.t * gn + p.d * left[1]
        if p.shape == "circle":
            lon, lat = (float(v[0]) for v in frame.en_to_lonlat([e], [n]))
            projection: Json = {"type": "Circle", "center": [round(lon, 7), round(lat, 7)], "radius": p.radius}
        else:
            k = 20 if p.shape == "polygon" else 300
            projection = {"type": "Polygon", "coordinates": [_ring_enu(frame, e, n, p.radius, k, rng)]}
        name = f"{p.ident} ({p.what})"
        zones.append(
            _zone(p.ident, p.restriction, name, _volume(projection, p.lower, p.upper, p.unit), p.applicability)
        )
    ce, cn = ge / 2 + 1500.0, gn / 2 - 1000.0
    ring = _ring_enu(frame, ce, cn, 30_000.0, 300, np.random.default_rng(0))
    ctr = _volume({"type": "Polygon", "coordinates": [ring]}, (0.0, "AGL"), (None, "AGL"))
    zones.append(_zone("CTR-CITY", "CONDITIONAL", "City CTR (30 km)", ctr, []))
    return zones


def write_zones(count: int, start: list[float], goal: list[float], seed: int = 7) -> tuple[Path, float]:
    """The ED-269 file of ``count`` zones (the city's and the national ones); its path and build time."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    local = city_zones(start, goal, rng)
    lat0, lon0 = (start[0] + goal[0]) / 2, (start[1] + goal[1]) / 2
    zones = national_zones(count - len(local), lat0, lon0, rng) + local
    order = rng.permutation(len(zones))  # the city's zones somewhere in the file, as in a national one
    doc = {
        "title": f"missionplan benchmark: {count} synthetic UAS zones over 600 km x 600 km",
        "description": "Written by benchmarks/bench_airspace.py; see its docstring.",
        "features": [zones[i] for i in order],
    }
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"national_{count}.json"
    path.write_text(json.dumps(doc))
    return path, time.perf_counter() - t0


# --- measuring ----------------------------------------------------------------------------------


def median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


@dataclass
class Run:
    """One plan(): its whole time, its stages, and what it did with the zones."""

    total: float
    timings: dict[str, float]
    length: float
    ok: bool
    near: int = 0
    obstacle_zones: int = 0
    obstacle_solids: int = 0
    passable_solids: int = 0
    statuses: dict[str, int] = field(default_factory=dict)
    verdicts: dict[str, str] = field(default_factory=dict)  # the city's zones: status and distance
    expanded: int = 0
    weight: float = 1.0


def plan_once(city: Any, start: list[float], goal: list[float], airspace: Airspace | Path | None) -> Run:
    total, result = timed(
        lambda: missionplan.plan(
            city, start, goal, "astar", airspace=airspace, max_range=20000, depart=DEPART, home_amsl=HOME_AMSL
        )
    )
    run = Run(total, dict(result.timings), float(result.metrics.path_length_m), bool(result.ok))
    run.expanded = int(result.planner_stats.get("nodes_expanded", 0))
    run.weight = float(result.planner_stats.get("weight", 1.0))
    use = result.airspace
    if use is not None:
        run.near = len(use.near)
        run.obstacle_zones = len(set(use.obstacles.zone_of.tolist()))
        run.obstacle_solids = len(use.obstacles)
        run.passable_solids = len(use.passable)
        run.statuses = dict(Counter(v.status for v in use.verdicts))
        run.verdicts = {
            v.zone.identifier: v.status + ("" if v.distance_m is None else f" {v.distance_m:.1f} m")
            for v in use.verdicts
            if not v.zone.identifier.startswith("NAT-")
        }
    return run


def cli(city: Path, start: list[float], goal: list[float], zones: Path | None) -> tuple[float, float, Json]:
    """``python -m missionplan`` in a fresh process: wall time, peak RSS (MB) and its JSON."""
    out = OUT / "cli.json"
    cmd = [
        sys.executable,
        "-m",
        "missionplan",
        "--geojson",
        str(city),
        "--start",
        ",".join(map(str, start)),
        "--goal",
        ",".join(map(str, goal)),
        "--max-range",
        "20000",
        "--depart",
        DEPART,
        "--home-amsl",
        str(HOME_AMSL),
        *(["--airspace", str(zones)] if zones is not None else []),
        "--json",
        "-",
    ]
    with out.open("wb") as sink:  # a file, not a pipe: the JSON is large and wait4 reads nothing
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=sink, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    doc: Json = json.loads(out.read_text()) if out.stat().st_size else {}
    out.unlink(missing_ok=True)
    doc["_exit"] = code
    return wall, usage.ru_maxrss / 1024.0, doc


def profile_plan(city: Any, start: list[float], goal: list[float], airspace: Airspace, top: int = 25) -> str:
    """cProfile of one plan with the zones: the top missionplan/geo functions by cumulative time."""
    profiler = cProfile.Profile()
    profiler.enable()
    plan_once(city, start, goal, airspace)
    profiler.disable()
    stream = io.StringIO()
    stats = pstats.Stats(profiler, stream=stream).sort_stats("cumulative")
    stats.print_stats(r"(missionplan|geo)/(?!.*bench_)", top)
    lines = stream.getvalue().splitlines()
    first = next((i for i, line in enumerate(lines) if line.lstrip().startswith("ncalls")), 0)
    return "\n".join(lines[first:])


def stage_table(cases: dict[str, list[Run]], base: str) -> list[str]:
    """Medians of each stage and of the whole call, per case, and each case's difference from ``base``."""
    names = list(cases)
    head = f"  {'median, s':<11}" + "".join(f"{n:>13}" for n in names)
    head += "".join(f"{'+' + n[:12]:>13}" for n in names if n != base)
    lines = [head]
    for stage in (*STAGES, "total"):
        row = {
            n: median([r.total if stage == "total" else r.timings.get(stage, 0.0) for r in runs])
            for n, runs in cases.items()
        }
        text = f"  {stage:<11}" + "".join(f"{row[n]:13.3f}" for n in names)
        text += "".join(f"{row[n] - row[base]:+13.3f}" for n in names if n != base)
        lines.append(text)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--zones", type=int, default=5000, help="zones in the file (default 5000)")
    ap.add_argument("--repeats", type=int, default=5, help="runs of each in-process case (median)")
    ap.add_argument("--cli-repeats", type=int, default=3, help="fresh-process CLI runs each way (median)")
    ap.add_argument("--profile", action="store_true", help="cProfile one plan with the zones")
    args = ap.parse_args()
    n = args.repeats
    loaded, file = f"{args.zones} loaded", f"{args.zones} file"

    city_path = synthetic_city()
    _, start, goal = routes(city_path, [10.0], ALT)[0]
    zones_path, build_s = write_zones(args.zones, start, goal)
    size_mb = zones_path.stat().st_size / 1e6
    print(f"city {city_path.relative_to(ROOT)}; 10 km route {start} -> {goal}")
    print(
        f"zone file {zones_path.relative_to(ROOT)}: {args.zones} zones, {size_mb:.1f} MB (written in {build_s:.1f} s)"
    )

    # read and index: fresh each time
    parse, read, first, second = [], [], [], []
    frame = LocalFrame(start[0], start[1])
    lon, lat = frame.en_to_lonlat([-160.0, 7230.0], [-160.0, 7240.0])  # the 10 km plan's region, widened
    box = (float(lon[0]), float(lat[0]), float(lon[1]), float(lat[1]))
    for _ in range(n):
        parse.append(timed(lambda: read_json(zones_path))[0])
        t, airspace = timed(lambda: missionplan.load_airspace(zones_path))
        read.append(t)
        first.append(timed(lambda a=airspace: a.near(*box))[0])
        t, near = timed(lambda a=airspace: a.near(*box))
        second.append(t)
    assert airspace is not None
    print(
        f"\nread + index ({n} runs, median): JSON parse {median(parse):.3f} s; load_airspace {median(read):.3f} s "
        f"({len(airspace)} zones, {len(airspace.malformed)} malformed, "
        f"{sum(len(z.volumes) for z in airspace.zones)} volumes); first near() {median(first):.3f} s "
        f"(builds the STRtree); next near() {1e3 * median(second):.2f} ms -> {len(near)} zones by bounding box"
    )

    # plans: the city read once; the zones loaded and indexed once (API, MAVProxy) or given as a file (CLI);
    # two controls with the same loaded zones: only the 22 near the region (what the 4,978 others cost),
    # and all but the 10 across the route (what the zones cost when the route need not go around any)
    across = {p.ident for p in CITY_ZONES[:10]}
    near_only = Airspace(zones=list(near))
    no_across = Airspace(zones=[z for z in airspace.zones if z.identifier not in across])
    for control in (near_only, no_across):
        control.near(*box)  # indexed before, as the loaded file is
    cases: dict[str, Airspace | Path | None] = {
        "none": None,
        loaded: airspace,
        file: zones_path,
        "near only": near_only,
        "none across": no_across,
    }
    city = missionplan.load(city_path)
    for value in cases.values():  # warm-up: imports, caches, the allocator
        plan_once(city, start, goal, value)
    runs: dict[str, list[Run]] = {name: [] for name in cases}
    order = list(cases)
    for i in range(n):
        k = i % len(order)
        for name in order[k:] + order[:k]:  # rotated, so that no case always runs first
            runs[name].append(plan_once(city, start, goal, cases[name]))
    print(f"\n10 km plan, plan(city, ...) in this process ({n} runs each, interleaved; medians, s):")
    print(
        f"  cases: none; {loaded}: the file's {len(airspace)} zones loaded and indexed before; {file}: its "
        f"path given to plan(); near only: the {len(near)} zones near the region, loaded; none across: "
        f"{len(no_across)} zones, all but the 10 across the route, loaded"
    )
    for line in stage_table(runs, "none"):
        print(line)
    total = {name: median([r.total for r in rs]) for name, rs in runs.items()}
    base = runs["none"]
    for name, rs in runs.items():
        paired = [w.total - b.total for w, b in zip(rs, base, strict=True)]
        added = "" if name == "none" else f"adds {total[name] - total['none']:+.3f} s (paired {median(paired):+.3f}"
        added += (
            "" if name == "none" else f", {min(paired):+.3f}..{max(paired):+.3f}), x{total[name] / total['none']:.2f};"
        )
        print(
            f"  {name:<13} {added} A* expanded {median([r.expanded for r in rs]) / 1e6:.2f} M nodes "
            f"(weight {max(r.weight for r in rs):g}), path {median([r.length for r in rs]):.1f} m, "
            f"ok {all(r.ok for r in rs)}"
        )
    full = runs[loaded][0]
    print(
        f"  zones: {full.near} near the region (of {len(airspace)}), {full.obstacle_zones} obstacles as "
        f"{full.obstacle_solids} solids, {full.passable_solids} passable solids; verdicts {full.statuses}"
    )
    print("  the city's zones: " + "; ".join(f"{k} {v}" for k, v in sorted(full.verdicts.items())))
    # the three cases with the zones across the route run the same search (the same expansions): their
    # plan_s differ by noise only, so they are compared on the rest of the call (total - plan_s)
    rest = {name: median([r.total - r.timings["plan_s"] for r in rs]) for name, rs in runs.items()}
    print("  the added time, decomposed (differences of medians; 'rest' is the call without the A* search):")
    parts = (
        (f"reading the file inside plan(), rest ({file} - {loaded})", rest[file] - rest[loaded]),
        (
            f"the {len(airspace) - len(near)} zones away from the region, rest ({loaded} - near only)",
            rest[loaded] - rest["near only"],
        ),
        ("zone handling without a detour, total (none across - none)", total["none across"] - total["none"]),
        (
            f"going around the zones across the route, total ({loaded} - none across)",
            total[loaded] - total["none across"],
        ),
        (
            f"  of which the A* search, plan_s ({loaded} - none across)",
            median([r.timings["plan_s"] for r in runs[loaded]])
            - median([r.timings["plan_s"] for r in runs["none across"]]),
        ),
    )
    for what, seconds in parts:
        print(f"    {what + ':':<80} {seconds:+.3f} s")

    # the whole CLI, fresh processes
    walls: dict[str, list[float]] = {"without": [], "with": []}
    rss: dict[str, list[float]] = {"without": [], "with": []}
    docs: dict[str, Json] = {}
    for _ in range(args.cli_repeats):
        for key, given in (("without", None), ("with", zones_path)):
            wall, peak, doc = cli(city_path, start, goal, given)
            walls[key].append(wall)
            rss[key].append(peak)
            docs[key] = doc
    print(f"\nCLI, python -m missionplan ... --json - in a fresh process ({args.cli_repeats} runs each, median):")
    for key in ("without", "with"):
        doc = docs[key]
        t = doc.get("timings_s", {})
        staged = " ".join(f"{k[:-2]} {t[k]:.2f}" for k in STAGES if k in t)
        print(
            f"  {key + ' --airspace':<20} wall {median(walls[key]):6.2f} s  rss {median(rss[key]):5.0f} MB  "
            f"exit {doc['_exit']} | {staged}"
        )
    cli_added = median(walls["with"]) - median(walls["without"])
    print(f"  --airspace adds {cli_added:+.2f} s wall ({median(walls['with']) / median(walls['without']):.2f} x)")

    if args.profile:
        print("\ncProfile, one plan with the zones loaded (missionplan/geo functions by cumulative time):")
        print(profile_plan(city, start, goal, airspace))

    added = total[loaded] - total["none"]
    added_file = total[file] - total["none"]
    verdict = "within" if added < BUDGET_S else "over"
    handling = total["none across"] - total["none"]
    print(
        f"\n{args.zones:,} zones add {added:.3f} s (median of {n}) to the 10 km plan: {verdict} the "
        f"{BUDGET_S:g} s budget  [with reading the file in plan(): {added_file:+.3f} s; CLI wall {cli_added:+.2f} s]"
    )
    print(
        f"(without the 10 zones across the route, {len(no_across)} zones add {handling:+.3f} s: "
        f"{'within' if handling < BUDGET_S else 'over'} the budget; the rest is A* going around them)"
    )


if __name__ == "__main__":
    main()

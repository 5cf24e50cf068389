"""The failsafe-RTL check at city scale: the indexed check against the scan of every building.

    python benchmarks/bench_failsafe.py [CITY.geojson] [--repeat 5] [--brute-repeat 1]

The city defaults to the 55k-building synthetic one the issue measures on:

    missionplan city -o /tmp/cities/big.geojson --size 8000 8000 --coverage 0.4 --seed 3 \\
        --start 200 200 --goal 7600 7500 --alt 30

Routes leave home toward the goal in six legs at 30-40 m, cut at 2 km and at 10 km (a check
needs no collision-free route). Return altitudes: ArduPilot's 15 m and PX4's 30 m defaults
(most ways home cross a taller building, so the scan stops early); the route and its return at
95 m, above every roof, where nothing stops the scan early; and two of these again with every
roof at 20 m, as a file without heights gives them, where distances tie everywhere. The brute
force (a scan of every building per route point, as the check was before the index:
tests/test_rtl_index.py) runs on the 2 km route only, about a minute a run. Medians of the
repeats; the indexed answer is compared with the brute force's.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geo import Buildings, LocalFrame, load_city, path_clearance, point_clearance  # noqa: E402
from geo.clearance import building_index  # noqa: E402
from missionplan.planning.metrics import resampled  # noqa: E402
from missionplan.safety.rtl import buildings_in_the_way, check_failsafe_rtl, rtl_path  # noqa: E402
from tests.test_rtl_index import brute_failsafe_rtl  # noqa: E402

CITY = Path("/tmp/cities/big.geojson")
# ENU metres from home (the city's start) toward its goal, about 7.4 km E and 7.3 km N
LEGS = [
    (0, 0, 30),
    (1500, 400, 35),
    (2500, 2200, 35),
    (4200, 2900, 40),
    (5200, 4800, 35),
    (6600, 5600, 30),
    (7423, 7287, 30),
]
SAFETY = 1.0


def cut(route: np.ndarray, length: float) -> np.ndarray:
    """The route's first ``length`` metres."""
    out, left = [route[0]], length
    for a, b in itertools.pairwise(route):
        leg = float(np.linalg.norm(b - a))
        if leg >= left:
            out.append(a + (b - a) * (left / leg))
            break
        out.append(b)
        left -= leg
    return np.array(out)


def timed(run: Callable[[], object], repeat: int) -> tuple[float, list[float], object]:
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times, result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("city", nargs="?", type=Path, default=CITY)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--brute-repeat", type=int, default=1)
    args = parser.parse_args()
    if not args.city.exists():
        sys.exit(f"{args.city} not found; generate it with the command in this file's docstring")
    city = load_city(args.city)
    assert city.start is not None
    buildings: Buildings = city.buildings.projected(LocalFrame(city.start.lat, city.start.lon))
    start = time.perf_counter()
    building_index(buildings)
    print(f"{args.city}: {len(buildings)} buildings; STRtree built in {time.perf_counter() - start:.3f} s (once)")

    route = np.array(LEGS, float)
    high = route.copy()
    high[:, 2] = 95.0
    cases = {
        "10 km, RTL 15 m": (cut(route, 10_000), 15.0),
        "10 km, RTL 30 m": (cut(route, 10_000), 30.0),
        "10 km at 95 m, RTL 95 m": (cut(high, 10_000), 95.0),
        "2 km, RTL 30 m": (cut(route, 2_000), 30.0),
        "2 km at 95 m, RTL 95 m": (cut(high, 2_000), 95.0),
    }
    print(f"\n{'check':45s} {'points':>6s} {'median s':>9s}  {'runs s':30s} result")
    medians = {name: indexed(name, path, alt, buildings, args.repeat) for name, (path, alt) in cases.items()}
    # A file without heights gives every roof the default: ties everywhere, for the exact bounds to settle.
    flat = Buildings(
        buildings.footprints, buildings.bottoms, np.full(len(buildings), 20.0), buildings.feature_index, buildings.names
    )
    for name in ("10 km, RTL 30 m", "10 km at 95 m, RTL 95 m"):
        indexed(f"{name}, roofs 20 m", *cases[name], flat, args.repeat)
    brute = brute_force("2 km, RTL 30 m", *cases["2 km, RTL 30 m"], buildings, args.brute_repeat)

    print(f"\n2 km, RTL 30 m: brute force / indexed = {brute / medians['2 km, RTL 30 m']:,.0f}x")
    for short, long in (("2 km, RTL 30 m", "10 km, RTL 30 m"), ("2 km at 95 m, RTL 95 m", "10 km at 95 m, RTL 95 m")):
        print(f"{long} / {short}: {medians[long] / medians[short]:.1f}x for 5x the route")
    other_checks(cases["10 km, RTL 30 m"][0], buildings, args.repeat)


def indexed(name: str, path: np.ndarray, alt: float, buildings: Buildings, repeat: int) -> float:
    median, times, check = timed(lambda: check_failsafe_rtl(path, buildings, alt, SAFETY, "bench"), repeat)
    d = check.to_dict()  # type: ignore[attr-defined]
    runs = " ".join(f"{t:.3f}" for t in times)
    print(
        f"indexed  {name:36s} {len(resampled(path, 5.0)):6d} {median:9.3f}  {runs:30s} safe={d['safe']}, "
        f"clearance {d['worst_clearance_m']} m ({d['building']}), needed {d['needed_return_alt_m']} m"
    )
    return median


def brute_force(name: str, path: np.ndarray, alt: float, buildings: Buildings, repeat: int) -> float:
    median, times, want = timed(lambda: brute_failsafe_rtl(path, buildings, alt, SAFETY), repeat)
    safe, point, clearance, building, needed = want  # type: ignore[misc]
    got = check_failsafe_rtl(path, buildings, alt, SAFETY, "bench")
    same = (
        (got.safe, got.worst_clearance_m, got.needed_alt_m) == (safe, clearance, needed)
        and np.array_equal(got.worst_point, point)
        and got.building == (buildings.describe(building) if building >= 0 else None)
    )
    runs = " ".join(f"{t:.1f}" for t in times)
    print(f"brute    {name:36s} {len(resampled(path, 5.0)):6d} {median:9.3f}  {runs:30s} the same answer: {same}")
    return median


def other_checks(path: np.ndarray, buildings: Buildings, repeat: int) -> None:
    points = resampled(path, 5.0)
    print(f"\nthe other exact checks on the 10 km route ({len(path)} waypoints, {len(points)} points every 5 m):")
    for name, run in (
        ("path_clearance of the route", lambda: path_clearance(path, buildings)),
        ("point_clearance of its points", lambda: point_clearance(points, buildings)),
        (
            "buildings_in_the_way, RTL 30 m from its end",
            lambda: buildings_in_the_way(rtl_path(path[-1], 30.0), buildings, SAFETY),
        ),
    ):
        median, _, _ = timed(run, repeat)
        print(f"  {name:44s} {median:8.3f} s (median)")


if __name__ == "__main__":
    main()

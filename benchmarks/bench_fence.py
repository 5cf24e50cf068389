"""The corridor fence: vertex counts before and after simplification, and the upload time.

    python benchmarks/bench_fence.py [--runs 5] [--city /tmp/cities/big.geojson]

1. Fence vertices on real routes (Busan, Boston: the test_pipeline points), on a 5 km route
   over the 55k-building synthetic city, one way and there and back, and on a synthetic
   120-leg zig-zag (more corners than either vehicle stores); the city is made with:

       missionplan city -o /tmp/cities/big.geojson --size 8000 8000 --coverage 0.4 --seed 3 \\
           --start 200 200 --goal 7600 7500 --alt 30

   For each: the buffered corridor's vertices, what is left for PX4 (63) and ArduCopter (69),
   the Douglas-Peucker tolerance that got there, how much the corridor was widened, and the
   median time to build the fence.
2. Upload + read-back + compare of the mission and then the fence of the 5 km route, on the
   emulator (each dialect, both back ends), a fresh emulator a run: median and max of the runs.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import missionplan
from missionplan.mission.items import Autopilot, build_mission
from missionplan.planning.pipeline import PlanResult
from missionplan.safety.fence import Fence, corridor_fence
from missionplan.vehicle.fence_upload import upload_fence
from missionplan.vehicle.verified_upload import open_session, upload_mission
from sitl import VehicleEmulator
from tests.conftest import free_udp_port

CITIES = Path(__file__).resolve().parents[1] / "examples" / "cities"
BUSAN = CITIES / "busan-osm" / "export.geojson"
BOSTON = CITIES / "boston-overture" / "boston_repaired.geojson"
ROUTES: list[tuple[str, Path, tuple[float, ...], tuple[float, ...], dict[str, Any]]] = [
    ("Busan 1", BUSAN, (35.1364934, 129.101345, 10.0), (35.1376841, 129.1018536, 20.0), {}),
    ("Busan 2", BUSAN, (35.1394218, 129.1019371, 10.0), (35.1387978, 129.1032724, 20.0), {}),
    ("Boston 1", BOSTON, (42.361666, -71.0640138, 10.0), (42.3612796, -71.0656314, 20.0), {}),
    ("Boston 2", BOSTON, (42.3551396, -71.0599947, 10.0), (42.3563636, -71.0595893, 20.0), {}),
    (
        "Boston 1 round trip",
        BOSTON,
        (42.361666, -71.0640138, 10.0),
        (42.3612796, -71.0656314, 20.0),
        {"return_home": True, "max_range": 400},
    ),
]
BIG_START, BIG_GOAL = (47.3427093, 8.4910438, 20.0), (47.3757592, 8.5399209, 20.0)  # 5.2 km apart


def timed(run: Callable[[], Any], repeat: int) -> tuple[float, float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), max(times), out


def vertex_figures(name: str, result: PlanResult, runs: int) -> None:
    px4_s, _, px4 = timed(lambda: corridor_fence(result, autopilot=Autopilot.PX4), runs)
    ap = corridor_fence(result, autopilot=Autopilot.ARDUPILOTMEGA)
    print(
        f"{name:26s} {len(result.waypoints):4d} {result.metrics.path_length_m:8.0f} {px4.vertices_before:7d} "
        f"{px4.vertices:5d} {px4.simplified_by_m:6.2f} {px4.grown_m:5.1f} {ap.vertices:5d} {ap.simplified_by_m:6.2f} "
        f"{px4_s * 1e3:8.1f}"
    )


def upload_figures(result: PlanResult, fence: Fence, runs: int) -> None:
    mission = build_mission(result.waypoints_lla)
    home = (result.frame.lat0, result.frame.lon0, 400.0)
    print(
        f"\nmission of {len(mission)} items + fence of {fence.vertices} vertices, upload + read-back + compare, "
        f"{runs} runs (fresh emulator each)"
    )
    print(f"{'dialect':10s} {'back end':10s} {'mission s':>10s} {'fence s':>8s} {'both s':>7s} {'max s':>6s} verified")
    for dialect in ("ardupilot", "px4"):
        for backend in ("pymavlink", "mavsdk"):
            rows, ok = [], 0
            for _ in range(runs):
                port = free_udp_port()
                with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home):
                    session = open_session(f"udpin:127.0.0.1:{port}", backend, connect_timeout=10)
                    try:
                        t0 = time.perf_counter()
                        m = upload_mission(session, mission, home_alt_amsl=home[2])
                        t1 = time.perf_counter()
                        f = upload_fence(session, fence)
                        t2 = time.perf_counter()
                    finally:
                        session.close()
                rows.append((t1 - t0, t2 - t1, t2 - t0))
                ok += m.verified and f.verified
            med = [statistics.median(r[i] for r in rows) for i in range(3)]
            print(
                f"{dialect:10s} {backend:10s} {med[0]:10.3f} {med[1]:8.3f} {med[2]:7.3f} "
                f"{max(r[2] for r in rows):6.3f} {ok}/{runs}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--city", default="/tmp/cities/big.geojson", help="the city-scale GeoJSON for the 5 km route")
    args = ap.parse_args()
    print(
        f"{'route':26s} {'wps':>4s} {'length m':>8s} {'before':>7s} {'PX4':>5s} {'tol m':>6s} {'grown':>5s} "
        f"{'AP':>5s} {'tol m':>6s} {'build ms':>8s}"
    )
    for name, path, start, goal, kw in ROUTES:
        if path.exists():
            vertex_figures(name, missionplan.plan(path, start, goal, **kw), args.runs)
    big = Path(args.city)
    if not big.exists():
        print(f"(no {big}: make it with the command in this file's docstring)")
        return
    city = missionplan.load(big)
    long = missionplan.plan(city, BIG_START, BIG_GOAL, max_range=20000)
    vertex_figures("big city 5 km", long, args.runs)
    back = missionplan.plan(city, BIG_START, BIG_GOAL, max_range=20000, return_home=True)
    vertex_figures("big city 5 km round trip", back, args.runs)
    # more corners than either vehicle stores: 120 legs of 40 m zig-zagging 25 m across
    zigzag = np.array([[40.0 * i, 25.0 * (i % 2), 20.0] for i in range(121)])
    vertex_figures("zig-zag, 120 legs", replace(long, waypoints=zigzag, stops=[]), args.runs)
    upload_figures(long, corridor_fence(long), args.runs)


if __name__ == "__main__":
    main()

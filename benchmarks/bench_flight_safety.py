"""Flown-track clearance on the emulator with the default tracking margin (issue: flight-safe missions).

    python benchmarks/bench_flight_safety.py

Plans with the defaults (1 m safety distance + 1.5 m tracking margin) over the example city and
the real cities in examples/cities, uploads each mission to the emulator in both dialects,
flies it, and measures the GLOBAL_POSITION_INT track against the buildings. Then the blind-RTL
case: a mission ending in the autopilot's RTL (ArduPilot, RTL_ALT 15 m) past a 30 m block, and
the same mission with the planned way home.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import missionplan  # noqa: E402
from geo import LocalFrame, load_city, point_clearance  # noqa: E402
from missionplan.mission.items import build_mission  # noqa: E402
from missionplan.vehicle.verified_upload import open_session, upload_mission  # noqa: E402
from sitl import VehicleEmulator  # noqa: E402
from tests.conftest import free_udp_port  # noqa: E402
from tests.helpers import fly_and_record  # noqa: E402
from tests.test_flight_safety import BLOCK  # noqa: E402

CITIES = ROOT / "examples" / "cities"
BOSTON = CITIES / "boston-overture/boston_repaired.geojson"
BUSAN = CITIES / "busan-osm/export.geojson"
MISSIONS = [
    ("example", ROOT / "examples" / "city.geojson", None, None),
    ("boston 1", BOSTON, (42.361666, -71.0640138, 10.0), (42.3612796, -71.0656314, 20.0)),
    ("boston 2", BOSTON, (42.3551396, -71.0599947, 10.0), (42.3563636, -71.0595893, 20.0)),
    ("busan 1", BUSAN, (35.1364934, 129.101345, 10.0), (35.1376841, 129.1018536, 20.0)),
    ("busan 2", BUSAN, (35.1394218, 129.1019371, 10.0), (35.1387978, 129.1032724, 20.0)),
]


def fly(city: object, result: missionplan.PlanResult, dialect: str, end: str = "land") -> float:
    home = (result.frame.lat0, result.frame.lon0, 100.0)
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home, speedup=25.0):
        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        try:
            mission = build_mission(result.waypoints_lla, end=end, holds={i: 2.0 for i in result.stops})
            upload_mission(session, mission, home_alt_amsl=home[2])
            track = fly_and_record(session, timeout=120)
        finally:
            session.close()
    frame = LocalFrame(result.frame.lat0, result.frame.lon0)
    enu = frame.to_enu(np.array(track))
    buildings = load_city(city).buildings.projected(frame)  # type: ignore[arg-type]
    clearance, _ = point_clearance(enu[enu[:, 2] > 0.3], buildings)
    return float(clearance.min())


def main() -> None:
    print(f"{'mission':10s} {'planned m':>9s} {'flown PX4 m':>11s} {'flown ArduPilot m':>17s}")
    for name, path, start, goal in MISSIONS:
        if not path.exists():
            print(f"{name:10s} skipped: {path} not found")
            continue
        result = missionplan.plan(path, start, goal)
        flown = [fly(path, result, d) for d in ("px4", "ardupilot")]
        print(f"{name:10s} {result.metrics.min_clearance_m:9.2f} {flown[0]:11.2f} {flown[1]:17.2f}")
    out = missionplan.plan(BLOCK)
    back = missionplan.plan(BLOCK, return_home=True)
    blind = fly(BLOCK, out, "ardupilot", end="rtl-direct")
    planned = fly(BLOCK, back, "ardupilot")
    print(
        f"\nblind RTL (ArduPilot, RTL_ALT 15 m) past a 30 m block: flown clearance {blind:.2f} m; "
        f"planned way home: {planned:.2f} m"
    )


if __name__ == "__main__":
    main()

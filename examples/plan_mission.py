"""Plan a mission from a ground-station script with the Python API.

    python examples/plan_mission.py [city.geojson]

The bundled city was written by the project's generator:
    missionplan city -o examples/city.geojson --size 500 500 --coverage 0.4 \
        --heights 8 90 --seed 2 --start 86 86 --goal 200 172 --alt 12
"""

from __future__ import annotations

import sys
from pathlib import Path

import missionplan


def main() -> int:
    city = sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).with_name("city.geojson"))
    try:
        # start and goal come from the file's role Points; pass start=(lat, lon, alt) to override
        result = missionplan.plan(city, algo="astar", safety_distance=1.0, max_range=200.0)
    except missionplan.MissionPlanError as exc:
        print(f"cannot plan: {exc}", file=sys.stderr)
        return exc.exit_code
    m = result.metrics
    print(
        f"{m.waypoint_count} waypoints, {m.path_length_m:.1f} m, {m.turn_sum_rad:.2f} rad of turns, "
        f"clearance {m.min_clearance_m:.2f} m, planned in {m.planning_time_s * 1000:.0f} ms"
    )
    for lat, lon, alt in result.waypoints_lla:
        print(f"  {lat:.7f} {lon:.7f} {alt:5.1f} m")
    if not result.ok:
        print("infeasible:", "; ".join(result.violations), file=sys.stderr)
        return missionplan.Infeasible.exit_code
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

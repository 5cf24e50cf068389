"""Upload a planned mission from a script: connect, plan from the vehicle's home, upload verified.

    python examples/script_upload.py [px4|ardupilot] [--backend pymavlink|mavsdk]

It starts the bundled vehicle emulator itself (on a free loopback port), so no drone is needed;
point ``connect`` at ``udp:127.0.0.1:14550`` (or ``tcp:127.0.0.1:5760``) for a real SITL.
"""

from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

import missionplan

CITY = Path(__file__).with_name("city.geojson")
GOAL = (47.3761984, 8.5410379, 12.0)  # the example city's goal point, 12 m above home


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dialect", nargs="?", default="px4", choices=("px4", "ardupilot"))
    parser.add_argument("--backend", default="pymavlink", choices=("pymavlink", "mavsdk"))
    args = parser.parse_args()

    from sitl import VehicleEmulator  # the bundled emulator: a vehicle to talk to

    port = free_port()
    home = (47.3754249, 8.5395284, 420.0)  # lat, lon, metres AMSL: the example city's start
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", args.dialect, home):
        try:
            with missionplan.connect(f"udpin:127.0.0.1:{port}", backend=args.backend) as vehicle:
                print(
                    f"{vehicle.autopilot} system {vehicle.system_id}; home {vehicle.home.lat:.7f} "
                    f"{vehicle.home.lon:.7f} ({vehicle.home.source})"
                )
                name = "RTL_ALT" if vehicle.autopilot == "ardupilot" else "RTL_RETURN_ALT"
                print(f"{name} = {vehicle.param(name)}")
                result = missionplan.plan(CITY, start=vehicle.home, goal=GOAL)
                print(f"planned {result.metrics.waypoint_count} waypoints, {result.metrics.path_length_m:.1f} m")
                report = vehicle.upload(result, end="land", fence="corridor")
                print(f"uploaded {report.items_sent} items: {report.vehicle_holds}")
                assert vehicle.last is not None
                rtl = vehicle.last.document["failsafe_rtl"]
                verdict = "safe" if rtl["safe"] else f"unsafe: a safe return needs {rtl['needed_return_alt_m']:g} m"
                print(f"failsafe RTL at {rtl['return_alt_m']:g} m ({rtl['source']}): {verdict}")
                fence = vehicle.last.document["fence_upload"]
                print(f"fence: {fence['vehicle_holds']}")
                print(f"the vehicle holds {len(vehicle.download())} items now")
        except missionplan.MissionPlanError as exc:  # no vehicle, refused, went silent: the reason says which
            print(f"failed: {exc}", file=sys.stderr)
            return exc.exit_code
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

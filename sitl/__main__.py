"""Run the vehicle emulator: ``python -m sitl --dialect px4 --url udpout:127.0.0.1:14550``.

The default URL sends to a ground station listening on UDP 14550, as PX4 and ArduPilot SITLs
do; ``tcpin:127.0.0.1:5760`` serves TCP like ArduPilot's SITL instead.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

from sitl.emulator import DIALECTS, VEHICLES, Faults, VehicleEmulator


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError("home must be LAT,LON,ALT_AMSL") from None
    return lat, lon, alt


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sitl", description="MAVLink vehicle emulator (PX4 or ArduPilot dialect)"
    )
    p.add_argument("--dialect", choices=DIALECTS, default="px4")
    p.add_argument("--vehicle", choices=VEHICLES, default="copter", help="ArduPilot stores waypoints per vehicle")
    p.add_argument(
        "--storage-busy",
        type=float,
        metavar="S",
        help="PX4: seconds its storage is busy after an upload (default 0.1, as observed; 0: never)",
    )
    p.add_argument("--url", default="udpout:127.0.0.1:14550", help="pymavlink connection string of the vehicle side")
    p.add_argument("--home", type=_home, default=(47.3769, 8.5417, 488.0), metavar="LAT,LON,ALT_AMSL")
    p.add_argument("--system-id", type=int, default=1)
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second when flying")
    p.add_argument("--loss", type=float, default=0.0, help="drop this fraction of messages in each direction")
    p.add_argument("--duplicate", type=float, default=0.0)
    p.add_argument("--reorder", type=float, default=0.0)
    p.add_argument("--delay", type=float, default=0.0, help="seconds added to each message sent")
    p.add_argument("--reject-seq", type=int, help="refuse this upload item")
    p.add_argument("--reject-result", type=int, default=1, help="MAV_MISSION_RESULT for the refusal")
    p.add_argument("--silent-after-item", type=int, help="stop answering the mission protocol after this item")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, help="exit after this many seconds")
    args = p.parse_args(argv)
    faults = Faults(
        loss_in=args.loss,
        loss_out=args.loss,
        duplicate=args.duplicate,
        reorder=args.reorder,
        delay=args.delay,
        reject_seq=args.reject_seq,
        reject_result=args.reject_result,
        silent_after_item=args.silent_after_item,
        seed=args.seed,
    )
    emulator = VehicleEmulator(
        args.url,
        args.dialect,
        args.home,
        system_id=args.system_id,
        faults=faults,
        speedup=args.speedup,
        vehicle=args.vehicle,
        storage_busy_s=args.storage_busy,
    )
    signal.signal(signal.SIGTERM, lambda *_: emulator.stop())
    print(f"emulating a {args.dialect} vehicle on {args.url}, home {args.home}", file=sys.stderr)
    emulator.start()
    try:
        end = time.monotonic() + args.duration if args.duration else None
        while emulator.running and (end is None or time.monotonic() < end):
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    emulator.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

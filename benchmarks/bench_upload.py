"""Upload + read-back + compare of a 50-item mission to the emulator on loopback (issue: MAVLink upload).

    python benchmarks/bench_upload.py [--runs 5]

Prints the median wall time per dialect and back end, with no loss and with 30 % loss in
each direction (different fault seeds per run), and how many runs verified.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from missionplan.mission import build_mission
from missionplan.vehicle.upload import UploadFailed, open_session, upload_mission
from sitl import Faults, VehicleEmulator
from tests.conftest import free_udp_port

HOME = (47.3769, 8.5417, 488.0)
STEPS = [[HOME[0] + 1e-4 * i, HOME[1] + 1.3e-4 * i, 10.0 + i] for i in range(1, 49)]
MISSION = build_mission(np.array([[HOME[0], HOME[1], 10.0], *STEPS]), end="land")  # 50 items


def one_run(dialect: str, backend: str, loss: float, seed: int) -> tuple[float, bool]:
    port = free_udp_port()
    faults = Faults(loss_in=loss, loss_out=loss, seed=seed)
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, faults=faults):
        session = open_session(f"udpin:127.0.0.1:{port}", backend, connect_timeout=10)
        try:
            started = time.perf_counter()
            try:
                report = upload_mission(session, MISSION, home_alt_amsl=HOME[2])
                ok = report.verified
            except UploadFailed:
                ok = False
            return time.perf_counter() - started, ok
        finally:
            session.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    print(f"{len(MISSION.items)}-item mission, upload + download + compare, median of {args.runs} runs")
    print(f"{'dialect':10s} {'back end':10s} {'loss':>5s} {'median s':>9s} {'max s':>7s} {'verified':>9s}")
    for backend, loss in (("pymavlink", 0.0), ("pymavlink", 0.3), ("mavsdk", 0.0)):
        for dialect in ("px4", "ardupilot"):
            runs = [one_run(dialect, backend, loss, seed) for seed in range(args.runs)]
            times = [t for t, _ in runs]
            ok = sum(v for _, v in runs)
            print(f"{dialect:10s} {backend:10s} {loss:5.0%} {statistics.median(times):9.3f} {max(times):7.3f} "
                  f"{ok:>5d}/{len(runs)}")  # fmt: skip


if __name__ == "__main__":
    main()

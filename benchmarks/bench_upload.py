"""Upload + read-back + compare against the emulator on loopback: how long, and how often verified.

    python benchmarks/bench_upload.py [--runs 5]

1. A 50-item mission per dialect and back end, with no loss and with 30 % loss each way (a
   different fault seed per run): median and max wall time, runs verified.
2. The issue's eight consecutive uploads with mixed options on one vehicle: time per sequence.
3. The timings the unit tests no longer assert (they bound resends instead): how long a silent
   vehicle takes to be given up on, an ArduPilot refusal (no busy wait), a missing vehicle.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from missionplan.errors import MissionPlanError
from missionplan.mission.items import Mission, build_mission
from missionplan.vehicle.protocol.transfer import TransferSettings
from missionplan.vehicle.verified_upload import UploadFailed, open_session, upload_mission
from sitl import Faults, VehicleEmulator
from tests.conftest import free_udp_port

HOME = (47.3769, 8.5417, 488.0)
STEPS = [[HOME[0] + 1e-4 * i, HOME[1] + 1.3e-4 * i, 10.0 + i] for i in range(1, 49)]
MISSION = build_mission(np.array([[HOME[0], HOME[1], 10.0], *STEPS]), end="land")  # 50 items
SHORT = np.array([[HOME[0], HOME[1], 10.0], *STEPS[:5]])
SEQUENCE: list[tuple[str, Mission]] = [  # the order; the last one through MAVSDK
    ("pymavlink", build_mission(SHORT)),
    ("pymavlink", build_mission(SHORT, acceptance_radius=2.5)),
    ("pymavlink", build_mission(SHORT, end="rtl-direct")),
    ("pymavlink", build_mission(SHORT)),
    ("pymavlink", build_mission(SHORT, speed=9.0)),
    ("pymavlink", build_mission(np.vstack([SHORT, SHORT[-2::-1]]), holds={len(SHORT) - 1: 2.0})),
    ("pymavlink", build_mission(SHORT, acceptance_radius=2.5)),
    ("mavsdk", build_mission(SHORT, speed=8.0)),
]


def timed(action: Callable[[], bool]) -> tuple[float, bool]:
    started = time.perf_counter()
    ok = action()
    return time.perf_counter() - started, ok


def upload(url: str, mission: Mission, backend: str = "pymavlink", settings: TransferSettings | None = None) -> bool:
    session = open_session(url, backend, connect_timeout=10)
    try:
        return upload_mission(session, mission, home_alt_amsl=HOME[2], settings=settings).verified
    except UploadFailed:
        return False
    finally:
        session.close()


def one_run(dialect: str, backend: str, loss: float, seed: int) -> tuple[float, bool]:
    port = free_udp_port()
    faults = Faults(loss_in=loss, loss_out=loss, seed=seed)
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, faults=faults):
        return timed(lambda: upload(f"udpin:127.0.0.1:{port}", MISSION, backend))


def sequence_run(dialect: str) -> tuple[float, bool]:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME):
        url = f"udpin:127.0.0.1:{port}"
        return timed(lambda: all([upload(url, mission, backend) for backend, mission in SEQUENCE]))


def fault_run(dialect: str, faults: Faults, settings: TransferSettings | None = None) -> tuple[float, bool]:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, HOME, faults=faults):
        return timed(lambda: upload(f"udpin:127.0.0.1:{port}", MISSION, settings=settings))


def no_vehicle() -> tuple[float, bool]:
    def attempt() -> bool:
        try:
            open_session(f"udpin:127.0.0.1:{free_udp_port()}", connect_timeout=1.0)
        except MissionPlanError:
            return False
        return True

    return timed(attempt)


def report(label: str, runs: list[tuple[float, bool]]) -> None:
    times = [t for t, _ in runs]
    ok = sum(v for _, v in runs)
    print(f"{label:46s} {statistics.median(times):9.3f} {max(times):7.3f} {ok:>5d}/{len(runs)}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    n = args.runs
    print(f"{len(MISSION.items)}-item mission, upload + download + compare, median of {n} runs")
    print(f"{'case':46s} {'median s':>9s} {'max s':>7s} {'verified':>9s}")
    for backend, loss in (("pymavlink", 0.0), ("pymavlink", 0.3), ("mavsdk", 0.0)):
        for dialect in ("px4", "ardupilot"):
            report(f"{dialect} {backend} loss {loss:.0%}", [one_run(dialect, backend, loss, s) for s in range(n)])
    for dialect in ("px4", "ardupilot"):
        report(f"{dialect}: 8 mixed uploads on one vehicle", [sequence_run(dialect) for _ in range(n)])
    fast = TransferSettings(timeout=0.5, retries=3)
    report("px4 silent after item 4 (0.5 s x 3): given up", [fault_run("px4", Faults(silent_after_item=4), fast)])
    report("ardupilot MAV_MISSION_ERROR at 2: refused", [fault_run("ardupilot", Faults(reject_seq=2))])
    report("no vehicle (connect timeout 1 s)", [no_vehicle()])


if __name__ == "__main__":
    main()

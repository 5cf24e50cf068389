"""``missionplan batch --deconflict`` on a real city: conflicts, resolutions, time; then the batch flown.

    python benchmarks/bench_deconflict.py [--missions 100 1000] [--engines local dask] [--workers 2]
                                          [--repeats 1] [--speedup 10] [--fly-limit 0] [--no-fly] [--seed 0]

For each N of ``--missions``: N seeded random missions over the bundled Boston extract (start and goal
on a 10 m grid of street points, each at least 6 m from every footprint, 80-400 m apart, 10-30 m up;
``depart_after`` uniform within 10 minutes of ``--depart``, ``depart_before`` 10 minutes later; 20 %
with a priority 1 or 2). A mission the planner refuses is replaced (new random end points) until all
N plan as asked. Each run is ``missionplan batch`` in a fresh process (``--max-range 1000``: the
default 200 m range would refuse most of them), timed from outside (imports, city load and pool
start included): as asked, then ``--deconflict`` on each engine. Printed: wall time, the pairs in
conflict before and after (deconflict.json), resolutions by kind, refused, total delay, extra length,
and the independent oracle's count of conflicting pairs on OUT/intents
(``tests.test_deconflict_fleet.intent_pairs``; for N <= ``--pairwise-limit`` also the pairwise
``tests.test_deconflict.pairs_in_conflict``, and the two must agree).

Then the smallest N's deconflicted batch (and the same batch as asked, the negative control) is flown
with ``missionplan fly-batch --vehicles emulator --speedup K`` (``--fly-limit M``: only the M
earliest departures) and checked with the test's own track oracle
(``tests.test_deconflict_fleet.separations``): the smallest horizontal, vertical and 3-D separation of
two vehicles airborne at one instant, and the instants breaking the buffers' promise (see that
module: horizontal >= 2 (L - s) or vertical >= 2 (V - s_v), L = 7.5 m, V = 2.5 m, s = 1.5 m,
s_v = 1.0 m, so 12 m or 3 m). ``sim_rate`` (each emulator's clock over the batch's) says whether the
machine kept up. Everything goes to results/bench_deconflict/ (git-ignored).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.test_deconflict import pairs_in_conflict  # noqa: E402
from tests.test_deconflict_fleet import (  # noqa: E402
    PROMISE,
    PairSeparation,
    breaching,
    intent_files,
    intent_pairs,
    results,
    separations,
    street_points,
    tracks,
)

BOSTON = ROOT / "examples" / "cities" / "boston-overture" / "boston_repaired.geojson"
OUT = ROOT / "results" / "bench_deconflict"
DEPART = "2027-03-01T10:00:00Z"
WINDOW = timedelta(minutes=10)
MAX_RANGE_M = 1000.0


@dataclass
class Run:
    label: str
    n: int
    seconds: list[float] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)  # deconflict.json of the last run
    oracle: int | None = None
    pairwise: int | None = None
    failed: int = 0


def rfc3339(moment: datetime) -> str:
    return moment.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class Missions:
    """Seeded random missions between street points of the city."""

    def __init__(self, city: Path, seed: int, depart: str) -> None:
        from pyproj import Proj

        self.free, lat0, lon0 = street_points(city, spacing=10.0, free_m=6.0)
        self.proj = Proj(proj="aeqd", lat_0=lat0, lon_0=lon0, datum="WGS84")
        self.rng = np.random.default_rng(seed)
        self.depart = datetime.fromisoformat(depart.replace("Z", "+00:00"))

    def row(self, ident: str) -> dict[str, Any]:
        while True:
            i, j = self.rng.integers(len(self.free), size=2)
            if 80.0 <= float(np.linalg.norm(self.free[i] - self.free[j])) <= 400.0:
                break
        ends = []
        for k in (i, j):
            lon, lat = self.proj(*self.free[k], inverse=True)
            ends.append(f"{lat:.7f},{lon:.7f},{self.rng.uniform(10.0, 30.0):.1f}")
        after = self.depart + timedelta(seconds=float(self.rng.uniform(0.0, WINDOW.total_seconds())))
        row: dict[str, Any] = {
            "id": ident,
            "start": ends[0],
            "goal": ends[1],
            "depart_after": rfc3339(after),
            "depart_before": rfc3339(after + WINDOW),
        }
        if self.rng.random() < 0.2:
            row["priority"] = int(self.rng.integers(1, 3))
        return row


def write_requests(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def batch(requests: Path, out: Path, engine: str, workers: int, depart: str, *extra: str) -> float:
    """``missionplan batch`` in a fresh process into a fresh OUT; wall seconds."""
    shutil.rmtree(out, ignore_errors=True)  # intents/ of an earlier run would stay
    command = [sys.executable, "-m", "missionplan", "batch", "--geojson", str(BOSTON), "--requests", str(requests)]
    command += ["--out", str(out), "--engine", engine, "--workers", str(workers), "--depart", depart]
    command += ["--max-range", f"{MAX_RANGE_M:g}", "--quiet", *extra]
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    seconds = time.perf_counter() - t0
    if done.returncode not in (0, 4) or "Traceback" in done.stderr:
        raise SystemExit(f"{' '.join(command)}: exit {done.returncode}\n{done.stderr}")
    return seconds


def not_planned(out: Path) -> list[str]:
    return [d["id"] for d in results(out) if "error" in d or not d.get("constraints", {}).get("ok")]


def requests_for(n: int, args: argparse.Namespace) -> tuple[Path, float]:
    """N missions that all plan as asked (the refused replaced); the file and the last check's seconds."""
    missions = Missions(BOSTON, args.seed + n, args.depart)
    rows = {f"m{k:04d}": missions.row(f"m{k:04d}") for k in range(n)}
    folder = OUT / f"n{n}"
    path = folder / "requests.jsonl"
    for attempt in range(10):
        write_requests(path, list(rows.values()))
        seconds = batch(path, folder / "asked", "local", args.workers, args.depart)
        refused = not_planned(folder / "asked")
        print(f"  N={n}: attempt {attempt + 1}: {len(refused)} refused by the planner, {seconds:.1f} s", flush=True)
        if not refused:
            return path, seconds
        for ident in refused:
            rows[ident] = missions.row(ident)
    raise SystemExit(f"N={n}: some missions still refused after 10 attempts")


def count_pairs(out: Path, n: int, pairwise_limit: int) -> tuple[int, int | None, float]:
    files = intent_files(out)
    t0 = time.perf_counter()
    found = intent_pairs(files)
    seconds = time.perf_counter() - t0
    pairwise = None
    if n <= pairwise_limit:
        slow = pairs_in_conflict(files)
        assert slow == found, f"the two oracles disagree: {sorted(slow ^ found)[:5]}"
        pairwise = len(slow)
    return len(found), pairwise, seconds


def fly(batch_out: Path, where: Path, speedup: float, limit: int) -> tuple[dict[str, Any], list[PairSeparation], int]:
    """fly-batch on a copy of the batch's planned lines (the ``limit`` earliest departures when given)."""
    shutil.rmtree(where, ignore_errors=True)
    where.mkdir(parents=True)
    lines = [d for d in results(batch_out) if "error" not in d]
    lines.sort(key=lambda d: d["depart"])
    if limit:
        lines = lines[:limit]
    (where / "results.jsonl").write_text("".join(json.dumps(d) + "\n" for d in lines))
    command = [sys.executable, "-m", "missionplan", "fly-batch", str(where), "--vehicles", "emulator"]
    command += ["--speedup", f"{speedup:g}", "--quiet"]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        print(f"  fly-batch exit {done.returncode}: {done.stderr.strip()[-600:]}")
    fleet = json.loads((where / "fleet.json").read_text())
    return fleet, separations(tracks(where, [m["id"] for m in fleet["missions"]])), len(lines)


def median(values: Sequence[float]) -> float:
    return statistics.median(values) if values else float("nan")


def print_runs(runs: Sequence[Run]) -> None:
    head = (
        f"{'N':>5s} {'run':18s} {'wall s':>7s} {'before':>6s} {'after':>5s} {'oracle':>6s} {'pairwise':>8s} "
        f"{'none':>5s} {'delay':>5s} {'level':>5s} {'reroute':>7s} {'refused':>7s} {'delay s':>8s} {'extra m':>8s} "
        f"{'in-batch s':>10s}  runs (s)"
    )
    print("\n" + head)
    for r in runs:
        f, kinds = r.figures, r.figures.get("resolutions", {})

        def cell(key: str, width: int, spec: str = "d", d: dict[str, Any] = f) -> str:
            return f"{d[key]:{width}{spec}}" if key in d else f"{'-':>{width}s}"

        pairwise = f"{r.pairwise:8d}" if r.pairwise is not None else f"{'-':>8s}"
        print(
            f"{r.n:5d} {r.label:18s} {median(r.seconds):7.1f} {cell('conflicting_pairs_before', 6)} "
            f"{cell('conflicting_pairs_after', 5)} {r.oracle if r.oracle is not None else '-':>6} {pairwise} "
            + " ".join(cell(k, w, d=kinds) for k, w in (("none", 5), ("delay", 5), ("level", 5), ("reroute", 7)))
            + f" {cell('refused', 7, d=kinds)} {cell('total_delay_s', 8, '.0f')} {cell('extra_length_m', 8, '.1f')}"
            f" {cell('seconds', 10, '.1f')}  " + " ".join(f"{s:.1f}" for s in r.seconds)
        )
    print(
        "  wall s: the whole command in a fresh process (median of the runs); in-batch s: deconflict.json's own\n"
        "  seconds (first wave + decisions); before/after: deconflict.json's conflicting pairs; oracle: the\n"
        "  independent check's pairs on OUT/intents (as asked: the plain batch's intents, at each depart_after)"
    )


def print_flight(label: str, fleet: dict[str, Any], pairs: Sequence[PairSeparation], flown: int, total: int) -> None:
    rates = [m["sim_rate"] for m in fleet["missions"] if m["sim_rate"] is not None]
    landed = sum(m["landed"] for m in fleet["missions"])
    bad = breaching(pairs)
    instants = sum(p.breaches for p in bad)
    print(
        f"\n{label}: {flown} of {total} missions flown, {landed} landed, wall {fleet['wall_seconds']:.0f} s at "
        f"--speedup {fleet['speedup']:g}; sim_rate min {min(rates, default=float('nan')):.3f} median "
        f"{median(rates):.3f}; {len(pairs)} pairs airborne together"
    )
    if not pairs:
        return
    h = min(pairs, key=lambda p: p.horizontal_m)
    v = min(pairs, key=lambda p: p.vertical_m)
    d = min(pairs, key=lambda p: p.three_d_m)
    print(
        f"  smallest separation: horizontal {h.horizontal_m:.2f} m ({h.a}-{h.b}), vertical {v.vertical_m:.2f} m "
        f"({v.a}-{v.b}), 3-D {d.three_d_m:.2f} m ({d.a}-{d.b})"
    )
    within = [p for p in pairs if p.worst_t == p.worst_t]  # pairs that were ever within the vertical promise
    if within:
        w = min(within, key=lambda p: p.horizontal_m if p.breaches else float("inf"))
        print(f"  pairs ever within {PROMISE.vertical_m:g} m vertically: {len(within)}")
        if w.breaches:
            print(f"  the closest breach: {w.a}-{w.b} at t = {w.worst_t:.1f} s")
    print(
        f"  the promise (horizontal >= {PROMISE.horizontal_m:g} m or vertical >= {PROMISE.vertical_m:g} m at every "
        f"instant both are airborne): {len(bad)} pairs break it, at {instants} grid instants"
        + (": " + ", ".join(f"{p.a}-{p.b}" for p in bad[:8]) if bad else "")
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--missions", type=int, nargs="+", default=[100, 1000])
    ap.add_argument("--engines", nargs="+", default=["local", "dask"], choices=["local", "dask"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1, help="deconflicted runs per engine (medians printed)")
    ap.add_argument("--depart", default=DEPART)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--fly-limit", type=int, default=0, help="fly only the M earliest departures (0: all)")
    ap.add_argument("--no-fly", action="store_true")
    ap.add_argument("--no-control", action="store_true", help="do not fly the batch as asked")
    ap.add_argument("--pairwise-limit", type=int, default=100, help="also run the pairwise oracle up to this N")
    args = ap.parse_args()

    print(f"Boston ({BOSTON.name}), {os.cpu_count()} CPUs, --workers {args.workers}, depart {args.depart}")
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    runs: list[Run] = []
    for n in args.missions:
        path, seconds = requests_for(n, args)
        folder = path.parent
        asked = Run("as asked, local", n, [seconds])
        asked.oracle, asked.pairwise, oracle_s = count_pairs(folder / "asked", n, args.pairwise_limit)
        print(f"  N={n}: as asked, the oracle finds {asked.oracle} conflicting pairs ({oracle_s:.1f} s)", flush=True)
        runs.append(asked)
        for engine in args.engines:
            run = Run(f"--deconflict {engine}", n)
            out = folder / f"deconflicted-{engine}"
            for _ in range(args.repeats):
                run.seconds.append(batch(path, out, engine, args.workers, args.depart, "--deconflict"))
            run.figures = json.loads((out / "deconflict.json").read_text())
            run.figures.pop("conflicts_as_asked", None)
            run.figures["refused"] = run.figures["resolutions"].get("refused", 0)
            run.oracle, run.pairwise, oracle_s = count_pairs(out, n, args.pairwise_limit)
            print(
                f"  N={n}: --deconflict {engine}: {median(run.seconds):.1f} s, "
                f"{run.figures['conflicting_pairs_before']} -> {run.figures['conflicting_pairs_after']} pairs, "
                f"the oracle {run.oracle} ({oracle_s:.1f} s)",
                flush=True,
            )
            runs.append(run)
    print("load average after:  {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    print_runs(runs)
    (OUT / "runs.json").write_text(json.dumps([r.__dict__ for r in runs], indent=1) + "\n")

    if args.no_fly:
        return
    n = min(args.missions)
    folder = OUT / f"n{n}"
    deconflicted = folder / f"deconflicted-{args.engines[0]}"
    total = len([d for d in results(deconflicted) if "error" not in d])
    fleet, pairs, flown = fly(deconflicted, folder / "flown-deconflicted", args.speedup, args.fly_limit)
    print_flight(f"N={n} deconflicted, flown together on emulators", fleet, pairs, flown, total)
    if not args.no_control:
        fleet, pairs, flown = fly(folder / "asked", folder / "flown-asked", args.speedup, args.fly_limit)
        print_flight(f"N={n} as asked (the negative control), flown together", fleet, pairs, flown, n)


if __name__ == "__main__":
    main()

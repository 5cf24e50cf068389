"""``missionplan fly-batch``: a real batch of two crossing missions flown at once on emulators.

The batch is planned by ``missionplan batch`` over the example city: the example's start→goal, and a
mission whose start and goal lie on either side of the first route's middle, timed (its lower start
altitude: a shorter climb) to reach the crossing when the first does. The oracle is the test's own:
the tracks read back from OUT/tracks/*.csv, projected with pyproj (``points_en``), interpolated with
numpy onto one time grid, the smallest distance over the times both are airborne.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.helpers import cli, points_en

ROOT = Path(__file__).resolve().parents[1]
CITY = str(ROOT / "examples" / "city.geojson")
SPEEDUP = "10"
AIRBORNE_M = 1.0
GRID_S = 0.02  # the oracle's time step, batch seconds
# the example's route, and one across its middle (from the north-west to the south-east); each
# autopilot corners its own way (sitl.cornering): PX4 slows more at the second route's corners, so there
# the first climbs higher to reach the crossing as late
A = {"id": "a", "start": "47.3754249,8.5395284,{alt}", "goal": "47.3761984,8.5410379,{alt}"}
B = {"id": "b", "start": "47.3764521,8.5396131,5", "goal": "47.3755202,8.5408552,5"}
FIRST_ALT = {"ardupilot": 12, "px4": 18}


def crossing(autopilot: str = "ardupilot") -> list[dict[str, str]]:
    a = {k: v.format(alt=FIRST_ALT[autopilot]) for k, v in A.items()}
    return [a, dict(B)]


CROSSING = crossing()


def write_requests(path: Path, rows: list[dict[str, str]]) -> str:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return str(path)


def plan_batch(tmp: Path, rows: list[dict[str, str]]) -> Path:
    """``missionplan batch`` over the example city; its --out directory."""
    requests = write_requests(tmp / "requests.jsonl", rows)
    done = cli("batch", "--geojson", CITY, "--requests", requests, "--out", str(tmp / "batch"), "--workers", "1")
    assert done.returncode == 0, done.stderr
    return tmp / "batch"


@pytest.fixture(scope="module")
def batches(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each autopilot's crossing, planned once for the module."""
    return {k: plan_batch(tmp_path_factory.mktemp(f"fleet-{k}"), crossing(k)) for k in FIRST_ALT}


@pytest.fixture
def batch(batches: dict[str, Path]) -> Path:
    return batches["ardupilot"]


def fly(batch: Path, out: Path, *options: str) -> tuple[dict[str, Any], str]:
    """fly-batch on a copy of the batch; fleet.json and the summary line."""
    out.mkdir()
    shutil.copy(batch / "results.jsonl", out / "results.jsonl")
    done = cli("fly-batch", str(out), "--speedup", SPEEDUP, *options)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "fleet.json").read_text()), done.stdout


def docs(batch: Path) -> dict[str, dict[str, Any]]:
    lines = [json.loads(line) for line in (batch / "results.jsonl").read_text().splitlines()]
    return {d["id"]: d for d in lines}


def track(out: Path, ident: str) -> np.ndarray:  # type: ignore[type-arg]
    """(t, lat, lon, alt_rel, alt_amsl) rows of OUT/tracks/ID.csv."""
    with open(out / "tracks" / f"{ident}.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows, f"{ident}: empty track"
    keys = ("t_s", "lat", "lon", "alt_rel_m", "alt_amsl_m")
    return np.array([[float(r[k]) for k in keys] for r in rows])


def min_separation(a: np.ndarray, b: np.ndarray, lat0: float, lon0: float) -> float:  # type: ignore[type-arg]
    """The smallest 3-D distance at one instant while both are airborne (inf: never together)."""
    a, b = (t[(t[:, 3] > AIRBORNE_M)] for t in (a, b))
    lo, hi = max(a[0, 0], b[0, 0]), min(a[-1, 0], b[-1, 0])
    if lo > hi:
        return float("inf")
    grid = np.arange(lo, hi + GRID_S / 2, GRID_S)
    pa, pb = (np.column_stack([points_en(t[:, 1], t[:, 2], lat0, lon0), t[:, 4]]) for t in (a, b))  # east, north, AMSL
    ia = np.column_stack([np.interp(grid, a[:, 0], pa[:, k]) for k in range(3)])
    ib = np.column_stack([np.interp(grid, b[:, 0], pb[:, k]) for k in range(3)])
    return float(np.linalg.norm(ia - ib, axis=1).min())


def landed_at_goal(out: Path, doc: dict[str, Any]) -> None:
    t = track(out, doc["id"])
    goal = doc["waypoints"][-1]
    origin = doc["frame"]["origin"]
    end = points_en([t[-1, 1], goal["lat"]], [t[-1, 2], goal["lon"]], origin["lat"], origin["lon"])
    miss = float(np.linalg.norm(end[0] - end[1]))
    assert miss < 1.5, f"{doc['id']} ended {miss:.2f} m from its goal"
    assert abs(t[-1, 3]) < 0.3, f"{doc['id']} ended {t[-1, 3]:.2f} m above home"
    assert t[:, 3].max() > 5.0, f"{doc['id']} never flew"


def first_airborne(out: Path, ident: str) -> float:
    t = track(out, ident)
    return float(t[t[:, 3] > AIRBORNE_M][0, 0])


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_flown_together_the_crossing_missions_come_close(
    batches: dict[str, Path], tmp_path: Path, autopilot: str
) -> None:
    batch = batches[autopilot]
    fleet, summary = fly(batch, tmp_path / "out", "--autopilot", autopilot)
    out = tmp_path / "out"
    by_id = docs(batch)
    origin = by_id["a"]["frame"]["origin"]
    oracle = min_separation(track(out, "a"), track(out, "b"), origin["lat"], origin["lon"])
    assert oracle < 5.0, f"the negative control: they passed {oracle:.2f} m apart"
    assert fleet["all_landed"], fleet
    assert abs(fleet["separation"]["3d"]["metres"] - oracle) < 0.5, (fleet["separation"], oracle)
    assert [m["depart_s"] for m in fleet["missions"]] == [0.0, 0.0]
    for doc in by_id.values():
        landed_at_goal(out, doc)
    assert "2/2 landed" in summary


def test_staggered_they_stay_apart_on_one_clock(batch: Path, tmp_path: Path) -> None:
    stagger = 15.0  # b departs when a is a third of the way: they fly together, but not at the crossing
    fleet, _ = fly(batch, tmp_path / "out", "--stagger", str(stagger))
    out = tmp_path / "out"
    by_id = docs(batch)
    origin = by_id["a"]["frame"]["origin"]
    oracle = min_separation(track(out, "a"), track(out, "b"), origin["lat"], origin["lon"])
    assert np.isfinite(oracle), "the two were never airborne together"
    assert oracle > 20.0, f"staggered by {stagger:g} s they still passed {oracle:.2f} m apart"
    assert abs(fleet["separation"]["3d"]["metres"] - oracle) < 0.5, (fleet["separation"], oracle)
    assert [m["depart_s"] for m in fleet["missions"]] == [0.0, stagger]
    lag = first_airborne(out, "b") - first_airborne(out, "a")
    assert abs(lag - stagger) < 2.0, f"b took off {lag:.2f} s after a, not {stagger:g}"
    for doc in by_id.values():
        landed_at_goal(out, doc)


def test_staggered_past_the_first_flight_they_never_meet(batch: Path, tmp_path: Path) -> None:
    stagger = 60.0  # the first flies about 50 s
    fleet, summary = fly(batch, tmp_path / "out", "--stagger", f"{stagger:g}")
    a, b = fleet["missions"]
    assert a["landed_s"] < b["started_s"], (a, b)
    out = tmp_path / "out"
    origin = docs(batch)["a"]["frame"]["origin"]
    oracle = min_separation(track(out, "a"), track(out, "b"), origin["lat"], origin["lon"])
    assert oracle == float("inf") and fleet["separation"]["3d"] is None, (oracle, fleet["separation"])
    assert "no two vehicles airborne together" in summary


def test_errors_are_one_line(tmp_path: Path) -> None:
    done = cli("fly-batch", str(tmp_path))
    assert done.returncode == 2 and "no " in done.stderr and "Traceback" not in done.stderr
    (tmp_path / "results.jsonl").write_text(json.dumps({"id": "x", "error": "no path", "exit_code": 3}) + "\n")
    done = cli("fly-batch", str(tmp_path), "--quiet")
    assert done.returncode == 2 and "no planned mission" in done.stderr


def test_departure_times_from_the_batch() -> None:
    from missionplan.errors import BadInput
    from missionplan.workflow.fleet import departure_offsets

    docs_ = [{"id": "a", "depart": "2030-01-01T10:00:30Z"}, {"id": "b", "depart": "2030-01-01T10:00:00+00:00"}]
    assert departure_offsets(docs_) == [30.0, 0.0]
    assert departure_offsets([{"id": "a"}, {"id": "b"}, {"id": "c"}], 7.0) == [0.0, 7.0, 14.0]
    assert departure_offsets(docs_, 5.0) == [0.0, 5.0], "--stagger sets the lines' own times aside"
    with pytest.raises(BadInput):
        departure_offsets([{"id": "a", "depart": "soon"}])

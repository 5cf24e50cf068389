"""``missionplan fly-batch --vehicles ardupilot-sitl``: the crossing of ``test_fleet`` on real ArduCopter,
and five missions deconflicted by ``missionplan batch --deconflict`` flown together there.

Three missions (the example's route, the one across its middle, and the example's again), each on its
own ArduCopter SITL instance (1..3, started by the CLI at the mission's home), staggered: the oracle
(``test_fleet.min_separation``, on the tracks read back from OUT/tracks/*.csv) keeps them over 20 m
apart. Skips, and says why, where there is no ArduPilot SITL build (``sitl.launch.find_build``).
"""

from __future__ import annotations

import json
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest

from sitl.launch import find_build, missing_build
from tests.helpers import cli, points_en
from tests.test_fleet import CITY, CROSSING, docs, min_separation, track, write_requests

SPEEDUP = "5"  # sitl.launch's: stable on two busy cores
STAGGER_S = 45.0  # seconds of flight between departures: b crosses a's route once a has passed


def test_staggered_fleet_on_real_arducopter_keeps_apart(tmp_path: Path) -> None:
    if find_build("ardupilot") is None:
        pytest.skip(missing_build("ardupilot"))
    rows = [*CROSSING, {**CROSSING[0], "id": "c"}]
    requests = write_requests(tmp_path / "requests.jsonl", rows)
    out = tmp_path / "batch"
    done = cli("batch", "--geojson", CITY, "--requests", requests, "--out", str(out), "--workers", "1")
    assert done.returncode == 0, done.stderr
    done = cli(
        "fly-batch",
        str(out),
        "--vehicles",
        "ardupilot-sitl",
        "--speedup",
        SPEEDUP,
        "--stagger",
        str(STAGGER_S),
        "--timeout",
        "400",
        "--connect-timeout",
        "60",
    )
    assert done.returncode == 0, done.stderr[-2000:]
    fleet = json.loads((out / "fleet.json").read_text())
    by_id = docs(out)
    origin = by_id["a"]["frame"]["origin"]
    tracks = {ident: track(out, ident) for ident in by_id}
    oracle = {
        (i, j): min_separation(tracks[i], tracks[j], origin["lat"], origin["lon"])
        for i, j in combinations(sorted(tracks), 2)
    }
    closest = min(oracle.values())
    for m in fleet["missions"]:
        print(
            f"[real-sitl] fleet {m['id']}: depart {m['depart_s']:.0f} s, airborne at {m['took_off_s']} s, "
            f"landed at {m['landed_s']} s ({m['duration_s']} s), sim rate {m['sim_rate']}, {m['samples']} samples"
        )
    sep = fleet["separation"]
    print(
        f"[real-sitl] fleet separation: oracle {closest:.2f} m "
        f"({', '.join(f'{i}-{j} {d:.1f}' for (i, j), d in oracle.items())}); fleet.json 3-D "
        f"{sep['3d']['metres'] if sep['3d'] else None} m, horizontal "
        f"{sep['horizontal']['metres'] if sep['horizontal'] else None} m"
    )
    assert fleet["all_landed"], fleet["missions"]
    assert closest > 20.0, f"staggered by {STAGGER_S:g} s two vehicles passed {closest:.2f} m apart"
    if sep["3d"] is not None:
        assert abs(sep["3d"]["metres"] - closest) < 0.5, (sep, oracle)
    for ident, doc in by_id.items():
        t = tracks[ident]
        goal = doc["waypoints"][-1]
        end = points_en([t[-1, 1], goal["lat"]], [t[-1, 2], goal["lon"]], origin["lat"], origin["lon"])
        assert float(np.linalg.norm(end[0] - end[1])) < 3.0, f"{ident} did not land at its goal"
        assert t[:, 3].max() > 5.0 and t[-1, 3] < 0.5, f"{ident}: did not fly, or did not land"


# five missions over the example city, all asked to depart at once: the crossing, each of its two
# routes flown the other way (head-on), and the example's route two levels higher
FIVE = [
    *CROSSING,
    {"id": "c", "start": CROSSING[0]["goal"], "goal": CROSSING[0]["start"]},
    {"id": "d", "start": CROSSING[1]["goal"], "goal": CROSSING[1]["start"]},
    {
        "id": "e",
        "start": CROSSING[0]["start"].rsplit(",", 1)[0] + ",30",
        "goal": CROSSING[0]["goal"].rsplit(",", 1)[0] + ",30",
    },
]
LATERAL_M, VERTICAL_M = 7.5, 2.5  # the intents' buffers at the default clearance (traffic.intents.intent_of)
STRAY_M, STRAY_UP_M = 1.5, 1.0  # what a vehicle may stray from its track: the plan's tracking margin


def promise_broken(a: np.ndarray, b: np.ndarray, lat0: float, lon0: float) -> tuple[float, float, int]:  # type: ignore[type-arg]
    """Over the instants both are airborne: the smallest horizontal and vertical distances, and how many
    instants are closer than the buffers promise in both (2 (L - s) across and 2 (V - s_v) up)."""
    a, b = (t[(t[:, 3] > 1.0)] for t in (a, b))
    lo, hi = max(a[0, 0], b[0, 0]), min(a[-1, 0], b[-1, 0])
    if lo > hi:
        return float("inf"), float("inf"), 0
    grid = np.arange(lo, hi, 0.05)
    pa, pb = (np.column_stack([points_en(t[:, 1], t[:, 2], lat0, lon0), t[:, 4]]) for t in (a, b))
    ia = np.column_stack([np.interp(grid, a[:, 0], pa[:, k]) for k in range(3)])
    ib = np.column_stack([np.interp(grid, b[:, 0], pb[:, k]) for k in range(3)])
    across = np.hypot(*(ia[:, :2] - ib[:, :2]).T)
    up = np.abs(ia[:, 2] - ib[:, 2])
    broken = (across < 2 * (LATERAL_M - STRAY_M)) & (up < 2 * (VERTICAL_M - STRAY_UP_M))
    return float(across.min()), float(up.min()), int(broken.sum())


def test_five_deconflicted_missions_fly_together_on_real_arducopter_keeping_the_buffers(tmp_path: Path) -> None:
    if find_build("ardupilot") is None:
        pytest.skip(missing_build("ardupilot"))
    requests = write_requests(tmp_path / "requests.jsonl", FIVE)
    out = tmp_path / "batch"
    common = ["--geojson", CITY, "--requests", requests, "--out", str(out), "--workers", "1"]
    done = cli("batch", *common, "--depart", "2027-03-01T10:00:00Z", "--deconflict")
    assert done.returncode == 0, done.stderr
    figures = json.loads((out / "deconflict.json").read_text())
    assert figures["conflicting_pairs_before"] >= 2 and figures["conflicting_pairs_after"] == 0, figures
    flags = ["--vehicles", "ardupilot-sitl", "--speedup", SPEEDUP, "--timeout", "600", "--connect-timeout", "60"]
    done = cli("fly-batch", str(out), *flags)
    assert done.returncode == 0, done.stderr[-2000:]
    fleet = json.loads((out / "fleet.json").read_text())
    by_id = docs(out)
    origin = by_id["a"]["frame"]["origin"]
    tracks = {ident: track(out, ident) for ident in by_id}
    judged = {
        (i, j): promise_broken(tracks[i], tracks[j], origin["lat"], origin["lon"])
        for i, j in combinations(sorted(tracks), 2)
    }
    for m in fleet["missions"]:
        line = by_id[m["id"]]
        print(
            f"[real-sitl] deconflicted fleet {m['id']}: {line['deconfliction']['resolution']}, "
            f"depart {m['depart_s']:.0f} s, landed at {m['landed_s']} s, sim rate {m['sim_rate']}"
        )
    print(
        f"[real-sitl] deconflicted fleet: {figures['conflicting_pairs_before']} conflicting pairs as asked, "
        f"{figures['resolutions']}; closest pairs: "
        + ", ".join(f"{i}-{j} {h:.1f} m across / {v:.1f} m up" for (i, j), (h, v, _) in judged.items())
    )
    assert fleet["all_landed"], fleet["missions"]
    assert all(abs(m["sim_rate"] - 1.0) < 0.05 for m in fleet["missions"]), "every SITL kept the batch's clock"
    assert not {k: v for k, v in judged.items() if v[2]}, "a pair came closer than the intents' buffers promise"

"""``missionplan fly-batch --vehicles ardupilot-sitl``: the crossing of ``test_fleet`` on real ArduCopter.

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

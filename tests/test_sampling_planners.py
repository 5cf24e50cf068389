"""RRT* and PSO through the same pipeline: verified clearance, seeds, and their failure modes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import missionplan
from geo import VoxelMap
from missionplan.planners import PSO, RRTStar
from tests.helpers import check_flyable, city_file, cli, cli_process, collection, feature, square

# RRT* runs end on their iteration count, never on the clock, so the outcome does not depend on
# the machine: the time budget is far beyond what the iterations take (well under a second here)
NEVER_THE_LIMIT_S = 600.0
FAST = {"max_iter": 2000, "time_budget": NEVER_THE_LIMIT_S}


@pytest.mark.parametrize("algo", ["rrtstar", "pso"])
def test_example_city_paths_keep_the_safety_distance(example_city: Path, algo: str) -> None:
    for seed in (0, 1):
        result = missionplan.plan(example_city, algo=algo, seed=seed, **FAST)
        check_flyable(example_city, result)
        assert result.algorithm == algo


@pytest.mark.parametrize("algo", ["rrtstar", "pso"])
def test_real_cities(boston: Path, busan: Path, algo: str) -> None:
    b = missionplan.plan(
        boston, (42.361666, -71.0640138, 10.0), (42.3612796, -71.0656314, 20.0), algo=algo, seed=2, **FAST
    )
    check_flyable(boston, b)
    k = missionplan.plan(
        busan, (35.1364934, 129.101345, 10.0), (35.1376841, 129.1018536, 20.0), algo=algo, seed=2, **FAST
    )
    check_flyable(busan, k)


def test_seeds_reproduce(example_city: Path) -> None:
    # with an iteration budget (not a time budget) a seeded RRT* run repeats exactly
    runs = [
        missionplan.plan(example_city, algo="rrtstar", seed=5, max_iter=3000, time_budget=NEVER_THE_LIMIT_S)
        for _ in range(2)
    ]
    assert np.array_equal(runs[0].waypoints, runs[1].waypoints)
    assert runs[0].planner_stats["iterations"] == 3000
    other = missionplan.plan(example_city, algo="rrtstar", seed=6, max_iter=3000, time_budget=NEVER_THE_LIMIT_S)
    assert not np.array_equal(runs[0].raw_path, other.raw_path)
    swarms = [missionplan.plan(example_city, algo="pso", seed=5) for _ in range(2)]
    assert np.array_equal(swarms[0].waypoints, swarms[1].waypoints)


def test_no_feasible_path_is_said_not_returned(tmp_path: Path) -> None:
    lon, lat = 8.54, 47.37
    outer, hole = square(lon, lat, 0.001), square(lon + 0.0003, lat + 0.0003, 0.0004)[::-1]
    path = city_file(
        tmp_path,
        collection(
            feature({"type": "Polygon", "coordinates": [outer, hole]}, height=200),
            feature({"type": "Point", "coordinates": [lon - 0.0003, lat - 0.0003]}, role="start"),
            feature({"type": "Point", "coordinates": [lon + 0.0005, lat + 0.0005]}, role="goal", alt=20),
        ),
    )
    with pytest.raises(missionplan.NoPath, match="no feasible path: PSO's best particle still collides"):
        missionplan.plan(path, algo="pso", iterations=50)
    with pytest.raises(missionplan.NoPath, match="RRT\\* found no path in 2,000 iterations"):
        missionplan.plan(path, algo="rrtstar", **FAST)
    proc = cli("--geojson", path, "--algo", "pso", "--iterations", "30")
    assert proc.returncode == 3 and "no feasible path" in proc.stderr and "Traceback" not in proc.stderr


def wall_map() -> VoxelMap:
    space = VoxelMap.empty((40, 20, 10), np.zeros(3), 1.0, 1.0, 0.0, 10.0)
    space.block(20, 21, 0, 15, 0, 10)  # a wall with a gap at y >= 15
    return space


def test_pso_fitness_prices_collisions_above_any_detour() -> None:
    space = wall_map()
    s, g = np.array([5.5, 5.5, 5.5]), np.array([35.5, 5.5, 5.5])
    pso = PSO(waypoints=1)
    through = pso.fitness(space, s, g, np.array([[20.5, 5.5, 5.5]]))[0]
    around = pso.fitness(space, s, g, np.array([[20.5, 17.5, 5.5]]))[0]
    assert around < through
    assert space.segments_blocked(s, g)[0] == pytest.approx(1.0)
    assert space.segments_reach(s, g)[0] == pytest.approx(14.5 / 30)


def test_rrtstar_edges_are_checked_as_segments() -> None:
    space = wall_map()
    s, g = np.array([5.5, 5.5, 5.5]), np.array([35.5, 5.5, 5.5])
    out = RRTStar(seed=1, max_iter=3000, time_budget=NEVER_THE_LIMIT_S, step=6.0).solve(space, s, g, None)
    assert out.stats["iterations"] == 3000
    assert space.path_free(out.path)
    assert out.path[:, 1].max() >= 15.0, "it went round the wall, through the gap"


def test_scenario_and_compare_commands_end_to_end(tmp_path: Path) -> None:
    city = tmp_path / "e.geojson"
    proc = cli("scenario", "e", "--seed", "1", "-o", str(city))
    assert proc.returncode == 0 and "--max-range 400" in proc.stderr
    doc = json.loads(city.read_text())
    assert doc["missionplan"]["scenario"] == "e" and doc["missionplan"]["max_range"] == 400
    assert sorted(f["properties"].get("role") for f in doc["features"] if f["geometry"]["type"] == "Point") == [
        "goal",
        "start",
    ]
    assert cli("--geojson", str(city), "--max-range", "400", "--quiet").returncode == 0

    out = tmp_path / "study"
    # the README's study command, in a fresh interpreter (its worker processes start from one)
    proc = cli_process(
        "compare",
        "--scenarios",
        "a,c",
        "--algos",
        "astar,pso",
        "--seeds",
        "2",
        "--out",
        str(out),
        "--workers",
        "2",
        "--iterations",
        "40",
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "the paper's claims" in proc.stdout
    summary = json.loads((out / "results.json").read_text())["summary"]
    assert {(e["scenario"], e["algo"]) for e in summary} == {("a", "astar"), ("a", "pso"), ("c", "astar"), ("c", "pso")}
    assert all(e["success_rate"] == 1.0 and e["min_clearance_m"] >= 1.0 for e in summary)
    for name in ("runs.csv", "summary.csv", "comparison.md", "metrics.png", "paths_a.png", "paths_c.png"):
        assert (out / name).stat().st_size > 100, name
    # the verdict on the paper's PSO-vs-A* turning claim (about 70 % lower) follows from our own numbers
    # (the mean over the scenarios where A* turns at all, of how much lower PSO's sum is)
    turns = {(e["scenario"], e["algo"]): e["turn_sum_rad"] for e in summary}
    lower = [(turns[sc, "astar"] - turns[sc, "pso"]) / turns[sc, "astar"] for sc in "ac" if turns[sc, "astar"] > 0]
    if lower:
        ours = float(np.mean(lower))
        verdict = "not reproduced" if ours <= 0 else "reproduced" if 0.35 <= ours <= 1.05 else "direction only"
        shown = f"{ours:.0%}"
    else:
        verdict, shown = "not measured", "n/a"
    line = f"PSO turning-angle sum below A*'s, after the shared pruning: about 70%: ours {shown} → "
    assert f"- {line}**{verdict}**" in (out / "comparison.md").read_text().splitlines()
    assert f"- {line}{verdict}" in proc.stdout.splitlines()


def test_all_six_scenarios_give_usable_missions() -> None:
    from missionplan.study.scenarios import SCENARIOS, scenario_city

    for key, sc in SCENARIOS.items():
        result = missionplan.plan(scenario_city(key, 0), max_range=sc.max_range)
        assert result.ok, (key, result.violations)  # usable: every constraint met, the range included
        assert result.metrics.min_clearance_m >= 1.0
        straight = float(np.linalg.norm(result.goal - result.start))
        assert abs(straight - np.hypot(sc.travel_m, sc.goal_alt - sc.start_alt)) < 0.15 * sc.travel_m
        assert result.start[2] == sc.start_alt and result.goal[2] == sc.goal_alt

"""No leg shorter than the acceptance radius, unless the path needs it (missionplan.planning.short_legs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from geo import Buildings, Region, build_voxel_map
from missionplan import plan
from missionplan.planning.constraints import Limits
from missionplan.planning.short_legs import map_and_clearance, merge_short_legs
from tests.helpers import check_flyable, cli_process, sampled_clearance

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "city.geojson"
CLEARANCE = 2.5  # the default safety distance and tracking margin
JOG = 2.8  # under a 3 m acceptance radius
LIMITS = Limits(30.0, 500.0, 2.0, 120.0, CLEARANCE)


def _prisms(boxes: list[tuple[float, float, float, float]], top: float = 30.0) -> Buildings:
    n = len(boxes)
    footprints = np.array([shapely.box(*b) for b in boxes], dtype=object)
    return Buildings(footprints, np.zeros(n), np.full(n, top), np.arange(n, dtype=np.int64), [None] * n)


def _legs(path: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(path, axis=0), axis=1)


@pytest.fixture(scope="module")
def example() -> object:
    return plan(EXAMPLE, algo="astar")


def test_the_examples_plan_has_no_leg_under_the_acceptance_radius(example) -> None:  # type: ignore[no-untyped-def]
    legs = _legs(example.waypoints)
    listed = {s.leg for s in example.short_legs}
    assert all(length >= 2.0 or i in listed for i, length in enumerate(legs)), legs
    assert all(s.reason for s in example.short_legs)
    # before the fix: a 0.21 m leg between waypoints at (92.6, 78.8) and (92.8, 78.9)
    assert example.merged_legs >= 1 and not example.short_legs
    assert legs.min() >= 2.0
    check_flyable(EXAMPLE, example)  # against the original polygons, by the independent oracle


def test_a_shorter_leg_is_what_the_plan_would_have_without_the_rule(example) -> None:  # type: ignore[no-untyped-def]
    # the rule does the work: with it off, the planner's own path keeps its sub-metre leg
    unmerged = plan(EXAMPLE, algo="astar", min_leg=0.0)
    assert _legs(unmerged.waypoints).min() < 1.0
    assert len(example.waypoints) < len(unmerged.waypoints)
    assert example.metrics.path_length_m == pytest.approx(unmerged.metrics.path_length_m, abs=0.05)


def test_the_acceptance_radius_option_sets_the_shortest_leg(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    done = cli_process("--geojson", str(EXAMPLE), "--algo", "astar", "--acceptance-radius", "5", "--json", str(out))
    assert done.returncode == 0, done.stderr
    doc = json.loads(out.read_text())
    pts = np.array([[w["e"], w["n"], w["u"]] for w in doc["waypoints"]])
    listed = {s["leg"] for s in doc["short_legs"]}
    assert doc["min_leg_m"] == 5.0
    assert all(length >= 5.0 or i in listed for i, length in enumerate(_legs(pts)))
    assert all(s["reason"] and s["length_m"] < 5.0 for s in doc["short_legs"])


def test_a_round_trip_keeps_its_hold_at_the_goal() -> None:
    result = plan(EXAMPLE, algo="astar", return_home=True, max_range=400)
    assert result.ok, result.violations
    # whether a short leg comes up to merge depends on which of the grid's equally short paths A*
    # returns (test_the_start_the_goal_and_holds_stay_put merges around a hold for certain)
    assert len(result.stops) == 1
    assert np.allclose(result.waypoints[result.stops[0]], result.goal)
    assert _legs(result.waypoints).min() >= 2.0 or result.short_legs


def _jog() -> tuple[Buildings, np.ndarray]:
    """A path through a staggered gap: east along y = 0, a 2.8 m jog north at x = 0, east along y = 2.8.

    The building west of the jog stands 3.5 m north of the first leg, the one east of it 3.5 m south
    of the last: any straighter line through the gap passes them closer than the 2.5 m kept."""
    buildings = _prisms([(-20.0, 3.5, -3.5, 20.0), (3.5, -18.5, 20.0, -0.7)])
    path = np.array([[-30.0, 0.0, 10.0], [0.0, 0.0, 10.0], [0.0, JOG, 10.0], [30.0, JOG, 10.0]])
    return buildings, path


def test_a_merge_that_would_cut_a_building_keeps_the_leg_and_says_why() -> None:
    buildings, path = _jog()
    space = build_voxel_map(buildings, Region(-35.0, -25.0, 35.0, 25.0), 0.5, CLEARANCE, 2.0, 40.0)
    assert space.path_free(path)
    # the case is what it says: each way of merging the jog comes within the clearance (the oracle)
    a, b = path[1], path[2]
    for point in ((a + b) / 2, a, b):
        merged = np.vstack([path[0], point, path[3]])
        assert sampled_clearance(merged, buildings.footprints, buildings.bottoms, buildings.tops) < CLEARANCE

    out = merge_short_legs(path, 3.0, [map_and_clearance(space, buildings, LIMITS)], LIMITS)
    assert out.merged == 0
    assert np.array_equal(out.waypoints, path)
    [kept] = out.kept
    assert kept.leg == 1 and kept.length_m == pytest.approx(JOG)
    assert "map" in kept.reason or "building" in kept.reason, kept.reason
    assert kept.to_dict()["reason"] == kept.reason


def test_the_exact_clearance_alone_refuses_the_merge() -> None:
    # without the map (a check of the exact geometry only) the reason names the building and the figures
    buildings, path = _jog()
    space = build_voxel_map(_prisms([]), Region(-35.0, -25.0, 35.0, 25.0), 0.5, CLEARANCE, 2.0, 40.0)
    [kept] = merge_short_legs(path, 3.0, [map_and_clearance(space, buildings, LIMITS)], LIMITS).kept
    assert "from building #" in kept.reason and "closer than the 2.5 m" in kept.reason, kept.reason


def test_a_short_leg_in_the_open_is_merged_at_its_midpoint() -> None:
    buildings = _prisms([(-5.0, 20.0, 5.0, 30.0)])
    space = build_voxel_map(buildings, Region(-35.0, -25.0, 35.0, 35.0), 0.5, CLEARANCE, 2.0, 40.0)
    path = np.array([[-30.0, 0.0, 10.0], [0.0, 0.0, 10.0], [0.5, 0.4, 10.2], [30.0, 2.0, 10.0]])
    out = merge_short_legs(path, 2.0, [map_and_clearance(space, buildings, LIMITS)], LIMITS)
    assert out.merged == 1 and not out.kept
    assert np.allclose(out.waypoints, [path[0], (path[1] + path[2]) / 2, path[3]])
    assert _legs(out.waypoints).min() >= 2.0


def test_the_start_the_goal_and_holds_stay_put() -> None:
    space = build_voxel_map(_prisms([]), Region(-35.0, -25.0, 35.0, 25.0), 0.5, CLEARANCE, 2.0, 40.0)
    checks = [map_and_clearance(space, _prisms([]), LIMITS)]
    path = np.array([[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [20.0, 5.0, 10.0], [20.5, 5.0, 10.0], [0.0, 10.0, 10.0]])
    out = merge_short_legs(path, 2.0, checks, LIMITS, stops=[3])
    # the leg off the start loses its inner end; the hold at 3 keeps its place and its neighbour goes
    assert np.allclose(out.waypoints, [path[0], path[3], path[4]])
    assert out.stops == [1]
    # a leg between two points that may not move stays, and says so
    tight = np.array([[0.0, 0.0, 10.0], [0.5, 0.0, 10.0]])
    [kept] = merge_short_legs(tight, 2.0, checks, LIMITS).kept
    assert "start, the goal or a hold" in kept.reason


def test_a_merge_that_would_turn_too_sharply_is_refused() -> None:
    # a hairpin: out 20 m, a 1 m step aside, back 20 m; merging the step would leave a 0° turn
    space = build_voxel_map(_prisms([]), Region(-5.0, -25.0, 35.0, 25.0), 0.5, CLEARANCE, 2.0, 40.0)
    path = np.array([[0.0, 0.0, 10.0], [20.0, 0.0, 10.0], [20.0, 1.0, 10.0], [0.0, 1.0, 10.0]])
    [kept] = merge_short_legs(path, 2.0, [map_and_clearance(space, _prisms([]), LIMITS)], LIMITS).kept
    assert "interior angle" in kept.reason and "30° limit" in kept.reason, kept.reason

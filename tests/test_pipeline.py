"""End to end through the Python API, on the example and the real cities."""

import time
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import missionplan
from geo import load_city
from missionplan.planning.metrics import path_length
from tests.helpers import (
    ORACLE_SPACING_M,
    assert_keeps_safety_distance,
    check_flyable,
    collection,
    feature,
    sampled_clearance,
    square,
)


def test_the_clearance_oracle_on_known_distances() -> None:
    """The oracle itself, against distances worked out by hand: a 10 m x 10 m block, 20 m tall."""
    block = [shapely.box(0, 0, 10, 10)]
    bottoms, tops = [0.0], [20.0]
    cases = {
        "beside a wall": ([[-5, 13, 10], [15, 13, 10]], 3.0),
        "over the roof": ([[2, 5, 24], [8, 5, 24]], 4.0),
        "past a roof edge": ([[13, -10, 24], [13, 30, 24]], 5.0),  # 3 m out, 4 m up
        "a climb beside a wall": ([[-1, 5, 0], [-1, 5, 30]], 1.0),
        "diagonal past a corner": ([[12, 14, 10], [16, 10, 10]], 3 * np.sqrt(2)),  # nearest at (13, 13)
        "through the block": ([[5, 5, 10], [5, 5, 30]], 0.0),
    }
    for what, (path, expected) in cases.items():
        got = sampled_clearance(np.array(path, float), block, bottoms, tops)
        assert expected <= got + 1e-12 <= expected + ORACLE_SPACING_M / 2 + 1e-12, (what, got)
    floating = sampled_clearance(np.array([[5.0, 5.0, 2.0], [5.0, 5.0, 3.0]]), block, [10.0], [20.0])
    assert floating == pytest.approx(7.0)  # under a lifted block the gap is to its bottom


def test_example_city_plans_a_verified_path(example_city: Path) -> None:
    started = time.perf_counter()
    result = missionplan.plan(example_city)
    elapsed = time.perf_counter() - started
    check_flyable(example_city, result)
    assert 0 < result.metrics.planning_time_s <= elapsed  # the planner's time, a part of the whole
    assert result.metrics.waypoint_count >= 3, "the example is meant to need turns"
    assert result.metrics.path_length_m == pytest.approx(path_length(result.waypoints))
    assert result.planner_stats["grid_path_cost_m"] >= result.metrics.path_length_m - 1e-6
    assert result.map_info.resolution == 1.0 and result.map_info.resolution_chosen


@pytest.mark.parametrize(
    ("start", "goal"),
    [
        ((42.361666, -71.0640138, 10.0), (42.3612796, -71.0656314, 20.0)),
        ((42.3551396, -71.0599947, 10.0), (42.3563636, -71.0595893, 20.0)),
    ],
)
def test_boston_overture_heights(boston: Path, start: tuple, goal: tuple) -> None:
    result = missionplan.plan(boston, start, goal)
    check_flyable(boston, result)
    assert result.metrics.turn_count >= 2


@pytest.mark.parametrize(
    ("start", "goal"),
    [
        ((35.1364934, 129.101345, 10.0), (35.1376841, 129.1018536, 20.0)),
        ((35.1394218, 129.1019371, 10.0), (35.1387978, 129.1032724, 20.0)),
    ],
)
def test_busan_osm_level_strings(busan: Path, start: tuple, goal: tuple) -> None:
    result = missionplan.plan(busan, start, goal, meters_per_level=3.0)
    check_flyable(busan, result)
    taller = missionplan.plan(busan, start, goal, meters_per_level=4.0)
    check_flyable(busan, taller)


def test_same_inputs_same_path(example_city: Path) -> None:
    a, b = missionplan.plan(example_city), missionplan.plan(example_city)
    assert np.array_equal(a.waypoints, b.waypoints)


def test_resolution_and_safety_distance_are_honoured(example_city: Path) -> None:
    result = missionplan.plan(example_city, resolution=2.0, safety_distance=2.5)
    check_flyable(example_city, result)
    assert result.map_info.resolution == 2.0 and not result.map_info.resolution_chosen
    assert result.metrics.min_clearance_m >= 2.5


def test_range_too_short_for_the_detour_is_reported_not_bent(example_city: Path) -> None:
    result = missionplan.plan(example_city)
    straight = float(np.linalg.norm(result.goal - result.start))
    limit = (straight + result.metrics.path_length_m) / 2  # the goal is in range, the path is not
    tight = missionplan.plan(example_city, max_range=limit)
    assert not tight.ok
    assert any("flight range" in v for v in tight.violations)
    with pytest.raises(missionplan.Infeasible, match="straight line"):
        missionplan.plan(example_city, max_range=straight - 1)


def test_unknown_parameter_is_a_type_error(example_city: Path) -> None:
    with pytest.raises(TypeError, match="unknown plan parameter"):
        missionplan.plan(example_city, resolutoin=2)


_example = load_city(Path(__file__).resolve().parents[1] / "examples" / "city.geojson")
_lon0, _lat0, _lon1, _lat1 = _example.bbox


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    s=st.tuples(st.floats(_lat0, _lat1), st.floats(_lon0, _lon1), st.floats(3, 60)),
    g=st.tuples(st.floats(_lat0, _lat1), st.floats(_lon0, _lon1), st.floats(3, 60)),
)
def test_property_random_feasible_pairs_keep_the_safety_distance(s: tuple, g: tuple) -> None:
    example = Path(__file__).resolve().parents[1] / "examples" / "city.geojson"
    try:
        result = missionplan.plan(example, s, g)
    except (missionplan.BadInput, missionplan.Infeasible, missionplan.NoPath):
        assume(False)
        return
    assert_keeps_safety_distance(example, result)
    if result.ok:
        check_flyable(example, result)
    else:  # only the range or turn limits may fail; safety never does
        assert not any(v.startswith(("clearance", "map", "altitude")) for v in result.violations)


def test_takeoff_beside_a_low_roof_is_reported(tmp_path: Path) -> None:
    lon, lat = 8.54, 47.37
    shed = feature({"type": "Polygon", "coordinates": [square(lon, lat, 0.0002)]}, height=5)
    # start 0.5 m west of the shed's west wall at 12 m: 7 m from its roof edge, but the climb
    # from the ground passes 0.5 m from its wall
    start = (lat + 0.0001, lon - 0.5 / 75_400, 12.0)
    goal = (lat + 0.0001, lon - 0.0008, 12.0)
    city = collection(shed)
    city["bbox"] = [lon - 0.002, lat - 0.001, lon + 0.001, lat + 0.001]  # the area the data speaks for
    result = missionplan.plan(city, start, goal)
    assert not result.ok
    assert any(v.startswith("takeoff: the climb from the ground at home passes 0.50 m") for v in result.violations)

"""The batched failsafe-RTL check and buildings_in_the_way against a scan of every building per route point.

The references share nothing with the indexed code but the exact kernel (``segment_prism_distance``).
"""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest
import shapely

from geo import Buildings
from geo.clearance import segment_prism_distance
from missionplan.safety.rtl import BLOCK, _fan_pairs, buildings_in_the_way, check_failsafe_rtl, rtl_path
from tests.test_clearance import brute_path_clearance, random_city
from tests.test_voxels import buildings


def brute_route_points(route: np.ndarray, spacing: float) -> np.ndarray:
    out = [route[0]]
    for a, b in pairwise(route):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        out.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
    return np.array(out)


def brute_failsafe_rtl(
    route: np.ndarray, city: Buildings, return_alt: float, safety: float, spacing: float = 5.0
) -> tuple[bool, np.ndarray, float, int, float]:
    """(safe, worst point, worst clearance, building index, needed altitude), one route point at a time."""
    points = brute_route_points(np.asarray(route, float), spacing)
    worst, worst_point, building, needed = math.inf, points[0], -1, 0.0
    for p in points:
        h = max(float(p[2]), return_alt)
        d, b, _ = brute_path_clearance(np.array([p, [p[0], p[1], h], [0, 0, h], [0, 0, 0]]), city)
        if d < worst:
            worst, worst_point, building = d, p, b
        way = shapely.LineString([p[:2], (0, 0)]) if np.hypot(p[0], p[1]) > 1e-6 else shapely.Point(0, 0)
        near = shapely.distance(way, city.footprints) < safety
        if near.any():
            needed = max(needed, float(city.tops[near].max() + safety))
    return worst >= safety, worst_point, worst, building, needed


def brute_buildings_in_the_way(path: np.ndarray, city: Buildings, safety: float) -> list[int]:
    return [
        b
        for b in range(len(city))
        if any(
            segment_prism_distance(a, c, city.footprints[b], float(city.bottoms[b]), float(city.tops[b])) < safety
            for a, c in pairwise(path)
        )
    ]


def assert_same_check(
    route: np.ndarray, city: Buildings, return_alt: float, safety: float = 1.0, spacing: float = 5.0
) -> None:
    got = check_failsafe_rtl(route, city, return_alt, safety, "test", spacing)
    safe, point, clearance, building, needed = brute_failsafe_rtl(route, city, return_alt, safety, spacing)
    assert got.safe == safe
    assert got.worst_clearance_m == clearance
    assert np.array_equal(got.worst_point, point)
    assert got.building == (city.describe(building) if building >= 0 else None)
    assert got.needed_alt_m == needed


def random_route(rng: np.random.Generator, legs: int, reach: float = 120.0) -> np.ndarray:
    """From home (or near it) through random points at 5-70 m, some on whole metres."""
    pts = np.column_stack([rng.uniform(-reach, reach, (legs, 2)), rng.uniform(5, 70, legs)])
    whole = rng.random(legs) < 0.3
    pts[whole] = np.round(pts[whole])
    start = [0.0, 0.0, 10.0] if rng.random() < 0.7 else [*rng.uniform(-30, 30, 2), 10.0]
    return np.vstack([start, pts])


@pytest.mark.parametrize("seed", range(30))
def test_batched_rtl_check_equals_the_scan_per_point(seed: int) -> None:
    rng = np.random.default_rng(seed)
    city = random_city(rng, int(rng.integers(1, 30)))
    route = random_route(rng, int(rng.integers(1, 4)))
    return_alt = float(rng.choice([10.0, 30.0, 45.0, 80.0]))
    assert_same_check(route, city, return_alt, spacing=float(rng.choice([4.0, 10.0])))


@pytest.mark.parametrize("seed", range(6))
def test_many_blocks_of_route_points(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    city = random_city(rng, 40, size=300.0)
    route = random_route(rng, 4, reach=150.0)
    count = len(brute_route_points(route, 2.0))
    assert count > 2 * BLOCK, "the route crosses several blocks"
    assert_same_check(route, city, float(rng.choice([30.0, 65.0])), spacing=2.0)


def test_high_enough_the_closest_return_is_found_in_a_later_block() -> None:
    city = buildings((300, -5, 310, 5, 0, 40), (100, 20, 110, 30, 0, 20), (-30, -30, -26, -26, 0, 12))
    route = np.array([[0.0, 0, 50], [400, 0, 50]])
    got = check_failsafe_rtl(route, city, 50.0, 1.0, "test", spacing=1.0)
    assert got.safe and got.worst_clearance_m == 10.0 and got.building == "building #0"
    assert got.worst_point[0] == 300.0, "the first point over the tower; the points beyond tie with it"
    assert_same_check(route, city, 50.0, spacing=1.0)


def test_a_building_at_home_ties_every_point_and_the_first_wins() -> None:
    city = buildings((3, -2, 6, 2, 0, 60), (500, 500, 510, 510, 0, 10))
    route = np.array([[0.0, 0, 20], [-100, -150, 20], [-200, 0, 25]])
    got = check_failsafe_rtl(route, city, 30.0, 1.0, "test")
    assert got.worst_clearance_m == 3.0 and np.array_equal(got.worst_point, route[0])
    assert_same_check(route, city, 30.0)


def test_lifted_parts_a_return_under_a_bridge() -> None:
    bridge = buildings((40, -10, 50, 10, 20, 30), (-30, 40, -20, 50, 0, 8))
    route = np.array([[0.0, 0, 10], [80, 0, 10], [80, 30, 12]])
    got = check_failsafe_rtl(route, bridge, 15.0, 1.0, "test")
    assert got.safe and got.worst_clearance_m == pytest.approx(5.0)
    assert got.needed_alt_m == 31.0, "the needed altitude ignores the gap under a bridge, to stay on the safe side"
    assert_same_check(route, bridge, 15.0)
    assert_same_check(route, bridge, 25.0)


def test_home_under_a_bridge_the_descent_depends_on_the_height() -> None:
    bridge = buildings((-10, -10, 10, 10, 25, 30), (200, 200, 210, 210, 0, 5))
    route = np.array([[40.0, 0, 10], [40, 40, 21], [0, 40, 12]])  # climbing then sinking, above the return alt
    got = check_failsafe_rtl(route, bridge, 5.0, 1.0, "test", spacing=2.0)
    assert got.worst_clearance_m == pytest.approx(4.0) and got.worst_point[2] == pytest.approx(21.0)
    assert_same_check(route, bridge, 5.0, spacing=2.0)


def test_only_the_way_home_passes_over_the_tower_in_a_later_block() -> None:
    # Points from x = 600 m on fly home over the tower, 5 m above it; the route itself passes
    # 8 m over a roof at x = 50 m, which bounds the later blocks' search to 8 m.
    city = buildings((200, 10, 210, 20, 0, 45), (45, 55, 55, 65, 0, 42))
    route = np.array([[0.0, 60, 50], [800, 60, 50]])
    got = check_failsafe_rtl(route, city, 40.0, 1.0, "test")
    assert got.worst_clearance_m == 5.0 and got.building == "building #0" and got.worst_point[0] == 600.0
    assert_same_check(route, city, 40.0)


def test_the_needed_altitude_past_the_first_batches_of_tall_buildings() -> None:
    # 100 towers stand in the fan's bounding box but off every way home; the answer lies beyond them.
    rng = np.random.default_rng(11)
    corners = rng.uniform(0, 60, (100, 2)) + np.array([0.0, 130.0])
    towers = [(x, y, x + 4, y + 4, 0, float(rng.uniform(70, 90))) for x, y in corners]
    low = [(x, 3, x + 5, 8, 0, float(rng.uniform(10, 40))) for x in np.arange(20, 190, 12.0)]
    city = buildings(*towers, *low)
    route = np.array([[0.0, 0, 30], [200, 0, 30], [200, 200, 30]])
    got = check_failsafe_rtl(route, city, 30.0, 1.0, "test")
    assert got.needed_alt_m == max(b[5] for b in low) + 1.0
    assert_same_check(route, city, 30.0)


def test_no_building_near_and_no_building_at_all() -> None:
    far = buildings((3000, 3000, 3010, 3010, 0, 50))
    route = np.array([[0.0, 0, 30], [100, 50, 30]])
    got = check_failsafe_rtl(route, far, 30.0, 1.0, "test")
    assert got.safe and got.needed_alt_m == 0.0 and got.worst_clearance_m > 4000
    assert_same_check(route, far, 30.0)
    none = check_failsafe_rtl(route, buildings(), 30.0, 1.0, "test")
    assert none.safe and none.building is None and math.isinf(none.worst_clearance_m) and none.needed_alt_m == 0.0
    assert np.array_equal(none.worst_point, route[0])


def test_blind_rtl_through_a_block() -> None:
    block = buildings((15, 10, 35, 40, 0, 30))
    route = np.array([[0.0, 0, 10], [50, 50, 10]])
    got = check_failsafe_rtl(route, block, 15.0, 1.0, "test")
    assert not got.safe and got.worst_clearance_m == 0.0 and got.building == "building #0"
    assert got.needed_alt_m == 31.0
    assert_same_check(route, block, 15.0)


@pytest.mark.parametrize("seed", range(25))
def test_buildings_in_the_way_equals_the_scan(seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    city = random_city(rng, int(rng.integers(0, 30)))
    start = np.array([*rng.uniform(-90, 90, 2), rng.uniform(0, 60)])
    for path in (rtl_path(start, float(rng.uniform(5, 70))), random_route(rng, 3)):
        safety = float(rng.choice([1.0, 3.0]))
        got = buildings_in_the_way(path, city, safety)
        assert got == [
            f"{city.describe(b)}, {city.tops[b]:.0f} m tall" for b in brute_buildings_in_the_way(path, city, safety)
        ]


def test_buildings_in_the_way_none_and_above() -> None:
    block = buildings((15, 10, 35, 40, 0, 30), (60, 60, 70, 70, 0, 10))
    assert buildings_in_the_way(rtl_path(np.array([50.0, 50, 10]), 15.0), block, 1.0) == ["building #0, 30 m tall"]
    assert buildings_in_the_way(rtl_path(np.array([50.0, 50, 10]), 31.5), block, 1.0) == [], "above, 1.5 m clear"
    assert buildings_in_the_way(np.array([[0.0, 0, 5], [-50, -50, 5]]), block, 1.0) == []
    assert buildings_in_the_way(np.array([[0.0, 0, 5]]), block, 1.0) == []


def test_the_fan_holds_every_leg_that_enters_a_box() -> None:
    rng = np.random.default_rng(3)
    xy = np.vstack([rng.uniform(-500, 500, (300, 2)), [[0.0, 0.0], [1e-12, 0.0], [-400.0, 0.0], [-400.0, -0.0]]])
    lo = rng.uniform(-450, 450, (200, 2))
    boxes = np.column_stack([lo, lo + rng.uniform(0.5, 40, (200, 2))])
    boxes[:3] = [[-2, -2, 2, 2], [-500, -1, -300, 1], [0.5, -0.1, 3, 0.1]]  # at home, across -x, just off it
    # legs that end just inside a box, at its side facing home
    near_side = np.column_stack(
        [np.clip(0.0, boxes[3:40, 0], boxes[3:40, 2]), np.clip(0.0, boxes[3:40, 1], boxes[3:40, 3])]
    )
    xy = np.vstack([xy, near_side + 1e-7 * np.sign(boxes[3:40, :2] + boxes[3:40, 2:])])
    line, box = _fan_pairs(xy, boxes)
    found = set(zip(line.tolist(), box.tolist(), strict=True))
    legs = shapely.linestrings(np.stack([xy, np.zeros_like(xy)], axis=1))
    polygons = shapely.box(boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3])
    entering = {(i, j) for i in range(len(xy)) for j in range(len(boxes)) if shapely.intersects(legs[i], polygons[j])}
    assert len(entering) > 100 and entering <= found

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from geo import Buildings
from geo.clearance import (
    _flat_geometries,
    building_index,
    kernel_floor,
    path_clearance,
    point_clearance,
    segment_candidates,
    segment_prism_distance,
    segment_segment_distance,
)
from tests.test_voxels import CITY, buildings

BOX = buildings((0, 0, 10, 10, 0, 20))
BRIDGE = buildings((0, 0, 10, 10, 8, 20))
L_SHAPE = buildings((0, 0, 10, 10, 0, 20))
L_SHAPE.footprints[0] = shapely.box(0, 0, 10, 10).difference(shapely.box(5, 5, 11, 11))


@pytest.mark.parametrize(
    ("a", "b", "expected", "city"),
    [
        ((-3, 5, 10), (-3, 8, 10), 3.0, BOX),  # beside a wall
        ((2, 2, 25), (8, 8, 25), 5.0, BOX),  # over the roof
        ((-4, 5, 23), (-4, 5, 23), 5.0, BOX),  # a point beyond a roof edge: 3-4-5
        ((-30, 5, 30), (40, 5, 30), 10.0, BOX),  # across, high above
        ((-5, 5, 10), (15, 5, 10), 0.0, BOX),  # through
        ((2, 5, 3), (8, 5, 3), 5.0, BRIDGE),  # under a bridge
        ((8, 8, 10), (9, 9, 10), 3.0, L_SHAPE),  # in the notch of the L: 3 m to its inner wall
        ((-3, -3, 25), (-3, -3, 25), np.sqrt(9 + 9 + 25), BOX),  # beyond a roof corner
    ],
)
def test_known_distances(a, b, expected, city) -> None:  # type: ignore[no-untyped-def]
    assert path_clearance(np.array([a, b], float), city).distance == pytest.approx(expected, abs=1e-9)


def _sampled(a: np.ndarray, b: np.ndarray) -> float:
    t = np.linspace(0, 1, 801)[:, None]
    d, _ = point_clearance(a + t * (b - a), CITY)
    return float(d.min())


end = st.tuples(st.floats(-5, 70), st.floats(-5, 55), st.floats(0, 50))


@settings(max_examples=150, deadline=None)
@given(a=end, b=end)
def test_exact_clearance_agrees_with_dense_sampling(a, b) -> None:  # type: ignore[no-untyped-def]
    pa, pb = np.array(a), np.array(b)
    exact = path_clearance(np.array([pa, pb]), CITY).distance
    sampled = _sampled(pa, pb)
    step = np.linalg.norm(pb - pa) / 800
    # 1 µm: the kernel's segment-segment distance takes a segment under 1 µm for its start point
    # (hypothesis found a = (32, -1.19e-7, 13), b = (32, 0, 13): 6e-8 m over the sampled distance)
    assert exact <= sampled + 1e-6
    assert sampled - exact <= step / 2 + 1e-6


def test_segment_segment_distance_cases() -> None:
    q0 = np.array([[0, 0, 1], [5, 5, 0], [2, 0, 0]], float)
    q1 = np.array([[1, 0, 1], [6, 5, 0], [3, 0, 0]], float)
    d = segment_segment_distance(np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), q0, q1)
    assert d == pytest.approx([1.0, np.hypot(4, 5), 1.0])


# The indexed checks against a scan of every building, as the checks were before the index (the
# benchmark times these too). They share nothing with the indexed code but the exact kernel.


def brute_point_clearance(points: np.ndarray, city: Buildings) -> tuple[np.ndarray, np.ndarray]:
    dist, nearest = np.full(len(points), np.inf), np.full(len(points), -1)
    for n, (x, y, z) in enumerate(points):
        dxy = shapely.distance(shapely.Point(x, y), city.footprints)
        d = np.hypot(dxy, np.maximum(np.maximum(city.bottoms - z, z - city.tops), 0.0))
        if len(d):
            nearest[n] = np.argmin(d)  # the lowest index on a tie
            dist[n] = d[nearest[n]]
    return dist, nearest


def brute_path_clearance(path: np.ndarray, city: Buildings) -> tuple[float, int, int]:
    """(distance, building, segment); a tie goes to the first segment, then the building nearer in 2D, then index."""
    if len(path) == 1:
        d, b = brute_point_clearance(path, city)
        return float(d[0]), int(b[0]), 0
    best = (np.inf, -1, -1)
    for s in range(len(path) - 1):
        a, c = path[s], path[s + 1]
        flat = shapely.Point(a[:2]) if np.hypot(*(c - a)[:2]) < 1e-9 else shapely.LineString([a[:2], c[:2]])
        planar = shapely.distance(flat, city.footprints)
        for b in np.argsort(planar, kind="stable"):
            if planar[b] >= best[0]:  # the 2D distance never exceeds the 3D one
                break
            d = segment_prism_distance(a, c, city.footprints[b], float(city.bottoms[b]), float(city.tops[b]))
            if d < best[0]:
                best = (d, int(b), s)
    return best


def random_city(rng: np.random.Generator, n: int, size: float = 160.0) -> Buildings:
    """Boxes, Ls, courtyards and two-part buildings; some lifted, some exact copies, corners on whole metres."""
    shapes, bottoms, tops = [], [], []
    for _ in range(n):
        if shapes and rng.random() < 0.1:  # an exact copy of an earlier footprint: a tie on everything
            k = int(rng.integers(len(shapes)))
            shapes.append(shapes[k])
            bottoms.append(bottoms[k])
            tops.append(tops[k] if rng.random() < 0.5 else float(rng.uniform(5, 60)))
            continue
        x, y = np.round(rng.uniform(-size / 2, size / 2, 2))
        w, h = np.round(rng.uniform(3, 30, 2))
        shape = shapely.box(x, y, x + w, y + h)
        kind = rng.random()
        if kind < 0.15:
            shape = shape.difference(shapely.box(x + w / 2, y + h / 2, x + w + 1, y + h + 1))
        elif kind < 0.25 and min(w, h) > 9:
            shape = shapely.Polygon(shape.exterior, [shapely.box(x + 3, y + 3, x + w - 3, y + h - 3).exterior])
        elif kind < 0.3:
            shape = shapely.MultiPolygon([shape, shapely.box(x + w + 4, y, x + w + 8, y + 5)])
        top = float(np.round(rng.uniform(5, 60)))
        shapes.append(shape)
        tops.append(top)
        bottoms.append(float(rng.uniform(3, top - 2)) if rng.random() < 0.2 else 0.0)
    footprints = np.empty(len(shapes), object)
    footprints[:] = shapes
    return Buildings(footprints, np.array(bottoms, float), np.array(tops, float), np.arange(n), [None] * n)


def random_points(rng: np.random.Generator, city: Buildings, n: int) -> np.ndarray:
    """Points in the open, inside buildings (at their height band), on whole metres, and far from everything."""
    pts = np.column_stack([rng.uniform(-100, 100, (n, 2)), rng.uniform(0, 70, n)])
    for k in range(n):
        pick = rng.random()
        if pick < 0.3 and len(city):
            b = int(rng.integers(len(city)))
            inside = shapely.point_on_surface(city.footprints[b])
            pts[k] = [inside.x, inside.y, rng.uniform(city.bottoms[b], city.tops[b])]
        elif pick < 0.5:
            pts[k] = np.round(pts[k])
        elif pick < 0.55:
            pts[k, :2] += 3000.0
    return pts


@pytest.mark.parametrize("seed", range(40))
def test_indexed_point_clearance_equals_the_scan(seed: int) -> None:
    rng = np.random.default_rng(seed)
    city = random_city(rng, int(rng.integers(0, 40)))
    pts = random_points(rng, city, 25)
    dist, nearest = point_clearance(pts, city)
    want_dist, want_nearest = brute_point_clearance(pts, city)
    assert np.array_equal(dist, want_dist)
    assert np.array_equal(nearest, want_nearest)


@pytest.mark.parametrize("seed", range(60))
def test_indexed_path_clearance_equals_the_scan(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    city = random_city(rng, int(rng.integers(0, 30)))
    path = random_points(rng, city, int(rng.integers(1, 6)))
    if len(path) > 2 and rng.random() < 0.3:
        path[1, :2] = path[0, :2]  # a vertical segment
    if len(path) > 2 and rng.random() < 0.2:
        path[2] = path[1]  # a zero-length one
    got = path_clearance(path, city)
    assert (got.distance, got.building, got.segment) == brute_path_clearance(path, city)


def test_a_tie_goes_to_the_lowest_index() -> None:
    twins = buildings((10, 0, 20, 10, 0, 20), (-20, 0, -10, 10, 0, 20), (10, 0, 20, 10, 0, 20))
    dist, nearest = point_clearance([[0, 5, 5], [15, -4, 5], [15, 5, 30]], twins)
    assert dist.tolist() == [10.0, 4.0, 10.0] and nearest.tolist() == [0, 0, 0]
    mirrored = buildings((-20, 0, -10, 10, 0, 20), (10, 0, 20, 10, 0, 20))
    assert point_clearance([[0, 5, 5]], mirrored)[1].tolist() == [0]
    c = path_clearance([[0, -5, 5], [0, 15, 5]], twins)
    assert (c.distance, c.building, c.segment) == (10.0, 0, 0)


def test_a_tie_goes_to_the_first_segment_then_the_building_nearer_in_2d() -> None:
    # Index 0 stands 4 m beside the leg (reaching above it), index 1 lies 4 m under it: both 4 m away.
    beside_and_under = buildings((-10, 6, 10, 10, 0, 40), (-10, -5, 10, 5, 0, 26))
    c = path_clearance([[-20, 2, 30], [20, 2, 30]], beside_and_under)
    assert (c.distance, c.building, c.segment) == (4.0, 1, 0)
    through_both = buildings((30, -5, 40, 5, 0, 20), (0, -5, 10, 5, 0, 20))
    c = path_clearance([[-10, 0, 10], [20, 0, 10], [50, 0, 10]], through_both)
    assert (c.distance, c.building, c.segment) == (0.0, 1, 0)


def test_a_tie_found_late_still_goes_to_the_first_segment() -> None:
    # Segment 1 rises toward index 0's roof edge: its 2D-and-height bound (3.6 m) is below its
    # distance (5 m, a 3-4-5 at its end), so a wider radius finds it first. Segment 0 passes
    # index 1's wall at the same 5 m and must still win the tie.
    city = buildings((0, 0, 10, 10, 0, 20), (-30, 10, -25, 20, 0, 40))
    path = np.array([[-40.0, 5, 22], [-13, 5, 22], [-3, 5, 24]])
    assert path_clearance(path[1:], city).distance == 5.0
    c = path_clearance(path, city)
    assert (c.distance, c.building, c.segment) == (5.0, 1, 0) == brute_path_clearance(path, city)


def test_far_from_every_building_the_radius_grows_to_the_nearest() -> None:
    pts = np.array([[5000.0, 0, 30], [-4000.0, 3000, 0]])
    dist, _ = point_clearance(pts, CITY)
    assert np.array_equal(dist, brute_point_clearance(pts, CITY)[0]) and dist.min() > 3900
    c = path_clearance(pts, CITY)
    assert (c.distance, c.building, c.segment) == brute_path_clearance(pts, CITY)


def test_no_buildings() -> None:
    empty = buildings()
    dist, nearest = point_clearance([[0, 0, 0], [1, 1, 1]], empty)
    assert np.isinf(dist).all() and (nearest == -1).all()
    c = path_clearance([[0, 0, 0], [1, 1, 1]], empty)
    assert (c.distance, c.building, c.segment) == (np.inf, -1, -1)


def test_candidates_hold_every_building_within_the_radius_along_long_segments() -> None:
    rng = np.random.default_rng(7)
    city = random_city(rng, 80, size=2000.0)
    a, c = rng.uniform(-1100, 1100, (6, 3)), rng.uniform(-1100, 1100, (6, 3))
    seg, near = segment_candidates(a, c, city, 12.0)
    found = set(zip(seg.tolist(), near.tolist(), strict=True))
    lines = shapely.linestrings(np.stack([a[:, :2], c[:, :2]], axis=1))
    within = {(s, b) for s in range(6) for b in range(80) if shapely.distance(lines[s], city.footprints[b]) <= 12.0}
    assert within and within <= found


def test_the_index_is_built_once_per_buildings() -> None:
    city = buildings((0, 0, 10, 10, 0, 20))
    index = building_index(city)
    assert building_index(city) is index
    city.footprints = city.footprints.copy()  # a new array: a new index
    assert building_index(city) is not index


@pytest.mark.parametrize("seed", range(4))
def test_the_kernel_floor_never_exceeds_the_kernel_and_is_it_where_exact(seed: int) -> None:
    rng = np.random.default_rng(2000 + seed)
    city = random_city(rng, 12)
    n = 300
    a = np.column_stack([rng.uniform(-90, 90, (n, 2)), rng.choice([0.0, 8.0, 20.0, 35.0, 60.0], n)])
    c = np.column_stack([rng.uniform(-90, 90, (n, 2)), a[:, 2]])  # level
    c[::3, :2] = a[::3, :2]
    c[::3, 2] += rng.uniform(0, 30, len(c[::3]))  # climbs
    c[1::7, :2] = 0.0  # level legs home, whose end the kernel recomputes exactly
    b = rng.integers(len(city), size=n)
    planar = shapely.distance(_flat_geometries(a, c), city.footprints[b])
    floor, exact = kernel_floor(a, c, planar, city.bottoms[b], city.tops[b])
    kernel = np.array(
        [
            segment_prism_distance(a[k], c[k], city.footprints[b[k]], float(city.bottoms[b[k]]), float(city.tops[b[k]]))
            for k in range(n)
        ]
    )
    assert (floor <= kernel).all()
    assert np.array_equal(floor[exact], kernel[exact]) and exact.sum() > 50
    assert (floor > 0).sum() > 100, "the floor says something"

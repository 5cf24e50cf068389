import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from geo.clearance import path_clearance, point_clearance, segment_segment_distance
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
    assert exact <= sampled + 1e-9
    assert sampled - exact <= step / 2 + 1e-6


def test_segment_segment_distance_cases() -> None:
    q0 = np.array([[0, 0, 1], [5, 5, 0], [2, 0, 0]], float)
    q1 = np.array([[1, 0, 1], [6, 5, 0], [3, 0, 0]], float)
    d = segment_segment_distance(np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), q0, q1)
    assert d == pytest.approx([1.0, np.hypot(4, 5), 1.0])

import numpy as np
import pytest

from geo import VoxelMap
from missionplan.planning import constraints
from missionplan.planning.constraints import Limits, post_process, prune, pull_taut, relieve_sharp_turns, violations
from missionplan.planning.metrics import compute_metrics, interior_angles_deg, path_length, turn_angles

SQUARE = np.array([[0, 0, 10], [10, 0, 10], [10, 10, 10], [0, 10, 10]], float)


def test_paper_metrics_on_a_known_path() -> None:
    assert path_length(SQUARE) == pytest.approx(30.0)
    assert turn_angles(SQUARE) == pytest.approx([np.pi / 2, np.pi / 2])
    m = compute_metrics(SQUARE, 0.25, 3.0)
    assert (m.turn_count, m.waypoint_count) == (2, 4)
    assert m.turn_sum_rad == pytest.approx(np.pi)
    assert m.min_interior_angle_deg == pytest.approx(90.0)
    assert m.path_length_m == pytest.approx(30.0)
    assert m.max_altitude_m == 10.0
    # measured on the path, in 3D: the highest point is not an end, and climbs add to the length
    climb = compute_metrics(np.array([[0, 0, 10], [10, 0, 25], [20, 0, 5]], float), 0.0, 1.0)
    assert climb.max_altitude_m == pytest.approx(25.0)
    assert climb.path_length_m == pytest.approx(np.hypot(10, 15) + np.hypot(10, 20))
    assert climb.turn_sum_rad == pytest.approx(np.arctan2(15, 10) + np.arctan2(20, 10))
    straight = compute_metrics(np.array([[0, 0, 5], [5, 0, 5], [9, 0, 5]], float), 0, 1)
    assert (straight.turn_count, straight.turn_sum_rad, straight.min_interior_angle_deg) == (0, 0.0, 180.0)


def open_space(nx: int = 40, ny: int = 40, nz: int = 20) -> VoxelMap:
    return VoxelMap.empty((nx, ny, nz), np.zeros(3), 1.0, 1.0, 2.0, float(nz))  # ground: the 2 lowest layers


def test_prune_keeps_only_the_corners_the_obstacles_force() -> None:
    space = open_space()
    space.block(20, 21, 0, 30, 0, space.nz)  # a wall with a gap at y >= 30
    path = np.array([[5.5, 5.5, 5.5]] + [[5.5 + i, 5.5 + i * 1.0, 5.5] for i in range(1, 26)] + [[35.5, 35.5, 5.5]])
    path = np.vstack([[[5.5, 5.5, 5.5]], [[x, 31.5, 5.5] for x in np.arange(5.5, 36, 1.0)], [[35.5, 5.5, 5.5]]])
    assert space.path_free(path)
    pruned = prune(path, space)
    assert len(pruned) < len(path)
    assert space.path_free(pruned)
    assert (pruned[0] == path[0]).all() and (pruned[-1] == path[-1]).all()
    tight = pull_taut(pruned, space)
    assert space.path_free(tight)
    assert path_length(tight) <= path_length(pruned) + 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_prune_jumps_to_the_farthest_point_in_view(seed: int) -> None:
    """Asking from the far end back in batches finds what checking every later point finds."""
    rng = np.random.default_rng(seed)
    space = open_space(60, 60, 12)
    for i, j in rng.integers(5, 55, (40, 2)):
        space.block(int(i), int(i) + 2, int(j), int(j) + 2, 0, int(rng.integers(4, 12)))
    # a wandering path through free cells: a random walk kept to free cells
    cells = [np.array([1, 1, 3])]
    while len(cells) < 400:
        step = cells[-1] + rng.integers(-1, 2, 3)
        step = np.clip(step, [0, 0, 2], [59, 59, 11])
        if space.is_free(step + 0.5)[0] and space.segment_free(cells[-1] + 0.5, step + 0.5):
            cells.append(step)
    path = np.array(cells, float) + 0.5
    path = path[np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]]
    keep, i = [0], 0
    while i < len(path) - 1:
        visible = space.segments_free(path[i], path[i + 1 :])
        i = i + 1 + (int(np.flatnonzero(visible)[-1]) if visible.any() else 0)
        keep.append(i)
    assert np.array_equal(prune(path, space), path[keep])


@pytest.mark.parametrize("ceiling", [False, True])
def test_farthest_point_and_batches_agree_with_single_segments(ceiling: bool) -> None:
    """The C scan for the farthest point in view (threaded on long paths) and a batch large enough
    to be split over threads answer as one segment at a time does, with and without a ceiling."""
    rng = np.random.default_rng(7)
    top = rng.integers(6, 12, (60, 60)) if ceiling else None
    space = VoxelMap.empty((60, 60, 12), np.zeros(3), 1.0, 1.0, 2.0, 12.0, top=top)
    for i, j in rng.integers(5, 55, (40, 2)):
        space.block(int(i), int(i) + 2, int(j), int(j) + 2, 0, int(rng.integers(4, 12)))
    pts = rng.uniform([0.5, 0.5, 2.5], [59.5, 59.5, 11.5], (3000, 3))
    single = np.array([space.segment_free(pts[0], p) for p in pts])
    assert np.array_equal(space.segments_free(pts[0], pts), single)
    for first in (0, 1500, 2990):
        found = space.farthest_free(pts, first)
        seen = np.flatnonzero(space.segments_free(pts[first], pts[first + 1 :]))
        assert found == (first + 1 + int(seen[-1]) if len(seen) else -1)


def test_post_process_remembers_segments_without_changing_answers() -> None:
    """Within post_process each distinct segment is traversed once; the answers are the map's."""
    rng = np.random.default_rng(3)
    space = open_space(60, 60, 12)
    for i, j in rng.integers(5, 55, (40, 2)):
        space.block(int(i), int(i) + 2, int(j), int(j) + 2, 0, int(rng.integers(4, 12)))
    path = np.array([[1.5, 1.5, 3.5], [1.5, 58.5, 3.5], [58.5, 58.5, 3.5], [58.5, 1.5, 3.5]])
    assert space.path_free(path)
    plain = pull_taut(path, space)
    token = constraints._SIGHT.set(constraints._Sight(space))
    try:
        remembered = pull_taut(path, space)
    finally:
        constraints._SIGHT.reset(token)
    assert np.array_equal(plain, remembered)
    assert np.array_equal(post_process(path, space, 30.0), post_process(path, space, 30.0))


def test_sharp_turn_is_cut_by_a_free_chamfer() -> None:
    space = open_space()
    hairpin = np.array([[5.5, 5.5, 5.5], [30.5, 8.5, 5.5], [5.5, 11.5, 5.5]])
    assert interior_angles_deg(hairpin)[0] < 30
    relieved = relieve_sharp_turns(hairpin, space, 30.0)
    assert len(relieved) == 4
    assert interior_angles_deg(relieved).min() >= 90.0 - 1e-9
    assert space.path_free(relieved)


class NothingFree(VoxelMap):
    """A map double on which no new segment is free, so no chamfer can be placed."""

    def segment_free(self, a, b) -> bool:  # type: ignore[no-untyped-def]
        return False


def test_sharp_turn_that_cannot_be_cut_is_kept_and_reported() -> None:
    base = open_space()
    space = NothingFree(base.lo, base.hi, base.nz, base.ground, base.origin, 1.0, 1.0, 2.0, 20.0)
    hairpin = np.array([[5.5, 5.5, 5.5], [30.5, 8.5, 5.5], [5.5, 11.5, 5.5]])
    relieved = relieve_sharp_turns(hairpin, space, 30.0)
    assert (relieved == hairpin).all()
    found = violations(relieved, Limits(), 5.0)
    assert any(v.startswith("sharp turn") and "13.7°" in v for v in found), found


def test_each_constraint_is_named_with_its_figures() -> None:
    path = np.array([[0, 0, 1.0], [150, 0, 130.0], [300, 0, 10.0]])
    found = violations(path, Limits(max_range_m=200, min_alt_m=2, max_alt_m=120, clearance_m=1), 0.4)
    text = "\n".join(found)
    assert "range: the path is 389.9 m, over the 200 m flight range" in text
    there_and_back = "\n".join(violations(path, Limits(max_range_m=200), 5.0, stops=[1], round_trip=True))
    assert "range: the flight, there and back, is 389.9 m, over the 200 m flight range" in there_and_back
    assert "below the 2 m minimum" in text
    assert "above the 120 m ceiling" in text
    assert "0.40 m from a building" in text
    assert violations(SQUARE, Limits(), 2.0) == []

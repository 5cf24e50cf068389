import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from geo import Buildings, Region, VoxelMap, build_voxel_map, choose_resolution, path_clearance


def buildings(*boxes: tuple[float, float, float, float, float, float]) -> Buildings:
    """Prisms from (x0, y0, x1, y1, bottom, top) in metres."""
    footprints = np.empty(len(boxes), object)
    footprints[:] = [shapely.box(b[0], b[1], b[2], b[3]) for b in boxes]
    return Buildings(
        footprints=footprints,
        bottoms=np.array([b[4] for b in boxes], float),
        tops=np.array([b[5] for b in boxes], float),
        feature_index=np.arange(len(boxes)),
        names=[None] * len(boxes),
    )


CITY = buildings(
    (10, 10, 30, 25, 0, 40),
    (40, 5, 48, 45, 0, 12),
    (15, 35, 35, 42, 8, 20),  # a bridge: free underneath
    (52.3, 20.7, 57.9, 26.1, 0, 7.3),  # off the grid lines
)
REGION = Region(0, 0, 64, 50)


@pytest.fixture(scope="module", params=[0.5, 1.0, 2.0, 3.0])
def space(request: pytest.FixtureRequest) -> VoxelMap:
    return build_voxel_map(CITY, REGION, request.param, 1.0, 2.0, 60.0)


def test_building_interiors_blocked_and_open_air_free(space: VoxelMap) -> None:
    assert not space.is_free([[20, 17, 10]])[0]
    assert space.is_free([[5, 47, 30]])[0]
    assert not space.is_free([[5, 47, 1.0]])[0], "below min_alt is ground"
    assert not space.is_free([[-1, 20, 10]])[0], "outside the grid is not free"


def test_under_a_bridge_is_free_when_cells_allow(space: VoxelMap) -> None:
    # the bridge spans 8-20 m; 1 m safety leaves 2..7 m free at its centre line
    if space.resolution <= 1.0:
        assert space.is_free([[25, 38.5, 4.5]])[0]
    assert not space.is_free([[25, 38.5, 14]])[0]


def test_grid_stops_at_the_ceiling(space: VoxelMap) -> None:
    _, hi = space.bounds
    assert hi[2] <= 60.0 + 1e-9
    assert not space.contains([[5, 5, 60.5]])[0]


segment_end = st.tuples(st.floats(0, 64), st.floats(0, 50), st.floats(0, 60))


@settings(max_examples=300, deadline=None)
@given(a=segment_end, b=segment_end, res=st.sampled_from([0.5, 1.0, 2.0, 3.0]))
def test_every_segment_the_map_calls_free_keeps_the_safety_distance(a, b, res) -> None:  # type: ignore[no-untyped-def]
    space = _maps[res]
    if space.segment_free(a, b):
        clearance = path_clearance(np.array([a, b]), CITY).distance
        assert clearance >= space.safety_distance - 1e-9


_maps = {r: build_voxel_map(CITY, REGION, r, 1.0, 2.0, 60.0) for r in (0.5, 1.0, 2.0, 3.0)}


def test_diagonal_step_past_a_blocked_corner_is_still_safe() -> None:
    space = _maps[1.0]
    cells = np.argwhere(space.occupied[:, :, 10] == 0)
    # find a free cell whose +x+y diagonal neighbour is free but a side neighbour is blocked
    for i, j in cells:
        inside = i + 1 < space.shape[0] and j + 1 < space.shape[1]
        if (
            inside
            and space.occupied[i + 1, j + 1, 10] == 0
            and (space.occupied[i + 1, j, 10] or space.occupied[i, j + 1, 10])
        ):
            a, b = space.center_of([[i, j, 10], [i + 1, j + 1, 10]])
            assert space.segment_free(a, b)
            assert path_clearance(np.array([a, b]), CITY).distance >= 1.0
            return
    pytest.fail("no blocked corner found in the test city")


def test_resolution_choice_grows_with_the_region() -> None:
    assert choose_resolution(Region(0, 0, 300, 300), 120) == 1.0
    assert choose_resolution(Region(0, 0, 1000, 1000), 120) == 2.0
    assert choose_resolution(Region(0, 0, 2000, 2000), 120) == 4.0


def test_segments_are_checked_along_their_length_not_only_at_the_ends() -> None:
    space = _maps[1.0]
    a, b = np.array([5.0, 17.0, 10.0]), np.array([35.0, 17.0, 10.0])
    assert space.is_free([a, b]).all()
    assert not space.segment_free(a, b)

import math
import re

import numpy as np
import pytest
import shapely
import shapely.affinity
from hypothesis import given, settings
from hypothesis import strategies as st

from geo import Buildings, Region, VoxelMap, build_voxel_map, choose_resolution, path_clearance
from geo.voxels import EMPTY, MAX_COLUMNS, _raster, grid_shape


def prisms(footprints: list[shapely.Geometry], bottoms: list[float], tops: list[float]) -> Buildings:
    array = np.empty(len(footprints), object)
    array[:] = footprints
    return Buildings(
        footprints=array,
        bottoms=np.array(bottoms, float),
        tops=np.array(tops, float),
        feature_index=np.arange(len(footprints)),
        names=[None] * len(footprints),
    )


def buildings(*boxes: tuple[float, float, float, float, float, float]) -> Buildings:
    """Prisms from (x0, y0, x1, y1, bottom, top) in metres."""
    return prisms([shapely.box(*b[:4]) for b in boxes], [b[4] for b in boxes], [b[5] for b in boxes])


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


def test_inflation_is_exact_under_a_bridge_and_over_a_roof(space: VoxelMap) -> None:
    """The lowest blocked cell under the bridge (bottom 8 m) is the first within 1 m of it; likewise on top."""
    r = space.resolution
    (i, j, _), (ti, tj, _) = space.cell_of([[25, 38.5, 0], [20, 17, 0]])
    lo, hi = int(space.lo[i, j]), int(space.hi[i, j])
    assert lo * r < 8 - 1 <= (lo + 1) * r
    assert space.hi[i, j] * r <= 20 + 1 < (hi + 1) * r
    assert space.hi[ti, tj] * r <= 40 + 1 < (space.hi[ti, tj] + 1) * r and space.lo[ti, tj] == 0


def test_cells_a_hair_beyond_the_safety_distance_are_blocked_too() -> None:
    """A micrometre of extra inflation covers the corners that the traversal's tie tolerance clips."""
    wall = buildings((0, 0, 10 - 1e-7, 20, 0, 30))
    space = build_voxel_map(wall, Region(0, 0, 20, 20), 1.0, 1.0, 0.0, 20.0)
    assert not space.is_free([[11.5, 10, 5]])[0], "the cell at 1.0000001 m is blocked"
    assert space.is_free([[12.5, 10, 5]])[0]


def test_grid_stops_at_the_ceiling(space: VoxelMap) -> None:
    _, hi = space.bounds
    assert hi[2] <= 60.0 + 1e-9
    assert not space.contains([[5, 5, 60.5]])[0]


segment_end = st.tuples(st.floats(0, 64), st.floats(0, 50), st.floats(0, 60))
_maps = {r: build_voxel_map(CITY, REGION, r, 1.0, 2.0, 60.0) for r in (0.5, 1.0, 2.0, 3.0)}


@settings(max_examples=300, deadline=None)
@given(a=segment_end, b=segment_end, res=st.sampled_from([0.5, 1.0, 2.0, 3.0]))
def test_a_segment_is_free_exactly_when_the_buildings_allow(a, b, res) -> None:  # type: ignore[no-untyped-def]
    """Free keeps the safety distance; and a segment far enough inside the air is free.

    Every cell the traversal visits holds a point of the segment, so its box lies within one
    cell diagonal of the segment: with that much clearance to spare (and the ends inside the
    grid, above the ground layers) every visited box is clear of the inflated buildings.
    """
    space = _maps[res]
    clearance = path_clearance(np.array([a, b]), CITY).distance
    if space.segment_free(a, b):
        assert clearance >= space.safety_distance - 1e-9
    low, high = space.bounds
    ends = np.array([a, b])
    # strictly inside: a segment on a face of the grid or of the ground layers touches those closed
    # boxes, and the traversal (conservatively) counts a touched box as visited
    in_air = (ends > low).all() and (ends < high).all() and ends[:, 2].min() > space.ground * res
    if in_air and clearance > space.safety_distance + res * math.sqrt(3) + 1e-6:
        assert space.segment_free(a, b), f"clearance {clearance:.3f} m yet blocked"


def test_diagonal_step_past_a_blocked_corner_is_still_safe() -> None:
    space = _maps[1.0]
    occupied = space.occupied
    cells = np.argwhere(occupied[:, :, 10] == 0)
    # find a free cell whose +x+y diagonal neighbour is free but a side neighbour is blocked
    for i, j in cells:
        inside = i + 1 < space.shape[0] and j + 1 < space.shape[1]
        if inside and occupied[i + 1, j + 1, 10] == 0 and (occupied[i + 1, j, 10] or occupied[i, j + 1, 10]):
            a, b = space.center_of([[i, j, 10], [i + 1, j + 1, 10]])
            assert space.segment_free(a, b)
            assert path_clearance(np.array([a, b]), CITY).distance >= 1.0
            return
    pytest.fail("no blocked corner found in the test city")


def test_resolution_choice_budgets_columns_and_the_fine_grid() -> None:
    # 1 m while the grid has at most 64 M voxels: 730 m square at 120 m high, 2.8 km at 8 m high
    assert choose_resolution(Region(0, 0, 300, 300), 120) == 1.0
    assert choose_resolution(Region(0, 0, 700, 700), 120) == 1.0
    assert choose_resolution(Region(0, 0, 1000, 1000), 120) == 2.0
    assert choose_resolution(Region(0, 0, 2800, 2800), 8) == 1.0
    # then 2 m while the columns fit the 64 M budget (16 km square), whatever the height
    assert choose_resolution(Region(0, 0, 16000, 16000), 500) == 2.0
    assert choose_resolution(Region(0, 0, 17000, 17000), 120) == 4.0
    assert choose_resolution(Region(0, 0, 1000, 1000), 120, budget=200_000) == 4.0
    assert choose_resolution(Region(0, 0, 300, 300), 120, fine_voxels=1_000_000) == 2.0


def test_segments_are_checked_along_their_length_not_only_at_the_ends() -> None:
    space = _maps[1.0]
    a, b = np.array([5.0, 17.0, 10.0]), np.array([35.0, 17.0, 10.0])
    assert space.is_free([a, b]).all()
    assert not space.segment_free(a, b)


# --- the rasteriser against shapely ---------------------------------------------------------


def ring_arrays(polygon: shapely.Polygon) -> tuple[np.ndarray, np.ndarray]:
    rings = shapely.get_rings(polygon)
    starts = np.concatenate([[0], np.cumsum(shapely.get_num_coordinates(rings))]).astype(np.int64)
    return np.ascontiguousarray(shapely.get_coordinates(rings)), starts


def c_distances(polygon: shapely.Polygon, origin: tuple[float, float], r: float, n: tuple[int, int], limit: float):  # type: ignore[no-untyped-def]
    coords, starts = ring_arrays(polygon)
    raw = _raster.column_distances(n, origin, r, limit, coords, starts)
    return np.frombuffer(raw, np.float64).reshape(n)


def shapely_distances(polygon: shapely.Polygon, origin: tuple[float, float], r: float, n: tuple[int, int]):  # type: ignore[no-untyped-def]
    i, j = np.meshgrid(np.arange(n[0]), np.arange(n[1]), indexing="ij")
    x0, y0 = origin[0] + i * r, origin[1] + j * r
    return shapely.distance(shapely.box(x0, y0, x0 + r, y0 + r), polygon)


def random_shape(rng: np.random.Generator) -> shapely.Geometry:
    """Concave polygons with holes: a union of rotated rectangles and triangles, minus a few."""

    def piece(size: float) -> shapely.Geometry:
        c = rng.uniform(0, 20, 2)
        if rng.random() < 0.5:
            w, h = rng.uniform(0.3, size, 2)
            return shapely.affinity.rotate(shapely.box(c[0], c[1], c[0] + w, c[1] + h), rng.uniform(0, 180))
        return shapely.Polygon(c + rng.uniform(-size, size, (3, 2)))

    shape = shapely.union_all([piece(10) for _ in range(rng.integers(1, 6))])
    for _ in range(rng.integers(0, 4)):
        shape = shapely.difference(shape, piece(3))
    return shape


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    r=st.sampled_from([0.3, 0.5, 1.0, 2.5]),
    limit=st.floats(0.5, 5.0),
    shift=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
)
def test_square_to_polygon_distance_equals_shapely(seed, r, limit, shift) -> None:  # type: ignore[no-untyped-def]
    polygons = shapely.get_parts(random_shape(np.random.default_rng(seed)))
    polygons = polygons[shapely.get_type_id(polygons) == shapely.GeometryType.POLYGON]
    limit = max(limit, r + 0.01)  # the columns beside the polygon are within one cell of it
    for polygon in polygons:
        x0, y0, x1, y1 = shapely.bounds(polygon)
        origin = (x0 - limit - 1 + shift[0], y0 - limit - 1 + shift[1])
        n = (math.ceil((x1 - x0 + 2 * limit + 2) / r), math.ceil((y1 - y0 + 2 * limit + 2) / r))
        ours, ref = c_distances(polygon, origin, r, n, limit), shapely_distances(polygon, origin, r, n)
        near, far = ref <= limit - 1e-9, ref > limit + 1e-9
        assert np.allclose(ours[near], ref[near], rtol=0, atol=1e-9), np.abs(ours[near] - ref[near]).max()
        assert np.isinf(ours[far]).all()
        assert ((ref > 0) & near).any() and (ref == 0).any(), "the grid should cover the polygon and its margin"


def test_square_distance_is_exact_on_grid_lines_and_holes() -> None:
    # a courtyard building whose edges lie on cell boundaries: touching squares are at 0
    polygon = shapely.box(2, 3, 10, 9).difference(shapely.box(4, 4, 8, 8))
    ours = c_distances(polygon, (0.0, 0.0), 1.0, (12, 12), 3.0)
    ref = shapely_distances(polygon, (0.0, 0.0), 1.0, (12, 12))
    near = ref <= 3.0
    assert np.allclose(ours[near], ref[near], rtol=0, atol=1e-12) and np.isinf(ours[~near]).all()
    assert (ours[near] == 0).sum() == 10 * 8 - 2 * 2, "every square that meets the walls, if only at a corner, is at 0"
    assert ours[5, 5] == 1.0, "the courtyard's middle square is a metre from its walls"


# --- the column map against a dense reference built the old way ---------------------------


def reference_dense(city: Buildings, region: Region, r: float, safety: float, max_alt: float) -> np.ndarray:
    """The buildings' blocked cells (no ground rule), stamped with shapely as before columns."""
    nx, ny, nz = grid_shape(region, max_alt, r)
    occupied = np.zeros((nx, ny, nz), bool)
    d = safety + 1e-6
    ks = np.arange(nz)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x0, y0 = region.xmin + i.ravel() * r, region.ymin + j.ravel() * r
    squares = shapely.box(x0, y0, x0 + r, y0 + r)
    for footprint, bottom, top in zip(city.footprints, city.bottoms, city.tops, strict=True):
        dxy = shapely.distance(squares, footprint)
        hit = dxy <= d
        reach = np.sqrt(np.maximum(d * d - dxy[hit] ** 2, 0.0))
        k_lo = np.ceil((bottom - reach) / r - 1.0 - 1e-9)
        k_hi = np.floor((top + reach) / r + 1e-9)
        rows = occupied.reshape(nx * ny, nz)
        rows[np.flatnonzero(hit)] |= (ks >= k_lo[:, None]) & (ks <= k_hi[:, None])
    return occupied


def random_city(seed: int, lifted: bool) -> Buildings:
    """Rotated blocks, L shapes, courtyards and two-part buildings, some lifted off the ground."""
    rng = np.random.default_rng(seed)
    footprints, bottoms, tops = [], [], []
    for _ in range(rng.integers(1, 9)):
        c, (w, h) = rng.uniform(-4, 36, 2), rng.uniform(1, 12, 2)
        block = shapely.box(c[0], c[1], c[0] + w, c[1] + h)
        kind = rng.integers(4)
        if kind == 1:
            block = block.union(shapely.box(c[0], c[1], c[0] + 2, c[1] + h + 6))
        elif kind == 2 and min(w, h) > 3:
            block = block.difference(block.buffer(-1.0))  # a courtyard
        elif kind == 3:
            block = shapely.MultiPolygon([block, shapely.box(c[0] + w + 2, c[1], c[0] + w + 4, c[1] + 3)])
        footprints.append(shapely.affinity.rotate(block, rng.uniform(0, 90)))
        bottom = rng.uniform(2, 15) if lifted and rng.random() < 0.5 else 0.0
        bottoms.append(bottom)
        tops.append(bottom + rng.uniform(0.5, 35))
    return prisms(footprints, bottoms, tops)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    lifted=st.booleans(),
    r=st.sampled_from([0.5, 0.7, 1.0, 2.0, 3.0]),
    safety=st.sampled_from([0.0, 0.5, 1.0, 2.5, 4.0]),
    min_alt=st.sampled_from([0.0, 2.0, 3.5]),
)
def test_column_map_equals_the_dense_reference(seed, lifted, r, safety, min_alt) -> None:  # type: ignore[no-untyped-def]
    city, region = random_city(seed, lifted), Region(0.3, -0.7, 33.1, 30.2)
    space = build_voxel_map(city, region, r, safety, min_alt, 40.0)
    ref = reference_dense(city, region, r, safety, 40.0)
    assert space.shape == ref.shape and space.ground == math.ceil(min_alt / r - 1e-9)
    # each column keeps the hull of the reference's blocked cells
    any_blocked = ref.any(axis=2)
    first = np.where(any_blocked, ref.argmax(axis=2), EMPTY)
    last = np.where(any_blocked, ref.shape[2] - 1 - ref[:, :, ::-1].argmax(axis=2), 0)
    assert (space.lo == first).all() and (space.hi == last).all()
    dense = space.occupied.astype(bool)
    assert (dense >= ref).all(), "never less blocked than the reference"
    if not lifted:  # prisms on the ground block intervals: the hull adds nothing
        ref[:, :, : space.ground] = True
        assert (dense == ref).all()


# --- the map's own views agree --------------------------------------------------------------


def test_occupied_free_volume_and_the_traversals_read_the_same_columns() -> None:
    space = build_voxel_map(random_city(7, lifted=True), Region(0, 0, 30, 30), 0.5, 1.0, 2.0, 30.0)
    occupied = space.occupied
    assert 0 < occupied.mean() < 1
    assert space.free_volume() == float((occupied == 0).sum()) * space.resolution**3
    cells = np.argwhere(np.ones(space.shape, bool))
    centres = space.center_of(cells)
    assert (space.is_free(centres) == (occupied[tuple(cells.T)] == 0)).all()
    assert (space.segments_free(centres, centres) == (occupied[tuple(cells.T)] == 0)).all()
    # vertical segments through whole columns: blocked metres and the reach up to the first block
    nx, ny, nz = space.shape
    cols = np.argwhere(np.ones((nx, ny), bool))
    bottom = space.center_of(np.column_stack([cols, np.zeros(len(cols))]))
    top = space.center_of(np.column_stack([cols, np.full(len(cols), nz - 1)]))
    column = occupied[cols[:, 0], cols[:, 1]]
    inner = column[:, 1:-1].sum(axis=1) + 0.5 * (column[:, 0] + column[:, -1])
    assert np.allclose(space.segments_blocked(bottom, top), inner * space.resolution)
    first_from_top = np.where(column.any(axis=1), column[:, ::-1].argmax(axis=1), nz)
    expected = np.where(column[:, -1] == 1, 0.0, np.minimum((first_from_top - 0.5) / (nz - 1), 1.0))
    assert np.allclose(space.segments_reach(top, bottom), expected)
    with pytest.raises(ValueError, match="read-only"):
        occupied[0, 0, 0] = 0


def test_block_hull_merges_and_clips_to_the_grid() -> None:
    space = VoxelMap.empty((6, 5, 10), (0.0, 0.0, 0.0), 1.0, 1.0, 2.0, 10.0)
    assert space.ground == 2 and space.free_volume() == 6 * 5 * 8
    space.block(1, 2, 1, 2, 3, 4)
    space.block(1, 2, 1, 2, 7, 9)  # a second interval in the same column: the hull 3..8
    assert (space.lo[1, 1], space.hi[1, 1]) == (3, 8)
    assert space.occupied[1, 1].tolist() == [1, 1, 0, 1, 1, 1, 1, 1, 1, 0]
    space.block(-5, 99, 4, 99, 0, 99)  # clipped: the whole last row of columns, every layer
    assert (space.lo[:, 4] == 0).all() and (space.hi[:, 4] == 9).all()
    assert space.free_volume() == float((space.occupied == 0).sum())
    space.block(3, 3, 0, 5, 0, 10)  # an empty range changes nothing
    assert (space.lo[3, :4] == EMPTY).all()


def test_occupied_refuses_a_grid_too_large_to_materialise() -> None:
    space = VoxelMap.empty((1000, 1000, 600), (0.0, 0.0, 0.0), 1.0, 1.0, 0.0, 600.0)
    with pytest.raises(ValueError, match=r"1000 x 1000 x 600 map would take 572 MiB"):
        space.occupied  # noqa: B018
    assert space.free_volume() == 6e8


# --- limits ----------------------------------------------------------------------------------


def test_too_fine_a_resolution_is_refused_with_what_it_would_need() -> None:
    region = Region(0, 0, 1000, 1000)
    with pytest.raises(ValueError) as refused:
        build_voxel_map(CITY, region, 0.01, 1.0, 2.0, 120.0)
    message = str(refused.value)
    assert "10,000,000,000 columns (37.3 GiB of column bounds)" in message
    assert f"{MAX_COLUMNS:,} columns (1.0 GiB)" in message
    match = re.search(r"a resolution of ([0-9.]+) m or coarser fits", message)
    assert match, message
    fits = float(match.group(1))
    nx, ny, _ = grid_shape(region, 120.0, fits)
    assert nx * ny <= MAX_COLUMNS
    with pytest.raises(ValueError, match="would need"):
        build_voxel_map(CITY, region, fits * 0.9, 1.0, 2.0, 120.0)


def test_too_many_layers_is_refused() -> None:
    with pytest.raises(ValueError, match=r"of 100,000 layers.*65,534 layers: a resolution of 0.016 m"):
        build_voxel_map(CITY, Region(0, 0, 10, 10), 0.01, 1.0, 2.0, 1000.0)
    assert build_voxel_map(CITY, Region(0, 0, 10, 10), 0.016, 1.0, 2.0, 1000.0).nz == 62_500

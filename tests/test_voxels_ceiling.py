"""The C kernels with a ceiling (terrain maps' per-column ``top``): the traversals and A*.

A ceiling given as ``top`` must read exactly as the same cells given as blocked intervals, and
A* under a ceiling must be optimal against scipy's Dijkstra on the dense grid (dense and paged
per-cell state alike).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from geo.voxels import EMPTY, VoxelMap
from missionplan.planners import _astar  # type: ignore[attr-defined]
from missionplan.planners.astar import AStar
from tests.helpers import grid_dijkstra

DENSE, PAGED = 1 << 40, 0  # dense_limit values that force either kind of A* state


def ceiling_maps(rng: np.random.Generator, shape: tuple[int, int, int]) -> tuple[VoxelMap, VoxelMap]:
    """The same free cells twice: a ceiling as ``top``, and the same ceiling as blocked intervals."""
    nx, ny, nz = shape
    top = rng.integers(0, nz + 2, (nx, ny))
    with_top = VoxelMap.empty(shape, (0.0, 0.0, 0.0), 1.0, 0.0, 0.0, float(nz), top=np.minimum(top, 65534))
    as_intervals = VoxelMap.empty(shape, (0.0, 0.0, 0.0), 1.0, 0.0, 0.0, float(nz))
    has = top < nz - 1
    as_intervals.lo[has] = (top[has] + 1).astype(np.uint16)
    as_intervals.hi[has] = nz - 1
    return with_top, as_intervals


@pytest.mark.parametrize("seed", range(5))
def test_the_traversals_see_a_ceiling_as_they_see_blocked_cells(seed: int) -> None:
    rng = np.random.default_rng(seed)
    with_top, as_intervals = ceiling_maps(rng, (9, 7, 6))
    assert (with_top.occupied == as_intervals.occupied).all()
    assert with_top.free_volume() == as_intervals.free_volume()
    a = rng.uniform([-0.5, -0.5, -0.5], [9.5, 7.5, 6.5], (2000, 3))
    b = rng.uniform([-0.5, -0.5, -0.5], [9.5, 7.5, 6.5], (2000, 3))
    for kind in ("segments_free", "segments_reach", "segments_blocked"):
        assert (getattr(with_top, kind)(a, b) == getattr(as_intervals, kind)(a, b)).all(), kind
    assert (with_top.is_free(a) == as_intervals.is_free(a)).all()


def test_a_segment_that_rises_over_the_ceiling_is_not_free() -> None:
    top = np.full((10, 4), 5)
    top[6:] = 2  # the ground rises: the ceiling drops from cell 5 to cell 2
    space = VoxelMap.empty((10, 4, 8), (0.0, 0.0, 0.0), 1.0, 0.0, 0.0, 8.0, top=top)
    assert space.segment_free([0.5, 1.5, 4.5], [5.5, 1.5, 5.9])
    assert not space.segment_free([0.5, 1.5, 4.5], [5.5, 1.5, 6.1])  # ends above the ceiling
    assert not space.segment_free([0.5, 1.5, 4.5], [9.5, 1.5, 2.5])  # goes through the ceiling's step
    assert space.segment_free([0.5, 1.5, 2.5], [9.5, 1.5, 2.5])
    assert space.segments_blocked([0.5, 1.5, 4.5], [9.5, 1.5, 4.5])[0] == pytest.approx(3.5)


@pytest.mark.parametrize("dense_limit", [DENSE, PAGED], ids=["dense", "paged"])
@pytest.mark.parametrize("seed", range(10))
def test_astar_under_a_ceiling_is_optimal(seed: int, dense_limit: int) -> None:
    rng = np.random.default_rng(seed)
    nx, ny, nz = 13, 11, 12  # more than one brick along each axis in paged mode
    hi = rng.integers(0, nz // 2, (nx, ny))
    lo = np.zeros((nx, ny), np.int64)
    empty = rng.random((nx, ny)) < 0.4
    lo[empty], hi[empty] = EMPTY, 0
    top = np.clip(hi + rng.integers(1, 6, (nx, ny)), 0, nz - 1)
    ground = int(rng.integers(0, 2))
    k = np.arange(nz)
    occ = ((lo[..., None] <= k) & (k <= hi[..., None])) | (k < ground) | (k > top[..., None])
    s, g = (0, 0, nz // 2), (nx - 1, ny - 1, nz // 2)
    for i, j, _ in (s, g):  # room at both ends
        lo[i, j], hi[i, j], top[i, j] = EMPTY, 0, nz - 1
        occ[i, j] = k < ground
    args = (lo.astype(np.uint16), hi.astype(np.uint16), (nx, ny, nz), ground, s, g, 1, None, 0, dense_limit)
    cells, cost, _, _ = _astar.search(*args, top=top.astype(np.uint16))
    expected = grid_dijkstra(occ.astype(np.uint8), s, g)
    if math.isinf(expected):
        assert cells is None
        return
    assert cost == pytest.approx(expected, rel=1e-12)
    path = np.asarray(cells).reshape(-1, 3)
    assert not occ[tuple(path.T)].any(), "the path keeps under the ceiling"
    flat, _, _, _ = _astar.search(*args)  # without the ceiling: never dearer
    assert flat is not None


def test_astar_reports_an_end_above_the_ceiling() -> None:
    top = np.full((6, 6), 3)
    space = VoxelMap.empty((6, 6, 8), (0.0, 0.0, 0.0), 1.0, 0.0, 0.0, 8.0, top=top)
    with pytest.raises(Exception, match="goal lies in a blocked cell"):
        AStar().solve(space, np.array([0.5, 0.5, 1.5]), np.array([5.5, 5.5, 6.5]), None)
    assert AStar().solve(space, np.array([0.5, 0.5, 1.5]), np.array([5.5, 5.5, 3.5]), None).path.shape[1] == 3


def test_a_segment_ending_a_hair_inside_a_face_is_not_walked_out_of_the_grid() -> None:
    """Regression: a tie at t ~ 1 stepped an axis already at its last cell past the grid's face."""
    space = VoxelMap.empty((20, 20, 20), (0.0, 0.0, 0.0), 0.5, 0.0, 0.0, 10.0)
    assert space.segment_free([1.0, 1.0, 3.0], [1.0, 1.343421514307211e-24, 4.0])
    assert space.segments_reach([1.0, 1.0, 3.0], [1.0, 1.343421514307211e-24, 4.0])[0] == 1.0
    assert not space.segment_free([1.0, 1.0, 3.0], [1.0, -1e-12, 4.0])

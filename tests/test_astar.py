import itertools

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from geo import VoxelMap
from missionplan.planners import (
    NoPathFound,
    _astar,  # type: ignore[attr-defined]
    make_planner,
)


def grid_dijkstra(occ: np.ndarray, s: tuple, g: tuple) -> float:
    """Independent reference: scipy's Dijkstra over the explicit 26-neighbour graph."""
    shape = occ.shape
    index = np.arange(occ.size).reshape(shape)
    rows, cols, weights = [], [], []
    for d in itertools.product((-1, 0, 1), repeat=3):
        if d == (0, 0, 0):
            continue
        src = tuple(slice(max(0, -k), shape[i] - max(0, k)) for i, k in enumerate(d))
        dst = tuple(slice(max(0, k), shape[i] - max(0, -k)) for i, k in enumerate(d))
        ok = (occ[src] == 0) & (occ[dst] == 0)
        rows.append(index[src][ok])
        cols.append(index[dst][ok])
        weights.append(np.full(ok.sum(), np.sqrt(sum(abs(k) for k in d))))
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(occ.size,) * 2)
    dist = dijkstra(graph.tocsr(), indices=index[s])
    return float(dist[index[g]])


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("heuristic", [0, 1])
def test_cost_is_optimal_on_the_grid(seed: int, heuristic: int) -> None:
    rng = np.random.default_rng(seed)
    occ = (rng.random((14, 11, 7)) < 0.35).astype(np.uint8)
    s, g = (0, 0, 0), (13, 10, 6)
    occ[s] = occ[g] = 0
    expected = grid_dijkstra(occ, s, g)
    cells, cost, _ = _astar.search(occ, occ.shape, s, g, heuristic, None, 0)
    if not np.isfinite(expected):
        assert cells is None
        return
    assert cost == pytest.approx(expected, rel=1e-12)
    path = np.asarray(cells).reshape(-1, 3)
    assert tuple(path[0]) == s and tuple(path[-1]) == g
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() <= 1 and steps.sum(axis=1).min() >= 1, "26-connected unit steps"
    assert not occ[tuple(path.T)].any(), "only free cells"
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(cost)


def test_deterministic_and_progress_reported() -> None:
    rng = np.random.default_rng(3)
    occ = (rng.random((40, 40, 10)) < 0.3).astype(np.uint8)
    occ[0, 0, 0] = occ[39, 39, 9] = 0
    seen: list[int] = []
    first = _astar.search(occ, occ.shape, (0, 0, 0), (39, 39, 9), 1, seen.append, 100)
    second = _astar.search(occ, occ.shape, (0, 0, 0), (39, 39, 9), 1, None, 100)
    assert first == second
    assert seen and seen == sorted(seen) and seen[0] == 100


def test_bad_arguments_raise_not_crash() -> None:
    occ = np.zeros((4, 4, 4), np.uint8)
    with pytest.raises(ValueError, match="outside the grid"):
        _astar.search(occ, occ.shape, (0, 0, 0), (4, 0, 0), 1, None, 0)
    with pytest.raises(ValueError, match="does not match"):
        _astar.search(occ, (5, 4, 4), (0, 0, 0), (1, 1, 1), 1, None, 0)
    with pytest.raises(ValueError, match="heuristic"):
        _astar.search(occ, occ.shape, (0, 0, 0), (1, 1, 1), 7, None, 0)


def test_planner_raises_no_path_when_walled_off() -> None:
    occ = np.zeros((10, 10, 5), np.uint8)
    occ[5, :, :] = 1
    space = VoxelMap(occ, np.zeros(3), 1.0, 1.0, 0.0, 5.0)
    with pytest.raises(NoPathFound, match="no free path"):
        make_planner("astar").solve(space, np.array([1.5, 1.5, 1.5]), np.array([8.5, 8.5, 1.5]), None)


def test_euclidean_and_octile_agree_on_cost_octile_expands_less() -> None:
    rng = np.random.default_rng(5)
    occ = (rng.random((60, 60, 12)) < 0.25).astype(np.uint8)
    occ[0, 0, 0] = occ[59, 59, 11] = 0
    _, c_e, n_e = _astar.search(occ, occ.shape, (0, 0, 0), (59, 59, 11), 0, None, 0)
    _, c_o, n_o = _astar.search(occ, occ.shape, (0, 0, 0), (59, 59, 11), 1, None, 0)
    assert c_e == pytest.approx(c_o, rel=1e-12)
    assert n_o < n_e


def test_the_planned_grid_path_is_free_on_the_map_leg_by_leg() -> None:
    """Diagonal steps past blocked corners pass the map's own segment check (no rounding misses)."""
    rng = np.random.default_rng(9)
    occ = (rng.random((50, 50, 8)) < 0.3).astype(np.uint8)
    occ[0, 0, 0] = occ[49, 49, 7] = 0
    space = VoxelMap(occ, np.array([123.456, -78.9, 0.0]), 1.7, 1.0, 0.0, 8 * 1.7)
    start, goal = space.center_of([[0, 0, 0], [49, 49, 7]])
    out = make_planner("astar").solve(space, start, goal, None)
    legs_free = space.segments_free(out.path[:-1], out.path[1:])
    assert legs_free.all(), np.flatnonzero(~legs_free)

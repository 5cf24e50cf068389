import json
import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest
import shapely

from geo import Region, build_voxel_map
from geo.city import Buildings
from missionplan.planners import (
    AStar,
    NoPathFound,
    _astar,  # type: ignore[attr-defined]
    make_planner,
)
from tests.helpers import grid_dijkstra

NONE = 65535  # lo of a column without a blocked interval
DENSE, PAGED = 1 << 40, 0  # dense_limit values that force either kind of per-cell state
SQRT2 = float(np.sqrt(2))


def random_columns(
    rng: np.random.Generator, shape: tuple[int, int, int], fill: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """A random column map: a fraction ``fill`` of columns holds one blocked interval, most
    standing on the ground (a third of them up to the top), the rest lifted off it (bridges,
    overhangs); ground 0 or 1."""
    nx, ny, nz = shape
    hi = np.minimum(nz - 1, rng.integers(nz // 3, nz + 2, (nx, ny)))
    lo = np.minimum(hi, np.where(rng.random((nx, ny)) < 0.8, 0, rng.integers(0, nz, (nx, ny))))
    empty = rng.random((nx, ny)) >= fill
    lo[empty], hi[empty] = NONE, 0
    return lo.astype(np.uint16), hi.astype(np.uint16), int(rng.integers(0, 2))


def dense_of(lo: np.ndarray, hi: np.ndarray, nz: int, ground: int) -> np.ndarray:
    """The column map as a dense occupancy grid, 1 = blocked."""
    k = np.arange(nz)
    inside = (lo[..., None] <= k) & (k <= hi[..., None])
    return (inside | (k < ground)).astype(np.uint8)


def search(
    lo: np.ndarray,
    hi: np.ndarray,
    nz: int,
    ground: int,
    s: tuple,
    g: tuple,
    heuristic: int = 1,
    progress: Callable[[int], object] | None = None,
    every: int = 0,
    dense_limit: int | None = None,
) -> tuple[list[int] | None, float, int]:
    """_astar.search over the column map, dense_limit left at its default unless given."""
    args = (lo, hi, (*lo.shape, nz), ground, s, g, heuristic, progress, every)
    result: tuple[list[int] | None, float, int, float] = _astar.search(
        *args, *([] if dense_limit is None else [dense_limit])
    )
    return result[:3]


def free_ends(lo: np.ndarray, hi: np.ndarray, s: tuple, g: tuple) -> None:
    for i, j, _ in (s, g):
        lo[i, j], hi[i, j] = NONE, 0


def assert_valid_path(cells: list, cost: float, occ: np.ndarray, s: tuple, g: tuple) -> None:
    path = np.asarray(cells).reshape(-1, 3)
    assert tuple(path[0]) == s and tuple(path[-1]) == g
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() <= 1 and steps.sum(axis=1).min() >= 1, "26-connected unit steps"
    assert not occ[tuple(path.T)].any(), "only free cells"
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(cost, rel=1e-12)


@pytest.mark.parametrize("dense_limit", [DENSE, PAGED], ids=["dense", "paged"])
@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("heuristic", [0, 1])
def test_cost_is_optimal_on_the_grid(seed: int, heuristic: int, dense_limit: int) -> None:
    rng = np.random.default_rng(seed)
    lo, hi, ground = random_columns(rng, (14, 11, 8), 0.6)
    s, g = (0, 0, 1), (13, 10, 3)
    free_ends(lo, hi, s, g)
    occ = dense_of(lo, hi, 8, ground)
    expected = grid_dijkstra(occ, s, g)
    cells, cost, _ = search(lo, hi, 8, ground, s, g, heuristic, dense_limit=dense_limit)
    if not np.isfinite(expected):
        assert cells is None
        return
    assert cost == pytest.approx(expected, rel=1e-12)
    assert_valid_path(cells, cost, occ, s, g)


@pytest.mark.parametrize("seed", range(6))
def test_paged_state_finds_what_dense_state_finds(seed: int) -> None:
    """Same loop over either state: same optimal cost, a valid path, and even the same
    expansion order (the open list never looks at node numbers)."""
    rng = np.random.default_rng(100 + seed)
    shape = (45, 38, 16)
    lo, hi, ground = random_columns(rng, shape, 0.3)
    s = (int(rng.integers(0, 45)), int(rng.integers(0, 38)), 3)
    g = (int(rng.integers(0, 45)), int(rng.integers(0, 38)), 12)
    free_ends(lo, hi, s, g)
    occ = dense_of(lo, hi, shape[2], ground)
    for heuristic in (0, 1):
        dense = search(lo, hi, shape[2], ground, s, g, heuristic, dense_limit=DENSE)
        paged = search(lo, hi, shape[2], ground, s, g, heuristic, dense_limit=PAGED)
        assert paged[1] == pytest.approx(dense[1], rel=1e-12)
        if dense[0] is None:
            assert paged[0] is None
            continue
        assert_valid_path(paged[0], paged[1], occ, s, g)
        assert paged == dense


def test_paged_state_survives_growth() -> None:
    """A full-height wall with one slot far off to the side: the search floods about 90 k
    cells (over 250 pages of 512; the arena starts with 64) before it finds the way round,
    so the state arrays move while entries are open; the answer must stay exact."""
    shape = (100, 100, 20)
    lo = np.full(shape[:2], NONE, np.uint16)
    hi = np.zeros(shape[:2], np.uint16)
    lo[50, :], hi[50, :] = 0, shape[2] - 1
    lo[50, 95], hi[50, 95] = NONE, 0
    s, g = (45, 5, 10), (55, 5, 10)
    dense = search(lo, hi, shape[2], 0, s, g, 0, dense_limit=DENSE)
    paged = search(lo, hi, shape[2], 0, s, g, 0, dense_limit=PAGED)
    assert paged == dense and dense[2] > 70_000
    assert paged[1] == pytest.approx(grid_dijkstra(dense_of(lo, hi, shape[2], 0), s, g), rel=1e-12)


def test_paged_state_survives_brick_table_growth() -> None:
    """A 24 000-cell corridor touches 3000 bricks, past the 2048 that the brick table holds
    at first. A wall halfway leaves one way through at y = 7, z < 6: three diagonal steps
    there and three back."""
    shape = (24_000, 8, 8)
    lo = np.full(shape[:2], NONE, np.uint16)
    hi = np.zeros(shape[:2], np.uint16)
    lo[12_000, :], hi[12_000, :] = 0, 7
    lo[12_000, 7] = 6
    s, g = (0, 4, 4), (23_999, 4, 4)
    paged = search(lo, hi, 8, 0, s, g, dense_limit=PAGED)
    assert paged[1] == pytest.approx(23_999 - 6 + 6 * SQRT2, rel=1e-12)
    assert paged == search(lo, hi, 8, 0, s, g, dense_limit=DENSE)
    assert (12_000, 7) in {(x, y) for x, y, z in np.asarray(paged[0]).reshape(-1, 3) if z < 6}


def test_ground_and_grid_top_bound_the_search() -> None:
    """Cells under ``ground`` are blocked, columns need no interval, and a start under
    ground or inside a building finds nothing."""
    lo = np.full((6, 5), NONE, np.uint16)
    hi = np.zeros((6, 5), np.uint16)
    for limit in (DENSE, PAGED):
        cells, cost, _ = search(lo, hi, 4, 2, (0, 0, 2), (5, 4, 2), dense_limit=limit)
        assert min(np.asarray(cells)[2::3]) >= 2 and cost == pytest.approx(4 * SQRT2 + 1)
        assert search(lo, hi, 4, 3, (0, 0, 2), (5, 4, 3), dense_limit=limit)[0] is None
        lo[5, 4], hi[5, 4] = 3, 3
        assert search(lo, hi, 4, 0, (0, 0, 2), (5, 4, 3), dense_limit=limit)[0] is None
        lo[5, 4], hi[5, 4] = NONE, 0
        # ground at or above the top: everything is blocked
        assert search(lo, hi, 4, 9, (0, 0, 2), (5, 4, 3), dense_limit=limit)[:2] == (None, np.inf)


CITY_CHILD = r"""
import json, resource, sys
import numpy as np
from missionplan.planners import _astar

nx, ny, nz = 4000, 4000, 60
rng = np.random.default_rng(7)
lo = np.full((nx, ny), 65535, np.uint16)
hi = np.zeros((nx, ny), np.uint16)
# a few thousand towers of 5 x 5 columns, ground to 40 cells, scattered over the whole map
for i, j in rng.integers(0, nx - 5, (3000, 2)):
    lo[i:i + 5, j:j + 5], hi[i:i + 5, j:j + 5] = 0, 40
s, g = (1000, 1000, 10), (1707, 1707, 10)  # 1000 cells of 2 m: 2 km apart
# and one long slab across the route up to the top of the grid, so the search must go round
for d in range(-30, 30):
    lo[1353 + d, 1353 - d], hi[1353 + d, 1353 - d] = 0, nz - 1
    lo[1354 + d, 1353 - d], hi[1354 + d, 1353 - d] = 0, nz - 1
lo[s[0], s[1]] = lo[g[0], g[1]] = 65535
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
cells, cost, expanded, _ = _astar.search(lo, hi, (nx, ny, nz), 1, s, g, 1, None, 0)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
path = np.asarray(cells).reshape(-1, 3)
k = path[:, 2]
blocked = (k < 1) | ((lo[path[:, 0], path[:, 1]] <= k) & (k <= hi[path[:, 0], path[:, 1]]))
steps = np.abs(np.diff(path, axis=0))
json.dump({"grown_kb": after - before, "cost": cost, "expanded": expanded, "blocked": int(blocked.sum()),
           "ends": [path[0].tolist(), path[-1].tolist()], "max_step": int(steps.max()),
           "length": float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())}, sys.stdout)
"""


def test_a_city_sized_sparse_grid_allocates_no_dense_state() -> None:
    """4000 x 4000 x 60 cells (0.96 G) and a 2 km route round a slab: dense state would take
    9.6 GB; the paged state (with the open list) must stay a small fraction of even one byte
    a cell. Run in a fresh process so that its peak RSS is this search's alone."""
    out = subprocess.run([sys.executable, "-c", CITY_CHILD], capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    voxels = 4000 * 4000 * 60
    assert r["grown_kb"] * 1024 < voxels / 10, f"peak RSS grew {r['grown_kb'] / 1024:.0f} MB"
    assert r["ends"] == [[1000, 1000, 10], [1707, 1707, 10]]
    assert r["blocked"] == 0 and r["max_step"] == 1
    assert r["length"] == pytest.approx(r["cost"], rel=1e-12)
    assert r["cost"] > 707 * SQRT2 + 10  # the way round the slab
    assert r["expanded"] > 100_000


def test_deterministic_and_progress_reported() -> None:
    rng = np.random.default_rng(3)
    lo, hi, _ = random_columns(rng, (40, 40, 10), 0.3)
    free_ends(lo, hi, (0, 0, 0), (39, 39, 9))
    seen: list[int] = []
    first = search(lo, hi, 10, 0, (0, 0, 0), (39, 39, 9), progress=seen.append, every=100)
    second = search(lo, hi, 10, 0, (0, 0, 0), (39, 39, 9), every=100)
    assert first == second and first[0] is not None
    assert seen and seen == sorted(seen) and seen[0] == 100
    paged: list[int] = []
    assert search(lo, hi, 10, 0, (0, 0, 0), (39, 39, 9), progress=paged.append, every=100, dense_limit=PAGED) == first
    assert paged == seen


def test_an_exception_in_progress_stops_the_search() -> None:
    lo = np.full((30, 30), NONE, np.uint16)
    hi = np.zeros((30, 30), np.uint16)

    def stop(n: int) -> None:
        raise KeyboardInterrupt

    for limit in (DENSE, PAGED):
        with pytest.raises(KeyboardInterrupt):
            search(lo, hi, 30, 0, (0, 0, 0), (29, 29, 29), 0, progress=stop, every=10, dense_limit=limit)


def test_bad_arguments_raise_not_crash() -> None:
    lo = np.full((4, 4), NONE, np.uint16)
    hi = np.zeros((4, 4), np.uint16)
    with pytest.raises(ValueError, match="outside the grid"):
        _astar.search(lo, hi, (4, 4, 4), 0, (0, 0, 0), (4, 0, 0), 1, None, 0)
    with pytest.raises(ValueError, match="does not match"):
        _astar.search(lo, hi, (5, 4, 4), 0, (0, 0, 0), (1, 1, 1), 1, None, 0)
    with pytest.raises(ValueError, match="does not match"):
        _astar.search(lo.astype(np.int32), hi, (4, 4, 4), 0, (0, 0, 0), (1, 1, 1), 1, None, 0)
    with pytest.raises(ValueError, match="does not match"):
        _astar.search(lo, hi.astype(">u2"), (4, 4, 4), 0, (0, 0, 0), (1, 1, 1), 1, None, 0)
    with pytest.raises((ValueError, BufferError)):
        _astar.search(np.full((4, 8), NONE, np.uint16)[:, ::2], hi, (4, 4, 4), 0, (0, 0, 0), (1, 1, 1), 1, None, 0)
    with pytest.raises(ValueError, match="heuristic"):
        _astar.search(lo, hi, (4, 4, 4), 0, (0, 0, 0), (1, 1, 1), 7, None, 0)
    with pytest.raises(ValueError, match="too large"):
        _astar.search(lo, hi, (4, 4, 70000), 0, (0, 0, 0), (1, 1, 1), 1, None, 0)


def test_euclidean_and_octile_agree_on_cost_octile_expands_less() -> None:
    rng = np.random.default_rng(5)
    lo, hi, ground = random_columns(rng, (60, 60, 12), 0.25)
    s, g = (0, 0, 2), (59, 59, 11)
    free_ends(lo, hi, s, g)
    _, c_e, n_e = search(lo, hi, 12, ground, s, g, 0)
    _, c_o, n_o = search(lo, hi, 12, ground, s, g, 1)
    assert np.isfinite(c_o) and c_e == pytest.approx(c_o, rel=1e-12)
    assert n_o < n_e


def boxes(rng: np.random.Generator, count: int, extent: float, top: tuple[float, float]) -> Buildings:
    """Random axis-aligned box buildings in local metres."""
    x, y = rng.uniform(0, extent, (2, count))
    w, d = rng.uniform(2, 8, (2, count))
    return Buildings(
        footprints=shapely.box(x, y, x + w, y + d),
        bottoms=np.zeros(count),
        tops=rng.uniform(*top, count),
        feature_index=np.arange(count),
        names=[None] * count,
    )


def test_planner_raises_no_path_when_walled_off() -> None:
    wall = Buildings(
        footprints=np.array([shapely.box(9.5, -5, 10.5, 25)]),
        bottoms=np.zeros(1),
        tops=np.full(1, 100.0),
        feature_index=np.arange(1),
        names=[None],
    )
    space = build_voxel_map(wall, Region(0, 0, 20, 20), 1.0, 1.0, 0.0, 10.0)
    with pytest.raises(NoPathFound, match="no free path"):
        make_planner("astar").solve(space, np.array([1.5, 1.5, 1.5]), np.array([18.5, 18.5, 1.5]), None)


def test_the_planned_grid_path_is_free_on_the_map_leg_by_leg() -> None:
    """Diagonal steps past blocked corners pass the map's own segment check (no rounding misses)."""
    rng = np.random.default_rng(9)
    space = build_voxel_map(boxes(rng, 60, 80.0, (4, 14)), Region(0.123, -0.789, 85.1, 85.0), 1.7, 1.0, 1.7, 8 * 1.7)
    start, goal = space.center_of([[0, 0, 1], [49, 49, 7]])
    out = make_planner("astar").solve(space, start, goal, None)
    legs_free = space.segments_free(out.path[:-1], out.path[1:])
    assert legs_free.all(), np.flatnonzero(~legs_free)


@pytest.mark.parametrize("dense_limit", [DENSE, PAGED], ids=["dense", "paged"])
@pytest.mark.parametrize(
    ("shape", "s", "g"),
    [
        ((200, 120, 30), (0, 0, 0), (199, 77, 13)),
        ((90, 90, 40), (5, 7, 3), (80, 61, 31)),
        ((64, 64, 64), (0, 0, 0), (63, 40, 21)),
    ],
)
def test_ties_on_f_go_toward_the_goal_so_an_open_grid_expands_only_its_path(
    dense_limit: int, shape: tuple[int, int, int], s: tuple, g: tuple
) -> None:
    """Every node between the ends of an obstacle-free box has f equal to the optimum, up to the
    last bits of g's summing: ordered by f alone A* expanded that whole plateau (40,851 nodes for
    the first box, 199 steps long); with f rounded and ties taken nearest the goal, only the path."""
    lo, hi = np.full(shape[:2], NONE, np.uint16), np.zeros(shape[:2], np.uint16)
    cells, cost, expanded, _ = _astar.search(lo, hi, shape, 0, s, g, 1, None, 0, dense_limit)
    d = np.sort(np.abs(np.subtract(g, s)))
    assert cost == pytest.approx(np.sqrt(3) * d[0] + SQRT2 * (d[1] - d[0]) + (d[2] - d[1]), rel=1e-12)
    assert expanded == len(cells) // 3 - 1 == d[2]


@pytest.mark.parametrize("dense_limit", [DENSE, PAGED], ids=["dense", "paged"])
@pytest.mark.parametrize("seed", range(4))
def test_weighted_search_on_a_larger_map_keeps_its_bound_and_order(seed: int, dense_limit: int) -> None:
    """Weighted A* keeps its own open list (buckets that move back as keys fall, a scan for the
    least): within the weight of the optimum, and as deterministic as the plain search."""
    rng = np.random.default_rng(300 + seed)
    lo, hi, ground = random_columns(rng, (48, 40, 10), 0.45)
    s, g = (0, 0, 2), (47, 39, 5)
    free_ends(lo, hi, s, g)
    occ = dense_of(lo, hi, 10, ground)
    expected = grid_dijkstra(occ, s, g)
    args = (lo, hi, (*lo.shape, 10), ground, s, g, 1, None, 0, dense_limit)
    for weight in (1.05, 1.2, 2.0):
        cells, cost, expanded, _ = _astar.search(*args, weight=weight)
        if not np.isfinite(expected):
            assert cells is None and np.isinf(cost)
            continue
        assert expected - 1e-9 <= cost <= weight * expected + 1e-9
        assert_valid_path(cells, cost, occ, s, g)
        assert _astar.search(*args, weight=weight)[:3] == (cells, cost, expanded)


@pytest.mark.parametrize("dense_limit", [DENSE, PAGED], ids=["dense", "paged"])
@pytest.mark.parametrize("seed", range(8))
def test_weighted_search_stays_within_its_weight_of_the_optimum(seed: int, dense_limit: int) -> None:
    rng = np.random.default_rng(100 + seed)
    lo, hi, ground = random_columns(rng, (20, 16, 8), 0.6)
    s, g = (0, 0, 1), (19, 15, 3)
    free_ends(lo, hi, s, g)
    occ = dense_of(lo, hi, 8, ground)
    expected = grid_dijkstra(occ, s, g)
    args = (lo, hi, (*lo.shape, 8), ground, s, g, 1, None, 0, dense_limit)
    cells, cost, expanded, _ = _astar.search(*args, weight=1.5)
    plain = _astar.search(*args)
    if not np.isfinite(expected):
        assert cells is None and np.isinf(cost)
        return
    assert expected - 1e-9 <= cost <= 1.5 * expected + 1e-9
    assert_valid_path(cells, cost, occ, s, g)
    assert expanded <= plain[2], "weighting the heuristic expands no more here"
    stopped = _astar.search(*args, max_expanded=3)
    assert stopped[0] is None and np.isnan(stopped[1]) and stopped[2] == 3, "the budget stops it, cost nan"


@pytest.mark.parametrize("dense_limit", [DENSE, PAGED], ids=["dense", "paged"])
@pytest.mark.parametrize("seed", range(8))
def test_a_search_out_of_budget_goes_on_weighted_within_the_last_weight(seed: int, dense_limit: int) -> None:
    """The fallback continues the search (no restart): the path stays within the weight it ended
    with of the optimum, every budget but the last is spent in full, and a budget large enough
    changes nothing."""
    rng = np.random.default_rng(300 + seed)
    lo, hi, ground = random_columns(rng, (24, 20, 8), 0.55)
    s, g = (0, 0, 1), (23, 19, 3)
    free_ends(lo, hi, s, g)
    occ = dense_of(lo, hi, 8, ground)
    expected = grid_dijkstra(occ, s, g)
    args = (lo, hi, (*lo.shape, 8), ground, s, g, 1, None, 0, dense_limit)
    plain = _astar.search(*args)
    assert plain[3] == 1.0
    if not np.isfinite(expected):
        assert _astar.search(*args, max_expanded=5, fallback=(1.05, 1.2))[:2] == (None, np.inf)
        return
    for budget, fallback in ((5, (1.05, 1.2)), (15, (1.5,)), (40, (1.05, 1.2)), (2, (1.0, 1.3, 2.0))):
        cells, cost, expanded, weight = _astar.search(*args, max_expanded=budget, fallback=fallback)
        assert weight in (1.0, *fallback)
        assert expected - 1e-9 <= cost <= weight * expected + 1e-9
        assert_valid_path(cells, cost, occ, s, g)
        if weight > 1.0:  # it ran out: each budget before the last weight was spent in full
            stages = (1.0, *fallback).index(weight)
            assert expanded >= stages * budget
    assert _astar.search(*args, max_expanded=plain[2] + 1, fallback=(1.05,)) == plain
    with pytest.raises(ValueError):
        _astar.search(*args, max_expanded=3, fallback=(0.9,))


def test_the_planner_turns_to_weighted_a_star_past_its_budget() -> None:
    rng = np.random.default_rng(7)
    lo, hi, _ = random_columns(rng, (30, 30, 6), 0.5)
    lo[0, 0], hi[0, 0], lo[-1, -1], hi[-1, -1] = NONE, 0, NONE, 0
    from geo.voxels import VoxelMap

    space = VoxelMap(lo, hi, 6, 0, np.zeros(3), 1.0, 0.0, 0.0, 6.0)
    ends = np.array([0.5, 0.5, 0.5]), np.array([29.5, 29.5, 0.5])
    optimal = AStar(max_expanded=0).solve(space, *ends, None)
    fallback = AStar(max_expanded=20).solve(space, *ends, None)
    assert optimal.stats["weight"] == 1.0 and fallback.stats["weight"] in (1.05, 1.2)
    assert fallback.stats["nodes_expanded"] > 20
    bound = fallback.stats["weight"] * optimal.stats["grid_path_cost_m"] + 1e-9
    assert optimal.stats["grid_path_cost_m"] <= fallback.stats["grid_path_cost_m"] <= bound
    assert space.path_free(fallback.path[1:-1])

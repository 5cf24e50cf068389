"""The ground grid's range bounds and the terrain clearance, against oracles written here.

Range bounds: brute force over the posts. Clearance: closed forms for a tilted plane, a ridge
and a valley (bilinear surfaces that are exactly those shapes), and for rough ground a dense
sampling of the surface refined by Nelder-Mead (an upper bound of the true distance, tight to
the optimiser's precision).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from geo.terrain.clearance import CLEARANCE_TOL
from geo.terrain.dem import terrain_clearance
from geo.terrain.ground import GroundGrid
from tests.helpers import clamped_bilinear

TOL = CLEARANCE_TOL


def test_range_bounds_match_brute_force_over_the_posts() -> None:
    rng = np.random.default_rng(0)
    z = rng.normal(0, 5, (37, 53))
    g = GroundGrid(100.0, -50.0, 4.0, z)
    n = 3000
    x0, y0 = rng.uniform(80, 270, n), rng.uniform(-70, 170, n)
    x1, y1 = x0 + rng.exponential(12, n), y0 + rng.exponential(12, n)
    hi, lo = g.highest(x0, y0, x1, y1), g.lowest(x1, y1, x0, y0)  # corners in either order
    for k in range(n):
        i0, i1 = np.clip([np.floor((x0[k] - 100) / 4), np.ceil((x1[k] - 100) / 4)], 0, 36).astype(int)
        j0, j1 = np.clip([np.floor((y0[k] + 50) / 4), np.ceil((y1[k] + 50) / 4)], 0, 52).astype(int)
        assert hi[k] == z[i0 : i1 + 1, j0 : j1 + 1].max() and lo[k] == z[i0 : i1 + 1, j0 : j1 + 1].min()
    # the bounds hold for the surface: dense samples of it never leave them
    for k in range(200):
        sx, sy = np.meshgrid(np.linspace(x0[k], x1[k], 25), np.linspace(y0[k], y1[k], 25))
        h = clamped_bilinear(z, 100.0, -50.0, 4.0, sx, sy)
        assert lo[k] <= h.min() + 1e-12 and h.max() <= hi[k] + 1e-12
    assert g.highest(-1e6, -1e6, 1e6, 1e6)[0] == z.max() and g.lowest(-1e6, -1e6, 1e6, 1e6)[0] == z.min()


def test_grid_basics() -> None:
    z = np.arange(12.0).reshape(3, 4)
    g = GroundGrid(0.0, 0.0, 2.0, z)
    z[0, 0] = 99.0
    assert g.z[0, 0] == 0.0, "the grid keeps its own copy"
    with pytest.raises(ValueError):
        g.z[0, 0] = 5.0
    assert g == GroundGrid(0.0, 0.0, 2.0, np.arange(12.0).reshape(3, 4)) and hash(g) == hash(GroundGrid(0, 0, 2, g.z))
    assert g != GroundGrid(0.0, 0.0, 2.0, g.z + 1)
    assert g.at(3.0, 5.0)[()] == pytest.approx(clamped_bilinear(g.z, 0, 0, 2, np.array(3.0), np.array(5.0))[()])
    assert g.at(-10.0, 100.0)[()] == g.z[0, -1], "clamped beyond the posts"
    flat = GroundGrid.flat(-50, -20, 80, 40, height=3.0)
    assert flat.is_flat and not g.is_flat and flat.at(79.0, 39.0)[()] == 3.0
    for bad in (np.zeros((1, 4)), np.full((2, 2), np.nan)):
        with pytest.raises(ValueError):
            GroundGrid(0.0, 0.0, 1.0, bad)
    with pytest.raises(ValueError):
        g.highest(np.nan, 0, 1, 1)


def grid_of(shape: object, step: float = 10.0, half: float = 300.0) -> GroundGrid:
    xs = np.arange(-half, half + step / 2, step)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    return GroundGrid(-half, -half, step, shape(x, y))  # type: ignore[operator]


def check(result: np.ndarray, truth: np.ndarray, reach: float) -> None:
    capped = np.minimum(truth, reach)
    assert (result <= capped + 1e-9).all(), f"overstated by {np.max(result - capped)}"
    assert (result >= capped - TOL - 1e-9).all(), f"loose by {np.max(capped - result)}"


def random_points(
    rng: np.random.Generator, n: int, ground: GroundGrid, spread: float, up: tuple[float, float]
) -> np.ndarray:
    x, y = rng.uniform(-spread, spread, (2, n))
    return np.column_stack([x, y, ground.at(x, y) + rng.uniform(*up, n)])


def test_clearance_over_a_tilted_plane_is_the_distance_to_the_plane() -> None:
    b, c = 0.35, -0.6
    ground = grid_of(lambda x, y: 12 + b * x + c * y)
    p = random_points(np.random.default_rng(1), 2000, ground, 150, (-5, 60))
    truth = np.maximum(p[:, 2] - (12 + b * p[:, 0] + c * p[:, 1]), 0) / np.sqrt(1 + b * b + c * c)
    check(terrain_clearance(p, ground, 40.0), truth, 40.0)


def test_clearance_to_a_ridge_and_a_valley() -> None:
    k, h = 0.8, 40.0
    ridge = grid_of(lambda x, y: h - k * np.abs(x))
    valley = grid_of(lambda x, y: k * np.abs(x))
    rng = np.random.default_rng(2)
    p = np.column_stack([rng.uniform(-60, 60, 3000), rng.uniform(-100, 100, 3000), rng.uniform(-10, 90, 3000)])
    ax, pz = np.abs(p[:, 0]), p[:, 2]
    face = (pz - h + k * ax) / np.sqrt(1 + k * k)  # to the face on the point's side, where its foot is on that face
    foot = ax - k * face / np.sqrt(1 + k * k)  # the foot of the perpendicular, along the outward normal (k, 1)
    apex = np.hypot(ax, pz - h)
    to_ridge = np.where(pz <= h - k * ax, 0.0, np.where(foot >= 0, face, apex))
    check(terrain_clearance(p, ridge, 30.0), to_ridge, 30.0)
    to_valley = np.minimum(*(np.maximum(pz - k * s * p[:, 0], 0) / np.sqrt(1 + k * k) for s in (-1, 1)))
    check(terrain_clearance(p, valley, 30.0), to_valley, 30.0)


def test_clearance_on_flat_ground_below_ground_and_beyond_reach() -> None:
    ground = GroundGrid.flat(-100, -100, 100, 100, height=5.0)
    p = np.array([[0, 0, 17.5], [50, -20, 5.0], [10, 10, -3.0], [0, 0, 500.0], [1e4, -1e4, 25.0]])
    assert terrain_clearance(p, ground, 50.0).tolist() == [12.5, 0.0, 0.0, 50.0, 20.0]


def test_clearance_over_rough_ground_never_overstates_and_is_tight() -> None:
    rng = np.random.default_rng(7)
    z = rng.normal(0, 6, (14, 14))  # sharp: metres of twist in every 10 m cell
    ground = GroundGrid(0.0, 0.0, 10.0, z)
    reach = 20.0
    p = np.column_stack([rng.uniform(-15, 145, 60), rng.uniform(-15, 145, 60), rng.uniform(-12, 25, 60)])
    result = terrain_clearance(p, ground, reach)
    for (x, y, pz), got in zip(p, result, strict=True):

        def dist(q: np.ndarray, x: float = x, y: float = y, pz: float = pz) -> float:
            h = clamped_bilinear(z, 0.0, 0.0, 10.0, np.array(q[0]), np.array(q[1]))[()]
            return float(np.sqrt((q[0] - x) ** 2 + (q[1] - y) ** 2 + max(pz - h, 0.0) ** 2))

        gx, gy = np.meshgrid(np.linspace(x - reach, x + reach, 321), np.linspace(y - reach, y + reach, 321))
        d = np.sqrt((gx - x) ** 2 + (gy - y) ** 2 + np.maximum(pz - clamped_bilinear(z, 0, 0, 10, gx, gy), 0) ** 2)
        start = np.unravel_index(np.argmin(d), d.shape)
        refined = minimize(dist, [gx[start], gy[start]], method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-9})
        oracle = min(float(d.min()), float(refined.fun), reach)  # at or above the true distance
        assert got <= oracle + 1e-9
        assert got >= oracle - TOL - 2e-3


def test_clearance_rejects_bad_input() -> None:
    ground = GroundGrid.flat(0, 0, 10, 10)
    with pytest.raises(ValueError):
        terrain_clearance([[0, 0, np.nan]], ground, 10.0)
    with pytest.raises(ValueError):
        terrain_clearance([[0, 0, 1.0]], ground, 0.0)
    assert terrain_clearance(np.zeros((0, 3)), ground, 10.0).shape == (0,)

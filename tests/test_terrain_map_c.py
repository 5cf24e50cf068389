"""geo.terrain._terrain (C) against the numpy reference of geo.terrain.columns: the same bits, every column.

Random bilinear grounds with post spacings below, at and far above the cell size, origins off
the cell lattice (and on it, where posts fall exactly on cell edges), grids smaller than the map
so that the clamped ground outside the posts counts, windows from none to wider than the map,
and limits that clip the floor and the ceiling at both ends.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.lib.stride_tricks import sliding_window_view

from geo.terrain import _terrain  # type: ignore[attr-defined]
from geo.terrain.columns import (
    CLEARANCE_MARGIN,
    _column_extremes_reference,
    _terrain_columns_reference,
    column_extremes,
    terrain_columns,
)
from geo.terrain.ground import GroundGrid

STEP_OVER_R = [0.3, 0.5, 1.0, 1.7, 4.0, 15.0]  # post spacing over cell size: finer, equal, much coarser


def random_ground(rng: np.random.Generator, r: float, aligned: bool) -> GroundGrid:
    step = r * float(rng.choice(STEP_OVER_R))
    mx, my = (int(v) for v in rng.integers(2, 14, 2))
    if aligned:  # posts on cell edges: lattice lines that coincide
        x0, y0 = -r * float(rng.integers(0, 4)), -r * float(rng.integers(0, 4))
    else:
        x0, y0 = float(rng.uniform(-12, 6)), float(rng.uniform(-12, 6))
    z = rng.uniform(-20, 40, (mx, my))
    if rng.random() < 0.3:
        z = np.round(z)  # ties between lattice values
    return GroundGrid(x0, y0, step, z)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    r=st.sampled_from([0.5, 1.0, 2.0, 3.3]),
    aligned=st.booleans(),
    cells_d=st.sampled_from([0.0, 0.4, 1.0, 2.5, 7.0]),
)
def test_columns_match_the_reference_bit_for_bit(seed: int, r: float, aligned: bool, cells_d: float) -> None:
    rng = np.random.default_rng(seed)
    g = random_ground(rng, r, aligned)
    nx, ny, nz = int(rng.integers(1, 40)), int(rng.integers(1, 30)), int(rng.integers(1, 70))
    ox = 0.0 if aligned else float(rng.uniform(-15, 5))
    oy = 0.0 if aligned else float(rng.uniform(-15, 5))
    oz = float(rng.uniform(-30, 0))
    d = cells_d * r * float(rng.uniform(0.9, 1.1)) if cells_d else 0.0
    min_alt, max_alt = float(rng.uniform(0, 15)), float(rng.uniform(0, 60))
    args = (g, ox, oy, oz, r, (nx, ny, nz), d, min_alt, max_alt)
    below, top = terrain_columns(*args)
    ref_below, ref_top = _terrain_columns_reference(*args)
    assert below.dtype == top.dtype == np.uint16
    np.testing.assert_array_equal(below, ref_below)
    np.testing.assert_array_equal(top, ref_top)
    assert below.max() <= nz and top.max() <= nz - 1


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.sampled_from([0.7, 2.0, 2.5]), aligned=st.booleans())
def test_extremes_match_the_reference_bit_for_bit(seed: int, r: float, aligned: bool) -> None:
    rng = np.random.default_rng(seed)
    g = random_ground(rng, r, aligned)
    nx, ny = int(rng.integers(1, 50)), int(rng.integers(1, 50))
    ox = 0.0 if aligned else float(rng.uniform(-15, 5))
    oy = 0.0 if aligned else float(rng.uniform(-15, 5))
    tmax, tmin = column_extremes(g, ox, oy, r, nx, ny)
    ref_max, ref_min = _column_extremes_reference(g, ox, oy, r, nx, ny)
    np.testing.assert_array_equal(tmax, ref_max)
    np.testing.assert_array_equal(tmin, ref_min)
    assert (tmin <= tmax).all()


@pytest.mark.parametrize("d", [0.0, 1.0, 4.9, 12.0, 40.0])
def test_floors_follow_the_rule_with_a_plain_window(d: float) -> None:
    """The rule written out with a brute-force window over the padded extremes (windows up to
    wider than the map), rather than either implementation's sliding maximum."""
    rng = np.random.default_rng(7)
    r, nx, ny, nz, oz, min_alt, max_alt = 1.5, 23, 17, 40, -12.0, 3.0, 30.0
    g = GroundGrid(-4.3, 2.2, 2.9, rng.uniform(-10, 20, (9, 6)))
    q = max(0, math.ceil(d / r - 1e-9))
    tmax_p, tmin_p = _column_extremes_reference(g, 1.1, 3.7, r, nx + 2 * q, ny + 2 * q, (-q, -q))
    grown = sliding_window_view(tmax_p, (2 * q + 1, 2 * q + 1)).max(axis=(2, 3))
    tmax, tmin = tmax_p[q : q + nx, q : q + ny], tmin_p[q : q + nx, q : q + ny]
    bound = np.maximum(tmax + min_alt, grown + d + CLEARANCE_MARGIN)
    ceiling = np.floor((tmin + max_alt - oz) / r + 1e-9) - 1
    count = np.maximum(np.ceil((bound - oz) / r - 1e-9), (ceiling < 0).astype(float))
    below, top = terrain_columns(g, 1.1, 3.7, oz, r, (nx, ny, nz), d, min_alt, max_alt)
    np.testing.assert_array_equal(below, np.clip(count, 0, nz))
    np.testing.assert_array_equal(top, np.clip(ceiling, 0, nz - 1))


def test_a_plane_is_exact_at_the_corners() -> None:
    """On a tilted plane the extremes of a square are at its corners, known in closed form."""
    r, nx, ny = 2.0, 12, 9
    xs, ys = np.arange(8) * 5.0, np.arange(7) * 5.0
    g = GroundGrid(0.0, 0.0, 5.0, 0.5 * xs[:, None] - 0.25 * ys[None, :] + 3.0)
    tmax, tmin = column_extremes(g, 1.0, 1.0, r, nx, ny)
    x0 = 1.0 + r * np.arange(nx)[:, None]
    y0 = 1.0 + r * np.arange(ny)[None, :]
    np.testing.assert_allclose(tmax, 0.5 * (x0 + r) - 0.25 * y0 + 3.0, atol=1e-12)
    np.testing.assert_allclose(tmin, 0.5 * x0 - 0.25 * (y0 + r) + 3.0, atol=1e-12)


def test_bad_arguments_are_refused() -> None:
    g = GroundGrid(0.0, 0.0, 1.0, np.zeros((3, 3)))
    below, top = np.empty((4, 4), np.uint16), np.empty((4, 4), np.uint16)
    limits = (1, 1.0, 0.0, 10.0)
    with pytest.raises(ValueError):  # outputs smaller than the map
        _terrain.columns(below, top, g.z, g.shape, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (5, 4, 10), *limits)
    with pytest.raises(ValueError):  # posts that are not mx * my
        _terrain.columns(below, top, g.z, (3, 4), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (4, 4, 10), *limits)
    with pytest.raises(ValueError):  # no layers
        _terrain.columns(below, top, g.z, g.shape, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (4, 4, 0), *limits)
    with pytest.raises(ValueError):  # a cell size that is not positive
        _terrain.columns(below, top, g.z, g.shape, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0), (4, 4, 10), *limits)
    with pytest.raises(TypeError):  # read-only outputs
        _terrain.extremes(g.z, g.z, g.z, g.shape, (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (3, 3))

"""The ground in the column map: each column's floor and ceiling from a bilinear ``GroundGrid``.

With terrain, a cell (i, j, k) of the map is free only if every point of its closed box is

- at least ``min_alt`` above the ground under it (AGL): true when the cell's bottom is at or
  above T_max(S) + min_alt, with S the column's closed square and T_max(S) the highest
  ground over it;
- at least d from the terrain solid (every point at or below the bilinear surface): a solid
  point within d of a point p of the box lies horizontally within d of S, so at most
  G = T_max(S grown by d) high, and the box is safe when its bottom is at or above G + d
  (the vertical gap alone is d);
- at most ``max_alt`` above the ground under it: true when the cell's top is at or below
  T_min(S) + max_alt.

So each column gets a floor (blocked from k = 0 up to max(T_max(S) + min_alt, G + d)) and a
ceiling (``top``: the highest cell whose top is within T_min(S) + max_alt). Both are
conservative: the bounds hold for every point of the cell, whichever point of S it stands on.

T_max and T_min over a square are exact for the bilinear surface, not post bounds: between
consecutive grid lines (cell edges and post lines) the surface is bilinear in one post cell
(or, outside the posts, clamped), so its extremes over each such piece lie at the piece's
corners, and the extremes over a square are those over the lattice of cell edges and post
lines inside it. The grown square is taken in whole cells, ceil(d / r) on each side (a superset,
so an upper bound again).

``geo.terrain._terrain`` (C) does the work: it sweeps the lattice one line at a time and takes the grown
maximum as a separable sliding maximum, O(columns log(d / r) + posts) in all. The numpy versions below
(``_column_extremes_reference``, ``_terrain_columns_reference``: the lattice a band of columns at
a time) are kept as the tests' reference; both compute every lattice value with the same
operations, so the two agree to the last bit. Column i's edges are ``ox + r * i`` in both.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from geo.terrain import _terrain  # type: ignore[attr-defined]
from geo.terrain.ground import GroundGrid

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

BAND_CELLS = 256  # columns of cells per band of the lattice: bounds the scratch memory
CLEARANCE_MARGIN = 1e-6  # metres added to d vertically: the traversal clips cell corners by 1e-9 cells


def vertical_span(ground: GroundGrid, xmin: float, ymin: float, xmax: float, ymax: float) -> tuple[float, float]:
    """Bounds (lowest, highest) of the ground over a box: the posts of the post cells it touches."""
    low = float(np.min(ground.lowest(xmin, ymin, xmax, ymax)))
    high = float(np.max(ground.highest(xmin, ymin, xmax, ymax)))
    return low, high


def vertical_origin(lowest: float, resolution: float) -> float:
    """The map's z origin: at or below ``lowest`` and 0, a whole number of cells below 0."""
    return min(0.0, math.floor(lowest / resolution) * resolution)


def _axis(
    origin: float, r: float, first: int, n: int, post0: float, step: float, m: int
) -> tuple[FloatArray, IntArray, IntArray, FloatArray]:
    """Lattice coordinates along one axis: the n + 1 cell edges origin + r * (first + k) and the
    post lines between them.

    Returns the sorted coordinates, the index of each cell edge among them, and each coordinate's
    post cell and weight (clamped outside the posts, as ``GroundGrid`` does)."""
    edges = origin + r * np.arange(first, first + n + 1, dtype=np.float64)
    posts = post0 + step * np.arange(m, dtype=np.float64)
    inner = posts[(posts > edges[0]) & (posts < edges[-1])]
    coords = np.union1d(edges, inner)
    at = np.searchsorted(coords, edges).astype(np.int64)
    f = np.clip((coords - post0) / step, 0.0, m - 1.0)
    a = np.minimum(np.floor(f).astype(np.int64), m - 2)
    return coords, at, a, f - a


def _reduce_cells(values: FloatArray, at: IntArray, axis: int, maximum: bool) -> FloatArray:
    """Extremes of ``values`` along ``axis`` over each cell's closed lattice range [at[c], at[c + 1]]:
    its two edges, then the post lines inside it (few, and consecutive), a rank at a time."""
    ufunc = np.maximum if maximum else np.minimum
    out: FloatArray = ufunc(np.take(values, at[:-1], axis=axis), np.take(values, at[1:], axis=axis))
    inner = np.setdiff1d(np.arange(at[0], at[-1] + 1), at)
    if len(inner):
        cell = np.searchsorted(at, inner) - 1
        rank = np.arange(len(inner)) - np.searchsorted(cell, cell)  # how many of its cell's come before it
        for k in range(int(rank.max()) + 1):
            pick = rank == k
            index: list[slice | IntArray] = [slice(None)] * values.ndim
            index[axis] = cell[pick]
            target = tuple(index)
            out[target] = ufunc(out[target], np.take(values, inner[pick], axis=axis))
    return out


def column_extremes(
    ground: GroundGrid, ox: float, oy: float, r: float, nx: int, ny: int
) -> tuple[FloatArray, FloatArray]:
    """(T_max, T_min), each (nx, ny): the exact highest and lowest bilinear ground over each
    closed column square [ox + i r, ox + (i + 1) r] x [oy + j r, oy + (j + 1) r]."""
    tmax = np.empty((nx, ny))
    tmin = np.empty((nx, ny))
    if nx > 0 and ny > 0:
        g = ground
        _terrain.extremes(tmax, tmin, g.z, g.shape, (g.x0, g.y0, g.step), (float(ox), float(oy), float(r)), (nx, ny))
    return tmax, tmin


def _column_extremes_reference(
    ground: GroundGrid, ox: float, oy: float, r: float, nx: int, ny: int, first: tuple[int, int] = (0, 0)
) -> tuple[FloatArray, FloatArray]:
    """``column_extremes`` in numpy, for the columns first[0] .. first[0] + nx - 1 by
    first[1] .. first[1] + ny - 1 (column i's square starting at ox + r * i)."""
    mx, my = ground.shape
    z = ground.z
    _, at_x, ia, tx = _axis(ox, r, first[0], nx, ground.x0, ground.step, mx)
    _, at_y, jb, ty = _axis(oy, r, first[1], ny, ground.y0, ground.step, my)
    # the surface along each lattice y, for every post column: (mx, len(ys))
    along_y = z[:, jb] * (1.0 - ty) + z[:, jb + 1] * ty
    tmax = np.empty((nx, ny))
    tmin = np.empty((nx, ny))
    for i0 in range(0, nx, BAND_CELLS):
        i1 = min(i0 + BAND_CELLS, nx)
        rows = slice(int(at_x[i0]), int(at_x[i1]) + 1)
        w = tx[rows, None]
        lattice = along_y[ia[rows]] * (1.0 - w) + along_y[ia[rows] + 1] * w
        local = at_x[i0 : i1 + 1] - at_x[i0]
        for maximum, out in ((True, tmax), (False, tmin)):
            per_row = _reduce_cells(lattice, at_y, 1, maximum)
            out[i0:i1] = _reduce_cells(per_row, local, 0, maximum)
    return tmax, tmin


def _window_max(a: FloatArray, q: int, nx: int, ny: int) -> FloatArray:
    """out[i, j] = max of a[i : i + 2q + 1, j : j + 2q + 1] for a of shape (nx + 2q, ny + 2q)."""
    rows = a[0:nx].copy()
    for s in range(1, 2 * q + 1):
        np.maximum(rows, a[s : s + nx], out=rows)
    out = rows[:, 0:ny].copy()
    for s in range(1, 2 * q + 1):
        np.maximum(out, rows[:, s : s + ny], out=out)
    return out


def _window_q(safety_distance: float, r: float) -> tuple[int, float]:
    """The grown square's cells on each side, ceil(d / r), and the vertical clearance."""
    return max(0, math.ceil(safety_distance / r - 1e-9)), float(safety_distance) + CLEARANCE_MARGIN


def terrain_columns(
    ground: GroundGrid,
    ox: float,
    oy: float,
    oz: float,
    r: float,
    shape: tuple[int, int, int],
    safety_distance: float,
    min_alt: float,
    max_alt: float,
) -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint16]]:
    """Each column's floor and ceiling, as uint16 (nx, ny) arrays: ``below``, how many cells from
    k = 0 up are blocked by the ground (0 to nz), and ``top``, the highest cell that ``max_alt``
    allows (0 to nz - 1; a column with no cell under its ceiling gets below >= 1).

    In C (``geo.terrain._terrain.columns``), the same to the bit as ``_terrain_columns_reference``."""
    nx, ny, nz = shape
    q, clearance = _window_q(safety_distance, r)
    below = np.empty((nx, ny), np.uint16)
    top = np.empty((nx, ny), np.uint16)
    if nx > 0 and ny > 0:
        g = ground
        _terrain.columns(
            below,
            top,
            g.z,
            g.shape,
            (g.x0, g.y0, g.step),
            (float(ox), float(oy), float(oz), float(r)),
            (nx, ny, nz),
            q,
            clearance,
            float(min_alt),
            float(max_alt),
        )
    return below, top


def _terrain_columns_reference(
    ground: GroundGrid,
    ox: float,
    oy: float,
    oz: float,
    r: float,
    shape: tuple[int, int, int],
    safety_distance: float,
    min_alt: float,
    max_alt: float,
) -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint16]]:
    """Each column's floor and ceiling, as uint16 (nx, ny) arrays: ``below``, how many cells from
    k = 0 up are blocked by the ground (0 to nz), and ``top``, the highest cell that ``max_alt``
    allows (0 to nz - 1; a column with no cell under its ceiling gets below >= 1).

    ``terrain_columns`` in numpy, for the tests: a band of columns at a time, so the scratch
    stays a few times a band's size."""
    nx, ny, nz = shape
    q, clearance = _window_q(safety_distance, r)
    below = np.empty((nx, ny), np.uint16)
    top = np.empty((nx, ny), np.uint16)
    for i0 in range(0, nx, BAND_CELLS):
        i1 = min(i0 + BAND_CELLS, nx)
        n = i1 - i0
        tmax_p, tmin_p = _column_extremes_reference(ground, ox, oy, r, n + 2 * q, ny + 2 * q, (i0 - q, -q))
        tmax = tmax_p[q : q + n, q : q + ny]
        grown = _window_max(tmax_p, q, n, ny)
        # blocked while a cell's bottom oz + k r is under the bound: the k < (bound - oz) / r
        np.maximum(tmax + min_alt, grown + clearance, out=grown)
        count = np.ceil((grown - oz) / r - 1e-9)
        # allowed while a cell's top oz + (k + 1) r is within the ceiling
        ceiling = np.floor((tmin_p[q : q + n, q : q + ny] + max_alt - oz) / r + 1e-9) - 1
        np.maximum(count, np.where(ceiling < 0, 1.0, 0.0), out=count)
        below[i0:i1] = np.clip(count, 0, nz)
        top[i0:i1] = np.clip(ceiling, 0, nz - 1)
    return below, top

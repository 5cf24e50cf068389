"""The ground's height in the local frame: elevation posts on a regular grid, bilinear between them.

This is the one terrain type the map, the clearance checks and the mission share. ``geo.terrain.dem``
makes one from an elevation raster; a flat ``GroundGrid`` (all zeros) is today's flat world.
Heights are metres above home's ground, the frame's vertical axis, so home's ground is 0.

A bilinear surface never leaves the range of the four posts around it, so the highest (or
lowest) ground over any area is the highest (or lowest) post of the grid cells that the area
touches: ``highest`` and ``lowest`` are exact bounds, not samples (exact over boxes whose sides
lie on post lines, conservative by at most one cell's slope over other boxes).

Range queries are vectorised: a sparse table along y (level l holds the extreme of 2**l posts
in a row, built once per level on first use) answers each row of a box in O(1), and a
``reduceat`` along x combines the rows, so a query costs O(its width in posts).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_Reduce = Callable[[FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True, eq=False)
class GroundGrid:
    """Post (i, j) stands at (x0 + i * step, y0 + j * step) with height ``z[i, j]``.

    Outside the posts the ground is the nearest edge post's (clamped), which the DEM reader
    avoids by covering the map's region with a margin. ``z`` is copied and made read-only.
    """

    x0: float
    y0: float
    step: float
    z: FloatArray  # (mx, my), metres above home's ground
    _tables: dict[str, list[FloatArray]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        z = np.array(self.z, dtype=np.float64, order="C", copy=True)
        if z.ndim != 2 or z.shape[0] < 2 or z.shape[1] < 2:
            raise ValueError(f"a ground grid needs at least 2 x 2 posts, got shape {z.shape}")
        if not np.isfinite(z).all():
            raise ValueError("ground heights must be finite numbers (fill the DEM's holes first)")
        if not (np.isfinite(self.step) and self.step > 0):
            raise ValueError("the ground grid's post spacing must be positive")
        if not (np.isfinite(self.x0) and np.isfinite(self.y0)):
            raise ValueError("the ground grid's origin must be finite")
        z.flags.writeable = False  # the range tables below are built from it once
        object.__setattr__(self, "z", z)
        for name in ("x0", "y0", "step"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GroundGrid):
            return NotImplemented
        return (self.x0, self.y0, self.step) == (other.x0, other.y0, other.step) and np.array_equal(self.z, other.z)

    def __hash__(self) -> int:
        return hash((self.x0, self.y0, self.step, self.z.shape))

    @classmethod
    def flat(cls, xmin: float, ymin: float, xmax: float, ymax: float, height: float = 0.0) -> GroundGrid:
        """Level ground at ``height`` over a rectangle: today's flat world."""
        step = max(xmax - xmin, ymax - ymin, 1.0)
        return cls(float(xmin), float(ymin), step, np.full((2, 2), float(height)))

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.z.shape[0]), int(self.z.shape[1])

    @property
    def is_flat(self) -> bool:
        """True when every post has the same height (the ground is one level plane)."""
        return bool(self.z.min() == self.z.max())

    def _cell(self, x: FloatArray, y: FloatArray) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
        mx, my = self.shape
        fx = np.clip((np.asarray(x, float) - self.x0) / self.step, 0.0, mx - 1.0)
        fy = np.clip((np.asarray(y, float) - self.y0) / self.step, 0.0, my - 1.0)
        i = np.minimum(np.floor(fx).astype(np.int64), mx - 2)
        j = np.minimum(np.floor(fy).astype(np.int64), my - 2)
        return i, j, fx - i, fy - j

    def at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Bilinear ground height at each (x, y)."""
        xa, ya = np.asarray(x, float), np.asarray(y, float)
        if not (np.isfinite(xa).all() and np.isfinite(ya).all()):
            raise ValueError("ground heights asked at non-finite coordinates")
        i, j, tx, ty = self._cell(xa, ya)
        z = self.z
        low = z[i, j] * (1 - tx) + z[i + 1, j] * tx
        high = z[i, j + 1] * (1 - tx) + z[i + 1, j + 1] * tx
        out: FloatArray = low * (1 - ty) + high * ty
        return out

    def _post_ranges(
        self, xmin: npt.ArrayLike, ymin: npt.ArrayLike, xmax: npt.ArrayLike, ymax: npt.ArrayLike
    ) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        """Index ranges [i0, i1] x [j0, j1] (inclusive) of the posts around each box."""
        a, b, c, d = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float)) for v in (xmin, ymin, xmax, ymax)))
        if not np.isfinite(np.stack([a, b, c, d])).all():
            raise ValueError("ground bounds asked over a box with non-finite corners")
        a, c = np.minimum(a, c), np.maximum(a, c)
        b, d = np.minimum(b, d), np.maximum(b, d)
        i0 = np.floor((a - self.x0) / self.step)
        j0 = np.floor((b - self.y0) / self.step)
        i1 = np.ceil((c - self.x0) / self.step)
        j1 = np.ceil((d - self.y0) / self.step)
        return i0.astype(np.int64), j0.astype(np.int64), i1.astype(np.int64), j1.astype(np.int64)

    def highest(self, xmin: npt.ArrayLike, ymin: npt.ArrayLike, xmax: npt.ArrayLike, ymax: npt.ArrayLike) -> FloatArray:
        """The highest ground over each box: an exact upper bound of the bilinear surface there."""
        return self.post_highest(*self._post_ranges(xmin, ymin, xmax, ymax))

    def lowest(self, xmin: npt.ArrayLike, ymin: npt.ArrayLike, xmax: npt.ArrayLike, ymax: npt.ArrayLike) -> FloatArray:
        """The lowest ground over each box: an exact lower bound of the bilinear surface there."""
        return self.post_lowest(*self._post_ranges(xmin, ymin, xmax, ymax))

    def post_highest(self, i0: npt.ArrayLike, j0: npt.ArrayLike, i1: npt.ArrayLike, j1: npt.ArrayLike) -> FloatArray:
        """The highest post in each inclusive index range; indices beyond the grid clamp to its edge."""
        return self._extreme("max", np.maximum, i0, j0, i1, j1)

    def post_lowest(self, i0: npt.ArrayLike, j0: npt.ArrayLike, i1: npt.ArrayLike, j1: npt.ArrayLike) -> FloatArray:
        """The lowest post in each inclusive index range; indices beyond the grid clamp to its edge."""
        return self._extreme("min", np.minimum, i0, j0, i1, j1)

    def _table(self, kind: str, op: _Reduce, level: int) -> FloatArray:
        """Level ``level`` of the sparse table: entry [i, j] is the extreme of z[i, j : j + 2**level]."""
        levels = self._tables.setdefault(kind, [self.z])
        while len(levels) <= level:
            half = 1 << (len(levels) - 1)
            below = levels[-1]
            levels.append(op(below[:, :-half], below[:, half:]))
        return levels[level]

    def _extreme(self, kind: str, op: _Reduce, *ranges: npt.ArrayLike) -> FloatArray:
        mx, my = self.shape
        i0, j0, i1, j1 = np.broadcast_arrays(*(np.atleast_1d(np.asarray(r, np.int64)) for r in ranges))
        i0, i1 = np.clip(np.minimum(i0, i1), 0, mx - 1), np.clip(np.maximum(i0, i1), 0, mx - 1)
        j0, j1 = np.clip(np.minimum(j0, j1), 0, my - 1), np.clip(np.maximum(j0, j1), 0, my - 1)
        i0, i1, j0, j1 = (a.ravel() for a in (i0, i1, j0, j1))
        out = np.empty(len(i0))
        if not len(i0):
            return out
        level = np.frexp((j1 - j0 + 1).astype(np.float64))[1].astype(np.int64) - 1  # floor(log2(length))
        for lv in np.unique(level):
            sel = np.flatnonzero(level == lv)
            table = self._table(kind, op, int(lv))
            widths = i1[sel] - i0[sel] + 1
            starts = np.cumsum(widths) - widths
            rows = np.repeat(i0[sel] - starts, widths) + np.arange(int(widths.sum()))
            left = np.repeat(j0[sel], widths)
            right = np.repeat(j1[sel] - (1 << int(lv)) + 1, widths)
            per_row = op(table[rows, left], table[rows, right])
            out[sel] = op.reduceat(per_row, starts)  # type: ignore[attr-defined]
        return out

"""The map's size rules: the grid over a region at a resolution, and the budgets it must fit.

With terrain the grid is taller: from (at or below) the lowest ground over the region up to
the highest ground plus ``max_alt``, so the layer count follows the relief, and so do the
column and voxel budgets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from geo.terrain.columns import vertical_origin, vertical_span
from geo.terrain.ground import GroundGrid

FloatArray = npt.NDArray[np.float64]

RESOLUTION_STEPS = (1.0, 2.0, 4.0, 5.0, 8.0, 10.0)
DEFAULT_COLUMN_BUDGET = 64_000_000  # 256 MB of column bounds: 16 km x 16 km at 2 m (a 20 km diagonal route)
FINE_VOXEL_BUDGET = 64_000_000  # finer than 2 m only while the grid has no more voxels than this
MAX_LAYERS = 65534  # nz must stay below EMPTY so that every cell index differs from it
MAX_COLUMNS = 1 << 28  # 1 GiB of column bounds, refused beyond: 16 km x 16 km at 1 m


@dataclass(frozen=True)
class Region:
    """A horizontal rectangle in the local frame (metres)."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float

    @property
    def width(self) -> float:
        return self.xmax - self.xmin

    @property
    def height(self) -> float:
        return self.ymax - self.ymin

    def contains(self, x: float, y: float) -> bool:
        return self.xmin <= x <= self.xmax and self.ymin <= y <= self.ymax

    def including(self, points: FloatArray, pad: float) -> Region:
        """Grown where needed so that each (x, y) point lies at least ``pad`` inside."""
        lo = np.minimum(points.min(axis=0) - pad, [self.xmin, self.ymin])
        hi = np.maximum(points.max(axis=0) + pad, [self.xmax, self.ymax])
        return Region(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def intersection(self, other: Region) -> Region:
        return Region(
            max(self.xmin, other.xmin),
            max(self.ymin, other.ymin),
            min(self.xmax, other.xmax),
            min(self.ymax, other.ymax),
        )


def _span(region: Region, max_alt: float, resolution: float, ground: GroundGrid | None) -> tuple[float, float]:
    """(z origin, metres from it to the highest ceiling) of the grid: max_alt on flat ground, and
    with terrain from (at or below) the lowest ground to (at or above) the highest + max_alt."""
    if ground is None:
        return 0.0, float(max_alt)
    low, high = vertical_span(ground, region.xmin, region.ymin, region.xmax, region.ymax)
    oz = vertical_origin(low, float(resolution))
    return oz, max(high, 0.0) + float(max_alt) - oz


def grid_shape(
    region: Region, max_alt: float, resolution: float, ground: GroundGrid | None = None
) -> tuple[int, int, int]:
    """(nx, ny, nz) of the grid over ``region`` up to ``max_alt`` (above the highest ground, with
    terrain) at ``resolution``."""
    r = float(resolution)
    height = _span(region, max_alt, r, ground)[1]
    return max(1, math.ceil(region.width / r)), max(1, math.ceil(region.height / r)), math.floor(height / r + 1e-9)


def _fits(shape: tuple[int, int, int], columns: int) -> bool:
    return shape[0] * shape[1] <= columns and shape[2] <= MAX_LAYERS


def choose_resolution(
    region: Region,
    max_alt: float,
    budget: int = DEFAULT_COLUMN_BUDGET,
    fine_voxels: int = FINE_VOXEL_BUDGET,
    ground: GroundGrid | None = None,
) -> float:
    """The finest standard resolution whose map over the region stays within the column budget, and
    whose grid, below 2 m, stays within ``fine_voxels`` (a search's effort grows with the voxels it
    could visit: 1 m costs A* about eight times 2 m). So 2 m reaches any route the budget allows.
    With terrain the grid's height is the ground's relief plus max_alt."""
    for r in RESOLUTION_STEPS:
        shape = grid_shape(region, max_alt, r, ground)
        if r < 2.0 and shape[0] * shape[1] * shape[2] > fine_voxels:
            continue
        if _fits(shape, budget):
            return r
    return RESOLUTION_STEPS[-1]


def _finest_fitting(region: Region, max_alt: float, ground: GroundGrid | None) -> float:
    """The finest resolution, to two significant figures, whose map stays within the hard limits."""
    height = _span(region, max_alt, 1.0, ground)[1]
    r = max(math.sqrt(max(region.width * region.height, 0.0) / MAX_COLUMNS), height / MAX_LAYERS, 1e-6)
    step = 10.0 ** (math.floor(math.log10(r)) - 1)
    r = math.ceil(r / step) * step
    while not _fits(grid_shape(region, max_alt, r, ground), MAX_COLUMNS):
        r += step
    return float(f"{r:.3g}")


def _gib(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:,.1f} GiB" if n_bytes >= 2**30 else f"{n_bytes / 2**20:,.0f} MiB"


def _check_fits(
    region: Region, max_alt: float, r: float, shape: tuple[int, int, int], ground: GroundGrid | None = None
) -> None:
    if _fits(shape, MAX_COLUMNS):
        return
    columns = shape[0] * shape[1]
    oz, height = _span(region, max_alt, r, ground)
    up_to = (
        f"up to {max_alt:g} m" if ground is None else f"up to {max_alt:g} m above ground ({height:g} m from {oz:g} m)"
    )
    raise ValueError(
        f"a {r:g} m map over {region.width:g} m x {region.height:g} m {up_to} would need "
        f"{columns:,} columns ({_gib(4 * columns)} of column bounds) of {shape[2]:,} layers; "
        f"the limits are {MAX_COLUMNS:,} columns ({_gib(4 * MAX_COLUMNS)}) and {MAX_LAYERS:,} layers: "
        f"a resolution of {_finest_fitting(region, max_alt, ground):g} m or coarser fits"
    )

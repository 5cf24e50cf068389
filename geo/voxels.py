"""The voxel occupancy map that planners search, inflated conservatively by the safety distance.

A cell is free only when its whole closed box is farther than the safety distance from
every building solid (footprint x [bottom, top]). The distance between a box and a
prism splits into a horizontal and a vertical part, d^2 = d_xy^2 + d_z^2, so each
column needs one exact 2D distance (shapely) and then a z-interval. Because every point
of a segment lies in some cell that the traversal visits, a segment that the map calls
free keeps the safety distance everywhere, whatever the resolution; and a diagonal
step between two free neighbours is safe too, since it stays inside their two boxes.

Cells below ``min_alt`` are blocked (the ground rule); the grid stops at ``max_alt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from geo import _raycast  # type: ignore[attr-defined]
from geo.geojson import Buildings

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

RESOLUTION_STEPS = (1.0, 2.0, 4.0, 5.0, 8.0, 10.0)
DEFAULT_VOXEL_BUDGET = 16_000_000  # about 16 MB of occupancy and 0.2 GB of A* state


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


def choose_resolution(region: Region, max_alt: float, budget: int = DEFAULT_VOXEL_BUDGET) -> float:
    """The finest standard resolution whose grid over the region stays within the voxel budget."""
    for r in RESOLUTION_STEPS:
        if math.ceil(region.width / r) * math.ceil(region.height / r) * math.floor(max_alt / r) <= budget:
            return r
    return RESOLUTION_STEPS[-1]


@dataclass
class VoxelMap:
    """Occupancy on a regular grid in the local ENU frame; the planners' whole view of the world."""

    occupied: npt.NDArray[np.uint8]  # (nx, ny, nz), C order, 1 = blocked
    origin: FloatArray  # ENU of the low corner of cell (0, 0, 0)
    resolution: float
    safety_distance: float
    min_alt: float
    max_alt: float

    @property
    def shape(self) -> tuple[int, int, int]:
        nx, ny, nz = self.occupied.shape
        return int(nx), int(ny), int(nz)

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """Low and high corners of the grid (ENU)."""
        return self.origin.copy(), self.origin + np.asarray(self.shape, float) * self.resolution

    def cell_of(self, points: npt.ArrayLike) -> IntArray:
        pts = np.atleast_2d(np.asarray(points, float))
        return np.floor((pts - self.origin) / self.resolution).astype(np.int64)

    def center_of(self, cells: npt.ArrayLike) -> FloatArray:
        return self.origin + (np.atleast_2d(np.asarray(cells, float)) + 0.5) * self.resolution

    def contains(self, points: npt.ArrayLike) -> BoolArray:
        cells = self.cell_of(points)
        inside: BoolArray = np.all((cells >= 0) & (cells < np.asarray(self.shape)), axis=1)
        return inside

    def is_free(self, points: npt.ArrayLike) -> BoolArray:
        """True where a point lies inside the grid in a free cell."""
        cells = self.cell_of(points)
        inside = np.all((cells >= 0) & (cells < np.asarray(self.shape)), axis=1)
        free = np.zeros(len(cells), bool)
        c = cells[inside]
        free[inside] = self.occupied[c[:, 0], c[:, 1], c[:, 2]] == 0
        return free

    def segments_free(self, a: npt.ArrayLike, b: npt.ArrayLike) -> BoolArray:
        """For each segment a[i]-b[i]: does it pass only through free cells inside the grid?"""
        free: BoolArray = np.frombuffer(self._traverse("free", a, b), np.float64) > 0.5
        return free

    def _traverse(self, kind: str, a: npt.ArrayLike, b: npt.ArrayLike) -> bytes:
        pa = np.atleast_2d(np.asarray(a, float))
        pb = np.atleast_2d(np.asarray(b, float))
        segments = np.ascontiguousarray(np.hstack([np.broadcast_to(pa, pb.shape), pb]), dtype=np.float64)
        traverse = getattr(_raycast, f"segments_{kind}")
        raw: bytes = traverse(
            self.occupied, self.shape, tuple(float(v) for v in self.origin), self.resolution, segments
        )
        return raw

    def segments_blocked(self, a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
        """For each segment: metres of it inside blocked cells or outside the grid (0 when free)."""
        return np.frombuffer(self._traverse("blocked", a, b), np.float64).copy()

    def segments_reach(self, a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
        """For each segment: the fraction of it that is free from a up to its first blocked cell."""
        return np.frombuffer(self._traverse("reach", a, b), np.float64).copy()

    def segment_free(self, a: npt.ArrayLike, b: npt.ArrayLike) -> bool:
        return bool(self.segments_free(a, b)[0])

    def path_free(self, path: npt.ArrayLike) -> bool:
        pts = np.asarray(path, float)
        return len(pts) < 2 or bool(self.segments_free(pts[:-1], pts[1:]).all())


def build_voxel_map(
    buildings: Buildings,
    region: Region,
    resolution: float,
    safety_distance: float,
    min_alt: float,
    max_alt: float,
) -> VoxelMap:
    """Rasterise projected buildings (footprints in metres) over ``region`` up to ``max_alt``."""
    if resolution <= 0:
        raise ValueError("resolution must be positive")
    if safety_distance < 0:
        raise ValueError("safety distance must not be negative")
    r = float(resolution)
    nx = max(1, math.ceil(region.width / r))
    ny = max(1, math.ceil(region.height / r))
    nz = math.floor(max_alt / r + 1e-9)
    if nz < 1:
        raise ValueError(f"max altitude {max_alt} m is below one cell of {r} m")
    occupied = np.zeros((nx, ny, nz), np.uint8)
    origin = np.array([region.xmin, region.ymin, 0.0])
    # a micrometre more than asked: the traversal may clip a cell corner by 1e-9 cells (_raycast.c)
    d = float(safety_distance) + 1e-6

    bounds = shapely.bounds(buildings.footprints)
    near = (
        (bounds[:, 2] >= region.xmin - d)
        & (bounds[:, 0] <= region.xmin + nx * r + d)
        & (bounds[:, 3] >= region.ymin - d)
        & (bounds[:, 1] <= region.ymin + ny * r + d)
    )
    ks = np.arange(nz)
    for i in np.flatnonzero(near):
        _stamp_building(
            occupied, origin, r, d, ks, buildings.footprints[i], bounds[i], buildings.bottoms[i], buildings.tops[i]
        )

    ground_cells = math.ceil(min_alt / r - 1e-9)
    occupied[:, :, : max(0, ground_cells)] = 1
    return VoxelMap(occupied, origin, r, float(safety_distance), float(min_alt), float(max_alt))


def _stamp_building(
    occupied: npt.NDArray[np.uint8],
    origin: FloatArray,
    r: float,
    d: float,
    ks: IntArray,
    footprint: shapely.Geometry,
    bbox: FloatArray,
    bottom: float,
    top: float,
) -> None:
    nx, ny, _nz = occupied.shape
    i0 = max(0, math.floor((bbox[0] - d - origin[0]) / r))
    i1 = min(nx - 1, math.floor((bbox[2] + d - origin[0]) / r))
    j0 = max(0, math.floor((bbox[1] - d - origin[1]) / r))
    j1 = min(ny - 1, math.floor((bbox[3] + d - origin[1]) / r))
    if i0 > i1 or j0 > j1:
        return
    grid_i, grid_j = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    ii, jj = grid_i.ravel(), grid_j.ravel()
    x0 = origin[0] + ii * r
    y0 = origin[1] + jj * r

    # Exact distance from each column's square to the footprint; a centre inside means 0.
    shapely.prepare(footprint)
    dxy = np.zeros(len(ii))
    outside = ~shapely.intersects_xy(footprint, x0 + r / 2, y0 + r / 2)
    if outside.any():
        boxes = shapely.box(x0[outside], y0[outside], x0[outside] + r, y0[outside] + r)
        dxy[outside] = shapely.distance(boxes, footprint)
    hit = dxy <= d
    if not hit.any():
        return
    ii, jj, dxy = ii[hit], jj[hit], dxy[hit]

    # Vertical reach left for each column: boxes within sqrt(d^2 - dxy^2) of [bottom, top].
    reach = np.sqrt(np.maximum(d * d - dxy * dxy, 0.0))
    k_lo = np.ceil((bottom - reach) / r - 1.0 - 1e-9)
    k_hi = np.floor((top + reach) / r + 1e-9)
    in_range = (ks[None, :] >= k_lo[:, None]) & (ks[None, :] <= k_hi[:, None])
    occupied[ii, jj] |= in_range.astype(np.uint8)

"""The voxel map that planners search: a 2.5-D column map, inflated conservatively by the safety distance.

Buildings are prisms (footprint x [bottom, top]), so each column (i, j) of the grid stores one
blocked interval of cell indices, ``lo[i, j] <= k <= hi[i, j]``, in two uint16 arrays: 4 bytes
a column whatever the height, which lets city-scale maps use metre cells. Cells below the
``ground`` layer (the ``min_alt`` rule) are blocked too; outside the grid counts as blocked.

Given a ``GroundGrid`` (terrain), the map's vertical origin moves down to the lowest ground, a
whole number of cells below home's ground (0); each column's floor (the ground, kept at
``min_alt`` AGL and at the safety distance) joins its blocked interval from k = 0, and
``max_alt`` becomes a per-column ceiling ``top`` (cells above it are blocked): see
``geo.terrain.columns`` for the rule and why it is conservative. ``ground`` (the scalar) is then
the lowest floor over the map, so a flat ``GroundGrid`` gives exactly the map without one
(when ``min_alt`` >= d, since terrain is an obstacle too). Without terrain, ``top`` is None
and nothing changes.

A cell is free only when its whole closed box is farther than the safety distance from
every building solid. The distance between a box and a prism splits into a horizontal and
a vertical part, d^2 = d_xy^2 + d_z^2, so each column needs one exact 2D distance (square to
footprint, computed in C by ``geo._raster``) and then a z-interval. Because every point of a
segment lies in some cell that the traversal visits, a segment that the map calls free keeps
the safety distance everywhere, whatever the resolution; and a diagonal step between two
free neighbours is safe too, since it stays inside their two boxes.

Where several building parts reach one column (a sky bridge over a street, a part lifted on
``min_height`` above another) the column keeps the hull of their intervals: never unsafe,
but the gap under a bridge is lost, and a single bridge over open ground is still free below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from geo import _raster, _raycast  # type: ignore[attr-defined]
from geo.city import Buildings
from geo.grid_budget import (
    DEFAULT_COLUMN_BUDGET,
    FINE_VOXEL_BUDGET,
    MAX_COLUMNS,
    MAX_LAYERS,
    RESOLUTION_STEPS,
    Region,
    _check_fits,
    _gib,
    _span,
    choose_resolution,
    grid_shape,
)
from geo.terrain.columns import terrain_columns
from geo.terrain.ground import GroundGrid

__all__ = [
    "DEFAULT_COLUMN_BUDGET",
    "EMPTY",
    "FINE_VOXEL_BUDGET",
    "MAX_COLUMNS",
    "MAX_LAYERS",
    "RESOLUTION_STEPS",
    "Region",
    "VoxelMap",
    "build_voxel_map",
    "choose_resolution",
    "grid_shape",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
ColumnArray = npt.NDArray[np.uint16]

EMPTY = MAX_LAYERS + 1  # 65535: lo of a column with nothing blocked (its hi is 0)
_KERNELS = {kind: getattr(_raycast, f"segments_{kind}") for kind in ("free", "blocked", "reach")}
MAX_DENSE_BYTES = 512 << 20  # the most that ``occupied`` will materialise


@dataclass
class VoxelMap:
    """Blocked intervals on a column grid in the local ENU frame; the planners' whole view of the world.

    Cell (i, j, k) is blocked iff ``k < ground`` or ``lo[i, j] <= k <= hi[i, j]`` or, with a
    ceiling, ``k > top[i, j]``; a column with nothing blocked has ``lo = EMPTY`` (65535) and
    ``hi = 0``. ``top`` is None on flat maps (no ceiling below the grid's top); ``terrain`` is the
    ground the map was built on, if any.
    """

    lo: ColumnArray  # (nx, ny), C order: lowest blocked cell of the column, EMPTY when none
    hi: ColumnArray  # (nx, ny): highest blocked cell (inclusive), 0 when empty
    nz: int
    ground: int  # cells with k < ground are blocked
    origin: FloatArray  # ENU of the low corner of cell (0, 0, 0)
    resolution: float
    safety_distance: float
    min_alt: float
    max_alt: float
    top: ColumnArray | None = None  # (nx, ny): highest allowed cell of each column (the AGL ceiling)
    terrain: GroundGrid | None = None

    def __post_init__(self) -> None:
        for name in ("lo", "hi", "top"):
            a = getattr(self, name)
            if name == "top" and a is None:
                continue
            if not (isinstance(a, np.ndarray) and a.dtype == np.uint16 and a.ndim == 2 and a.flags.c_contiguous):
                raise ValueError(f"VoxelMap.{name} must be a C-contiguous 2-D uint16 array")
        if self.lo.shape != self.hi.shape or (self.top is not None and self.top.shape != self.lo.shape):
            tops = "" if self.top is None else f" and top {self.top.shape}"
            raise ValueError(f"VoxelMap.lo {self.lo.shape}, hi {self.hi.shape}{tops} differ in shape")
        if not 1 <= self.nz <= MAX_LAYERS or not 0 <= self.ground <= self.nz:
            raise ValueError(
                f"need 1 <= nz <= {MAX_LAYERS} and 0 <= ground <= nz, got nz={self.nz}, ground={self.ground}"
            )
        self.nz, self.ground = int(self.nz), int(self.ground)
        self.origin = np.asarray(self.origin, np.float64).reshape(3)

    @classmethod
    def empty(
        cls,
        shape: tuple[int, int, int],
        origin: npt.ArrayLike,
        resolution: float,
        safety_distance: float,
        min_alt: float,
        max_alt: float,
        top: npt.ArrayLike | None = None,
    ) -> VoxelMap:
        """A map with nothing blocked but the ground rule and, given ``top`` (a scalar or an
        (nx, ny) array of cell indices), a ceiling (for tests and synthetic worlds)."""
        nx, ny, nz = shape
        ground = min(nz, max(0, math.ceil(min_alt / resolution - 1e-9)))
        lo = np.full((nx, ny), EMPTY, np.uint16)
        origin_array = np.asarray(origin, np.float64)
        ceiling = None if top is None else np.ascontiguousarray(np.broadcast_to(top, (nx, ny)), np.uint16)
        hi = np.zeros((nx, ny), np.uint16)
        return cls(lo, hi, nz, ground, origin_array, resolution, safety_distance, min_alt, max_alt, ceiling)

    def block(self, i0: int, i1: int, j0: int, j1: int, k0: int, k1: int) -> None:
        """Block cells i0 <= i < i1, j0 <= j < j1, k0 <= k < k1 (clipped to the grid), hull-merged."""
        nx, ny, nz = self.shape
        i0, i1, j0, j1 = max(i0, 0), min(i1, nx), max(j0, 0), min(j1, ny)
        k0, k1 = max(k0, 0), min(k1, nz)
        if i0 >= i1 or j0 >= j1 or k0 >= k1:
            return
        lo, hi = self.lo[i0:i1, j0:j1], self.hi[i0:i1, j0:j1]
        np.minimum(lo, k0, out=lo)
        np.maximum(hi, k1 - 1, out=hi)

    @property
    def shape(self) -> tuple[int, int, int]:
        nx, ny = self.lo.shape
        return int(nx), int(ny), self.nz

    @property
    def occupied(self) -> npt.NDArray[np.uint8]:
        """The dense (nx, ny, nz) grid, 1 = blocked, read-only: a view for tests and small maps."""
        nx, ny, nz = self.shape
        if nx * ny * nz > MAX_DENSE_BYTES:
            raise ValueError(
                f"the dense grid of this {nx} x {ny} x {nz} map would take {_gib(nx * ny * nz)}, "
                f"over the {_gib(MAX_DENSE_BYTES)} that VoxelMap.occupied materialises; use lo/hi instead"
            )
        k = np.arange(nz, dtype=np.uint16)
        dense = np.less_equal(self.lo[:, :, None], k)
        dense &= self.hi[:, :, None] >= k
        dense[:, :, : self.ground] = True
        if self.top is not None:
            dense |= self.top[:, :, None] < k
        out = dense.view(np.uint8)
        out.flags.writeable = False  # writes would be lost: block cells with block() instead
        return out

    def free_volume(self) -> float:
        """Cubic metres of free cells: the count of (occupied == 0) times r^3, from the columns."""
        nx, ny, nz = self.shape
        first = np.maximum(self.lo, self.ground).astype(np.int32)
        if self.top is None:
            last = np.minimum(self.hi, nz - 1).astype(np.int32)
            blocked = int(np.maximum(last + 1 - first, 0).sum())  # an empty column gives a negative span
            return float(nx * ny * (nz - self.ground) - blocked) * self.resolution**3
        cap = np.minimum(self.top, nz - 1).astype(np.int32)  # the highest allowed cell of each column
        allowed = np.maximum(cap + 1 - self.ground, 0)
        blocked_below = np.maximum(np.minimum(self.hi, cap).astype(np.int32) + 1 - first, 0)
        return float((allowed - blocked_below).sum()) * self.resolution**3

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
        i, j, k = cells[inside].T
        free[inside] = (k >= self.ground) & ((k < self.lo[i, j]) | (k > self.hi[i, j]))
        if self.top is not None:
            free[inside] &= k <= self.top[i, j]
        return free

    def segments_free(self, a: npt.ArrayLike, b: npt.ArrayLike) -> BoolArray:
        """For each segment a[i]-b[i]: does it pass only through free cells inside the grid?"""
        free: BoolArray = np.frombuffer(self._traverse("free", a, b), np.float64) > 0.5
        return free

    def _traverse(self, kind: str, a: npt.ArrayLike, b: npt.ArrayLike) -> bytes:
        pa = np.asarray(a, np.float64)
        pb = np.asarray(b, np.float64)
        if pa.shape == pb.shape == (3,):  # one segment: post-processing asks tens of thousands of these
            segments = np.concatenate((pa, pb))
        else:
            pa, pb = np.atleast_2d(pa), np.atleast_2d(pb)
            segments = np.empty((np.broadcast_shapes(pa.shape, pb.shape)[0], 6))
            segments[:, :3], segments[:, 3:] = pa, pb
        kernel, origin = _KERNELS[kind], tuple(self.origin.tolist())
        raw: bytes = kernel(self.lo, self.hi, self.shape, self.ground, origin, self.resolution, segments, top=self.top)
        return raw

    def segments_blocked(self, a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
        """For each segment: metres of it inside blocked cells or outside the grid (0 when free)."""
        return np.frombuffer(self._traverse("blocked", a, b), np.float64).copy()

    def segments_reach(self, a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
        """For each segment: the fraction of it that is free from a up to its first blocked cell."""
        return np.frombuffer(self._traverse("reach", a, b), np.float64).copy()

    def segment_free(self, a: npt.ArrayLike, b: npt.ArrayLike) -> bool:
        return bool(self.segments_free(a, b)[0])

    def farthest_free(self, points: npt.ArrayLike, first: int) -> int:
        """The largest j > ``first`` whose segment from points[first] to points[j] is free, else -1.

        The same answer as ``segments_free`` asked of every later point, found from the far end back (in C,
        on several threads for long paths), so that the free sight lines behind it are never traversed.
        """
        pts = np.ascontiguousarray(points, np.float64)
        origin = tuple(self.origin.tolist())
        found: int = _raycast.farthest_free(
            self.lo, self.hi, self.shape, self.ground, origin, self.resolution, pts, first, top=self.top
        )
        return found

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
    ground: GroundGrid | None = None,
    overhangs: Buildings | None = None,
) -> VoxelMap:
    """Rasterise projected buildings (footprints in metres) over ``region`` up to ``max_alt``.

    ``overhangs`` are solids that reach above the grid (a zone with a floor and no ceiling below
    the map's): each blocks its columns from its bottom up, and over a gap above a building's
    interval it becomes the column's ceiling, so the gap stays free where a building's hull
    would have closed it.

    With ``ground`` the altitude limits are above the ground under each point, the terrain is
    an obstacle kept at the safety distance, and buildings' bottoms and tops are taken as
    given: metres above home's ground, already standing on the terrain."""
    if not resolution > 0:
        raise ValueError("resolution must be positive")
    if not safety_distance >= 0:
        raise ValueError("safety distance must not be negative")
    r = float(resolution)
    shape = grid_shape(region, max_alt, r, ground)
    if shape[2] < 1:
        raise ValueError(f"max altitude {max_alt} m is below one cell of {r} m")
    _check_fits(region, max_alt, r, shape, ground)
    nx, ny, nz = shape
    oz = 0.0 if ground is None else _span(region, max_alt, r, ground)[0]
    lo = np.full((nx, ny), EMPTY, np.uint16)
    hi = np.zeros((nx, ny), np.uint16)
    origin = np.array([region.xmin, region.ymin, oz])
    # a micrometre more than asked: the traversal may clip a cell corner by 1e-9 cells (_raycast.c)
    d = float(safety_distance) + 1e-6
    extent = Region(region.xmin, region.ymin, region.xmin + nx * r, region.ymin + ny * r)
    # without overhangs (no zones over the map) there is no ceiling to bring in: at 1 m over a city
    # that pass and its arrays cost more than the rasterising
    over = None if overhangs is None or not len(overhangs) else _empty_columns(nx, ny)
    layers = [(buildings, lo, hi)] if overhangs is None or over is None else [(buildings, lo, hi), (overhangs, *over)]
    for part, lo_k, hi_k in layers:
        if not len(part):
            continue
        coords, ring_start, part_ring, bottoms, tops = _polygon_arrays(part, extent, d)
        if oz != 0.0:
            bottoms, tops = bottoms - oz, tops - oz  # heights from the map's origin
        corner = (region.xmin, region.ymin)
        _raster.rasterise(lo_k, hi_k, shape, corner, r, d, coords, ring_start, part_ring, bottoms, tops)
    limits = (r, float(safety_distance), float(min_alt), float(max_alt))
    if ground is None:
        floor = min(nz, max(0, math.ceil(min_alt / r - 1e-9)))
        return VoxelMap(lo, hi, nz, floor, origin, *limits, top=_ceiling(lo, hi, over, None, nz))
    below, ceilings = terrain_columns(ground, region.xmin, region.ymin, oz, r, shape, *limits[1:])
    # the lowest floor stays the scalar rule; what each column's floor adds joins its interval
    floor = int(below.min())
    raised = below > floor
    np.minimum(lo, floor, out=lo, where=raised)
    np.maximum(hi, below - 1, out=hi, where=raised)
    top = None if int(ceilings.min()) >= nz - 1 else ceilings
    return VoxelMap(lo, hi, nz, floor, origin, *limits, top=_ceiling(lo, hi, over, top, nz), terrain=ground)


def _empty_columns(nx: int, ny: int) -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint16]]:
    return np.full((nx, ny), EMPTY, np.uint16), np.zeros((nx, ny), np.uint16)


def _ceiling(
    lo: ColumnArray,
    hi: ColumnArray,
    overhangs: tuple[ColumnArray, ColumnArray] | None,
    top: ColumnArray | None,
    nz: int,
) -> ColumnArray | None:
    """The overhangs' blocked cells (from ``over`` up) brought into the columns. Over an empty
    column, or one whose interval reaches them, they join the interval, as any solid does; above a
    gap they become the column's ceiling (the highest allowed cell is the one below), so the gap
    stays free. No overhangs: ``top`` as it is."""
    if overhangs is None:
        return top
    over = overhangs[0]
    covered = (over != EMPTY) & (over < nz)  # a solid wholly above the grid blocks none of it
    gap = covered & (lo != EMPTY) & (hi.astype(np.int32) + 1 < over)
    joins = covered & ~gap
    lo[joins] = np.minimum(lo[joins], over[joins])
    hi[joins] = nz - 1
    if not gap.any():
        return top
    ceiling = np.full(lo.shape, nz - 1, np.uint16) if top is None else top.copy()
    np.minimum(ceiling, over - 1, out=ceiling, where=gap)
    return ceiling


def _polygon_arrays(
    buildings: Buildings, extent: Region, d: float
) -> tuple[FloatArray, IntArray, IntArray, FloatArray, FloatArray]:
    """Flat arrays of the polygons within d of ``extent``, for ``_raster.rasterise``.

    Returns the (x, y) vertices of every ring, each ring's first vertex (plus the end), each
    polygon's first ring (plus the end), and each polygon's bottom and top. A MultiPolygon's
    parts become separate polygons with its heights: the same columns, since the interval of
    the nearest part contains the others'. Only polygons with holes are split into rings
    (shapely clones what it splits, which costs more than the rasterising).
    """
    bounds = shapely.bounds(buildings.footprints).reshape(-1, 4)
    near = np.flatnonzero(
        (bounds[:, 2] >= extent.xmin - d)
        & (bounds[:, 0] <= extent.xmax + d)
        & (bounds[:, 3] >= extent.ymin - d)
        & (bounds[:, 1] <= extent.ymax + d)
    )
    geoms = buildings.footprints[near]
    single = shapely.get_type_id(geoms) == shapely.GeometryType.POLYGON
    pieces, piece_of = shapely.get_parts(geoms[~single], return_index=True)
    keep = shapely.get_type_id(pieces) == shapely.GeometryType.POLYGON
    parts = np.concatenate([geoms[single], pieces[keep]])
    building = np.concatenate([near[single], near[~single][piece_of[keep]]])

    holes = shapely.get_num_interior_rings(parts)
    part_ring = np.zeros(len(parts) + 1, np.int64)
    np.cumsum(holes + 1, out=part_ring[1:])
    ring_count = np.zeros(part_ring[-1], np.int64)
    ring_count[part_ring[:-1]] = shapely.get_num_coordinates(parts)  # right for polygons without holes
    holed = np.flatnonzero(holes > 0)
    if len(holed):
        rings = shapely.get_rings(parts[holed])  # exterior, then holes, polygon by polygon
        n = holes[holed] + 1
        shift = np.repeat(part_ring[holed] - (np.cumsum(n) - n), n)  # from an index in rings to one in ring_count
        ring_count[shift + np.arange(len(rings))] = shapely.get_num_coordinates(rings)
    ring_start = np.zeros(len(ring_count) + 1, np.int64)
    np.cumsum(ring_count, out=ring_start[1:])

    coords = np.ascontiguousarray(shapely.get_coordinates(parts), np.float64)
    bottoms = np.ascontiguousarray(buildings.bottoms[building], np.float64)
    tops = np.ascontiguousarray(buildings.tops[building], np.float64)
    if len(coords) != ring_start[-1]:
        raise ValueError("building footprints have rings that shapely did not count")
    if not (np.isfinite(coords).all() and np.isfinite(bottoms).all() and np.isfinite(tops).all()):
        raise ValueError("building footprints and heights must be finite numbers")
    return coords, ring_start, part_ring, bottoms, tops

"""Voxel map build speed and memory at city scale (issue: City scale, item 2).

    python benchmarks/bench_map.py [--city /tmp/cities/big.geojson] [--repeats 3]

The city: 8 km x 8 km, 40 % coverage, about 55 000 buildings (generated if the file is
missing, with the command below). The map covers the whole extent, safety 2.5 m, ground rule
2 m, ceiling 120 m. For each resolution: the column map's build time (median of --repeats),
its size (lo + hi), the peak memory allocated during one build (tracemalloc, which sees
numpy's buffers), and what the old dense uint8 grid would take. Then the old dense build
(shapely per building, kept below as it was) at 8 m, side by side, and whether its blocked
cells equal the column map's.
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geo import Buildings, LocalFrame, load_city  # noqa: E402
from geo.voxels import Region, build_voxel_map, grid_shape  # noqa: E402

GENERATE = "city -o {path} --size 8000 8000 --coverage 0.4 --seed 3 --start 200 200 --goal 7600 7500 --alt 30"
SAFETY, MIN_ALT, MAX_ALT = 2.5, 2.0, 120.0


def dense_build(buildings: Buildings, region: Region, r: float) -> npt.NDArray[np.uint8]:
    """The dense occupancy grid exactly as geo.voxels built it before columns (for comparison)."""
    nx, ny, nz = grid_shape(region, MAX_ALT, r)
    occupied = np.zeros((nx, ny, nz), np.uint8)
    origin = np.array([region.xmin, region.ymin, 0.0])
    d = SAFETY + 1e-6
    bounds = shapely.bounds(buildings.footprints)
    near = (
        (bounds[:, 2] >= region.xmin - d)
        & (bounds[:, 0] <= region.xmin + nx * r + d)
        & (bounds[:, 3] >= region.ymin - d)
        & (bounds[:, 1] <= region.ymin + ny * r + d)
    )
    ks = np.arange(nz)
    for b in np.flatnonzero(near):
        bbox = bounds[b]
        i0 = max(0, math.floor((bbox[0] - d - origin[0]) / r))
        i1 = min(nx - 1, math.floor((bbox[2] + d - origin[0]) / r))
        j0 = max(0, math.floor((bbox[1] - d - origin[1]) / r))
        j1 = min(ny - 1, math.floor((bbox[3] + d - origin[1]) / r))
        if i0 > i1 or j0 > j1:
            continue
        grid_i, grid_j = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        ii, jj = grid_i.ravel(), grid_j.ravel()
        x0, y0 = origin[0] + ii * r, origin[1] + jj * r
        footprint = buildings.footprints[b]
        shapely.prepare(footprint)
        dxy = np.zeros(len(ii))
        outside = ~shapely.intersects_xy(footprint, x0 + r / 2, y0 + r / 2)
        if outside.any():
            boxes = shapely.box(x0[outside], y0[outside], x0[outside] + r, y0[outside] + r)
            dxy[outside] = shapely.distance(boxes, footprint)
        hit = dxy <= d
        if not hit.any():
            continue
        ii, jj, dxy = ii[hit], jj[hit], dxy[hit]
        reach = np.sqrt(np.maximum(d * d - dxy * dxy, 0.0))
        k_lo = np.ceil((buildings.bottoms[b] - reach) / r - 1.0 - 1e-9)
        k_hi = np.floor((buildings.tops[b] + reach) / r + 1e-9)
        occupied[ii, jj] |= ((ks[None, :] >= k_lo[:, None]) & (ks[None, :] <= k_hi[:, None])).astype(np.uint8)
    occupied[:, :, : max(0, math.ceil(MIN_ALT / r - 1e-9))] = 1
    return occupied


def timed(build: Callable[[], Any], repeats: int) -> tuple[Any, float, float]:
    """The last result, the median wall time, and the peak traced allocation of one more run."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = build()
        times.append(time.perf_counter() - t0)
        del result
    tracemalloc.start()
    result = build()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return result, statistics.median(times), peak / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--city", type=Path, default=Path("/tmp/cities/big.geojson"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resolutions", default="8,4,2,1")
    parser.add_argument("--skip-dense", action="store_true", help="skip the old dense build")
    args = parser.parse_args()
    if not args.city.exists():
        args.city.parent.mkdir(parents=True, exist_ok=True)
        print(f"generating {args.city} ...", flush=True)
        subprocess.run([sys.executable, "-m", "missionplan", *GENERATE.format(path=args.city).split()], check=True)

    t0 = time.perf_counter()
    city = load_city(args.city)
    if city.start is None:
        raise SystemExit(f"{args.city} has no start point to centre the frame on")
    buildings = city.buildings.projected(LocalFrame(city.start.lat, city.start.lon))
    region = Region(*(float(v) for v in shapely.total_bounds(buildings.footprints)))
    print(
        f"{args.city}: {len(buildings):,} buildings, {region.width:.0f} m x {region.height:.0f} m, "
        f"loaded in {time.perf_counter() - t0:.1f} s; safety {SAFETY} m, {MIN_ALT}-{MAX_ALT} m"
    )
    print(f"{'map':<14}{'cells':>22}{'build s':>10}{'map MB':>9}{'peak MB':>9}{'dense would be':>16}")
    eight = None

    def columns(r: float) -> Callable[[], Any]:
        return lambda: build_voxel_map(buildings, region, r, SAFETY, MIN_ALT, MAX_ALT)

    for r in (float(v) for v in args.resolutions.split(",")):
        space, median, peak = timed(columns(r), args.repeats)
        nx, ny, nz = space.shape
        size = (space.lo.nbytes + space.hi.nbytes) / 2**20
        cells = f"{nx} x {ny} x {nz}"
        label = f"columns {r:g} m"
        print(f"{label:<14}{cells:>22}{median:>10.3f}{size:>9.0f}{peak:>9.0f}{nx * ny * nz / 2**20:>13.0f} MB")
        eight = space if r == 8.0 else eight
        del space
    if args.skip_dense:
        return
    dense, median, peak = timed(lambda: dense_build(buildings, region, 8.0), args.repeats)
    cells = " x ".join(str(n) for n in dense.shape)
    print(f"{'dense 8 m':<14}{cells:>22}{median:>10.3f}{dense.nbytes / 2**20:>9.0f}{peak:>9.0f}")
    if eight is not None:
        same = np.array_equal(dense, eight.occupied)
        print(f"dense 8 m and columns 8 m block the same cells: {same}")


if __name__ == "__main__":
    main()

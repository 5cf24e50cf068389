"""Ground elevation models: any GDAL raster in any CRS onto a ``GroundGrid`` in the local frame.

Reading: the grid's posts (ENU, about the DEM's native spacing, home on a post) are transformed
with pyproj into the DEM's own CRS and the DEM is sampled there, bilinearly between its pixel
centres. Not ``rasterio.warp.reproject``: sampling in the DEM's own grid keeps its bilinear
surface exact at every post (GDAL's warp widens the bilinear kernel when it downsamples and
renormalises around nodata, both of which move heights silently), and voids stay under our
control: small ones are filled (``rasterio.fill.fillnodata``, inverse-distance) and counted,
a region that is mostly void is an error.

Heights: DEM minus the DEM at home, so home's ground is 0 as in the frame. ``home_amsl`` is the
DEM at home plus ``geoid_offset``. The DEM is taken as orthometric (above the geoid, i.e. mean sea
level) unless its CRS says otherwise: SRTM and Copernicus GLO-30 are (EGM96 and EGM2008); for an
ellipsoidal DEM pass ``geoid_offset`` = -N (the geoid's height above the ellipsoid at home).

Terrain clearance: see ``geo.terrain.clearance``. Footprints: ``ground_under``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from pyproj import CRS, Transformer

from geo.frame import LocalFrame
from geo.terrain.clearance import terrain_clearance
from geo.terrain.ground import GroundGrid

FloatArray = npt.NDArray[np.float64]
PixelMap = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]
LOWEST_M, HIGHEST_M = -500.0, 9000.0  # plausible ground heights: outside them, wrong units or band
MARGIN_CELLS = 2  # the grid reaches this many DEM cells beyond the region
FILL_PIXELS = 32.0  # voids up to about twice this wide (in DEM cells) are filled by interpolation
MOSTLY_VOID = 0.5  # more than this fraction of the region's DEM cells without data is an error
MAX_POSTS = 25_000_000  # about 200 MB per float array; beyond it pass a coarser step
ASSUMED_DATUM = "assumed orthometric (EGM96/EGM2008 geoid), as SRTM and Copernicus GLO-30"
_FEET = {"ft": 0.3048, "foot": 0.3048, "feet": 0.3048, "international foot": 0.3048}
_US_FEET = {"us survey foot": 1200 / 3937, "ftus": 1200 / 3937, "us-ft": 1200 / 3937, "us_survey_foot": 1200 / 3937}

__all__ = ["ASSUMED_DATUM", "DemError", "Terrain", "ground_under", "read_dem", "terrain_clearance"]


class DemError(ValueError):
    """An elevation model that cannot be used for the region, with a one-line reason."""


@dataclass(frozen=True)
class Terrain:
    ground: GroundGrid  # metres above home's ground (the DEM minus the DEM at home)
    home_amsl: float  # home's ground above mean sea level: the DEM at home + geoid_offset
    source: str  # the file read
    datum: str  # the vertical datum assumed or read from the raster's CRS
    filled_posts: int = 0  # DEM cells without data, in the window read, filled by interpolation

    def amsl(self, alt: npt.ArrayLike) -> FloatArray:
        """Metres above mean sea level of altitudes in metres above home's ground."""
        return np.asarray(alt, float) + self.home_amsl

    def agl(self, x: npt.ArrayLike, y: npt.ArrayLike, alt: npt.ArrayLike) -> FloatArray:
        """Metres above the ground directly below, of altitudes in metres above home's ground."""
        return np.asarray(alt, float) - self.ground.at(x, y)


def read_dem(
    path: str | Path,
    frame: LocalFrame,
    bounds: tuple[float, float, float, float],
    *,
    geoid_offset: float = 0.0,
    step: float | None = None,
) -> Terrain:
    """The ground over ENU ``bounds`` (xmin, ymin, xmax, ymax) from the DEM raster at ``path``."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    if not (all(map(math.isfinite, (xmin, ymin, xmax, ymax, geoid_offset))) and xmin < xmax and ymin < ymax):
        raise DemError(f"DEM region {bounds} is not a box xmin < xmax, ymin < ymax")
    if step is not None and not (math.isfinite(step) and step > 0):
        raise DemError(f"DEM post spacing {step} must be a positive number of metres")
    path = Path(path)
    if not path.exists():
        raise DemError(f"DEM {path}: no such file")
    import rasterio.errors  # here, not at the top: importing rasterio costs about 0.4 s, flat plans skip it

    try:
        with rasterio.open(path) as ds:
            return _read(ds, path, frame, (xmin, ymin, xmax, ymax), geoid_offset, step)
    except rasterio.errors.RasterioError as e:
        raise DemError(f"DEM {path} is not a raster GDAL can read ({str(e).splitlines()[0]})") from None


def ground_under(footprints: npt.ArrayLike, ground: GroundGrid) -> tuple[FloatArray, FloatArray]:
    """The lowest and the highest ground under each footprint (ENU polygons).

    Conservative, from each footprint's bounding box: the lowest ground over the box is at or
    below the ground anywhere under the footprint (use it for the base), the highest at or above
    it (use it for the roof). Exact over the box, up to one DEM cell beyond it at the box's sides.
    """
    geoms = np.asarray(footprints, dtype=object).ravel()
    box = shapely.bounds(geoms).reshape(-1, 4)
    empty = np.flatnonzero(np.isnan(box).any(axis=1))
    if len(empty):
        raise ValueError(f"footprint {int(empty[0])} is empty: no ground under it")
    return ground.lowest(*box.T), ground.highest(*box.T)


def _read(
    ds: Any,
    path: Path,
    frame: LocalFrame,
    bounds: tuple[float, float, float, float],
    geoid_offset: float,
    step: float | None,
) -> Terrain:
    if ds.crs is None:
        raise DemError(f"DEM {path} has no coordinate reference system (georeference it first)")
    crs = CRS.from_wkt(ds.crs.to_wkt())
    horizontal = (crs.sub_crs_list[0] if crs.is_compound else crs).to_2d()
    to_dem = Transformer.from_crs(CRS.from_proj4(frame.proj_string), horizontal, always_xy=True)
    to_pixel = _pixel_map(ds)

    def pixels(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        east, north = to_dem.transform(x, y)
        return to_pixel(np.asarray(east, float), np.asarray(north, float))

    cell_m = _cell_metres(ds, frame, pixels)
    spacing = float(step) if step is not None else min(cell_m)
    xmin, ymin, xmax, ymax = bounds
    margin = MARGIN_CELLS * max(max(cell_m), spacing)
    i0, i1 = math.floor((xmin - margin) / spacing), math.ceil((xmax + margin) / spacing)
    j0, j1 = math.floor((ymin - margin) / spacing), math.ceil((ymax + margin) / spacing)
    if (i1 - i0 + 1) * (j1 - j0 + 1) > MAX_POSTS:
        raise DemError(f"DEM {path}: {i1 - i0 + 1} x {j1 - j0 + 1} posts at {spacing:.3g} m; pass a coarser step")
    xs, ys = np.arange(i0, i1 + 1) * spacing, np.arange(j0, j1 + 1) * spacing  # home (0, 0) is a post
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    _check_cover(path, ds, bounds, pixels, cell_m)
    cols, rows = pixels(np.append(gx.ravel(), 0.0), np.append(gy.ravel(), 0.0))  # the posts, then home

    heights, filled = _sample(ds, path, cols, rows)
    home = heights[-1]
    z = heights[:-1].reshape(gx.shape) - home
    return Terrain(
        GroundGrid(float(xs[0]), float(ys[0]), spacing, z),
        float(home + geoid_offset),
        str(path),
        _datum(crs, geoid_offset),
        filled,
    )


def _pixel_map(ds: Any) -> PixelMap:
    """DEM CRS coordinates → fractional (column, row) of pixel centres (pixel (0, 0)'s centre at 0, 0)."""
    inv = ~ds.transform
    a, b, c, d, e, f = inv.a, inv.b, inv.c, inv.d, inv.e, inv.f

    def convert(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        return a * x + b * y + c - 0.5, d * x + e * y + f - 0.5

    return convert


def _cell_metres(ds: Any, frame: LocalFrame, pixels: PixelMap) -> tuple[float, float]:
    """The DEM cell's width and height in metres at home (from the pixel map's local derivative)."""
    h = 1.0
    c, r = pixels(np.array([0.0, h, 0.0]), np.array([0.0, 0.0, h]))
    jac = np.array([[c[1] - c[0], c[2] - c[0]], [r[1] - r[0], r[2] - r[0]]]) / h  # pixels per metre
    if not np.isfinite(jac).all() or abs(np.linalg.det(jac)) < 1e-15:
        raise DemError("the DEM's CRS cannot be related to the local frame at home")
    metres = np.linalg.inv(jac)  # columns: metres per pixel along the DEM's columns and rows
    return float(np.hypot(*metres[:, 0])), float(np.hypot(*metres[:, 1]))


def _check_cover(
    path: Path, ds: Any, bounds: tuple[float, float, float, float], pixels: PixelMap, cell_m: tuple[float, float]
) -> None:
    """The DEM must cover the region and home; else say how far short, on which side."""
    xmin, ymin, xmax, ymax = bounds
    t = np.linspace(0.0, 1.0, 257)
    inner = np.linspace(0.0, 1.0, 17)
    ex = np.concatenate([xmin + (xmax - xmin) * t, xmin + (xmax - xmin) * t, np.full(257, xmin), np.full(257, xmax)])
    ey = np.concatenate([np.full(257, ymin), np.full(257, ymax), ymin + (ymax - ymin) * t, ymin + (ymax - ymin) * t])
    gx, gy = np.meshgrid(xmin + (xmax - xmin) * inner, ymin + (ymax - ymin) * inner)
    cols, rows = pixels(np.concatenate([ex, gx.ravel(), [0.0]]), np.concatenate([ey, gy.ravel(), [0.0]]))
    if not (np.isfinite(cols).all() and np.isfinite(rows).all()):
        raise DemError(f"DEM {path}: the region cannot be projected into the DEM's CRS")
    lo, width, height = -0.5 - 1e-6, ds.width - 0.5 + 1e-6, ds.height - 0.5 + 1e-6
    short = {
        _side(ds.transform.a, ds.transform.d, -1): float(lo - cols.min()) * cell_m[0],
        _side(ds.transform.a, ds.transform.d, +1): float(cols.max() - width) * cell_m[0],
        _side(ds.transform.b, ds.transform.e, -1): float(lo - rows.min()) * cell_m[1],
        _side(ds.transform.b, ds.transform.e, +1): float(rows.max() - height) * cell_m[1],
    }
    side, metres = max(short.items(), key=lambda kv: kv[1])
    if metres > 0:
        raise DemError(f"DEM {path} does not cover the region: it stops {metres:.0f} m short on the {side} side")


def _side(dx: float, dy: float, sign: int) -> str:
    """The compass side that a step of ``sign`` along a pixel axis with CRS direction (dx, dy) leads to."""
    if abs(dx) >= abs(dy):
        return "east" if dx * sign > 0 else "west"
    return "north" if dy * sign > 0 else "south"


def _sample(ds: Any, path: Path, cols: FloatArray, rows: FloatArray) -> tuple[FloatArray, int]:
    """Band 1 read over the pixels around (cols, rows), voids filled, sampled bilinearly there."""
    c0 = max(0, min(math.floor(cols.min()) - 1, ds.width - 2))
    r0 = max(0, min(math.floor(rows.min()) - 1, ds.height - 2))
    c1 = min(ds.width, max(math.ceil(cols.max()) + 2, c0 + 2))
    r1 = min(ds.height, max(math.ceil(rows.max()) + 2, r0 + 2))
    if c1 - c0 < 2 or r1 - r0 < 2:
        raise DemError(f"DEM {path} is {ds.width} x {ds.height} cells: too small to interpolate")
    import rasterio.windows

    window = rasterio.windows.Window(c0, r0, c1 - c0, r1 - r0)
    data = ds.read(1, window=window, masked=True)
    values = np.ma.getdata(data).astype(np.float64) * float(ds.scales[0] or 1.0) + float(ds.offsets[0] or 0.0)
    values *= _unit_scale(ds, path)
    valid = ~np.ma.getmaskarray(data) & np.isfinite(values)
    voids = int((~valid).sum())
    if voids > MOSTLY_VOID * valid.size:
        raise DemError(f"DEM {path}: {voids} of the region's {valid.size} cells have no data")
    bad = valid & ((values < LOWEST_M) | (values > HIGHEST_M))
    if bad.any():
        v = float(values[bad][0])
        raise DemError(
            f"DEM {path}: height {v:g} m is outside {LOWEST_M:g}..{HIGHEST_M:g} m (wrong units, band or nodata)"
        )
    if voids:
        values[~valid] = np.nan
        import rasterio.fill

        values = rasterio.fill.fillnodata(values, mask=valid.astype(np.uint8), max_search_distance=FILL_PIXELS)
        left = int(np.isnan(values).sum())
        if left:
            raise DemError(f"DEM {path}: {left} cells without data are too far from data to fill")
    u = np.clip(cols - c0, 0.0, c1 - c0 - 1.0)
    v = np.clip(rows - r0, 0.0, r1 - r0 - 1.0)
    ci = np.minimum(np.floor(u).astype(np.int64), c1 - c0 - 2)
    ri = np.minimum(np.floor(v).astype(np.int64), r1 - r0 - 2)
    tu, tv = u - ci, v - ri
    top = values[ri, ci] * (1 - tu) + values[ri, ci + 1] * tu
    bottom = values[ri + 1, ci] * (1 - tu) + values[ri + 1, ci + 1] * tu
    return top * (1 - tv) + bottom * tv, voids


def _unit_scale(ds: Any, path: Path) -> float:
    unit = (ds.units[0] or "m").strip().lower() if ds.units else "m"
    if unit in ("m", "metre", "metres", "meter", "meters"):
        return 1.0
    if unit in _FEET or unit in _US_FEET:
        return _FEET.get(unit) or _US_FEET[unit]
    raise DemError(f"DEM {path}: heights in unknown unit {unit!r} (expected metres or feet)")


def _datum(crs: CRS, geoid_offset: float) -> str:
    offset = f", geoid offset {geoid_offset:+g} m" if geoid_offset else ""
    if crs.is_compound and len(crs.sub_crs_list) > 1:
        return f"{crs.sub_crs_list[1].name} (the raster's vertical CRS){offset}"
    if len(crs.axis_info) == 3 and crs.is_geographic:
        ellipsoid = crs.ellipsoid.name if crs.ellipsoid else "the ellipsoid"
        return f"ellipsoidal heights above {ellipsoid}{offset or ' (no geoid offset given: not mean sea level)'}"
    return ASSUMED_DATUM + offset

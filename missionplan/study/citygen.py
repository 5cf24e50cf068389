"""Synthetic but realistic cities as GeoJSON: blocks and streets, lots, varied heights, a few towers.

Used for the bundled example, the benchmarks and the paper's scenarios. Deterministic for a
seed. Coverage is the fraction of the ground that footprints cover; streets form a regular
grid whose blocks are cut into lots, each lot holding at most one building (a rectangle,
an L or, on big lots, a courtyard block with a hole).

``relief_grid`` and ``write_relief_tif`` make the ground to go with a city: a GeoTIFF in
EPSG:4326 as SRTM ships (1 arc-second posts, finer for small cities), a few smooth hills, a
valley and gentle noise, spanning ``relief_m`` from its lowest to its highest post.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.frame import LocalFrame

DEFAULT_ORIGIN = (47.3769, 8.5417)  # Zurich, where the notes' frame accuracy was measured
ARC_SECOND = 1.0 / 3600.0
RELIEF_BASE_M = 408.0  # Zurich's lake shore, metres above mean sea level
MIN_POSTS = 12  # across the city's narrower side, at least


@dataclass(frozen=True)
class CitySpec:
    width_m: float = 400.0
    height_m: float = 400.0
    coverage: float = 0.35
    min_height_m: float = 8.0
    max_height_m: float = 90.0
    tower_fraction: float = 0.06
    block_m: float = 70.0
    street_m: float = 16.0
    origin: tuple[float, float] = DEFAULT_ORIGIN
    seed: int = 0
    mixed_tags: bool = True  # heights as numbers, strings with units, or floor counts, as real files have them


def generate_city(spec: CitySpec) -> dict[str, Any]:
    """A GeoJSON FeatureCollection of building footprints (lon/lat) for the spec."""
    if not 0.0 < spec.coverage < 0.95:
        raise ValueError("coverage must be between 0 and 0.95")
    street = _street_width(spec)
    fill = min(spec.coverage / (spec.block_m / (spec.block_m + street)) ** 2, 0.92)
    footprints = _layout(spec, street, fill, np.random.default_rng(spec.seed))
    # One correction pass: edge blocks and rounding leave the first layout a little off target.
    achieved = float(shapely.area(footprints).sum()) / (spec.width_m * spec.height_m)
    fill = min(fill * spec.coverage / max(achieved, 1e-9), 0.95)
    rng = np.random.default_rng(spec.seed)
    footprints = _layout(spec, street, fill, rng)

    frame = LocalFrame(*spec.origin)
    features = []
    for geom in footprints:
        height = _height(rng, spec)
        lonlat = shapely.transform(geom, _to_lonlat(frame, spec))
        features.append(
            {
                "type": "Feature",
                "properties": _height_tags(height, rng, spec.mixed_tags) | {"building": "yes"},
                "geometry": _rounded(shapely.geometry.mapping(lonlat)),
            }
        )
    return {"type": "FeatureCollection", "features": features}


def add_end_points(
    city: dict[str, Any],
    spec: CitySpec,
    start_en: tuple[float, float],
    goal_en: tuple[float, float],
    alt: float = 10.0,
    goal_alt: float | None = None,
) -> dict[str, Any]:
    """Add start and goal Points on the street centre line nearest the given city coordinates."""
    frame = LocalFrame(*spec.origin)
    for role, (x, y) in (("start", start_en), ("goal", goal_en)):
        cx, cy = street_point(spec, x, y)
        lon, lat = _to_lonlat(frame, spec)(np.array([[cx, cy]]))[0]
        city["features"].append(
            {
                "type": "Feature",
                "properties": {"role": role, "alt": alt if role == "start" or goal_alt is None else goal_alt},
                "geometry": {"type": "Point", "coordinates": [round(float(lon), 7), round(float(lat), 7)]},
            }
        )
    return city


def street_point(spec: CitySpec, x: float, y: float) -> tuple[float, float]:
    """The point on a street centre line nearest (x, y), in city metres."""
    street = _street_width(spec)
    pitch = spec.block_m + street
    sx, sy = round(x / pitch) * pitch, round(y / pitch) * pitch  # nearest north-south / east-west street
    cx, cy = (sx, y) if abs(sx - x) <= abs(sy - y) else (x, sy)
    return min(max(cx, street / 2), spec.width_m - street / 2), min(max(cy, street / 2), spec.height_m - street / 2)


def _layout(spec: CitySpec, street: float, fill: float, rng: np.random.Generator) -> list[Any]:
    pitch = spec.block_m + street
    footprints = []
    for bx in np.arange(street / 2, spec.width_m - street / 2, pitch):
        for by in np.arange(street / 2, spec.height_m - street / 2, pitch):
            block = (bx, by, min(bx + spec.block_m, spec.width_m), min(by + spec.block_m, spec.height_m))
            for lot in _split(block, rng):
                building = _building_on(lot, fill, rng)
                if building is not None:
                    footprints.append(building)
    return footprints


def _street_width(spec: CitySpec) -> float:
    """The spec's street width, narrowed where blocks could not otherwise reach the coverage."""
    if spec.coverage / (spec.block_m / (spec.block_m + spec.street_m)) ** 2 > 0.85:
        return max(6.0, spec.block_m * (math.sqrt(0.85 / spec.coverage) - 1.0))
    return spec.street_m


def _to_lonlat(frame: LocalFrame, spec: CitySpec) -> Any:
    """City coordinates (0..width, 0..height) → lon/lat, with the city centred on the origin."""

    def convert(xy: np.ndarray) -> np.ndarray:
        lon, lat = frame.en_to_lonlat(xy[:, 0] - spec.width_m / 2, xy[:, 1] - spec.height_m / 2)
        return np.column_stack([lon, lat])

    return convert


def _split(
    block: tuple[float, float, float, float], rng: np.random.Generator
) -> list[tuple[float, float, float, float]]:
    """Cut a block into lots of about 15-45 m by random guillotine cuts."""
    x0, y0, x1, y1 = block
    w, h = x1 - x0, y1 - y0
    if (max(w, h) < 45 and rng.random() < 0.7) or max(w, h) < 20:
        return [block]
    if w >= h:
        cut = x0 + w * rng.uniform(0.35, 0.65)
        return _split((x0, y0, cut, y1), rng) + _split((cut, y0, x1, y1), rng)
    cut = y0 + h * rng.uniform(0.35, 0.65)
    return _split((x0, y0, x1, cut), rng) + _split((x0, cut, x1, y1), rng)


def _building_on(lot: tuple[float, float, float, float], fill: float, rng: np.random.Generator) -> Any:
    """A footprint covering about ``fill`` of the lot on average (fewer, fuller lots when sparse)."""
    x0, y0, x1, y1 = lot
    share = float(np.clip(fill * rng.uniform(0.85, 1.15), 0.05, 0.95))
    scale = math.sqrt(max(share, 0.45))
    if rng.random() > share / scale**2:
        return None
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    hw, hh = (x1 - x0) * scale / 2, (y1 - y0) * scale / 2
    shape = shapely.box(cx - hw, cy - hh, cx + hw, cy + hh)
    kind = rng.random()
    if kind < 0.2 and hw > 8 and hh > 8:  # an L: take a corner out
        sx, sy = rng.choice([-1, 1]), rng.choice([-1, 1])
        corner = shapely.box(cx, cy, cx + sx * hw * 1.01, cy + sy * hh * 1.01)
        shape = shape.difference(shapely.box(*corner.bounds))
    elif kind < 0.3 and hw > 14 and hh > 14:  # a courtyard block
        shape = shapely.Polygon(
            shape.exterior.coords, [shapely.box(cx - hw / 3, cy - hh / 3, cx + hw / 3, cy + hh / 3).exterior.coords]
        )
    return shapely.orient_polygons(shape) if hasattr(shapely, "orient_polygons") else shape


def _height(rng: np.random.Generator, spec: CitySpec) -> float:
    lo, hi = spec.min_height_m, spec.max_height_m
    if rng.random() < spec.tower_fraction:
        return float(round(rng.uniform(lo + 0.6 * (hi - lo), hi), 1))
    median = lo + 0.15 * (hi - lo)
    return float(round(np.clip(median * math.exp(rng.normal(0.0, 0.45)), lo, hi), 1))


def _height_tags(height: float, rng: np.random.Generator, mixed: bool) -> dict[str, Any]:
    if not mixed:
        return {"height": height}
    pick = rng.random()
    if pick < 0.6:
        return {"height": height}
    if pick < 0.75:
        return {"height": f"{height:g} m"}
    if pick < 0.82:
        return {"height": f"{height / 0.3048:.0f}'"}
    return {"building:levels": str(max(1, math.ceil(height / 3.0)))}


def _rounded(geometry: Any) -> Any:
    """Coordinates at 1e-7 degrees (about 1 cm), as OSM stores them."""

    def walk(c: Any) -> Any:
        if isinstance(c[0], (int, float)):
            return [round(float(c[0]), 7), round(float(c[1]), 7)]
        return [walk(x) for x in c]

    return {"type": geometry["type"], "coordinates": walk(geometry["coordinates"])}


@dataclass(frozen=True)
class Relief:
    """Ground heights (metres above mean sea level) on a lon/lat grid: row 0 is the northern edge."""

    west: float  # degrees, the western edge of the first column's pixels
    north: float  # degrees, the northern edge of the first row's pixels
    res_deg: float  # pixel size in degrees, both ways
    heights: npt.NDArray[np.float64]  # (rows, cols), pixel centres


def relief_grid(
    spec: CitySpec,
    relief_m: float,
    seed: int | None = None,
    *,
    base_m: float = RELIEF_BASE_M,
    margin_m: float | None = None,
) -> Relief:
    """Synthetic ground for the city of ``spec``: its extent plus ``margin_m`` (a quarter of its size,
    100 m at least), heights from ``base_m`` to ``base_m + relief_m``. Deterministic for a seed
    (``spec.seed`` by default)."""
    if not (math.isfinite(relief_m) and relief_m >= 0):
        raise ValueError(f"relief must be a non-negative number of metres, got {relief_m}")
    size = max(spec.width_m, spec.height_m)
    margin = max(100.0, size / 4) if margin_m is None else float(margin_m)
    lat0, lon0 = spec.origin
    metres_per_degree = 111_320.0
    across = min(spec.width_m / math.cos(math.radians(lat0)), spec.height_m) / metres_per_degree  # degrees
    res = ARC_SECOND
    while across / res < MIN_POSTS:  # 1, 1/3, 1/9 ... arc-second, as SRTM and the USGS 3DEP products
        res /= 3
    frame = LocalFrame(lat0, lon0)
    hx, hy = spec.width_m / 2 + margin, spec.height_m / 2 + margin
    ex = np.array([-hx, hx, hx, -hx, 0.0, 0.0, -hx, hx])
    ey = np.array([-hy, -hy, hy, hy, -hy, hy, 0.0, 0.0])
    lon, lat = frame.en_to_lonlat(ex, ey)
    west, east = math.floor(lon.min() / res) * res - res, math.ceil(lon.max() / res) * res + res
    south, north = math.floor(lat.min() / res) * res - res, math.ceil(lat.max() / res) * res + res
    cols, rows = round((east - west) / res), round((north - south) / res)
    clon = west + (np.arange(cols) + 0.5) * res
    clat = north - (np.arange(rows) + 0.5) * res
    x, y = frame.lonlat_to_en(*np.meshgrid(clon, clat))
    shape = _landscape(x, y, size, np.random.default_rng(spec.seed if seed is None else seed))
    span = float(shape.max() - shape.min())
    heights = base_m + (shape - shape.min()) * (relief_m / span if span > 0 else 0.0)
    return Relief(float(west), float(north), float(res), heights)


def write_relief_tif(
    path: str | Path,
    spec: CitySpec,
    relief_m: float,
    seed: int | None = None,
    *,
    base_m: float = RELIEF_BASE_M,
    margin_m: float | None = None,
) -> Path:
    """Write ``relief_grid``'s ground as a float32 GeoTIFF in EPSG:4326 (heights in metres, orthometric)."""
    import rasterio  # type: ignore[import-untyped]  # only the relief needs it
    from rasterio.transform import from_origin  # type: ignore[import-untyped]

    relief = relief_grid(spec, relief_m, seed, base_m=base_m, margin_m=margin_m)
    rows, cols = relief.heights.shape
    path = Path(path)
    profile = {
        "driver": "GTiff",
        "width": cols,
        "height": rows,
        "count": 1,
        "dtype": "float32",
        "crs": "EPSG:4326",
        "transform": from_origin(relief.west, relief.north, relief.res_deg, relief.res_deg),
        "compress": "deflate",
    }
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(relief.heights.astype(np.float32), 1)
        ds.units = ("metre",)
        ds.update_tags(SOURCE="missionplan synthetic relief", VERTICAL_DATUM="orthometric (as EGM96)")
    return path


def _landscape(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64], size: float, rng: np.random.Generator) -> Any:
    """Unscaled relief at ENU (x, y): gaussian hills, a valley that falls along its length, soft noise."""
    h = np.zeros_like(x)
    extent = float(max(np.abs(x).max(), np.abs(y).max()))
    for _ in range(int(rng.integers(2, 5))):
        cx, cy = rng.uniform(-extent, extent, 2)
        sx, sy = size * rng.uniform(0.15, 0.4, 2)
        h += rng.uniform(0.5, 1.0) * np.exp(-((x - cx) ** 2) / (2 * sx**2) - (y - cy) ** 2 / (2 * sy**2))
    angle = rng.uniform(0, math.pi)
    ux, uy = math.cos(angle), math.sin(angle)
    ox, oy = rng.uniform(-0.3, 0.3, 2) * size
    across = -(x - ox) * uy + (y - oy) * ux
    along = (x - ox) * ux + (y - oy) * uy
    h -= rng.uniform(0.6, 1.0) * np.exp(-(across**2) / (2 * (size * rng.uniform(0.08, 0.15)) ** 2))
    h += 0.25 * along / size  # the valley floor falls one way, as a river's does
    for _ in range(12):
        wave = size * rng.uniform(0.1, 0.6)
        k = rng.uniform(0, 2 * math.pi)
        h += 0.08 * (wave / size) * np.cos(2 * math.pi * (x * math.cos(k) + y * math.sin(k)) / wave + rng.uniform(0, 7))
    return h

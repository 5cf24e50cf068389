"""Reading elevation rasters onto the local frame, against surfaces the test knows exactly.

The oracle: planes z = a + b u + c v in each DEM's own CRS (u, v its coordinates), written at
pixel centres, for which the DEM's bilinear surface is the plane itself, evaluated at ENU
points converted to that CRS with pyproj here, independently of geo.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely
from pyproj import Transformer
from rasterio.transform import from_origin

from geo.frame import LocalFrame
from geo.terrain.dem import DemError, ground_under, read_dem
from geo.terrain.ground import GroundGrid
from missionplan.study.citygen import CitySpec, relief_grid, write_relief_tif
from tests.helpers import clamped_bilinear

LAT0, LON0 = 47.3769, 8.5417
FRAME = LocalFrame(LAT0, LON0)
AEQD = f"+proj=aeqd +lat_0={LAT0} +lon_0={LON0} +ellps=WGS84 +units=m"
ARC = 1 / 3600
REGION = (-1500.0, -1200.0, 1500.0, 1200.0)


def to_crs(crs: str, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    east, north = Transformer.from_crs(AEQD, crs, always_xy=True).transform(x, y)
    return np.asarray(east), np.asarray(north)


def lonlat_plane(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    return 520.0 + 20_000.0 * (lon - LON0) - 30_000.0 * (lat - LAT0)


def utm_plane(e: np.ndarray, n: np.ndarray) -> np.ndarray:
    return 480.0 + 0.12 * (e - 465_000.0) + 0.07 * (n - 5_247_000.0)


def write_tif(
    path: Path,
    west: float,
    north: float,
    res: float,
    shape: tuple[int, int],
    crs: str | None,
    plane: object,
    nodata: float | None = -9999.0,
    dtype: str = "float64",
) -> np.ndarray:
    """A GeoTIFF whose pixel centres hold plane(u, v); returns the written array."""
    rows, cols = shape
    u = west + (np.arange(cols) + 0.5) * res
    v = north - (np.arange(rows) + 0.5) * res
    z = plane(*np.meshgrid(u, v)) if callable(plane) else np.full(shape, float(plane))  # type: ignore[arg-type]
    profile = {
        "driver": "GTiff",
        "width": cols,
        "height": rows,
        "count": 1,
        "dtype": dtype,
        "transform": from_origin(west, north, res, res),
        "nodata": nodata,
    }
    if crs is not None:
        profile["crs"] = crs
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(z.astype(dtype), 1)
    return np.asarray(z)


def zurich_tif(path: Path, plane: object = lonlat_plane, crs: str | None = "EPSG:4326", **kw: object) -> np.ndarray:
    return write_tif(path, LON0 - 0.03, LAT0 + 0.02, ARC, (144, 216), crs, plane, **kw)  # type: ignore[arg-type]


def check_plane(path: Path, crs: str, plane: object, step: float | None = None) -> None:
    terrain = read_dem(path, FRAME, REGION, step=step)
    g = terrain.ground
    rng = np.random.default_rng(3)
    x, y = rng.uniform(REGION[0], REGION[2], 2000), rng.uniform(REGION[1], REGION[3], 2000)
    home = plane(*to_crs(crs, np.zeros(1), np.zeros(1)))[0]  # type: ignore[operator]
    truth = plane(*to_crs(crs, x, y)) - home  # type: ignore[operator]
    assert np.abs(g.at(x, y) - truth).max() < 2e-3  # the projection is not linear across a cell, by far less
    px, py = np.meshgrid(g.x0 + g.step * np.arange(g.shape[0]), g.y0 + g.step * np.arange(g.shape[1]), indexing="ij")
    inside = (px >= REGION[0]) & (px <= REGION[2]) & (py >= REGION[1]) & (py <= REGION[3])
    at_posts = plane(*to_crs(crs, px[inside], py[inside])) - home  # type: ignore[operator]
    assert np.abs(g.z[inside] - at_posts).max() < 1e-6  # the DEM's own surface, exact at the posts
    assert terrain.home_amsl == pytest.approx(home, abs=1e-6)
    assert g.at(0.0, 0.0)[()] == pytest.approx(0.0, abs=1e-9)
    assert g.x0 <= REGION[0] and g.x0 + g.step * (g.shape[0] - 1) >= REGION[2]
    assert g.y0 <= REGION[1] and g.y0 + g.step * (g.shape[1] - 1) >= REGION[3]
    assert terrain.filled_posts == 0 and "orthometric" in terrain.datum


def test_geographic_dem_matches_the_plane_at_native_spacing(tmp_path: Path) -> None:
    zurich_tif(tmp_path / "dem.tif")
    check_plane(tmp_path / "dem.tif", "EPSG:4326", lonlat_plane)
    g = read_dem(tmp_path / "dem.tif", FRAME, REGION).ground
    east_m = ARC * np.pi / 180 * 6_378_137 * np.cos(np.radians(LAT0))  # one arc-second of longitude, about 21 m
    assert g.step == pytest.approx(east_m, rel=0.01)


def test_utm_dem_and_a_chosen_step(tmp_path: Path) -> None:
    e0, n0 = to_crs("EPSG:32632", np.zeros(1), np.zeros(1))
    west, north = float(e0[0]) - 2500, float(n0[0]) + 2000
    write_tif(tmp_path / "utm.tif", west, north, 25.0, (160, 200), "EPSG:32632", utm_plane)
    check_plane(tmp_path / "utm.tif", "EPSG:32632", utm_plane)
    check_plane(tmp_path / "utm.tif", "EPSG:32632", utm_plane, step=7.5)
    assert read_dem(tmp_path / "utm.tif", FRAME, REGION, step=7.5).ground.step == 7.5


def test_vrt_mosaic_of_two_tiles(tmp_path: Path) -> None:
    west, north, rows, cols = LON0 - 0.03, LAT0 + 0.02, 144, 216
    half = cols // 2
    write_tif(tmp_path / "w.tif", west, north, ARC, (rows, half), "EPSG:4326", lonlat_plane)
    write_tif(tmp_path / "e.tif", west + half * ARC, north, ARC, (rows, cols - half), "EPSG:4326", lonlat_plane)
    wkt = rasterio.crs.CRS.from_epsg(4326).to_wkt()
    sources = "".join(
        f'<SimpleSource><SourceFilename relativeToVRT="1">{name}</SourceFilename><SourceBand>1</SourceBand>'
        f'<SrcRect xOff="0" yOff="0" xSize="{w}" ySize="{rows}"/><DstRect xOff="{off}" yOff="0" xSize="{w}" '
        f'ySize="{rows}"/></SimpleSource>'
        for name, off, w in (("w.tif", 0, half), ("e.tif", half, cols - half))
    )
    (tmp_path / "mosaic.vrt").write_text(
        f'<VRTDataset rasterXSize="{cols}" rasterYSize="{rows}"><SRS>{wkt}</SRS>'
        f"<GeoTransform>{west!r}, {ARC!r}, 0, {north!r}, 0, {-ARC!r}</GeoTransform>"
        f'<VRTRasterBand dataType="Float64" band="1"><NoDataValue>-9999</NoDataValue>{sources}</VRTRasterBand>'
        "</VRTDataset>"
    )
    with rasterio.open(tmp_path / "mosaic.vrt") as ds:
        assert ds.width == cols and ds.crs.to_epsg() == 4326
    check_plane(tmp_path / "mosaic.vrt", "EPSG:4326", lonlat_plane)


def test_flat_dem_gives_zero_ground(tmp_path: Path) -> None:
    zurich_tif(tmp_path / "flat.tif", plane=432.5)
    terrain = read_dem(tmp_path / "flat.tif", FRAME, REGION, geoid_offset=-48.0)
    assert (terrain.ground.z == 0.0).all()
    assert terrain.home_amsl == pytest.approx(432.5 - 48.0)
    assert "geoid offset -48" in terrain.datum


def test_the_vertical_datum_comes_from_the_raster_when_it_has_one(tmp_path: Path) -> None:
    for crs, says in (("EPSG:4326+5773", "EGM96 height"), ("EPSG:4979", "ellipsoidal heights above WGS 84")):
        zurich_tif(tmp_path / "dem.tif", crs=crs)
        terrain = read_dem(tmp_path / "dem.tif", FRAME, REGION)
        assert terrain.datum.startswith(says), terrain.datum
        assert terrain.home_amsl == pytest.approx(520.0, abs=1e-6)  # the plane at home


def test_heights_in_feet_are_converted(tmp_path: Path) -> None:
    zurich_tif(tmp_path / "dem.tif", plane=lambda u, v: lonlat_plane(u, v) / 0.3048)
    with rasterio.open(tmp_path / "dem.tif", "r+") as ds:
        ds.units = ("ft",)
    check_plane(tmp_path / "dem.tif", "EPSG:4326", lonlat_plane)


def test_small_voids_are_filled_and_counted(tmp_path: Path) -> None:
    z = zurich_tif(tmp_path / "dem.tif")
    with rasterio.open(tmp_path / "dem.tif", "r+") as ds:
        holed = z.copy()
        holed[70:74, 106:110] = -9999.0  # 16 cells without data, around home
        ds.write(holed, 1)
    terrain = read_dem(tmp_path / "dem.tif", FRAME, REGION)
    assert terrain.filled_posts == 16
    assert np.isfinite(terrain.ground.z).all()
    home = lonlat_plane(np.array([LON0]), np.array([LAT0]))[0]
    # interpolated from the void's rim: within the heights around it
    assert z[68:76, 104:112].min() - 1e-6 <= terrain.home_amsl <= z[68:76, 104:112].max() + 1e-6
    assert abs(terrain.home_amsl - home) < 2 * 30_000.0 * ARC  # within two cells' rise of the truth


def test_nan_nodata_is_a_void_too(tmp_path: Path) -> None:
    z = zurich_tif(tmp_path / "dem.tif", nodata=float("nan"))
    with rasterio.open(tmp_path / "dem.tif", "r+") as ds:
        holed = z.copy()
        holed[60:62, 100:102] = np.nan  # inside the region
        ds.write(holed, 1)
    assert read_dem(tmp_path / "dem.tif", FRAME, REGION).filled_posts == 4


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: None, "no such file"),
        (lambda p: p.write_text("not a raster\n"), "not a raster"),
        (lambda p: zurich_tif(p, crs=None), "no coordinate reference system"),
        (lambda p: zurich_tif(p, plane=lambda u, v: lonlat_plane(u, v) + 9000.0), "outside -500..9000"),
        (lambda p: zurich_tif(p, plane=-32768.0, nodata=None), "outside -500..9000"),
    ],
)
def test_unusable_files_say_why(tmp_path: Path, make: object, message: str) -> None:
    path = tmp_path / "dem.tif"
    make(path)  # type: ignore[operator]
    with pytest.raises(DemError, match=message) as err:
        read_dem(path, FRAME, REGION)
    assert "\n" not in str(err.value)


def test_a_dem_that_stops_short_says_where_and_by_how_much(tmp_path: Path) -> None:
    # ends 0.01 degrees east of home: about 753 m, where the region reaches 1500 m
    write_tif(tmp_path / "dem.tif", LON0 - 0.03, LAT0 + 0.02, ARC, (144, 144), "EPSG:4326", lonlat_plane)
    with pytest.raises(DemError, match="east side") as err:
        read_dem(tmp_path / "dem.tif", FRAME, REGION)
    short = float(str(err.value).split("stops ")[1].split(" m")[0])
    assert abs(short - (1500 - 0.01 * np.pi / 180 * 6_378_137 * np.cos(np.radians(LAT0)))) < 25
    with pytest.raises(DemError, match="south side"):
        read_dem(tmp_path / "dem.tif", FRAME, (-500.0, -5000.0, 500.0, 500.0))


def test_mostly_void_and_unfillable_regions_are_errors(tmp_path: Path) -> None:
    z = zurich_tif(tmp_path / "dem.tif")
    with rasterio.open(tmp_path / "dem.tif", "r+") as ds:
        holed = z.copy()
        holed[:, : int(0.8 * z.shape[1])] = -9999.0
        ds.write(holed, 1)
    with pytest.raises(DemError, match="have no data"):
        read_dem(tmp_path / "dem.tif", FRAME, REGION)
    with rasterio.open(tmp_path / "dem.tif", "r+") as ds:
        holed = z.copy()
        holed[37:107, 73:143] = -9999.0  # too wide to interpolate across, though less than half the region
        ds.write(holed, 1)
    with pytest.raises(DemError, match="too far from data"):
        read_dem(tmp_path / "dem.tif", FRAME, REGION)


def test_bad_arguments(tmp_path: Path) -> None:
    zurich_tif(tmp_path / "dem.tif")
    with pytest.raises(DemError, match="not a box"):
        read_dem(tmp_path / "dem.tif", FRAME, (10.0, 0.0, -10.0, 5.0))
    with pytest.raises(DemError, match="positive"):
        read_dem(tmp_path / "dem.tif", FRAME, REGION, step=0.0)


def test_ground_under_footprints_bounds_the_ground_under_them() -> None:
    rng = np.random.default_rng(5)
    z = np.cumsum(np.cumsum(rng.normal(0, 1, (40, 40)), 0), 1)  # rough, hilly
    ground = GroundGrid(-200.0, -200.0, 10.0, z)
    polys = []
    for _ in range(60):
        cx, cy = rng.uniform(-160, 150, 2)  # inside the posts (-200..190)
        n = int(rng.integers(3, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(2, 30, n)
        polys.append(shapely.Polygon(np.column_stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)])).buffer(0))
    lowest, highest = ground_under(np.array(polys, dtype=object), ground)
    for poly, lo, hi in zip(polys, lowest, highest, strict=True):
        xmin, ymin, xmax, ymax = poly.bounds
        gx, gy = np.meshgrid(np.linspace(xmin, xmax, 120), np.linspace(ymin, ymax, 120))
        keep = shapely.contains_xy(poly, gx, gy)
        h = clamped_bilinear(z, -200.0, -200.0, 10.0, gx[keep], gy[keep])
        assert lo <= h.min() + 1e-9 and hi >= h.max() - 1e-9
        box = clamped_bilinear(z, -200.0, -200.0, 10.0, gx.ravel(), gy.ravel())
        # no looser than the posts of the cells the bounding box touches
        i0, i1 = int(np.floor((xmin + 200) / 10)), int(np.ceil((xmax + 200) / 10))
        j0, j1 = int(np.floor((ymin + 200) / 10)), int(np.ceil((ymax + 200) / 10))
        assert hi == z[i0 : i1 + 1, j0 : j1 + 1].max() and lo == z[i0 : i1 + 1, j0 : j1 + 1].min()
        assert hi >= box.max() - 1e-9
    with pytest.raises(ValueError, match="empty"):
        ground_under(np.array([shapely.Polygon()], dtype=object), ground)


def test_relief_generator_writes_a_readable_geotiff_spanning_the_relief(tmp_path: Path) -> None:
    spec = CitySpec(width_m=300, height_m=300, seed=4)
    path = write_relief_tif(tmp_path / "city.tif", spec, 80.0)
    with rasterio.open(path) as ds:
        z = ds.read(1).astype(float)
        assert ds.crs.to_epsg() == 4326
        assert z.max() - z.min() == pytest.approx(80.0, abs=1e-3)
        to_lonlat = Transformer.from_crs(AEQD, "EPSG:4326", always_xy=True)  # spec.origin is Zurich, as FRAME
        lon, lat = to_lonlat.transform([-150, 150, 150, -150], [-150, -150, 150, 150])
        west, south, east, north = ds.bounds
        assert west < min(lon) and east > max(lon) and south < min(lat) and north > max(lat)
        across = (max(lat) - min(lat)) / abs(ds.transform.e)
        assert across >= 10, "at least ten posts across a 300 m city"
    # smooth, not noise: neighbouring posts differ by a small part of the relief
    assert np.abs(np.diff(z, axis=0)).max() < 0.2 * 80 and np.abs(np.diff(z, axis=1)).max() < 0.2 * 80
    terrain = read_dem(path, LocalFrame(*spec.origin), (-150.0, -150.0, 150.0, 150.0))
    assert terrain.ground.z.max() - terrain.ground.z.min() > 10.0, "the city itself is not flat"
    assert np.array_equal(relief_grid(spec, 80.0).heights, relief_grid(spec, 80.0).heights)
    assert not np.array_equal(relief_grid(spec, 80.0).heights, relief_grid(spec, 80.0, seed=9).heights)
    assert np.ptp(relief_grid(spec, 0.0).heights) == 0.0

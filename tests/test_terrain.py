"""Issue 8: plans and missions over a ground elevation model (--dem).

The DEMs here are planes written as GeoTIFFs in UTM 32N, for which the bilinear surface is the
plane itself: the oracle evaluates the plane at each point (converted with pyproj on its own),
so it shares nothing with geo/terrain/dem.py or the map."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely
from pyproj import Transformer
from rasterio.transform import from_origin

import missionplan
from geo import LocalFrame
from missionplan.errors import BadInput
from missionplan.workflow.sequence import MissionOptions, run_mission
from sitl import VehicleEmulator
from tests.conftest import free_udp_port
from tests.helpers import city_file, cli, fly_and_record

LAT, LON = 47.37, 8.54
FRAME = LocalFrame(LAT, LON)
TO_UTM = Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
HOME_UTM = TO_UTM.transform(LON, LAT)
BASE = 400.0  # the plane's height at home, metres above sea level


def plane(slope_e: float, slope_n: float = 0.0):  # type: ignore[no-untyped-def]
    """Height above sea level at UTM (x, y) of a plane through BASE at home."""
    return lambda x, y: BASE + slope_e * (x - HOME_UTM[0]) + slope_n * (y - HOME_UTM[1])


def write_dem(path: Path, height, cell: float = 10.0, half: float = 600.0) -> Path:  # type: ignore[no-untyped-def]
    """A GeoTIFF of ``height`` sampled at pixel centres over +-half metres around home (UTM 32N)."""
    n = int(2 * half / cell)
    x0, y0 = HOME_UTM[0] - half, HOME_UTM[1] + half
    cols, rows = np.meshgrid(np.arange(n), np.arange(n))
    z = height(x0 + (cols + 0.5) * cell, y0 - (rows + 0.5) * cell).astype(np.float32)
    profile = {
        "driver": "GTiff",
        "width": n,
        "height": n,
        "count": 1,
        "dtype": "float32",
        "crs": "EPSG:32632",
        "transform": from_origin(x0, y0, cell, cell),
    }
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(z, 1)
    return path


def ground_above_home(height, enu: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The oracle: the plane under each ENU point, in metres above home's ground."""
    lon, lat = FRAME.en_to_lonlat(enu[:, 0], enu[:, 1])
    x, y = TO_UTM.transform(lon, lat)
    return np.asarray(height(np.asarray(x), np.asarray(y))) - BASE


def sampled(path: np.ndarray, step: float = 0.25) -> np.ndarray:
    out = [
        p + t * (q - p)
        for p, q in itertools.pairwise(path)
        for t in np.linspace(0, 1, max(2, int(np.linalg.norm(q - p) / step) + 1))
    ]
    return np.array(out)


def box(x0: float, y0: float, x1: float, y1: float) -> dict:
    lon, lat = FRAME.en_to_lonlat([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0])
    return {"type": "Polygon", "coordinates": [[[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]]}


def city(
    buildings: list[tuple[tuple[float, float, float, float], float]], goal: tuple[float, float], alt: float = 10.0
) -> dict:
    features = [{"type": "Feature", "geometry": box(*b), "properties": {"height": h}} for b, h in buildings]
    for role, (x, y) in (("start", (0.0, 0.0)), ("goal", goal)):
        lon, lat = FRAME.en_to_lonlat(x, y)
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]},
                "properties": {"role": role, "alt": alt},
            }
        )
    lon0, lat0 = FRAME.en_to_lonlat(-100.0, -100.0)
    lon1, lat1 = FRAME.en_to_lonlat(400.0, 150.0)
    return {
        "type": "FeatureCollection",
        "bbox": [float(lon0), float(lat0), float(lon1), float(lat1)],
        "features": features,
    }


HILL = plane(0.15)  # rising 15 % to the east: 45 m over the 300 m route
OPEN = city([((140.0, 40.0, 160.0, 60.0), 10.0)], goal=(300.0, 0.0))
OVER = city([((140.0, -30.0, 160.0, 30.0), 20.0)], goal=(300.0, 0.0))  # a 20 m block astride the route, uphill


def test_a_flat_dem_gives_exactly_the_flat_plan(tmp_path: Path, example_city: Path) -> None:
    flat = tmp_path / "flat.tif"
    plain = missionplan.plan(str(example_city))
    home = plain.frame  # the example is not at FRAME's home: a level DEM over its own area
    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    hx, hy = to_utm.transform(home.lon0, home.lat0)
    n, cell = 80, 10.0
    profile = {
        "driver": "GTiff",
        "width": n,
        "height": n,
        "count": 1,
        "dtype": "float32",
        "crs": "EPSG:32632",
        "transform": from_origin(hx - 400, hy + 400, cell, cell),
    }
    with rasterio.open(flat, "w", **profile) as dst:
        dst.write(np.full((n, n), 431.0, np.float32), 1)
    on_dem = missionplan.plan(str(example_city), dem=str(flat))
    assert np.array_equal(plain.waypoints, on_dem.waypoints)
    assert plain.metrics.path_length_m == on_dem.metrics.path_length_m
    assert plain.clearance.distance == on_dem.clearance.distance
    assert on_dem.terrain is not None and on_dem.terrain.home_amsl == pytest.approx(431.0)
    assert plain.to_dict()["frame"]["ground"].startswith("ground assumed flat")
    wp = on_dem.to_dict()["waypoints"][1]
    assert wp["agl"] == wp["alt"] and wp["amsl"] == pytest.approx(431.0 + wp["alt"], abs=1e-3)


def test_a_route_up_a_hill_keeps_its_clearance_and_altitude_above_the_slope(tmp_path: Path) -> None:
    dem = write_dem(tmp_path / "hill.tif", HILL)
    result = missionplan.plan(OPEN, dem=str(dem), max_range=1000)
    assert result.ok, result.violations
    assert result.goal[2] == pytest.approx(10.0 + ground_above_home(HILL, result.goal[None, :])[0], abs=0.05)
    pts = sampled(result.waypoints)
    agl = pts[:, 2] - ground_above_home(HILL, pts)
    assert agl.min() >= result.params.min_alt - 1e-6 and agl.max() <= result.params.max_alt + 1e-6
    # distance to the solid under a plane of slope s: the height above it times cos(atan(s))
    assert (agl * np.cos(np.arctan(0.15))).min() >= result.params.clearance_needed - 0.05
    assert result.ground_clearance.distance >= result.params.clearance_needed
    flat = missionplan.plan(OPEN, max_range=1000)
    assert flat.waypoints[-1, 2] == pytest.approx(10.0), "without the DEM the goal is 10 m above home"


def test_a_building_on_the_hill_is_seen_at_its_true_roof(tmp_path: Path) -> None:
    dem = write_dem(tmp_path / "hill.tif", HILL)
    result = missionplan.plan(OVER, dem=str(dem), max_range=1000)
    assert result.ok, result.violations
    corners = np.array([[140.0, -30.0], [160.0, -30.0], [160.0, 30.0], [140.0, 30.0]])
    highest = ground_above_home(HILL, np.column_stack([corners, np.zeros(4)])).max()
    assert result.buildings.tops[0] >= highest + 20.0 - 1e-6, "the roof stands on the highest ground under it"
    footprint = shapely.box(140.0, -30.0, 160.0, 30.0)
    pts = sampled(result.waypoints)
    above = shapely.contains(footprint.buffer(result.params.clearance_needed), shapely.points(pts[:, :2]))
    if above.any():  # over the block: above its true roof by the clearance
        assert pts[above, 2].min() >= highest + 20.0 + result.params.clearance_needed - 0.05
    flat = missionplan.plan(OVER, max_range=1000)
    assert flat.buildings.tops[0] == 20.0


def test_the_emulator_flies_the_terrain_corrected_mission_clear_of_the_slope(tmp_path: Path) -> None:
    dem = write_dem(tmp_path / "hill.tif", HILL)
    result = missionplan.plan(OPEN, dem=str(dem), max_range=1000)
    port = free_udp_port()
    home = (LAT, LON, BASE)

    def ground(e: float, n: float) -> float:  # the emulated world's hillside, from the same plane
        return float(ground_above_home(HILL, np.array([[e, n, 0.0]]))[0])

    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "px4", home, speedup=40.0, ground=ground):
        from missionplan.vehicle.verified_upload import open_session

        session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
        try:
            outcome = run_mission(result, session, MissionOptions(rtl_alt=80.0), report=False)
            assert outcome.uploaded, outcome.errors
            track = np.array(fly_and_record(session, timeout=90))
        finally:
            session.close()
    enu = FRAME.to_enu(track)
    airborne = enu[enu[:, 2] > 0.3]
    cruising = airborne[np.hypot(airborne[:, 0], airborne[:, 1]) > 1.0]  # after the climb out of home
    height = cruising[:, 2] - ground_above_home(HILL, cruising)
    goal = np.hypot(cruising[:, 0] - result.goal[0], cruising[:, 1] - result.goal[1]) < 1.0
    assert height[~goal].min() >= result.params.safety_distance, "the flown track stays above the slope"
    assert enu[-1, 2] == pytest.approx(result.goal[2] - 10.0, abs=0.5), "it lands on the hillside at the goal"


def test_amsl_and_terrain_altitude_frames(tmp_path: Path) -> None:
    dem = write_dem(tmp_path / "hill.tif", HILL)
    path = city_file(tmp_path, OPEN)
    amsl = cli(
        "--geojson",
        path,
        "--dem",
        str(dem),
        "--max-range",
        "1000",
        "--alt-frame",
        "amsl",
        "--plan-out",
        str(tmp_path / "a.plan"),
        "--json",
        "-",
    )
    assert amsl.returncode == 0, amsl.stderr
    doc = json.loads(amsl.stdout)
    items = [it for it in doc["mission"]["items"] if it["command"] == 16]
    assert {it["frame"] for it in items} == {5}
    for it, wp in zip(items, doc["waypoints"][1:], strict=True):
        assert it["z"] == pytest.approx(wp["amsl"], abs=1e-3) and wp["amsl"] == pytest.approx(BASE + wp["alt"], 1e-3)
    terrain = cli(
        "--geojson",
        path,
        "--dem",
        str(dem),
        "--max-range",
        "1000",
        "--alt-frame",
        "terrain",
        "--autopilot",
        "ardupilot",
        "--plan-out",
        str(tmp_path / "t.plan"),
        "--json",
        "-",
    )
    assert terrain.returncode == 0, terrain.stderr
    doc = json.loads(terrain.stdout)
    items = [it for it in doc["mission"]["items"] if it["command"] == 16]
    assert {it["frame"] for it in items} == {11}
    for it, wp in zip(items, doc["waypoints"][1:], strict=True):
        assert it["z"] == pytest.approx(wp["agl"], abs=1e-3)
    px4 = cli(
        "--geojson",
        path,
        "--dem",
        str(dem),
        "--max-range",
        "1000",
        "--alt-frame",
        "terrain",
        "--autopilot",
        "px4",
        "--plan-out",
        str(tmp_path / "p.plan"),
    )
    assert px4.returncode == 2 and "PX4 does not fly GLOBAL_TERRAIN_ALT" in px4.stderr
    no_dem = cli(
        "--geojson", path, "--alt-frame", "terrain", "--max-range", "1000", "--plan-out", str(tmp_path / "n.plan")
    )
    assert no_dem.returncode == 2 and "needs --dem" in no_dem.stderr


def test_amsl_missions_upload_and_verify_on_both_dialects(tmp_path: Path) -> None:
    dem = write_dem(tmp_path / "hill.tif", HILL)
    result = missionplan.plan(OPEN, dem=str(dem), max_range=1000)
    for dialect in ("px4", "ardupilot"):
        port = free_udp_port()
        with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, (LAT, LON, BASE), speedup=40.0) as emulator:
            from missionplan.vehicle.verified_upload import open_session

            session = open_session(f"udpin:127.0.0.1:{port}", connect_timeout=5)
            try:
                outcome = run_mission(result, session, MissionOptions(alt_frame="amsl"), report=False)
            finally:
                session.close()
            assert outcome.uploaded, outcome.errors
            held = [it for it in emulator.missions.mission if it.command == 16 and it.frame in (0, 5) and it.seq > 0]
            assert held and all(it.z > BASE for it in held), "absolute altitudes, above the home's 400 m"


def test_the_failsafe_rtl_over_a_hill_is_caught(tmp_path: Path) -> None:
    ridge = plane(0.0, 0.0)
    dem = write_dem(
        tmp_path / "ridge.tif", lambda x, y: ridge(x, y) + 60.0 * np.exp(-(((x - HOME_UTM[0] - 150) / 40) ** 2))
    )
    shed = ((300.0, 100.0, 304.0, 104.0), 3.0)  # far from the way: a file needs a building
    result = missionplan.plan(city([shed], goal=(300.0, 0.0)), dem=str(dem), max_range=2000, max_alt=120)
    assert result.ok, result.violations
    outcome = run_mission(result, None, MissionOptions(rtl_alt=30.0), report=False)
    rtl = outcome.document["failsafe_rtl"]
    assert rtl["safe"] is False and rtl["building"] == "the ground (DEM)"
    peak = 60.0 * np.exp(-((5.0 / 40) ** 2))  # the highest pixel centre, 5 m off the crest
    assert rtl["needed_return_alt_m"] >= peak + result.params.safety_distance - 0.05


def test_bad_dems_get_a_clear_error(tmp_path: Path) -> None:
    not_a_raster = tmp_path / "x.tif"
    not_a_raster.write_text("hello")
    with pytest.raises(BadInput, match=r"--dem: DEM .* is not a raster"):
        missionplan.plan(OPEN, dem=str(not_a_raster), max_range=1000)
    small = write_dem(tmp_path / "small.tif", HILL, half=100.0)
    proc = cli("--geojson", city_file(tmp_path, OPEN), "--dem", str(small), "--max-range", "1000")
    assert proc.returncode == 2 and "does not cover the region" in proc.stderr and "Traceback" not in proc.stderr
    missing = cli("--geojson", city_file(tmp_path, OPEN), "--dem", str(tmp_path / "none.tif"))
    assert missing.returncode == 2 and "no such file" in missing.stderr


def test_the_views_draw_the_ground_and_the_buildings_standing_on_it(tmp_path: Path) -> None:
    from geo import load_city
    from missionplan.views import altitude_profile, build_scene
    from missionplan.views.sheet import render_sheet

    dem = write_dem(tmp_path / "hill.tif", HILL)
    result = missionplan.plan(OVER, dem=str(dem), max_range=1000)
    doc = result.to_dict()
    scene = build_scene(doc, load_city(OVER))
    assert scene.ground is not None
    prof = altitude_profile(scene.route, scene.near_enu, scene.band_m, ground=scene.ground)
    e = np.interp(
        prof.s, np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(scene.route[:, :2], axis=0).T))]), scene.route[:, 0]
    )
    truth = ground_above_home(HILL, np.column_stack([e, np.zeros_like(e), np.zeros_like(e)]))
    assert np.abs(prof.ground - truth).max() < 0.05, "the profile's ground is the DEM's"
    over = (e > 140.0) & (e < 160.0)
    assert prof.tallest[over].min() >= 20.0 + truth[over].min() - 1e-6, "the block stands on the hill"
    svg = render_sheet(doc, load_city(OVER), tmp_path / "sheet.svg").read_text()
    assert "the ground (the plan&#x27;s DEM)" in svg or "the ground (the plan's DEM)" in svg
    flat = build_scene(missionplan.plan(OVER, max_range=1000).to_dict(), load_city(OVER))
    assert flat.ground is None
    gone = {**doc, "params": {**doc["params"], "dem": str(tmp_path / "moved.tif")}}
    with pytest.raises(BadInput, match="DEM that cannot be read now"):
        build_scene(gone, load_city(OVER))


def test_zone_limits_over_a_hill_follow_the_ground_or_the_sea(tmp_path: Path) -> None:
    """An AGL floor over the whole hillside (30 m above the ground, 45 m of rise along the route)
    is flown under all the way; an AMSL ceiling (430 m, 30 m above home's ground) across the
    route is flown over, at home's elevation from the DEM."""
    dem = write_dem(tmp_path / "hill.tif", HILL)
    lon, lat = FRAME.en_to_lonlat(np.array([150.0]), np.array([0.0]))

    def zone(identifier: str, radius: float, lower: float | None, upper: float | None, ref: str) -> dict:
        volume = {
            "uomDimensions": "M",
            "lowerLimit": lower,
            "lowerVerticalReference": ref,
            "upperLimit": upper,
            "upperVerticalReference": ref,
            "horizontalProjection": {"type": "Circle", "center": [float(lon[0]), float(lat[0])], "radius": radius},
        }
        return {"identifier": identifier, "restriction": "PROHIBITED", "geometry": [volume]}

    floor = tmp_path / "floor.json"
    floor.write_text(json.dumps({"features": [zone("FLOOR", 600.0, 30.0, None, "AGL")]}))
    under = missionplan.plan(OPEN, dem=str(dem), max_range=1000, airspace=str(floor))
    assert under.ok, under.violations
    pts = sampled(under.waypoints)
    agl = pts[:, 2] - ground_above_home(HILL, pts)
    assert agl.max() <= 30.0 - under.params.clearance_needed + 0.05, "under the floor, which climbs with the hill"
    assert agl.min() >= under.params.min_alt - 1e-6

    ceiling = tmp_path / "ceiling.json"
    ceiling.write_text(json.dumps({"features": [zone("CEILING", 15.0, None, 430.0, "AMSL")]}))
    over = missionplan.plan(OPEN, dem=str(dem), max_range=1000, airspace=str(ceiling))
    assert over.ok, over.violations
    pts = sampled(over.waypoints)
    inside = np.hypot(pts[:, 0] - 150.0, pts[:, 1]) <= 15.0 + over.params.clearance_needed
    assert inside.any(), "over it, not round it"
    assert (pts[inside, 2] >= 430.0 - BASE + over.params.clearance_needed - 0.05).all()
    assert not over.warnings or all("AMSL" not in w for w in over.warnings), "home's elevation came from the DEM"

"""City files in every format read here give the same city, the same map and the same plan; a region
reads exactly the buildings that meet it; Overture's and OSM's fields mean what their specs say; every
bad file is one clear line.

The files are written by the formats' own writers (pyogrio/GDAL, pyosmium, the converter), never by
the readers under test; the oracle for a region is the whole file read and filtered with shapely.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import osmium
import pyogrio.raw
import pytest
import shapely

import missionplan
from geo import LocalFrame, Region, build_voxel_map
from geo.city import City, CityError, convert_city, load_city
from tests.conftest import collection, feature, square
from tests.helpers import cli

LON, LAT = 8.54, 47.37
OGR = {"gpkg": "GPKG", "fgb": "FlatGeobuf", "shp": "ESRI Shapefile", "geojsonl": "GeoJSONSeq"}
COLUMNS = ("height", "num_floors", "min_height", "name")


# --- writing the same buildings in every format, with each format's own writer ---


def boston_features(boston: Path) -> list[tuple[Any, dict[str, Any]]]:
    """Boston's real footprints (holes, tiny sheds, missing heights) with its heights to the centimetre
    (a Shapefile's numbers hold no more) and a few lifted parts."""
    doc = json.loads(boston.read_text())
    out = []
    for k, f in enumerate(doc["features"]):
        p = f["properties"]
        props: dict[str, Any] = {"name": p["id"]}
        if p.get("height") is not None:
            props["height"] = round(float(p["height"]), 2)
        if p.get("num_floors") is not None:
            props["num_floors"] = float(p["num_floors"])
        if k % 97 == 5 and "height" in props and props["height"] > 8:
            props["min_height"] = 4.0
        out.append((shapely.from_geojson(json.dumps(f["geometry"])), props))
    return out


def write_geojson(features: list[tuple[Any, dict[str, Any]]], path: Path) -> Path:
    doc = collection(*(feature(json.loads(shapely.to_geojson(g)), **p) for g, p in features))
    path.write_text(json.dumps(doc))
    return path


def write_ogr(features: list[tuple[Any, dict[str, Any]]], path: Path, crs: str = "EPSG:4326") -> Path:
    geoms = np.array([g for g, _ in features], dtype=object)
    if crs != "EPSG:4326":
        from pyproj import Transformer

        t = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        geoms = shapely.transform(geoms, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1])))
    data = []
    for name in COLUMNS:
        values = [p.get(name) for _, p in features]
        if name == "name":
            data.append(np.array(values, dtype=object))
        else:
            data.append(np.array([np.nan if v is None else v for v in values], dtype=float))
    driver = OGR[path.suffix[1:]]
    kind = "Polygon" if driver == "ESRI Shapefile" else "Unknown"
    pyogrio.raw.write(path, shapely.to_wkb(geoms), data, list(COLUMNS), driver=driver, crs=crs, geometry_type=kind)
    return path


def write_pbf(features: list[tuple[Any, dict[str, Any]]], path: Path) -> Path:
    """Each footprint as OSM has it: a closed way, or a multipolygon relation where it has holes or parts;
    nodes at the same place are one node, shared by the ways that pass there."""
    nodes: dict[tuple[float, float], int] = {}
    ways: list[tuple[int, list[int], dict[str, str]]] = []
    relations: list[tuple[int, list[tuple[str, int, str]], dict[str, str]]] = []

    def way_of(ring: Any, tags: dict[str, str]) -> int:
        refs = []
        for x, y in np.asarray(ring.coords)[:-1]:
            refs.append(nodes.setdefault((float(x), float(y)), len(nodes) + 1))
        ways.append((len(ways) + 1, [*refs, refs[0]], tags))
        return len(ways)

    for geom, props in features:
        tags = {"building": "yes", **{k: str(v) for k, v in props.items() if v is not None}}
        polygons = list(getattr(geom, "geoms", [geom]))
        if len(polygons) == 1 and not polygons[0].interiors:
            way_of(polygons[0].exterior, tags)
            continue
        members = []
        for polygon in polygons:
            members.append(("w", way_of(polygon.exterior, {}), "outer"))
            members += [("w", way_of(hole, {}), "inner") for hole in polygon.interiors]
        relations.append((len(relations) + 1, members, {"type": "multipolygon", **tags}))
    with osmium.SimpleWriter(str(path)) as writer:
        for (x, y), node_id in nodes.items():
            writer.add_node(osmium.osm.mutable.Node(id=node_id, location=osmium.osm.Location(x, y)))
        for way_id, refs, tags in ways:
            writer.add_way(osmium.osm.mutable.Way(id=way_id, nodes=refs, tags=tags))
        for rel_id, members, tags in relations:
            writer.add_relation(osmium.osm.mutable.Relation(id=rel_id, members=members, tags=tags))
    return path


def every_format(features: list[tuple[Any, dict[str, Any]]], tmp: Path) -> dict[str, Path]:
    files = {"geojson": write_geojson(features, tmp / "city.geojson")}
    for ext in OGR:
        files[ext] = write_ogr(features, tmp / f"city.{ext}")
    convert_city(files["geojson"], tmp / "city.parquet", rows_per_group=100)  # many groups: regions skip some
    files["parquet"] = tmp / "city.parquet"
    files["pbf"] = write_pbf(features, tmp / "city.osm.pbf")
    return files


def canonical(city: City) -> list[tuple[bytes, float, float]]:
    """The buildings as a sorted list: formats may keep them in another order (FlatGeobuf sorts in space)."""
    b = city.buildings
    return sorted(zip(shapely.to_wkb(b.footprints).tolist(), b.bottoms.tolist(), b.tops.tolist(), strict=True))


@pytest.fixture(scope="module")
def boston_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from tests.conftest import ROOT

    boston = ROOT / "examples" / "cities" / "boston-overture" / "boston_repaired.geojson"
    return every_format(boston_features(boston), tmp_path_factory.mktemp("formats"))


START, GOAL = (42.3545, -71.0670, 40.0), (42.3620, -71.0600, 40.0)


def test_every_format_gives_the_same_buildings_map_and_plan(boston_files: dict[str, Path]) -> None:
    reference = load_city(boston_files["geojson"])
    frame = LocalFrame(42.358, -71.063)
    region = Region(-400, -500, 400, 500)

    def voxel_map(city: City) -> Any:
        return build_voxel_map(city.buildings.projected(frame), region, 2.0, 5.5, 5.0, 120.0)

    expected_map = voxel_map(reference)
    expected_plan = missionplan.plan(boston_files["geojson"], START, GOAL, max_range=3000)
    assert len(reference.buildings) == 918 and reference.report.height_sources["height"] > 800
    for kind, path in boston_files.items():
        city = load_city(path)
        assert city.report.features == 918, kind
        assert canonical(city) == canonical(reference), kind
        assert city.bbox == pytest.approx(reference.bbox, abs=1e-9), kind
        got = voxel_map(city)
        assert np.array_equal(got.lo, expected_map.lo) and np.array_equal(got.hi, expected_map.hi), kind
        result = missionplan.plan(path, START, GOAL, max_range=3000)
        assert result.ok, kind
        assert np.array_equal(result.waypoints, expected_plan.waypoints), kind
        assert result.min_clearance == expected_plan.min_clearance, kind
        assert result.city.report.buildings == expected_plan.city.report.buildings < 918, kind  # a region


def test_a_region_reads_exactly_the_buildings_that_meet_it(boston_files: dict[str, Path]) -> None:
    boxes = [(-71.066, 42.355, -71.062, 42.359), (-71.0686, 42.3524, -71.0685, 42.3525), (-71.0, 42.0, -70.9, 42.1)]
    for kind, path in boston_files.items():
        whole = load_city(path)
        for box in boxes:
            part = load_city(path, region=box)
            meets = shapely.intersects(whole.buildings.footprints, shapely.box(*box))
            oracle = sorted(
                zip(
                    shapely.to_wkb(whole.buildings.footprints[meets]).tolist(),
                    whole.buildings.bottoms[meets].tolist(),
                    whole.buildings.tops[meets].tolist(),
                    strict=True,
                )
            )
            assert canonical(part) == oracle, (kind, box)
            assert part.report.features == 918 and part.report.region == box
            assert part.bbox == pytest.approx(whole.bbox, abs=1e-9), "the city's extent is the whole file's"
            if kind in ("parquet", "gpkg", "fgb") and box == boxes[0]:
                assert part.report.read < 918 / 2, f"{kind} decoded {part.report.read} features for a small box"
            if kind == "parquet" and box == boxes[0]:
                assert sorted(part.buildings.feature_index.tolist()) == sorted(
                    whole.buildings.feature_index[meets].tolist()
                ), "a converted file keeps the source's feature numbers"


def test_the_cli_plans_from_a_converted_boston_exactly_as_from_its_geojson(boston: Path, tmp_path: Path) -> None:
    out = tmp_path / "boston.parquet"
    converted = cli("city", "convert", str(boston), str(out))
    assert converted.returncode == 0, converted.stderr
    assert "wrote 918 rows" in converted.stderr
    ends = ["--start", "42.3545,-71.0670,40", "--goal", "42.3620,-71.0600,40", "--max-range", "3000", "--json", "-"]
    from_geojson = cli("--geojson", str(boston), *ends)
    from_parquet = cli("--city", str(out), *ends)
    assert from_geojson.returncode == from_parquet.returncode == 0, from_parquet.stderr
    a, b = json.loads(from_geojson.stdout), json.loads(from_parquet.stdout)
    assert a["waypoints"] == b["waypoints"] and a["clearance"] == b["clearance"]
    assert b["input"]["format"] == "GeoParquet" and b["input"]["features"] == 918
    assert b["input"]["buildings"] == a["input"]["buildings"] <= b["input"]["read"] < 918


def test_a_batch_reads_only_the_region_its_missions_can_meet(boston_files: dict[str, Path], tmp_path: Path) -> None:
    a, b = (
        ((42.3545, -71.0670, 40.0), (42.3555, -71.0660, 40.0)),
        ((42.3550, -71.0668, 40.0), (42.3560, -71.0655, 40.0)),
    )
    ends = {"a": a, "b": b}
    rows = "".join(f'{k},"{",".join(map(str, s))}","{",".join(map(str, g))}"\n' for k, (s, g) in ends.items())
    (tmp_path / "requests.csv").write_text("id,start,goal\n" + rows)
    batch = ["batch", "--city", str(boston_files["parquet"]), "--requests", str(tmp_path / "requests.csv")]
    run = cli(*batch, "--out", str(tmp_path / "out"))
    assert run.returncode == 0, run.stderr
    docs = [json.loads(line) for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    assert sorted(d["id"] for d in docs) == ["a", "b"]
    for doc in docs:  # one region for the batch, holding both missions' own: each plans as it does alone
        assert doc["input"]["region"] is not None and doc["input"]["features"] == 918
        assert doc["input"]["buildings"] < 918 / 2
        alone = missionplan.plan(boston_files["geojson"], *ends[doc["id"]])
        assert [[w["e"], w["n"], w["u"]] for w in doc["waypoints"]] == alone.waypoints.round(3).tolist()


def test_a_pbf_written_from_busan_plans_exactly_as_its_geojson(busan: Path, tmp_path: Path) -> None:
    doc = json.loads(busan.read_text())
    features = [(shapely.from_geojson(json.dumps(f["geometry"])), dict(f["properties"])) for f in doc["features"]]
    for _, props in features:
        props.pop("building", None)  # written as building=yes: the value is not read
        props.pop("@id", None)
    pbf = write_pbf(features, tmp_path / "busan.osm.pbf")
    start, goal = (35.1345, 129.0960, 30.0), (35.1405, 129.1060, 30.0)
    a = missionplan.plan(busan, start, goal, max_range=3000)
    b = missionplan.plan(pbf, start, goal, max_range=3000)
    assert a.ok and b.ok
    assert np.array_equal(a.waypoints, b.waypoints)
    assert canonical(a.city) == canonical(b.city) and len(b.city.buildings) == 69
    assert b.city.report.file_format == "OSM PBF"


# --- what the fields mean (Overture's schema, OSM's tags) ---


def test_overture_fields_as_the_schema_defines_them() -> None:
    tower, podium_left = square(LON, LAT, 0.0002), square(LON + 0.0002, LAT, 0.0002)
    corners = [[LON, LAT], [LON + 0.0004, LAT], [LON + 0.0004, LAT + 0.0002], [LON, LAT + 0.0002], [LON, LAT]]
    outline = {"type": "Polygon", "coordinates": [corners]}
    city = load_city(
        collection(
            feature(outline, id="b1", height=120.0, has_parts=True),
            feature(polygon(tower), building_id="b1", height=120.0),  # the tower part
            feature(polygon(podium_left), building_id="b1", height=12.0),  # the podium part
            feature(polygon(square(LON + 0.001, LAT)), num_floors=5),  # floors, no height
            feature(polygon(square(LON + 0.002, LAT)), num_floors=5, roof_height=4.0),  # the roof on top
            feature(polygon(square(LON + 0.003, LAT)), height=30.0, min_height=10.0),  # lifted: a skybridge
            feature(polygon(square(LON + 0.004, LAT)), num_floors=8, min_floor=2),  # starts at the 3rd floor
            feature(polygon(square(LON + 0.005, LAT)), height=25.0, roof_height=5.0),  # height holds the roof
        )
    )
    b = city.buildings
    assert b.feature_index.tolist() == [1, 2, 3, 4, 5, 6, 7], "the outline gives way to its parts"
    assert b.tops.tolist() == [120.0, 12.0, 15.0, 19.0, 30.0, 24.0, 25.0]
    assert b.bottoms.tolist() == [0.0, 0.0, 0.0, 0.0, 10.0, 6.0, 0.0]
    assert city.report.parts_used == [(0, 2, "covered by its parts")]


def test_overtures_buildings_and_parts_downloads_convert_into_one_city(tmp_path: Path) -> None:
    outline = {"type": "Polygon", "coordinates": [square(LON, LAT, 0.0004)]}
    buildings = collection(feature(outline, id="b1", height=150.0), feature(polygon(square(LON + 0.001, LAT)), id="b2"))
    parts = collection(
        feature(polygon(square(LON, LAT, 0.0002)), id="p1", building_id="b1", height=150.0),
        feature({"type": "Polygon", "coordinates": [square(LON + 0.0002, LAT, 0.0002)]}, building_id="b1", height=9.0),
    )
    (tmp_path / "b.geojson").write_text(json.dumps(buildings))
    (tmp_path / "p.geojson").write_text(json.dumps(parts))
    run = cli("city", "convert", str(tmp_path / "b.geojson"), str(tmp_path / "p.geojson"), str(tmp_path / "c.parquet"))
    assert run.returncode == 0, run.stderr
    city = load_city(tmp_path / "c.parquet")
    assert city.report.features == 4 and city.buildings.feature_index.tolist() == [0, 1, 2, 3]
    # the parts cover the outline's southern half: its northern half stays, at the outline's height
    assert city.buildings.tops.tolist() == [150.0, 10.0, 150.0, 9.0], "the podium part is not as tall as the tower"
    assert city.buildings.footprints[0].area == pytest.approx(0.0004 * 0.0002)
    assert city.report.parts_used[0][:2] == (0, 2)


def test_an_outline_its_parts_leave_uncovered_keeps_that_rest_at_its_own_height() -> None:
    outline = {"type": "Polygon", "coordinates": [square(LON, LAT, 0.0004)]}
    part = {"type": "Polygon", "coordinates": [square(LON, LAT, 0.0002)]}
    lifted = {"building:part": "yes", "height": 50, "min_height": 20}
    city = load_city(collection(feature(outline, **{"building": "yes", "height": 50}), feature(part, **lifted)))
    rest, above = city.buildings.footprints
    assert city.buildings.tops.tolist() == [50.0, 50.0] and city.buildings.bottoms.tolist() == [0.0, 20.0]
    assert rest.area == pytest.approx(0.0004**2 - 0.0002**2) and above.area == pytest.approx(0.0002**2)
    assert not rest.intersects(shapely.Point(LON + 0.0001, LAT + 0.0001)), "under the lifted part: open air"
    assert "kept at its own height" in city.report.parts_used[0][2]


def polygon(ring: list[list[float]]) -> dict[str, Any]:
    return {"type": "Polygon", "coordinates": [ring]}


def test_an_osm_xml_file_reads_as_its_pbf(tmp_path: Path) -> None:
    features = [(shapely.Polygon(square(LON + 0.001 * k, LAT)), {"height": 10.0 + k}) for k in range(3)]
    pbf, xml = write_pbf(features, tmp_path / "c.osm.pbf"), write_pbf(features, tmp_path / "c.osm")
    assert xml.read_bytes().lstrip().startswith(b"<?xml")
    assert canonical(load_city(xml)) == canonical(load_city(pbf))
    assert load_city(xml).report.file_format == "OSM XML"


def test_a_pbf_multipolygon_with_an_inner_ring_and_ways_sharing_nodes(tmp_path: Path) -> None:
    court = shapely.Polygon(square(LON, LAT, 0.0006), [square(LON + 0.0002, LAT + 0.0002, 0.0002)])
    left = shapely.Polygon(square(LON + 0.001, LAT, 0.0002))
    right = shapely.Polygon(square(LON + 0.0012, LAT, 0.0002))  # shares its west side's nodes with `left`
    features = [(court, {"height": 20.0}), (left, {"building:levels": "3"}), (right, {"height": "12 m"})]
    pbf = write_pbf(features, tmp_path / "odd.osm.pbf")
    city = load_city(pbf)
    got = {round(top): g for g, top in zip(city.buildings.footprints, city.buildings.tops, strict=True)}
    assert sorted(got) == [9, 12, 20]
    # OSM keeps 7 decimals of a degree (1 cm): the same shapes to that
    for shape, want in ((got[20], court), (got[9], left), (got[12], right)):
        assert shapely.hausdorff_distance(shape, want) < 1e-7
    assert len(got[20].interiors) == 1, "the relation's inner ring is a courtyard"
    assert not got[20].contains(shapely.Point(LON + 0.0003, LAT + 0.0003))
    assert city.buildings.names[0].startswith(("way/", "relation/"))


# --- bad data never removes an obstacle; bad files get one line ---


@pytest.mark.parametrize("kind", ["geojson", "parquet", "gpkg", "fgb", "shp", "geojsonl", "pbf"])
def test_a_building_whose_height_cannot_be_read_is_still_avoided(kind: str, tmp_path: Path) -> None:
    features = [(shapely.Polygon(square(LON + 0.001 * k, LAT)), {"height": 30.0 + k}) for k in range(3)]
    features.append((shapely.Polygon(square(LON + 0.005, LAT)), {"height": "very tall"}))
    if kind in OGR:  # a text column: GDAL keeps one type a column
        path = tmp_path / f"c.{kind}"
        heights = np.array([str(p["height"]) for _, p in features], dtype=object)
        wkb = shapely.to_wkb([g for g, _ in features])
        kind_ = "Polygon" if kind == "shp" else "Unknown"
        pyogrio.raw.write(path, wkb, [heights], ["height"], driver=OGR[kind], crs="EPSG:4326", geometry_type=kind_)
        files: dict[str, Any] = {kind: lambda: path}
    else:
        files = {
            "geojson": lambda: write_geojson(features, tmp_path / "c.geojson"),
            "pbf": lambda: write_pbf(features, tmp_path / "c.osm.pbf"),
            "parquet": lambda: (
                convert_city(write_geojson(features, tmp_path / "c.geojson"), tmp_path / "c.parquet").output
            ),
        }
    city = load_city(files[kind]())
    assert len(city.buildings) == 4
    kept = [
        top for g, top in zip(city.buildings.footprints, city.buildings.tops, strict=True) if g.centroid.x > LON + 0.004
    ]
    assert kept == [32.0], "as tall as the tallest readable building"
    assert "very tall" in city.report.height_unreadable[0][1]


def test_a_text_height_column_in_a_geopackage_is_read_and_an_unreadable_one_kept(tmp_path: Path) -> None:
    geoms = shapely.to_wkb([shapely.Polygon(square(LON + 0.001 * k, LAT)) for k in range(3)])
    heights = np.array(["12 m", "40'", "tall"], dtype=object)
    path = tmp_path / "c.gpkg"
    pyogrio.raw.write(path, geoms, [heights], ["height"], driver="GPKG", crs="EPSG:4326", geometry_type="Polygon")
    city = load_city(path)
    assert city.buildings.tops.tolist() == pytest.approx([12.0, 12.192, 12.192])
    assert "'tall'" in city.report.height_unreadable[0][1]


def test_a_shapefiles_shortened_field_names_are_read_as_the_tags_they_were(tmp_path: Path) -> None:
    geoms = shapely.to_wkb([shapely.Polygon(square(LON + 0.001 * k, LAT)) for k in range(3)])
    fields: dict[str, Any] = {"building:levels": np.array(["4", None, None], dtype=object)}
    fields["roof_height"] = np.array([2.0, np.nan, np.nan])
    fields["is_underground"] = np.array([False, False, True])
    fields["height"] = np.array([np.nan, 21.0, 30.0])
    data = list(fields.values())
    path = tmp_path / "osm.shp"
    with pytest.warns(RuntimeWarning, match="laundered"):  # GDAL cuts the names to 10 characters, and says so
        pyogrio.raw.write(
            path, geoms, data, list(fields), driver="ESRI Shapefile", crs="EPSG:4326", geometry_type="Polygon"
        )
    city = load_city(path)
    assert city.buildings.tops.tolist() == [14.0, 21.0], "4 levels and a 2 m roof; the underground one is no obstacle"


def test_another_crs_is_reprojected_and_the_report_says_so(tmp_path: Path) -> None:
    features = [(shapely.Polygon(square(LON + 0.001 * k, LAT)), {"height": 10.0 + k}) for k in range(4)]
    reference = load_city(write_geojson(features, tmp_path / "c.geojson"))
    city = load_city(write_ogr(features, tmp_path / "c.gpkg", crs="EPSG:2056"))  # the Swiss grid, metres
    assert any("reprojected from EPSG:2056" in note for note in city.report.notes)
    assert city.buildings.tops.tolist() == [10.0, 11.0, 12.0, 13.0]
    for got, want in zip(city.buildings.footprints, reference.buildings.footprints, strict=True):
        assert shapely.hausdorff_distance(got, want) < 1e-7  # a centimetre: the projection's round trip
    regional = load_city(tmp_path / "c.gpkg", region=(LON - 0.0001, LAT - 0.0001, LON + 0.0011, LAT + 0.0001))
    assert len(regional.buildings) == 2


@pytest.mark.parametrize(
    "make, expected",
    [
        (
            lambda d: _copy(d["parquet"], d["tmp"] / "city.gpkg"),
            "named GeoPackage (.gpkg) but its content is GeoParquet",
        ),
        (lambda d: _copy(d["gpkg"], d["tmp"] / "city.json"), "named GeoJSON (.json) but its content is GeoPackage"),
        (lambda d: _copy(d["pbf"], d["tmp"] / "city.dat"), ".dat is not a city format read here"),
        (lambda d: _truncated(d["parquet"], d["tmp"] / "cut.parquet"), "is not a readable Parquet file"),
        (lambda d: _garbage(d["tmp"] / "junk.gpkg"), "junk.gpkg is not GeoPackage"),
        (lambda d: _plain_parquet(d["tmp"] / "table.parquet"), "Parquet file without geometry"),
        (lambda d: _no_buildings_pbf(d["tmp"] / "roads.osm.pbf"), "holds no OpenStreetMap buildings"),
    ],
)
def test_each_bad_file_is_one_clear_line(
    make: Any, expected: str, boston_files: dict[str, Path], tmp_path: Path
) -> None:
    path = make({**boston_files, "tmp": tmp_path})
    with pytest.raises(CityError, match=re.escape(expected)):
        load_city(path)
    run = cli("--city", str(path), "--start", "42.3545,-71.0670,40", "--goal", "42.3620,-71.0600,40")
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("missionplan: error: ") and expected in lines[0], run.stderr
    assert "Traceback" not in run.stderr


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


def _truncated(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    return dst


def _garbage(dst: Path) -> Path:
    dst.write_bytes(b"\x00\x01not a geopackage at all" * 10)
    return dst


def _plain_parquet(dst: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"height": [10.0, 12.0], "name": ["a", "b"]}), dst)
    return dst


def _no_buildings_pbf(dst: Path) -> Path:
    with osmium.SimpleWriter(str(dst)) as writer:
        for k in range(3):
            writer.add_node(osmium.osm.mutable.Node(id=k + 1, location=osmium.osm.Location(LON + k * 1e-4, LAT)))
        writer.add_way(osmium.osm.mutable.Way(id=1, nodes=[1, 2, 3], tags={"highway": "residential"}))
    return dst


def test_convert_refuses_an_output_that_is_not_parquet_and_a_bad_input(boston: Path, tmp_path: Path) -> None:
    run = cli("city", "convert", str(boston), str(tmp_path / "out.geojson"))
    assert run.returncode == 2 and "name it .parquet" in run.stderr
    (tmp_path / "bad.geojson").write_text('{"type": "FeatureCollection", "features": [')
    run = cli("city", "convert", str(tmp_path / "bad.geojson"), str(tmp_path / "out.parquet"))
    assert run.returncode == 2 and "truncated" in run.stderr and not (tmp_path / "out.parquet").exists()

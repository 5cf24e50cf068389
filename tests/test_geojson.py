import json
from pathlib import Path

import pytest
import shapely

from geo import GeoJSONError, HeightRules, LocalFrame, load_city
from tests.conftest import collection, feature, square

LON, LAT = 8.54, 47.37


def polygon(ring: list[list[float]], *holes: list[list[float]]) -> dict:
    return {"type": "Polygon", "coordinates": [ring, *holes]}


def test_feature_collection_feature_and_bare_geometry_roots() -> None:
    geom = polygon(square(LON, LAT))
    assert len(load_city(collection(feature(geom, height=12))).buildings) == 1
    assert len(load_city(feature(geom, height=12)).buildings) == 1
    bare = load_city(geom)
    assert len(bare.buildings) == 1
    assert bare.buildings.tops[0] == HeightRules().default_height


def test_multipolygon_with_holes_and_either_winding() -> None:
    outer = square(LON, LAT, 0.001)
    hole = square(LON + 0.0003, LAT + 0.0003, 0.0003)[::-1]
    clockwise = square(LON + 0.002, LAT, 0.0002)[::-1]
    geom = {"type": "MultiPolygon", "coordinates": [[outer, hole], [clockwise]]}
    city = load_city(collection(feature(geom, height=30)))
    footprint = city.buildings.footprints[0]
    assert footprint.geom_type == "MultiPolygon"
    assert shapely.get_num_interior_rings(shapely.get_parts(footprint)).tolist() == [1, 0]
    frame = LocalFrame(LAT, LON)
    area = city.buildings.projected(frame).footprints[0].area
    # 0.001 deg square minus a 0.0003 deg hole plus a 0.0002 deg square, in m^2 at 47.37 N
    deg2 = 111_200 * 75_400
    assert area == pytest.approx((0.001**2 - 0.0003**2 + 0.0002**2) * deg2, rel=0.02)


def test_non_polygons_are_counted_and_role_points_taken() -> None:
    city = load_city(
        collection(
            feature(polygon(square(LON, LAT)), height=9),
            feature({"type": "LineString", "coordinates": [[LON, LAT], [LON + 0.001, LAT]]}),
            feature({"type": "Point", "coordinates": [LON + 0.001, LAT]}, name="a tree"),
            feature({"type": "Point", "coordinates": [LON - 0.001, LAT]}, role="start", alt=12),
            feature({"type": "Point", "coordinates": [LON + 0.002, LAT]}, role="goal"),
        )
    )
    assert city.report.skipped_non_polygon == 2
    assert city.start is not None and (city.start.lon, city.start.alt) == (LON - 0.001, 12.0)
    assert city.goal is not None and city.goal.alt is None
    assert city.bbox[0] == pytest.approx(LON - 0.001)  # the covered area includes the end points


def test_rejected_features_are_listed_with_index_and_reason() -> None:
    city = load_city(
        collection(
            feature(polygon(square(LON, LAT)), height="very tall"),
            feature(polygon(square(LON + 0.001, LAT)), height=10),
            feature(polygon(square(LON + 0.002, LAT)), height=10, min_height=12),
            feature(polygon(square(LON + 0.003, LAT)), height=10, is_underground=True),
            feature({"type": "Polygon", "coordinates": [[[LON, LAT]]]}, height=10),
        )
    )
    assert len(city.buildings) == 1
    reasons = dict(city.report.rejected)
    assert set(reasons) == {0, 2, 3, 4}
    assert "very tall" in reasons[0]
    assert "min_height" in reasons[2]
    assert "underground" in reasons[3]


def test_invalid_polygon_is_repaired_and_reported() -> None:
    bowtie = [[LON, LAT], [LON + 0.001, LAT + 0.001], [LON + 0.001, LAT], [LON, LAT + 0.001], [LON, LAT]]
    city = load_city(collection(feature(polygon(bowtie), height=10)))
    assert len(city.buildings) == 1
    assert city.buildings.footprints[0].is_valid
    assert city.report.repaired and city.report.repaired[0][0] == 0
    assert "Self-intersection" in city.report.repaired[0][1]


def test_boston_heights_and_busan_level_strings(boston: Path, busan: Path) -> None:
    b = load_city(boston)
    assert len(b.buildings) == 918
    assert b.report.height_sources["height"] == 886
    assert b.buildings.tops.max() == pytest.approx(209.0)
    k = load_city(busan, HeightRules(meters_per_level=3.0))
    assert len(k.buildings) == 69
    assert k.report.height_sources == {"levels": 69}
    assert k.buildings.tops.max() == pytest.approx(38 * 3.0)


def test_truncated_boston_says_where_it_breaks(boston_truncated: Path) -> None:
    with pytest.raises(GeoJSONError, match=r"line 920, column 1.*truncated"):
        load_city(boston_truncated)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("not json at all", "not valid JSON"),
        ("", "empty"),
        ("[1, 2, 3]", "top level is a list"),
        ('{"type": "FeatureCollection", "features": []}', "no features"),
        ('{"type": "FeatureCollection"}', "no 'features' list"),
        ('{"features": []}', "no 'type'"),
        ('{"type": "Topology"}', "unknown type"),
    ],
)
def test_unusable_files_fail_with_one_clear_message(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "city.geojson"
    path.write_text(content)
    with pytest.raises(GeoJSONError, match=message):
        load_city(path)


def test_web_mercator_metres_are_refused() -> None:
    x, y = 950_000.0, 6_000_000.0
    ring = [[x, y], [x + 20, y], [x + 20, y + 20], [x, y + 20], [x, y]]
    with pytest.raises(GeoJSONError, match="not lon/lat degrees"):
        load_city(collection(feature(polygon(ring), height=10)))


def test_projected_crs_member_is_refused() -> None:
    doc = collection(feature(polygon(square(LON, LAT)), height=10))
    doc["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}}
    with pytest.raises(GeoJSONError, match="3857"):
        load_city(doc)
    doc["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}
    assert len(load_city(doc).buildings) == 1


def test_missing_file_and_duplicate_roles(tmp_path: Path) -> None:
    with pytest.raises(GeoJSONError, match="cannot read"):
        load_city(tmp_path / "nope.geojson")
    point = {"type": "Point", "coordinates": [LON, LAT]}
    doc = collection(
        feature(polygon(square(LON, LAT)), height=5), feature(point, role="start"), feature(point, role="start")
    )
    with pytest.raises(GeoJSONError, match="two Point features have role 'start'"):
        load_city(doc)


def test_no_usable_buildings_names_the_first_reason(tmp_path: Path) -> None:
    path = tmp_path / "bad.geojson"
    path.write_text(json.dumps(collection(feature(polygon(square(LON, LAT)), height="?"))))
    with pytest.raises(GeoJSONError, match=r"no usable building polygons.*feature 0"):
        load_city(path)

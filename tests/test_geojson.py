import json
import subprocess
import sys
from pathlib import Path

import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import shape

from geo import GeoJSONError, HeightRules, LocalFrame, load_city
from geo.city.heights import vertical_extent
from missionplan.study.citygen import CitySpec, generate_city
from tests.conftest import ROOT, collection, feature, square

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
    # in shapely's normal form, which orders the parts (the one with the hole, larger, last)
    assert sorted(shapely.get_num_interior_rings(shapely.get_parts(footprint)).tolist()) == [0, 1]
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
    """Only features that are no obstacle (underground) or have no footprint are rejected; bad heights are kept."""
    city = load_city(
        collection(
            feature(polygon(square(LON, LAT)), height="very tall"),
            feature(polygon(square(LON + 0.001, LAT)), height=10),
            feature(polygon(square(LON + 0.002, LAT)), height=10, min_height=12),
            feature(polygon(square(LON + 0.003, LAT)), height=10, is_underground=True),
            feature({"type": "Polygon", "coordinates": [[[LON, LAT]]]}, height=10),
        )
    )
    assert city.buildings.feature_index.tolist() == [0, 1, 2]
    reasons = dict(city.report.rejected)
    assert set(reasons) == {3, 4}
    assert "underground" in reasons[3]
    assert "ring 0 has 1 positions" in reasons[4]
    unreadable = {i: why for i, why, _, _ in city.report.height_unreadable}
    assert set(unreadable) == {0, 2}
    assert "very tall" in unreadable[0]
    assert "min_height 12 m is not below the top 10 m" in unreadable[2]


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
        ('{"type": "FeatureCollection", "features": [' + "7" * 5000 + "]}", "not usable JSON.*4300 digits"),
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
    doc["crs"] = {"type": "name", "properties": "EPSG:4326"}  # not an object: no name to check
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
    path.write_text(json.dumps(collection(feature(polygon(square(LON, LAT)), height=9, location="underground"))))
    with pytest.raises(GeoJSONError, match=r"no usable building polygons.*feature 0: underground"):
        load_city(path)


# --- the vectorised loader against a reference: the loader as it was, shapely.geometry.shape per feature ---


def reference_footprints(doc: dict) -> tuple[list[int], list[bytes], list[tuple[int, str]], list[int]]:
    """Kept feature indices, their footprints (WKB), the repaired list and the rejected indices, as the
    per-feature loader gave them (for features whose heights are all readable), with one rule changed by
    design: an invalid MultiPolygon is the union of its parts (each made valid first), not make_valid's
    result, which cuts overlapping parts' overlap out of the footprint."""
    indices, wkbs, repaired, rejected = [], [], [], []
    for index, feat in enumerate(doc["features"]):
        geometry = feat.get("geometry") or {}
        if geometry.get("type") not in ("Polygon", "MultiPolygon"):
            continue
        rejected.append(index)
        try:
            geom = shape(geometry)
        except Exception:
            continue
        if geom.is_empty:
            continue
        geom = shapely.force_2d(geom) if geom.has_z else geom
        if not geom.is_valid:
            why = shapely.is_valid_reason(geom)
            if geom.geom_type == "MultiPolygon":  # the union of its parts, each made valid: overlaps stay solid
                bad = [part for part in geom.geoms if not part.is_valid]
                parts = [_polygonal_part(shapely.make_valid(p)) if not p.is_valid else p for p in geom.geoms]
                notes = [f"invalid polygon ({shapely.is_valid_reason(bad[0])}) repaired with make_valid"] if bad else []
                flat = [q for part in parts for q in getattr(part, "geoms", [part])]
                if not shapely.MultiPolygon(flat).is_valid:
                    notes.append(f"invalid MultiPolygon ({why}): overlapping parts merged")
                geom = _polygonal_part(shapely.union_all(parts))
                reason = "; ".join(notes)
            else:
                geom = _polygonal_part(shapely.make_valid(geom))
                reason = f"invalid polygon ({why}) repaired with make_valid"
            if geom.is_empty or geom.area <= 0:
                continue
            repaired.append((index, reason))
        if geom.area > 0:
            rejected.pop()
            indices.append(index)
            wkbs.append(shapely.to_wkb(_canonical(geom)))
    return indices, wkbs, repaired, rejected


def _canonical(geom: shapely.Geometry) -> shapely.Geometry:
    """The loader's footprints are in one form whatever the format: shapely's normal form, a one-part
    MultiPolygon as its Polygon."""
    if geom.geom_type == "MultiPolygon" and len(geom.geoms) == 1:
        geom = geom.geoms[0]
    return shapely.normalize(geom)


def _polygonal_part(geom: shapely.Geometry) -> shapely.Geometry:
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return geom
    parts = [g for g in getattr(geom, "geoms", []) if g.geom_type in ("Polygon", "MultiPolygon")]
    return shapely.union_all(parts) if parts else shapely.Polygon()


def assert_same_as_reference(doc: dict) -> None:
    city = load_city(doc)
    indices, wkbs, repaired, rejected = reference_footprints(doc)
    assert city.buildings.feature_index.tolist() == indices
    assert shapely.to_wkb(city.buildings.footprints).tolist() == wkbs
    assert city.report.repaired == repaired
    assert [index for index, _ in city.report.rejected] == rejected
    assert city.report.buildings == sum(city.report.height_sources.values()) == len(indices)
    for i, index in enumerate(indices):
        props = doc["features"][index]["properties"]
        extent = vertical_extent(props, HeightRules())
        assert (city.buildings.bottoms[i], city.buildings.tops[i]) == (extent.bottom, extent.top)
        assert city.buildings.names[i] == next((props[k] for k in ("name", "id", "@id") if props.get(k)), None)


def test_real_cities_load_as_the_per_feature_reference_does(boston: Path, busan: Path) -> None:
    for path in (boston, busan):
        assert_same_as_reference(json.loads(path.read_text()))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_generated_cities_load_as_the_per_feature_reference_does(seed: int) -> None:
    spec = CitySpec(width_m=700, height_m=700, coverage=0.3 + 0.15 * seed, seed=seed)
    doc = generate_city(spec)
    assert any(f["geometry"]["type"] == "Polygon" and len(f["geometry"]["coordinates"]) > 1 for f in doc["features"])
    assert_same_as_reference(doc)


def test_odd_geometries_load_as_the_per_feature_reference_does() -> None:
    bowtie = [[LON, LAT], [LON + 0.001, LAT + 0.001], [LON + 0.001, LAT], [LON, LAT + 0.001], [LON, LAT]]
    unclosed = square(LON + 0.01, LAT)[:-1]
    three_d = [[x, y, 7.5] for x, y in square(LON + 0.02, LAT)]
    flat = [[LON, LAT], [LON + 0.001, LAT], [LON + 0.002, LAT], [LON, LAT]]
    outer, hole = square(LON + 0.03, LAT, 0.001), square(LON + 0.0303, LAT + 0.0003, 0.0003)[::-1]
    multi = {"type": "MultiPolygon", "coordinates": [[outer, hole], [square(LON + 0.04, LAT)]]}
    overlapping = {
        "type": "MultiPolygon",
        "coordinates": [[square(LON, LAT + 0.01, 0.0003)], [square(LON + 0.0002, LAT + 0.0101, 0.0003)]],
    }
    raised_bowtie = [[x, y + 0.02] for x, y in bowtie]  # an invalid part, overlapping the other
    invalid_part = {"type": "MultiPolygon", "coordinates": [[raised_bowtie], [square(LON, LAT + 0.0205, 0.001)]]}
    doc = collection(
        feature(polygon(bowtie), height=10, name="bowtie"),
        feature(polygon(unclosed), height=11),
        feature({"type": "Point", "coordinates": [LON, LAT]}),
        feature(polygon(three_d), height=12),
        feature(polygon(flat), height=13),
        feature(multi, height=14, id="multi"),
        feature({"type": "MultiPolygon", "coordinates": [[square(LON + 0.05, LAT)]]}, height=15),
        feature(polygon([[LON, LAT], [LON + 0.001, LAT], [LON, LAT]]), height=16),
        feature(polygon(square(LON + 0.06, LAT)), height=17, is_underground=True),
        feature(polygon([[8, 47], [9, 47], [9, 48], [8, 48], [8, 47]]), height=18),  # integers
        feature(overlapping, height=19),  # the union of its parts, not make_valid's hole in the overlap
        feature(invalid_part, height=20),
    )
    above_ground = [f for f in doc["features"] if not f["properties"].get("is_underground")]
    assert_same_as_reference(collection(*above_ground))  # the reference knows no underground parts
    city = load_city(doc)
    # one form whatever the format wrote: a one-part MultiPolygon is its Polygon (osmium makes every area one)
    assert city.buildings.footprints[4].geom_type == "Polygon"
    reasons = dict(city.report.rejected)
    assert set(reasons) == {4, 7, 8}
    assert city.buildings.feature_index.tolist() == [0, 1, 3, 5, 6, 9, 10, 11]
    assert "no area" in reasons[4]
    assert "ring 0 has 3 positions" in reasons[7]
    repaired = dict(city.report.repaired)
    assert repaired[10].startswith("invalid MultiPolygon (Self-intersection")
    assert repaired[11].startswith("invalid polygon (Self-intersection")
    assert "overlapping parts merged" in repaired[10] and "overlapping parts merged" in repaired[11]
    overlap = shapely.Point(LON + 0.00025, LAT + 0.01015)  # in both parts of feature 10
    assert not shapely.make_valid(shape(overlapping)).contains(overlap)  # make_valid, the old rule, cuts it out
    assert city.buildings.footprints[6].contains(overlap)


def test_coordinates_as_tuples_as_shapely_mapping_gives_them() -> None:
    geom = shapely.Polygon(square(LON, LAT), [square(LON + 0.00005, LAT + 0.00005, 0.00005)])
    city = load_city(collection(feature(shapely.geometry.mapping(geom), height=8)))
    assert city.buildings.footprints[0].equals_exact(shapely.normalize(geom), 0)


# --- robustness: every unusable input is one GeoJSONError or one rejected feature, with what is wrong ---


def test_deeply_nested_json_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.geojson"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(GeoJSONError, match=r"nested too deeply.*line 1, column 501"):
        load_city(path)
    head = '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"name": "[{"}, '
    path.write_text(head + '"geometry": {"type": "Polygon", "coordinates":\n' + "[" * 50_000 + "]" * 50_000 + "}}]}")
    with pytest.raises(GeoJSONError, match=r"nested too deeply.*line 2, column 497"):
        load_city(path)


def test_deep_or_wrong_nesting_in_coordinates_rejects_that_feature_only() -> None:
    deep: list = [[LON, LAT]]
    for _ in range(100_000):  # deeper than any parser could read from a file, as a dict it is possible
        deep = [deep]
    doc = collection(
        feature(polygon(square(LON, LAT)), height=10),
        feature({"type": "Polygon", "coordinates": deep}, height=10),
        feature({"type": "Polygon", "coordinates": square(LON, LAT)}, height=10),  # one level short
        feature({"type": "MultiPolygon", "coordinates": [[square(LON, LAT)], [[[LON, "north"]]]]}, height=10),
        feature({"type": "Polygon", "coordinates": [[[LON, None], [LON, LAT], [LON, LAT], [LON, LAT]]]}, height=10),
        feature({"type": "Polygon", "coordinates": [[[LON], [LAT], [LON], [LON]]]}, height=10),
        feature({"type": "Polygon", "coordinates": [[[LON, float("nan")], *square(LON, LAT)]]}, height=10),
        feature({"type": "Polygon"}, height=10),
    )
    city = load_city(doc)
    assert city.buildings.feature_index.tolist() == [0]
    reasons = dict(city.report.rejected)
    assert set(reasons) == {1, 2, 3, 4, 5, 6, 7}
    assert all(r.startswith(("malformed Polygon coordinates", "malformed MultiPolygon")) for r in reasons.values())
    assert "ring 0 is not a list of [lon, lat] positions" in reasons[1]
    assert "ring 0 is not a list of [lon, lat] positions: [8.54, 47.37]" in reasons[2]
    assert "polygon 1 ring 0 holds non-numbers" in reasons[3] and "'north'" in reasons[3]
    assert "ring 0 holds non-numbers" in reasons[4] and "None" in reasons[4]
    assert "positions of 1 number" in reasons[5]
    assert "ring 0 has a non-finite coordinate (8.54, nan)" in reasons[6]
    assert "expected a list of rings, got None" in reasons[7]


def test_a_file_too_big_for_memory_says_its_size(tmp_path: Path) -> None:
    path = tmp_path / "huge.geojson"
    with path.open("wb") as f:
        f.truncate(2_000_000_000)  # sparse: no disk used; reading it needs 2 GB
    script = (
        "import resource, sys\n"
        "from geo import GeoJSONError, load_city\n"
        "size = next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') if l.startswith('VmSize'))\n"
        "resource.setrlimit(resource.RLIMIT_AS, (size + 300_000_000, size + 300_000_000))\n"
        "try:\n    load_city(sys.argv[1])\nexcept GeoJSONError as exc:\n    print(exc)\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert f"{path} is 2.0 GB (2,000,000,000 bytes) and does not fit in memory" in done.stdout


def test_osm_multi_valued_tags_read_as_the_tallest_and_counted() -> None:
    features = [feature(polygon(square(LON + 0.001 * i, LAT)), **{"building:levels": "2;4;11"}) for i in range(12)]
    features[3] = feature(polygon(square(LON, LAT + 0.001)), height="12;15 m")
    features.insert(0, feature(polygon(square(LON, LAT - 0.001)), height="9"))
    city = load_city(collection(*features), HeightRules(meters_per_level=3.0))
    assert city.buildings.tops.tolist() == [9.0, 33.0, 33.0, 33.0, 15.0] + [33.0] * 8
    report = city.report.to_dict()
    assert report["multi_valued"] == 12
    examples = report["multi_valued_examples"]
    assert [e["feature"] for e in examples] == list(range(1, 11))
    assert examples[0]["tags"] == "building:levels='2;4;11': top 33 m, bottom 0 m"
    assert examples[3]["tags"] == "height='12;15 m': top 15 m, bottom 0 m"


def test_empty_extents_are_kept_at_the_tallest_height_with_tag_and_value() -> None:
    city = load_city(
        collection(
            feature(polygon(square(LON, LAT)), height=10, min_height=10),
            feature(polygon(square(LON + 0.001, LAT)), height=0),
            feature(polygon(square(LON + 0.002, LAT)), **{"building:levels": "-2"}),
            feature(polygon(square(LON + 0.003, LAT)), height=25),
        )
    )
    assert city.buildings.feature_index.tolist() == [0, 1, 2, 3]
    assert not city.report.rejected
    assert city.buildings.tops.tolist() == [25.0] * 4 and city.buildings.bottoms.tolist() == [0.0] * 4
    taken = "taken as 25.0 m, the tallest in the file"
    assert city.report.height_unreadable == [
        (0, f"min_height 10 m is not below the top 10 m; {taken}", 25.0, 0.0),
        (1, f"height 0 m is not above the ground; {taken}", 25.0, 0.0),
        (2, f"building:levels '-2' is not a number of levels; {taken}", 25.0, 0.0),
    ]


_WORDS = ["type", "features", "geometry", "properties", "coordinates", "height", "building:levels", "min_height"]
_WORDS += ["building:min_level", "num_floors", "role", "alt", "name", "names", "crs", "bbox", "is_underground"]
_WORDS += ["geometries"]
_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(),
    st.floats(8.5, 8.6),
    st.sampled_from(["FeatureCollection", "Feature", "Polygon", "MultiPolygon", "Point", "start", "goal"]),
    st.just("GeometryCollection"),
    st.sampled_from(["12;15 m", "2;4;11", "", ";", "-1", "40'", "x", "underground"]),
)
_JSON = st.recursive(
    _SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(_WORDS), inner, max_size=4),
    max_leaves=12,
)
_RING = st.lists(st.lists(st.floats(8.5, 8.6) | st.floats(47.3, 47.4) | _SCALARS, max_size=4), max_size=6)
_POLYGON = st.fixed_dictionaries({"type": st.just("Polygon"), "coordinates": st.lists(_RING, max_size=3)})
_MULTIPOLYGON = st.fixed_dictionaries(
    {"type": st.just("MultiPolygon"), "coordinates": st.lists(st.lists(_RING, max_size=3), max_size=3)}
)
_GEOMETRY = (
    _POLYGON
    | _MULTIPOLYGON
    | st.fixed_dictionaries(
        {"type": st.just("GeometryCollection"), "geometries": st.lists(_POLYGON | _JSON, max_size=3)}
    )
    | _JSON
)
_FEATURE = st.fixed_dictionaries(
    {"type": st.just("Feature"), "geometry": _GEOMETRY, "properties": st.dictionaries(st.sampled_from(_WORDS), _JSON)}
)


_COLLECTION = st.fixed_dictionaries({"type": st.just("FeatureCollection"), "features": st.lists(_FEATURE | _JSON)})


@settings(max_examples=100, deadline=None)
@given(_COLLECTION | st.dictionaries(st.sampled_from(_WORDS), _JSON))
def test_any_json_loads_or_fails_with_one_clear_message(doc: dict) -> None:
    try:
        city = load_city(doc)
    except GeoJSONError:
        return
    assert len(city.buildings) == city.report.buildings > 0
    assert len(city.report.rejected) + city.report.buildings <= city.report.features

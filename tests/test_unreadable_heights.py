"""Bad height data never removes an obstacle: a footprint whose height cannot be read is kept at a
conservative height (the tallest readable in the file, never below the default), and said so; the
polygons of a GeometryCollection are a building's footprint."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
import pytest
import shapely
from shapely.geometry import shape

import missionplan
from geo import HeightRules, load_city
from geo.city.heights import conservative_top, read_extent, resolve_unreadable
from tests.helpers import (
    ORACLE_SPACING_M,
    assert_keeps_safety_distance,
    city_file,
    cli_process,
    collection,
    feature,
    sampled_clearance,
    square,
)

LON, LAT = 8.54, 47.37
PLANTED = ("NaN", "tall", -5)  # unreadable: not a number, not a length, not above the ground


def polygon(ring: list[list[float]]) -> dict[str, Any]:
    return {"type": "Polygon", "coordinates": [ring]}


def to_enu(lat0: float, lon0: float) -> pyproj.Transformer:
    """The test's own projection (not geo.frame's): azimuthal equidistant centred on home, metres."""
    aeqd = f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +datum=WGS84 +units=m +no_defs"
    return pyproj.Transformer.from_crs("EPSG:4326", aeqd, always_xy=True)


def enu_footprints(doc: dict[str, Any], indices: list[int], lat0: float, lon0: float) -> np.ndarray:
    """The raw polygons of ``indices``, straight from the document, projected by the test's own transformer."""
    t = to_enu(lat0, lon0)
    geoms = [shape(doc["features"][i]["geometry"]) for i in indices]
    return np.array([shapely.transform(g, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1]))) for g in geoms])


@pytest.fixture(scope="module")
def example_doc() -> dict[str, Any]:
    return json.loads((Path(__file__).resolve().parents[1] / "examples" / "city.geojson").read_text())


@pytest.fixture(scope="module")
def original_plan(example_doc: dict[str, Any]) -> missionplan.PlanResult:
    return missionplan.plan(copy.deepcopy(example_doc))


@pytest.fixture(scope="module")
def planted(example_doc: dict[str, Any], original_plan: missionplan.PlanResult) -> tuple[dict[str, Any], list[int]]:
    """The example with unreadable heights on the three buildings nearest its planned route."""
    frame = original_plan.frame
    indices = [i for i, f in enumerate(example_doc["features"]) if f["geometry"]["type"] in ("Polygon", "MultiPolygon")]
    fps = enu_footprints(example_doc, indices, frame.lat0, frame.lon0)
    route = shapely.LineString(original_plan.waypoints[:, :2])
    nearest = [indices[k] for k in np.argsort(shapely.distance(route, fps), kind="stable")[:3]]
    doc = copy.deepcopy(example_doc)
    for index, height in zip(nearest, PLANTED, strict=True):
        doc["features"][index]["properties"] = {"height": height, "building": "yes"}
    return doc, nearest


# --- the rule ---


def test_the_conservative_top_is_the_tallest_in_the_file_never_below_the_default() -> None:
    rules = HeightRules(default_height=10.0)
    assert conservative_top(45.0, rules) == 45.0
    assert conservative_top(6.0, rules) == 10.0
    assert conservative_top(None, rules) == 10.0


@pytest.mark.parametrize(
    "props",
    [
        {"height": "NaN"},
        {"height": "tall"},
        {"height": -5},
        {"height": 0},
        {"height": float("inf")},
        {"height": [12]},
        {"height": True},
        {"building:levels": "x"},
        {"building:levels": "-2"},
        {"num_floors": "many"},
        {"height": 10, "min_height": 10},
    ],
)
def test_unreadable_tops_are_taken_as_the_tallest_from_the_ground(props: dict[str, Any]) -> None:
    extent, why = resolve_unreadable(read_extent(props, HeightRules()), 45.0, HeightRules())
    assert (extent.bottom, extent.top, extent.source) == (0.0, 45.0, "unreadable")
    assert why.endswith("; taken as 45.0 m, the tallest in the file")


def test_what_a_buildings_own_tags_say_is_never_undercut() -> None:
    rules = HeightRules(meters_per_level=3.0, default_height=10.0)
    lifted, why = resolve_unreadable(read_extent({"height": "tall", "min_height": 50}, rules), 45.0, rules)
    assert (lifted.bottom, lifted.top) == (0.0, 60.0)  # above its 50 m bottom, by the default height at least
    assert "its bottom 50 m plus the default height" in why
    levels, why = resolve_unreadable(read_extent({"height": -5, "building:levels": "40"}, rules), 45.0, rules)
    assert levels.top == 120.0 and "its 40 levels x 3 m" in why
    bottom_only, why = resolve_unreadable(read_extent({"height": 20, "min_height": "low"}, rules), 45.0, rules)
    assert (bottom_only.bottom, bottom_only.top, bottom_only.source) == (0.0, 20.0, "height")
    assert "bottom taken as the ground" in why


# --- the loader ---


def test_the_loader_keeps_every_footprint_with_unreadable_heights() -> None:
    doc = collection(
        feature(polygon(square(LON, LAT)), height=45),
        feature(polygon(square(LON + 0.001, LAT)), height="tall"),
        feature(polygon(square(LON + 0.002, LAT)), height="NaN"),
        feature(polygon(square(LON + 0.003, LAT)), height=-5),
        feature(polygon(square(LON + 0.004, LAT)), **{"building:levels": "lots"}),
        feature(polygon(square(LON + 0.005, LAT)), height="12 m"),
        feature(polygon(square(LON + 0.006, LAT)), height=90, is_underground=True),  # no obstacle, not counted
    )
    city = load_city(doc)
    assert city.buildings.feature_index.tolist() == [0, 1, 2, 3, 4, 5]
    assert city.buildings.tops.tolist() == [45.0, 45.0, 45.0, 45.0, 45.0, 12.0]
    assert city.buildings.bottoms.tolist() == [0.0] * 6
    assert [i for i, *_ in city.report.height_unreadable] == [1, 2, 3, 4]
    assert city.report.rejected == [(6, "underground, no obstacle to flight")]
    assert city.report.height_sources == {"height": 2, "unreadable": 4}
    entries = city.report.to_dict()["height_unreadable"]
    assert entries[0]["feature"] == 1 and entries[0]["height_m"] == 45.0 and entries[0]["bottom_m"] == 0.0
    assert entries[0]["reason"].startswith("height 'tall' is not a length")
    assert entries[0]["reason"].endswith("taken as 45.0 m, the tallest in the file")
    assert "'lots'" in entries[3]["reason"] and "building:levels" in entries[3]["reason"]


def test_a_file_with_no_readable_height_uses_the_default() -> None:
    city = load_city(
        collection(feature(polygon(square(LON, LAT)), height="?"), feature(polygon(square(LON + 0.001, LAT)))),
        HeightRules(default_height=14.0),
    )
    assert city.buildings.tops.tolist() == [14.0, 14.0]
    (entry,) = city.report.height_unreadable
    assert entry[0] == 0 and entry[1].endswith(
        "taken as 14.0 m, the default height (no height in the file can be read)"
    )


# --- the plan: the example with unreadable heights on the three buildings nearest its route ---


def test_a_plan_keeps_the_safety_distance_from_buildings_with_unreadable_heights(
    example_doc: dict[str, Any], original_plan: missionplan.PlanResult, planted: tuple[dict[str, Any], list[int]]
) -> None:
    doc, nearest = planted
    expected_top = conservative_top(float(load_city(example_doc).buildings.tops.max()), HeightRules())
    result = missionplan.plan(doc)
    frame = result.frame
    fps = enu_footprints(doc, nearest, frame.lat0, frame.lon0)
    bottoms, tops = np.zeros(3), np.full(3, expected_top)
    # the oracle can fail: the route planned with those buildings' real heights passes over them, below the top
    assert sampled_clearance(original_plan.waypoints, fps, bottoms, tops) == 0.0
    clearance = sampled_clearance(frame.to_enu(result.waypoints_lla), fps, bottoms, tops)
    assert clearance - ORACLE_SPACING_M >= result.params.safety_distance, clearance
    if result.waypoints[:, 2].max() < expected_top:  # below their conservative top: around them, in plan view
        flat = shapely.distance(shapely.LineString(result.waypoints[:, :2]), fps)
        assert flat.min() >= result.params.safety_distance - ORACLE_SPACING_M, flat
    assert_keeps_safety_distance(doc, result)  # and from every other building, as the loader keeps them
    assert result.ok, result.violations


def test_the_report_and_json_name_each_unreadable_height(
    tmp_path: Path, example_doc: dict[str, Any], planted: tuple[dict[str, Any], list[int]]
) -> None:
    doc, nearest = planted
    path = city_file(tmp_path, doc)
    tallest = float(load_city(example_doc).buildings.tops.max())
    text = cli_process("--geojson", path)
    assert text.returncode == 0, text.stderr
    assert "3 with unreadable heights (kept)" in text.stdout
    assert "unreadable heights: 3 building(s) kept at a conservative height" in text.stdout
    lines = {i: next(line for line in text.stdout.splitlines() if line.startswith(f"  feature {i}: ")) for i in nearest}
    for i, value in zip(nearest, ("'NaN'", "'tall'", "-5"), strict=True):
        assert f"height {value}" in lines[i], lines[i]
        assert lines[i].endswith(f"taken as {tallest:.1f} m, the tallest in the file"), lines[i]
    assert "is not above the ground" in lines[nearest[2]]
    proc = cli_process("--geojson", path, "--json", "-")
    assert proc.returncode == 0, proc.stderr
    entries = json.loads(proc.stdout)["input"]["height_unreadable"]
    assert sorted(e["feature"] for e in entries) == sorted(nearest)
    for e in entries:
        assert e["height_m"] == tallest and e["bottom_m"] == 0.0
        assert lines[e["feature"]] == f"  feature {e['feature']}: {e['reason']}"


# --- GeometryCollection footprints ---


def test_a_geometry_collections_polygons_are_its_footprint_and_other_members_are_noted() -> None:
    a, b = square(LON, LAT, 0.0003), square(LON + 0.0002, LAT + 0.0001, 0.0003)  # overlapping parts
    point = {"type": "Point", "coordinates": [LON, LAT]}
    line = {"type": "LineString", "coordinates": [[LON, LAT], [LON + 0.001, LAT]]}
    multi = {"type": "MultiPolygon", "coordinates": [[square(LON + 0.001, LAT)]]}
    gc = {"type": "GeometryCollection", "geometries": [polygon(a), point, polygon(b), line, multi]}
    city = load_city(collection(feature(gc, height=30)))
    assert len(city.buildings) == 1 and city.report.skipped_non_polygon == 0 and not city.report.rejected
    union = shapely.union_all([shapely.Polygon(a), shapely.Polygon(b), shapely.Polygon(square(LON + 0.001, LAT))])
    footprint = city.buildings.footprints[0]
    assert footprint.is_valid
    assert footprint.symmetric_difference(union).area <= 1e-12 * union.area  # the overlap is in, not cut out
    assert city.buildings.tops.tolist() == [30.0]
    assert city.report.ignored_members == [
        (0, "GeometryCollection member(s) 1 (Point), 3 (LineString): not polygons, ignored")
    ]
    assert city.report.to_dict()["ignored_members"] == [{"feature": 0, "reason": city.report.ignored_members[0][1]}]
    assert not city.report.repaired


@pytest.mark.parametrize(
    ("members", "reason"),
    [
        ([{"type": "Point", "coordinates": [LON, LAT]}], "no Polygon or MultiPolygon member (only 0 (Point))"),
        ([], "empty GeometryCollection"),
        ([{"type": "Polygon", "coordinates": []}], "polygons are all empty"),
        (None, "malformed GeometryCollection members: expected a list of geometries, got None"),
        (
            [polygon(square(LON, LAT)), {"type": "Polygon", "coordinates": [[[LON, "x"]]]}],
            "malformed GeometryCollection members: member 1 (Polygon) ring 0 holds non-numbers",
        ),
    ],
)
def test_a_geometry_collection_without_usable_polygons_is_rejected_with_its_reason(members: Any, reason: str) -> None:
    gc = {"type": "GeometryCollection", "geometries": members}
    city = load_city(collection(feature(polygon(square(LON + 0.01, LAT)), height=10), feature(gc, height=10)))
    assert city.buildings.feature_index.tolist() == [0]
    ((index, why),) = city.report.rejected
    assert index == 1 and reason in why, why
    assert not city.report.ignored_members


def test_a_plan_cannot_pass_through_a_geometry_collection(tmp_path: Path) -> None:
    """A block drawn as a GeometryCollection of two overlapping halves (and a point) stands between start and goal."""
    west = [
        [LON - 0.0004, LAT - 0.0004],
        [LON + 0.00005, LAT - 0.0004],
        [LON + 0.00005, LAT + 0.0004],
        [LON - 0.0004, LAT + 0.0004],
        [LON - 0.0004, LAT - 0.0004],
    ]
    east = [
        [LON - 0.00005, LAT - 0.0004],
        [LON + 0.0004, LAT - 0.0004],
        [LON + 0.0004, LAT + 0.0004],
        [LON - 0.00005, LAT + 0.0004],
        [LON - 0.00005, LAT - 0.0004],
    ]
    gc = {
        "type": "GeometryCollection",
        "geometries": [polygon(west), {"type": "Point", "coordinates": [LON, LAT]}, polygon(east)],
    }
    doc = collection(feature(gc, height=40))
    start, goal = (LAT, LON - 0.0008, 20.0), (LAT, LON + 0.0008, 20.0)
    result = missionplan.plan(doc, start, goal)
    fps = enu_footprints(doc, [0], result.frame.lat0, result.frame.lon0)
    block = shapely.union_all(shapely.get_parts(fps[0]))
    straight = np.array([[0.0, 0.0, 20.0], result.goal])
    assert sampled_clearance(straight, [block], [0.0], [40.0]) == 0.0  # the straight line goes through it
    clearance = sampled_clearance(result.frame.to_enu(result.waypoints_lla), [block], [0.0], [40.0])
    assert clearance - ORACLE_SPACING_M >= result.params.safety_distance, clearance
    # the overlap strip in the middle is part of the block: a plan through it would be caught here
    middle = shapely.box(*shapely.bounds(block)).centroid
    assert block.contains(middle)
    text = cli_process(
        "--geojson",
        city_file(tmp_path, doc),
        "--start",
        "{},{},20".format(*start[:2]),
        "--goal",
        "{},{},20".format(*goal[:2]),
    )
    assert text.returncode == 0, text.stderr
    assert "ignored GeometryCollection members" in text.stdout
    assert "  feature 0: GeometryCollection member(s) 1 (Point): not polygons, ignored" in text.stdout


# --- MultiPolygon footprints: overlapping parts are merged, their overlap is no hole ---


def test_a_multipolygons_overlapping_parts_are_all_its_footprint() -> None:
    a, b = square(LON, LAT, 0.0003), square(LON + 0.0002, LAT + 0.0001, 0.0003)  # overlapping parts
    raw = shapely.MultiPolygon([shapely.Polygon(a), shapely.Polygon(b)])
    union = shapely.union_all([shapely.Polygon(a), shapely.Polygon(b)])  # from the raw coordinates, not the loader
    inside_both = shapely.Point(LON + 0.00025, LAT + 0.00015)
    assert not raw.is_valid and not shapely.make_valid(raw).contains(inside_both)  # what make_valid would do
    city = load_city(collection(feature({"type": "MultiPolygon", "coordinates": [[a], [b]]}, height=30)))
    footprint = city.buildings.footprints[0]
    assert footprint.is_valid and footprint.contains(inside_both)
    assert footprint.area == pytest.approx(union.area, rel=1e-12)
    assert footprint.symmetric_difference(union).area <= 1e-12 * union.area
    ((index, why),) = city.report.repaired
    assert (
        index == 0 and why.startswith("invalid MultiPolygon (Self-intersection") and "overlapping parts merged" in why
    )
    assert city.report.to_dict()["repaired"] == [{"feature": 0, "reason": why}]


def test_a_multipolygon_part_inside_another_and_an_invalid_part_stay_footprint() -> None:
    outer, inner = square(LON, LAT, 0.0004), square(LON + 0.0001, LAT + 0.0001, 0.0001)  # nested shells
    bowtie = [
        [LON + 0.001, LAT],
        [LON + 0.0013, LAT + 0.0003],
        [LON + 0.0013, LAT],
        [LON + 0.001, LAT + 0.0003],
        [LON + 0.001, LAT],
    ]
    over_bowtie = square(LON + 0.0011, LAT + 0.0001, 0.0003)
    apart = square(LON + 0.002, LAT)
    doc = collection(
        feature({"type": "MultiPolygon", "coordinates": [[outer], [inner]]}, height=20),
        feature({"type": "MultiPolygon", "coordinates": [[bowtie], [over_bowtie]]}, height=20),
        feature({"type": "MultiPolygon", "coordinates": [[bowtie], [apart]]}, height=20),
    )
    city = load_city(doc)
    nested, crossed, separate = city.buildings.footprints
    assert shapely.Point(LON + 0.00015, LAT + 0.00015).within(nested)  # make_valid would make the inner part a hole
    assert nested.equals(shapely.Polygon(outer))
    expected = shapely.union_all([shapely.make_valid(shapely.Polygon(bowtie)), shapely.Polygon(over_bowtie)])
    assert crossed.is_valid and crossed.symmetric_difference(expected).area <= 1e-12 * expected.area
    reasons = dict(city.report.repaired)
    assert reasons[0].startswith("invalid MultiPolygon (Nested shells") and "overlapping parts merged" in reasons[0]
    assert reasons[1].startswith("invalid polygon (Self-intersection") and "repaired with make_valid" in reasons[1]
    assert "overlapping parts merged" in reasons[1]
    expected = shapely.union_all([shapely.make_valid(shapely.Polygon(bowtie)), shapely.Polygon(apart)])
    assert separate.symmetric_difference(expected).area <= 1e-12 * expected.area
    assert "repaired with make_valid" in reasons[2] and "overlapping" not in reasons[2]  # its parts do not overlap


def test_a_multipolygon_with_valid_disjoint_parts_is_left_as_given() -> None:
    geom = {"type": "MultiPolygon", "coordinates": [[square(LON, LAT)], [square(LON + 0.001, LAT)]]}
    city = load_city(collection(feature(geom, height=10)))
    assert city.buildings.footprints[0].equals_exact(shapely.normalize(shape(geom)), 0) and not city.report.repaired


def _block_of_two_overlapping_halves() -> dict[str, Any]:
    """A block drawn as a MultiPolygon of a west and an east half, offset north-south, that overlap in a
    22 m x 44 m rectangle around (LON, LAT): make_valid leaves that rectangle out, a courtyard that is not there."""

    def box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
        return [
            [LON + x0, LAT + y0],
            [LON + x1, LAT + y0],
            [LON + x1, LAT + y1],
            [LON + x0, LAT + y1],
            [LON + x0, LAT + y0],
        ]

    west, east = box(-0.0004, -0.0004, 0.00015, 0.0002), box(-0.00015, -0.0002, 0.0004, 0.0004)
    return collection(feature({"type": "MultiPolygon", "coordinates": [[west], [east]]}, height=40))


def test_a_plan_across_the_overlap_of_a_multipolygons_parts_keeps_clear_of_their_union(tmp_path: Path) -> None:
    doc = _block_of_two_overlapping_halves()
    start, goal = (LAT, LON - 0.0008, 20.0), (LAT, LON + 0.0008, 20.0)
    result = missionplan.plan(doc, start, goal)
    fps = enu_footprints(doc, [0], result.frame.lat0, result.frame.lon0)
    block = shapely.union_all(shapely.get_parts(fps[0]))  # the union solid, from the raw coordinates
    centre = result.frame.to_enu(np.array([[LAT, LON, 20.0]]))[0]
    assert block.contains(shapely.Point(centre[:2]))  # the overlap is in the block ...
    assert not shapely.make_valid(fps[0]).contains(shapely.Point(centre[:2]))  # ... and make_valid cuts it out
    straight = np.array([[0.0, 0.0, 20.0], result.goal])
    assert sampled_clearance(straight, [block], [0.0], [40.0]) == 0.0  # the straight line crosses the overlap
    clearance = sampled_clearance(result.frame.to_enu(result.waypoints_lla), [block], [0.0], [40.0])
    assert clearance - ORACLE_SPACING_M >= result.params.safety_distance, clearance
    assert result.ok, result.violations
    text = cli_process(
        "--geojson",
        city_file(tmp_path, doc),
        "--start",
        "{},{},20".format(*start[:2]),
        "--goal",
        "{},{},20".format(*goal[:2]),
    )
    assert text.returncode == 0, text.stderr
    assert "repaired features" in text.stdout
    line = next(line for line in text.stdout.splitlines() if line.startswith("  feature 0: "))
    assert "overlapping parts merged" in line, line


def test_a_goal_in_the_overlap_of_a_multipolygons_parts_is_inside_the_building() -> None:
    """make_valid's courtyard would take the plan over the wall and down into the building; it is refused."""
    doc = _block_of_two_overlapping_halves()
    with pytest.raises(missionplan.BadInput, match=r"goal is inside building #0"):
        missionplan.plan(doc, (LAT, LON - 0.0008, 20.0), (LAT, LON, 20.0))

"""Reading UAS zones (geo.airspace): ED-269 and plain GeoJSON, outlines, limits, times, malformed zones.

The expected values are worked out here from the specification, not from the reader: circles are
checked against points that pyproj.Geod.fwd puts at the radius, areas against hand-computed
shoelace sums, schedules against instants chosen on a calendar (2024-01-01 was a Monday).
"""

from __future__ import annotations

import copy
import json
import random
from datetime import UTC, datetime, time, timedelta, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
import pytest
import shapely

from geo.airspace import (
    RESTRICTIONS,
    Airspace,
    AirspaceError,
    Limit,
    Malformed,
    Zone,
    combine,
    read_airspace,
)

SAMPLE = Path(__file__).parent / "data" / "airspace" / "ed269_sample.json"
GEOD = pyproj.Geod(ellps="WGS84")
MONDAY = datetime(2024, 1, 1, tzinfo=UTC)  # a Monday


def at(days: float, hours: float, minutes: float = 0) -> datetime:
    """An instant in the week of Monday 2024-01-01 (days 0 = Monday)."""
    return MONDAY + timedelta(days=days, hours=hours, minutes=minutes)


def square(lon: float, lat: float, d: float = 0.001) -> list[list[float]]:
    return [[lon - d, lat - d], [lon + d, lat - d], [lon + d, lat + d], [lon - d, lat + d], [lon - d, lat - d]]


def volume(projection: dict[str, Any], **limits: Any) -> dict[str, Any]:
    v: dict[str, Any] = {
        "uomDimensions": "M",
        "lowerLimit": 0,
        "lowerVerticalReference": "AGL",
        "upperLimit": 120,
        "upperVerticalReference": "AGL",
        "horizontalProjection": projection,
    }
    v.update(limits)
    return v


def polygon(ring: list[list[float]] | None = None) -> dict[str, Any]:
    return {"type": "Polygon", "coordinates": [ring if ring is not None else square(-71.06, 42.36)]}


def circle(lon: float = -71.06, lat: float = 42.36, radius: Any = 200) -> dict[str, Any]:
    return {"type": "Circle", "center": [lon, lat], "radius": radius}


def ed269(
    identifier: str = "Z1", restriction: str = "PROHIBITED", geometry: Any = None, **extra: Any
) -> dict[str, Any]:
    z: dict[str, Any] = {
        "identifier": identifier,
        "country": "USA",
        "name": f"zone {identifier}",
        "type": "COMMON",
        "restriction": restriction,
        "uSpaceClass": ["EUROCONTROL"],
        "zoneAuthority": [{"name": "A"}],
        "geometry": geometry if geometry is not None else [volume(polygon())],
    }
    z.update(extra)
    return z


def features(*zones: dict[str, Any]) -> dict[str, Any]:
    return {"title": "t", "description": "d", "features": list(zones)}


def one(zone: dict[str, Any]) -> Zone:
    airspace = read_airspace(features(zone))
    assert not airspace.malformed, [str(m) for m in airspace.malformed]
    assert len(airspace) == 1
    return airspace.zones[0]


def shoelace(ring: list[list[float]]) -> float:
    total = 0.0
    for (x0, y0), (x1, y1) in zip(ring, ring[1:] + ring[:1], strict=True):
        total += x0 * y1 - x1 * y0
    return abs(total) / 2


# --- geometry kinds ------------------------------------------------------------------------------


def test_polygon_outline_is_the_ring_as_given() -> None:
    ring = [[-71.0, 42.0], [-70.99, 42.0], [-70.99, 42.005], [-71.0, 42.01], [-71.0, 42.0]]
    zone = one(ed269(geometry=[volume(polygon(ring))]))
    (v,) = zone.volumes
    assert v.circle is None
    assert v.outline.is_valid
    assert v.outline.area == pytest.approx(shoelace(ring[:-1]), rel=1e-12)
    assert sorted(map(tuple, v.outline.exterior.coords[:-1])) == sorted(map(tuple, ring[:-1]))


@pytest.mark.parametrize(
    ("lon", "lat", "radius"),
    [
        (-71.0648, 42.3615, 300.0),
        (-71.0648, 42.3615, 5000.0),
        (8.55, 47.45, 20000.0),
        (151.2, -33.9, 1000.0),
        (0.0, 0.0, 50.0),
    ],
)
def test_circle_outline_contains_the_circle_and_is_at_most_one_percent_larger(
    lon: float, lat: float, radius: float
) -> None:
    zone = one(ed269(geometry=[volume(circle(lon, lat, radius))]))
    (v,) = zone.volumes
    assert v.circle == (lon, lat, radius)
    azimuths = np.linspace(0.0, 360.0, 3600, endpoint=False)
    n = len(azimuths)
    on_x, on_y, _ = GEOD.fwd(np.full(n, lon), np.full(n, lat), azimuths, np.full(n, radius))
    assert shapely.contains_xy(v.outline, on_x, on_y).all()
    out_x, out_y, _ = GEOD.fwd(np.full(n, lon), np.full(n, lat), azimuths, np.full(n, radius * 1.01))
    assert not shapely.contains_xy(v.outline, out_x, out_y).any()
    area, _ = GEOD.geometry_area_perimeter(v.outline)
    assert np.pi * radius**2 < abs(area) < np.pi * radius**2 * 1.01
    assert len(v.outline.exterior.coords) == 65  # a 64-gon, closed


def test_multipolygon_projection_gives_one_volume_per_part() -> None:
    projection = {"type": "MultiPolygon", "coordinates": [[square(-71.06, 42.36)], [square(-71.0, 42.36)]]}
    zone = one(ed269(geometry=[volume(projection, upperLimit=50)]))
    assert len(zone.volumes) == 2
    assert all(v.upper == Limit(50.0, "AGL") for v in zone.volumes)


# --- units, references, limits -------------------------------------------------------------------


@pytest.mark.parametrize(("unit", "factor"), [("M", 1.0), ("m", 1.0), ("FT", 0.3048), ("ft", 0.3048)])
def test_units(unit: str, factor: float) -> None:
    zone = one(ed269(geometry=[volume(polygon(), uomDimensions=unit, lowerLimit=100, upperLimit=400)]))
    (v,) = zone.volumes
    assert v.lower.metres == pytest.approx(100 * factor)
    assert v.upper.metres == pytest.approx(400 * factor)


def test_100_feet_is_30_48_metres() -> None:
    (v,) = one(ed269(geometry=[volume(polygon(), uomDimensions="FT", lowerLimit=100)])).volumes
    assert v.lower.metres == pytest.approx(30.48, abs=1e-9)


def test_missing_unit_is_metres() -> None:
    raw = volume(polygon(), lowerLimit=10, upperLimit=20)
    del raw["uomDimensions"]
    (v,) = one(ed269(geometry=[raw])).volumes
    assert (v.lower.metres, v.upper.metres) == (10.0, 20.0)


@pytest.mark.parametrize("reference", ["AGL", "AMSL", "WGS84", "amsl"])
def test_references(reference: str) -> None:
    raw = volume(polygon(), lowerVerticalReference=reference, upperVerticalReference=reference)
    (v,) = one(ed269(geometry=[raw])).volumes
    assert v.lower.reference == v.upper.reference == reference.upper()


def test_mixed_references_in_one_volume() -> None:
    raw = volume(polygon(), lowerLimit=50, lowerVerticalReference="AGL", upperLimit=40, upperVerticalReference="AMSL")
    (v,) = one(ed269(geometry=[raw])).volumes  # 50 AGL above 40 AMSL is not comparable: not malformed
    assert v.lower == Limit(50.0, "AGL") and v.upper == Limit(40.0, "AMSL")


def test_null_limits_are_ground_and_unlimited_and_keep_their_reference() -> None:
    raw = volume(polygon(), lowerLimit=None, upperLimit=None, upperVerticalReference="AMSL")
    del raw["lowerVerticalReference"]
    (v,) = one(ed269(geometry=[raw])).volumes
    assert v.lower == Limit(None, "AGL")
    assert v.upper == Limit(None, "AMSL")


def test_string_limits() -> None:
    (v,) = one(ed269(geometry=[volume(polygon(), lowerLimit="0", upperLimit=" 120.5 ")])).volumes
    assert (v.lower.metres, v.upper.metres) == (0.0, 120.5)


# --- collection forms -----------------------------------------------------------------------------


def test_features_uaszonelist_and_bare_list_read_the_same() -> None:
    zones = [ed269("A"), ed269("B", "CONDITIONAL", geometry=[volume(circle())])]
    forms = [
        features(*zones),
        {"formatVersion": "1.0.0", "createdAt": "2022-11-30T14:50:33Z", "UASZoneList": zones},
        zones,
    ]
    read = [read_airspace(copy.deepcopy(form)) for form in forms]
    for airspace in read:
        assert [(z.identifier, z.restriction) for z in airspace.zones] == [("A", "PROHIBITED"), ("B", "CONDITIONAL")]
        assert not airspace.malformed
    assert read[0].zones[1].volumes == read[1].zones[1].volumes == read[2].zones[1].volumes


def test_file_source_and_dict_source(tmp_path: Path) -> None:
    path = tmp_path / "zones.json"
    path.write_text(json.dumps(features(ed269("A"))))
    from_file = read_airspace(path)
    assert from_file.sources == [str(path)]
    assert from_file.zones[0].source == str(path)
    from_dict = read_airspace(features(ed269("A")))
    assert from_dict.sources == ["<dict>"] and from_dict.zones[0].source == "<dict>"


def test_zone_fields_and_describe() -> None:
    zone = one(ed269("LSZH-CTR", message="call the tower", reason=["AIR_TRAFFIC", "NOISE"], name="Zurich airport"))
    assert zone.describe() == 'zone "LSZH-CTR" (Zurich airport, PROHIBITED)'
    assert zone.message == "call the tower"
    assert zone.reasons == ("AIR_TRAFFIC", "NOISE")
    assert zone.index == 0


def test_american_spelling_of_req_authorisation() -> None:
    assert one(ed269(restriction="REQ_AUTHORIZATION")).restriction == "REQ_AUTHORISATION"


def test_same_identifier_twice_keeps_both() -> None:
    airspace = read_airspace(features(ed269("DUP", "PROHIBITED"), ed269("DUP", "NO_RESTRICTION")))
    assert [(z.identifier, z.restriction, z.index) for z in airspace.zones] == [
        ("DUP", "PROHIBITED", 0),
        ("DUP", "NO_RESTRICTION", 1),
    ]


# --- plain GeoJSON --------------------------------------------------------------------------------


def feature(geometry: Any, **props: Any) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": props}


def test_geojson_polygon_with_defaults() -> None:
    ring = square(-71.06, 42.36)
    zone = one(feature({"type": "Polygon", "coordinates": [ring]}, upper_m=90, name="roof"))
    assert zone.restriction == "PROHIBITED"
    assert zone.identifier == "roof"
    (v,) = zone.volumes
    assert v.lower == Limit(None, "AGL") and v.upper == Limit(90.0, "AGL")
    assert v.outline.area == pytest.approx(shoelace(ring[:-1]))
    assert zone.applicability == ()


def test_geojson_multipolygon_and_reference() -> None:
    geometry = {"type": "MultiPolygon", "coordinates": [[square(-71.06, 42.36)], [square(-71.05, 42.36)]]}
    zone = one(feature(geometry, identifier="M", lower_m=10, upper_m=None, reference="AMSL", restriction="conditional"))
    assert zone.restriction == "CONDITIONAL"
    assert [(v.lower, v.upper) for v in zone.volumes] == [(Limit(10.0, "AMSL"), Limit(None, "AMSL"))] * 2


def test_geojson_point_with_radius_is_a_circle() -> None:
    zone = one(feature({"type": "Point", "coordinates": [-71.06, 42.36]}, id="P", radius_m=250, upper_m=60))
    (v,) = zone.volumes
    assert v.circle == (-71.06, 42.36, 250.0)
    x, y, _ = GEOD.fwd(np.full(360, -71.06), np.full(360, 42.36), np.arange(360.0), np.full(360, 250.0))
    assert shapely.contains_xy(v.outline, x, y).all()


def test_geojson_start_end_window() -> None:
    zone = one(feature(polygon(), identifier="W", start="2024-01-01T00:00:00Z", end="2024-01-02T00:00:00+01:00"))
    assert zone.applies(at(0, 12), at(0, 13))
    assert zone.applies(at(0, 22, 30), at(0, 23, 30))  # ends at 23:00 UTC
    assert not zone.applies(at(0, 23, 30), at(1, 1))


# --- applicability --------------------------------------------------------------------------------


def with_applicability(*entries: dict[str, Any]) -> Zone:
    return one(ed269(applicability=list(entries)))


def test_no_applicability_and_permanent_apply_always() -> None:
    assert one(ed269()).applies(at(0, 1), at(0, 2))
    zone = with_applicability({"permanent": "YES", "startDateTime": "2019-01-01T00:00:00Z", "endDateTime": None})
    assert zone.applies(datetime(2030, 5, 5, tzinfo=UTC), datetime(2030, 5, 5, 1, tzinfo=UTC))
    assert with_applicability({"permanent": True}).applies(at(3, 3), at(3, 4))


def test_window_that_ended_in_2019() -> None:
    zone = with_applicability(
        {"permanent": "NO", "startDateTime": "2019-04-15T10:00:00Z", "endDateTime": "2019-04-15T20:00:00Z"}
    )
    assert not zone.applies(at(0, 10), at(0, 11))
    assert zone.applies(datetime(2019, 4, 15, 19, tzinfo=UTC), datetime(2019, 4, 15, 21, tzinfo=UTC))
    assert not zone.applies(datetime(2019, 4, 15, 20, 1, tzinfo=UTC), datetime(2019, 4, 15, 22, tzinfo=UTC))


def monday_morning(key: str = "schedule") -> Zone:
    return with_applicability({"permanent": "NO", key: [{"day": ["MON"], "startTime": "08:00", "endTime": "12:00"}]})


@pytest.mark.parametrize("key", ["schedule", "dailyPeriod"])
def test_weekly_schedule(key: str) -> None:
    zone = monday_morning(key)
    assert zone.applies(at(0, 10), at(0, 10))  # Monday 10:00
    assert not zone.applies(at(0, 13), at(0, 13))  # Monday 13:00
    assert not zone.applies(at(1, 10), at(1, 10))  # Tuesday 10:00
    assert zone.applies(at(7, 10), at(7, 10))  # the Monday after
    assert zone.applies(at(0, 7), at(0, 8, 30))  # a flight overlapping the slot's start
    assert zone.applies(at(0, 11, 30), at(0, 13))  # ... or its end
    assert not zone.applies(at(0, 6), at(0, 7, 59))
    assert zone.applies(at(-1, 20), at(1, 20))  # spanning the whole slot
    eastern = timezone(timedelta(hours=-5))
    assert zone.applies(datetime(2024, 1, 1, 4, tzinfo=eastern), datetime(2024, 1, 1, 4, 5, tzinfo=eastern))


def test_slot_crossing_midnight() -> None:
    zone = with_applicability({"schedule": [{"day": ["FRI"], "startTime": "22:00Z", "endTime": "02:00Z"}]})
    assert zone.applies(at(4, 23), at(4, 23))  # Friday 23:00
    assert zone.applies(at(5, 1, 30), at(5, 1, 30))  # Saturday 01:30
    assert not zone.applies(at(5, 3), at(5, 3))  # Saturday 03:00
    assert not zone.applies(at(4, 21), at(4, 21, 59))  # Friday before 22:00
    assert not zone.applies(at(0, 1), at(0, 1))  # Monday 01:00: the night after Sunday, not after Friday


def test_schedule_times_with_an_offset_move_to_utc() -> None:
    zone = with_applicability({"schedule": [{"day": ["MON"], "startTime": "01:00+02:00", "endTime": "03:00+02:00"}]})
    (entry,) = zone.applicability
    (slot,) = entry.schedule
    assert slot.days == frozenset({6}) and slot.start == time(23, 0) and slot.end == time(1, 0)
    assert zone.applies(at(-1, 23, 30), at(-1, 23, 30))  # Sunday 23:30 UTC is Monday 01:30+02:00
    assert not zone.applies(at(0, 23, 30), at(0, 23, 30))


def test_schedule_within_a_window_and_any_day() -> None:
    zone = with_applicability(
        {
            "permanent": "NO",
            "startDateTime": "2024-01-03T00:00:00Z",
            "endDateTime": "2024-01-05T00:00:00Z",
            "schedule": [{"day": ["ANY"], "startTime": "09:00:00Z", "endTime": "10:00:00Z"}],
        }
    )
    assert not zone.applies(at(1, 9, 30), at(1, 9, 30))  # Tuesday: before the window
    assert zone.applies(at(2, 9, 30), at(2, 9, 30))  # Wednesday
    assert zone.applies(at(3, 9, 30), at(3, 9, 30))  # Thursday
    assert not zone.applies(at(4, 9, 30), at(4, 9, 30))  # Friday: after
    assert not zone.applies(at(2, 11), at(2, 12))


def test_any_entry_applying_is_enough() -> None:
    zone = with_applicability(
        {"startDateTime": "2019-01-01T00:00:00Z", "endDateTime": "2019-02-01T00:00:00Z"},
        {"schedule": [{"day": ["TUE"], "startTime": "10:00", "endTime": "11:00"}]},
    )
    assert zone.applies(at(1, 10, 30), at(1, 10, 30))
    assert not zone.applies(at(2, 10, 30), at(2, 10, 30))
    assert zone.applies(datetime(2019, 1, 10, tzinfo=UTC), datetime(2019, 1, 10, 1, tzinfo=UTC))


def test_swiss_placeholder_daily_period_restricts_nothing() -> None:
    zone = with_applicability({"permanent": "NO", "dailyPeriod": [{"day": [], "startTime": None, "endTime": None}]})
    assert zone.applies(at(2, 3), at(2, 3))


# --- malformed zones ------------------------------------------------------------------------------


def _without(key: str) -> dict[str, Any]:
    z = ed269("BAD")
    del z[key]
    return z


MALFORMED: list[tuple[str, Any, str]] = [
    ("unknown restriction", ed269("BAD", "FORBIDDEN"), 'restriction "FORBIDDEN" is not one of'),
    ("missing identifier", _without("identifier"), "no identifier"),
    ("no geometry", _without("geometry"), "no geometry"),
    ("empty geometry", ed269("BAD", geometry=[]), "no geometry"),
    (
        "two distinct vertices",
        ed269("BAD", geometry=[volume(polygon([[0, 0], [1, 1], [1, 1], [0, 0]]))]),
        "geometry[0]: polygon has 2 distinct vertices",
    ),
    (
        "zero area",
        ed269("BAD", geometry=[volume(polygon([[0, 0], [1, 1], [2, 2], [0, 0]]))]),
        "geometry[0]: polygon has no area",
    ),
    (
        "non-numeric limit",
        ed269("BAD", geometry=[volume(polygon()), volume(polygon(), upperLimit="high")]),
        'geometry[1]: upperLimit "high" is not a number',
    ),
    (
        "unknown unit",
        ed269("BAD", geometry=[volume(polygon(), uomDimensions="KM")]),
        'uomDimensions "KM" is not M or FT',
    ),
    (
        "unknown reference",
        ed269("BAD", geometry=[volume(polygon(), lowerVerticalReference="SFC")]),
        'lowerVerticalReference "SFC" is not AGL, AMSL or WGS84',
    ),
    (
        "lower above upper",
        ed269("BAD", geometry=[volume(polygon(), lowerLimit=150, upperLimit=100)]),
        "geometry[0]: lower limit (150 m AGL) is above upper limit (100 m AGL)",
    ),
    (
        "bad date",
        ed269("BAD", applicability=[{"permanent": "NO", "startDateTime": "yesterday"}]),
        "applicability[0]: startDateTime 'yesterday' is not an RFC 3339 date-time",
    ),
    (
        "bad day name",
        ed269("BAD", applicability=[{"schedule": [{"day": ["MON", "FUNDAY"], "startTime": "08:00"}]}]),
        "applicability[0]: schedule[0]: day 'FUNDAY' is not a day name",
    ),
    (
        "bad time",
        ed269("BAD", applicability=[{"schedule": [{"day": ["MON"], "startTime": "8 am"}]}]),
        "startTime '8 am' is not a time of day",
    ),
    ("zero radius", ed269("BAD", geometry=[volume(circle(radius=0))]), "geometry[0]: radius 0 is not above 0"),
    ("negative radius", ed269("BAD", geometry=[volume(circle(radius="-5"))]), 'radius "-5" is not above 0'),
    (
        "circle without radius",
        ed269("BAD", geometry=[volume(polygon()), volume({"type": "Circle", "center": [-71.06, 42.36]})]),
        "geometry[1]: horizontalProjection Circle has no radius",
    ),
    (
        "circle centre out of range",
        ed269("BAD", geometry=[volume(circle(lon=-200))]),
        "center (-200, 42.36) is out of range",
    ),
    (
        "vertex out of range",
        ed269("BAD", geometry=[volume(polygon([[0, 0], [1, 0], [1, 95], [0, 0]]))]),
        "geometry[0]: polygon vertex (1, 95) is out of range",
    ),
    (
        "unknown projection",
        ed269("BAD", geometry=[volume({"type": "LineString", "coordinates": [[0, 0], [1, 1]]})]),
        'horizontalProjection type "LineString" is not Polygon or Circle',
    ),
    (
        "ends before it starts",
        ed269("BAD", applicability=[{"startDateTime": "2024-02-01T00:00:00Z", "endDateTime": "2024-01-01T00:00:00Z"}]),
        "applicability[0]: ends (2024-01-01T00:00:00+00:00) before it starts",
    ),
    ("bad permanent", ed269("BAD", applicability=[{"permanent": "SOMETIMES"}]), "permanent is 'SOMETIMES'"),
    ("not an object", "zone", "is str"),
    (
        "geojson point without radius",
        feature({"type": "Point", "coordinates": [0, 0]}, identifier="BAD"),
        "a Point needs a radius_m property",
    ),
    ("geojson null geometry", feature(None, identifier="BAD"), "no geometry"),
    ("geojson bad reference", feature(polygon(), identifier="BAD", reference="hat"), 'reference "hat" is not'),
]


@pytest.mark.parametrize(("case", "bad", "reason"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_zone_is_reported_and_the_rest_read(case: str, bad: Any, reason: str) -> None:
    airspace = read_airspace(features(ed269("GOOD-0"), bad, ed269("GOOD-2", geometry=[volume(circle())])))
    assert [z.identifier for z in airspace.zones] == ["GOOD-0", "GOOD-2"]
    assert [z.index for z in airspace.zones] == [0, 2]
    (malformed,) = airspace.malformed
    assert malformed.index == 1
    assert reason in malformed.reason, malformed.reason
    assert "\n" not in malformed.reason
    expected_id = "BAD" if isinstance(bad, dict) and case != "missing identifier" else None
    assert malformed.identifier == expected_id
    named = f' ("{expected_id}")' if expected_id else ""
    assert str(malformed) == f"<dict>: zone #1{named}: {malformed.reason}"


def test_malformed_str() -> None:
    bad = Malformed("zones.json", 3, "ID", "geometry[1]: horizontalProjection Circle has no radius")
    assert str(bad) == 'zones.json: zone #3 ("ID"): geometry[1]: horizontalProjection Circle has no radius'
    assert str(Malformed("z.json", 0, None, "no identifier")) == "z.json: zone #0: no identifier"


# --- repairs --------------------------------------------------------------------------------------


def test_repeated_vertex_and_unclosed_ring_are_repaired() -> None:
    ring = [[0.0, 0.0], [0.002, 0.0], [0.002, 0.0], [0.002, 0.001], [0.0, 0.001], [0.0, 0.001]]  # and unclosed
    (v,) = one(ed269(geometry=[volume(polygon(ring))])).volumes
    assert v.outline.is_valid
    coords = v.outline.exterior.coords[:]
    assert len(coords) == 5 and coords[0] == coords[-1]
    assert len(set(coords)) == 4
    assert v.outline.area == pytest.approx(0.002 * 0.001)


def test_self_intersecting_ring_covers_the_area_as_drawn() -> None:
    star = [[0, 0], [0.002, 0.006], [0.004, 0], [-0.001, 0.004], [0.005, 0.004], [0, 0]]  # a pentagram
    zone = one(ed269(geometry=[volume(polygon(star))]))
    outline = shapely.union_all([v.outline for v in zone.volumes])
    assert all(v.outline.is_valid for v in zone.volumes)
    assert outline.contains(shapely.Point(0.002, 0.003))  # the centre, which winds twice
    for tip in ([0.002, 0.0055], [0.0002, 0.0004], [0.0045, 0.0039]):
        assert outline.contains(shapely.Point(tip))


def test_bow_tie_gives_both_halves() -> None:
    bow = [[0, 0], [0.002, 0.002], [0.002, 0], [0, 0.002], [0, 0]]
    zone = one(ed269(geometry=[volume(polygon(bow), upperLimit=70)]))
    assert len(zone.volumes) == 2
    assert sum(v.outline.area for v in zone.volumes) == pytest.approx(2 * (0.002 * 0.001 / 2))
    assert all(v.upper == Limit(70.0, "AGL") for v in zone.volumes)


def test_holes_are_filled() -> None:
    outer, inner = square(-71.06, 42.36, 0.002), square(-71.06, 42.36, 0.001)[::-1]
    raw = volume({"type": "Polygon", "coordinates": [outer, inner]})
    (v,) = one(ed269(geometry=[raw])).volumes
    assert len(v.outline.interiors) == 0
    assert v.outline.contains(shapely.Point(-71.06, 42.36))
    assert v.outline.area == pytest.approx(shoelace(outer[:-1]))


# --- whole-file errors ----------------------------------------------------------------------------


def test_not_json_file(tmp_path: Path) -> None:
    path = tmp_path / "zones.json"
    path.write_text("this is not { json")
    with pytest.raises(AirspaceError) as info:
        read_airspace(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ({"type": "FeatureCollection"}, 'expected "features" or "UASZoneList"'),
        ({"features": {"a": 1}}, '"features" is an object, not a list'),
        (42, "not an object or a list"),
    ],
)
def test_json_that_is_not_a_zone_collection(tmp_path: Path, content: Any, words: str) -> None:
    path = tmp_path / "zones.json"
    path.write_text(json.dumps(content))
    with pytest.raises(AirspaceError) as info:
        read_airspace(path)
    message = str(info.value)
    assert str(path) in message and words in message and "\n" not in message


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(AirspaceError, match="cannot read"):
        read_airspace(tmp_path / "absent.json")


def test_airspace_error_is_a_value_error() -> None:
    assert issubclass(AirspaceError, ValueError)


# --- near() and combine() -------------------------------------------------------------------------


def test_near_matches_a_brute_force_box_test() -> None:
    rng = random.Random(7)
    zones = []
    for i in range(400):
        lon, lat = -71.1 + rng.random() * 0.1, 42.3 + rng.random() * 0.1
        if i % 3 == 0:
            geometry = [volume(circle(lon, lat, rng.uniform(20, 600)))]
        else:
            geometry = [volume(polygon(square(lon, lat, rng.uniform(0.0002, 0.004))))]
            if i % 5 == 0:
                geometry.append(volume(polygon(square(lon + 0.01, lat, 0.0005)), lowerLimit=30))
        zones.append(ed269(f"Z{i}", geometry=geometry))
    airspace = read_airspace(features(*zones))
    assert len(airspace) == 400
    for _ in range(200):
        x0, y0 = -71.11 + rng.random() * 0.12, 42.29 + rng.random() * 0.12
        box = (x0, y0, x0 + rng.random() * 0.01, y0 + rng.random() * 0.01)
        expected = [
            z
            for z in airspace.zones
            if any(
                not (b[2] < box[0] or b[0] > box[2] or b[3] < box[1] or b[1] > box[3])
                for b in (v.outline.bounds for v in z.volumes)
            )
        ]
        assert airspace.near(*box) == expected
    everything = airspace.near(-180, -90, 180, 90)
    assert everything == airspace.zones
    assert airspace.near(10, 10, 11, 11) == []


def test_near_sees_a_changed_zone_list() -> None:
    airspace = read_airspace(features(ed269("A")))
    assert [z.identifier for z in airspace.near(-71.07, 42.35, -71.05, 42.37)] == ["A"]
    airspace.zones.append(one(ed269("B", geometry=[volume(polygon(square(10, 10)))])))
    assert [z.identifier for z in airspace.near(9, 9, 11, 11)] == ["B"]


def test_combine() -> None:
    first = read_airspace(features(ed269("A"), ed269("BAD", "NOPE")))
    second = read_airspace({"UASZoneList": [ed269("B"), ed269("C")]})
    both = combine([first, second])
    assert isinstance(both, Airspace)
    assert [z.identifier for z in both.zones] == ["A", "B", "C"]
    assert [z.index for z in both.zones] == [0, 0, 1]
    assert [m.identifier for m in both.malformed] == ["BAD"]
    assert both.sources == ["<dict>", "<dict>"]
    assert len(both) == 3
    assert [z.identifier for z in both.near(-71.07, 42.35, -71.05, 42.37)] == ["A", "B", "C"]
    assert len(combine([])) == 0


# --- the shared sample file -----------------------------------------------------------------------


def test_sample_file() -> None:
    airspace = read_airspace(SAMPLE)
    by_id = {z.identifier: z for z in airspace.zones}
    assert len(airspace) == 9
    assert [(m.index, m.identifier) for m in airspace.malformed] == [(9, "BOS-BAD-CIRCLE"), (10, "BOS-BAD-RESTRICTION")]
    assert airspace.malformed[0].reason == "geometry[1]: horizontalProjection Circle has no radius"
    assert {z.restriction for z in airspace.zones} == set(RESTRICTIONS)
    assert [z.restriction for z in airspace.zones if z.identifier == "BOS-DUP"] == ["CONDITIONAL", "NO_RESTRICTION"]

    (p1,) = by_id["BOS-P1"].volumes
    assert (p1.lower, p1.upper) == (Limit(0.0, "AGL"), Limit(None, "AGL"))
    assert len(p1.outline.exterior.coords) == 5  # the repeated vertex dropped
    (r1,) = by_id["BOS-R1"].volumes
    assert r1.circle == (-71.066, 42.355, 300.0)
    cake = by_id["BOS-CAKE"].volumes
    assert [v.lower.metres for v in cake] == [0.0, 30.0, 60.0]
    assert all(v.upper.metres is None for v in cake)
    assert cake[0].outline.within(cake[1].outline) and cake[1].outline.within(cake[2].outline)
    (ft,) = by_id["BOS-FT"].volumes
    assert ft.lower == Limit(pytest.approx(30.48), "AGL")
    assert ft.upper == Limit(pytest.approx(121.92), "AMSL")
    (c1,) = by_id["BOS-C1"].volumes
    assert (c1.lower.reference, c1.upper.reference) == ("AGL", "AMSL")

    now = (at(2, 14), at(2, 15))  # a Wednesday afternoon in 2024
    assert by_id["BOS-P1"].applies(*now) and by_id["BOS-R1"].applies(*now)
    assert not by_id["BOS-OLD"].applies(*now)
    assert not by_id["BOS-WEEKLY"].applies(*now)
    assert by_id["BOS-WEEKLY"].applies(at(0, 9), at(0, 9, 30))
    assert by_id["BOS-WEEKLY"].applies(at(5, 1), at(5, 1))  # Saturday 01:00: Friday night's slot
    assert isinstance(json.loads(SAMPLE.read_text())["description"], str)
    for zone in airspace.zones:  # all of it near the example city
        for v in zone.volumes:
            x0, y0, x1, y1 = v.outline.bounds
            assert -71.09 < x0 < x1 < -71.04 and 42.34 < y0 < y1 < 42.38


def test_limits_and_schedules_read_out_in_words() -> None:
    sample = read_airspace(Path(__file__).parent / "data" / "airspace" / "ed269_sample.json")
    by_id = {z.identifier: z for z in sample.zones if z.identifier != "BOS-DUP"}
    weekly = by_id["BOS-WEEKLY"].when()
    assert weekly.startswith("from 2020-01-01 00:00 UTC: ") and "MON 08:00-12:00 UTC" in weekly
    assert "FRI 22:00-02:00 UTC" in weekly
    assert by_id["BOS-R1"].when() == "always"
    ft = by_id["BOS-FT"].volumes[0]
    assert ft.lower.describe(lower=True) == "30.48 m AGL" and ft.upper.describe(lower=False) == "121.92 m AMSL"
    assert by_id["BOS-P1"].volumes[0].upper.describe(lower=False) == "unlimited"

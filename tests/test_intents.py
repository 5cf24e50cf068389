"""Operational intents from plans (traffic.intents): one F3548 Volume4D a leg, checked with the
tests' own projection (pyproj's aeqd through tests.helpers.points_en, not the product's frame)."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime, timedelta
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

import missionplan
from missionplan.errors import BadInput
from missionplan.traffic.intents import (
    Intent,
    IntentError,
    Volume4D,
    intent_of,
    leg_times_of,
    read_intents,
    write_intent,
    write_intents,
)
from tests.conftest import ROOT
from tests.helpers import points_en

DATA = Path(__file__).parent / "data" / "intents"
DEPART = datetime(2026, 5, 1, 10, 0, tzinfo=UTC)
HOME_AMSL, GEOID = 408.0, 48.5
SPEED = 5.0  # m/s, constant: the leg times of these tests


@pytest.fixture(scope="module")
def plan() -> missionplan.PlanResult:
    return missionplan.plan(str(ROOT / "examples" / "city.geojson"), home_amsl=HOME_AMSL, geoid_height=GEOID)


def route_points(result: missionplan.PlanResult) -> np.ndarray:
    """Home on the ground, the waypoints, the goal on the ground (a flat city: ground at 0)."""
    wps = result.waypoints
    return np.vstack([[wps[0, 0], wps[0, 1], 0.0], wps, [wps[-1, 0], wps[-1, 1], 0.0]])


def constant_speed_times(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1) / SPEED)])


def outline_en(volume: Volume4D, result: missionplan.PlanResult) -> Polygon:
    ring = np.asarray(volume.outline.exterior.coords)
    return Polygon(points_en(ring[:, 1], ring[:, 0], result.frame.lat0, result.frame.lon0))


def test_one_volume_per_leg_in_flying_order_holding_the_buffered_track(plan: missionplan.PlanResult) -> None:
    points = route_points(plan)
    times = constant_speed_times(points)
    spread = 1.0 + 0.05 * times  # grows with the time flown, as a timeline's uncertainty does
    intent = intent_of(plan, times, DEPART, id="m1", priority=2, uncertainty_s=spread)
    p = plan.params
    lateral, vertical, home_w84 = p.clearance_needed + 5.0, p.clearance_needed, HOME_AMSL + GEOID
    assert intent.id == "m1" and intent.priority == 2
    assert len(intent.volumes) == len(plan.waypoints) + 1 == len(points) - 1  # climb, each leg, descent
    # the track as it leaves: lat/lon, in the tests' own projection
    lla = plan.frame.to_lla(points)
    track = np.column_stack([points_en(lla[:, 0], lla[:, 1], plan.frame.lat0, plan.frame.lon0), points[:, 2]])
    for k, v in enumerate(intent.volumes):
        a, b = track[k], track[k + 1]
        ground = Point(a[:2]) if np.allclose(a[:2], b[:2]) else LineString([a[:2], b[:2]])
        footprint = outline_en(v, plan)
        assert footprint.contains(ground.buffer(lateral, quad_segs=64)), k  # the whole corridor, never a chord short
        assert footprint.within(ground.buffer(lateral + 0.2)), k  # and not much more
        assert v.lower_w84 == pytest.approx(min(a[2], b[2]) + home_w84 - vertical, abs=1e-9)
        assert v.upper_w84 == pytest.approx(max(a[2], b[2]) + home_w84 + vertical, abs=1e-9)
        assert v.start == DEPART + timedelta(seconds=float(times[k] - spread[k]))
        assert v.end == DEPART + timedelta(seconds=float(times[k + 1] + spread[k + 1]))
        assert v.circle is None and v.start.tzinfo == UTC
    starts, ends = [v.start for v in intent.volumes], [v.end for v in intent.volumes]
    assert starts == sorted(starts) and ends == sorted(ends)
    assert all(later.start < earlier.end for earlier, later in zip(intent.volumes, intent.volumes[1:], strict=False))
    assert intent.start == starts[0] and intent.end == ends[-1]
    # the climb is at home, the descent at the goal
    assert outline_en(intent.volumes[0], plan).contains(Point(0, 0))
    assert outline_en(intent.volumes[-1], plan).contains(Point(track[-1, :2]))


def test_buffers_and_home_height(plan: missionplan.PlanResult) -> None:
    points = route_points(plan)
    times = constant_speed_times(points)
    intent = intent_of(plan, times, DEPART.replace(tzinfo=None), id="m", lateral_m=3.0, vertical_m=1.0, home_w84=500.0)
    cruise = intent.volumes[1]
    z = plan.waypoints[:2, 2]
    assert (cruise.lower_w84, cruise.upper_w84) == pytest.approx((z.min() + 499.0, z.max() + 501.0))
    assert cruise.start == DEPART + timedelta(seconds=float(times[1]))  # naive departure: UTC
    a, b = (
        points_en(*plan.frame.to_lla(points[i : i + 1])[0, :2], plan.frame.lat0, plan.frame.lon0)[0] for i in (1, 2)
    )
    assert outline_en(cruise, plan).within(LineString([a, b]).buffer(3.2))
    # no home height given: 0 each, so "W84" is above home (one flat city's batch shares it)
    flat = missionplan.plan(str(ROOT / "examples" / "city.geojson"))
    v = intent_of(flat, constant_speed_times(route_points(flat)), DEPART, id="f").volumes[0]
    assert v.lower_w84 == pytest.approx(-flat.params.clearance_needed)


def test_bad_arguments(plan: missionplan.PlanResult) -> None:
    times = constant_speed_times(route_points(plan))
    with pytest.raises(IntentError, match="one time per route point"):
        intent_of(plan, times[:-1], DEPART, id="x")
    with pytest.raises(IntentError, match="never decreasing"):
        intent_of(plan, times[::-1], DEPART, id="x")
    with pytest.raises(IntentError, match="uncertainty_s"):
        intent_of(plan, times, DEPART, id="x", uncertainty_s=np.ones(3))
    with pytest.raises(IntentError, match="lateral"):
        intent_of(plan, times, DEPART, id="x", lateral_m=0.0)
    assert issubclass(IntentError, BadInput)


def test_leg_times_from_a_timeline(plan: missionplan.PlanResult) -> None:
    n = len(plan.waypoints)
    timeline = SimpleNamespace(
        reached_times=np.arange(1.0, n + 1.0) * 10, landing_time=10.0 * n + 5, uncertainty=lambda t: 1.0 + 0.1 * t
    )
    times, spread = leg_times_of(timeline)
    assert times.tolist() == [0.0, *(np.arange(1.0, n + 1.0) * 10).tolist(), 10.0 * n + 5]
    assert spread == pytest.approx(1.0 + 0.1 * times)
    assert len(intent_of(plan, times, DEPART, id="t", uncertainty_s=spread).volumes) == n + 1


def test_f3548_shape_and_round_trip(plan: missionplan.PlanResult, tmp_path: Path) -> None:
    intent = intent_of(plan, constant_speed_times(route_points(plan)), DEPART, id="m1", uncertainty_s=0.25)
    doc = intent.to_f3548()
    first = doc[0]
    assert set(first) == {"volume", "time_start", "time_end"}
    vertices = first["volume"]["outline_polygon"]["vertices"]
    assert len(vertices) >= 3 and vertices[0] != vertices[-1] and set(vertices[0]) == {"lat", "lng"}
    assert first["volume"]["altitude_lower"]["reference"] == "W84" and first["volume"]["altitude_upper"]["units"] == "M"
    assert first["time_start"] == {"value": "2026-05-01T09:59:59.750Z", "format": "RFC3339"}
    back = tuple(Volume4D.from_f3548(v) for v in json.loads(json.dumps(doc)))
    assert back == intent.volumes
    path = write_intent(tmp_path / "intents" / "m1.json", intent)
    assert read_intents(path) == [intent]  # the list form's id is the file's stem; priority 0
    circle = Volume4D.circular(8.54, 47.3755, 35.5, 430.0, 470.0, DEPART, DEPART + timedelta(seconds=90.123456))
    several = [Intent("a", intent.volumes, priority=3), Intent("b", (circle,), priority=-1)]
    assert read_intents(write_intents(tmp_path / "all.json", several)) == several
    assert circle.to_f3548()["volume"]["outline_circle"] == {
        "center": {"lat": 47.3755, "lng": 8.54},
        "radius": {"value": 35.5, "units": "M"},
    }
    assert circle.to_f3548()["time_end"]["value"] == "2026-05-01T10:01:30.123456Z"


def test_geojson_is_rfc7946(plan: missionplan.PlanResult) -> None:
    intent = intent_of(plan, constant_speed_times(route_points(plan)), DEPART, id="m1", priority=1)
    doc = intent.to_geojson()
    assert doc["type"] == "FeatureCollection" and len(doc["features"]) == len(intent.volumes)
    for k, (feature, v) in enumerate(zip(doc["features"], intent.volumes, strict=True)):
        ring = feature["geometry"]["coordinates"][0]
        assert feature["geometry"]["type"] == "Polygon" and len(feature["geometry"]["coordinates"]) == 1
        assert ring[0] == ring[-1] and len(ring) >= 4  # closed
        assert shapely.LinearRing(ring).is_ccw  # exterior counter-clockwise (RFC 7946, 3.1.6)
        lon, lat = np.asarray(ring).T
        assert np.allclose(lon, plan.frame.lon0, atol=0.01) and np.allclose(lat, plan.frame.lat0, atol=0.01)
        assert feature["properties"] == {
            "id": "m1",
            "priority": 1,
            "volume": k,
            "altitude_lower_w84_m": v.lower_w84,
            "altitude_upper_w84_m": v.upper_w84,
            "time_start": v.to_f3548()["time_start"]["value"],
            "time_end": v.to_f3548()["time_end"]["value"],
        }
    json.dumps(doc)  # plain JSON


def test_other_operators_file() -> None:
    intents = read_intents(DATA / "others.json")
    assert [(i.id, i.priority, len(i.volumes)) for i in intents] == [
        ("op-alpha", 1, 3),
        ("op-beta", 0, 2),
        ("op-gamma", 0, 2),
    ]
    circle = intents[1].volumes[1]
    assert circle.circle == (8.54, 47.3757, 40.0)
    assert circle.outline.contains(Point(8.54, 47.3757).buffer(40.0 / 111_320 / 2))  # drawn around the circle


@pytest.mark.parametrize(
    ("name", "where", "what"),
    [
        (
            "wrong_reference.json",
            "intents[1] ('op-beta').volumes[0]",
            "altitude_lower.reference: 'AMSL', expected 'W84'",
        ),
        ("missing_time.json", "volumes[2]", "time_end: missing"),
        ("end_before_start.json", "intents[0] ('op-alpha').volumes[1]", "time_end (2026-05-01T09:59:00Z) is before"),
        (
            "bad_vertex.json",
            "intents[2] ('op-gamma').volumes[0]",
            "outline_polygon.vertices[1].lat: 95 is not a latitude",
        ),
    ],
)
def test_bad_files_name_file_index_and_field(name: str, where: str, what: str) -> None:
    with pytest.raises(IntentError) as caught:
        read_intents(DATA / name)
    message = str(caught.value)
    assert message.startswith(f"{DATA / name}: {where}: "), message
    assert what in message, message
    assert "\n" not in message


def volume_doc() -> dict:  # type: ignore[type-arg]
    return Volume4D(
        Polygon([(8.5, 47.3), (8.501, 47.3), (8.501, 47.301)]), 400.0, 450.0, DEPART, DEPART + timedelta(minutes=1)
    ).to_f3548()


@pytest.mark.parametrize(
    ("change", "what"),
    [
        (lambda d: d["volume"]["altitude_upper"].update(units="FT"), "altitude_upper.units: 'FT', expected 'M'"),
        (lambda d: d["volume"]["altitude_lower"].update(value="400"), "altitude_lower.value: expected a finite number"),
        (lambda d: d["volume"]["altitude_lower"].update(value=460.0), "above volume.altitude_upper"),
        (lambda d: d["time_start"].update(value="2026-05-01T10:00:00+02:00"), "ending in 'Z'"),
        (lambda d: d["time_start"].update(value="yesterday"), "not an RFC 3339 date-time"),
        (lambda d: d["time_start"].update(format="ISO"), "time_start.format"),
        (lambda d: d["volume"]["outline_polygon"]["vertices"].append({"lat": 47.3, "lng": 8.5}), "repeats vertex 0"),
        (lambda d: d["volume"]["outline_polygon"]["vertices"].pop(), "a polygon needs at least 3"),
        (
            lambda d: d["volume"].update(outline_circle={"center": {"lat": 47, "lng": 8}, "radius": {"value": 5}}),
            "both",
        ),
        (lambda d: d["volume"].pop("outline_polygon"), "neither"),
        (lambda d: d.pop("volume"), "volume: missing"),
    ],
)
def test_strict_volume_reading(change, what: str) -> None:  # type: ignore[no-untyped-def]
    doc = volume_doc()
    change(doc)
    with pytest.raises(IntentError) as caught:
        Volume4D.from_f3548(doc)
    assert what in str(caught.value), str(caught.value)


def test_lenient_where_f3548_is() -> None:
    doc = volume_doc()
    doc["volume"]["outline_circle"] = None  # InterUSS's serialisers write absent outlines as null
    doc["extra"] = {"ignored": True}  # utm.yaml: undeclared fields are ignored
    doc["time_end"]["value"] = "2026-05-01T10:01:00.123456789Z"  # nanoseconds, as Go writes them
    v = Volume4D.from_f3548(doc)
    assert v.end == DEPART + timedelta(minutes=1, microseconds=123456)
    clockwise = volume_doc()
    clockwise["volume"]["outline_polygon"]["vertices"].reverse()  # F3548 takes either winding
    assert Volume4D.from_f3548(clockwise).outline.exterior.is_ccw
    assert math.isfinite(v.lower_w84)


def test_volume_invariants() -> None:
    square = Polygon([(8.5, 47.3), (8.501, 47.3), (8.501, 47.301), (8.5, 47.301)])
    with pytest.raises(IntentError, match="aware"):
        Volume4D(square, 0.0, 1.0, datetime(2026, 1, 1), datetime(2026, 1, 2))
    with pytest.raises(IntentError, match="before it starts"):
        Volume4D(square, 0.0, 1.0, DEPART, DEPART - timedelta(seconds=1))
    with pytest.raises(IntentError, match="not a valid polygon"):
        Volume4D(Polygon([(0, 0), (1, 1), (1, 0), (0, 1)]), 0.0, 1.0, DEPART, DEPART)
    clockwise = Volume4D(Polygon(list(square.exterior.coords)[::-1]), 0.0, 1.0, DEPART, DEPART)
    assert clockwise.outline.exterior.is_ccw
    with pytest.raises(IntentError, match="non-empty"):
        Intent("", (clockwise,))

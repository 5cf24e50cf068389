"""UAS zones in the plan: routes go round prohibited zones (every planner), under floors and over
ceilings, through authorised and conditional ones, only while a zone applies; the failsafe-RTL
check names a zone on the straight way home; bad zone files lose only their bad zones.

The oracle measures a path against each zone's exact solid on its own: the zone's outline
projected with the tests' own pyproj projection (``tests.helpers.points_en``), a circle as a true
circle, every leg sampled every 2 cm, the distance the 2D gap combined with the height gap.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

import missionplan
from missionplan.errors import BadInput, Infeasible
from missionplan.planning.metrics import resampled
from missionplan.workflow.sequence import MissionOptions, run_mission
from tests.conftest import EXAMPLE
from tests.helpers import cli, points_en

STEP_M = 0.02  # the oracle's sampling along each leg, and so its tolerance
MONDAY_10 = "2027-03-01T10:00:00Z"  # a Monday
MONDAY_13 = "2027-03-01T13:00:00Z"


# ---- building zone files (ED-269's own form) -------------------------------------------------


def circle_zone(
    identifier: str,
    lat: float,
    lon: float,
    radius: float,
    restriction: str = "PROHIBITED",
    lower: float | None = None,
    upper: float | None = 120.0,
    reference: str = "AGL",
    applicability: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    return {
        "identifier": identifier,
        "name": f"test zone {identifier}",
        "restriction": restriction,
        "geometry": [
            {
                "uomDimensions": "M",
                "lowerLimit": lower,
                "lowerVerticalReference": reference,
                "upperLimit": upper,
                "upperVerticalReference": reference,
                "horizontalProjection": {"type": "Circle", "center": [lon, lat], "radius": radius},
            }
        ],
        "applicability": applicability if applicability is not None else [{"permanent": "YES"}],
    }


def zone_file(tmp_path: Path, *zones: dict[str, Any], name: str = "zones.json") -> str:
    path = tmp_path / name
    path.write_text(json.dumps({"title": "test zones", "features": list(zones)}))
    return str(path)


# ---- the oracle --------------------------------------------------------------------------------


def circle_distance(path: np.ndarray, origin: tuple[float, float], zone: dict[str, Any]) -> float:  # type: ignore[type-arg]
    """Exact (to STEP_M) distance from a path (ENU, metres above home) to a circle zone's cylinder,
    flat ground at home's level, AGL limits."""
    g = zone["geometry"][0]
    lon, lat = g["horizontalProjection"]["center"]
    centre = points_en([lat], [lon], *origin)[0]
    radius = g["horizontalProjection"]["radius"]
    bottom = -math.inf if g["lowerLimit"] is None else g["lowerLimit"]
    top = math.inf if g["upperLimit"] is None else g["upperLimit"]
    pts = resampled(path, STEP_M)
    planar = np.maximum(np.hypot(pts[:, 0] - centre[0], pts[:, 1] - centre[1]) - radius, 0.0)
    gap = np.maximum(np.maximum(bottom - pts[:, 2], pts[:, 2] - top), 0.0)
    return float(np.hypot(planar, gap).min())


def route(result: missionplan.PlanResult) -> np.ndarray:  # type: ignore[type-arg]
    return result.waypoints


def origin_of(result: missionplan.PlanResult) -> tuple[float, float]:
    return (result.frame.lat0, result.frame.lon0)


# ---- fixtures ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plain() -> missionplan.PlanResult:
    """The example's A* plan with no zones: the route the zones are put across."""
    return missionplan.plan(EXAMPLE)


def on_route(result: missionplan.PlanResult, fraction: float = 0.5) -> tuple[float, float, float]:
    """(lat, lon, altitude) of the point ``fraction`` of the way along the plain route."""
    pts = resampled(result.waypoints, 0.5)
    lengths = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    p = pts[int(np.searchsorted(lengths, fraction * lengths[-1]))]
    lat, lon, _ = result.frame.to_lla(p[None, :])[0]
    return float(lat), float(lon), float(p[2])


# ---- plan around ---------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["astar", "rrtstar", "pso"])
def test_every_planner_goes_round_a_prohibited_zone_across_its_route(
    algo: str, example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    zone = circle_zone("NFZ", lat, lon, 10.0)
    assert circle_distance(route(plain), origin_of(plain), zone) == 0.0, "the zone is across the plain route"
    result = missionplan.plan(example_city, algo=algo, seed=7, airspace=zone_file(tmp_path, zone))
    needed = result.params.clearance_needed
    assert result.ok, result.violations
    kept = circle_distance(route(result), origin_of(result), zone)
    assert kept >= needed - STEP_M, f"{algo} passes {kept:.2f} m from the zone"
    assert result.airspace is not None and [v.status for v in result.airspace.verdicts] == ["avoided"]
    assert result.airspace.nearest is not None and "NFZ" in result.airspace.nearest
    assert abs(result.airspace.clearance.distance - kept) < 0.05, "the product measures what the oracle does"


def test_the_way_home_of_a_round_trip_goes_round_the_zone_too(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    zone = circle_zone("NFZ", lat, lon, 10.0)
    result = missionplan.plan(example_city, airspace=zone_file(tmp_path, zone), return_home=True, max_range=400)
    assert result.ok and result.stops, result.violations
    back = result.waypoints[result.stops[0] :]
    assert circle_distance(back, origin_of(result), zone) >= result.params.clearance_needed - STEP_M


def test_an_authorised_zone_is_flown_through_and_an_unauthorised_one_is_not(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    zone = circle_zone("HOSP", lat, lon, 10.0, restriction="REQ_AUTHORISATION")
    zones = zone_file(tmp_path, zone)
    round_it = missionplan.plan(example_city, airspace=zones)
    assert circle_distance(route(round_it), origin_of(round_it), zone) >= round_it.params.clearance_needed - STEP_M
    through = missionplan.plan(example_city, airspace=zones, authorised=["HOSP"])
    assert circle_distance(route(through), origin_of(through), zone) == 0.0, "the shorter way, through it"
    np.testing.assert_allclose(through.waypoints, plain.waypoints)
    assert through.airspace is not None and through.airspace.verdicts[0].status == "authorised"
    with pytest.raises(BadInput, match="--authorised NOPE: no such zone"):
        missionplan.plan(example_city, airspace=zones, authorised=["NOPE"])


@pytest.mark.parametrize("restriction", ["CONDITIONAL", "NO_RESTRICTION"])
def test_conditional_and_unrestricted_zones_are_flown_through_and_named(
    restriction: str, example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    zone = circle_zone("OPEN", lat, lon, 10.0, restriction=restriction)
    result = missionplan.plan(example_city, airspace=zone_file(tmp_path, zone))
    np.testing.assert_allclose(result.waypoints, plain.waypoints)
    assert result.airspace is not None and result.airspace.verdicts[0].status == "crossed"
    assert "OPEN" in missionplan.workflow.report.format_report(result)


def test_a_zone_whose_floor_is_above_the_route_is_flown_under(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    floor = float(plain.waypoints[:, 2].max()) + 10.0
    zone = circle_zone("HIGH", lat, lon, 20.0, lower=floor, upper=None)
    result = missionplan.plan(example_city, airspace=zone_file(tmp_path, zone))
    assert result.ok, result.violations
    kept = circle_distance(route(result), origin_of(result), zone)
    assert result.params.clearance_needed <= kept - STEP_M
    # the route is in the zone's column: only the floor keeps them apart
    assert (
        circle_distance(
            route(result), origin_of(result), {**zone, "geometry": [{**zone["geometry"][0], "lowerLimit": None}]}
        )
        == 0.0
    )
    assert result.airspace is not None and result.airspace.verdicts[0].status == "avoided"


def test_a_zone_whose_ceiling_is_below_the_route_is_flown_over(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, alt = on_route(plain)
    ceiling = alt - 6.0
    zone = circle_zone("LOW", lat, lon, 6.0, lower=None, upper=ceiling)
    result = missionplan.plan(example_city, airspace=zone_file(tmp_path, zone))
    assert result.ok, result.violations
    kept = circle_distance(route(result), origin_of(result), zone)
    assert kept >= result.params.clearance_needed - STEP_M
    assert result.airspace is not None and result.airspace.verdicts[0].status == "avoided"
    # over it, not round it: the route passes through the zone's column
    column = {**zone, "geometry": [{**zone["geometry"][0], "upperLimit": None}]}
    assert circle_distance(route(result), origin_of(result), column) == 0.0


def test_a_zone_counts_only_while_its_schedule_applies(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    weekly = [
        {
            "permanent": "NO",
            "startDateTime": "2020-01-01T00:00:00Z",
            "endDateTime": "2030-01-01T00:00:00Z",
            "schedule": [{"day": ["MON"], "startTime": "08:00:00Z", "endTime": "12:00:00Z"}],
        }
    ]
    zone = circle_zone("WEEKLY", lat, lon, 10.0, applicability=weekly)
    zones = zone_file(tmp_path, zone)
    during = missionplan.plan(example_city, airspace=zones, depart=MONDAY_10)
    assert circle_distance(route(during), origin_of(during), zone) >= during.params.clearance_needed - STEP_M
    after = missionplan.plan(example_city, airspace=zones, depart=MONDAY_13)
    np.testing.assert_allclose(after.waypoints, plain.waypoints)
    assert after.airspace is not None and after.airspace.verdicts[0].status == "not applicable"
    # a flight that departs before the slot and is still in the air when it begins meets the zone
    just_before = missionplan.plan(example_city, airspace=zones, depart="2027-03-01T07:59:50Z", speed=5.0)
    assert circle_distance(route(just_before), origin_of(just_before), zone) > 0.0
    with pytest.raises(BadInput, match="--depart 'tuesday' is not an ISO 8601"):
        missionplan.plan(example_city, airspace=zones, depart="tuesday")


def test_a_start_inside_a_prohibited_zone_is_refused_naming_it(example_city: Path, tmp_path: Path) -> None:
    home = missionplan.plan(example_city).frame
    zone = circle_zone("HOME", home.lat0, home.lon0, 30.0)
    with pytest.raises(Infeasible, match=r'start is inside zone "HOME"'):
        missionplan.plan(example_city, airspace=zone_file(tmp_path, zone))


# ---- the failsafe RTL ----------------------------------------------------------------------------


def test_the_failsafe_rtl_check_names_a_zone_on_the_straight_way_home(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    # across the straight line from the goal home, a third of the way out: the route goes round it
    third = plain.goal * (1 / 3)
    lat, lon, _ = plain.frame.to_lla(third[None, :])[0]
    zone = circle_zone("ONWAYHOME", float(lat), float(lon), 6.0)
    result = missionplan.plan(example_city, airspace=zone_file(tmp_path, zone))
    assert result.ok, result.violations
    outcome = run_mission(result, None, MissionOptions(rtl_alt=15.0), report=False)
    rtl = outcome.document["failsafe_rtl"]
    assert not rtl["safe"]
    crossing = rtl["zones"][0]
    assert crossing["zone"].startswith('zone "ONWAYHOME"') and crossing["return_alt_m"] == 15.0
    assert crossing["clearance_m"] < 1.0
    assert crossing["clear_above_m"] == pytest.approx(120.0 + result.params.safety_distance)
    said = "\n".join(outcome.lines)
    assert "at 15 m the way home" in said and "ONWAYHOME" in said
    # above the zone's ceiling the way home passes over it
    over = run_mission(result, None, MissionOptions(rtl_alt=125.0), report=False).document["failsafe_rtl"]
    assert over["zones"] == []


# ---- the command line, and bad files ----------------------------------------------------------


def test_the_cli_reports_every_zone_and_each_malformed_one_and_plans_with_the_rest(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    good = circle_zone("NFZ", lat, lon, 10.0)
    no_radius = circle_zone("BROKEN", lat, lon, 10.0)
    del no_radius["geometry"][0]["horizontalProjection"]["radius"]
    unknown = {**circle_zone("ODD", lat, lon, 5.0), "restriction": "FORBIDDEN"}
    old = circle_zone(
        "OLD",
        lat,
        lon,
        40.0,
        applicability=[
            {"permanent": "NO", "startDateTime": "2019-04-15T10:00:00Z", "endDateTime": "2019-04-15T20:00:00Z"}
        ],
    )
    zones = zone_file(tmp_path, good, no_radius, unknown, old)
    run = cli("--geojson", str(example_city), "--airspace", zones, "--json", str(tmp_path / "doc.json"))
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    doc = json.loads((tmp_path / "doc.json").read_text())
    statuses = {z["identifier"]: z["status"] for z in doc["airspace"]["zones"]}
    assert statuses == {"NFZ": "avoided", "OLD": "not applicable"}
    malformed = doc["airspace"]["malformed"]
    assert len(malformed) == 2 and "#1" in malformed[0] and "#2" in malformed[1], malformed
    assert "radius" in malformed[0] and "FORBIDDEN" in malformed[1]
    for line in malformed:
        assert f"malformed: {line}" in run.stdout, "each fault gets its line in the report"


def test_a_zone_file_that_is_no_zone_collection_is_one_clear_error(example_city: Path, tmp_path: Path) -> None:
    garbage = tmp_path / "zones.json"
    garbage.write_text("{ not json")
    run = cli("--geojson", str(example_city), "--airspace", str(garbage))
    assert run.returncode == 2 and "Traceback" not in run.stderr
    errors = [line for line in run.stderr.splitlines() if line.startswith("missionplan: error:")]
    assert len(errors) == 1 and "zones.json" in errors[0], run.stderr


def test_the_geojson_form_of_zones_is_planned_round(
    example_city: Path, plain: missionplan.PlanResult, tmp_path: Path
) -> None:
    lat, lon, _ = on_route(plain)
    centre = plain.frame.to_enu(np.array([[lat, lon, 0.0]]))[0]
    square = shapely.box(centre[0] - 8, centre[1] - 8, centre[0] + 8, centre[1] + 8)
    ring_lon, ring_lat = plain.frame.en_to_lonlat(*np.asarray(square.exterior.coords).T)
    geojson = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [np.column_stack([ring_lon, ring_lat]).tolist()]},
                "properties": {"identifier": "MINE", "lower_m": None, "upper_m": 100, "reference": "agl"},
            }
        ],
    }
    path = tmp_path / "mine.geojson"
    path.write_text(json.dumps(geojson))
    result = missionplan.plan(example_city, airspace=str(path))
    assert result.ok
    exact = shapely.Polygon(points_en(ring_lat, ring_lon, *origin_of(result)))
    legs = resampled(result.waypoints, STEP_M)
    planar = shapely.distance(shapely.points(legs[:, :2]), exact)
    assert float(planar.min()) >= result.params.clearance_needed - STEP_M


def test_the_readmes_airspace_example_runs_as_it_says(tmp_path: Path) -> None:
    readme = (EXAMPLE.parents[1] / "README.md").read_text()
    command = next(line for line in readme.splitlines() if line.startswith("missionplan ") and "--airspace" in line)
    args = command.split()[1:]
    run = cli(*args, "--json", str(tmp_path / "doc.json"))
    assert run.returncode == 0, run.stderr
    doc = json.loads((tmp_path / "doc.json").read_text())
    statuses = {z["identifier"]: z["status"] for z in doc["airspace"]["zones"]}
    # a Monday morning: the school needs its authorisation, the stadium's Saturday slot does not apply
    assert statuses == {"HOSPITAL": "avoided", "SCHOOL": "avoided", "PARK": "clear", "STADIUM": "not applicable"}
    assert [e["identifier"] for e in doc["zone_fence"]["exclusions"]] == ["HOSPITAL", "SCHOOL"]
    assert doc["fence"]["polygon"], "--fence corridor beside the zones"

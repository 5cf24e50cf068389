"""Against real ArduPilot and PX4 SITL builds: upload, read back, and fly.

The builds are found as ``sitl.launch`` says (the environment, else ``/opt/missionplan-sitl``);
where there is none, these tests skip and say why. Each flying test starts a fresh SITL at the
plan's home, uploads through the product (the CLI, the scripting API or the MAVProxy module),
then flies the mission with ``sitl.pilot`` (arm, AUTO, land or return). The oracle judges the
whole flown track: GLOBAL_POSITION_INT at 20 Hz of sim time, projected with pyproj on its own,
segment by segment against the original building polygons (``tests.helpers.flown_clearance``).

The launcher's own behaviour (how it starts PX4, what its errors say) is tested here too, with a
stand-in ``px4`` script laid out as a PX4 build is: those tests always run.
"""

from __future__ import annotations

import json
import math
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

import missionplan
import missionplan.frontends.cli.command
from geo import LocalFrame
from missionplan.mission.items import ITEM_FIELDS
from sitl import VehicleEmulator
from sitl.gcs import free_udp_port
from sitl.launch import (
    PX4_ENV,
    PX4_ROOTFS_ENV,
    ROOT_ENV,
    RunningSitl,
    SitlError,
    binary_from_env,
    copter_defaults,
    find_build,
    missing_build,
    start_ardupilot,
    start_px4,
)
from sitl.params import DEFAULTS as PARAMETER_DEFAULTS
from sitl.pilot import Flight, Pilot
from tests.document_schema import check_written
from tests.helpers import Mavproxy, city_file, flown_clearance, points_en, stray, track_enu

KINDS = ["ardupilot", "px4"]
HOME_AMSL = 400.0
SAFETY = 1.0  # the plans' safety distance, which the flown track must keep
BOSTON = ((42.361666, -71.0640138, 10.0), (42.3612796, -71.0656314, 20.0))
# the matrix: eight uploads in a row to one vehicle, with mixed options; the round trip
# (--end home) is twice the example's 146 m route, so it is given the range it needs
MATRIX = [
    [],
    ["--acceptance-radius", "2.5"],
    ["--end", "rtl-direct", "--force"],
    [],
    ["--speed", "9"],
    ["--end", "home", "--max-range", "400"],
    ["--acceptance-radius", "2.5"],
    ["--backend", "mavsdk", "--speed", "8"],
]


def _build(kind: str) -> str:
    binary = find_build(kind)
    if binary is None:
        pytest.skip(missing_build(kind))
    return binary


@contextmanager
def sitl_at(kind: str, lat: float, lon: float, **options: Any) -> Iterator[RunningSitl]:
    binary = _build(kind)
    start = start_ardupilot if kind == "ardupilot" else start_px4
    with start(binary, (lat, lon, HOME_AMSL), **options) as sitl:
        yield sitl


def cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict[str, Any], str]:
    """``missionplan ARGV --json -`` in this process: the exit code, the document and stderr."""
    capsys.readouterr()  # only what this run prints
    code = missionplan.frontends.cli.command.main([*argv, "--json", "-"])
    out, err = capsys.readouterr()
    return code, json.loads(out), err


def upload(sitl: RunningSitl | _At, argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    code, doc, err = cli([*argv, "--upload", sitl.url, "--connect-timeout", "30"], capsys)
    assert code == 0 and doc["upload"]["verified"], err[-600:]
    return doc


def route_enu(doc: dict[str, Any]) -> np.ndarray:  # type: ignore[type-arg]
    """The planned legs, with the vertical take-off from home's ground and the landing at the goal."""
    legs = [[w["e"], w["n"], w["u"]] for w in doc["waypoints"]]
    return np.array([[*legs[0][:2], 0.0], *legs, [*legs[-1][:2], 0.0]])


def judge(city: Path | str, doc: dict[str, Any], flight: Flight, kind: str, what: str) -> dict[str, float]:
    """The flown track's clearance and stray; asserts the safety distance, prints the figures."""
    origin = doc["frame"]["origin"]
    assert flight.rate_hz() >= 10.0, f"positions at {flight.rate_hz():.1f} Hz of sim time"
    clearance = flown_clearance(city, flight.track, origin["lat"], origin["lon"])
    airborne = [s for s in flight.track if s.rel > 1.0]
    off = stray(track_enu(airborne, origin["lat"], origin["lon"]), route_enu(doc))
    print(
        f"[real-sitl] {kind} {what}: flown clearance {clearance:.2f} m, stray {off:.2f} m, "
        f"{len(flight.track)} samples at {flight.rate_hz():.0f} Hz over {flight.duration:.0f} s"
    )
    assert clearance >= SAFETY, f"{kind} flew {clearance:.2f} m from a building"
    return {"clearance": clearance, "stray": off}


def landed_at(flight: Flight, doc: dict[str, Any], where: str = "goal", within: float = 3.0) -> None:
    origin = doc["frame"]["origin"]
    end = track_enu(flight.track[-1:], origin["lat"], origin["lon"])[0]
    target = doc["waypoints"][-1] if where == "goal" else {"e": 0.0, "n": 0.0}
    gap = math.hypot(end[0] - target["e"], end[1] - target["n"])
    assert gap <= within and flight.track[-1].rel < 1.0, f"ended {gap:.1f} m from the {where}, {end[2]:.1f} m up"


# ---- flying ----------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_a_planned_mission_over_boston_flies_to_the_goal_clear_of_the_buildings(
    kind: str, boston: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (s, g) = BOSTON
    with sitl_at(kind, s[0], s[1]) as sitl:
        doc = upload(
            sitl, ["--geojson", str(boston), "--start", ",".join(map(str, s)), "--goal", ",".join(map(str, g))], capsys
        )
        with Pilot(sitl.url, kind) as pilot:
            flight = pilot.fly_mission()
    judge(boston, doc, flight, kind, "Boston mission")
    landed_at(flight, doc)


@pytest.mark.parametrize("kind", KINDS)
def test_eight_consecutive_uploads_with_mixed_options_all_verify(
    kind: str, example_city: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every upload option holds on a real autopilot, upload after upload."""
    frame = missionplan.plan(example_city).frame
    outcomes = []
    with sitl_at(kind, frame.lat0, frame.lon0) as sitl:
        for n, options in enumerate(MATRIX, start=1):
            code, doc, err = cli(
                ["--geojson", str(example_city), "--upload", sitl.url, "--connect-timeout", "30", *options], capsys
            )
            verified = bool(doc.get("upload", {}).get("verified"))
            outcomes.append((n, " ".join(options) or "plain", code, verified, err.strip()[-400:]))
    failed = [o for o in outcomes if o[2] != 0 or not o[3]]
    assert not failed, "\n".join(
        f"upload {n} ({opts}): exit {code}, verified {v}: {err}" for n, opts, code, v, err in failed
    )


WALL_FRAME = LocalFrame(47.37, 8.54)


def _wall_city() -> dict[str, Any]:
    """A 150 m block north-west of home: the route turns 90° round its corner (tests/test_corner_stops.py's CORNER)."""
    lon, lat = WALL_FRAME.en_to_lonlat([-50.0, 40.0, 40.0, -50.0, -50.0], [5.0, 5.0, 60.0, 60.0, 5.0])
    block = {"type": "Polygon", "coordinates": [[[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]]}
    features = [{"type": "Feature", "geometry": block, "properties": {"height": 150.0}}]
    for role, (x, y) in (("start", (0.0, 0.0)), ("goal", (44.0, 45.0))):
        plon, plat = WALL_FRAME.en_to_lonlat(x, y)
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [float(plon), float(plat)]},
                "properties": {"role": role, "alt": 10},
            }
        )
    return {"type": "FeatureCollection", "features": features}


@pytest.mark.parametrize("kind", KINDS)
def test_a_90_degree_corner_past_a_wall_at_radius_10_and_12_mps_is_flown_clear(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    city = city_file(tmp_path, _wall_city())
    options = ["--acceptance-radius", "10", "--speed", "12"]
    if kind == "ardupilot":
        options.append("--set-wp-radius")  # ArduCopter flies WPNAV_RADIUS, never the item's radius
    with sitl_at(kind, WALL_FRAME.lat0, WALL_FRAME.lon0) as sitl:
        doc = upload(sitl, ["--geojson", city, "--resolution", "0.5", *options], capsys)
        with Pilot(sitl.url, kind) as pilot:
            flight = pilot.fly_mission()
    figures = judge(city, doc, flight, kind, "90° corner, radius 10 m, 12 m/s")
    print(f"[real-sitl] {kind} corner stops: {doc.get('corners')}; stray {figures['stray']:.2f} m")
    landed_at(flight, doc)


def _example_frame(example_city: Path) -> LocalFrame:
    frame = missionplan.plan(example_city).frame
    return LocalFrame(frame.lat0, frame.lon0)


@pytest.mark.parametrize("kind", KINDS)
def test_the_corridor_fence_is_flown_without_a_breach_and_a_push_outside_meets_the_breach_action(
    kind: str, example_city: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = _example_frame(example_city)
    with sitl_at(kind, frame.lat0, frame.lon0) as sitl:
        doc = upload(sitl, ["--geojson", str(example_city), "--fence", "corridor", "--fence-enable"], capsys)
        assert doc["fence_upload"]["verified"], doc["fence_upload"]
        with Pilot(sitl.url, kind) as pilot:
            flight = pilot.fly_mission()
            assert flight.fence_breaches == 0 and not breach_texts(flight), (flight.fence_breaches, flight.texts)
            assert "BRAKE" not in flight.modes, flight.modes  # ArduCopter's breach action: none was taken
            judge(example_city, doc, flight, kind, "mission inside the corridor fence")
            landed_at(flight, doc)
            # now a push outside: take off again at the goal and steer 60 m away from the corridor
            t0 = flight.track[-1].t
            pilot.take_off(10.0)
            lat, lon = _away_from_route(doc, 60.0)
            if kind == "ardupilot":
                # ArduCopter's own fence avoidance (AC_Avoid, AVOID_ENABLE 3 by default) limits a
                # GUIDED velocity so that the vehicle stops AVOID_MARGIN inside the fence: it never
                # breaches, and never needs the breach action. Shown first, then switched off.
                start = len(flight.track)
                pilot.push_towards(lat, lon, until=lambda: False, timeout=20.0, give_up=False)
                assert flight.fence_breaches == 0 and "BRAKE" not in flight.modes, (flight.fence_breaches, flight.modes)
                outside = _outside_corridor(doc, flight.track[start:])
                print(f"[real-sitl] ardupilot push with AVOID_ENABLE 3: furthest outside the corridor {outside:.2f} m")
                assert outside <= 0.5, "the vehicle's fence avoidance held it inside"
                assert pilot.set_param("AVOID_ENABLE", 0) == 0
            modes_before = len(flight.modes)
            pushing = ("GUIDED", "OFFBOARD")
            # until the breach action: a mode the pilot did not ask for (ArduCopter BRAKE, PX4 hold)
            pilot.push_towards(
                lat, lon, until=lambda: len(flight.modes) > modes_before and pilot.mode not in pushing, timeout=60.0
            )
            pilot.pump(3.0)
    action = flight.modes[modes_before:]
    print(
        f"[real-sitl] {kind} fence push: modes after the push {action}, breaches {flight.fence_breaches}, "
        f"texts {breach_texts(flight)}"
    )
    assert [s for s in flight.track if s.t > t0], "it flew after the push"
    # the breach action each upload chose (fence_parameters): ArduCopter brakes, PX4 holds
    expected = "BRAKE" if kind == "ardupilot" else "LOITER"
    assert action[-1] == expected, action
    if kind == "ardupilot":
        assert flight.fence_breaches >= 1, "FENCE_STATUS counted the breach"
    else:
        assert breach_texts(flight), "PX4 said so (STATUSTEXT)"


def _outside_corridor(doc: dict[str, Any], samples: list[Any]) -> float:
    """How far the samples went outside the uploaded corridor fence, metres (negative: inside)."""
    lat0, lon0 = doc["frame"]["origin"]["lat"], doc["frame"]["origin"]["lon"]
    corridor = shapely.Polygon(points_en(*np.array(doc["fence"]["polygon"]).T, lat0, lon0))
    points = shapely.points(track_enu(samples, lat0, lon0)[:, :2])
    gap = shapely.distance(corridor.exterior, points)
    return float(np.where(shapely.contains(corridor, points), -gap, gap).max())


def breach_texts(flight: Flight) -> list[str]:
    return [t for t in flight.texts if "fence" in t.lower() and "import" not in t.lower()]


def _away_from_route(doc: dict[str, Any], distance: float) -> tuple[float, float]:
    """A point ``distance`` metres to the side of the route's last leg, beyond its end."""
    route = np.array([[w["e"], w["n"]] for w in doc["waypoints"]])
    d = route[-1] - route[-2]
    d /= np.linalg.norm(d)
    side = np.array([-d[1], d[0]])
    e, n = route[-1] + side * distance
    origin = doc["frame"]["origin"]
    lat, lon, _ = LocalFrame(origin["lat"], origin["lon"]).to_lla(np.array([[e, n, 10.0]]))[0]
    return float(lat), float(lon)


def _boston_zone(tmp_path: Path) -> tuple[str, dict[str, Any]]:
    """A prohibited zone, a 12 m circle from the ground up, across the straight line of the Boston route."""
    (s, g) = BOSTON
    lat, lon = (s[0] + g[0]) / 2, (s[1] + g[1]) / 2
    volume = {
        "uomDimensions": "M",
        "lowerLimit": None,
        "lowerVerticalReference": "AGL",
        "upperLimit": None,
        "upperVerticalReference": "AGL",
        "horizontalProjection": {"type": "Circle", "center": [lon, lat], "radius": 12.0},
    }
    zone = {"identifier": "BOS-NFZ", "restriction": "PROHIBITED", "geometry": [volume]}
    path = tmp_path / "zones.json"
    path.write_text(json.dumps({"features": [zone]}))
    return str(path), {"lat": lat, "lon": lon, "radius": 12.0}


def _zone_distance(samples: np.ndarray, origin: dict[str, float], zone: dict[str, float]) -> float:  # type: ignore[type-arg]
    """Horizontal distance from ENU samples to the circle (the zone is the whole column), by the tests' projection."""
    centre = points_en([zone["lat"]], [zone["lon"]], origin["lat"], origin["lon"])[0]
    return float((np.hypot(samples[:, 0] - centre[0], samples[:, 1] - centre[1]) - zone["radius"]).min())


@pytest.mark.parametrize("kind", KINDS)
def test_boston_round_a_prohibited_zone_with_its_exclusion_fence_and_a_push_into_it_meets_the_breach_action(
    kind: str, boston: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (s, g) = BOSTON
    zones, zone = _boston_zone(tmp_path)
    where = ["--geojson", str(boston), "--start", ",".join(map(str, s)), "--goal", ",".join(map(str, g))]
    options = ["--airspace", zones, "--fence", "zones", "--fence-enable", "--end", "home", "--max-range", "400"]
    with sitl_at(kind, s[0], s[1]) as sitl:
        doc = upload(sitl, [*where, *options], capsys)
        origin = doc["frame"]["origin"]
        planned = np.array([[w["e"], w["n"], w["u"]] for w in doc["waypoints"]])
        kept = _zone_distance(planned, origin, zone)
        assert kept >= doc["clearance"]["safety_distance_m"] + doc["clearance"]["tracking_margin_m"] - 0.01, kept
        assert [z["status"] for z in doc["airspace"]["zones"]] == ["avoided"]
        assert doc["fence_upload"]["verified"], doc["fence_upload"]
        assert [e["kind"] for e in doc["zone_fence"]["exclusions"]] == ["circle"]
        with Pilot(sitl.url, kind) as pilot:
            flight = pilot.fly_mission()
            assert flight.fence_breaches == 0 and not breach_texts(flight), (flight.fence_breaches, flight.texts)
            assert "BRAKE" not in flight.modes, flight.modes
            flown = track_enu([p for p in flight.track if p.rel > 0.5], origin["lat"], origin["lon"])
            flown_off = _zone_distance(flown, origin, zone)
            judge(boston, doc, flight, kind, "Boston round trip round a prohibited zone")
            landed_at(flight, doc, where="home")
            # now a push into the zone from home: take off and steer at its centre
            pilot.take_off(10.0)
            if kind == "ardupilot":  # AC_Avoid would stop it at the fence (the corridor test shows it): off
                assert pilot.set_param("AVOID_ENABLE", 0) == 0
            modes_before = len(flight.modes)
            pushing = ("GUIDED", "OFFBOARD")
            pilot.push_towards(
                zone["lat"],
                zone["lon"],
                until=lambda: len(flight.modes) > modes_before and pilot.mode not in pushing,
                timeout=60.0,
            )
            pilot.pump(3.0)
    action = flight.modes[modes_before:]
    print(
        f"[real-sitl] {kind} zone fence: route {kept:.2f} m from the zone, flown {flown_off:.2f} m; push into it: "
        f"modes {action}, breaches {flight.fence_breaches}, texts {breach_texts(flight)}"
    )
    assert flown_off >= SAFETY, f"{kind} flew {flown_off:.2f} m from the zone"
    assert action[-1] == ("BRAKE" if kind == "ardupilot" else "LOITER"), action
    if kind == "ardupilot":
        assert flight.fence_breaches >= 1, "FENCE_STATUS counted the breach"
    else:
        assert breach_texts(flight), "PX4 said so (STATUSTEXT)"


@pytest.mark.parametrize("kind", KINDS)
def test_a_failsafe_rtl_at_the_plans_worst_point_flies_home_clear_after_set_rtl_alt(
    kind: str, example_city: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = _example_frame(example_city)
    with sitl_at(kind, frame.lat0, frame.lon0) as sitl:
        doc = upload(sitl, ["--geojson", str(example_city), "--set-rtl-alt"], capsys)
        rtl = doc["failsafe_rtl"]  # checked at the vehicle's altitude, then raised where it was too low
        assert rtl["safe"] or rtl["set_to_m"] >= rtl["needed_return_alt_m"], rtl
        return_alt = rtl.get("set_to_m", rtl["return_alt_m"])
        worst = np.array(rtl["worst_point_enu"])
        with Pilot(sitl.url, kind) as pilot:
            pilot.arm()
            pilot.start_mission()
            origin = doc["frame"]["origin"]

            def near_worst() -> bool:
                tail = pilot.flight.track[-1:]
                return (
                    bool(tail)
                    and float(np.linalg.norm(track_enu(tail, origin["lat"], origin["lon"])[0, :2] - worst[:2])) < 4.0
                )

            pilot.wait_for(near_worst, 120.0, "near the plan's worst point for an RTL")
            t0 = pilot.flight.track[-1].t
            pilot.return_to_launch()
            pilot.wait_until_disarmed(240.0)
            flight = pilot.flight
    home_leg = Flight(track=[s for s in flight.track if s.t >= t0])
    clearance = flown_clearance(example_city, home_leg.track, origin["lat"], origin["lon"])
    climb = max(s.rel for s in home_leg.track)
    print(
        f"[real-sitl] {kind} failsafe RTL from the worst point {worst.round(1).tolist()} at "
        f"{return_alt} m: flown clearance {clearance:.2f} m, highest {climb:.1f} m"
    )
    assert clearance >= SAFETY, f"{kind} RTL flew {clearance:.2f} m from a building"
    landed_at(home_leg, doc, "home")


def _slope_dem(frame: LocalFrame, path: Path) -> Path:
    """A 10 % slope up to the east through the SITL's home at 400 m, in UTM 32N (1 km square, 10 m posts)."""
    import rasterio
    from pyproj import Transformer
    from rasterio.transform import from_origin

    x0, y0 = Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True).transform(frame.lon0, frame.lat0)
    cols, _ = np.meshgrid(np.arange(100), np.arange(100))
    z = (HOME_AMSL + 0.1 * ((x0 - 500 + (cols + 0.5) * 10) - x0)).astype(np.float32)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=100,
        height=100,
        count=1,
        dtype="float32",
        crs="EPSG:32632",
        transform=from_origin(x0 - 500, y0 + 500, 10, 10),
    ) as out:
        out.write(z, 1)
    return path


@pytest.mark.parametrize("alt_frame", ["relative", "amsl"])
@pytest.mark.parametrize("kind", KINDS)
def test_a_hilly_plan_flies_at_the_planned_altitudes_in_both_frames(
    kind: str, alt_frame: str, example_city: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The terrain issue: over a DEM, the altitudes the vehicle reports as it passes each waypoint
    are within 1 m of the mission's, in the frame that carried them: above home (relative_alt) or
    above sea level (GLOBAL_POSITION_INT.alt). In the amsl frame the mission follows the vehicle's
    home altitude as read at upload; PX4 sets its home again when it arms, and its simulated
    barometer drifts, so above home the two can differ by a metre while amsl holds."""
    frame = _example_frame(example_city)
    dem = _slope_dem(frame, tmp_path / "slope.tif")
    with sitl_at(kind, frame.lat0, frame.lon0) as sitl:
        doc = upload(sitl, ["--geojson", str(example_city), "--dem", str(dem), "--alt-frame", alt_frame], capsys)
        assert doc["frame"]["ground"].startswith("ground from")
        with Pilot(sitl.url, kind) as pilot:
            flight = pilot.fly_mission()
    origin = doc["frame"]["origin"]
    track = track_enu(flight.track, origin["lat"], origin["lon"], alt="amsl" if alt_frame == "amsl" else "rel")
    items = [it for it in doc["mission"]["items"] if it["command"] == 16]  # NAV_WAYPOINT, one per waypoint after home
    assert len(items) == len(doc["waypoints"]) - 1
    gaps = []
    for w, it in zip(doc["waypoints"][1:-1], items[:-1], strict=True):  # the landing is flown by other rules
        nearest = track[np.argmin(np.linalg.norm(track[:, :2] - [w["e"], w["n"]], axis=1))]
        gaps.append(round(float(abs(nearest[2] - it["z"])), 2))
    print(f"[real-sitl] {kind} DEM plan, {alt_frame}: altitude gaps at the waypoints {gaps} m")
    assert max(gaps) <= 1.0, gaps
    judge(example_city, doc, flight, kind, f"DEM plan ({alt_frame})")


@pytest.mark.parametrize("kind", KINDS)
def test_connect_reads_home_plans_from_it_uploads_and_downloads(kind: str, example_city: Path) -> None:
    frame = _example_frame(example_city)
    with sitl_at(kind, frame.lat0, frame.lon0) as sitl, missionplan.connect(sitl.url, connect_timeout=30) as vehicle:
        home = vehicle.home
        e, n, _ = frame.to_enu(np.array([[home.lat, home.lon, 0.0]]))[0]
        assert math.hypot(e, n) < 2.0, f"home {e:.2f} m east, {n:.2f} m north of where the SITL started (GPS noise)"
        assert vehicle.autopilot == kind
        result = missionplan.plan(example_city, home)
        report = vehicle.upload(result)
        held = vehicle.download()
    assert report.verified, report.mismatches
    assert len(held) == report.items_sent, "the download gives back every item sent"
    goal = result.waypoints_lla[-1]
    assert held[-1].command == 21 and abs(held[-1].x / 1e7 - goal[0]) < 1e-6 and abs(held[-1].y / 1e7 - goal[1]) < 1e-6


def test_the_mavproxy_module_plans_uploads_and_the_mission_flies_on_real_ardupilot(
    example_city: Path, tmp_path: Path
) -> None:
    """``module load missionplan`` in a real MAVProxy on real ArduCopter; the pilot flies through MAVProxy's output."""
    pytest.importorskip("MAVProxy", reason="MAVProxy is in the test extras: pip install -e '.[test]'")
    frame = _example_frame(example_city)
    goal = (47.3761984, 8.5410379)  # the example city's goal
    out = tmp_path / "out.json"
    port = free_udp_port()
    commands = [
        "module load missionplan",
        f"missionplan city {example_city}",
        f"missionplan goal {goal[0]} {goal[1]} 12",
        "missionplan plan",
        "missionplan upload",
        f"missionplan save {out}",
    ]
    with sitl_at("ardupilot", frame.lat0, frame.lon0) as sitl:
        mavproxy = Mavproxy(sitl.url, commands, tmp_path, outputs=(f"udp:127.0.0.1:{port}",))
        try:
            saved = mavproxy.wait_for(out.exists)
            assert saved and "Traceback" not in mavproxy.output, mavproxy.output[-2000:]
            doc = check_written(out)  # MAVProxy's own process: checked here
            assert doc["upload"]["verified"] and doc["upload"]["backend"] == "mavproxy"
            with Pilot(f"udpin:127.0.0.1:{port}", "ardupilot") as pilot:
                flight = pilot.fly_mission()
        finally:
            mavproxy.stop()
    judge(example_city, doc, flight, "ardupilot", "MAVProxy module's mission")
    landed_at(flight, doc)


# ---- the emulator against the real autopilot ---------------------------------------------

# (plan overrides, upload options): the same plan goes to both vehicles, whatever home their GPS reports
DIFFERENTIAL_CASES: list[tuple[dict[str, Any], dict[str, Any]]] = [
    ({}, {}),
    ({}, {"acceptance_radius": 2.5, "speed": 9.0}),
    ({}, {"end": "rtl-direct", "force": True}),
    ({"return_home": True, "max_range": 400.0}, {"alt_frame": "amsl", "end": "home"}),
]


@pytest.mark.parametrize("kind", KINDS)
def test_the_emulator_stores_and_reports_what_the_real_autopilot_does(kind: str, example_city: Path) -> None:
    """The same uploads to the real autopilot and to the emulator read back item for item the
    same, and every parameter the emulator models reads the same on both."""
    frame = _example_frame(example_city)
    port = free_udp_port()
    disagreements = []
    with (
        sitl_at(kind, frame.lat0, frame.lon0) as sitl,
        VehicleEmulator(f"udpout:127.0.0.1:{port}", kind, (frame.lat0, frame.lon0, HOME_AMSL)) as emulator,
    ):
        emulator.params.update(sitl_parameter_file(kind, emulator.params))
        emulator_url = f"udpin:127.0.0.1:{port}"
        for overrides, options in DIFFERENTIAL_CASES:
            result = missionplan.plan(example_city, **overrides)
            case = f"{overrides or ''}{options or 'plain'}"
            held, home_amsl = {}, {}
            for name, url in (("real", sitl.url), ("emulator", emulator_url)):
                with missionplan.connect(url, connect_timeout=30) as vehicle:
                    assert vehicle.upload(result, **options).verified
                    held[name] = vehicle.download()
                    home_amsl[name] = vehicle.home.alt_amsl
            real, emulated = held["real"], held["emulator"]
            if len(real) != len(emulated):
                disagreements.append(f"{case}: {len(real)} items held, the emulator {len(emulated)}")
            for a, b in zip(real, emulated, strict=False):
                if kind == "ardupilot" and a.seq == 0:
                    continue  # each vehicle's own home, where its GPS put it
                for f in ITEM_FIELDS:
                    x, y = getattr(a, f), getattr(b, f)
                    if f == "z" and a.frame == b.frame and a.frame in (0, 5) and a.command in (16, 21, 22):
                        # amsl altitudes follow each vehicle's home (ArduPilot gives frame 5 back as 0)
                        x, y = round(x - home_amsl["real"], 2), round(y - home_amsl["emulator"], 2)
                    if not (x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))):
                        disagreements.append(f"{case}: item {a.seq} {f}: real {x!r}, emulator {y!r}")
        with Pilot(sitl.url, kind) as real_pilot, Pilot(emulator_url, kind) as emulated_pilot:
            for name in PARAMETER_DEFAULTS[kind]:
                real_value, emulated_value = real_pilot.param(name), emulated_pilot.param(name)
                if not math.isclose(real_value, emulated_value, rel_tol=1e-6, abs_tol=1e-6):
                    disagreements.append(f"parameter {name}: real {real_value:g}, emulator {emulated_value:g}")
                real_type, emulated_type = real_pilot.param_types[name], emulated_pilot.param_types[name]
                if real_type != emulated_type:
                    disagreements.append(f"parameter {name}: type {real_type} real, {emulated_type} emulator")
    print(
        f"[real-sitl] {kind} emulator vs real: {len(DIFFERENTIAL_CASES)} uploads, {len(PARAMETER_DEFAULTS[kind])} "
        "parameters, "
        f"{len(disagreements)} disagreements"
    )
    assert not disagreements, "\n".join(disagreements)


def sitl_parameter_file(kind: str, modelled: dict[str, float]) -> dict[str, float]:
    """The values the SITL's own parameter file gives the parameters the emulator models: the
    real ArduCopter runs on the autotest's copter.parm (FENCE_RADIUS 150, not AC_Fence's 300),
    so the emulator gets the same configuration before the two are compared."""
    path = copter_defaults(_build(kind)) if kind == "ardupilot" else None
    if path is None:
        return {}
    values = {}
    for line in path.read_text().splitlines():
        words = line.split("#")[0].replace(",", " ").split()
        if len(words) >= 2 and words[0] in modelled:
            values[words[0]] = float(words[1])
    return values


CORNER_TOLERANCE_M = 1.5  # how far the emulator's stray from the legs may be from the real autopilot's


@pytest.mark.parametrize("kind", KINDS)
def test_the_emulator_cuts_the_corner_as_the_real_autopilot_does(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The 90° corner at radius 10 m and 12 m/s, flown by both: the largest stray from the planned
    legs agrees within ``CORNER_TOLERANCE_M``."""
    city = city_file(tmp_path, _wall_city())
    argv = ["--geojson", city, "--resolution", "0.5", "--acceptance-radius", "10", "--speed", "12"]
    if kind == "ardupilot":
        argv.append("--set-wp-radius")
    home = (WALL_FRAME.lat0, WALL_FRAME.lon0, HOME_AMSL)
    with sitl_at(kind, *home[:2]) as sitl:
        doc = upload(sitl, argv, capsys)
        with Pilot(sitl.url, kind) as pilot:
            flight = pilot.fly_mission()
    origin = doc["frame"]["origin"]
    real = stray(track_enu([s for s in flight.track if s.rel > 1.0], origin["lat"], origin["lon"]), route_enu(doc))
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", kind, home, speedup=10.0) as emulator:
        upload(_At(f"udpin:127.0.0.1:{port}"), argv, capsys)
        with Pilot(f"udpin:127.0.0.1:{port}", kind) as pilot:
            pilot.start_mission()
            pilot.wait_for(lambda: emulator.flight.active, 10.0, "the emulator's flight")
            pilot.wait_for(lambda: not emulator.flight.active, 120.0, "the emulator's landing")
        track = np.array([(e, n, u) for _, e, n, u in emulator.track])
    emulated = stray(track[track[:, 2] > 1.0], route_enu(doc))
    print(f"[real-sitl] {kind} corner at radius 10 m, 12 m/s: stray {real:.2f} m real, {emulated:.2f} m emulated")
    assert abs(real - emulated) <= CORNER_TOLERANCE_M, (real, emulated)


class _At:
    """Where ``upload`` sends: anything with a url."""

    def __init__(self, url: str) -> None:
        self.url = url


# ---- the launcher, with a stand-in binary ------------------------------------------------

FAKE_PX4 = """#!/bin/sh
# a stand-in for PX4's SITL binary: checks its ROMFS argument as px4 does, then exits
for arg; do last=$arg; done
if [ ! -f "$last/init.d-posix/rcS" ]; then
    echo "INFO  [px4] startup script: /bin/sh etc/init.d-posix/rcS 0"
    echo "ERROR [px4] Error opening startup file, does not exist: etc/init.d-posix/rcS"
    exit 255
fi
echo "INFO  [px4] args: $*"
echo "INFO  [px4] preloaded: $LD_PRELOAD"
echo "ERROR [px4] no simulator in this test"
exit 3
"""


def px4_build(root: Path, with_romfs: bool = True) -> Path:
    """A PX4 build's layout: build/px4_sitl_default/{bin/px4, etc/init.d-posix/rcS}."""
    build = root / "build" / "px4_sitl_default"
    (build / "bin").mkdir(parents=True)
    binary = build / "bin" / "px4"
    binary.write_text(FAKE_PX4)
    binary.chmod(binary.stat().st_mode | stat.S_IXUSR)
    if with_romfs:
        (build / "etc" / "init.d-posix").mkdir(parents=True)
        (build / "etc" / "init.d-posix" / "rcS").write_text("# rcS\n")
    return binary


def test_px4_is_given_its_romfs_directory_and_errors_say_what_ran_and_what_it_printed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(PX4_ROOTFS_ENV, raising=False)
    binary = px4_build(tmp_path)
    with pytest.raises(SitlError) as failure:
        start_px4(str(binary), (47.0, 8.0, 400.0))
    message = str(failure.value)
    romfs = str(binary.resolve().parent.parent / "etc")
    assert "exited with code 3" in message, "the ROMFS check passed: it got build/px4_sitl_default/etc"
    assert f"-d {romfs}" in message and str(binary) in message, "the error says what was run"
    assert message.rstrip().endswith("no simulator in this test"), "and ends with what it printed"
    assert f"args: -i 0 -d {romfs}" in message
    assert "missionplan-loopback-" in message, "it runs with the loopback shim preloaded"


def test_px4_romfs_missing_is_said_before_starting(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(PX4_ROOTFS_ENV, raising=False)
    binary = px4_build(tmp_path, with_romfs=False)
    with pytest.raises(SitlError, match=f"PX4 ROMFS not found.*{PX4_ROOTFS_ENV}"):
        start_px4(str(binary), (47.0, 8.0, 400.0))
    monkeypatch.setenv(PX4_ROOTFS_ENV, str(tmp_path / "elsewhere"))
    with pytest.raises(SitlError, match="elsewhere"):
        start_px4(str(binary), (47.0, 8.0, 400.0))


def test_the_old_argument_gets_px4s_complaint_into_the_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Given the build directory (the old launcher's argument), PX4 exits 255: the error quotes it."""
    binary = px4_build(tmp_path)
    monkeypatch.setattr("sitl.launch.px4_rootfs", lambda _binary: binary.parent.parent)
    with pytest.raises(SitlError) as failure:
        start_px4(str(binary), (47.0, 8.0, 400.0))
    assert "exited with code 255" in str(failure.value)
    assert "Error opening startup file, does not exist: etc/init.d-posix/rcS" in str(failure.value)


def test_builds_are_found_by_the_environment_else_at_the_conventional_root(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(PX4_ENV, str(tmp_path / "missing"))
    monkeypatch.setenv(ROOT_ENV, str(tmp_path / "root"))
    assert binary_from_env("px4") is None and find_build("px4") is None
    assert str(tmp_path / "root" / "px4/build/px4_sitl_default/bin/px4") in missing_build("px4")
    conventional = px4_build(tmp_path / "root" / "px4")
    assert find_build("px4") == str(conventional), "the conventional root, when the environment names nothing real"
    real = tmp_path / "px4"
    real.write_text("")
    monkeypatch.setenv(PX4_ENV, str(real))
    assert binary_from_env("px4") == str(real) and find_build("px4") == str(real), "the environment comes first"

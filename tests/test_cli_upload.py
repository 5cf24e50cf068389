"""missionplan --upload as a user runs it, against the emulator: plan, report, upload, verify."""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from geo import LocalFrame
from sitl import Faults, VehicleEmulator
from tests.conftest import free_udp_port
from tests.helpers import cli, cli_process


@functools.cache
def _start_of(city: Path) -> tuple[float, float]:
    doc = json.loads(cli("--geojson", str(city), "--json", "-").stdout)
    return doc["start"]["lat"], doc["start"]["lon"]


def example_start(example_city: Path) -> tuple[float, float]:
    """Where the command plans the example city from (asked of it once for the module)."""
    return _start_of(example_city)


def test_upload_to_the_bundled_emulator_both_dialects_and_back_ends(example_city: Path) -> None:
    for target, backend in (("sitl", "pymavlink"), ("sitl:ardupilot", "pymavlink"), ("sitl:px4", "mavsdk")):
        proc = cli_process("--geojson", str(example_city), "--algo", "astar", "--upload", target, "--backend", backend)
        assert proc.returncode == 0, proc.stderr
        report, _, upload = proc.stdout.partition("\nupload (")
        assert "constraints: OK" in report, "metrics and constraints are printed before the upload"
        assert "read back and compared: the vehicle holds exactly the" in upload
        assert "Traceback" not in proc.stderr


def test_infeasible_mission_is_not_uploaded_unless_forced(example_city: Path, tmp_path: Path) -> None:
    doc = json.loads(cli("--geojson", str(example_city), "--json", "-").stdout)
    tight = str(doc["metrics"]["path_length_m"] - 1)
    proc = cli("--geojson", str(example_city), "--max-range", tight, "--upload", "sitl")
    assert proc.returncode == 4
    assert "not uploaded" in proc.stderr and "--force" in proc.stderr
    assert "\nupload (" not in proc.stdout
    forced = cli("--geojson", str(example_city), "--max-range", tight, "--upload", "sitl", "--force")
    assert forced.returncode == 4, "still infeasible, though uploaded"
    assert "holds exactly" in forced.stdout and "--force" in forced.stderr


def test_no_vehicle_exits_5(example_city: Path) -> None:
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    proc = cli("--geojson", str(example_city), "--upload", url, "--connect-timeout", "1")
    assert proc.returncode == 5
    assert "no vehicle heartbeat" in proc.stderr and "Traceback" not in proc.stderr
    lat, lon = example_start(example_city)  # with a start the link is opened after planning
    late = cli("--geojson", str(example_city), "--start", f"{lat},{lon},12", "--upload", url, "--connect-timeout", "1")
    assert late.returncode == 5 and "constraints: OK" in late.stdout
    assert "no vehicle heartbeat" in late.stderr and "Traceback" not in late.stderr


def test_json_stdout_stays_json_while_a_tcp_link_retries(example_city: Path) -> None:
    """Found on real ArduCopter (TCP 5760 accepts a moment after it opens): pymavlink prints its
    retries ("Connection refused sleeping") to stdout, where the --json - document goes."""
    url = f"tcp:127.0.0.1:{free_udp_port()}"  # nothing listens there
    proc = cli("--geojson", str(example_city), "--upload", url, "--connect-timeout", "1", "--json", "-")
    assert proc.returncode == 5
    doc = json.loads(proc.stdout)  # the whole of stdout is the document
    assert "upload" not in doc and "Connection refused" in proc.stderr


def test_home_is_taken_from_the_vehicle(example_city: Path) -> None:
    lat, lon = example_start(example_city)
    home_lon, home_lat = LocalFrame(lat, lon).en_to_lonlat(4.0, 0.0)  # 4 m east, along the street
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "px4", (float(home_lat), float(home_lon), 420.0)):
        proc = cli("--geojson", str(example_city), "--upload", f"udpin:127.0.0.1:{port}", "--json", "-")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert (
        abs(doc["start"]["lat"] - home_lat) <= 1e-7 and abs(doc["start"]["lon"] - home_lon) <= 1e-7
    )  # HOME_POSITION is in 1e-7 deg
    assert doc["start"]["alt"] == 12.0, "the start altitude still comes from the file's start point"
    assert doc["upload"]["verified"] is True and doc["upload"]["autopilot"] == "PX4"


def test_failed_upload_exits_6_says_what_the_vehicle_holds_and_keeps_the_plan(example_city: Path) -> None:
    lat, lon = example_start(example_city)
    port = free_udp_port()
    faults = Faults(reject_seq=3, reject_result=3)  # MAV_MISSION_UNSUPPORTED at item 3
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "ardupilot", (lat, lon, 420.0), faults=faults):
        proc = cli("--geojson", str(example_city), "--upload", f"udpin:127.0.0.1:{port}", "--json", "-")
    assert proc.returncode == 6
    assert "MAV_MISSION_UNSUPPORTED" in proc.stderr and "The vehicle now holds" in proc.stderr
    assert "Traceback" not in proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["upload"]["verified"] is False and doc["upload"]["vehicle_holds"]
    assert doc["waypoints"] and doc["mission"]["items"], "the planned mission is never lost"


def test_an_upload_ended_in_error_that_the_read_back_shows_complete_is_verified(example_city: Path) -> None:
    """Real PX4 SIH once answered the last item of its first upload after boot with MAV_MISSION_ERROR,
    yet held the whole mission: the read-back is the proof, so the upload verifies and says so."""
    lat, lon = example_start(example_city)
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "px4", (lat, lon, 420.0), faults=Faults(error_after_storing=True)):
        proc = cli("--geojson", str(example_city), "--upload", f"udpin:127.0.0.1:{port}", "--json", "-")
    assert proc.returncode == 0, proc.stderr
    upload = json.loads(proc.stdout)["upload"]
    assert upload["verified"] and not upload["accepted"]
    assert any("yet holds exactly the mission sent" in note for note in upload["notes"])


def test_mission_files_without_a_vehicle(example_city: Path, tmp_path: Path) -> None:
    plan, wpl = tmp_path / "m.plan", tmp_path / "m.waypoints"
    proc = cli("--geojson", str(example_city), "--plan-out", str(plan), "--waypoints-out", str(wpl), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(plan.read_text())["fileType"] == "Plan"
    assert wpl.read_text().startswith("QGC WPL 110\n")


@contextmanager
def emulator_at_start(example_city: Path, dialect: str) -> Iterator[tuple[VehicleEmulator, str]]:
    """One emulated vehicle at the example city's start, for several runs of the command."""
    lat, lon = example_start(example_city)
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, (lat, lon, 420.0)) as emulator:
        yield emulator, f"udpin:127.0.0.1:{port}"


ISSUE_SEQUENCE = [  # the issue's eight consecutive uploads, in its order
    [],
    ["--acceptance-radius", "2.5"],
    ["--end", "rtl-direct", "--force"],
    [],
    ["--speed", "9"],
    ["--end", "home"],
    ["--acceptance-radius", "2.5"],
    ["--backend", "mavsdk", "--speed", "8"],
]


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_the_issues_eight_uploads_verify_one_after_another_on_one_vehicle(example_city: Path, dialect: str) -> None:
    docs = []
    with emulator_at_start(example_city, dialect) as (emulator, url):
        for options in ISSUE_SEQUENCE:
            # --max-range: the way home (--end home) doubles the route past the 200 m default
            proc = cli("--geojson", str(example_city), "--upload", url, "--max-range", "1000", *options, "--json", "-")
            assert proc.returncode == 0, (options, proc.stderr)
            docs.append(json.loads(proc.stdout))
        speed = [it for it in emulator.mission if it.command == 178]
    assert [d["upload"]["verified"] for d in docs] == [True] * 8
    assert [d["upload"]["backend"] for d in docs][-1] == "mavsdk"
    assert speed and speed[0].param2 == 8.0, "the last upload (MAVSDK, --speed 8) is what the vehicle holds"
    radius_warnings = [any("WPNAV_RADIUS" in w for w in d["upload"]["warnings"]) for d in docs]
    expected = [options[:1] == ["--acceptance-radius"] and dialect == "ardupilot" for options in ISSUE_SEQUENCE]
    assert radius_warnings == expected, "ArduCopter's ignored radius is said, and only then"


def test_warnings_are_printed_before_the_upload_but_not_under_quiet_or_json_stdout(example_city: Path) -> None:
    with emulator_at_start(example_city, "ardupilot") as (_, url):
        shown = cli("--geojson", str(example_city), "--upload", url, "--acceptance-radius", "2.5")
        quiet = cli("--geojson", str(example_city), "--upload", url, "--acceptance-radius", "2.5", "--quiet")
        as_json = cli("--geojson", str(example_city), "--upload", url, "--acceptance-radius", "2.5", "--json", "-")
    assert shown.returncode == quiet.returncode == as_json.returncode == 0
    assert "missionplan: warning: --acceptance-radius 2.5: ArduPilot Copter does not store" in shown.stderr
    assert "warning" not in quiet.stderr and "warning" not in as_json.stderr
    assert any("WPNAV_RADIUS" in w for w in json.loads(as_json.stdout)["upload"]["warnings"])


@pytest.mark.parametrize(
    ("dialect", "name", "value"), [("ardupilot", "WPNAV_RADIUS", 250.0), ("px4", "NAV_ACC_RAD", 2.5)]
)
def test_set_wp_radius_sets_the_vehicles_parameter_and_reads_it_back(
    example_city: Path, dialect: str, name: str, value: float
) -> None:
    with emulator_at_start(example_city, dialect) as (emulator, url):
        proc = cli("--geojson", str(example_city), "--upload", url, "--acceptance-radius", "2.5", "--set-wp-radius")
        assert emulator.params[name] == value
        alone = cli("--geojson", str(example_city), "--upload", url, "--set-wp-radius")
    assert proc.returncode == 0, proc.stderr
    assert f"set {name} to {value:g} (read back)" in proc.stdout and "holds exactly" in proc.stdout
    assert alone.returncode == 2 and "--set-wp-radius needs --acceptance-radius" in alone.stderr
    offline = cli("--geojson", str(example_city), "--acceptance-radius", "2.5", "--set-wp-radius")
    assert offline.returncode == 2 and "--set-wp-radius needs --upload" in offline.stderr, "never silently ignored"


def test_a_wide_acceptance_radius_stops_the_vehicle_at_the_corners_it_would_cut(example_city: Path) -> None:
    def corners(radius: str) -> tuple[dict, list[int], str]:
        proc = cli("--geojson", str(example_city), "--upload", "sitl", "--acceptance-radius", radius, "--json", "-")
        assert proc.returncode == 0, proc.stderr
        doc = json.loads(proc.stdout)
        held = [it["seq"] for it in doc["mission"]["items"] if it["command"] == 16 and it["param1"] > 0]
        return doc["corners"], held, proc.stdout

    narrow, held, _ = corners("1")
    assert narrow["radius_m"] == 1.0 and narrow["stops"] == [] and held == []
    wide, held, _ = corners("10")
    assert wide["radius_m"] == 10.0 and "--acceptance-radius" in wide["radius_source"]
    assert wide["stops"] and held == wide["stops"], "a 1 s hold at each corner it must not cut (item k = waypoint k)"
    assert wide["smallest_corner_clearance_m"] >= wide["needed_m"]
    text = cli("--geojson", str(example_city), "--upload", "sitl", "--acceptance-radius", "10")
    assert text.returncode == 0 and "it stops there (1 s hold)" in text.stdout

"""The missionplan command as a user runs it: reports, JSON, exit codes, and no tracebacks."""

import itertools
import json
import math
import subprocess
from pathlib import Path

import pytest

# cli runs the command in this interpreter; run, in a fresh one, is kept for the smoke tests that need that
from tests.helpers import city_file, cli, cli_process, collection, feature, square

LON, LAT = 8.54, 47.37


def assert_clean_error(proc: subprocess.CompletedProcess[str], code: int, message: str) -> None:
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith("missionplan: error:") or "error:" in proc.stderr
    assert message in proc.stderr, proc.stderr


def test_help_in_a_fresh_interpreter() -> None:
    """The installed entry point starts, parses and exits cleanly (the in-process calls skip that part)."""
    proc = cli_process("--help")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: missionplan") and "--geojson" in proc.stdout and proc.stderr == ""


def test_report_and_json_file(example_city: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    proc = cli("--geojson", str(example_city), "--algo", "astar", "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "constraints: OK" in proc.stdout and "min clearance" in proc.stdout
    doc = json.loads(out.read_text())
    assert set(doc) >= {"algorithm", "params", "frame", "start", "goal", "metrics", "constraints", "waypoints"}
    assert set(doc["metrics"]) == {
        "path_length_m",
        "turn_sum_rad",
        "turn_count",
        "min_interior_angle_deg",
        "planning_time_s",
        "min_clearance_m",
        "waypoint_count",
        "max_altitude_m",
    }
    assert doc["constraints"] == {"ok": True, "violations": []}
    assert set(doc["frame"]["origin"]) == {"lat", "lon"}
    assert len(doc["waypoints"]) == doc["metrics"]["waypoint_count"]
    assert set(doc["waypoints"][0]) == {"lat", "lon", "alt", "e", "n", "u", "amsl", "agl"}
    assert doc["waypoints"][0]["amsl"] is None and doc["waypoints"][0]["agl"] == doc["waypoints"][0]["alt"]
    assert doc["waypoints"][0]["e"] == 0 and doc["waypoints"][0]["lat"] == doc["frame"]["origin"]["lat"]


def test_json_to_stdout_is_only_json_and_quiet_is_silent(example_city: Path) -> None:
    proc = cli_process("--geojson", str(example_city), "--json", "-")
    assert proc.returncode == 0
    assert json.loads(proc.stdout)["metrics"]["min_clearance_m"] >= 1.0
    assert proc.stderr == ""
    quiet = cli_process("--geojson", str(example_city), "--quiet")
    assert (quiet.returncode, quiet.stdout, quiet.stderr) == (0, "", "")


def test_start_and_goal_options_override_the_file(example_city: Path) -> None:
    doc = json.loads(cli("--geojson", str(example_city), "--json", "-").stdout)
    s, g = doc["start"], doc["goal"]
    proc = cli(
        "--geojson",
        str(example_city),
        "--start",
        f"{g['lat']},{g['lon']},15",
        "--goal",
        f"{s['lat']},{s['lon']}",
        "--json",
        "-",
    )
    back = json.loads(proc.stdout)
    assert proc.returncode == 0
    assert back["start"]["lat"] == pytest.approx(g["lat"]) and back["start"]["alt"] == 15
    assert back["goal"]["alt"] == 10  # the default altitude for a point given without one


@pytest.fixture
def courtyard(tmp_path: Path) -> str:
    """A 200 m tower block around a courtyard (the goal), taller than the 120 m ceiling."""
    outer = square(LON, LAT, 0.001)
    hole = square(LON + 0.0003, LAT + 0.0003, 0.0004)[::-1]
    return city_file(
        tmp_path,
        collection(
            feature({"type": "Polygon", "coordinates": [outer, hole]}, height=200),
            feature({"type": "Point", "coordinates": [LON - 0.0003, LAT - 0.0003]}, role="start"),
            feature({"type": "Point", "coordinates": [LON + 0.0005, LAT + 0.0005]}, role="goal", alt=20),
        ),
    )


def test_no_path_exits_3(courtyard: str) -> None:
    assert_clean_error(cli("--geojson", courtyard), 3, "no path")


def test_start_inside_a_building(courtyard: str) -> None:
    inside = f"{LAT + 0.0001},{LON + 0.0001},20"
    assert_clean_error(cli("--geojson", courtyard, "--start", inside), 2, "start is inside building #0")


def test_start_too_close_to_a_building(courtyard: str) -> None:
    near = f"{LAT + 0.0005},{LON - 0.000005},20"  # about 0.4 m west of the west wall
    assert_clean_error(cli("--geojson", courtyard, "--start", near), 2, "closer than the 1 m safety distance")


def test_goal_off_the_map(courtyard: str) -> None:
    far = f"{LAT + 0.01},{LON},20"
    assert_clean_error(cli("--geojson", courtyard, "--goal", far), 2, "goal is off the map")


def test_goal_above_the_ceiling_and_below_the_minimum(courtyard: str) -> None:
    high = f"{LAT + 0.0005},{LON + 0.0005},150"
    assert_clean_error(cli("--geojson", courtyard, "--goal", high), 2, "above the 120 m ceiling")
    low = f"{LAT - 0.0002},{LON - 0.0002},1"
    assert_clean_error(cli("--geojson", courtyard, "--start", low), 2, "below the 2 m minimum")


def test_infeasible_mission_exits_4_and_still_writes_the_plan(example_city: Path, tmp_path: Path) -> None:
    doc = json.loads(cli("--geojson", str(example_city), "--json", "-").stdout)
    length = doc["metrics"]["path_length_m"]
    out = tmp_path / "plan.json"
    proc = cli("--geojson", str(example_city), "--max-range", str(length - 1), "--json", str(out))
    assert proc.returncode == 4
    assert "VIOLATED" in proc.stdout and "flight range" in proc.stdout
    saved = json.loads(out.read_text())
    assert saved["constraints"]["ok"] is False and saved["waypoints"]
    assert_clean_error(cli("--geojson", str(example_city), "--max-range", "50"), 4, "beyond the 50 m flight range")


def test_a_round_trip_over_range_says_the_flight_there_and_back_is_too_long(example_city: Path, tmp_path: Path) -> None:
    # the map and the report draw the way there; the range counts the way back as well
    out = tmp_path / "plan.json"
    proc = cli_process("--geojson", str(example_city), "--end", "home", "--json", str(out))
    assert proc.returncode == 4, proc.stderr
    doc = json.loads(out.read_text())
    total = doc["metrics"]["path_length_m"]
    there = doc["waypoints"][: doc["stops"][0] + 1]
    way_there = sum(math.dist((a["e"], a["n"], a["u"]), (b["e"], b["n"], b["u"])) for a, b in itertools.pairwise(there))
    assert way_there < 200 < total and total == pytest.approx(2 * way_there, rel=0.05)
    said = f"range: the flight, there and back, is {total:.1f} m, over the 200 m flight range"
    assert said in proc.stdout and doc["constraints"]["violations"] == [said]
    assert "the path is" not in proc.stdout
    fits = cli_process("--geojson", str(example_city), "--end", "home", "--max-range", "400")
    assert fits.returncode == 0, fits.stdout + fits.stderr
    assert "constraints: OK" in fits.stdout and "there and back" not in fits.stdout


def test_no_end_points_anywhere(tmp_path: Path) -> None:
    path = city_file(tmp_path, collection(feature({"type": "Polygon", "coordinates": [square(LON, LAT)]}, height=5)))
    assert_clean_error(cli("--geojson", path), 2, "no start: give --start")


@pytest.mark.parametrize(
    ("content", "message"),
    [("{not json", "not valid JSON"), ('{"type": "FeatureCollection", "features": []}', "no features")],
)
def test_bad_files_exit_2(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad.geojson"
    path.write_text(content)
    assert_clean_error(cli_process("--geojson", str(path)), 2, message)


def test_truncated_boston_and_missing_file(boston_truncated: Path, tmp_path: Path) -> None:
    assert_clean_error(cli("--geojson", str(boston_truncated)), 2, "line 920, column 1")
    assert_clean_error(cli("--geojson", str(tmp_path / "missing.json")), 2, "cannot read")


def test_bad_options_exit_2(example_city: Path) -> None:
    assert_clean_error(cli("--geojson", str(example_city), "--start", "north"), 2, "not LAT,LON")
    assert_clean_error(cli("--geojson", str(example_city), "--resolution", "-1"), 2, "non-negative")
    assert_clean_error(
        cli("--geojson", str(example_city), "--min-alt", "50", "--max-alt", "40"), 2, "below max altitude"
    )


def test_json_error_document_for_scripts(courtyard: str) -> None:
    proc = cli("--geojson", courtyard, "--json", "-")
    assert proc.returncode == 3
    # the document carries the same one-line message the user sees on stderr
    message = proc.stderr.strip().removeprefix("missionplan: error: ")
    assert message.startswith("no path") and "\n" not in message, proc.stderr
    assert json.loads(proc.stdout) == {"error": message, "exit_code": 3, "kind": "NoPath"}


def test_city_command_writes_a_plannable_city(tmp_path: Path) -> None:
    out = tmp_path / "gen.geojson"
    proc = cli(
        "city", "-o", str(out), "--size", "300", "300", "--seed", "4", "--start", "60", "60", "--goal", "180", "150"
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    points = {
        f["properties"].get("role"): f["geometry"]["coordinates"]
        for f in doc["features"]
        if f["geometry"]["type"] == "Point"
    }
    assert list(points) == ["start", "goal"]
    planned = cli("--geojson", str(out), "--json", "-")
    assert planned.returncode == 0, planned.stderr  # a path found, and it meets every constraint
    plan = json.loads(planned.stdout)
    assert plan["constraints"] == {"ok": True, "violations": []}
    for role in ("start", "goal"):  # between the city's own end points
        assert [plan[role]["lon"], plan[role]["lat"]] == pytest.approx(points[role], abs=1e-7)

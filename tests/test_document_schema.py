"""The ``--json`` document and its schema (missionplan/document/plan-document.schema.json).

Every document the suite writes is checked by conftest's autouse fixture (and ``helpers.run``);
here a broad set of options makes one of each kind, each is checked again on its own, together
they must use every top-level key the schema documents (no key documented that nothing writes),
and the schema must refuse what it does not describe. docs/json.md's key table is generated from
the schema (tools/schema_table.py) and must be the generated one.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import re
from pathlib import Path
from typing import Any

import pytest

from missionplan.document import jsonio
from missionplan.planners import OPTIONS
from sitl import Faults, VehicleEmulator
from tests.conftest import EXAMPLE, ROOT, free_udp_port
from tests.document_schema import SCHEMA, check_document, check_written, problems
from tests.helpers import cli, collection, feature, square
from tests.test_airspace import circle_zone, zone_file
from tests.test_deconflict import reservation
from tests.test_fleet import CROSSING, write_requests
from tests.test_terrain import HILL, OPEN, write_dem

START, GOAL = (47.3754249, 8.5395284), (47.3761984, 8.5410379)  # the example city's end points
PLAN_KEYS = SCHEMA["$defs"]["plan"]["properties"]


def _json(*args: str, code: int | tuple[int, ...] = 0) -> dict[str, Any]:
    proc = cli(*args, "--json", "-")
    assert proc.returncode in ((code,) if isinstance(code, int) else code), proc.stderr[-800:]
    doc: dict[str, Any] = json.loads(proc.stdout)
    return doc


def _odd_city(tmp_path: Path) -> str:
    """A city whose input report has something in each list: a height that cannot be read, a
    multi-valued tag, a repaired ring, a line (skipped) and a GeometryCollection's point."""
    lon, lat = START[1], START[0]
    bowtie = [
        [lon + 0.0010, lat + 0.0003],
        [lon + 0.0012, lat + 0.0005],
        [lon + 0.0012, lat + 0.0003],
        [lon + 0.0010, lat + 0.0005],
        [lon + 0.0010, lat + 0.0003],
    ]
    collected = {
        "type": "GeometryCollection",
        "geometries": [
            {"type": "Polygon", "coordinates": [square(lon - 0.0006, lat + 0.0006)]},
            {"type": "Point", "coordinates": [lon, lat]},
        ],
    }
    features = [
        feature({"type": "Polygon", "coordinates": [square(lon + 0.0004, lat + 0.0002)]}, height="tall"),
        feature({"type": "Polygon", "coordinates": [square(lon + 0.0008, lat - 0.0004)]}, **{"building:levels": "2;4"}),
        feature({"type": "Polygon", "coordinates": [bowtie]}, height=8),
        feature({"type": "LineString", "coordinates": [[lon, lat + 0.001], [lon + 0.001, lat + 0.001]]}),
        feature(collected, height=12),
        feature({"type": "Point", "coordinates": [lon, lat]}, role="start", alt=12),
        feature({"type": "Point", "coordinates": [GOAL[1], GOAL[0]]}, role="goal", alt=12),
    ]
    path = tmp_path / "odd.geojson"
    path.write_text(json.dumps(collection(*features)))
    return str(path)


@pytest.fixture(scope="module")
def documents(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """One document for each kind of run, by name."""
    tmp = tmp_path_factory.mktemp("documents")
    city = str(EXAMPLE)
    docs: dict[str, dict[str, Any]] = {}
    docs["plain"] = _json("--geojson", city)
    docs["round trip"] = _json("--geojson", city, "--end", "home", "--max-range", "400")
    docs["fence and files"] = _json(
        "--geojson",
        city,
        "--fence",
        "corridor",
        "--volumes-out",
        str(tmp / "v.geojson"),
        "--plan-out",
        str(tmp / "m.plan"),
    )
    vehicle = ["--upload", "sitl", "--rtl-alt", "5", "--set-rtl-alt", "--acceptance-radius", "2.5", "--set-wp-radius"]
    docs["upload"] = _json("--geojson", city, *vehicle, "--fence", "corridor", "--fence-enable")
    docs["rrtstar"] = _json("--geojson", city, "--algo", "rrtstar", "--seed", "1", "--time-budget", "0.3")
    docs["pso"] = _json("--geojson", city, "--algo", "pso", "--seed", "1", "--iterations", "30", "--particles", "40")
    dem = write_dem(tmp / "hill.tif", HILL)
    hill = tmp / "hill.geojson"
    hill.write_text(json.dumps(OPEN))
    docs["dem"] = _json(
        "--geojson",
        str(hill),
        "--dem",
        str(dem),
        "--max-range",
        "1000",
        "--alt-frame",
        "amsl",
        "--plan-out",
        str(tmp / "hill.plan"),
    )
    # a prohibited zone on the route and one beside it: planned round, fenced with the corridor
    across = circle_zone("ACROSS", 47.3758, 8.54029, 8.0)
    beside = circle_zone("BESIDE", 47.3753, 8.5410, 10.0, restriction="REQ_AUTHORISATION")
    zones = zone_file(tmp, across, beside, {"identifier": "BROKEN", "restriction": "PROHIBITED", "geometry": []})
    fence_args = ("--fence", "zones", "--fence", "corridor", "--plan-out", str(tmp / "zones.plan"))
    docs["airspace"] = _json("--geojson", city, "--airspace", zones, *fence_args)
    docs["odd input"] = _json("--geojson", _odd_city(tmp))
    docs["bad input"] = _json("--geojson", str(tmp / "missing.geojson"), code=2)
    tight = str(docs["plain"]["metrics"]["path_length_m"] - 1)  # the straight line fits, the path does not
    docs["infeasible"] = _json("--geojson", city, "--max-range", tight, code=4)
    port = free_udp_port()
    faults = Faults(reject_seq=3, reject_result=3)  # MAV_MISSION_UNSUPPORTED at item 3
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", "ardupilot", (*START, 420.0), faults=faults):
        docs["failed upload"] = _json("--geojson", city, "--upload", f"udpin:127.0.0.1:{port}", code=6)
    requests = tmp / "requests.csv"
    requests.write_text(
        "id,start,goal\n"
        f'near,"{START[0]},{START[1]},12","{GOAL[0]},{GOAL[1]},12"\n'
        f'far,"{START[0]},{START[1]},12","{START[0] + 0.01},{START[1]},12"\n'
    )
    batch = cli("batch", "--geojson", city, "--requests", str(requests), "--out", str(tmp / "batch"), "--workers", "1")
    assert batch.returncode == 4, batch.stderr[-800:]
    lines = {line["id"]: line for line in check_written(tmp / "batch" / "results.jsonl")}
    docs["batch line"], docs["batch error line"] = lines["near"], lines["far"]
    # --deconflict: the crossing (one waits), and a mission another operator's reservation refuses
    crossing = write_requests(tmp / "crossing.jsonl", CROSSING)
    common = ["--geojson", city, "--workers", "1", "--depart", "2027-03-01T10:00:00Z", "--deconflict"]
    assert cli("batch", *common, "--requests", crossing, "--out", str(tmp / "deconflicted")).returncode == 0
    docs["deconflicted line"] = check_written(tmp / "deconflicted" / "results.jsonl")[1]
    shut = [{**CROSSING[0], "depart_before": "2027-03-01T10:05:00Z"}]
    blocked = ["--requests", write_requests(tmp / "shut.jsonl", shut), "--out", str(tmp / "refused")]
    assert cli("batch", *common, *blocked, "--intents", str(reservation(tmp / "theirs.json"))).returncode == 4
    docs["refused line"] = check_written(tmp / "refused" / "results.jsonl")[0]
    return docs


def test_each_kind_of_document_matches_the_schema_and_has_its_steps(documents: dict[str, dict[str, Any]]) -> None:
    for name, doc in documents.items():
        check_document(doc, name)
    assert documents["round trip"]["stops"], "a round trip holds at the goal"
    assert {"corners", "mission", "fence"} <= set(documents["fence and files"])
    zoned = documents["airspace"]
    assert {z["identifier"]: z["status"] for z in zoned["airspace"]["zones"]} == {
        "ACROSS": "avoided",
        "BESIDE": "avoided",
    }
    assert zoned["airspace"]["malformed"] and zoned["zone_fence"]["exclusions"] and zoned["fence"]["polygon"]
    uploaded = documents["upload"]
    assert uploaded["upload"]["verified"] and uploaded["fence_upload"]["verified"]
    assert uploaded["failsafe_rtl"]["set_to_m"] >= 5 and uploaded["wp_radius"]["set_to_m"] == 2.5
    assert uploaded["fence_params"], "--fence-enable records the parameters it set"
    assert documents["dem"]["clearance"]["ground_m"] is not None and documents["dem"]["waypoints"][0]["amsl"]
    report = documents["odd input"]["input"]
    for key in ("height_unreadable", "repaired", "ignored_members", "multi_valued_examples"):
        assert report[key], (key, report)
    assert report["skipped_non_polygon"] == 1
    assert documents["bad input"]["kind"] == "BadInput"
    assert documents["batch error line"]["exit_code"] == 2, "the far goal is off the data: bad input"
    assert not documents["infeasible"]["constraints"]["ok"]
    assert documents["failed upload"]["upload"]["verified"] is False
    assert documents["batch line"]["id"] == "near" and "failsafe_rtl" not in documents["batch line"]
    assert documents["deconflicted line"]["deconfliction"]["resolution"] == "delay"
    assert documents["refused line"]["conflicted_with"] == ["op-x"]


def test_the_documents_use_every_top_level_key_the_schema_documents(documents: dict[str, dict[str, Any]]) -> None:
    used = {key for doc in documents.values() for key in doc}
    error_keys = set(SCHEMA["$defs"]["error"]["properties"])
    assert set(PLAN_KEYS) | error_keys == used, "a key documented that nothing writes, or the other way"


def _valid_plan(documents: dict[str, dict[str, Any]]) -> dict[str, Any]:
    return copy.deepcopy(documents["upload"])


@pytest.mark.parametrize(
    ("change", "where"),
    [
        (lambda d: d.update(surprise=1), "(root)"),
        (lambda d: d["clearance"].update(extra_m=1.0), "clearance"),
        (lambda d: d["failsafe_rtl"].update(guess=True), "failsafe_rtl"),
        (lambda d: d["upload"].update(speed=3), "upload"),
        (lambda d: d["waypoints"][1].update(yaw=0), "waypoints/1"),
        (lambda d: d["mission"]["items"][0].update(lat=47.0), "mission/items/0"),
        (lambda d: d["input"]["height_sources"].update(guessed=1), "input/height_sources"),
        (lambda d: d["planner"].update(restarts=2), "planner"),
        (lambda d: d["metrics"].update(path_length_m="long"), "metrics/path_length_m"),
        (lambda d: d.pop("timings_s"), "(root)"),
        (lambda d: d["map"].update(shape=[1, 2]), "map/shape"),
        (lambda d: d["mission"].update(end="crash"), "mission/end"),
    ],
)
def test_the_schema_refuses_what_it_does_not_describe(
    documents: dict[str, dict[str, Any]], change: Any, where: str
) -> None:
    doc = _valid_plan(documents)
    assert problems(doc) == []
    change(doc)
    found = problems(doc)
    assert found and any(p.startswith(f"{where}:") for p in found), found


def test_an_error_document_is_closed_too() -> None:
    error = {"error": "cannot read x", "exit_code": 2, "kind": "BadInput"}
    assert problems(error) == [] and problems({**error, "id": "r1"}) == []
    assert problems({**error, "traceback": "..."}) and problems({"error": "x", "exit_code": 2})
    assert problems({**error, "exit_code": "2"})


def test_every_writer_reaches_the_document_through_the_one_hook() -> None:
    """conftest wraps ``jsonio.document_dumps``; a module importing it by name would escape the check."""
    by_name = [
        str(p.relative_to(ROOT))
        for p in (ROOT / "missionplan").rglob("*.py")
        if re.search(r"from missionplan\.jsonio import[^\n]*\bdocument_dumps\b", p.read_text())
    ]
    assert by_name == []
    callers = {
        p.relative_to(ROOT).as_posix()
        for p in (ROOT / "missionplan").rglob("*.py")
        if "jsonio.document_dumps(" in p.read_text()
    }
    assert callers == {
        "missionplan/frontends/cli/command.py",
        "missionplan/batch/run.py",
        "missionplan/frontends/mavproxy/plugin.py",
    }
    assert jsonio.document_dumps.__name__ == "checked", "the autouse fixture is in place"


def test_the_schema_is_the_package_data_file_with_the_planners_options() -> None:
    shipped = json.loads((ROOT / "missionplan" / "document" / "plan-document.schema.json").read_text())
    assert shipped["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    schema = jsonio.document_schema()
    assert schema == SCHEMA
    params, file_params = (s["$defs"]["plan"]["properties"]["params"] for s in (schema, shipped))
    assert set(params["properties"]) == set(file_params["properties"]) | set(OPTIONS)
    assert not set(file_params["properties"]) & set(OPTIONS), "a planner option is described where it is declared"
    assert params["properties"]["heuristic"]["enum"] == ["octile", "euclidean"]
    assert params["properties"]["step"]["type"] == ["number", "null"]
    del params["properties"], params["required"], file_params["properties"], file_params["required"]
    assert schema == shipped, "otherwise the file is the schema"
    text = (ROOT / "pyproject.toml").read_text()
    assert re.search(r'^"missionplan.document" = \[[^\]]*"\*\.json"', text, re.M), "shipped as package data"


def _every_property(schema: Any, path: str = "") -> list[tuple[str, Any]]:
    out = []
    if isinstance(schema, dict):
        for key, sub in schema.get("properties", {}).items():
            out.append((f"{path}/{key}", sub))
            out += _every_property(sub, f"{path}/{key}")
        for key in ("items", "additionalProperties"):
            out += _every_property(schema.get(key), path)
        for key, sub in schema.get("$defs", {}).items():
            out += _every_property(sub, f"#{key}")
    return out


def test_every_key_has_a_description_and_every_fixed_object_is_closed() -> None:
    for path, sub in _every_property(SCHEMA):
        resolved = sub.get("$ref", "").startswith("#/$defs/") and "properties" not in sub
        assert sub.get("description") or resolved, f"{path} has no description"
        if sub.get("type") == "object" and "properties" in sub:
            assert sub.get("additionalProperties") is False, f"{path} is open"


def _schema_table() -> Any:
    spec = importlib.util.spec_from_file_location("schema_table", ROOT / "tools" / "schema_table.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_table_is_the_one_generated_from_the_schema() -> None:
    tool = _schema_table()
    readme = (ROOT / "docs" / "json.md").read_text()
    assert tool.readme_block(readme) == tool.table(SCHEMA), "run: python tools/schema_table.py --write"
    for key in PLAN_KEYS:
        assert f"| `{key}` |" in tool.table(SCHEMA)

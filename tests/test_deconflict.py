"""``missionplan batch --deconflict``: a crafted crossing made conflict-free, each resolution forced,
priorities and other operators' intents respected, bad rows refused.

The oracle reads the intents the batch wrote (OUT/intents/ID.json, ASTM F3548 Volume4D lists) as
plain JSON and checks every pair of volumes itself: shapely polygons (a circle as a 256-gon around
it), closed intervals of altitude and of time. It shares no code with ``traffic.conflicts``.
"""

from __future__ import annotations

import itertools
import json
import math
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
import shapely
import shapely.affinity

from tests.helpers import cli
from tests.test_fleet import CITY, CROSSING, write_requests

DEPART = "2027-03-01T10:00:00Z"


def when(text: str) -> datetime:
    return datetime.fromisoformat(text.replace("Z", "+00:00"))


def oracle_volumes(path: Path) -> list[tuple[shapely.Polygon, float, float, datetime, datetime]]:
    """An intent file's volumes as (outline, lower, upper, start, end), read as JSON."""
    raw = json.loads(path.read_text())
    entries = raw if isinstance(raw, list) else [v for i in raw["intents"] for v in i["volumes"]]
    out = []
    for v in entries:
        shape = v["volume"]
        if shape.get("outline_polygon"):
            ring = [(p["lng"], p["lat"]) for p in shape["outline_polygon"]["vertices"]]
            outline = shapely.Polygon(ring)
        else:
            c = shape["outline_circle"]
            # a circle in degrees: metres over the local degree length, drawn around it
            r = c["radius"]["value"]
            lat = c["center"]["lat"]
            dx, dy = r / (111_320.0 * math.cos(math.radians(lat))), r / 110_574.0
            outline = shapely.Point(c["center"]["lng"], lat).buffer(1.0, quad_segs=64)
            outline = shapely.affinity.scale(outline, dx / math.cos(math.pi / 256), dy / math.cos(math.pi / 256))
        lo, hi = shape["altitude_lower"]["value"], shape["altitude_upper"]["value"]
        out.append((outline, lo, hi, when(v["time_start"]["value"]), when(v["time_end"]["value"])))
    return out


def pairs_in_conflict(files: dict[str, Path]) -> set[tuple[str, str]]:
    vols = {k: oracle_volumes(p) for k, p in files.items()}
    found = set()
    for a, b in itertools.combinations(sorted(vols), 2):
        for (pa, la, ha, sa, ea), (pb, lb, hb, sb, eb) in itertools.product(vols[a], vols[b]):
            if sa <= eb and sb <= ea and la <= hb and lb <= ha and pa.intersects(pb):
                found.add((a, b))
                break
    return found


def run(tmp: Path, rows: list[dict[str, Any]], *extra: str, code: int = 0) -> tuple[Path, dict[str, dict[str, Any]]]:
    tmp.mkdir(parents=True, exist_ok=True)
    requests = write_requests(tmp / "requests.jsonl", rows)
    out = tmp / "batch"
    common = ["--requests", requests, "--out", str(out), "--workers", "1", "--depart", DEPART]
    done = cli("batch", "--geojson", CITY, *common, *extra)
    assert done.returncode == code, done.stderr
    assert "Traceback" not in done.stderr
    lines = {json.loads(t)["id"]: json.loads(t) for t in (out / "results.jsonl").read_text().splitlines()}
    return out, lines


def intents(out: Path, ids: Any) -> dict[str, Path]:
    return {i: out / "intents" / f"{i}.json" for i in ids}


def test_the_crossing_conflicts_as_asked_and_not_once_deconflicted(tmp_path: Path) -> None:
    asked, lines = run(tmp_path / "asked", CROSSING)
    assert {line["depart"] for line in lines.values()} == {"2027-03-01T10:00:00.000Z"}
    assert pairs_in_conflict(intents(asked, lines)) == {("a", "b")}, "the negative control: they cross in time"

    out, lines = run(tmp_path / "deconflicted", CROSSING, "--deconflict")
    assert pairs_in_conflict(intents(out, lines)) == set()
    # equal priorities: a (first in the file) keeps its time, b gives way
    assert lines["a"]["deconfliction"]["resolution"] == "none"
    b = lines["b"]["deconfliction"]
    assert b["resolution"] == "delay" and b["delay_s"] > 0 and b["conflicted_with"] == ["a"]
    assert when(lines["b"]["depart"]) - when(DEPART) == timedelta(seconds=b["delay_s"])
    figures = json.loads((out / "deconflict.json").read_text())
    assert figures["conflicting_pairs_before"] == 1 and figures["conflicting_pairs_after"] == 0
    assert figures["resolutions"]["delay"] == 1 and figures["total_delay_s"] == pytest.approx(b["delay_s"])


def test_a_higher_priority_is_never_delayed_by_a_lower_one(tmp_path: Path) -> None:
    rows = [{**CROSSING[0], "priority": 0}, {**CROSSING[1], "priority": 5}]
    out, lines = run(tmp_path, rows, "--deconflict")
    assert lines["b"]["deconfliction"]["resolution"] == "none" and lines["b"]["depart"].startswith(
        "2027-03-01T10:00:00"
    )
    assert lines["a"]["deconfliction"]["resolution"] != "none"
    assert pairs_in_conflict(intents(out, lines)) == set()


def test_without_room_to_wait_it_flies_another_level(tmp_path: Path) -> None:
    shut = {"depart_after": DEPART, "depart_before": DEPART}  # no delay allowed
    rows = [CROSSING[0], {**CROSSING[1], **shut}]
    out, lines = run(tmp_path, rows, "--deconflict")
    b = lines["b"]
    assert b["deconfliction"]["resolution"] == "level", b.get("deconfliction", b)
    assert min(w["u"] for w in b["waypoints"]) >= 10.0, "a level up: 10 m over the lowest altitude"
    assert pairs_in_conflict(intents(out, lines)) == set()


def test_without_a_delay_or_a_level_it_goes_another_way(tmp_path: Path) -> None:
    shut = {"depart_after": DEPART, "depart_before": DEPART}
    rows = [CROSSING[0], {**CROSSING[1], **shut}]
    # a ceiling too low for another level: the first level up would reach it
    out, lines = run(tmp_path, rows, "--deconflict", "--max-alt", "24")
    b = lines["b"]
    assert b["deconfliction"]["resolution"] == "reroute", b.get("deconfliction", b)
    assert b["deconfliction"]["extra_length_m"] > 0
    assert pairs_in_conflict(intents(out, lines)) == set()


def reservation(path: Path) -> Path:
    """Another operator's intent reserving the whole example city, ground to 200 m, 10:00-10:10 UTC."""
    box = [(8.5380, 47.3745), (8.5425, 47.3745), (8.5425, 47.3770), (8.5380, 47.3770)]
    volume = {
        "volume": {
            "outline_polygon": {"vertices": [{"lat": lat, "lng": lng} for lng, lat in box]},
            "altitude_lower": {"value": -100, "reference": "W84", "units": "M"},
            "altitude_upper": {"value": 200, "reference": "W84", "units": "M"},
        },
        "time_start": {"value": "2027-03-01T10:00:00Z", "format": "RFC3339"},
        "time_end": {"value": "2027-03-01T10:10:00Z", "format": "RFC3339"},
    }
    path.write_text(json.dumps({"intents": [{"id": "op-x", "priority": 9, "volumes": [volume]}]}))
    return path


def test_another_operators_intent_is_kept_clear_of_or_the_mission_refused(tmp_path: Path) -> None:
    theirs = reservation(tmp_path / "theirs.json")
    out, lines = run(tmp_path / "waits", [CROSSING[0]], "--deconflict", "--intents", str(theirs), "--max-delay", "900")
    a = lines["a"]
    assert a["deconfliction"]["resolution"] == "delay" and when(a["depart"]) > when("2027-03-01T10:10:00Z")
    assert pairs_in_conflict({**intents(out, ["a"]), "op-x": theirs}) == set()
    shut = {"depart_after": DEPART, "depart_before": "2027-03-01T10:05:00Z"}
    _, lines = run(tmp_path / "refused", [{**CROSSING[0], **shut}], "--deconflict", "--intents", str(theirs), code=4)
    refused = lines["a"]
    assert refused["kind"] == "Infeasible" and refused["conflicted_with"] == ["op-x"] and "op-x" in refused["error"]


@pytest.mark.parametrize(
    "row, message",
    [
        ({"depart_after": "2027-03-01T10:00:00Z", "depart_before": "2027-03-01T09:00:00Z"}, "closes"),
        ({"priority": "high"}, "priority 'high' is not an integer"),
        ({"depart_after": "soon"}, "depart_after 'soon' is not an RFC 3339 date-time"),
    ],
)
def test_a_bad_row_is_refused_with_its_line(tmp_path: Path, row: dict[str, Any], message: str) -> None:
    requests = write_requests(tmp_path / "requests.jsonl", [CROSSING[0], {**CROSSING[1], **row}])
    done = cli("batch", "--geojson", CITY, "--requests", requests, "--out", str(tmp_path / "out"), "--deconflict")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "line 2" in done.stderr and message in done.stderr, done.stderr


def test_a_batch_run_again_into_its_out_keeps_no_intent_of_the_run_before(tmp_path: Path) -> None:
    out, _ = run(tmp_path, CROSSING)
    assert sorted(p.name for p in (out / "intents").iterdir()) == ["a.geojson", "a.json", "b.geojson", "b.json"]
    run(tmp_path, [CROSSING[0]])
    assert sorted(p.name for p in (out / "intents").iterdir()) == ["a.geojson", "a.json"]

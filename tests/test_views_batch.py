"""The batch map: a real batch (the crossing pair of test_fleet) rendered, its embedded data checked against
what the batch wrote, and the page opened in a real headless Chromium with no network, its slider moved.

The oracles are the test's own: the documents' waypoints, the intents' F3548 files and deconflict.json as
written, positions compared in metres through pyproj (``points_en``), not through the product's frame.
"""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

from missionplan.views.batch_map import batch_map
from missionplan.views.browser import find_chromium, open_offline
from tests.helpers import cli, points_en
from tests.test_fleet import CROSSING, write_requests

ROOT = Path(__file__).resolve().parents[1]
CITY = str(ROOT / "examples" / "city.geojson")
DEPART = "2027-03-01T10:00:00Z"
# the intents' time windows are widened by the timeline's stated uncertainty: a batch times its missions
# for an autopilot it does not know, so with the wider tolerance (traffic.timing.PX4_TOLERANCE: 25 % + 3 s)
TOLERANCE_FRACTION, TOLERANCE_S = 0.25, 3.0

needs_chromium = pytest.mark.skipif(
    find_chromium() is None, reason="no Chromium to open the map in (apt-get install chromium; .ci/run installs it)"
)


@pytest.fixture(scope="module")
def batches(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The crossing pair planned as asked ("plain") and deconflicted ("deconflicted")."""
    tmp = tmp_path_factory.mktemp("batch-map")
    requests = write_requests(tmp / "requests.jsonl", CROSSING)
    out = {}
    for name, extra in (("plain", ()), ("deconflicted", ("--deconflict",))):
        target = tmp / name
        args = ("--geojson", CITY, "--requests", requests, "--out", str(target), "--depart", DEPART, "--workers", "1")
        done = cli("batch", *args, *extra)
        assert done.returncode == 0, done.stderr
        out[name] = target
    return out


@pytest.fixture(scope="module")
def pages(batches: dict[str, Path]) -> dict[str, str]:
    return {name: batch_map(path, CITY) for name, path in batches.items()}


def embedded(page: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="mp-data">(.*?)</script>', page, re.S)
    assert m, "no embedded data"
    data: dict[str, Any] = json.loads(m.group(1))
    return data


def documents(batch: Path) -> dict[str, dict[str, Any]]:
    lines = [json.loads(line) for line in (batch / "results.jsonl").read_text().splitlines()]
    return {d["id"]: d for d in lines}


def ms(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp() * 1000.0


def test_each_route_is_its_documents_waypoints(batches: dict[str, Path], pages: dict[str, str]) -> None:
    for name, batch in batches.items():
        docs, data = documents(batch), embedded(pages[name])
        assert [m["id"] for m in data["missions"]] == list(docs)  # results.jsonl's order
        for m in data["missions"]:
            assert m["route"] == [[w["lat"], w["lon"]] for w in docs[m["id"]]["waypoints"]]
        assert len({m["colour"] for m in data["missions"]}) == len(docs)  # a colour each


def test_positions_start_at_the_first_waypoint_and_end_at_the_last(
    batches: dict[str, Path], pages: dict[str, str]
) -> None:
    for name, batch in batches.items():
        docs, data = documents(batch), embedded(pages[name])
        for m in data["missions"]:
            doc = docs[m["id"]]
            lat0, lon0 = doc["frame"]["origin"]["lat"], doc["frame"]["origin"]["lon"]
            wps = points_en([w["lat"] for w in doc["waypoints"]], [w["lon"] for w in doc["waypoints"]], lat0, lon0)
            track = m["track"]
            at = points_en(track["lat"], track["lon"], lat0, lon0)
            assert m["depart"] == ms(doc["depart"]) and track["t"][0] == 0.0
            assert np.linalg.norm(at[0] - wps[0]) < 1.0, (name, m["id"])
            assert np.linalg.norm(at[-1] - wps[-1]) < 1.0, (name, m["id"])
            steps = np.diff(track["t"])
            assert np.all(steps > 0) and np.allclose(steps[:-1], data["step"])  # a sample a second, then the landing
            # every sample is over the route (a full stop at each corner: no cutting them)
            route = shapely.LineString(wps)
            assert max(route.distance(shapely.Point(p)) for p in at) < 1.0
            # the landing is the one the batch declared: its last volume ends the uncertainty after it
            raw = json.loads((batch / "intents" / f"{m['id']}.json").read_text())
            landing = (ms(raw[-1]["time_end"]["value"]) - m["depart"]) / 1000.0
            assert abs(track["t"][-1] * (1 + TOLERANCE_FRACTION) + TOLERANCE_S - landing) < 0.01
        assert data["start"] == min(m["depart"] for m in data["missions"])
        assert data["end"] == max(m["depart"] + 1000 * m["track"]["t"][-1] for m in data["missions"])


def test_the_delayed_mission_departs_later_by_its_delay(batches: dict[str, Path], pages: dict[str, str]) -> None:
    plain = {m["id"]: m for m in embedded(pages["plain"])["missions"]}
    decided = {m["id"]: m for m in embedded(pages["deconflicted"])["missions"]}
    docs = documents(batches["deconflicted"])
    first, second = list(docs)
    assert docs[first]["deconfliction"]["resolution"] == "none"
    assert docs[second]["deconfliction"]["resolution"] == "delay"
    delay = docs[second]["deconfliction"]["delay_s"]
    assert delay > 0 and decided[second]["delay"] == delay
    assert plain[first]["depart"] == plain[second]["depart"] == decided[first]["depart"] == ms(DEPART)
    assert decided[second]["depart"] - decided[first]["depart"] == pytest.approx(1000 * delay)
    assert decided[second]["track"] == plain[second]["track"]  # the same flight, later


def test_the_conflict_as_asked_is_marked_with_the_pair(batches: dict[str, Path], pages: dict[str, str]) -> None:
    written = json.loads((batches["deconflicted"] / "deconflict.json").read_text())
    data = embedded(pages["deconflicted"])
    assert [(c["a"], c["b"]) for c in data["conflicts"]] == [("a", "b")]
    (c,), (w,) = data["conflicts"], written["conflicts_as_asked"]
    assert (c["lat"], c["lon"], c["from"], c["until"]) == (w["lat"], w["lon"], ms(w["from"]), ms(w["until"]))
    # the two routes cross near the mark, inside the window both are in the air
    tracks = {m["id"]: m for m in data["missions"]}
    assert (
        tracks["a"]["depart"] <= c["from"] < c["until"] <= tracks["a"]["depart"] + 1000 * tracks["a"]["track"]["t"][-1]
    )
    page = pages["deconflicted"]
    assert "a × b: 2027-03-01T10:00:" in page and "1 as asked, 0 after deconfliction" in page
    assert "1 none, 1 delay" in page and f"{written['total_delay_s']:.1f} s" in page
    plain = embedded(pages["plain"])
    assert plain["conflicts"] == [] and plain["figures"] is None  # no deconflict.json without --deconflict
    assert "none (planned without --deconflict)" in pages["plain"]


def test_each_missions_intent_volumes_are_its_files(batches: dict[str, Path], pages: dict[str, str]) -> None:
    for name, batch in batches.items():
        for m in embedded(pages[name])["missions"]:
            raw = json.loads((batch / "intents" / f"{m['id']}.json").read_text())
            assert len(m["volumes"]) == len(raw)
            for v, r in zip(m["volumes"], raw, strict=True):
                ring = [[p["lat"], p["lng"]] for p in r["volume"]["outline_polygon"]["vertices"]]
                assert shapely.Polygon(v["latlngs"]).equals_exact(shapely.Polygon(ring), 1e-7)
                assert (v["from"], v["until"]) == (ms(r["time_start"]["value"]), ms(r["time_end"]["value"]))


def test_the_page_is_self_contained(pages: dict[str, str]) -> None:
    for page in pages.values():
        assert not re.search(r"<script[^>]+src=|<link\b|@import|url\((?!data:|#)", page)
        # the only addresses: the SVG namespace, Leaflet's attribution link and bug links in its CSS comments
        known = {
            "http://www.w3.org",
            "https://leafletjs.com",
            "https://bugs.chromium.org",
            "https://bugzilla.mozilla.org",
        }
        assert set(re.findall(r"https?://[\w.-]+", page)) <= known
        assert "L.map(" in page and "mpBatch" in page
        assert len(embedded(page)["buildings"]) > 0


def test_show_renders_a_batch_directory(batches: dict[str, Path], pages: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "batch.html"
    done = cli("show", str(batches["deconflicted"]), "--geojson", CITY, "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert embedded(out.read_text()) == embedded(pages["deconflicted"])
    refused = cli("show", str(batches["plain"]), "--geojson", CITY, "-o", str(tmp_path / "batch.png"))
    assert refused.returncode == 2 and "a batch's map is HTML" in refused.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    missing = cli("show", str(empty), "--geojson", CITY, "-o", str(tmp_path / "empty.html"))
    assert missing.returncode == 2 and "results.jsonl" in missing.stderr


# after the page ran: the vehicles' positions at the start, then the slider moved (as a user drags it) to the
# middle of the conflict's window, read back from the page's own state and the clock
_SLIDER_PROBE = """<script>
window.addEventListener('load', () => setTimeout(() => {
  const html = document.documentElement, b = window.mpBatch, d = b.data;
  const read = () => JSON.stringify(Object.fromEntries(Object.entries(b.vehicles).map(
    ([id, m]) => [id, [m.getLatLng().lat, m.getLatLng().lng]])));
  html.setAttribute('data-probe-before', read());
  const slider = document.getElementById('mp-time');
  slider.value = String(SECONDS);
  slider.dispatchEvent(new Event('input'));
  html.setAttribute('data-probe-after', read());
  html.setAttribute('data-probe-clock', document.getElementById('mp-clock').textContent);
  html.setAttribute('data-probe-active', String(document.querySelectorAll('.mp-intent-active').length));
  html.setAttribute('data-probe-now', String(document.querySelectorAll('.mp-conflict-now').length));
}, 300));
</script></body>"""


@needs_chromium
def test_the_slider_moves_the_vehicles_in_a_real_browser(pages: dict[str, str], tmp_path: Path) -> None:
    page = pages["deconflicted"]
    data = embedded(page)
    (c,) = data["conflicts"]
    seconds = round(((c["from"] + c["until"]) / 2 - data["start"]) / 1000)  # the middle of the conflict's window
    probed = tmp_path / "probed.html"
    probed.write_text(page.replace("</body>", _SLIDER_PROBE.replace("SECONDS", str(seconds)), 1))
    opened = open_offline(probed, screenshot=tmp_path / "map.png", window=(1280, 900))
    assert opened.ready, opened.log[-2000:]
    assert opened.errors == []
    before = json.loads(opened.attribute("data-probe-before") or "{}")
    after = json.loads(opened.attribute("data-probe-after") or "{}")
    when = data["start"] + 1000 * seconds
    assert opened.attribute("data-probe-clock") == datetime.fromtimestamp(when / 1000, UTC).strftime(
        "%Y-%m-%d %H:%M:%S UTC"
    )
    away = []
    for m in data["missions"]:
        track, origin = m["track"], m["route"][0]
        assert before[m["id"]] == [track["lat"][0], track["lon"][0]]  # waiting at home at the start
        s = (when - m["depart"]) / 1000
        assert 0 < s < track["t"][-1]  # both in the air then
        expected = points_en(
            [np.interp(s, track["t"], track["lat"])], [np.interp(s, track["t"], track["lon"])], *origin
        )
        moved = points_en([after[m["id"]][0]], [after[m["id"]][1]], *origin)
        assert np.linalg.norm(moved[0] - expected[0]) < 0.01  # where its own track has it then
        away.append(float(np.linalg.norm(moved[0])))
    assert max(away) > 5.0, "the one that departed first has left home (the other may still be climbing there)"
    assert int(opened.attribute("data-probe-active") or 0) >= 2  # a volume of each mission holds that time
    assert opened.attribute("data-probe-now") == "1"  # and the conflict as asked is marked as current
    assert opened.count("mp-batch-route") == len(data["missions"]) and opened.count("mp-vehicle") == 2

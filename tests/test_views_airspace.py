"""The UAS zones on the views: the map draws each zone's outline in its restriction's style, the sheet too.

The document comes from the CLI run in this process (``--airspace``, ``--fence zones``), read back
from its ``--json`` file, so the views are checked against what a user's run writes.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from geo import LocalFrame, load_city
from geo.city import City
from missionplan.views import render_html, render_sheet
from missionplan.views.browser import find_chromium, open_offline
from missionplan.views.zones import RESTRICTION_COLOURS
from tests.helpers import cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "city.geojson"
SVG = "{http://www.w3.org/2000/svg}"

needs_chromium = pytest.mark.skipif(
    find_chromium() is None, reason="no Chromium to open the map in (apt-get install chromium; .ci/run installs it)"
)


def _circle(lon: float, lat: float, radius: float) -> dict[str, Any]:
    return {"type": "Circle", "center": [lon, lat], "radius": radius}


ZONES = {
    "features": [
        {
            "identifier": "ACROSS",
            "name": "hospital",
            "restriction": "PROHIBITED",
            "geometry": [
                {
                    "uomDimensions": "M",
                    "lowerLimit": None,
                    "lowerVerticalReference": "AGL",
                    "upperLimit": 120,
                    "upperVerticalReference": "AGL",
                    "horizontalProjection": _circle(8.54029, 47.3758, 8),
                }
            ],
            "applicability": [{"permanent": "YES"}],
        },
        {
            "identifier": "BESIDE",
            "restriction": "REQ_AUTHORISATION",
            "geometry": [
                {
                    "uomDimensions": "M",
                    "lowerLimit": 30,
                    "lowerVerticalReference": "AGL",
                    "upperLimit": None,
                    "upperVerticalReference": "AGL",
                    "horizontalProjection": _circle(8.5410, 47.3753, 10),
                }
            ],
        },
        {
            "identifier": "OPEN",
            "restriction": "CONDITIONAL",
            "geometry": [
                {
                    "uomDimensions": "M",
                    "lowerLimit": 0,
                    "lowerVerticalReference": "AGL",
                    "upperLimit": 60,
                    "upperVerticalReference": "AGL",
                    "horizontalProjection": {
                        "type": "Polygon",
                        "coordinates": [
                            [
                                [8.5396, 47.3757],
                                [8.5400, 47.3757],
                                [8.5400, 47.3760],
                                [8.5396, 47.3760],
                                [8.5396, 47.3757],
                            ]
                        ],
                    },
                }
            ],
        },
        {
            "identifier": "WEEKLY",
            "restriction": "PROHIBITED",
            "geometry": [
                {
                    "uomDimensions": "M",
                    "lowerLimit": None,
                    "lowerVerticalReference": "AGL",
                    "upperLimit": 90,
                    "upperVerticalReference": "AGL",
                    "horizontalProjection": _circle(8.5405, 47.3750, 12),
                }
            ],
            "applicability": [
                {
                    "permanent": "NO",
                    "startDateTime": "2020-01-01T00:00:00Z",
                    "schedule": [{"day": ["MON"], "startTime": "08:00:00Z", "endTime": "12:00:00Z"}],
                }
            ],
        },
    ]
}


@pytest.fixture(scope="module")
def zoned(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], City, Path]:
    """A Tuesday-morning plan over the example: ACROSS avoided, OPEN crossed, WEEKLY (Mondays) not applicable."""
    folder = tmp_path_factory.mktemp("zoned")
    zones = folder / "zones.json"
    zones.write_text(json.dumps(ZONES))
    out = folder / "doc.json"
    args = ["--geojson", str(EXAMPLE), "--airspace", str(zones), "--depart", "2027-03-02T10:00Z"]
    done = cli(*args, "--fence", "zones", "--fence", "corridor", "--json", str(out))
    assert done.returncode == 0, done.stderr
    doc = json.loads(out.read_text())
    return doc, load_city(EXAMPLE), folder


def _status(doc: dict[str, Any]) -> dict[str, str]:
    return {z["identifier"]: z["status"] for z in doc["airspace"]["zones"]}


def _page_data(page: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="mp-data">(.*?)</script>', page, re.S)
    assert m is not None
    data: dict[str, Any] = json.loads(m.group(1))
    return data


def test_the_document_has_the_cases_the_views_must_show(zoned: tuple[dict[str, Any], City, Path]) -> None:
    doc = zoned[0]
    status = _status(doc)
    assert status["ACROSS"] == "avoided" and status["OPEN"] == "crossed" and status["WEEKLY"] == "not applicable"
    assert [x["identifier"] for x in doc["zone_fence"]["exclusions"]] == ["ACROSS", "BESIDE"]


def test_the_map_draws_each_zone_outline_as_the_document_gives_it(
    zoned: tuple[dict[str, Any], City, Path], tmp_path: Path
) -> None:
    doc, city, _ = zoned
    page = render_html(doc, city, tmp_path / "map.html").read_text(encoding="utf-8")
    data = _page_data(page)
    drawn = {z["id"]: z for z in data["zones"]}
    assert set(drawn) == {"ACROSS", "BESIDE", "OPEN", "WEEKLY"}
    for zone in doc["airspace"]["zones"]:
        z = drawn[zone["identifier"]]
        assert z["restriction"] == zone["restriction"] and z["status"] == zone["status"]
        assert z["colour"] == RESTRICTION_COLOURS[zone["restriction"]]
        assert f"mp-zone-{zone['restriction'].lower().replace('_', '-')}" in z["className"].split()
        assert z["when"] == zone["when"]
        assert len(z["volumes"]) == len(zone["volumes"])
        for v, given in zip(z["volumes"], zone["volumes"], strict=True):
            # Leaflet's [lat, lon], the document's [lon, lat]: the same ring, vertex for vertex
            assert np.allclose(np.asarray(v["latlngs"])[:, ::-1], np.asarray(given["outline"]), atol=1e-7)
            assert (v["lower"], v["upper"]) == (given["lower"], given["upper"])
    # the outline is where the zone is: OPEN's corners, a circle's 64-gon around its centre at its radius
    open_ring = np.asarray(drawn["OPEN"]["volumes"][0]["latlngs"])
    assert open_ring[:, 1].min() == 8.5396 and open_ring[:, 1].max() == 8.54 and open_ring[:, 0].min() == 47.3757
    frame = LocalFrame(47.3758, 8.54029)
    ring = np.asarray(drawn["ACROSS"]["volumes"][0]["latlngs"])
    e, n = frame.lonlat_to_en(ring[:, 1], ring[:, 0])
    assert np.all(np.hypot(e, n) >= 7.99) and np.all(np.hypot(e, n) <= 8.2)
    # the styles: a zone not in force at the flight's time looks different, a crossed one is marked
    assert not drawn["WEEKLY"]["applies"] and "mp-zone-status-not-applicable" in drawn["WEEKLY"]["className"]
    assert all(drawn[k]["applies"] for k in ("ACROSS", "BESIDE", "OPEN"))
    assert drawn["OPEN"]["crossed"] and not drawn["ACROSS"]["crossed"]
    # the zone fence's exclusions, as circles where the fence has circles
    fence = {x["id"]: x for x in data["zoneFence"]}
    assert fence.keys() == {"ACROSS", "BESIDE"}
    assert fence["ACROSS"]["circle"] == [47.3758, 8.54029, 9.0]


def test_the_panel_lists_the_zones_and_the_legend_their_kinds(
    zoned: tuple[dict[str, Any], City, Path], tmp_path: Path
) -> None:
    doc, city, _ = zoned
    page = render_html(doc, city, tmp_path / "map.html").read_text(encoding="utf-8")
    side = page.split('id="mp-data"')[0]
    for zone in doc["airspace"]["zones"]:
        row = re.search(rf'<tr class="mp-zone-row[^"]*" data-zone="{zone["identifier"]}">(.*?)</tr>', side)
        assert row is not None, zone["identifier"]
        assert zone["restriction"] in row.group(1) and zone["status"] in row.group(1)
    assert "0 malformed zone(s) left out" in side
    for words in ("prohibited (PROHIBITED)", "needs authorisation (REQ_AUTHORISATION)", "conditional (CONDITIONAL)"):
        assert f"UAS zone: {words}" in side
    assert "NO_RESTRICTION" not in side  # a kind no zone has is not in the legend
    assert "zone that does not apply at the flight&#x27;s time" in side and "zone fence exclusion" in side
    # the one map.js draws from, offline: no address beyond those the page had before
    known = {"http://www.w3.org", "https://leafletjs.com", "https://bugs.chromium.org", "https://bugzilla.mozilla.org"}
    assert set(re.findall(r"https?://[\w.-]+", page)) <= known
    assert not re.search(r"<script[^>]+src=|<link\b|@import|url\((?!data:|#)", page)


def test_without_airspace_the_map_has_no_zones(zoned: tuple[dict[str, Any], City, Path], tmp_path: Path) -> None:
    doc, city, _ = zoned
    plain = {k: v for k, v in doc.items() if k not in ("airspace", "zone_fence")}
    plain["airspace"] = None
    page = render_html(plain, city, tmp_path / "map.html").read_text(encoding="utf-8")
    data = _page_data(page)
    assert data["zones"] is None and data["zoneFence"] is None
    side = page.split('<aside id="mp-side">')[1].split("</aside>")[0]  # the panel, not the stylesheet
    assert "UAS zone" not in side and 'id="mp-airspace"' not in side
    svg = render_sheet(plain, city, tmp_path / "sheet.svg").read_text(encoding="utf-8")
    assert "mp-top-zone" not in svg and "UAS zones" not in svg


def _vertices(element: ET.Element) -> np.ndarray:
    path = element.find(f"{SVG}path")
    assert path is not None
    numbers = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", path.get("d", ""))]
    return np.array(numbers).reshape(-1, 2)


def test_the_sheet_draws_and_lists_the_zones(zoned: tuple[dict[str, Any], City, Path], tmp_path: Path) -> None:
    doc, city, _ = zoned
    root = ET.parse(render_sheet(doc, city, tmp_path / "sheet.svg")).getroot()
    groups = {str(g.get("id")): g for g in root.iter(f"{SVG}g") if g.get("id")}
    # the top view's scale, from the route: SVG x = a e + b, y = c n + d (y grows downwards)
    wps = np.array([[w["e"], w["n"]] for w in doc["waypoints"]])
    route = _vertices(groups["mp-top-route"])
    fx, fy = np.polyfit(wps[:, 0], route[:, 0], 1), np.polyfit(wps[:, 1], route[:, 1], 1)
    assert fx[0] > 0 and fy[0] < 0 and fx[0] == pytest.approx(-fy[0], rel=1e-3)  # north up, equal aspect
    frame = LocalFrame(doc["frame"]["origin"]["lat"], doc["frame"]["origin"]["lon"])
    for i, zone in enumerate(doc["airspace"]["zones"]):
        for k, volume in enumerate(zone["volumes"]):
            drawn = _vertices(groups[f"mp-top-zone-{i}-{k}"])  # one path per volume
            ring = np.asarray(volume["outline"])
            e, n = frame.lonlat_to_en(ring[:, 0], ring[:, 1])
            expected = np.column_stack([np.polyval(fx, e), np.polyval(fy, n)])
            assert len(drawn) >= len(ring) - 1
            assert np.abs(drawn[: len(ring) - 1] - expected[:-1]).max() < 0.05, zone["identifier"]
    assert {"mp-top-zone-fence-0", "mp-top-zone-fence-1"} <= groups.keys()
    texts = [t.text or "" for t in root.iter(f"{SVG}text")]
    joined = " | ".join(texts)
    assert "UAS zones" in texts
    for zone in doc["airspace"]["zones"]:
        assert any(t.startswith(zone["identifier"]) for t in texts), zone["identifier"]
        assert zone["restriction"] in texts and zone["when"] in joined
        for volume in zone["volumes"]:
            assert f"{volume['lower']} - {volume['upper']}" in joined
    assert "not applicable" in texts and "crossed, inside" in texts
    # the profile shows the band of the zone the route passes through (OPEN, 0-60 m AGL), no other
    bands = sorted(g for g in groups if g.startswith("mp-profile-zone-"))
    assert bands and all(g.startswith("mp-profile-zone-2-0-") for g in bands)


def test_the_sheet_png_shows_the_restriction_colours(zoned: tuple[dict[str, Any], City, Path], tmp_path: Path) -> None:
    from PIL import Image

    doc, city, _ = zoned
    image = np.asarray(Image.open(render_sheet(doc, city, tmp_path / "sheet.png")).convert("RGB")).astype(int)
    yellow = np.array([int(RESTRICTION_COLOURS["CONDITIONAL"][i : i + 2], 16) for i in (1, 3, 5)])
    assert np.all(np.abs(image - yellow) < 30, axis=2).sum() > 20  # the legend's and the table's swatches at least


@needs_chromium
def test_the_zones_render_offline_in_a_real_browser(zoned: tuple[dict[str, Any], City, Path], tmp_path: Path) -> None:
    doc, city, _ = zoned
    page = render_html(doc, city, tmp_path / "map.html")
    opened = open_offline(page, screenshot=tmp_path / "map.png", window=(1280, 900))
    assert opened.ready, opened.log[-2000:]
    assert opened.errors == []
    volumes = sum(len(z["volumes"]) for z in doc["airspace"]["zones"])
    assert opened.count("mp-zone") == volumes  # one SVG path per volume
    assert opened.count("mp-zone-prohibited") == 2 and opened.count("mp-zone-conditional") == 1
    assert opened.count("mp-zone-status-not-applicable") == 1 + 1  # WEEKLY's path and its row in the panel
    assert opened.count("mp-zone-mark") == 1 + 1  # the crossed zone's mark on the map, and the legend's
    assert len(re.findall(r'class="leaflet-marker-icon mp-zone-mark', opened.dom)) == 1
    assert opened.count("mp-zone-fence") == len(doc["zone_fence"]["exclusions"])
    # Leaflet styled the not-applicable path dashed, the others not
    tags = re.findall(r'<path class="([^"]*mp-zone [^"]*)"([^>]*)>', opened.dom)
    paths = [(cls, "stroke-dasharray=" in rest) for cls, rest in tags]
    dashed = dict(paths)
    assert len(dashed) == volumes and all(dash == ("not-applicable" in cls) for cls, dash in dashed.items()), dashed

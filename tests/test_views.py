"""The mission views: the offline HTML map (opened in a real headless Chromium with no network) and the sheet.

Each document is built as the CLI builds it (``result.to_dict()`` plus a failsafe-RTL section and
the mission items) and goes through JSON, as a saved ``--json`` file does.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from PIL import Image

import missionplan
from geo import LocalFrame, load_city
from geo.city import City
from missionplan.document.jsonio import dumps
from missionplan.mission.items import build_mission
from missionplan.safety.rtl import check_failsafe_rtl
from missionplan.views import NEAR_M, ViewError, altitude_profile, build_scene, render_html, render_sheet, show_main
from missionplan.views.browser import find_chromium, open_offline
from tests.helpers import collection, feature, square

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "city.geojson"
ROUTE_RGB = (0xE4, 0x1A, 0x1C)  # the route's colour on the map and the sheet
ARDUPILOT_RTL_ALT = 15.0  # what the CLI checks a failsafe RTL against without a vehicle

needs_chromium = pytest.mark.skipif(
    find_chromium() is None, reason="no Chromium to open the map in (apt-get install chromium; .ci/run installs it)"
)


def plan_document(path: Path | str, **overrides: Any) -> tuple[dict[str, Any], City]:
    """The plan's --json document as the CLI completes it, read back from JSON."""
    result = missionplan.plan(path, **overrides)
    doc = result.to_dict()
    rtl = check_failsafe_rtl(result.waypoints, result.buildings, ARDUPILOT_RTL_ALT, 1.0, "ardupilot default RTL_ALT")
    doc["failsafe_rtl"] = rtl.to_dict()
    mission = build_mission(result.waypoints_lla, end="land", holds={i: 2.0 for i in result.stops})
    doc["mission"] = {"end": "land", "items": [asdict(it) for it in mission.items]}
    return json.loads(dumps(doc)), result.city


@pytest.fixture(scope="module")
def example() -> tuple[dict[str, Any], City]:
    return plan_document(EXAMPLE)


@pytest.fixture(scope="module")
def annotated(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], City, Path]:
    """The example city with one rejected feature near home (a ring with no area: a building whose height
    cannot be read is kept, not rejected), planned as a round trip, plus a fence and volumes."""
    city = json.loads(EXAMPLE.read_text())
    flat = [[8.53915, 47.37525], [8.53935, 47.37525], [8.53925, 47.37525], [8.53915, 47.37525]]
    city["features"].append(feature({"type": "Polygon", "coordinates": [flat]}, height=12))
    path = tmp_path_factory.mktemp("annotated") / "city.geojson"
    path.write_text(json.dumps(city))
    doc, loaded = plan_document(path, return_home=True)
    frame = LocalFrame(doc["frame"]["origin"]["lat"], doc["frame"]["origin"]["lon"])
    route = shapely.LineString([(w["e"], w["n"]) for w in doc["waypoints"]])
    ring = np.asarray(route.buffer(15.0).exterior.coords)
    lon, lat = frame.en_to_lonlat(ring[:, 0], ring[:, 1])
    doc["fence"] = {"polygon": np.column_stack([lat, lon]).tolist(), "width_m": 15.0, "ceiling_m": 40.0}
    doc["volumes"] = collection(
        feature({"type": "Polygon", "coordinates": [square(8.5394, 47.3753, 0.0003)]}, min_alt_m=0, max_alt_m=30),
        feature({"type": "Polygon", "coordinates": [square(8.5405, 47.3758, 0.0003)]}, min_alt_m=10, max_alt_m=40),
    )
    return doc, loaded, path


# --- what the scene selects and computes ---------------------------------------------------------------


@pytest.mark.parametrize("case", ["example", "annotated"])
def test_the_buildings_drawn_are_exactly_those_near_the_route(case: str, request: pytest.FixtureRequest) -> None:
    doc, city = request.getfixturevalue(case)[:2]  # the one-way example, and a round trip that doubles back
    scene = build_scene(doc, city)
    frame = LocalFrame(doc["frame"]["origin"]["lat"], doc["frame"]["origin"]["lon"])
    route = shapely.LineString([(w["e"], w["n"]) for w in doc["waypoints"]])
    # independently: every footprint projected, its distance to the route
    dist = shapely.distance(shapely.transform(city.buildings.footprints, frame.transform_coords), route)
    assert 0 < len(scene.near) < len(city.buildings)  # the example has buildings beyond 300 m
    assert set(scene.near.tolist()) == set(np.flatnonzero(dist <= NEAR_M).tolist())


def test_height_sources_per_building_add_up_to_the_loaders_counts(example: tuple[dict[str, Any], City]) -> None:
    doc, city = example
    scene = build_scene(doc, city, near_m=1e6)  # every building
    kinds = {"height": 0, "levels": 0, "default": 0}
    for how in scene.how:
        kinds["height" if how.startswith("height tag") else "default" if how.startswith("default") else "levels"] += 1
    counts = doc["input"]["height_sources"]
    assert {k: v for k, v in kinds.items() if v} == counts
    levels = next(h for h in scene.how if "building:levels" in h)
    assert re.fullmatch(r"building:levels '\d+' x 3 m", levels)


def test_the_smallest_clearance_point_agrees_with_the_plan(example: tuple[dict[str, Any], City]) -> None:
    doc, city = example
    c = build_scene(doc, city).closest
    assert c is not None
    assert c.distance == pytest.approx(doc["clearance"]["min_m"], abs=0.02)
    assert c.segment == doc["clearance"]["segment"]
    wps = np.array([[w["e"], w["n"], w["u"]] for w in doc["waypoints"]])
    a, b = wps[c.segment], wps[c.segment + 1]
    t = float(np.dot(c.route_point - a, b - a) / np.dot(b - a, b - a))
    assert 0 <= t <= 1 and np.allclose(a + t * (b - a), c.route_point, atol=1e-6)  # on its segment
    assert float(np.linalg.norm(c.route_point - c.building_point)) == pytest.approx(c.distance, abs=0.02)


def test_profile_takes_the_tallest_top_within_the_band() -> None:
    city = load_city(
        collection(
            feature({"type": "Polygon", "coordinates": [[[40, 1], [60, 1], [60, 21], [40, 21], [40, 1]]]}, height=30),
            feature({"type": "Polygon", "coordinates": [[[40, 4], [60, 4], [60, 9], [40, 9], [40, 4]]]}, height=50),
        )
    ).buildings  # coordinates used as metres: the profile works in the plane
    route = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 40.0]])
    prof = altitude_profile(route, city, band=2.5)
    assert len(prof.s) == 101 and prof.s[-1] == 100.0
    reach = math.sqrt(2.5**2 - 1.0**2)  # the footprint is 1 m off the route's line
    expected = np.where((prof.s >= 40 - reach) & (prof.s <= 60 + reach), 30.0, 0.0)  # the 50 m one is 4 m off
    assert np.array_equal(prof.tallest, expected)
    assert np.allclose(prof.route_alt, 10.0 + 0.3 * prof.s)
    wider = altitude_profile(route, city, band=4.5)
    assert wider.tallest.max() == 50.0


# --- the HTML map ---------------------------------------------------------------------------------------


def test_the_page_is_self_contained(example: tuple[dict[str, Any], City], tmp_path: Path) -> None:
    doc, city = example
    page = render_html(doc, city, tmp_path / "map.html").read_text()
    assert not re.search(r"<script[^>]+src=|<link\b|@import|url\((?!data:|#)", page)
    # the only addresses: the SVG namespace, Leaflet's attribution link and bug links in its CSS comments
    known = {"http://www.w3.org", "https://leafletjs.com", "https://bugs.chromium.org", "https://bugzilla.mozilla.org"}
    assert set(re.findall(r"https?://[\w.-]+", page)) <= known
    assert "Leaflet 1.9.4" in page and "L.map(" in page  # the vendored library, inline
    tiled = render_html(doc, city, tmp_path / "tiled.html", "https://tiles.example/{z}/{x}/{y}.png").read_text()
    assert "https://tiles.example/{z}/{x}/{y}.png" in tiled


@needs_chromium
def test_the_map_renders_offline_in_a_real_browser(example: tuple[dict[str, Any], City], tmp_path: Path) -> None:
    doc, city = example
    page = render_html(doc, city, tmp_path / "map.html")
    shot = tmp_path / "map.png"
    opened = open_offline(page, screenshot=shot, window=(1280, 900))
    assert opened.ready, opened.log[-2000:]
    assert opened.errors == []
    scene = build_scene(doc, city)
    assert opened.count("mp-building") == len(scene.near)  # one SVG path each
    assert opened.count("mp-route") == 1 and opened.count("mp-route-back") == 0
    assert opened.count("mp-waypoint") == len(doc["waypoints"])
    labels = re.findall(r'class="leaflet-tooltip mp-wp-label[^"]*"[^>]*><b>([\d, ]+)</b>', opened.dom)
    numbers = [int(n) for label in labels for n in label.split(",")]
    assert sorted(numbers) == list(range(len(doc["waypoints"])))  # every waypoint numbered, once
    assert len(re.findall(r'class="leaflet-marker-icon mp-pin mp-(home|goal)', opened.dom)) == 2
    assert opened.count("mp-closest") == 1 and f"{doc['clearance']['min_m']:.2f} m to building #" in opened.dom
    unsafe = not doc["failsafe_rtl"]["safe"]
    assert opened.count("mp-rtl") == opened.count("mp-rtl-building") == int(unsafe)
    assert 'id="mp-profile-route"' in opened.dom and "leaflet-control-scale" in opened.dom
    assert float(opened.attribute("data-mp-render-ms") or "inf") < 2000
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert image.shape == (900, 1280, 3)
    route_px = np.all(np.abs(image - ROUTE_RGB) < 40, axis=2).sum()
    assert route_px > 300, route_px  # the route is drawn, in its colour
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # buildings in many heights' colours


# measures, after the page ran, every element of the side panel that reaches past its content box or
# scrolls inside (a row cut off at the right edge), and the colour scale's two labels
_PANEL_PROBE = """<script>
window.addEventListener('load', () => setTimeout(() => {
  const side = document.getElementById('mp-side');
  const box = side.getBoundingClientRect();
  const right = box.left + side.clientWidth - parseFloat(getComputedStyle(side).paddingRight);
  const cut = [];
  for (const el of side.querySelectorAll('*')) {
    const b = el.getBoundingClientRect();
    if (b.right > right + 0.5 || (el.clientWidth > 0 && el.scrollWidth > el.clientWidth))
      cut.push(el.tagName + ': ' + el.textContent.slice(0, 80));
  }
  const html = document.documentElement;
  html.setAttribute('data-probe-side', side.scrollWidth + ' ' + side.clientWidth);
  html.setAttribute('data-probe-cut', cut.join(' | '));
  html.setAttribute('data-probe-scale', ['mp-height-min', 'mp-height-max'].map(
    id => document.getElementById(id).textContent).join(' | '));
  const row = [...side.querySelectorAll('#mp-info tr')].find(tr => tr.textContent.startsWith('min clearance'));
  html.setAttribute('data-probe-row', row.querySelector('td').innerText);
}, 300));
</script></body>"""


@needs_chromium
def test_long_side_panel_rows_wrap_and_stay_inside_the_panel(busan: Path, tmp_path: Path) -> None:
    # a file name with nothing to break at widened the table past the panel, cutting every row off at
    # its right edge: "min clearance 3.13 m to building #36 (way/47703" and no more
    city_path = tmp_path / ("busan_osm_export_with_a_name_long_enough_to_have_no_break_" + "x" * 30 + ".geojson")
    city_path.write_bytes(busan.read_bytes())
    doc, city = plan_document(city_path, start=(35.1364934, 129.101345, 10.0), goal=(35.1376841, 129.1018536, 20.0))
    page = render_html(doc, city, tmp_path / "map.html")
    probed = tmp_path / "probed.html"
    probed.write_text(page.read_text(encoding="utf-8").replace("</body>", _PANEL_PROBE), encoding="utf-8")
    opened = open_offline(probed, screenshot=tmp_path / "map.png", window=(1280, 900))
    assert opened.ready and opened.errors == [], opened.log[-2000:]
    scroll, client = (int(v) for v in (opened.attribute("data-probe-side") or "").split())
    assert scroll <= client, (scroll, client)  # nothing wider than the panel: no sideways scrolling
    assert opened.attribute("data-probe-cut") == "", opened.attribute("data-probe-cut")
    row = (opened.attribute("data-probe-row") or "").replace("\n", " ")
    building = doc["clearance"]["nearest_building"]
    assert f"{doc['clearance']['min_m']:.2f} m to {building}" in row and row.endswith("tracking margin)"), row
    # the legend's scale is the lowest and highest building read (the test's own read of the plan's region)
    tops = load_city(busan, region=tuple(doc["input"]["region"])).buildings.tops
    assert opened.attribute("data-probe-scale") == f"{tops.min():g} m | {tops.max():g} m"


def test_the_colour_scale_spans_the_files_buildings_even_with_none_near_the_route(tmp_path: Path) -> None:
    # two buildings, 8 m and 40 m, 50 m south of a route over open ground: none drawn within 20 m of it,
    # and the scale read 0-1; it is the file's heights, whatever the route passes
    lon, lat = 8.54, 47.37
    city_doc = collection(
        feature({"type": "Polygon", "coordinates": [square(lon, lat)]}, height=8),
        feature({"type": "Polygon", "coordinates": [square(lon + 0.0006, lat)]}, height=40),
    )
    path = tmp_path / "open.geojson"
    path.write_text(json.dumps(city_doc))
    doc, city = plan_document(path, start=(lat + 0.0006, lon, 10.0), goal=(lat + 0.0006, lon + 0.0008, 10.0))
    page = render_html(doc, city, tmp_path / "open.html", near_m=20.0).read_text(encoding="utf-8")
    assert "0 buildings within 20 m of the route" in page
    assert '<span id="mp-height-min">8 m</span><span id="mp-height-max">40 m</span>' in page


def test_a_buildings_colour_is_its_heights_place_between_the_files_lowest_and_highest(
    example: tuple[dict[str, Any], City],
) -> None:
    from matplotlib import colormaps

    from missionplan.views.html_map import payload
    from missionplan.views.panel import HEIGHT_COLOURS

    doc, city = example
    lo, hi = float(city.buildings.tops.min()), float(city.buildings.tops.max())
    assert hi - lo > 5  # the example's buildings differ in height
    data = payload(build_scene(doc, city))
    assert (data["heightScale"]["min"], data["heightScale"]["max"]) == (round(lo, 1), round(hi, 1))
    cmap = colormaps[HEIGHT_COLOURS]
    for _feature, top, _bottom, colour, *_ in data["buildings"]:
        expected = np.array(cmap((top - lo) / (hi - lo))[:3]) * 255
        assert np.abs(np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)]) - expected).max() <= 3, colour


@needs_chromium
def test_the_browser_check_sees_errors_and_has_no_network(example: tuple[dict[str, Any], City], tmp_path: Path) -> None:
    """The negative control: a page that fetches from the network and throws must fail the check."""
    doc, city = example
    page = render_html(doc, city, tmp_path / "map.html").read_text()
    broken = page.replace("</body>", '<img src="https://example.com/x.png"><script>missing();</script></body>')
    (tmp_path / "broken.html").write_text(broken)
    opened = open_offline(tmp_path / "broken.html")
    assert opened.ready  # the map itself still drew
    assert any("https://example.com/x.png" in e for e in opened.errors), opened.errors
    assert any("missing is not defined" in e for e in opened.errors), opened.errors


@needs_chromium
def test_tiles_are_fetched_only_when_given_and_fail_gracefully_offline(
    example: tuple[dict[str, Any], City], tmp_path: Path
) -> None:
    doc, city = example
    opened = open_offline(render_html(doc, city, tmp_path / "map.html", "https://tiles.invalid/{z}/{x}/{y}.png"))
    assert opened.ready and opened.errors == []  # a missing tile is not a page error ...
    assert int(opened.attribute("data-mp-tile-errors") or 0) > 0  # ... but it was asked for, and failed
    assert re.search(r'<p id="mp-tile-note" class="mp-warnings">', opened.dom)  # the note is shown (not hidden)
    assert opened.count("mp-building") > 0  # and the buildings are drawn all the same
    plain = open_offline(render_html(doc, city, tmp_path / "plain.html"))
    assert plain.attribute("data-mp-tile-errors") is None and plain.count("leaflet-tile") == 0
    assert opened.count("leaflet-tile") > 0  # (the check above would see tiles)


@needs_chromium
def test_round_trip_rejected_features_fence_and_volumes(
    annotated: tuple[dict[str, Any], City, Path], tmp_path: Path
) -> None:
    doc, city, _ = annotated
    assert doc["stops"] and doc["input"]["rejected"][0]["feature"] == 240
    opened = open_offline(render_html(doc, city, tmp_path / "map.html"))
    assert opened.ready and opened.errors == []
    assert opened.count("mp-route") == 1 and opened.count("mp-route-back") == 1
    assert opened.count("mp-rejected") == 1 and opened.count("mp-fence") == 1 and opened.count("mp-volume") == 2
    assert "1 feature(s) of the file were rejected" in opened.dom
    last = len(doc["waypoints"]) - 1
    assert f"<b>0, {last}</b>" in opened.dom  # home is labelled once, with both its waypoints


# --- the mission sheet ----------------------------------------------------------------------------------


def _svg_path_vertices(root: ET.Element, gid: str) -> np.ndarray:
    group = root.find(f".//{{http://www.w3.org/2000/svg}}g[@id='{gid}']")
    assert group is not None, f"no element {gid} in the SVG"
    path = group.find("{http://www.w3.org/2000/svg}path")
    assert path is not None
    numbers = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", path.get("d", ""))]
    return np.array(numbers).reshape(-1, 2)


def test_sheet_svg_has_the_profile_and_the_route(example: tuple[dict[str, Any], City], tmp_path: Path) -> None:
    doc, city = example
    svg = render_sheet(doc, city, tmp_path / "sheet.svg")
    root = ET.parse(svg).getroot()
    texts = " ".join(t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}text"))
    for label in ("altitude above home (m)", "distance along the route over the ground (m)", "east of home (m)"):
        assert label in texts
    assert "min clearance" in texts and "failsafe RTL" in texts  # the figures table

    wps = np.array([[w["e"], w["n"], w["u"]] for w in doc["waypoints"]])
    ground = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wps[:, :2], axis=0).T))])
    route = _svg_path_vertices(root, "mp-profile-route")
    assert len(route) == len(wps)
    assert np.all(np.diff(route[:, 0]) >= 0)
    # SVG y grows downwards: the line's y is an affine, decreasing function of the waypoints' altitude
    fit_y = np.polyfit(wps[:, 2], route[:, 1], 1)
    assert fit_y[0] < 0 and np.allclose(np.polyval(fit_y, wps[:, 2]), route[:, 1], atol=0.05)
    fit_x = np.polyfit(ground, route[:, 0], 1)  # and x an increasing one of the distance over the ground
    assert fit_x[0] > 0 and np.allclose(np.polyval(fit_x, ground), route[:, 0], atol=0.05)

    obstacles = _svg_path_vertices(root, "mp-profile-obstacles")
    assert len(obstacles) == len(np.arange(0, ground[-1], 1.0)) + 1  # one sample a metre, and the end
    assert obstacles[:, 1].min() < obstacles[:, 1].max()  # buildings under the route: not flat
    assert len(_svg_path_vertices(root, "mp-top-route")) == len(wps)
    assert root.find(".//{http://www.w3.org/2000/svg}g[@id='mp-profile-min-alt']") is not None


def test_sheet_png_and_pdf(example: tuple[dict[str, Any], City], tmp_path: Path) -> None:
    doc, city = example
    image = np.asarray(Image.open(render_sheet(doc, city, tmp_path / "sheet.png")).convert("RGB")).astype(int)
    assert image.shape[0] > 1000 and image.shape[1] > 1500  # A4 landscape at 150 dpi
    assert image.std() > 20  # not blank
    assert np.all(np.abs(image - ROUTE_RGB) < 30, axis=2).sum() > 1000  # the route, top view and profile
    pdf = render_sheet(doc, city, tmp_path / "sheet.pdf").read_bytes()
    assert pdf.startswith(b"%PDF-") and len(re.findall(rb"/Type /Page\b", pdf)) == 1
    with pytest.raises(ViewError, match=r"\.png, \.svg or \.pdf"):
        render_sheet(doc, city, tmp_path / "sheet.jpg")


def test_a_plain_result_document_renders(tmp_path: Path) -> None:
    """``result.to_dict()`` straight from the Python API: no failsafe-RTL or mission section, numpy values."""
    result = missionplan.plan(EXAMPLE)
    doc = result.to_dict()
    page = render_html(doc, result.city, tmp_path / "map.html").read_text()
    assert "failsafe RTL" not in page.split('id="mp-data"')[0]  # no row for a check that was not made
    svg = render_sheet(doc, result.city, tmp_path / "sheet.svg").read_text()
    assert 'id="mp-profile-route"' in svg and 'id="mp-profile-obstacles"' in svg


# --- missionplan show ------------------------------------------------------------------------------------


def test_show_renders_a_saved_plan(
    example: tuple[dict[str, Any], City], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc, _ = example
    saved = tmp_path / "plan.json"
    saved.write_text(json.dumps(doc))
    outputs = ["-o", str(tmp_path / "m.html"), "-o", str(tmp_path / "s.svg")]
    code = show_main([str(saved), "--geojson", str(EXAMPLE), *outputs])
    assert code == 0, capsys.readouterr().err
    assert "mp-data" in (tmp_path / "m.html").read_text()
    assert 'id="mp-profile-route"' in (tmp_path / "s.svg").read_text()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "cannot read"),
        ("{not json", "is not valid JSON"),
        (json.dumps({"error": "no path: ...", "exit_code": 3, "kind": "NoPath"}), "error document"),
        (json.dumps({"algorithm": "astar"}), "not a missionplan --json result"),
    ],
)
def test_show_refuses_what_is_not_a_plan(
    content: str | None, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = tmp_path / "plan.json"
    if content is not None:
        saved.write_text(content)
    assert show_main([str(saved), "--geojson", str(EXAMPLE), "-o", str(tmp_path / "m.html")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("missionplan: error: ") and message in err and "Traceback" not in err
    assert not (tmp_path / "m.html").exists()


def test_show_refuses_another_city_and_unknown_formats(
    example: tuple[dict[str, Any], City], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc, _ = example
    saved = tmp_path / "plan.json"
    saved.write_text(json.dumps(doc))
    other = tmp_path / "other.geojson"
    other.write_text(json.dumps(collection(feature({"type": "Polygon", "coordinates": [square(8.5, 47.3)]}))))
    assert show_main([str(saved), "--geojson", str(other), "-o", str(tmp_path / "m.html")]) == 2
    assert "does not match the plan" in capsys.readouterr().err
    assert show_main([str(saved), "--geojson", str(EXAMPLE), "-o", str(tmp_path / "m.jpg")]) == 2
    assert ".html" in capsys.readouterr().err

"""A whole batch on one offline HTML page: every mission's route, its intent volumes, and a time slider.

    missionplan show OUT_DIR --city CITY -o batch.html

Reads what ``missionplan batch`` wrote (OUT/results.jsonl, OUT/intents/ID.json and, with
``--deconflict``, OUT/deconflict.json). Each vehicle's estimated position is worked out here, from
the same timeline the batch declared its intents with (``traffic.timing``), one sample a second
from its departure; the page's script only interpolates between the samples. Inline assets only,
as the single mission's map (``html_map``): nothing is fetched unless tiles are given.
"""

from __future__ import annotations

import html
import json
import math
import os
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps

from geo.city import City
from missionplan.batch.run import DECONFLICT, RESULTS, intent_path, read_results
from missionplan.errors import BadInput
from missionplan.traffic.intents import Intent, read_intents
from missionplan.traffic.route import PlannedRoute
from missionplan.traffic.timing import Kinematics, Timeline, timeline
from missionplan.views.html_map import LEAFLET_VERSION, PAGE_HEAD, STATIC, _hex, _latlngs, _leaflet_css
from missionplan.views.panel import HEIGHT_COLOURS
from missionplan.views.scene import (
    NEAR_M,
    ViewError,
    buildings_near,
    check_city_matches,
    check_document,
    height_fraction,
    height_range,
    plan_rules,
    read_plan_city,
)
from missionplan.views.source import height_source, source_features

STEP_S = 1.0  # seconds between the embedded positions
DIGITS = 7  # lat/lon decimals of routes and positions: about 1 cm, the documents' own precision
# a colour per mission, cycled; no red: red marks the conflicts
PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#393b79",
    "#637939",
)
CONFLICT = "#d62728"


def batch_map(
    out_dir: str | os.PathLike[str],
    city: City | str | os.PathLike[str] | None = None,
    *,
    tiles_url: str | None = None,
    tiles_attribution: str | None = None,
    near_m: float = NEAR_M,
) -> str:
    """The whole HTML page of the batch in ``out_dir``. ``city``: the City, or its GeoJSON file;
    None reads the file the plans name (their ``input.source``)."""
    out = Path(out_dir)
    lines = read_lines(out / RESULTS)
    planned = [d for d in lines if "error" not in d]
    if not planned:
        raise ViewError(f"{out / RESULTS}: no planned mission to show")
    for d in planned:
        try:
            check_document(d)
        except ViewError as exc:
            raise ViewError(f"{out / RESULTS}: mission {d.get('id')!r}: {exc}") from None
    loaded = _city(city, planned)
    for d in planned:
        check_city_matches(d, loaded)
    data = payload(out, lines, loaded, near_m)
    data["tiles"] = {"url": tiles_url, "attribution": tiles_attribution or ""} if tiles_url else None
    # "<" never occurs in JSON outside strings; escaped inside them, no "</script>" can end the block
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    return _TEMPLATE.format(
        title=html.escape(data["title"]),
        leaflet_css=_leaflet_css(),
        map_css=(STATIC / "map.css").read_text(encoding="utf-8"),
        batch_css=(STATIC / "batch.css").read_text(encoding="utf-8"),
        leaflet_js=(STATIC / "leaflet" / "leaflet.js").read_text(encoding="utf-8"),
        common_js=(STATIC / "common.js").read_text(encoding="utf-8"),
        batch_js=(STATIC / "batch.js").read_text(encoding="utf-8"),
        data=blob,
        side=side_panel(data),
        version=LEAFLET_VERSION,
    )


def write_batch_map(
    out_dir: str | os.PathLike[str],
    path: str | os.PathLike[str],
    city: City | str | os.PathLike[str] | None = None,
    **options: Any,
) -> Path:
    """Write ``batch_map`` to ``path``; returns the path written."""
    page = batch_map(out_dir, city, **options)
    target = Path(path)
    try:
        target.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise ViewError(f"cannot write {target}: {exc.strerror or exc}") from None
    return target


def read_lines(path: Path) -> list[dict[str, Any]]:
    """The complete lines of a results.jsonl, in its order (a line cut off by an interruption is skipped)."""
    if not path.is_file():
        raise ViewError(f"cannot read {path}: no such file (is it a missionplan batch --out?)")
    return list(read_results(path))


def payload(out: Path, lines: Sequence[Mapping[str, Any]], city: City, near_m: float = NEAR_M) -> dict[str, Any]:
    """The JSON the page's script draws from: lat/lon in Leaflet's [lat, lon] order, times in ms since 1970."""
    planned = [d for d in lines if "error" not in d]
    missions = [_mission(d, out, PALETTE[k % len(PALETTE)]) for k, d in enumerate(planned)]
    starts = [m["depart"] for m in missions]
    ends = [m["depart"] + 1000.0 * m["track"]["t"][-1] for m in missions]
    figures = _figures(out / DECONFLICT)
    source = Path(str((planned[0].get("input") or {}).get("source") or city.source)).name
    return {
        "title": f"missionplan batch: {len(planned)} of {len(lines)} missions over {source}",
        "start": min(starts),
        "end": max(ends),
        "step": STEP_S,
        "missions": missions,
        "failed": [{"id": str(d["id"]), "error": str(d["error"])} for d in lines if "error" in d],
        "conflicts": [_conflict(c) for c in (figures or {}).get("conflicts_as_asked") or []],
        "figures": figures,
        "buildings": _buildings(city, planned, near_m),
        "colours": {"conflict": CONFLICT},
    }


def _mission(doc: Mapping[str, Any], out: Path, colour: str) -> dict[str, Any]:
    ident = str(doc["id"])
    route = PlannedRoute.from_document(doc)
    flight = flight_of(doc)
    depart = _ms(str(doc["depart"])) if doc.get("depart") else None
    if depart is None:
        raise ViewError(f"mission {ident!r} has no departure time (a results.jsonl of an older missionplan?)")
    ts = np.append(np.arange(0.0, flight.duration, STEP_S), flight.duration)
    at = flight.position(ts)
    lon, lat = route.frame.en_to_lonlat(at[:, 0], at[:, 1])
    decon = doc.get("deconfliction") or {}
    return {
        "id": ident,
        "colour": colour,
        "depart": depart,
        "departText": str(doc["depart"]),
        # the waypoints as the document gives them: what the vehicle is sent
        "route": [[float(w["lat"]), float(w["lon"])] for w in doc["waypoints"]],
        "track": {
            "t": [round(float(t), 3) for t in ts],
            "lat": [round(float(v), DIGITS) for v in lat],
            "lon": [round(float(v), DIGITS) for v in lon],
            "alt": [round(float(v), 1) for v in at[:, 2]],
        },
        "length": _number((doc.get("metrics") or {}).get("path_length_m")),
        "resolution": decon.get("resolution"),
        "delay": _number(decon.get("delay_s")),
        "extra": _number(decon.get("extra_length_m")),
        "conflictedWith": [str(c) for c in decon.get("conflicted_with") or []],
        "volumes": _volumes(_intent(out, ident)),
    }


def flight_of(doc: Mapping[str, Any]) -> Timeline:
    """The mission's timeline as the batch declared its intent: the generic autopilot at the plan's speed."""
    route = PlannedRoute.from_document(doc)
    speed = (doc.get("params") or {}).get("speed")
    return timeline(route, Kinematics.of(None, float(speed) if speed else None), stops=route.stops)


def _intent(out: Path, ident: str) -> Intent | None:
    path = intent_path(out, ident)
    if not path.is_file():
        return None
    try:
        found = read_intents(path)
    except BadInput as exc:
        raise ViewError(str(exc)) from None
    return found[0] if found else None


def _volumes(intent: Intent | None) -> list[dict[str, Any]]:
    if intent is None:
        return []
    return [
        {
            "latlngs": [[round(float(y), DIGITS), round(float(x), DIGITS)] for x, y in v.outline.exterior.coords],
            "from": v.start.timestamp() * 1000.0,
            "until": v.end.timestamp() * 1000.0,
            "lower": round(v.lower_w84, 1),
            "upper": round(v.upper_w84, 1),
        }
        for v in intent.volumes
    ]


def _conflict(c: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "a": str(c["a"]),
        "b": str(c["b"]),
        "lat": float(c["lat"]),
        "lon": float(c["lon"]),
        "from": _ms(str(c["from"])),
        "until": _ms(str(c["until"])),
        "fromText": str(c["from"]),
        "untilText": str(c["until"]),
    }


def _figures(path: Path) -> dict[str, Any] | None:
    """deconflict.json, None without --deconflict."""
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ViewError(f"cannot read {path}: {exc}") from None
    return doc if isinstance(doc, dict) else None


def _buildings(city: City, docs: Sequence[Mapping[str, Any]], near_m: float) -> list[list[Any]]:
    """The buildings within ``near_m`` of any route, as the single map's rows (html_map.payload)."""
    b = city.buildings
    near: set[int] = set()
    for d in docs:
        route = PlannedRoute.from_document(d)
        near.update(int(i) for i in buildings_near(b, route.frame, route.waypoints, near_m))
    index = np.array(sorted(near), np.int64)
    scale = height_range(b)  # the file's buildings: the same colour means the same height
    cmap = colormaps[HEIGHT_COLOURS]
    rules = plan_rules(docs[0].get("params") or {})
    features = source_features(None, city)
    return [
        [
            int(b.feature_index[i]),
            round(float(b.tops[i]), 1),
            round(float(b.bottoms[i]), 1),
            _hex(cmap(float(f))),
            height_source(features, int(b.feature_index[i]), rules),
            b.names[int(i)],
            _latlngs(b.footprints[i]),
        ]
        for i, f in zip(index, height_fraction(b.tops[index], scale), strict=True)
    ]


def _city(city: City | str | os.PathLike[str] | None, docs: Sequence[Mapping[str, Any]]) -> City:
    """The city, read (when given as a file, or named by the plans) with the plans' own height rules, over the
    region they read (a batch reads one, the same for all its plans)."""
    if isinstance(city, City):
        return city
    source = city if city is not None else (docs[0].get("input") or {}).get("source")
    if not source:
        raise ViewError("the plans do not name their city: give its file")
    return read_plan_city(docs[0], source)


def side_panel(data: Mapping[str, Any]) -> str:
    """The title, the deconfliction's figures, the missions and the conflicts as asked (static HTML)."""
    e = html.escape
    rows = [("missions", f"{len(data['missions'])} planned, {len(data['failed'])} not")]
    figures = data.get("figures")
    if figures:
        kinds = ", ".join(f"{n} {k}" for k, n in (figures.get("resolutions") or {}).items() if n)
        rows += [
            (
                "conflicting pairs",
                f"{figures.get('conflicting_pairs_before')} as asked, "
                f"{figures.get('conflicting_pairs_after')} after deconfliction",
            ),
            ("resolutions", kinds or "-"),
            ("total delay", f"{_num_text(figures.get('total_delay_s'))} s"),
            ("extra length", f"{_num_text(figures.get('extra_length_m'))} m"),
        ]
    else:
        rows.append(("deconfliction", "none (planned without --deconflict)"))
    info = "".join(f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in rows)
    missions = "".join(
        f'<tr class="mp-mission-row" data-mission="{e(m["id"])}"><td><span class="mp-swatch" '
        f'style="background:{m["colour"]}"></span>{e(m["id"])}</td>'
        f'<td title="{e(m["departText"])}">{_clock(m["depart"])}</td>'
        f"<td>{e(m['resolution'] or '-')}</td><td>{_opt(m['delay'], 's')}</td><td>{_opt(m['extra'], 'm')}</td></tr>"
        for m in data["missions"]
    )
    failed = "".join(
        f'<tr class="mp-failed-row" data-mission="{e(f["id"])}"><td>{e(f["id"])}</td>'
        f'<td colspan="4">{e(f["error"])}</td></tr>'
        for f in data["failed"]
    )
    conflicts = "".join(
        f'<li class="mp-conflict-row">{e(c["a"])} × {e(c["b"])}: {e(c["fromText"])} to {e(c["untilText"])}</li>'
        for c in data["conflicts"]
    )
    return "\n".join(
        [
            f'<h1 id="mp-title">{e(str(data["title"]))}</h1>',
            f'<table id="mp-info">{info}</table>',
            '<table id="mp-missions"><tr><th>id</th><th>depart (UTC)</th><th>resolution</th><th>delay</th>'
            f"<th>extra</th></tr>{missions}{failed}</table>",
            (
                '<div id="mp-conflicts-as-asked"><b>conflicts as asked</b> <span class="mp-hint">(each mission at '
                f"its earliest departure, before deconfliction)</span><ul>{conflicts}</ul></div>"
                if conflicts
                else ""
            ),
            '<p id="mp-tile-note" class="mp-warnings" hidden>base tiles could not be loaded (offline?); '
            "the buildings are drawn all the same</p>",
            '<p class="mp-hint">Move the slider (or play) to see where each vehicle is expected: its intent '
            "volumes are outlined faintly, and stand out while the time is inside their window. Red marks: "
            "where two missions as asked would have met.</p>",
        ]
    )


def _ms(text: str) -> float:
    """An RFC 3339 time as milliseconds since 1970 (UTC)."""
    try:
        moment = datetime.fromisoformat(text.replace("Z", "+00:00").replace("z", "+00:00"))
    except ValueError:
        raise ViewError(f"{text!r} is not an RFC 3339 time") from None
    return (moment if moment.tzinfo else moment.replace(tzinfo=UTC)).timestamp() * 1000.0


def _clock(ms: float) -> str:
    return datetime.fromtimestamp(ms / 1000.0, UTC).strftime("%Y-%m-%d %H:%M:%S")


def _number(value: Any) -> float | None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok else None


def _num_text(value: Any) -> str:
    number = _number(value)
    return "?" if number is None else f"{number:.1f}"


def _opt(value: float | None, unit: str) -> str:
    return "-" if value is None else f"{value:.1f} {unit}"


_TEMPLATE = (
    PAGE_HEAD
    + """<style>
{leaflet_css}
</style>
<style>
{map_css}
</style>
<style>
{batch_css}
</style>
</head>
<body>
<div id="mp-page">
<div id="mp-main">
<aside id="mp-side">
{side}
</aside>
<div id="mp-map" role="application" aria-label="batch map"></div>
</div>
<div id="mp-timebar">
<button type="button" id="mp-play" aria-label="play">play</button>
<input type="range" id="mp-time" min="0" max="1" step="1" value="0" aria-label="time">
<output id="mp-clock" for="mp-time"></output>
<label>speed <select id="mp-speed"><option value="1">1×</option><option value="10" selected>10×</option>
<option value="60">60×</option></select></label>
</div>
</div>
<script>
{leaflet_js}
</script>
<script type="application/json" id="mp-data">{data}</script>
<script>
{common_js}
</script>
<script>
{batch_js}
</script>
</body>
</html>
"""
)

"""The map page's side panel: title, the figures an operator checks, warnings, and the legend (static HTML)."""

from __future__ import annotations

from collections.abc import Mapping
from html import escape
from typing import Any

from missionplan.views import zones as airspace
from missionplan.views.scene import Scene

HEIGHT_COLOURS = "viridis"  # the buildings' colour map: no red in it, red is the route's
ROUTE, BACK, CLOSEST, RTL = "#e41a1c", "#ff7f00", "#ff00ff", "#b30000"
REJECTED, FENCE, VOLUME = "#e6007e", "#1f5fd6", "#0086b3"
COLOURS = {
    "route": ROUTE,
    "back": BACK,
    "closest": CLOSEST,
    "rtl": RTL,
    "rejected": REJECTED,
    "fence": FENCE,
    "volume": VOLUME,
    "zoneFence": airspace.ZONE_FENCE,
}


def side_panel(scene: Scene, data: Mapping[str, Any]) -> str:
    rows = "".join(f"<tr><th>{escape(k)}</th><td>{escape(v)}</td></tr>" for k, v in info_rows(scene))
    warnings = "".join(f"<li>{escape(w)}</li>" for w in warning_lines(scene))
    return "\n".join(
        [
            f'<h1 id="mp-title">{escape(str(data["title"]))}</h1>',
            f'<table id="mp-info">{rows}</table>',
            f'<ul id="mp-warnings" class="mp-warnings">{warnings}</ul>' if warnings else "",
            '<p id="mp-tile-note" class="mp-warnings" hidden>base tiles could not be loaded (offline?); '
            "the buildings are drawn all the same</p>",
            _legend(data),
            _zones(scene),
            '<p class="mp-hint">Hover a building for its height and where it came from; click a waypoint for its '
            "position. Layers: top right. The strip below is the altitude profile along the route.</p>",
        ]
    )


def info_rows(scene: Scene) -> list[tuple[str, str]]:
    doc = scene.doc
    m, c = doc["metrics"], doc.get("clearance") or {}
    params = doc.get("params") or {}
    rows = [("algorithm", str(doc.get("algorithm", "?")))]
    if _num(m.get("path_length_m")):
        rows.append(("path length", f"{m['path_length_m']:.1f} m"))
    rows.append(("waypoints", f"{len(doc['waypoints'])}" + (", a round trip" if scene.legs[1] is not None else "")))
    if _num(c.get("min_m")):
        rows.append(
            (
                "min clearance",
                f"{c['min_m']:.2f} m to {c.get('nearest_building')} (the plan keeps "
                f"{scene.band_m:g} m: safety {params.get('safety_distance', '?')} m + tracking margin)",
            )
        )
    if _num(m.get("max_altitude_m")):
        rows.append(
            (
                "max altitude",
                f"{m['max_altitude_m']:.1f} m above home (limits "
                f"{params.get('min_alt', '?')}-{params.get('max_alt', '?')} m)",
            )
        )
    cons = doc.get("constraints") or {}
    rows.append(("constraints", "OK" if cons.get("ok") else f"{len(cons.get('violations') or [])} violated"))
    rtl = doc.get("failsafe_rtl")
    if isinstance(rtl, Mapping):
        verdict = "clears every building" if rtl.get("safe") else f"would hit {rtl.get('building')}"
        rows.append(
            (
                "failsafe RTL",
                f"at {rtl.get('return_alt_m')} m ({rtl.get('source')}) {verdict}; "
                f"safe from {rtl.get('needed_return_alt_m')} m",
            )
        )
    mission = doc.get("mission")
    if isinstance(mission, Mapping):
        rows.append(("mission", f"{len(mission.get('items') or [])} items, ends with {mission.get('end')}"))
    upload = doc.get("upload")
    if isinstance(upload, Mapping):
        rows.append(
            (
                "upload",
                f"{upload.get('autopilot')} via {upload.get('backend')}: "
                + ("verified" if upload.get("verified") else "NOT verified"),
            )
        )
    zone_row = airspace.summary(doc)
    if zone_row is not None:
        rows.append(("airspace", zone_row))
    fence_row = airspace.fence_summary(doc)
    if fence_row is not None:
        rows.append(("zone fence", fence_row))
    source = (doc.get("input") or {}).get("source", scene.city.source)
    rows.append(("city", f"{source}: {len(scene.city.buildings)} buildings"))
    rows.append(("drawn", f"{len(scene.near)} buildings within {scene.near_m:g} m of the route"))
    origin = doc["frame"]["origin"]
    rows.append(("home", f"{origin['lat']:.7f}, {origin['lon']:.7f}; altitudes are metres above home"))
    return rows


def warning_lines(scene: Scene) -> list[str]:
    doc = scene.doc
    out = [str(w) for w in doc.get("warnings") or []]
    out += [f"constraint: {v}" for v in (doc.get("constraints") or {}).get("violations") or []]
    rtl = doc.get("failsafe_rtl")
    if isinstance(rtl, Mapping) and not rtl.get("safe", True):
        out.append(
            f"a failsafe RTL at {rtl.get('return_alt_m')} m would pass {rtl.get('worst_clearance_m')} m "
            f"from {rtl.get('building')}; a safe return altitude is {rtl.get('needed_return_alt_m')} m"
        )
    rejected = (doc.get("input") or {}).get("rejected") or []
    if rejected:
        out.append(
            f"{len(rejected)} feature(s) of the file were rejected and are no obstacle to the planner "
            f"({len(scene.rejected)} near the route, outlined)"
        )
    out += airspace.warnings(doc)
    unreadable = (doc.get("input") or {}).get("height_unreadable") or []
    if unreadable:
        out.append(
            f"{len(unreadable)} building(s) have heights that cannot be read and are kept at a conservative height "
            f"(up to {max(float(u.get('height_m', 0.0)) for u in unreadable):.1f} m)"
        )
    return out


def _legend(data: Mapping[str, Any]) -> str:
    grad = ",".join(f"{c} {100 * f:.0f}%" for f, c in data["heightScale"]["stops"])
    keys = [(_line(ROUTE), "route")]
    if data["back"]:
        keys.append((_line(BACK, "dashed"), "the way back"))
    keys += [
        ('<span class="mp-key-dot"></span>', "waypoint: number, altitude above home"),
        (
            '<span class="mp-pin mp-home mp-key-pin">H</span><span class="mp-pin mp-goal mp-key-pin">G</span>',
            "home (start), goal",
        ),
    ]
    optional = [
        ("closest", _line(CLOSEST), "smallest clearance to a building"),
        ("rtl", _line(RTL, "dotted"), "failsafe RTL that would hit a building"),
        ("rejected", _box(REJECTED, "dashed"), "rejected feature (not an obstacle)"),
        ("fence", _box(FENCE, "dashed"), "geofence"),
        ("volumes", _box(VOLUME), "operational volume"),
    ]
    keys += [(sym, text) for key, sym, text in optional if data.get(key)]
    keys += _zone_keys(data)
    items = "".join(f'<div class="mp-key">{sym}<span>{escape(text)}</span></div>' for sym, text in keys)
    scale = data["heightScale"]
    return (
        f'<div id="mp-legend"><b>building height</b> <span class="mp-hint">(the file\'s buildings, lowest to '
        f'highest)</span><div class="mp-gradient" style="background:linear-gradient(to right,{grad})"></div>'
        f'<div class="mp-gradient-labels"><span id="mp-height-min">{scale["min"]:g} m</span>'
        f'<span id="mp-height-max">{scale["max"]:g} m</span></div>{items}</div>'
    )


def _zone_keys(data: Mapping[str, Any]) -> list[tuple[str, str]]:
    """A key for each restriction the zones have, in the schema's order, and for the looks they take."""
    drawn = data.get("zones") or []
    present = {z["restriction"] for z in drawn}
    keys = [
        (_fill(colour), f"UAS zone: {airspace.RESTRICTION_WORDS[r]} ({r})")
        for r, colour in airspace.RESTRICTION_COLOURS.items()
        if r in present
    ]
    if any(not z["applies"] for z in drawn):
        keys.append((_fill("#999999", "dashed", 0.25), "zone that does not apply at the flight's time"))
    if any(z["crossed"] for z in drawn):
        keys.append(('<span class="mp-zone-mark mp-key-mark">!</span>', "zone the route crosses"))
    if data.get("zoneFence"):
        keys.append((_box(airspace.ZONE_FENCE, "dashed"), "zone fence exclusion (uploaded)"))
    return keys


def _zones(scene: Scene) -> str:
    """The zones near the route, one row each, and what the reading of the zone files left out."""
    section = airspace.airspace(scene.doc)
    if section is None:
        return ""
    rows = []
    for z in airspace.zones(scene.doc):
        status = str(z.get("status", ""))
        swatch = _fill(
            airspace.colour(z.get("restriction")), "dashed" if status == airspace.NOT_APPLICABLE else "solid"
        )
        rows.append(
            f'<tr class="mp-zone-row mp-zone-status-{airspace.css_name(status)}" '
            f'data-zone="{escape(str(z.get("identifier", "")))}">'
            f"<td>{swatch}{escape(airspace.label(z))}</td><td>{escape(str(z.get('restriction', '')))}</td>"
            f"<td>{escape(status)}</td><td>{escape(airspace.distance_text(z))}</td></tr>"
        )
    table = (
        '<table id="mp-zones"><tr><th>zone</th><th>restriction</th><th>status</th><th>distance</th></tr>'
        + "".join(rows)
        + "</table>"
        if rows
        else '<p class="mp-hint">no zone near the route</p>'
    )
    malformed = section.get("malformed") or []
    extra = [airspace.window_text(scene.doc), f"{len(malformed)} malformed zone(s) left out"]
    extra += [str(n) for n in section.get("notes") or []]
    notes = "".join(f"<li>{escape(n)}</li>" for n in extra if n)
    return (
        f'<div id="mp-airspace"><b>UAS zones</b> <span class="mp-hint">(hover a zone on the map for its limits and '
        f'when it applies)</span>{table}<ul id="mp-zone-notes" class="mp-hint">{notes}</ul></div>'
    )


def _fill(colour: str, style: str = "solid", opacity: float = 0.45) -> str:
    return (
        f'<span class="mp-key-box" style="border:2px {style} {colour};background:{colour}'
        f'{round(opacity * 255):02x}"></span>'
    )


def _line(colour: str, style: str = "solid") -> str:
    return f'<span class="mp-key-line" style="border-top:4px {style} {colour}"></span>'


def _box(colour: str, style: str = "solid") -> str:
    return f'<span class="mp-key-box" style="border:2px {style} {colour}"></span>'


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)

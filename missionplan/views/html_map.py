"""The mission as one self-contained, offline HTML page: Leaflet (vendored), the scene, a profile strip.

Everything is inline (Leaflet's script, its styles with their images as data URIs, the data as
JSON), so the file opens from a USB stick on a field laptop with no network. Base tiles are
fetched only when a tile URL is given; without one the buildings alone make the map.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from shapely.geometry import shape

from geo.city import City
from missionplan.views.panel import COLOURS, HEIGHT_COLOURS, side_panel
from missionplan.views.profile_svg import profile_svg
from missionplan.views.scene import (
    NEAR_M,
    Scene,
    ViewError,
    altitude_profile,
    build_scene,
    height_fraction,
    height_range,
    place_labels,
)
from missionplan.views.zones import map_zone_fence, map_zones

STATIC = Path(__file__).parent / "static"
LEAFLET_VERSION = "1.9.4"
DIGITS = 6  # lat/lon decimals for footprints: about 0.1 m


def render_html(
    doc: Mapping[str, Any],
    city: City,
    path: str | os.PathLike[str],
    tiles_url: str | None = None,
    *,
    tiles_attribution: str | None = None,
    geojson: Mapping[str, Any] | None = None,
    near_m: float = NEAR_M,
) -> Path:
    """Write the interactive map of a plan document over its city; returns the path written.

    ``tiles_url`` is a Leaflet tile template (``https://.../{z}/{x}/{y}.png``); without it no
    request leaves the page. ``geojson`` is the parsed city file when the city was loaded
    from a dict (it gives the height tags and the rejected features' geometry).
    """
    scene = build_scene(doc, city, geojson=geojson, near_m=near_m)
    page = html_page(scene, tiles_url, tiles_attribution)
    target = Path(path)
    try:
        target.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise ViewError(f"cannot write {target}: {exc.strerror or exc}") from None
    return target


def html_page(scene: Scene, tiles_url: str | None = None, tiles_attribution: str | None = None) -> str:
    data = payload(scene, tiles_url, tiles_attribution)
    title = data["title"]
    prof = altitude_profile(scene.route, scene.near_enu, scene.band_m, ground=scene.ground)
    params = scene.doc.get("params") or {}
    strip = profile_svg(prof, scene.stops, float(params.get("min_alt", 0)), float(params.get("max_alt", 120)))
    # "<" never occurs in JSON outside strings; escaped inside them, no "</script>" can end the block
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    return _TEMPLATE.format(
        title=html.escape(title),
        leaflet_css=_leaflet_css(),
        map_css=(STATIC / "map.css").read_text(encoding="utf-8"),
        leaflet_js=(STATIC / "leaflet" / "leaflet.js").read_text(encoding="utf-8"),
        common_js=(STATIC / "common.js").read_text(encoding="utf-8"),
        map_js=(STATIC / "map.js").read_text(encoding="utf-8"),
        data=blob,
        profile=strip,
        side=side_panel(scene, data),
        version=LEAFLET_VERSION,
    )


def payload(scene: Scene, tiles_url: str | None = None, tiles_attribution: str | None = None) -> dict[str, Any]:
    """The JSON the page's script draws from: lat/lon everywhere, Leaflet's [lat, lon] order."""
    doc, city, frame = scene.doc, scene.city, scene.frame
    k = scene.turn_back
    b = city.buildings
    scale = height_range(b)  # the file's buildings, not only those drawn: the same colour means the same height
    cmap = colormaps[HEIGHT_COLOURS]
    colours = [_hex(cmap(float(f))) for f in height_fraction(b.tops[scene.near], scale)]
    buildings = [
        [
            int(b.feature_index[i]),
            round(float(b.tops[i]), 1),
            round(float(b.bottoms[i]), 1),
            colours[k],
            scene.how[k],
            b.names[int(i)],
            _latlngs(b.footprints[i]),
        ]
        for k, i in enumerate(scene.near)
    ]
    seqs = scene.mission_seq()
    labels = place_labels(scene.route)
    waypoints = [[*_ll(p), round(float(p[2]), 1), i, seqs[i], labels[i]] for i, p in enumerate(scene.route_lla)]
    data: dict[str, Any] = {
        "title": _title(doc, city),
        "colours": COLOURS,
        "tiles": {"url": tiles_url, "attribution": tiles_attribution or ""} if tiles_url else None,
        # the lines through the waypoints as the document gives them: what the vehicle is sent
        "out": [_ll(p, 9) for p in scene.route_lla[: None if k is None else k + 1]],
        "back": [_ll(p, 9) for p in scene.route_lla[k:]] if k is not None else None,
        "waypoints": waypoints,
        "home": [*_ll([doc["start"]["lat"], doc["start"]["lon"]]), doc["start"]["alt"]],
        "goal": [*_ll([doc["goal"]["lat"], doc["goal"]["lon"]]), doc["goal"]["alt"]],
        "buildings": buildings,
        "heightScale": {
            "min": round(scale[0], 1),
            "max": round(scale[1], 1),
            "stops": [[f, _hex(cmap(f))] for f in np.linspace(0, 1, 6)],
        },
        "rejected": [
            [
                r.feature,
                r.reason,
                r.geometry.geom_type if r.geometry is not None else None,
                _latlngs(r.geometry) if r.geometry is not None else None,
            ]
            for r in scene.rejected
        ],
        "closest": None,
        "rtl": _rtl(scene),
        "fence": _fence(doc.get("fence")),
        "volumes": _volumes(doc.get("volumes")),
        # null without --airspace (and without --fence zones): the page draws nothing new then
        "zones": map_zones(doc),
        "zoneFence": map_zone_fence(doc),
    }
    if scene.closest is not None:
        c = scene.closest
        pts = frame.to_lla(np.vstack([c.route_point, c.building_point]))
        data["closest"] = {
            "route": _ll(pts[0], 7),
            "building": _ll(pts[1], 7),
            "label": c.label,
            "feature": int(b.feature_index[c.building]),
        }
    return data


def _title(doc: Mapping[str, Any], city: City) -> str:
    m = doc["metrics"]
    source = Path(str((doc.get("input") or {}).get("source") or city.source)).name
    length = m.get("path_length_m")
    return f"missionplan: {doc.get('algorithm', 'plan')} over {source}" + (
        f", {length:.0f} m, {len(doc['waypoints'])} waypoints" if isinstance(length, (int, float)) else ""
    )


def _rtl(scene: Scene) -> dict[str, Any] | None:
    rtl = scene.doc.get("failsafe_rtl")
    if not isinstance(rtl, Mapping) or rtl.get("safe", True) or not rtl.get("worst_point_enu"):
        return None
    worst = np.asarray(rtl["worst_point_enu"], float)
    start = scene.frame.to_lla(np.array([worst, [0.0, 0.0, 0.0]]))
    b = scene.rtl_building
    return {
        "from": _ll(start[0], 7),
        "home": _ll(start[1], 7),
        "label": f"failsafe RTL from here (climb to {rtl.get('return_alt_m')} m, straight home) passes "
        f"{rtl.get('worst_clearance_m')} m from {rtl.get('building')}",
        "building": _latlngs(scene.city.buildings.footprints[b]) if b is not None else None,
    }


def _fence(fence: Any) -> dict[str, Any] | None:
    if not isinstance(fence, Mapping) or not fence.get("polygon"):
        return None
    label = "geofence"
    if fence.get("width_m") is not None:
        label += f", {fence['width_m']:g} m either side of the route"
    if fence.get("ceiling_m") is not None:
        label += f", ceiling {fence['ceiling_m']:g} m"
    return {"polygon": [[round(float(lat), 7), round(float(lon), 7)] for lat, lon in fence["polygon"]], "label": label}


def _volumes(volumes: Any) -> list[dict[str, Any]] | None:
    if not isinstance(volumes, Mapping) or not volumes.get("features"):
        return None
    out = []
    for f in volumes["features"]:
        props = f.get("properties") or {}
        try:
            geom = shape(f["geometry"])
        except Exception:  # a malformed volume is left out rather than breaking the map
            continue
        name = props.get("name") or props.get("kind") or "operational volume"
        out.append(
            {
                "latlngs": _latlngs(geom),
                "label": f"{name}: {props.get('min_alt_m', '?')}-{props.get('max_alt_m', '?')} m above home",
            }
        )
    return out or None


def _ll(p: Any, digits: int = DIGITS) -> list[float]:
    return [round(float(p[0]), digits), round(float(p[1]), digits)]


def _ring(coords: Any) -> list[list[float]]:
    return [[round(float(y), DIGITS), round(float(x), DIGITS)] for x, y, *_ in coords]


def _latlngs(geom: Any) -> Any:
    """A lon/lat shapely geometry as Leaflet's nested [lat, lon] arrays."""
    kind = geom.geom_type
    if kind == "Polygon":
        return [_ring(geom.exterior.coords), *(_ring(r.coords) for r in geom.interiors)]
    if kind in ("MultiPolygon", "GeometryCollection", "MultiLineString", "MultiPoint"):
        return [_latlngs(g) for g in geom.geoms]
    if kind in ("LineString", "LinearRing"):
        return _ring(geom.coords)
    return [round(float(geom.y), DIGITS), round(float(geom.x), DIGITS)]


def _hex(rgba: Any) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(round(255 * float(v)) for v in rgba[:3]))


def _leaflet_css() -> str:
    """Leaflet's stylesheet with its images inlined, so that nothing is fetched from beside the file."""
    folder = STATIC / "leaflet"
    css = (folder / "leaflet.css").read_text(encoding="utf-8")

    def inline(m: re.Match[str]) -> str:
        data = base64.b64encode((folder / m.group(1)).read_bytes()).decode("ascii")
        return f"url(data:image/png;base64,{data})"

    return re.sub(r"url\((images/[\w.-]+\.png)\)", inline, css)


# the page's head, shared with the batch map: first of all, a catcher for script and resource errors
PAGE_HEAD = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="missionplan, Leaflet {version}">
<title>{title}</title>
<script>
/* before anything else: every script or resource error is recorded on <html> (the offline test reads it) */
window.mpErrors = [];
window.mpError = function (what) {{
  window.mpErrors.push(String(what));
  document.documentElement.setAttribute("data-mp-errors", String(window.mpErrors.length));
  document.documentElement.setAttribute("data-mp-error-text", window.mpErrors.join(" | "));
}};
window.addEventListener("error", function (e) {{
  var t = e.target;
  if (t && t.classList && t.classList.contains("leaflet-tile")) return; /* tiles report on their own */
  window.mpError(e.message || ("could not load " + ((t && (t.src || t.href)) || "a resource")));
}}, true);
window.addEventListener("unhandledrejection", function (e) {{ window.mpError("unhandled: " + e.reason); }});
</script>
"""

_TEMPLATE = (
    PAGE_HEAD
    + """<style>
{leaflet_css}
</style>
<style>
{map_css}
</style>
</head>
<body>
<div id="mp-page">
<div id="mp-main">
<aside id="mp-side">
{side}
</aside>
<div id="mp-map" role="application" aria-label="mission map"></div>
</div>
<div id="mp-profile-panel">{profile}</div>
</div>
<script>
{leaflet_js}
</script>
<script type="application/json" id="mp-data">{data}</script>
<script>
{common_js}
</script>
<script>
{map_js}
</script>
</body>
</html>
"""
)

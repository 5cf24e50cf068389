"""The UAS zones of a plan document (``doc["airspace"]``) and its zone fence, as both views draw them.

Everything here reads the document only: the zones' outlines as the plan saw them (a circle's
64-gon, which contains the circle), their limits as text, and their status at the flight's time.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

# one colour per ED-269 restriction, the same on the map and the sheet
RESTRICTION_COLOURS = {
    "PROHIBITED": "#d7191c",
    "REQ_AUTHORISATION": "#f07f0c",
    "CONDITIONAL": "#e3c000",
    "NO_RESTRICTION": "#6b8fb3",
}
RESTRICTION_WORDS = {
    "PROHIBITED": "prohibited",
    "REQ_AUTHORISATION": "needs authorisation",
    "CONDITIONAL": "conditional",
    "NO_RESTRICTION": "no restriction",
}
UNKNOWN_COLOUR = "#808080"  # a restriction this version does not know (the schema has four)
ZONE_FENCE = "#6a3d9a"  # the zone fence's exclusions: not a restriction colour, not the corridor fence's blue
NOT_APPLICABLE = "not applicable"
DIGITS = 7  # lat/lon decimals: the document's own precision, so the map's outline is the plan's


def airspace(doc: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """The document's airspace section, None without --airspace (or from an older document)."""
    section = doc.get("airspace")
    return section if isinstance(section, Mapping) else None


def zone_fence(doc: Mapping[str, Any]) -> Mapping[str, Any] | None:
    section = doc.get("zone_fence")
    return section if isinstance(section, Mapping) else None


def zones(doc: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    section = airspace(doc)
    return [z for z in (section or {}).get("zones") or [] if isinstance(z, Mapping)]


def colour(restriction: Any) -> str:
    return RESTRICTION_COLOURS.get(str(restriction), UNKNOWN_COLOUR)


def css_name(text: Any) -> str:
    """A restriction or status as a class name part: "REQ_AUTHORISATION" -> "req-authorisation"."""
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-")


def label(zone: Mapping[str, Any]) -> str:
    name = str(zone.get("name") or "")
    return f"{zone.get('identifier', '?')}" + (f" ({name})" if name else "")


def distance_text(zone: Mapping[str, Any]) -> str:
    d = zone.get("distance_m")
    if not isinstance(d, (int, float)) or isinstance(d, bool):
        return "-"
    return "inside" if d <= 0 else f"{d:.1f} m"


def limits(zone: Mapping[str, Any]) -> list[str]:
    """Each volume's vertical extent, "the ground - 120 m AGL"."""
    return [f"{v.get('lower', '?')} - {v.get('upper', '?')}" for v in zone.get("volumes") or []]


def outline_latlngs(volume: Mapping[str, Any]) -> list[list[float]]:
    """A volume's outline as Leaflet's [lat, lon] pairs (the document gives [lon, lat])."""
    return [[round(float(lat), DIGITS), round(float(lon), DIGITS)] for lon, lat, *_ in volume.get("outline") or []]


def summary(doc: Mapping[str, Any]) -> str | None:
    """The one-line airspace row of the figures (map panel and sheet); None without --airspace."""
    section = airspace(doc)
    if section is None:
        return None
    listed = zones(doc)
    counts: dict[str, int] = {}
    for z in listed:
        counts[str(z.get("status"))] = counts.get(str(z.get("status")), 0) + 1
    text = f"{len(listed)} zone(s) near the route, {section.get('elsewhere', 0)} elsewhere"
    if counts:
        text += " (" + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) + ")"
    if section.get("nearest_zone") and isinstance(section.get("zone_m"), (int, float)):
        text += f"; nearest kept out: {section['nearest_zone']} at {float(section['zone_m']):.2f} m"
    malformed = section.get("malformed") or []
    if malformed:
        text += f"; {len(malformed)} malformed zone(s) left out"
    return text


def window_text(doc: Mapping[str, Any]) -> str:
    window = (airspace(doc) or {}).get("window") or {}
    if not window.get("depart"):
        return ""
    return f"flight window {window.get('depart')} to {window.get('until')} (at {window.get('speed_m_s', '?')} m/s)"


def fence_summary(doc: Mapping[str, Any]) -> str | None:
    fence = zone_fence(doc)
    if fence is None:
        return None
    text = (
        f"{len(fence.get('exclusions') or [])} exclusion(s), {fence.get('slots_used', '?')} of "
        f"{fence.get('slots', '?')} slots; {fence.get('vertical', '')}"
    )
    if fence.get("not_uploaded"):
        text += f"; not uploaded: {', '.join(str(n) for n in fence['not_uploaded'])}"
    return text


def warnings(doc: Mapping[str, Any]) -> list[str]:
    """What an operator must see about the zones: those that could not be read, a fence that misses some."""
    out = []
    section = airspace(doc)
    malformed = (section or {}).get("malformed") or []
    if malformed:
        out.append(
            f"{len(malformed)} zone(s) could not be read and are neither drawn nor kept out of: "
            + "; ".join(map(str, malformed))
        )
    fence = zone_fence(doc)
    if fence is not None:
        out += [f"zone fence: {v}" for v in fence.get("violations") or []]
    return out


@dataclass(frozen=True)
class Exclusion:
    """One exclusion of the zone fence: a polygon ([lat, lon] pairs) or a circle."""

    identifier: str
    label: str
    polygon: list[list[float]]
    circle: tuple[float, float, float] | None  # lat, lon, radius_m


def exclusions(doc: Mapping[str, Any]) -> list[Exclusion]:
    fence = zone_fence(doc)
    out = []
    for x in (fence or {}).get("exclusions") or []:
        c = x.get("circle")
        circle = (float(c["lat"]), float(c["lon"]), float(c["radius_m"])) if isinstance(c, Mapping) else None
        polygon = [[round(float(lat), DIGITS), round(float(lon), DIGITS)] for lat, lon, *_ in x.get("polygon") or []]
        if circle is None and len(polygon) < 3:
            continue  # nothing to draw
        shape = f"circle, {circle[2]:g} m radius" if circle is not None else f"{len(polygon)}-vertex polygon"
        grown = float(x.get("grown_m") or 0.0)
        text = f"zone fence exclusion for {x.get('zone', x.get('identifier'))}: {shape}"
        text += f", grown {grown:g} m to fit the fence" if grown > 0 else ""
        out.append(Exclusion(str(x.get("identifier", "")), text, polygon, circle))
    return out


def map_zones(doc: Mapping[str, Any]) -> list[dict[str, Any]] | None:
    """The zones as the page's script draws them; None without --airspace."""
    if airspace(doc) is None:
        return None
    out = []
    for z in zones(doc):
        status = str(z.get("status", ""))
        out.append(
            {
                "id": str(z.get("identifier", "")),
                "name": str(z.get("name") or ""),
                "restriction": str(z.get("restriction", "")),
                "restrictionText": RESTRICTION_WORDS.get(str(z.get("restriction")), str(z.get("restriction"))),
                "status": status,
                "distance": distance_text(z),
                "when": str(z.get("when") or ""),
                "message": str(z.get("message") or ""),
                "colour": colour(z.get("restriction")),
                "className": f"mp-zone mp-zone-{css_name(z.get('restriction'))} mp-zone-status-{css_name(status)}",
                "applies": status != NOT_APPLICABLE,
                "crossed": status == "crossed",
                "volumes": [
                    {
                        "latlngs": outline_latlngs(v),
                        "circle": (
                            [float(v["circle"]["lat"]), float(v["circle"]["lon"]), float(v["circle"]["radius_m"])]
                            if isinstance(v.get("circle"), Mapping)
                            else None
                        ),
                        "lower": str(v.get("lower", "")),
                        "upper": str(v.get("upper", "")),
                    }
                    for v in z.get("volumes") or []
                ],
            }
        )
    return out


def map_zone_fence(doc: Mapping[str, Any]) -> list[dict[str, Any]] | None:
    found = exclusions(doc)
    if not found:
        return None
    return [
        {
            "id": x.identifier,
            "label": x.label,
            "polygon": x.polygon or None,
            "circle": list(x.circle) if x.circle else None,
        }
        for x in found
    ]


_LIMIT = re.compile(r"^\s*(-?\d+(?:\.\d+)?(?:e-?\d+)?)\s*m\s+(AGL|AMSL|WGS84)\s*$", re.IGNORECASE)


def limit_above_home(text: str, params: Mapping[str, Any]) -> tuple[float | None, bool, str | None]:
    """A limit's height as the profile draws it: (metres, above the local ground?, why not placed).

    AGL limits follow the ground under the route (the caller adds it); AMSL and WGS84 ones are
    above home's ground once home's elevation (and for WGS84 the geoid's height) is known.
    "the ground" and "unlimited" come back as (None, True, None).
    """
    m = _LIMIT.match(text or "")
    if m is None:
        return None, True, None if text in ("the ground", "unlimited") else f"limit {text!r} not understood"
    value, ref = float(m.group(1)), m.group(2).upper()
    if ref == "AGL":
        return value, True, None
    home = params.get("home_amsl")
    if not isinstance(home, (int, float)):
        return None, True, f"{text} needs home's elevation (--home-amsl or --dem)"
    if ref == "AMSL":
        return value - float(home), False, None
    geoid = params.get("geoid_height")
    if not isinstance(geoid, (int, float)):
        return None, True, f"{text} needs the geoid's height"
    return value - float(geoid) - float(home), False, None

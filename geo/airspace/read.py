"""Reading UAS geographical zones: EUROCAE ED-269 JSON, or plain GeoJSON zones, into an ``Airspace``.

The collection is an object with the zones under ``features`` (ED-269's form, or a GeoJSON
FeatureCollection) or under ``UASZoneList`` (the Swiss national service's form), or a bare list
of zones. Each zone is told apart by its shape: an ED-269 zone has ``geometry`` as a list of
volumes and its ``restriction`` at zone level; a GeoJSON Feature has ``type: "Feature"`` and one
geometry object. Only a file that cannot be read as a collection at all raises ``AirspaceError``;
every zone that cannot be used becomes a ``Malformed`` with its position and one line of why, and
the rest are read.

ED-269 volumes:
- ``uomDimensions`` M or FT (any case); when it is absent or null the limits are in metres, as
  ED-269's own examples are; any other unit makes the zone malformed;
- a limit is a number or a numeric string; null is the ground (lower) or unlimited (upper). A
  limit with a value needs its reference (AGL, AMSL, WGS84; W84 is read as WGS84);
- a Circle's ``radius`` is in metres, whatever ``uomDimensions`` says (it gives the vertical
  unit only);
- a MultiPolygon projection (not in ED-269, seen in converters' output) gives one volume per part.
Plain GeoJSON zones: Polygon or MultiPolygon (one volume per part), or a Point with a ``radius_m``
property (a circle); properties ``lower_m`` (null: the ground), ``upper_m`` (null: unlimited),
``reference`` (agl, amsl or wgs84, any case; AGL when absent), ``restriction`` (PROHIBITED when
absent), ``identifier`` (else ``id``, the Feature's ``id``, ``name``, or "feature-<index>"),
``name``, ``message``, and ``start``/``end`` (RFC 3339) or an ED-269 ``applicability``.

Outlines: a zone's outline is its exterior ring, holes filled (a fence holds no holes either).
A ring is repaired silently: repeated consecutive vertices (degenerate edges) are dropped, an
unclosed ring is closed, and a self-intersecting ring becomes every region it encloses, whatever
its winding (the faces of its noded linework, united), so that the outline covers the area as
drawn; where that falls apart into pieces (a bow tie), each piece is a volume with the same limits.
REQ_AUTHORIZATION (ED-318's spelling) is read as REQ_AUTHORISATION.

The rings and circles of all zones are built at once with shapely's vectorised constructors and
numpy, checked for validity as one array; only invalid rings are repaired, one by one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.airspace.schedule import Applicability, ScheduleError, parse_applicability, window
from geo.airspace.zones import (
    CIRCLE_SIDES,
    REFERENCES,
    RESTRICTIONS,
    Airspace,
    Limit,
    Malformed,
    Volume,
    Zone,
    circle_outlines,
)
from geo.geojson_read import GeoJSONError, gc_paused, read_json, too_big

FEET = 0.3048
_MAPS = (dict, Mapping)  # dict first: what JSON gives, checked without the ABC machinery
_UNITS = {"M": 1.0, "FT": FEET}
_REFERENCE_ALIASES = {"W84": "WGS84"}
_COLLECTION_KEYS = ("features", "UASZoneList")


class AirspaceError(ValueError):
    """The whole file cannot be used as a collection of zones; the message (one line) says why."""


def read_airspace(source: str | os.PathLike[str] | Mapping[str, Any] | list[Any]) -> Airspace:
    """The zones of an ED-269 or GeoJSON zone file (or of its parsed JSON), and the malformed ones."""
    document: Any
    if isinstance(source, _MAPS):
        name, document = "<dict>", source
    elif isinstance(source, list):
        name, document = "<list>", source
    else:
        name = os.fspath(source)
        document = _load(Path(name))
    with gc_paused():  # thousands of small objects, none in a cycle: see geo.geojson_read.gc_paused
        builder = _Builder(name)
        for i, raw in enumerate(_zone_list(document, name)):
            builder.add(i, raw)
        return builder.finish()


def combine(airspaces: Sequence[Airspace]) -> Airspace:
    """Several airspaces (several ``--airspace`` files) as one; each zone keeps its source and index."""
    return Airspace(
        zones=[zone for airspace in airspaces for zone in airspace.zones],
        malformed=[bad for airspace in airspaces for bad in airspace.malformed],
        sources=[source for airspace in airspaces for source in airspace.sources],
    )


def _load(path: Path) -> Any:
    try:
        with gc_paused():
            return read_json(path)
    except GeoJSONError as exc:
        raise AirspaceError(str(exc).replace("GeoJSON", "JSON")) from None
    except MemoryError:
        raise AirspaceError(str(too_big(path))) from None


def _zone_list(document: Any, name: str) -> list[Any]:
    if isinstance(document, list):
        return document
    if isinstance(document, _MAPS):
        for key in _COLLECTION_KEYS:
            if key in document:
                zones = document[key]
                if isinstance(zones, list):
                    return zones
                raise AirspaceError(f'{name} is not a zone collection: its "{key}" is {_kind(zones)}, not a list')
        keys = ", ".join(f'"{k}"' for k in list(document)[:5]) or "none"
        raise AirspaceError(
            f'{name} is not a zone collection: expected "features" or "UASZoneList" (a list of zones) '
            f"or a list of zones, found an object with keys {keys}"
        )
    raise AirspaceError(f"{name} is not a zone collection: its JSON is {_kind(document)}, not an object or a list")


class _Bad(Exception):
    """Why a zone cannot be used: one line."""


@dataclass
class _Spec:
    """A volume as read, before its outline is built."""

    label: str  # "geometry[1]", for messages
    lower: Limit
    upper: Limit
    circle: tuple[float, float, float] | None = None
    ring: npt.NDArray[np.float64] | None = None
    outlines: list[shapely.Polygon] = field(default_factory=list)
    error: str | None = None


@dataclass
class _Pending:
    index: int
    identifier: str
    restriction: str
    applicability: tuple[Applicability, ...]
    name: str
    message: str
    reasons: tuple[str, ...]
    specs: list[_Spec]


class _Builder:
    """Zones of one file, read one by one, their outlines built all at once in ``finish``."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.pending: list[_Pending] = []
        self.malformed: list[Malformed] = []

    def add(self, index: int, raw: Any) -> None:
        try:
            if not isinstance(raw, _MAPS):
                raise _Bad(f"is {_kind(raw)}, not a zone object")
            geometry = raw.get("geometry")
            if raw.get("type") == "Feature" or isinstance(geometry, _MAPS):
                pending = _geojson_zone(index, raw)
            elif isinstance(geometry, list) or "restriction" in raw or "identifier" in raw:
                pending = _ed269_zone(index, raw)  # with no geometry too: it says so, after the identifier
            else:
                raise _Bad("is neither an ED-269 zone (geometry: a list of volumes) nor a GeoJSON Feature")
        except _Bad as exc:
            self.malformed.append(Malformed(self.source, index, _identifier_of(raw), str(exc)))
            return
        self.pending.append(pending)

    def finish(self) -> Airspace:
        specs = [spec for pending in self.pending for spec in pending.specs]
        _build_polygons([s for s in specs if s.ring is not None])
        _build_circles([s for s in specs if s.circle is not None])
        zones: list[Zone] = []
        for p in self.pending:
            errors = [f"{s.label}: {s.error}" for s in p.specs if s.error is not None]
            if errors:
                self.malformed.append(Malformed(self.source, p.index, p.identifier, errors[0]))
                continue
            volumes = tuple(Volume(o, s.lower, s.upper, s.circle) for s in p.specs for o in s.outlines)
            zones.append(
                Zone(
                    p.identifier,
                    p.restriction,
                    volumes,
                    p.applicability,
                    name=p.name,
                    message=p.message,
                    reasons=p.reasons,
                    source=self.source,
                    index=p.index,
                )
            )
        self.malformed.sort(key=lambda bad: bad.index)
        return Airspace(zones=zones, malformed=self.malformed, sources=[self.source])


# --- ED-269 -------------------------------------------------------------------------------------


def _ed269_zone(index: int, raw: Mapping[str, Any]) -> _Pending:
    identifier = raw.get("identifier")
    if not isinstance(identifier, (str, int)) or isinstance(identifier, bool) or not str(identifier).strip():
        raise _Bad("no identifier" if identifier is None else f"identifier {_short(identifier)} is not a string")
    restriction = _restriction(raw.get("restriction"), None)
    geometry = raw.get("geometry")
    if not isinstance(geometry, list) or not geometry:
        raise _Bad("no geometry" if not geometry else f"geometry is {_kind(geometry)}, not a list of volumes")
    specs: list[_Spec] = []
    for k, volume in enumerate(geometry):
        specs.extend(_ed269_volume(f"geometry[{k}]", volume))
    return _Pending(
        index,
        str(identifier).strip(),
        restriction,
        _applicability(raw.get("applicability")),
        _text(raw.get("name")),
        _text(raw.get("message")),
        _reasons(raw.get("reason")),
        specs,
    )


def _ed269_volume(label: str, volume: Any) -> list[_Spec]:
    try:
        if not isinstance(volume, _MAPS):
            raise _Bad(f"is {_kind(volume)}, not a volume object")
        unit = volume.get("uomDimensions")
        scale = 1.0 if unit is None else _UNITS.get(unit.strip().upper() if isinstance(unit, str) else "")
        if scale is None:
            raise _Bad(f"uomDimensions {_short(unit)} is not M or FT")
        lower = _limit(volume.get("lowerLimit"), volume.get("lowerVerticalReference"), scale, "lower")
        upper = _limit(volume.get("upperLimit"), volume.get("upperVerticalReference"), scale, "upper")
        _check_order(lower, upper)
        return _projection(label, volume.get("horizontalProjection"), lower, upper)
    except _Bad as exc:
        raise _Bad(f"{label}: {exc}") from None


def _projection(label: str, projection: Any, lower: Limit, upper: Limit) -> list[_Spec]:
    if projection is None:
        raise _Bad("no horizontalProjection")
    if not isinstance(projection, _MAPS):
        raise _Bad(f"horizontalProjection is {_kind(projection)}, not an object")
    kind = projection.get("type")
    kind_key = kind.strip().upper() if isinstance(kind, str) else None
    if kind_key == "CIRCLE":
        return [
            _Spec(label, lower, upper, circle=_circle(projection.get("center"), projection.get("radius"), "Circle"))
        ]
    if kind_key == "POLYGON":
        return [_Spec(label, lower, upper, ring=_exterior(projection.get("coordinates"), "Polygon"))]
    if kind_key == "MULTIPOLYGON":
        return [_Spec(label, lower, upper, ring=ring) for ring in _exteriors(projection.get("coordinates"))]
    raise _Bad(f"horizontalProjection type {_short(kind)} is not Polygon or Circle")


def _limit(value: Any, reference: Any, scale: float, side: str) -> Limit:
    try:
        return _limit_of(value, reference, scale, side)  # a file holds few distinct limits
    except TypeError:  # unhashable: not a number nor a reference; read uncached, to say which
        return _limit_of.__wrapped__(value, reference, scale, side)


@lru_cache(maxsize=1024)
def _limit_of(value: Any, reference: Any, scale: float, side: str) -> Limit:
    what = f"{side}Limit"
    metres = _number(value, what)
    ref = _reference(reference, f"{side}VerticalReference")
    if metres is None:
        return Limit(None, ref or "AGL")
    if ref is None:
        raise _Bad(f"{what} {_short(value)} has no {side}VerticalReference")
    return Limit(metres * scale, ref)


# --- plain GeoJSON ------------------------------------------------------------------------------


def _geojson_zone(index: int, raw: Mapping[str, Any]) -> _Pending:
    props = raw.get("properties")
    if props is None:
        props = {}
    if not isinstance(props, _MAPS):
        raise _Bad(f"properties is {_kind(props)}, not an object")
    identifier = _geojson_identifier(raw, props, index)
    restriction = _restriction(props.get("restriction"), "PROHIBITED")
    ref = _reference(props.get("reference"), "reference") or "AGL"
    lower = Limit(_number(props.get("lower_m"), "lower_m"), ref)
    upper = Limit(_number(props.get("upper_m"), "upper_m"), ref)
    _check_order(lower, upper)
    if "applicability" in props:
        applicability = _applicability(props.get("applicability"))
    else:
        try:
            applicability = window(props.get("start"), props.get("end"))
        except ScheduleError as exc:
            raise _Bad(str(exc)) from None
    geometry = raw.get("geometry")
    if not isinstance(geometry, _MAPS) or not geometry:
        raise _Bad("no geometry" if not geometry else f"geometry is {_kind(geometry)}, not an object")
    kind = geometry.get("type")
    label = f"geometry ({kind})" if isinstance(kind, str) else "geometry"
    try:
        if kind == "Polygon":
            specs = [_Spec(label, lower, upper, ring=_exterior(geometry.get("coordinates"), "Polygon"))]
        elif kind == "MultiPolygon":
            rings = _exteriors(geometry.get("coordinates"))
            specs = [_Spec(f"{label} part {p}", lower, upper, ring=ring) for p, ring in enumerate(rings)]
        elif kind == "Point":
            if props.get("radius_m") is None:
                raise _Bad("a Point needs a radius_m property to be a circle")
            specs = [
                _Spec(label, lower, upper, circle=_circle(geometry.get("coordinates"), props["radius_m"], "Point"))
            ]
        else:
            raise _Bad(f"type {_short(kind)} is not a zone outline (Polygon, MultiPolygon, Point with radius_m)")
    except _Bad as exc:
        raise _Bad(f"{label}: {exc}") from None
    return _Pending(
        index,
        identifier,
        restriction,
        applicability,
        _text(props.get("name")),
        _text(props.get("message")),
        _reasons(props.get("reason")),
        specs,
    )


def _geojson_identifier(raw: Mapping[str, Any], props: Mapping[str, Any], index: int) -> str:
    for value in (props.get("identifier"), props.get("id"), raw.get("id"), props.get("name")):
        if isinstance(value, (str, int)) and not isinstance(value, bool) and str(value).strip():
            return str(value).strip()
    return f"feature-{index}"


# --- fields -------------------------------------------------------------------------------------


def _identifier_of(raw: Any) -> str | None:
    """The zone's identifier for a Malformed, wherever it is given; None if it has none."""
    if not isinstance(raw, _MAPS):
        return None
    props = raw.get("properties")
    candidates = [raw.get("identifier")]
    if isinstance(props, _MAPS):
        candidates += [props.get("identifier"), props.get("id"), raw.get("id"), props.get("name")]
    for value in candidates:
        if isinstance(value, (str, int)) and not isinstance(value, bool) and str(value).strip():
            return str(value).strip()
    return None


def _restriction(value: Any, default: str | None) -> str:
    if value is None and default is not None:
        return default
    key = value.strip().upper().replace("AUTHORIZATION", "AUTHORISATION") if isinstance(value, str) else None
    if key not in RESTRICTIONS:
        what = "no restriction" if value is None else f"restriction {_short(value)} is not"
        raise _Bad(
            f"{what} ({', '.join(RESTRICTIONS)})" if value is None else f"{what} one of {', '.join(RESTRICTIONS)}"
        )
    return key


def _reference(value: Any, what: str) -> str | None:
    if value is None:
        return None
    key = value.strip().upper() if isinstance(value, str) else None
    key = _REFERENCE_ALIASES.get(key, key) if key is not None else None
    if key not in REFERENCES:
        raise _Bad(f"{what} {_short(value)} is not AGL, AMSL or WGS84")
    return key


def _number(value: Any, what: str) -> float | None:
    """A limit's value: a number or a numeric string; None for null."""
    if value is None:
        return None
    number: float | None = None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value.strip())
        except ValueError:
            number = None
    if number is None or not math.isfinite(number):
        raise _Bad(f"{what} {_short(value)} is not a number")
    return number


def _check_order(lower: Limit, upper: Limit) -> None:
    if (
        lower.metres is not None
        and upper.metres is not None
        and lower.reference == upper.reference
        and lower.metres > upper.metres
    ):
        raise _Bad(
            f"lower limit ({lower.metres:g} m {lower.reference}) is above upper limit "
            f"({upper.metres:g} m {upper.reference})"
        )


def _applicability(value: Any) -> tuple[Applicability, ...]:
    try:
        return parse_applicability(value)
    except ScheduleError as exc:
        raise _Bad(str(exc)) from None


def _text(value: Any) -> str:
    """A name or message: a string, or ED-318's list of {text, lang} (English first)."""
    if isinstance(value, str):
        return value
    if isinstance(value, list):
        texts = [(str(t.get("lang", "")), t["text"]) for t in value if isinstance(t, _MAPS) and "text" in t]
        texts = [(lang, text) for lang, text in texts if isinstance(text, str)]
        english = [text for lang, text in texts if lang.lower().startswith("en")]
        return str((english or [text for _, text in texts] or [""])[0])
    return ""


def _reasons(value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if isinstance(value, list):
        return tuple(r for r in value if isinstance(r, str))
    return ()


# --- outlines -----------------------------------------------------------------------------------


def _circle(center: Any, radius: Any, kind: str) -> tuple[float, float, float]:
    if center is None:
        raise _Bad(f"{'horizontalProjection Circle has no center' if kind == 'Circle' else 'Point has no coordinates'}")
    lon, lat = _position(center, "center" if kind == "Circle" else "coordinates")
    if radius is None:
        raise _Bad(f"{'horizontalProjection Circle' if kind == 'Circle' else 'Point'} has no radius")
    metres = _number(radius, "radius" if kind == "Circle" else "radius_m")
    if metres is None or metres <= 0:
        raise _Bad(f"radius {_short(radius)} is not above 0")
    return lon, lat, metres


def _position(value: Any, what: str) -> tuple[float, float]:
    ok = isinstance(value, (list, tuple)) and len(value) >= 2
    numbers = [v for v in value[:2] if isinstance(v, (int, float)) and not isinstance(v, bool)] if ok else []
    if len(numbers) != 2:
        raise _Bad(f"{what} {_short(value)} is not [lon, lat]")
    lon, lat = float(numbers[0]), float(numbers[1])
    if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
        raise _Bad(f"{what} ({lon:g}, {lat:g}) is out of range (lon -180..180, lat -90..90)")
    return lon, lat


def _exteriors(coords: Any) -> list[npt.NDArray[np.float64]]:
    if not isinstance(coords, list) or not coords:
        raise _Bad(f"MultiPolygon coordinates {_short(coords)} are not a list of polygons")
    rings = []
    for p, polygon in enumerate(coords):
        try:
            rings.append(_exterior(polygon, "polygon"))
        except _Bad as exc:
            raise _Bad(f"part {p}: {exc}") from None
    return rings


def _exterior(coords: Any, kind: str) -> npt.NDArray[np.float64]:
    """The exterior ring as an (n, 2) array, checked for numbers and range (holes are filled, so unread)."""
    if not isinstance(coords, list) or not coords:
        raise _Bad(f"{kind} has no coordinates" if not coords else f"{kind} coordinates are not a list of rings")
    ring = coords[0]
    try:
        array = np.asarray(ring)  # in C: one call per ring, none per vertex
    except (ValueError, TypeError, OverflowError):  # ragged, or nested too deep
        array = None
    if array is None or array.ndim != 2 or array.shape[1] < 2 or array.dtype.kind not in "iuf":
        raise _Bad(f"{kind} exterior ring is not a list of [lon, lat] positions: {_short(ring)}")
    return np.asarray(array[:, :2], np.float64)  # an altitude is not the outline's; ranges: _build_polygons


def _build_polygons(specs: list[_Spec]) -> None:
    """Outlines for all rings at once: degenerate edges dropped, closed, validated, invalid ones repaired."""
    if not specs:
        return
    rings = [s.ring for s in specs if s.ring is not None]
    lengths = np.fromiter(map(len, rings), np.int64, len(rings))
    xy = np.concatenate(rings)
    starts = _starts(lengths)
    in_range = np.isfinite(xy).all(axis=1) & (np.abs(xy[:, 0]) <= 180.0) & (np.abs(xy[:, 1]) <= 90.0)
    for r in np.flatnonzero(~np.logical_and.reduceat(in_range, starts)):  # rare: Python per bad ring is fine
        lon, lat = rings[r][int(np.argmin(in_range[starts[r] : starts[r] + lengths[r]]))]
        specs[r].error = f"polygon vertex ({lon:g}, {lat:g}) is out of range (lon -180..180, lat -90..90)"
    first = np.zeros(len(xy), bool)
    first[starts] = True
    keep = first.copy()
    keep[1:] |= (xy[1:] != xy[:-1]).any(axis=1)  # a repeated vertex is a degenerate edge: drop it
    ring_of = np.repeat(np.arange(len(rings)), lengths)
    xy, ring_of = xy[keep], ring_of[keep]
    lengths = np.bincount(ring_of, minlength=len(rings))
    starts = _starts(lengths)
    ends = starts + lengths - 1
    closing = (lengths > 1) & (xy[ends] == xy[starts]).all(axis=1)  # drop the closing vertex; all are closed below
    keep = np.ones(len(xy), bool)
    keep[ends[closing]] = False
    xy, ring_of = xy[keep], ring_of[keep]
    lengths = lengths - closing
    short = (lengths < 3) | np.array([s.error is not None for s in specs])
    for r in np.flatnonzero(short & (lengths < 3)):
        specs[r].error = f"polygon has {int(lengths[r])} distinct vertices; it needs 3"
    good = np.flatnonzero(~short)
    if not len(good):
        return
    take = ~short[ring_of]
    xy, ring_of, lengths = xy[take], ring_of[take], lengths[good]
    starts = _starts(lengths)
    closed = np.insert(xy, starts + lengths, xy[starts], axis=0)
    ids = np.repeat(np.arange(len(good)), lengths + 1)
    polygons = shapely.polygons(shapely.linearrings(closed, indices=ids))
    fine = (shapely.is_valid(polygons) & (shapely.area(polygons) > 0)).tolist()
    for spec, polygon, ok in zip([specs[r] for r in good.tolist()], polygons.tolist(), fine, strict=True):
        if ok:
            spec.outlines = [polygon]
            continue
        parts = _repaired(polygon) if not polygon.is_valid else []
        if parts:
            spec.outlines = parts
        else:
            spec.error = "polygon has no area"


def _repaired(polygon: shapely.Polygon) -> list[shapely.Polygon]:
    """Every region a self-intersecting ring encloses, holes filled, as separate polygons."""
    faces = shapely.polygonize(shapely.get_parts(shapely.node(polygon.exterior)))
    merged = shapely.union_all([shapely.Polygon(f.exterior) for f in shapely.get_parts(faces)])
    filled = [shapely.Polygon(p.exterior) for p in shapely.get_parts(merged) if p.geom_type == "Polygon"]
    merged = shapely.union_all(filled)  # a filled hole may hold another piece
    return [p for p in shapely.get_parts(merged) if p.geom_type == "Polygon" and p.area > 0]


def _build_circles(specs: list[_Spec]) -> None:
    if not specs:
        return
    centres = np.array([s.circle for s in specs if s.circle is not None], np.float64)
    rings = circle_outlines(centres[:, 0], centres[:, 1], centres[:, 2], CIRCLE_SIDES)
    for spec, outline in zip(specs, shapely.polygons(rings), strict=True):
        spec.outlines = [outline]


def _starts(lengths: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    starts = np.zeros(len(lengths), np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    return starts


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, _MAPS):
        return "an object"
    if isinstance(value, list):
        return "a list" if value else "an empty list"
    return f"{type(value).__name__} {_short(value)}"


def _short(value: Any) -> str:
    text = f'"{value}"' if isinstance(value, str) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."

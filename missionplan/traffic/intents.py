"""A mission's operational intent: the 4-D volumes it reserves, as ASTM F3548-21 has them.

The shapes are InterUSS's ``interfaces/astm-utm`` OpenAPI (``utm.yaml``): a ``Volume4D`` is a
``volume`` (``Volume3D``: exactly one of ``outline_polygon`` with ``vertices [{lat, lng}]`` or
``outline_circle`` with ``center {lat, lng}`` and ``radius {value, units: "M"}``, and
``altitude_lower``/``altitude_upper`` ``{value, reference: "W84", units: "M"}``) with
``time_start``/``time_end`` ``{value: RFC 3339 ending in Z, format: "RFC3339"}``. An operational
intent is a list of them. Altitudes are metres above the WGS 84 ellipsoid; times are UTC.

``intent_of`` lays a plan out as one volume per leg of the flown route, as
``safety.volumes.operational_volumes`` does for the map; ``read_intents`` reads other operators'
intents (``--intents FILE``), strictly: each fault is one ``IntentError`` that names the file,
the entry and the field.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import shapely
from pyproj import Geod
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient
from shapely.validation import explain_validity

from missionplan.errors import BadInput
from missionplan.planning.terrain import ground_at
from missionplan.safety.fence import default_width

if TYPE_CHECKING:
    from missionplan.traffic.route import Route  # PlanResult is one, and so is a plan read back from its document

GEOD = Geod(ellps="WGS84")
DIGITS = 7  # 1e-7 degree, about 1 cm: what MAVLink positions carry, and safety/volumes.py writes
QUAD_SEGS = 8  # segments per quarter circle of a buffered track
ROUNDING_PAD_M = 0.02  # covers rounding the vertices to DIGITS (at most 0.56 cm) with room to spare
CIRCLE_VERTICES = 64  # of the polygon drawn around an outline_circle (for maps and the index's boxes)
ALTITUDE_RANGE = (-8000.0, 100000.0)  # utm.yaml's sanity bounds of an Altitude value
_RFC3339 = re.compile(r"(\d{4}-\d{2}-\d{2})[Tt](\d{2}:\d{2}:\d{2})(\.\d+)?([Zz]|[+-]\d{2}:\d{2})")


class IntentError(BadInput):
    """An operational intent (or a file of them) that cannot be used; the message says where and why."""


@dataclass(frozen=True)
class Volume4D:
    """One F3548 Volume4D: an outline (lon/lat degrees) between two W84 altitudes, for a closed time window.

    ``outline`` is kept valid with a counter-clockwise exterior and no holes (F3548 has none).
    A circular volume keeps its exact ``circle`` (lon, lat, radius in metres along the ellipsoid);
    its ``outline`` is then a polygon drawn around the circle (never inside it), for maps and for
    bounding boxes. Build one with ``Volume4D.circular``.
    """

    outline: Polygon
    lower_w84: float
    upper_w84: float
    start: datetime
    end: datetime
    circle: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.outline, Polygon) or self.outline.is_empty:
            raise IntentError(f"a volume's outline must be a non-empty Polygon, got {self.outline!r:.80}")
        if not self.outline.is_valid:
            raise IntentError(f"a volume's outline is not a valid polygon: {explain_validity(self.outline)}")
        if self.outline.interiors:
            raise IntentError("a volume's outline has holes, which F3548 polygons cannot carry")
        object.__setattr__(self, "outline", orient(self.outline, sign=1.0))
        lower, upper = float(self.lower_w84), float(self.upper_w84)
        if not (math.isfinite(lower) and math.isfinite(upper)):
            raise IntentError(f"a volume's altitudes must be finite, got {lower!r} and {upper!r}")
        if lower > upper:
            raise IntentError(f"a volume's lower altitude {lower:g} m is above its upper {upper:g} m")
        object.__setattr__(self, "lower_w84", lower)
        object.__setattr__(self, "upper_w84", upper)
        for name in ("start", "end"):
            moment = getattr(self, name)
            if not isinstance(moment, datetime) or moment.tzinfo is None or moment.utcoffset() is None:
                raise IntentError(f"a volume's {name} must be an aware datetime (UTC), got {moment!r}")
            object.__setattr__(self, name, moment.astimezone(UTC))
        if self.end < self.start:
            raise IntentError(f"a volume ends ({_rfc3339(self.end)}) before it starts ({_rfc3339(self.start)})")
        if self.circle is not None:
            lon, lat, radius = (float(x) for x in self.circle)
            if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0 and math.isfinite(radius) and radius > 0):
                raise IntentError(f"a volume's circle (lon, lat, radius) = {self.circle} is not usable")
            object.__setattr__(self, "circle", (lon, lat, radius))

    @classmethod
    def circular(
        cls, lon: float, lat: float, radius_m: float, lower_w84: float, upper_w84: float, start: datetime, end: datetime
    ) -> Volume4D:
        """A volume over a circle of ``radius_m`` (along the ellipsoid) around (lon, lat)."""
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise IntentError(f"a circle's radius must be positive, got {radius_m!r} m")
        return cls(_circle_outline(lon, lat, radius_m), lower_w84, upper_w84, start, end, (lon, lat, radius_m))

    def to_f3548(self) -> dict[str, Any]:
        """The F3548 Volume4D as a JSON-ready dict."""
        volume: dict[str, Any]
        if self.circle is not None:
            lon, lat, radius = self.circle
            volume = {"outline_circle": {"center": {"lat": lat, "lng": lon}, "radius": {"value": radius, "units": "M"}}}
        else:
            ring = self.outline.exterior.coords[:-1]  # F3548: the last vertex does not repeat the first
            volume = {"outline_polygon": {"vertices": [{"lat": float(y), "lng": float(x)} for x, y in ring]}}
        volume["altitude_lower"] = {"value": self.lower_w84, "reference": "W84", "units": "M"}
        volume["altitude_upper"] = {"value": self.upper_w84, "reference": "W84", "units": "M"}
        return {
            "volume": volume,
            "time_start": {"value": _rfc3339(self.start), "format": "RFC3339"},
            "time_end": {"value": _rfc3339(self.end), "format": "RFC3339"},
        }

    @classmethod
    def from_f3548(cls, d: Mapping[str, Any]) -> Volume4D:
        """Read an F3548 Volume4D, strictly; an ``IntentError`` names the field at fault.

        Fields the API does not declare are ignored (utm.yaml: "fields specified in a message but
        not declared in the API shall be ignored"), and a null outline counts as absent, as
        InterUSS's serialisers write them. Both times are required: an intent without them
        reserves nothing that can be deconflicted.
        """
        d = _mapping(d, "the Volume4D")
        volume = _mapping(d.get("volume"), "volume")
        polygon, circle = volume.get("outline_polygon"), volume.get("outline_circle")
        if (polygon is None) == (circle is None):
            both = "both" if polygon is not None else "neither"
            raise IntentError(f"volume: {both} of outline_polygon and outline_circle given; F3548 wants exactly one")
        lower = _altitude(volume.get("altitude_lower"), "volume.altitude_lower")
        upper = _altitude(volume.get("altitude_upper"), "volume.altitude_upper")
        if lower > upper:
            raise IntentError(f"volume.altitude_lower ({lower:g} m) is above volume.altitude_upper ({upper:g} m)")
        start, end = _time(d.get("time_start"), "time_start"), _time(d.get("time_end"), "time_end")
        if end < start:
            raise IntentError(f"time_end ({_rfc3339(end)}) is before time_start ({_rfc3339(start)})")
        if circle is not None:
            circle = _mapping(circle, "volume.outline_circle")
            lon, lat = _lat_lng(circle.get("center"), "volume.outline_circle.center")
            radius = _mapping(circle.get("radius"), "volume.outline_circle.radius")
            value = _number(radius.get("value"), "volume.outline_circle.radius.value")
            if not value > 0:
                raise IntentError(f"volume.outline_circle.radius.value must be positive, got {value:g}")
            _expect(radius, "units", "M", "volume.outline_circle.radius", "metres")
            return cls.circular(lon, lat, value, lower, upper, start, end)
        return cls(_polygon(polygon), lower, upper, start, end)


@dataclass(frozen=True)
class Intent:
    """An operational intent: its volumes, in flying order, and its priority (higher may pre-empt lower)."""

    id: str
    volumes: tuple[Volume4D, ...]
    priority: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise IntentError(f"an intent's id must be a non-empty string, got {self.id!r}")
        object.__setattr__(self, "volumes", tuple(self.volumes))
        if not self.volumes or not all(isinstance(v, Volume4D) for v in self.volumes):
            raise IntentError(f"intent {self.id!r} needs one or more Volume4D")
        if isinstance(self.priority, bool) or not isinstance(self.priority, int):
            raise IntentError(f"intent {self.id!r}: the priority must be an integer, got {self.priority!r}")

    @property
    def start(self) -> datetime:
        return min(v.start for v in self.volumes)

    @property
    def end(self) -> datetime:
        return max(v.end for v in self.volumes)

    def to_f3548(self) -> list[dict[str, Any]]:
        """The F3548 list of Volume4D (OperationalIntentDetails.volumes): what OUT/intents/ID.json holds."""
        return [v.to_f3548() for v in self.volumes]

    def to_geojson(self) -> dict[str, Any]:
        """An RFC 7946 FeatureCollection for QGIS: one Polygon a volume, [lon, lat], closed counter-clockwise rings."""
        features = []
        for index, v in enumerate(self.volumes):
            props: dict[str, Any] = {
                "id": self.id,
                "priority": self.priority,
                "volume": index,
                "altitude_lower_w84_m": v.lower_w84,
                "altitude_upper_w84_m": v.upper_w84,
                "time_start": _rfc3339(v.start),
                "time_end": _rfc3339(v.end),
            }
            if v.circle is not None:  # the polygon is drawn around it; say what the volume really is
                props["circle"] = {"center": [v.circle[0], v.circle[1]], "radius_m": v.circle[2]}
            ring = [[float(x), float(y)] for x, y in v.outline.exterior.coords]
            features.append(
                {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]}, "properties": props}
            )
        return {"type": "FeatureCollection", "features": features}


def intent_of(
    result: Route,
    leg_times: npt.ArrayLike,
    depart: datetime,
    *,
    id: str,
    priority: int = 0,
    uncertainty_s: npt.ArrayLike | float = 0.0,
    lateral_m: float | None = None,
    vertical_m: float | None = None,
    home_w84: float | None = None,
) -> Intent:
    """The plan's operational intent: one volume per leg of the flown route, in flying order.

    The route's points are those of ``safety/volumes.py`` and of ``traffic.timing.Timeline``:
    M = N + 2 points (home on the ground, the N waypoints, the goal on the ground), so M - 1 legs:
    the climb at home, each planned leg, the descent at the goal. ``leg_times`` (M,) is the seconds
    after ``depart`` at which each point is reached (a hold counts in the leg arriving there: give
    the time the vehicle leaves the point, and the hover lies in that leg's window and footprint);
    ``uncertainty_s`` (a scalar or (M,)) widens each point's time both ways, so a leg's window is
    [t_k - u_k, t_k+1 + u_k+1]. From a ``traffic.timing.Timeline``: ``leg_times_of(timeline)``.
    A naive ``depart`` is taken as UTC.

    Each footprint is the leg's ground track buffered by ``lateral_m``, drawn so that the polygon
    holds the exact buffer (never cut by its chords). The default is the corridor fence's width
    (``safety.fence.default_width``: the safety distance + tracking margin + 5 m), because the
    vehicle is allowed anywhere inside its fence: what it may fly must be what it reserves.
    The altitude band is the leg's span ± ``vertical_m`` (default ``params.clearance_needed``,
    as the map's volumes), not cut at the ground, in metres above home plus ``home_w84``.

    ``home_w84`` is home's ground above the WGS 84 ellipsoid: by default ``params.home_amsl`` (else
    the DEM's home height, else 0) plus ``params.geoid_height`` (else 0). With 0s the "W84"
    values are really above home; missions of one batch over one flat city share one home ground,
    so the offset cancels when their intents are compared, but give both to exchange intents with
    other operators.
    """
    params = result.params
    wps = np.asarray(result.waypoints, float)
    terrain = getattr(result, "terrain", None)  # a PlanResult's DEM; a route read from a document has none
    ground = ground_at(terrain, wps[[0, -1]])
    points = np.vstack([[wps[0, 0], wps[0, 1], ground[0]], wps, [wps[-1, 0], wps[-1, 1], ground[1]]])
    m = len(points)
    times = np.asarray(leg_times, float)
    if times.shape != (m,):
        raise IntentError(
            f"leg_times must hold one time per route point: ({m},) for {len(wps)} waypoints, got {times.shape}"
        )
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
        raise IntentError("leg_times must be finite seconds after departure, never decreasing")
    spread = np.asarray(uncertainty_s, float)
    if spread.shape not in ((), (m,)):
        raise IntentError(f"uncertainty_s must be a scalar or one value per route point ({m},), got {spread.shape}")
    spread = np.broadcast_to(spread, (m,))
    if not np.all(np.isfinite(spread)) or np.any(spread < 0):
        raise IntentError("uncertainty_s must be finite and non-negative seconds")
    lateral = default_width(params) if lateral_m is None else float(lateral_m)
    vertical = params.clearance_needed if vertical_m is None else float(vertical_m)
    if not (math.isfinite(lateral) and lateral > 0):
        raise IntentError(f"the lateral buffer must be positive, got {lateral:g} m")
    if not (math.isfinite(vertical) and vertical >= 0):
        raise IntentError(f"the vertical buffer must be non-negative, got {vertical:g} m")
    if home_w84 is None:
        amsl = params.home_amsl
        if amsl is None and terrain is not None:
            amsl = terrain.home_amsl
        home_w84 = (amsl or 0.0) + (params.geoid_height or 0.0)
    if not math.isfinite(home_w84):
        raise IntentError(f"home's height above the ellipsoid must be finite, got {home_w84!r}")
    if depart.tzinfo is None:
        depart = depart.replace(tzinfo=UTC)
    volumes = []
    for k in range(m - 1):
        a, b = points[k], points[k + 1]
        lo, hi = min(a[2], b[2]), max(a[2], b[2])
        volumes.append(
            Volume4D(
                _footprint(result, a, b, lateral),
                float(lo - vertical + home_w84),
                float(hi + vertical + home_w84),
                depart + timedelta(seconds=float(times[k] - spread[k])),
                depart + timedelta(seconds=float(times[k + 1] + spread[k + 1])),
            )
        )
    return Intent(id, tuple(volumes), priority)


def leg_times_of(timeline: Any) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``intent_of``'s ``leg_times`` and ``uncertainty_s`` from a ``traffic.timing.Timeline`` (read by
    its attributes, not imported): departure (0, on the ground at home), the time each waypoint is
    left (``reached_times``: arrival plus hold, so a hover lies in the leg arriving there) and the
    landing, each widened by the timeline's own uncertainty at that time."""
    times = np.concatenate([[0.0], np.asarray(timeline.reached_times, float), [float(timeline.landing_time)]])
    spread = np.asarray([float(timeline.uncertainty(float(t))) for t in times])
    return times, spread


def write_intent(path: str | os.PathLike[str], intent: Intent) -> Path:
    """Write one intent as the F3548 list of Volume4D (OUT/intents/ID.json); the list carries no id
    or priority (F3548 keeps those in the reference and the details), so ``read_intents`` takes the
    file's stem as the id."""
    return _write(path, intent.to_f3548())


def write_intents(path: str | os.PathLike[str], intents: Sequence[Intent]) -> Path:
    """Write several intents, ids and priorities kept: ``{"intents": [{"id", "priority", "volumes"}]}``."""
    doc = {"intents": [{"id": i.id, "priority": i.priority, "volumes": i.to_f3548()} for i in intents]}
    return _write(path, doc)


def read_intents(path: str | os.PathLike[str]) -> list[Intent]:
    """The intents in a file: one intent as the F3548 list of Volume4D (its id: the file's stem,
    priority 0), or ``{"intents": [{"id", "priority", "volumes"}, ...]}``. Every fault is an
    ``IntentError`` naming the file, the entry and the field."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise IntentError(f"{path}: cannot read the intents: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise IntentError(f"{path}: not JSON: {exc}") from None
    if isinstance(doc, list):
        if not doc:
            raise IntentError(f"{path}: an empty list: an intent needs one or more Volume4D")
        return [Intent(path.stem, _volumes(doc, f"{path}: "))]
    if not isinstance(doc, Mapping) or not isinstance(doc.get("intents"), list):
        raise IntentError(f'{path}: expected an F3548 list of Volume4D or {{"intents": [...]}}, got {_kind(doc)}')
    intents, seen = [], set()
    for i, entry in enumerate(doc["intents"]):
        where = f"{path}: intents[{i}]"
        if not isinstance(entry, Mapping):
            raise IntentError(f"{where}: expected an object with id, priority and volumes, got {_kind(entry)}")
        ident, priority = entry.get("id"), entry.get("priority", 0)
        if not isinstance(ident, str) or not ident:
            raise IntentError(f"{where}.id: expected a non-empty string, got {ident!r}")
        if ident in seen:
            raise IntentError(f"{where}.id: {ident!r} is already the id of an earlier intent")
        seen.add(ident)
        if isinstance(priority, bool) or not isinstance(priority, int):
            raise IntentError(f"{where} ({ident!r}).priority: expected an integer, got {priority!r}")
        volumes = entry.get("volumes")
        if not isinstance(volumes, list) or not volumes:
            raise IntentError(
                f"{where} ({ident!r}).volumes: expected a non-empty list of Volume4D, got {_kind(volumes)}"
            )
        intents.append(Intent(ident, _volumes(volumes, f"{where} ({ident!r})."), priority))
    return intents


def _volumes(entries: list[Any], where: str) -> tuple[Volume4D, ...]:
    volumes = []
    for j, entry in enumerate(entries):
        try:
            volumes.append(Volume4D.from_f3548(entry))
        except IntentError as exc:
            raise IntentError(f"{where}volumes[{j}]: {exc}") from None
    return tuple(volumes)


def _write(path: str | os.PathLike[str], doc: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return path


def _footprint(result: Route, a: npt.NDArray[np.float64], b: npt.NDArray[np.float64], lateral: float) -> Polygon:
    """The leg's ground track buffered by ``lateral``, in lon/lat, holding the exact buffer."""
    track = Point(a[:2]) if np.allclose(a[:2], b[:2]) else LineString([a[:2], b[:2]])
    # a buffer's vertices lie on its arcs, its chords inside them: push the arcs out so the chords
    # stay at ``lateral`` (cos of half a segment's angle), then pad for rounding the vertices
    radius = lateral / math.cos(math.pi / (4 * QUAD_SEGS)) + ROUNDING_PAD_M
    ring = np.asarray(track.buffer(radius, quad_segs=QUAD_SEGS).exterior.coords)
    lon, lat = result.frame.en_to_lonlat(ring[:, 0], ring[:, 1])
    # a buffered segment is convex; its hull after rounding stays a valid polygon without repeated vertices
    hull = shapely.multipoints(np.column_stack([np.round(lon, DIGITS), np.round(lat, DIGITS)])).convex_hull
    return orient(hull, sign=1.0)


def _circle_outline(lon: float, lat: float, radius: float) -> Polygon:
    """A polygon around the circle: vertices on the geodesic circle of radius r / cos(pi / n), so its
    edges pass outside the circle, plus a millimetre for the edges being straight in lon/lat."""
    azimuths = np.linspace(0.0, 360.0, CIRCLE_VERTICES, endpoint=False)
    reach = radius / math.cos(math.pi / CIRCLE_VERTICES) + 1e-3
    lons, lats, _ = GEOD.fwd(
        np.full(CIRCLE_VERTICES, lon), np.full(CIRCLE_VERTICES, lat), azimuths, np.full(CIRCLE_VERTICES, reach)
    )
    return orient(Polygon(np.column_stack([lons, lats])), sign=1.0)


def _rfc3339(moment: datetime) -> str:
    moment = moment.astimezone(UTC)
    text = moment.strftime("%Y-%m-%dT%H:%M:%S")
    if moment.microsecond % 1000:
        text += f".{moment.microsecond:06d}"
    elif moment.microsecond:
        text += f".{moment.microsecond // 1000:03d}"
    return text + "Z"


def _kind(value: Any) -> str:
    return "null" if value is None else f"{type(value).__name__} {json.dumps(value, default=str)[:60]}"


def _mapping(value: Any, where: str) -> Mapping[str, Any]:
    if value is None:
        raise IntentError(f"{where}: missing")
    if not isinstance(value, Mapping):
        raise IntentError(f"{where}: expected an object, got {_kind(value)}")
    return value


def _number(value: Any, where: str) -> float:
    if value is None:
        raise IntentError(f"{where}: missing")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise IntentError(f"{where}: expected a finite number, got {_kind(value)}")
    return float(value)


def _expect(d: Mapping[str, Any], key: str, wanted: str, where: str, meaning: str) -> None:
    if d.get(key) != wanted:
        got = "missing" if key not in d else repr(d[key])
        raise IntentError(f"{where}.{key}: {got}, expected {wanted!r} ({meaning}: the only one F3548 allows)")


def _altitude(value: Any, where: str) -> float:
    d = _mapping(value, where)
    number = _number(d.get("value"), f"{where}.value")
    _expect(d, "reference", "W84", where, "metres above the WGS 84 ellipsoid")
    _expect(d, "units", "M", where, "metres")
    if not ALTITUDE_RANGE[0] <= number <= ALTITUDE_RANGE[1]:
        raise IntentError(
            f"{where}.value: {number:g} m is outside F3548's {ALTITUDE_RANGE[0]:g} to {ALTITUDE_RANGE[1]:g} m"
        )
    return number


def _time(value: Any, where: str) -> datetime:
    d = _mapping(value, where)
    _expect(d, "format", "RFC3339", where, "the time format")
    text = d.get("value")
    if not isinstance(text, str):
        raise IntentError(f"{where}.value: expected an RFC 3339 string, got {_kind(text)}")
    match = _RFC3339.fullmatch(text.strip())
    if match is None:
        raise IntentError(f"{where}.value: {text!r} is not an RFC 3339 date-time such as 2026-04-12T23:20:50.52Z")
    day, clock, fraction, zone = match.groups()
    if zone not in ("Z", "z"):
        raise IntentError(f"{where}.value: {text!r} has the offset {zone}; F3548 times must be UTC, ending in 'Z'")
    micro = int((fraction or ".0")[1:7].ljust(6, "0"))  # nanoseconds (Go's RFC3339Nano) are cut to microseconds
    try:
        moment = datetime.fromisoformat(f"{day}T{clock}").replace(tzinfo=UTC)
    except ValueError as exc:
        raise IntentError(f"{where}.value: {text!r} is not a date-time: {exc}") from None
    return moment.replace(microsecond=micro)


def _lat_lng(value: Any, where: str) -> tuple[float, float]:
    d = _mapping(value, where)
    lat, lng = _number(d.get("lat"), f"{where}.lat"), _number(d.get("lng"), f"{where}.lng")
    if not -90.0 <= lat <= 90.0:
        raise IntentError(f"{where}.lat: {lat:g} is not a latitude (-90 to 90)")
    if not -180.0 <= lng <= 180.0:
        raise IntentError(f"{where}.lng: {lng:g} is not a longitude (-180 to 180)")
    return lng, lat


def _polygon(value: Any) -> Polygon:
    where = "volume.outline_polygon"
    vertices = _mapping(value, where).get("vertices")
    if not isinstance(vertices, list):
        raise IntentError(f"{where}.vertices: expected a list of {{lat, lng}}, got {_kind(vertices)}")
    if len(vertices) < 3:
        raise IntentError(f"{where}.vertices: {len(vertices)} given, a polygon needs at least 3")
    points = [_lat_lng(v, f"{where}.vertices[{k}]") for k, v in enumerate(vertices)]
    first: dict[tuple[float, float], int] = {}
    for k, p in enumerate(points):
        if p in first:
            also = (
                " (F3548: the last vertex does not repeat the first)" if first[p] == 0 and k == len(points) - 1 else ""
            )
            raise IntentError(f"{where}.vertices[{k}]: repeats vertex {first[p]}{also}")
        first[p] = k
    if max(p[0] for p in points) - min(p[0] for p in points) > 180.0:
        raise IntentError(f"{where}: spans more than 180 degrees of longitude (across the antimeridian), not supported")
    polygon = Polygon(points)
    if not polygon.is_valid or polygon.area == 0:
        why = explain_validity(polygon) if not polygon.is_valid else "no area"
        raise IntentError(f"{where}: not a simple polygon ({why}); F3548's edges may not cross")
    return polygon


__all__ = [
    "Intent",
    "IntentError",
    "Volume4D",
    "intent_of",
    "leg_times_of",
    "read_intents",
    "write_intent",
    "write_intents",
]

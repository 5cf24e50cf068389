"""What a view of a saved plan shows, worked out once from the ``--json`` document and the city.

Both views (the HTML map and the printable sheet) draw the same scene: the route and its way
back, the buildings near it with where each height came from, the point of smallest clearance,
the failsafe-RTL worst point, rejected features, and the fence and volumes when the plan has
them. Nothing here plans: a saved plan renders again from its document alone.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.city import Buildings, City, GeoJSONError, load_city
from geo.city.heights import HeightRules
from geo.frame import LocalFrame
from geo.terrain.ground import GroundGrid
from geo.voxels import Region
from missionplan.errors import BadInput
from missionplan.planning.terrain import load_terrain, on_the_ground
from missionplan.views.source import Rejected, height_source, rejected_near, source_features

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
NEAR_M = 300.0  # buildings this close to the route are drawn: context without 55k polygons
CLOSEST_STEP_M = 0.05  # sampling step when locating the point of smallest clearance on its segment


class ViewError(BadInput):
    """The plan or the city cannot be rendered (exit 2, like any bad input)."""


@dataclass(frozen=True)
class Closest:
    """Where the route comes closest to a building: a route point and the building point facing it."""

    distance: float  # metres, recomputed here from the geometry
    reported: float  # metres, as the document says
    route_point: FloatArray  # ENU
    building_point: FloatArray  # ENU
    building: int  # index into the city's buildings
    segment: int  # the route segment the route point is on
    label: str


@dataclass
class Scene:
    doc: Mapping[str, Any]
    city: City
    frame: LocalFrame
    route: FloatArray  # (N, 3) ENU waypoints, start and goal included
    route_lla: FloatArray  # (N, 3) lat, lon, alt above home
    stops: list[int]  # waypoint indices where the vehicle holds; a round trip turns back at the first
    near: IntArray  # indices into city.buildings of the buildings drawn
    near_enu: Buildings  # those buildings, footprints in the plan's frame
    how: list[str]  # per near building: where its height came from
    band_m: float  # the clearance band: safety distance plus tracking margin
    closest: Closest | None
    rtl_building: int | None  # index into city.buildings of what a failsafe RTL would hit, when unsafe
    rejected: list[Rejected] = field(default_factory=list)
    near_m: float = NEAR_M
    ground: GroundGrid | None = None  # the plan's DEM (``params.dem``) in this frame; None: flat

    @property
    def turn_back(self) -> int | None:
        """The waypoint where a round trip turns back (the goal), None for a one-way route."""
        return self.stops[0] if self.stops and 0 < self.stops[0] < len(self.route) - 1 else None

    @property
    def legs(self) -> tuple[FloatArray, FloatArray | None]:
        """The way out and, for a round trip, the way back (both ENU)."""
        k = self.turn_back
        return (self.route, None) if k is None else (self.route[: k + 1], self.route[k:])

    def mission_seq(self) -> list[int | None]:
        """Each waypoint's sequence number in the mission, when the document has one."""
        items = (self.doc.get("mission") or {}).get("items") or []
        takeoff = [it["seq"] for it in items if it.get("command") == 22]
        waypoints = [it["seq"] for it in items if it.get("command") == 16]
        seqs: list[int | None] = [None] * len(self.route)
        if takeoff:
            seqs[0] = int(takeoff[0])
        for i, seq in enumerate(waypoints[: len(self.route) - 1], start=1):
            seqs[i] = int(seq)
        return seqs


def build_scene(
    doc: Mapping[str, Any], city: City, *, geojson: Mapping[str, Any] | None = None, near_m: float = NEAR_M
) -> Scene:
    """The scene of a plan document over its city; ``geojson`` is the parsed file when the city came from a dict."""
    check_document(doc)
    origin = doc["frame"]["origin"]
    frame = LocalFrame(float(origin["lat"]), float(origin["lon"]))
    wps = doc["waypoints"]
    route = np.array([[w["e"], w["n"], w["u"]] for w in wps], float)
    route_lla = np.array([[w["lat"], w["lon"], w["alt"]] for w in wps], float)
    params = doc.get("params") or {}
    band = float(params.get("safety_distance", 1.0)) + float(params.get("tracking_margin", 0.0))
    features = source_features(geojson, city)
    near = buildings_near(city.buildings, frame, route, near_m)
    near_enu = city.buildings.subset(near).projected(frame)
    ground = _ground(params, frame, route, band + 10.0)
    if ground is not None and len(near_enu):  # as the plan saw them: standing on the DEM
        near_enu = on_the_ground(near_enu, ground)
    rules = plan_rules(params)
    how = [height_source(features, int(city.buildings.feature_index[b]), rules) for b in near]
    scene = Scene(
        doc=doc,
        city=city,
        frame=frame,
        route=route,
        route_lla=route_lla,
        stops=[int(s) for s in doc.get("stops") or []],
        near=near,
        near_enu=near_enu,
        how=how,
        band_m=band,
        closest=None,
        rtl_building=_rtl_building(doc, city),
        rejected=rejected_near(doc, features, _corridor_lonlat(frame, route, near_m)),
        near_m=near_m,
        ground=ground,
    )
    scene.closest = _closest(doc, city, frame, route)
    return scene


def check_document(doc: Any) -> None:
    """Refuse what is not a plan document: an error document, or JSON of another kind."""
    if not isinstance(doc, Mapping):
        raise ViewError(f"not a missionplan --json result: the top level is a {type(doc).__name__}")
    if "error" in doc:
        raise ViewError(
            f"this is an error document, not a plan: {doc['error']} (exit code {doc.get('exit_code', '?')}); "
            "nothing was planned to show"
        )
    missing = [k for k in ("frame", "waypoints", "start", "goal", "metrics") if k not in doc]
    if missing:
        raise ViewError(f"not a missionplan --json result: no {', '.join(repr(k) for k in missing)}")
    wps = doc["waypoints"]
    try:
        ok = len(wps) >= 2 and all(math.isfinite(float(w[k])) for w in wps for k in ("lat", "lon", "e", "n", "u"))
        ok = ok and math.isfinite(float(doc["frame"]["origin"]["lat"]) + float(doc["frame"]["origin"]["lon"]))
    except (TypeError, KeyError, ValueError):
        ok = False
    if not ok:
        raise ViewError("not a missionplan --json result: its waypoints or frame origin are malformed")


def plan_rules(params: Mapping[str, Any]) -> HeightRules:
    """The height rules a plan's city was read with (its document's ``params``)."""
    return HeightRules(float(params.get("meters_per_level", 3.0)), float(params.get("default_height", 10.0)))


def read_plan_city(doc: Mapping[str, Any], path: str | os.PathLike[str]) -> City:
    """The city file a plan was made over, read with the plan's own height rules and over the region it
    read (its ``input.region``; the whole file for a plan that read it whole)."""
    region = (doc.get("input") or {}).get("region")
    try:
        return load_city(
            path,
            plan_rules(doc.get("params") or {}),
            region=None if region is None else (region[0], region[1], region[2], region[3]),
        )
    except GeoJSONError as exc:
        raise ViewError(str(exc)) from None


def check_city_matches(doc: Mapping[str, Any], city: City) -> None:
    """The city must be the one the plan was made over: same counts, and it covers the route."""
    given = doc.get("input") or {}
    for key, have in (("features", city.report.features), ("buildings", city.report.buildings)):
        want = given.get(key)
        if want is not None and int(want) != have:
            raise ViewError(
                f"{city.source} does not match the plan: the plan was made over {want} {key} "
                f"({given.get('source', 'its city')}), this file has {have}"
            )
    lon0, lat0, lon1, lat1 = city.bbox
    frame = LocalFrame(float(doc["frame"]["origin"]["lat"]), float(doc["frame"]["origin"]["lon"]))
    e0, n0 = frame.lonlat_to_en([lon0, lon1], [lat0, lat1])
    margin = float((doc.get("params") or {}).get("margin", 60.0)) + 1.0
    for w in doc["waypoints"]:
        if not (e0[0] - margin <= w["e"] <= e0[1] + margin and n0[0] - margin <= w["n"] <= n0[1] + margin):
            raise ViewError(
                f"{city.source} does not match the plan: waypoint {w['lat']:.6f}, {w['lon']:.6f} lies outside "
                "the area the file covers"
            )


def height_range(buildings: Buildings) -> tuple[float, float]:
    """The lowest and highest building read (the file's, or its region's when the plan read one; their tops,
    metres above their own ground): the
    ends of the colour scale, so a building's colour means the same however near the route it is,
    and a route far from every building still shows the city's heights (0 to 0 with none)."""
    tops = buildings.tops[np.isfinite(buildings.tops)]
    return (float(tops.min()), float(tops.max())) if len(tops) else (0.0, 0.0)


def height_fraction(tops: npt.ArrayLike, scale: tuple[float, float]) -> FloatArray:
    """Where each height falls on the scale, 0 to 1 (the middle when every building is as tall)."""
    lo, hi = scale
    t = np.asarray(tops, float)
    if hi <= lo:
        return np.full(t.shape, 0.5)
    out: FloatArray = np.clip((t - lo) / (hi - lo), 0.0, 1.0)
    return out


def buildings_near(buildings: Buildings, frame: LocalFrame, route: FloatArray, distance: float) -> IntArray:
    """Indices of the buildings within ``distance`` metres (horizontally) of the route."""
    corridor = _corridor_lonlat(frame, route, distance * 1.05)  # a little wide: the exact test follows
    candidates = np.asarray(shapely.STRtree(buildings.footprints).query(corridor, predicate="intersects"), np.int64)
    candidates.sort()
    if not len(candidates):
        return candidates
    projected = shapely.transform(buildings.footprints[candidates], frame.transform_coords)
    return np.asarray(candidates[shapely.dwithin(projected, _line(route), distance)], np.int64)


def ground_distance(route: FloatArray) -> FloatArray:
    """Cumulative horizontal distance along the route at each waypoint."""
    steps = np.hypot(*np.diff(route[:, :2], axis=0).T) if len(route) > 1 else np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(steps)])


@dataclass(frozen=True)
class Profile:
    s: FloatArray  # metres along the route over the ground, one sample a metre (and the end)
    route_alt: FloatArray  # the route's altitude there
    tallest: FloatArray  # the tallest building top within the clearance band there; the ground over open ground
    waypoint_s: FloatArray  # where each waypoint is along the route
    waypoint_alt: FloatArray  # and its altitude (a pure climb has two waypoints at one s)
    ground: FloatArray  # the ground's height there, above home's (0 when flat)


def _ground(params: Mapping[str, Any], frame: LocalFrame, route: FloatArray, near_m: float) -> GroundGrid | None:
    """The DEM the plan was made over, read again within ``near_m`` of the route (the map's region
    held it; buildings drawn farther off stand on its edge); a DEM that is gone is a clear error."""
    dem = params.get("dem")
    if not dem:
        return None
    lo, hi = route[:, :2].min(axis=0) - near_m, route[:, :2].max(axis=0) + near_m
    try:
        terrain = load_terrain(
            str(dem),
            frame,
            Region(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
            float(params.get("geoid_offset", 0.0)),
        )
    except BadInput as exc:
        raise ViewError(f"the plan was made over a DEM that cannot be read now ({exc})") from None
    return terrain.ground if terrain is not None else None


def altitude_profile(
    route: FloatArray, buildings: Buildings, band: float, step: float = 1.0, ground: GroundGrid | None = None
) -> Profile:
    """Under each ``step`` metres of the route: the tallest building top within ``band`` of it (ENU
    buildings, standing on ``ground`` when there is one) and the ground's height."""
    ws = ground_distance(route)
    total = float(ws[-1])
    s = np.append(np.arange(0.0, total, step), total) if total > 0 else np.zeros(1)
    # the route at s: interpolate along the legs, a pure climb (zero ground length) keeps its top
    e = np.interp(s, ws, route[:, 0])
    n = np.interp(s, ws, route[:, 1])
    alt = np.interp(s, ws, route[:, 2])
    under = ground.at(e, n) if ground is not None else np.zeros(len(s))
    tallest = under.copy()
    if len(buildings):
        points = shapely.points(e, n)
        hit_building, hit_point = shapely.STRtree(points).query(
            buildings.footprints, predicate="dwithin", distance=band
        )
        np.maximum.at(tallest, hit_point, buildings.tops[hit_building])
    return Profile(s=s, route_alt=alt, tallest=tallest, waypoint_s=ws, waypoint_alt=route[:, 2].copy(), ground=under)


def place_labels(route: FloatArray, near: float = 1.0) -> list[str | None]:
    """One label per place: waypoints within ``near`` metres of an earlier one (a round trip's home, a
    short leg) join its label ("0, 12") instead of covering it."""
    labels: list[str | None] = []
    owners: list[int] = []
    for i, p in enumerate(route):
        owner = next((j for j in owners if float(np.linalg.norm(route[j] - p)) < near), None)
        if owner is None:
            owners.append(i)
            labels.append(str(i))
        else:
            labels[owner] = f"{labels[owner]}, {i}"
            labels.append(None)
    return labels


def building_index(city: City, description: str | None) -> int | None:
    """The city's building named by a description such as 'building #49 (Kunsthaus)'."""
    if not description:
        return None
    m = re.match(r"building #(\d+)", description)
    if not m:
        return None
    hit = np.flatnonzero(city.buildings.feature_index == int(m.group(1)))
    return int(hit[0]) if len(hit) else None


def _line(route: FloatArray) -> shapely.Geometry:
    xy = route[:, :2]
    if len(xy) < 2 or float(np.ptp(xy, axis=0).max()) < 1e-9:
        return shapely.Point(xy[0])
    return shapely.LineString(xy)


def _corridor_lonlat(frame: LocalFrame, route: FloatArray, distance: float) -> shapely.Geometry:
    """The area within ``distance`` of the route, as a lon/lat polygon (to query lon/lat footprints)."""
    xy = route[:, :2]
    # leg by leg: GEOS loses part of the buffer of a line that doubles back on itself (a round trip)
    legs = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1)) if len(xy) > 1 else [shapely.Point(xy[0])]
    area = shapely.union_all(shapely.buffer(legs, max(distance, 1.0), quad_segs=8))
    area = shapely.segmentize(area, 50.0)
    return shapely.transform(area, lambda en: np.column_stack(frame.en_to_lonlat(en[:, 0], en[:, 1])))


def _rtl_building(doc: Mapping[str, Any], city: City) -> int | None:
    rtl = doc.get("failsafe_rtl")
    if not isinstance(rtl, Mapping) or rtl.get("safe", True):
        return None
    return building_index(city, rtl.get("building"))


def _closest(doc: Mapping[str, Any], city: City, frame: LocalFrame, route: FloatArray) -> Closest | None:
    """Locate the document's smallest clearance: on its segment, against its building."""
    info = doc.get("clearance") or {}
    b = building_index(city, info.get("nearest_building"))
    reported = info.get("min_m")
    if b is None or reported is None or len(route) < 2:
        return None
    seg = info.get("segment")
    segments = [int(seg)] if isinstance(seg, int) and 0 <= seg < len(route) - 1 else range(len(route) - 1)
    footprint = shapely.transform(city.buildings.footprints[b], frame.transform_coords)
    bottom, top = float(city.buildings.bottoms[b]), float(city.buildings.tops[b])
    best: tuple[float, FloatArray, int] = (math.inf, route[0], 0)
    for k in segments:
        a, c = route[k], route[k + 1]
        n = min(20000, max(2, math.ceil(float(np.linalg.norm(c - a)) / CLOSEST_STEP_M) + 1))
        t = np.linspace(0.0, 1.0, n)
        d, i = _nearest_on(a, c, t, footprint, bottom, top)
        if d < best[0]:
            lo, hi = t[max(i - 1, 0)], t[min(i + 1, n - 1)]
            d2, j = _nearest_on(a, c, (fine := np.linspace(lo, hi, 201)), footprint, bottom, top)
            best = (d2, a + (c - a) * fine[j], k) if d2 <= d else (d, a + (c - a) * t[i], k)
    distance, p, segment = best
    q = shapely.get_coordinates(shapely.shortest_line(shapely.Point(p[0], p[1]), footprint))[-1]
    facing = np.array([q[0], q[1], min(max(p[2], bottom), top)])
    label = f"{float(reported):.2f} m to {city.buildings.describe(b)}, {top:.0f} m tall"
    return Closest(float(distance), float(reported), p, facing, b, segment, label)


def _nearest_on(
    a: FloatArray, c: FloatArray, t: FloatArray, footprint: shapely.Geometry, bottom: float, top: float
) -> tuple[float, int]:
    pts = a + np.outer(t, c - a)
    dxy = shapely.distance(shapely.points(pts[:, 0], pts[:, 1]), footprint)
    dz = np.maximum.reduce([bottom - pts[:, 2], pts[:, 2] - top, np.zeros(len(pts))])
    d = np.hypot(dxy, dz)
    i = int(np.argmin(d))
    return float(d[i]), i

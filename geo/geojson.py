"""Buildings (footprints with vertical extents) and mission end points from GeoJSON.

Accepts RFC 7946 FeatureCollection, Feature or bare geometry roots; Polygon and
MultiPolygon footprints (holes and either winding), and the polygons of a GeometryCollection;
heights as ``geo.heights`` reads them. Every feature that is not used is accounted for:
non-polygon features are counted, rejected ones are listed with their index and reason,
repaired ones with what was wrong. Bad height data never removes an obstacle: a footprint
whose height cannot be read is kept at a conservative height (``geo.heights.conservative_top``)
and listed with its index, the reason and the height taken.
A file that cannot be used at all raises ``GeoJSONError`` with one clear message.
Reading the file is ``geo.geojson_read``'s job; making the footprints, all at once, ``geo.footprints``'.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np
import numpy.typing as npt
import shapely

from geo.footprints import FOOTPRINT_TYPES, POLYGONAL, build_footprints
from geo.frame import LocalFrame
from geo.geojson_read import GeoJSONError, gc_paused, read_json, too_big
from geo.heights import HeightRules, UnreadableExtent, VerticalExtent, read_extent, resolve_unreadable

__all__ = ["Buildings", "City", "EndPoint", "GeoJSONError", "LoadReport", "load_city"]

_GEOGRAPHIC_CRS = ("CRS84", "EPSG::4326", "EPSG:4326", "CRS:84")
_MULTI_VALUED_EXAMPLES = 10


@dataclass(frozen=True)
class EndPoint:
    """A start or goal given in the file: lon/lat degrees, altitude above home if given."""

    lat: float
    lon: float
    alt: float | None
    feature_index: int


@dataclass
class LoadReport:
    features: int = 0
    buildings: int = 0
    skipped_non_polygon: int = 0
    rejected: list[tuple[int, str]] = field(default_factory=list)
    repaired: list[tuple[int, str]] = field(default_factory=list)
    # buildings kept although their height tags cannot be read: (feature, why and what was taken, top, bottom)
    height_unreadable: list[tuple[int, str, float, float]] = field(default_factory=list)
    # GeometryCollection members that are not polygons, left out of the building's footprint
    ignored_members: list[tuple[int, str]] = field(default_factory=list)
    height_sources: dict[str, int] = field(default_factory=dict)
    # buildings with a tag holding several values ("2;4;11"), read as their tallest; the first few as examples
    multi_valued: int = 0
    multi_valued_examples: list[tuple[int, str]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "features": self.features,
            "buildings": self.buildings,
            "skipped_non_polygon": self.skipped_non_polygon,
            "rejected": [{"feature": i, "reason": r} for i, r in self.rejected],
            "repaired": [{"feature": i, "reason": r} for i, r in self.repaired],
            "height_unreadable": [
                {"feature": i, "reason": r, "height_m": top, "bottom_m": bottom}
                for i, r, top, bottom in self.height_unreadable
            ],
            "ignored_members": [{"feature": i, "reason": r} for i, r in self.ignored_members],
            "height_sources": dict(self.height_sources),
            "multi_valued": self.multi_valued,
            "multi_valued_examples": [{"feature": i, "tags": t} for i, t in self.multi_valued_examples],
        }


@dataclass
class Buildings:
    """Footprints (shapely, in the coordinates they were given in) with bottoms and tops in metres."""

    footprints: npt.NDArray[np.object_]
    bottoms: npt.NDArray[np.float64]
    tops: npt.NDArray[np.float64]
    feature_index: npt.NDArray[np.int64]
    names: list[str | None]

    def __len__(self) -> int:
        return len(self.footprints)

    def projected(self, frame: LocalFrame) -> Buildings:
        """The same buildings with footprints in the frame's east/north metres."""
        return Buildings(
            footprints=shapely.transform(self.footprints, frame.transform_coords),
            bottoms=self.bottoms,
            tops=self.tops,
            feature_index=self.feature_index,
            names=self.names,
        )

    def subset(self, index: npt.ArrayLike) -> Buildings:
        """The buildings at ``index`` (positions into these), in that order, as plain Buildings."""
        idx = np.asarray(index, np.int64)
        return Buildings(
            footprints=self.footprints[idx],
            bottoms=self.bottoms[idx],
            tops=self.tops[idx],
            feature_index=self.feature_index[idx],
            names=[self.names[int(i)] for i in idx],
        )

    def describe(self, i: int) -> str:
        name = self.names[i]
        label = f"building #{int(self.feature_index[i])}"
        return f"{label} ({name})" if name else label


@dataclass
class City:
    buildings: Buildings  # lon/lat footprints
    bbox: tuple[float, float, float, float]  # lon_min, lat_min, lon_max, lat_max covered by the data
    start: EndPoint | None
    goal: EndPoint | None
    report: LoadReport
    source: str


def load_city(source: str | os.PathLike[str] | Mapping[str, Any], rules: HeightRules | None = None) -> City:
    """Read a GeoJSON file (path) or an already parsed GeoJSON object (dict)."""
    rules = rules or HeightRules()
    with gc_paused():
        if isinstance(source, Mapping):
            return _parse(source, rules, "<dict>")
        path = Path(source)
        try:
            return _parse(read_json(path), rules, str(path))
        except MemoryError:
            raise too_big(path) from None


def _parse(doc: Any, rules: HeightRules, source: str) -> City:
    if not isinstance(doc, Mapping):
        raise GeoJSONError(f"{source} is not GeoJSON: the top level is a {type(doc).__name__}, not an object")
    _check_crs(doc, source)
    features = _features_of(doc, source)

    report = LoadReport(features=len(features))
    ends: dict[str, EndPoint] = {}
    # The polygonal features, their properties and heights (or why not); footprints are made all at once.
    candidates: list[int] = []
    geometries: list[Mapping[str, Any]] = []
    properties: list[Mapping[str, Any]] = []
    extents: list[VerticalExtent | UnreadableExtent | str] = []
    for index, feature in enumerate(features):
        geometry, props = _geometry_and_properties(feature)
        gtype = geometry.get("type") if _is_mapping(geometry) else None
        if gtype == "Point" and props.get("role") in ("start", "goal"):
            _take_end_point(ends, index, geometry, props, source)
            continue
        if gtype not in FOOTPRINT_TYPES:
            report.skipped_non_polygon += 1
            continue
        candidates.append(index)
        geometries.append(geometry)
        properties.append(props)
        extents.append(_extent(props, rules))

    footprints = build_footprints(geometries)
    tallest = _tallest(extents)
    kept: list[int] = []
    chosen: list[VerticalExtent] = []
    for k, index in enumerate(candidates):
        if k in footprints.repaired:
            report.repaired.append((index, footprints.repaired[k]))
        extent = extents[k]
        if k in footprints.rejected or isinstance(extent, str):
            report.rejected.append((index, footprints.rejected.get(k) or str(extent)))
            continue
        if k in footprints.ignored:
            report.ignored_members.append((index, footprints.ignored[k]))
        if isinstance(extent, UnreadableExtent):
            extent, why = resolve_unreadable(extent, tallest, rules)
            report.height_unreadable.append((index, why, extent.top, extent.bottom))
        kept.append(k)
        chosen.append(extent)
        report.height_sources[extent.source] = report.height_sources.get(extent.source, 0) + 1
        if extent.multi_valued:
            _count_multi_valued(report, index, properties[k], extent)

    report.buildings = len(kept)
    if not kept:
        detail = f"{report.features} features"
        if report.rejected:
            first = report.rejected[0]
            detail += f", {len(report.rejected)} rejected (first: feature {first[0]}: {first[1]})"
        raise GeoJSONError(f"{source} has no usable building polygons ({detail})")

    buildings = Buildings(
        footprints=footprints.geoms[kept],
        bottoms=np.fromiter((e.bottom for e in chosen), float, len(chosen)),
        tops=np.fromiter((e.top for e in chosen), float, len(chosen)),
        feature_index=np.asarray(candidates, np.int64)[kept],
        names=[_name_of(properties[k]) for k in kept],
    )
    _check_lonlat(buildings.footprints, ends, source)
    return City(
        buildings=buildings,
        bbox=_covered_bbox(doc, buildings.footprints, ends),
        start=ends.get("start"),
        goal=ends.get("goal"),
        report=report,
        source=source,
    )


def _extent(props: Mapping[str, Any], rules: HeightRules) -> VerticalExtent | UnreadableExtent | str:
    """The building's vertical extent, what is wrong with its height tags, or why it is no obstacle."""
    if _is_underground(props):
        return "underground, no obstacle to flight"
    return read_extent(props, rules)


def _tallest(extents: list[VerticalExtent | UnreadableExtent | str]) -> float | None:
    """The tallest top read from a height or levels tag, over all polygonal features above ground (also those
    whose geometry is rejected: their heights are still what the file says a building here can be)."""
    tops = [e.top for e in extents if not isinstance(e, str) and e.top is not None and e.source in ("height", "levels")]
    return max(tops, default=None)


def _count_multi_valued(report: LoadReport, index: int, props: Mapping[str, Any], extent: VerticalExtent) -> None:
    report.multi_valued += 1
    if len(report.multi_valued_examples) < _MULTI_VALUED_EXAMPLES:
        tags = ", ".join(f"{tag}={props[tag]!r}" for tag in extent.multi_valued)
        report.multi_valued_examples.append((index, f"{tags}: top {extent.top:g} m, bottom {extent.bottom:g} m"))


def _check_crs(doc: Mapping[str, Any], source: str) -> None:
    crs = doc.get("crs")
    if not isinstance(crs, Mapping):
        return
    props = crs.get("properties")
    name = str(props.get("name", "")) if _is_mapping(props) else ""
    if name and not any(name.upper().endswith(tag) for tag in _GEOGRAPHIC_CRS):
        raise GeoJSONError(
            f"{source} declares crs {name!r}; GeoJSON must be lon/lat degrees (EPSG:4326): "
            "reproject it first, e.g. ogr2ogr -t_srs EPSG:4326"
        )


def _features_of(doc: Mapping[str, Any], source: str) -> list[Any]:
    kind = doc.get("type")
    if kind == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise GeoJSONError(f"{source}: the FeatureCollection has no 'features' list")
        if not features:
            raise GeoJSONError(f"{source}: the FeatureCollection has no features")
        return features
    if kind == "Feature":
        return [doc]
    if kind in POLYGONAL or kind in ("Point", "MultiPoint", "LineString", "MultiLineString", "GeometryCollection"):
        return [{"type": "Feature", "geometry": doc, "properties": {}}]
    if kind is None:
        raise GeoJSONError(f"{source} is not GeoJSON: the top-level object has no 'type'")
    raise GeoJSONError(f"{source} is not GeoJSON: unknown type {kind!r}")


def _geometry_and_properties(feature: Any) -> tuple[Any, Mapping[str, Any]]:
    if not _is_mapping(feature):
        return None, {}
    props = feature.get("properties")
    return feature.get("geometry"), props if _is_mapping(props) else {}


def _is_mapping(value: Any) -> TypeGuard[Mapping[str, Any]]:
    # parsed JSON holds plain dicts: skip the slower abstract-class check for them, once per feature counts
    return type(value) is dict or isinstance(value, Mapping)


def _is_underground(props: Mapping[str, Any]) -> bool:
    return props.get("is_underground") is True or props.get("location") == "underground"


def _name_of(props: Mapping[str, Any]) -> str | None:
    for key in ("name", "id", "@id"):
        value = props.get(key)
        if isinstance(value, str) and value:
            return value
    names = props.get("names")
    if isinstance(names, Mapping) and isinstance(names.get("primary"), str):
        return str(names["primary"])
    return None


def _take_end_point(
    ends: dict[str, EndPoint], index: int, geometry: Mapping[str, Any], props: Mapping[str, Any], source: str
) -> None:
    role = str(props["role"])
    coords = geometry.get("coordinates")
    try:
        lon, lat = float(coords[0]), float(coords[1])  # type: ignore[index]
    except (TypeError, ValueError, IndexError):
        raise GeoJSONError(f"{source}: feature {index} ({role} point) has malformed coordinates") from None
    alt_value = props.get("alt", props.get("altitude"))
    try:
        alt = None if alt_value is None else float(alt_value)
    except (TypeError, ValueError):
        raise GeoJSONError(f"{source}: feature {index} ({role} point) has alt {alt_value!r}, not a number") from None
    if role in ends:
        raise GeoJSONError(
            f"{source}: two Point features have role {role!r} (features {ends[role].feature_index} and {index})"
        )
    ends[role] = EndPoint(lat=lat, lon=lon, alt=alt, feature_index=index)


def _check_lonlat(footprints: npt.NDArray[np.object_], ends: Mapping[str, EndPoint], source: str) -> None:
    coords = shapely.get_coordinates(footprints)
    lon, lat = coords[:, 0], coords[:, 1]
    bad = ~((np.abs(lon) <= 180.0) & (np.abs(lat) <= 90.0))
    if bad.any():
        x, y = coords[np.argmax(bad)]
        raise GeoJSONError(
            f"{source}: coordinates such as ({x:.6g}, {y:.6g}) are not lon/lat degrees "
            "(projected metres, e.g. Web Mercator EPSG:3857?); GeoJSON must be EPSG:4326 lon/lat: "
            "reproject it first, e.g. ogr2ogr -t_srs EPSG:4326"
        )
    for role, end in ends.items():
        if not (abs(end.lon) <= 180.0 and abs(end.lat) <= 90.0):
            raise GeoJSONError(f"{source}: the {role} point ({end.lon:.6g}, {end.lat:.6g}) is not lon/lat degrees")


def _covered_bbox(
    doc: Mapping[str, Any], footprints: npt.NDArray[np.object_], ends: Mapping[str, EndPoint]
) -> tuple[float, float, float, float]:
    """The area the data speaks for: the file's own ``bbox`` if it has one, else all features' extent."""
    declared = doc.get("bbox")
    if isinstance(declared, list) and len(declared) in (4, 6):
        try:
            values = [float(v) for v in declared]
        except (TypeError, ValueError):
            values = []
        if values and all(math.isfinite(v) for v in values):
            half = len(values) // 2
            return values[0], values[1], values[half], values[half + 1]
    lon_min, lat_min, lon_max, lat_max = shapely.total_bounds(footprints)
    for end in ends.values():
        lon_min, lon_max = min(lon_min, end.lon), max(lon_max, end.lon)
        lat_min, lat_max = min(lat_min, end.lat), max(lat_max, end.lat)
    return float(lon_min), float(lat_min), float(lon_max), float(lat_max)

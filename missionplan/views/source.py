"""What only the original GeoJSON file knows: each building's height tags, the rejected features' geometry.

The loader keeps per-feature height sources only as counts and drops rejected features, so the
views read the file again (once per file while it is unchanged) when a building's tooltip or a
rejected outline needs it.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import shape

from geo.city import City
from geo.city.heights import HeightError, HeightRules, vertical_extent


@dataclass(frozen=True)
class Rejected:
    feature: int
    reason: str
    geometry: shapely.Geometry | None  # lon/lat; None when the feature has nothing drawable


def source_features(geojson: Mapping[str, Any] | None, city: City) -> Sequence[Any] | None:
    """The features as the loader indexed them, from the given document or the city's source file."""
    doc: Any = geojson
    if doc is None:
        path = Path(city.source)
        if city.source.startswith("<") or not path.is_file() or city.report.file_format != "GeoJSON":
            return None  # the other formats' readers keep no per-feature tags for the tooltips
        stat = path.stat()
        doc = read_geojson_cached(str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if not isinstance(doc, Mapping):
        return None
    if doc.get("type") == "FeatureCollection":
        features = doc.get("features")
        return features if isinstance(features, list) else None
    if doc.get("type") == "Feature":
        return [doc]
    return [{"type": "Feature", "geometry": doc, "properties": {}}]


@functools.lru_cache(maxsize=1)
def read_geojson_cached(path: str, mtime_ns: int, size: int) -> Any:
    """The parsed file, kept while it is unchanged: a map and a sheet of one plan read it once (14 MB: 1.5 s)."""
    try:
        return json.loads(Path(path).read_bytes().decode("utf-8-sig"))
    except (OSError, ValueError):
        return None


def _props(features: Sequence[Any] | None, index: int) -> Mapping[str, Any] | None:
    if features is None or not 0 <= index < len(features) or not isinstance(features[index], Mapping):
        return None
    props = features[index].get("properties")
    return props if isinstance(props, Mapping) else {}


def height_source(features: Sequence[Any] | None, index: int, rules: HeightRules) -> str:
    """Where a building's height came from, in words, with the tag as the file gives it."""
    props = _props(features, index)
    if props is None:
        return "source unknown (original file not available)"
    try:
        extent = vertical_extent(props, rules)
    except HeightError as exc:
        return f"unreadable tags ({exc}), kept at a conservative height"
    if extent.source == "height":
        return f"height tag {props.get('height')!r}"
    if extent.source == "levels":
        tag = "building:levels" if props.get("building:levels") is not None else "num_floors"
        return f"{tag} {props.get(tag)!r} x {rules.meters_per_level:g} m"
    return f"default {rules.default_height:g} m (no height or levels tag)"


def rejected_near(doc: Mapping[str, Any], features: Sequence[Any] | None, corridor: shapely.Geometry) -> list[Rejected]:
    """The rejected features near the route, with their geometry from the original file when it is there."""
    out = []
    for entry in (doc.get("input") or {}).get("rejected") or []:
        index, reason = int(entry["feature"]), str(entry.get("reason", ""))
        geom = _drawable(features[index].get("geometry")) if features and 0 <= index < len(features) else None
        if geom is not None and not shapely.intersects(geom, corridor):
            continue
        out.append(Rejected(index, reason, geom))
    return out


def _drawable(geometry: Any) -> shapely.Geometry | None:
    """The geometry as shapely, or failing that (malformed polygons are why features are rejected) its points."""
    try:
        geom = shape(geometry)
        if not geom.is_empty:
            return shapely.force_2d(geom)
    except Exception:  # shapely raises several types for malformed coordinates
        pass
    pairs: list[tuple[float, float]] = []

    def walk(value: Any) -> None:
        if isinstance(value, list) and len(value) >= 2 and all(isinstance(v, (int, float)) for v in value[:2]):
            if all(math.isfinite(float(v)) for v in value[:2]):
                pairs.append((float(value[0]), float(value[1])))
        elif isinstance(value, list):
            for v in value:
                walk(v)

    walk(geometry.get("coordinates") if isinstance(geometry, Mapping) else None)
    if len(pairs) >= 2:
        return shapely.LineString(pairs)
    return shapely.Point(pairs[0]) if pairs else None

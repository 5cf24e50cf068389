"""The GeoJSON reader: buildings and mission end points from an RFC 7946 file or parsed object.

Accepts FeatureCollection, Feature or bare geometry roots; Polygon and MultiPolygon footprints
(holes and either winding), and the polygons of a GeometryCollection. Non-polygon features are
counted; Point features with ``"role": "start"`` / ``"goal"`` are the mission's end points.
The file is parsed whole (JSON has no index); with a region, only the footprints that meet it
go on to heights and projection. Reading the file is ``geo.geojson_read``'s job, making the
footprints ``geo.city.footprints``', and the rest, for every format alike, ``geo.city.assemble``'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from geo.city.assemble import FileRead, take_end_point
from geo.city.footprints import FOOTPRINT_TYPES, POLYGONAL, build_footprints
from geo.city.model import declared_box
from geo.geojson_read import GeoJSONError, gc_paused, read_json, too_big

__all__ = ["read_geojson", "read_geojson_doc"]

_GEOGRAPHIC_CRS = ("CRS84", "EPSG::4326", "EPSG:4326", "CRS:84")


def read_geojson(path: Path) -> FileRead:
    """The features of a GeoJSON file."""
    with gc_paused():
        try:
            return read_geojson_doc(read_json(path), str(path))
        except MemoryError:
            raise too_big(path) from None


def read_geojson_doc(doc: Any, source: str) -> FileRead:
    """The features of a parsed GeoJSON object."""
    if not isinstance(doc, Mapping):
        raise GeoJSONError(f"{source} is not GeoJSON: the top level is a {type(doc).__name__}, not an object")
    _check_crs(doc, source)
    features = _features_of(doc, source)
    ends: dict[str, Any] = {}
    skipped = 0
    candidates: list[int] = []
    geometries: list[Mapping[str, Any]] = []
    properties: list[Mapping[str, Any]] = []
    for index, feature in enumerate(features):
        geometry, props = _geometry_and_properties(feature)
        gtype = geometry.get("type") if _is_mapping(geometry) else None
        if gtype == "Point" and props.get("role") in ("start", "goal"):
            lon, lat = _point(geometry, index, props, source)
            take_end_point(ends, index, lon, lat, props, source)
            continue
        if gtype not in FOOTPRINT_TYPES:
            skipped += 1
            continue
        candidates.append(index)
        geometries.append(geometry)
        properties.append(props)
    return FileRead(
        footprints=build_footprints(geometries),
        properties=properties,
        index=np.asarray(candidates, np.int64),
        features=len(features),
        file_format="GeoJSON",
        extent=declared_box(doc.get("bbox")),
        skipped_non_polygon=skipped,
        ends=ends,
    )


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


def _point(geometry: Mapping[str, Any], index: int, props: Mapping[str, Any], source: str) -> tuple[float, float]:
    coords = geometry.get("coordinates")
    try:
        return float(coords[0]), float(coords[1])  # type: ignore[index]
    except (TypeError, ValueError, IndexError):
        raise GeoJSONError(f"{source}: feature {index} ({props['role']} point) has malformed coordinates") from None

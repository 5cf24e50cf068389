"""The OpenStreetMap PBF reader (pyosmium): building outlines and parts, from ways and multipolygons.

osmium assembles the areas in C++: closed ways, and ``type=multipolygon`` relations with their
inner rings, nodes shared between ways included. Only objects tagged ``building`` or
``building:part`` are assembled; their tags are the properties, as an Overpass GeoJSON export
has them (``@id`` is ``way/ID`` or ``relation/ID``), so the height rules and the parts rule are the
GeoJSON ones. With a region, each area's box is checked before its tags are copied: the file
is read once, whole (a PBF has no spatial index). A building that osmium cannot assemble (an
unclosed way, a broken multipolygon) is rejected and listed, not silently dropped.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np
import shapely

from geo.city.assemble import CityError, FileRead
from geo.city.footprints import shape_footprints
from geo.city.model import LonLatBox

_BUILDING_KEYS = ("building", "building:part")


def read_osm(path: Path, file_format: str, region: LonLatBox | None) -> FileRead:
    """The buildings and building parts of an OSM PBF or XML file (``file_format`` says which, for the report)."""
    import osmium

    wkb_factory = osmium.geom.WKBFactory()
    wkb: list[str] = []
    properties: list[dict[str, Any]] = []
    index: list[int] = []  # each area's place among the file's building areas, region or not
    assembled: set[tuple[str, int]] = set()
    tagged: list[tuple[str, int, bool]] = []  # every building way / relation: (type, id, closed)
    x0, y0, x1, y1 = region if region is not None else (-np.inf, -np.inf, np.inf, np.inf)
    extent = [np.inf, np.inf, -np.inf, -np.inf]
    features = 0
    try:
        processor = (
            osmium.FileProcessor(str(path))
            .with_areas(osmium.filter.KeyFilter(*_BUILDING_KEYS))
            .with_filter(osmium.filter.KeyFilter(*_BUILDING_KEYS))
        )
        for obj in processor:  # typed loosely: osmium's stubs do not narrow on is_area() and friends
            obj = cast(Any, obj)
            if obj.is_area():
                kind = "way" if obj.from_way() else "relation"
                assembled.add((kind, obj.orig_id()))
                lon0, lat0, lon1, lat1 = _box(obj)
                extent = [min(extent[0], lon0), min(extent[1], lat0), max(extent[2], lon1), max(extent[3], lat1)]
                if lon0 > x1 or lon1 < x0 or lat0 > y1 or lat1 < y0:
                    continue
                index.append(len(assembled) - 1)
                try:
                    wkb.append(wkb_factory.create_multipolygon(obj))
                except RuntimeError:  # osmium assembled it but cannot write it: an area with no rings left
                    wkb.append("")
                properties.append({"@id": f"{kind}/{obj.orig_id()}", **{t.k: t.v for t in obj.tags}})
            elif obj.is_way():
                features += 1
                tagged.append(("way", obj.id, obj.is_closed()))
            elif obj.is_relation():
                features += 1
                if obj.tags.get("type") in ("multipolygon", "boundary"):
                    tagged.append(("relation", obj.id, True))
    except RuntimeError as exc:
        raise CityError(f"{path} cannot be read as OpenStreetMap data: {str(exc).splitlines()[0]}") from None
    if not tagged:
        raise CityError(
            f"{path} holds no OpenStreetMap buildings (no way or relation tagged building=* or building:part=*)"
        )
    rejected = [(kind, osm_id, closed) for kind, osm_id, closed in tagged if (kind, osm_id) not in assembled]
    geoms = np.asarray([shapely.from_wkb(bytes.fromhex(w)) if w else None for w in wkb], dtype=object)
    geoms = np.concatenate([geoms, np.full(len(rejected), None, dtype=object)])
    footprints = shape_footprints(geoms)
    for k, (kind, osm_id, closed) in enumerate(rejected, start=len(wkb)):
        index.append(len(assembled) + k - len(wkb))
        footprints.rejected[k] = f"{kind}/{osm_id}: " + (
            "the building way is not closed, no footprint" if not closed else "its multipolygon cannot be assembled"
        )
        properties.append({"@id": f"{kind}/{osm_id}"})
    return FileRead(
        footprints=footprints,
        properties=properties,
        index=np.asarray(index, np.int64),
        features=features,
        file_format=file_format,
        extent=(extent[0], extent[1], extent[2], extent[3]) if np.isfinite(extent).all() else None,
    )


def _box(area: Any) -> tuple[float, float, float, float]:
    """The box of the area's outer rings."""
    lon_min = lat_min = np.inf
    lon_max = lat_max = -np.inf
    for ring in area.outer_rings():
        for node in ring:
            lon, lat = node.lon, node.lat
            lon_min, lon_max = min(lon_min, lon), max(lon_max, lon)
            lat_min, lat_max = min(lat_min, lat), max(lat_max, lat)
    return lon_min, lat_min, lon_max, lat_max

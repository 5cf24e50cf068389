"""From a reader's features to a City: the same rules for every format.

A reader (``geo.city.geojson``, ``.ogr``, ``.geoparquet``, ``.osm``) hands over its polygonal
features as footprints (``geo.city.footprints``) with their properties and their numbers in the
file. Here, for all of them alike: only the footprints that meet the region are kept; heights are
read (``geo.city.heights``), an unreadable one kept conservatively, never dropped; an outline whose
building parts are in the data is drawn by its parts (``geo.city.parts``); footprints are put in
shapely's normal form, so that a footprint is the same, vertex for vertex, whichever format (ring
orientation, first vertex) it came in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.city.footprints import Footprints, shape_footprints
from geo.city.heights import HeightRules, UnreadableExtent, VerticalExtent, read_extent, resolve_unreadable
from geo.city.model import Buildings, City, EndPoint, LoadReport, LonLatBox
from geo.city.parts import draw_by_parts
from geo.geojson_read import GeoJSONError

_MULTI_VALUED_EXAMPLES = 10
_FOOTPRINT_TYPE_IDS = (
    shapely.GeometryType.POLYGON,
    shapely.GeometryType.MULTIPOLYGON,
    shapely.GeometryType.GEOMETRYCOLLECTION,
)


class CityError(GeoJSONError):
    """A city file that cannot be used at all, whatever its format; the message says why."""


@dataclass
class FileRead:
    """What a reader found: its polygonal features in file order (or the region's of them), and the rest."""

    footprints: Footprints  # one per polygonal feature read
    properties: Sequence[Mapping[str, Any]]  # one per polygonal feature read
    index: npt.NDArray[np.int64]  # each one's number in the file
    features: int  # how many the file holds
    file_format: str
    extent: LonLatBox | None = None  # the whole file's, when the file says; else that of what was read
    skipped_non_polygon: int = 0
    ends: dict[str, EndPoint] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def assemble(read: FileRead, rules: HeightRules, source: str, region: LonLatBox | None = None) -> City:
    """The city of a reader's features; with ``region``, only the buildings whose footprint meets that box."""
    footprints = read.footprints
    report = LoadReport(
        features=read.features,
        skipped_non_polygon=read.skipped_non_polygon,
        file_format=read.file_format,
        region=region,
        read=len(read.index),
        notes=list(read.notes),
    )
    geoms = footprints.geoms
    built = shapely.is_geometry(geoms)
    check_lonlat(geoms[built], read.ends, source)
    wanted = built if region is None else shapely.intersects(geoms, shapely.box(*region))
    # rejected features have no footprint to place; the reader only read them in (or near) the region
    # in the file's order, whatever order the reader found them in (a converted file is sorted in space)
    considered = [int(k) for k in np.argsort(read.index, kind="stable") if wanted[k] or k in footprints.rejected]
    extents = {k: _extent(read.properties[k], rules) for k in considered}
    tallest = _tallest(extents.values())
    kept: list[int] = []
    chosen: list[VerticalExtent] = []
    for k in considered:
        index = int(read.index[k])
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
            _count_multi_valued(report, index, read.properties[k], extent)

    if not kept and region is None:
        detail = f"{report.features} features"
        if report.rejected:
            first = report.rejected[0]
            detail += f", {len(report.rejected)} rejected (first: feature {first[0]}: {first[1]})"
        raise CityError(f"{source} has no usable building polygons ({detail})")

    buildings = Buildings(
        footprints=geoms[kept] if kept else np.empty(0, dtype=object),
        bottoms=np.fromiter((e.bottom for e in chosen), float, len(chosen)),
        tops=np.fromiter((e.top for e in chosen), float, len(chosen)),
        feature_index=read.index[kept].astype(np.int64) if kept else np.empty(0, np.int64),
        names=[name_of(read.properties[k]) for k in kept],
    )
    buildings, report.parts_used = draw_by_parts(buildings, [read.properties[k] for k in kept])
    buildings.footprints = canonical(buildings.footprints)
    report.buildings = len(buildings)
    return City(
        buildings=buildings,
        bbox=read.extent or covered_bbox(geoms[built], read.ends),
        start=read.ends.get("start"),
        goal=read.ends.get("goal"),
        report=report,
        source=source,
    )


def canonical(footprints: npt.NDArray[np.object_]) -> npt.NDArray[np.object_]:
    """Footprints in one form whatever the format wrote: a one-part MultiPolygon as its Polygon (osmium and
    some writers make every area a MultiPolygon), in shapely's normal form (ring orientation, first vertex)."""
    single = (shapely.get_type_id(footprints) == shapely.GeometryType.MULTIPOLYGON) & (
        shapely.get_num_geometries(footprints) == 1
    )
    if single.any():
        footprints = footprints.copy()
        footprints[single] = shapely.get_geometry(footprints[single], 0)
    return np.asarray(shapely.normalize(footprints), dtype=object)


def _extent(props: Mapping[str, Any], rules: HeightRules) -> VerticalExtent | UnreadableExtent | str:
    """The building's vertical extent, what is wrong with its height tags, or why it is no obstacle."""
    if props.get("is_underground") is True or props.get("location") == "underground":
        return "underground, no obstacle to flight"
    return read_extent(props, rules)


def _tallest(extents: Any) -> float | None:
    """The tallest top read from a height or levels tag among the features read (also those whose geometry is
    rejected: their heights are still what the data says a building here can be)."""
    tops = [e.top for e in extents if not isinstance(e, str) and e.top is not None and e.source in ("height", "levels")]
    return max(tops, default=None)


def _count_multi_valued(report: LoadReport, index: int, props: Mapping[str, Any], extent: VerticalExtent) -> None:
    report.multi_valued += 1
    if len(report.multi_valued_examples) < _MULTI_VALUED_EXAMPLES:
        tags = ", ".join(f"{tag}={props[tag]!r}" for tag in extent.multi_valued)
        report.multi_valued_examples.append((index, f"{tags}: top {extent.top:g} m, bottom {extent.bottom:g} m"))


def name_of(props: Mapping[str, Any]) -> str | None:
    for key in ("name", "id", "@id"):
        value = props.get(key)
        if isinstance(value, str) and value:
            return value
    names = props.get("names")
    if isinstance(names, Mapping) and isinstance(names.get("primary"), str):
        return str(names["primary"])
    return None


def take_end_point(
    ends: dict[str, EndPoint], index: int, lon: float, lat: float, props: Mapping[str, Any], source: str
) -> None:
    """Note a Point feature with ``role`` start or goal (``alt``/``altitude``: metres above home)."""
    role = str(props["role"])
    alt_value = props.get("alt", props.get("altitude"))
    try:
        alt = None if alt_value is None else float(alt_value)
    except (TypeError, ValueError):
        raise CityError(f"{source}: feature {index} ({role} point) has alt {alt_value!r}, not a number") from None
    if alt is not None and math.isnan(alt):
        alt = None
    if role in ends:
        raise CityError(
            f"{source}: two Point features have role {role!r} (features {ends[role].feature_index} and {index})"
        )
    ends[role] = EndPoint(lat=lat, lon=lon, alt=alt, feature_index=index)


def check_lonlat(footprints: npt.NDArray[np.object_], ends: Mapping[str, EndPoint], source: str) -> None:
    """Coordinates that cannot be lon/lat degrees (projected metres) get one clear error."""
    bounds = shapely.bounds(footprints)
    bad = ~((np.abs(bounds[:, [0, 2]]) <= 180.0).all(axis=1) & (np.abs(bounds[:, [1, 3]]) <= 90.0).all(axis=1))
    if bad.any():
        coords = shapely.get_coordinates(footprints[np.argmax(bad)])
        off = ~((np.abs(coords[:, 0]) <= 180.0) & (np.abs(coords[:, 1]) <= 90.0))
        x, y = coords[np.argmax(off)]
        raise CityError(
            f"{source}: coordinates such as ({x:.6g}, {y:.6g}) are not lon/lat degrees "
            "(projected metres, e.g. Web Mercator EPSG:3857?), and the file names no other CRS: "
            "reproject it first, e.g. ogr2ogr -t_srs EPSG:4326"
        )
    for role, end in ends.items():
        if not (abs(end.lon) <= 180.0 and abs(end.lat) <= 90.0):
            raise CityError(f"{source}: the {role} point ({end.lon:.6g}, {end.lat:.6g}) is not lon/lat degrees")


def covered_bbox(footprints: npt.NDArray[np.object_], ends: Mapping[str, EndPoint]) -> LonLatBox:
    """The extent of the footprints read and the end points."""
    lon_min, lat_min, lon_max, lat_max = shapely.total_bounds(footprints) if len(footprints) else (np.nan,) * 4
    for end in ends.values():
        lon_min, lon_max = np.fmin(lon_min, end.lon), np.fmax(lon_max, end.lon)
        lat_min, lat_max = np.fmin(lat_min, end.lat), np.fmax(lat_max, end.lat)
    return float(lon_min), float(lat_min), float(lon_max), float(lat_max)


def end_points(
    geoms: npt.NDArray[np.object_], rows: Sequence[Mapping[str, Any]], index: Any, source: str
) -> dict[str, EndPoint]:
    """The start and goal among shapely features: Points with ``role`` start or goal."""
    ends: dict[str, EndPoint] = {}
    for i in np.flatnonzero(shapely.get_type_id(geoms) == shapely.GeometryType.POINT).tolist():
        if rows[i].get("role") in ("start", "goal"):
            x, y = shapely.get_coordinates(geoms[i])[0]
            take_end_point(ends, int(index[i]), float(x), float(y), rows[i], source)
    return ends


def shapes_read(
    geoms: npt.NDArray[np.object_],
    undecoded: npt.NDArray[np.bool_],
    rows: Sequence[Mapping[str, Any]],
    index: npt.ArrayLike,
    source: str,
    **about: Any,
) -> FileRead:
    """What a reader of decoded geometries (WKB: GeoParquet, GDAL's formats) hands on: its polygonal features,
    with those whose geometry could not be decoded (``undecoded``: rejected, and listed), its role points
    as the end points, and the rest counted as not polygons. ``about``: FileRead's other fields."""
    polygonal = np.isin(shapely.get_type_id(geoms), _FOOTPRINT_TYPE_IDS) | undecoded
    ends = end_points(geoms, rows, index, source)
    take = np.flatnonzero(polygonal)
    return FileRead(
        footprints=shape_footprints(geoms[take]),
        properties=[rows[i] for i in take.tolist()],
        index=np.asarray(index, np.int64)[take],
        skipped_non_polygon=int(len(geoms) - len(take) - len(ends)),
        ends=ends,
        **about,
    )

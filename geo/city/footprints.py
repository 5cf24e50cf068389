"""Building footprints from GeoJSON Polygon / MultiPolygon coordinates or from shapely geometries (the
binary formats' WKB), made for all features at once, by the same rules whatever the format.

A GeometryCollection (some exporters write one for a building) gives the union of its polygon
members; its other members (points, lines) are not footprints and are noted as ignored. An
invalid MultiPolygon (parts that overlap, common in exporter output) gives the union of its
parts too: make_valid would turn an overlap into a hole, and a building into open air.

numpy reads each ring's list of positions in C, so no Python runs per vertex; the rings,
polygons and multipolygons are then made by shapely's vectorised constructors from one
coordinate array, checked for validity as one array, and only the invalid ones are
repaired, one by one. Every geometry that cannot be used gets a reason instead.
"""

from __future__ import annotations

import reprlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry.base import BaseGeometry

POLYGONAL = ("Polygon", "MultiPolygon")
FOOTPRINT_TYPES = (*POLYGONAL, "GeometryCollection")  # the geometry types a footprint is read from

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_SHORT = reprlib.Repr()  # bounded, and safe on any nesting depth
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxstring = 3, 4, 20


@dataclass
class Footprints:
    geoms: npt.NDArray[np.object_]  # one per input geometry: a Polygon or MultiPolygon, or None if rejected
    rejected: dict[int, str] = field(default_factory=dict)  # input position -> why it cannot be used
    repaired: dict[int, str] = field(default_factory=dict)  # input position -> what was wrong with it
    ignored: dict[int, str] = field(default_factory=dict)  # input position -> its members that are no footprint
    collections: set[int] = field(default_factory=set)  # input positions of the GeometryCollections


def build_footprints(geometries: Sequence[Mapping[str, Any]]) -> Footprints:
    """Footprints for Polygon / MultiPolygon / GeometryCollection GeoJSON geometries, valid and with an area,
    or reasons."""
    footprints = assemble_footprints(geometries)
    dissolve_collections(footprints)
    validate_footprints(footprints)
    return footprints


def assemble_footprints(geometries: Sequence[Mapping[str, Any]]) -> Footprints:
    """The geometries as given (2D, rings closed), not yet checked for validity."""
    rings = _Rings()
    rejected: dict[int, str] = {}
    ignored: dict[int, str] = {}
    for i, geometry in enumerate(geometries):
        gtype = geometry.get("type")
        try:
            if gtype == "GeometryCollection":
                polygons, others = _collection_polygons(geometry)
            else:
                polygons, others = _polygons_of(gtype, geometry.get("coordinates")), []
        except _Malformed as exc:
            rejected[i] = f"malformed {gtype} {'members' if gtype == 'GeometryCollection' else 'coordinates'}: {exc}"
            continue
        if others:
            ignored[i] = f"GeometryCollection member(s) {', '.join(others)}: not polygons, ignored"
        if not polygons:
            rejected[i] = _no_polygons(gtype, geometry, others)
            ignored.pop(i, None)
            continue
        rings.add(i, polygons, gtype if gtype != "Polygon" else None)
    flat = rings.flat()
    rejected.update(flat.check())
    for i in rejected:
        ignored.pop(i, None)
    collections = {i for i, g in enumerate(geometries) if g.get("type") == "GeometryCollection"} - set(rejected)
    geoms = flat.build(len(geometries), set(rejected))
    return Footprints(geoms=geoms, rejected=rejected, ignored=ignored, collections=collections)


def shape_footprints(geometries: npt.NDArray[np.object_]) -> Footprints:
    """Footprints for shapely Polygon / MultiPolygon / GeometryCollection geometries (None: unreadable), by
    the rules ``build_footprints`` applies to GeoJSON: the same geometry gives the same footprint."""
    geoms = shapely.force_2d(np.asarray(geometries, dtype=object))
    rejected: dict[int, str] = {}
    ignored: dict[int, str] = {}
    collections: set[int] = set()
    for i in np.flatnonzero(~shapely.is_geometry(geoms)):
        rejected[int(i)] = "malformed geometry: it cannot be decoded (e.g. a ring of fewer than 4 positions)"
    kinds = shapely.get_type_id(geoms)
    for i in np.flatnonzero(kinds == shapely.GeometryType.GEOMETRYCOLLECTION):  # rare: Python per collection
        members = shapely.get_parts(geoms[i])
        polygons, others = _flat_polygons(members)
        if others:
            ignored[int(i)] = f"GeometryCollection member(s) {', '.join(others)}: not polygons, ignored"
        if not polygons:
            rejected[int(i)] = _no_polygons("GeometryCollection", {"geometries": list(members)}, others)
            ignored.pop(int(i), None)
            geoms[i] = None
            continue
        geoms[i] = shapely.multipolygons(polygons)
        collections.add(int(i))
    built = np.flatnonzero(shapely.is_geometry(geoms))
    empty = built[shapely.is_empty(geoms[built])]
    for i in empty:
        rejected[int(i)] = "empty geometry"
    geoms[empty] = None
    built = np.flatnonzero(shapely.is_geometry(geoms))
    coords, where = shapely.get_coordinates(geoms[built], return_index=True)
    for i in np.unique(built[where[~np.isfinite(coords).all(axis=1)]]):
        point = coords[where == np.searchsorted(built, i)]
        x, y = point[~np.isfinite(point).all(axis=1)][0]
        rejected[int(i)] = f"malformed geometry: a ring has a non-finite coordinate ({x:g}, {y:g})"
        geoms[i] = None
    footprints = Footprints(geoms=geoms, rejected=rejected, ignored=ignored, collections=collections - set(rejected))
    dissolve_collections(footprints)
    validate_footprints(footprints)
    return footprints


def _flat_polygons(members: npt.NDArray[np.object_]) -> tuple[list[BaseGeometry], list[str]]:
    """The non-empty polygons of a collection's members (nested collections too), and the others as "2 (Point)"."""
    polygons: list[BaseGeometry] = []
    others: list[str] = []
    pending: list[tuple[str, npt.NDArray[np.object_]]] = [("", members)]
    while pending:
        prefix, items = pending.pop()
        for m, member in enumerate(items):
            kind = member.geom_type
            if kind in POLYGONAL:
                polygons += [p for p in shapely.get_parts(member) if not p.is_empty]
            elif kind == "GeometryCollection":
                pending.append((f"{prefix}{m}.", shapely.get_parts(member)))
            else:
                others.append(f"{prefix}{m} ({kind})")
    return polygons, others


def dissolve_collections(footprints: Footprints) -> None:
    """A GeometryCollection's footprint is the union of its polygons, which may overlap (parts of one building).

    As one MultiPolygon, overlapping parts would be invalid, and make_valid would cut their
    overlap out of the footprint; the union keeps it. A part that is itself invalid is
    repaired first (and that is noted in ``repaired``).
    """
    geoms = footprints.geoms
    for i in sorted(footprints.collections):
        parts, repaired = _valid_parts(geoms[i])
        geoms[i] = _polygonal_part(shapely.union_all(parts))
        if repaired:
            footprints.repaired[i] = repaired


def validate_footprints(footprints: Footprints) -> None:
    """Repair invalid footprints (noted in ``repaired``); reject those with no area.

    An invalid MultiPolygon becomes the union of its parts, as a GeometryCollection does: its
    parts may overlap (invalid by the simple-features rule, common in exporter output), and
    make_valid would turn their overlap into a hole, an obstacle into open air. An invalid
    Polygon becomes what make_valid makes of it.
    """
    geoms = footprints.geoms
    built = np.flatnonzero(shapely.is_geometry(geoms))
    for i in built[~shapely.is_valid(geoms[built])]:  # rare: Python per invalid geometry is fine
        why = shapely.is_valid_reason(geoms[i])
        if geoms[i].geom_type == "MultiPolygon":
            parts, part_repaired = _valid_parts(geoms[i])
            notes = [part_repaired] if part_repaired else []
            if not shapely.is_valid(shapely.multipolygons(shapely.get_parts(parts))):  # the parts overlap or touch
                notes.append(f"invalid MultiPolygon ({why}): overlapping parts merged")
            what = "; ".join(notes)
            repaired = _polygonal_part(shapely.union_all(parts))
        else:
            repaired = _polygonal_part(shapely.make_valid(geoms[i]))
            what = f"invalid polygon ({why}) repaired with make_valid"
        if repaired.is_empty or repaired.area <= 0:
            footprints.rejected[int(i)] = f"invalid polygon ({why}) with no area left after repair"
            geoms[i] = None
        else:
            footprints.repaired[int(i)] = what
            geoms[i] = repaired
    built = np.flatnonzero(shapely.is_geometry(geoms))
    for i in built[shapely.area(geoms[built]) <= 0]:
        footprints.rejected[int(i)] = "polygon with no area"
        geoms[i] = None


def _valid_parts(geom: BaseGeometry) -> tuple[npt.NDArray[np.object_], str | None]:
    """The polygons of a geometry, each repaired with make_valid if invalid, and what was repaired (None if
    no part was). Their union holds every point of every part: parts that overlap or nest stay solid there."""
    parts = shapely.get_parts(geom)
    invalid = ~shapely.is_valid(parts)
    if not invalid.any():
        return parts, None
    why = shapely.is_valid_reason(parts[invalid][0])
    parts[invalid] = [_polygonal_part(shapely.make_valid(part)) for part in parts[invalid]]
    return parts, f"invalid polygon ({why}) repaired with make_valid"


class _Malformed(Exception):
    """What is wrong; the ring (and polygon, and member) number is put in front as it travels up."""


def _collection_polygons(geometry: Mapping[str, Any]) -> tuple[list[list[FloatArray]], list[str]]:
    """The polygons of a GeometryCollection's Polygon / MultiPolygon members (nested collections too), and
    the other members as "2 (Point)" ("1.0 (LineString)" in a nested one)."""
    polygons: list[list[FloatArray]] = []
    others: list[str] = []
    pending: list[tuple[str, Any]] = [("", geometry)]
    while pending:  # not recursive: a nesting as deep as a parsed dict can be does not overflow the stack
        prefix, collection = pending.pop()
        members = collection.get("geometries")
        if not isinstance(members, (list, tuple)):
            where = f"member {prefix.rstrip('.')} " if prefix else ""
            raise _Malformed(f"{where}expected a list of geometries, got {_SHORT.repr(members)}")
        for m, member in enumerate(members):
            label = f"{prefix}{m}"
            mtype = member.get("type") if isinstance(member, Mapping) else None
            if mtype in POLYGONAL:
                try:
                    polygons += _polygons_of(mtype, member.get("coordinates"))
                except _Malformed as exc:
                    raise _Malformed(f"member {label} ({mtype}) {exc}") from None
            elif mtype == "GeometryCollection":
                pending.append((f"{label}.", member))
            else:
                others.append(f"{label} ({mtype if isinstance(mtype, str) else 'not a geometry'})")
    return polygons, others


def _no_polygons(gtype: Any, geometry: Mapping[str, Any], others: list[str]) -> str:
    if gtype != "GeometryCollection":
        return "empty geometry"
    if others:
        return f"GeometryCollection with no Polygon or MultiPolygon member (only {', '.join(others)}): no footprint"
    if geometry.get("geometries"):
        return "GeometryCollection whose polygons are all empty: no footprint"
    return "empty GeometryCollection: no footprint"


def _polygons_of(gtype: Any, coords: Any) -> list[list[FloatArray]]:
    """The non-empty polygons of a geometry, each a list of rings (shell first) as (n, 2) arrays."""
    if gtype == "Polygon":
        rings = _rings(coords)
        return [rings] if rings else []
    if not isinstance(coords, (list, tuple)):
        raise _Malformed(f"expected a list of polygons, got {_SHORT.repr(coords)}")
    polygons = []
    for p, polygon in enumerate(coords):
        try:
            rings = _rings(polygon)
        except _Malformed as exc:
            raise _Malformed(f"polygon {p} {exc}") from None
        if rings:
            polygons.append(rings)
    return polygons


def _rings(coords: Any) -> list[FloatArray]:
    if not isinstance(coords, (list, tuple)):
        raise _Malformed(f"expected a list of rings, got {_SHORT.repr(coords)}")
    rings = []
    for k, ring in enumerate(coords):
        try:
            array = np.asarray(ring)  # in C: one call per ring, none per vertex
        except (ValueError, TypeError, OverflowError):  # ragged, or nested deeper than numpy's 64 dimensions
            array = None
        if array is None or array.ndim != 2 or array.dtype.kind not in "iuf" or array.shape[1] < 2:
            if isinstance(ring, (list, tuple)) and not ring:
                if k == 0:
                    return []  # no shell: an empty polygon, as shapely reads it
                continue  # an empty hole takes nothing away
            raise _Malformed(f"ring {k} {_ring_problem(ring, array)}")
        rings.append(array if array.shape[1] == 2 else array[:, :2])  # altitude is not the footprint's
    return rings


def _ring_problem(ring: Any, array: npt.NDArray[Any] | None) -> str:
    if array is None or array.ndim != 2 or not isinstance(ring, (list, tuple)):
        return f"is not a list of [lon, lat] positions: {_SHORT.repr(ring)}"
    if array.dtype.kind not in "iuf":
        return f"holds non-numbers: {_SHORT.repr(ring)}"
    return f"has positions of {array.shape[1]} number(s), not [lon, lat]: {_SHORT.repr(ring)}"


class _Rings:
    """All rings of all geometries, collected geometry by geometry."""

    def __init__(self) -> None:
        self.arrays: list[FloatArray] = []
        self.rings_per_polygon: list[int] = []
        self.polygon_geom: list[int] = []  # the input position of each polygon
        self.multi: dict[int, str] = {}  # input position -> type, of the geometries made as MultiPolygons

    def add(self, i: int, polygons: list[list[FloatArray]], multi: str | None) -> None:
        """The polygons of input position ``i``; ``multi`` names its type when it is to be one MultiPolygon."""
        for rings in polygons:
            self.arrays.extend(rings)
            self.rings_per_polygon.append(len(rings))
        self.polygon_geom.extend([i] * len(polygons))
        if multi:
            self.multi[i] = multi

    def flat(self) -> _FlatRings:
        lengths = np.fromiter(map(len, self.arrays), np.int64, len(self.arrays))
        xy = np.concatenate(self.arrays, dtype=np.float64, casting="same_kind") if self.arrays else np.empty((0, 2))
        ring_polygon = np.repeat(np.arange(len(self.rings_per_polygon)), self.rings_per_polygon)
        polygon_geom = np.asarray(self.polygon_geom, np.int64)
        return _FlatRings(
            xy, lengths, _starts(lengths), ring_polygon, polygon_geom[ring_polygon], polygon_geom, self.multi
        )


@dataclass
class _FlatRings:
    """All rings in one coordinate array: the shape that shapely's vectorised constructors take."""

    xy: FloatArray
    lengths: IntArray  # positions per ring, as given
    starts: IntArray  # where each ring starts in xy
    ring_polygon: IntArray  # the polygon of each ring (sorted)
    ring_geom: IntArray  # the input position of each ring's geometry (sorted)
    polygon_geom: IntArray  # the input position of each polygon's geometry (sorted)
    multi: dict[int, str]  # input position -> type ("MultiPolygon", "GeometryCollection"), made as MultiPolygons

    def check(self) -> dict[int, str]:
        """Reasons for the geometries with a ring that is not finite or too short, by input position."""
        if not len(self.lengths):
            return {}
        ends = self.starts + self.lengths - 1
        finite = np.logical_and.reduceat(np.isfinite(self.xy).all(axis=1), self.starts)
        closed_lengths = self.lengths + ~self.closed
        reasons: dict[int, str] = {}
        for r in np.flatnonzero(~finite | (closed_lengths < 4)):  # rare: Python per bad ring is fine
            i = int(self.ring_geom[r])
            if i in reasons:
                continue
            ring = self.xy[self.starts[r] : ends[r] + 1]
            if not finite[r]:
                x, y = ring[np.argmin(np.isfinite(ring).all(axis=1))]
                what = f"has a non-finite coordinate ({x:g}, {y:g})"
            else:
                what = f"has {int(self.lengths[r])} positions; a ring needs at least 4, the last repeating the first"
            reasons[i] = f"malformed {self._where(int(r), i)} {what}"
        return reasons

    @property
    def closed(self) -> npt.NDArray[np.bool_]:
        ends = self.starts + self.lengths - 1
        return np.asarray((self.xy[self.starts] == self.xy[ends]).all(axis=1))

    def _where(self, r: int, i: int) -> str:
        k = r - int(np.searchsorted(self.ring_polygon, self.ring_polygon[r]))
        if i not in self.multi:
            return f"Polygon coordinates: ring {k}"
        p = int(self.ring_polygon[r]) - int(np.searchsorted(self.polygon_geom, i))
        if self.multi[i] == "GeometryCollection":
            return f"GeometryCollection members: polygon {p} (of all its members') ring {k}"
        return f"MultiPolygon coordinates: polygon {p} ring {k}"

    def build(self, n: int, rejected: set[int]) -> npt.NDArray[np.object_]:
        """One shapely geometry per input position (None where rejected), made from the flat arrays."""
        geoms = np.full(n, None, dtype=object)
        if not len(self.lengths):
            return geoms
        dropped = np.fromiter(rejected, np.int64, len(rejected))
        keep = ~np.isin(self.ring_geom, dropped)
        xy = self.xy[np.repeat(keep, self.lengths)]
        lengths, unclosed = self.lengths[keep], ~self.closed[keep]
        starts = _starts(lengths)
        # GeoJSON rings end with their first position; close those that do not, as shapely would
        xy = np.insert(xy, (starts + lengths)[unclosed], xy[starts[unclosed]], axis=0)
        rings = shapely.linearrings(xy, indices=np.repeat(np.arange(len(lengths)), lengths + unclosed))
        polygons = shapely.polygons(rings, indices=_renumber(self.ring_polygon[keep]))
        polygon_geom = self.polygon_geom[~np.isin(self.polygon_geom, dropped)]
        in_multi = np.isin(polygon_geom, np.fromiter(self.multi.keys(), np.int64, len(self.multi)))
        geoms[polygon_geom[~in_multi]] = polygons[~in_multi]
        if in_multi.any():
            geoms[np.unique(polygon_geom[in_multi])] = shapely.multipolygons(
                polygons[in_multi], indices=_renumber(polygon_geom[in_multi])
            )
        return geoms


def _starts(lengths: IntArray) -> IntArray:
    starts = np.zeros(len(lengths), np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    return starts


def _renumber(sorted_ids: IntArray) -> IntArray:
    """0, 0, 1, 2, 2, ... for sorted ids with gaps: the group indices shapely's constructors want."""
    if len(sorted_ids) == 0:
        return sorted_ids
    return np.concatenate([[0], np.cumsum(np.diff(sorted_ids) != 0)]).astype(np.int64)


def _polygonal_part(geom: BaseGeometry) -> BaseGeometry:
    if geom.geom_type in POLYGONAL:
        return geom
    parts = [g for g in getattr(geom, "geoms", []) if g.geom_type in POLYGONAL]
    return shapely.union_all(parts) if parts else shapely.Polygon()

"""Building footprints from GeoJSON Polygon / MultiPolygon coordinates, made for all features at once.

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

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_SHORT = reprlib.Repr()  # bounded, and safe on any nesting depth
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxstring = 3, 4, 20


@dataclass
class Footprints:
    geoms: npt.NDArray[np.object_]  # one per input geometry: a Polygon or MultiPolygon, or None if rejected
    rejected: dict[int, str] = field(default_factory=dict)  # input position -> why it cannot be used
    repaired: dict[int, str] = field(default_factory=dict)  # input position -> what was wrong with it


def build_footprints(geometries: Sequence[Mapping[str, Any]]) -> Footprints:
    """Footprints for Polygon / MultiPolygon GeoJSON geometries, valid and with an area, or reasons."""
    footprints = assemble_footprints(geometries)
    validate_footprints(footprints)
    return footprints


def assemble_footprints(geometries: Sequence[Mapping[str, Any]]) -> Footprints:
    """The geometries as given (2D, rings closed), not yet checked for validity."""
    rings = _Rings()
    rejected: dict[int, str] = {}
    for i, geometry in enumerate(geometries):
        gtype = geometry.get("type")
        try:
            polygons = _polygons_of(gtype, geometry.get("coordinates"))
        except _Malformed as exc:
            rejected[i] = f"malformed {gtype} coordinates: {exc}"
            continue
        if not polygons:
            rejected[i] = "empty geometry"
            continue
        rings.add(i, polygons, multi=gtype == "MultiPolygon")
    flat = rings.flat()
    rejected.update(flat.check())
    return Footprints(geoms=flat.build(len(geometries), set(rejected)), rejected=rejected)


def validate_footprints(footprints: Footprints) -> None:
    """Repair invalid footprints with make_valid (noted in ``repaired``); reject those with no area."""
    geoms = footprints.geoms
    built = np.flatnonzero(shapely.is_geometry(geoms))
    for i in built[~shapely.is_valid(geoms[built])]:
        why = shapely.is_valid_reason(geoms[i])
        repaired = _polygonal_part(shapely.make_valid(geoms[i]))
        if repaired.is_empty or repaired.area <= 0:
            footprints.rejected[int(i)] = f"invalid polygon ({why}) with no area left after repair"
            geoms[i] = None
        else:
            footprints.repaired[int(i)] = f"invalid polygon ({why}) repaired with make_valid"
            geoms[i] = repaired
    built = np.flatnonzero(shapely.is_geometry(geoms))
    for i in built[shapely.area(geoms[built]) <= 0]:
        footprints.rejected[int(i)] = "polygon with no area"
        geoms[i] = None


class _Malformed(Exception):
    """What is wrong; the ring (and polygon) number is put in front as it travels up."""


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
        self.multi: set[int] = set()  # input positions of the MultiPolygon geometries

    def add(self, i: int, polygons: list[list[FloatArray]], multi: bool) -> None:
        for rings in polygons:
            self.arrays.extend(rings)
            self.rings_per_polygon.append(len(rings))
        self.polygon_geom.extend([i] * len(polygons))
        if multi:
            self.multi.add(i)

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
    multi: set[int]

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
        in_multi = np.isin(polygon_geom, np.fromiter(self.multi, np.int64, len(self.multi)))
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

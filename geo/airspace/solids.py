"""UAS zones as solids in a plan's frame: each volume's outline (ENU metres) between a bottom and a top.

The solids are ``Buildings``, so the voxel map, the exact clearance and everything after them
take a zone as they take a building, with the same safety distance. Heights are metres above
home's ground, the map's vertical:

- AGL limits follow the ground. Over a DEM a prism cannot, so the zone is cut into 50 m squares,
  each a prism whose bottom is the limit over the lowest ground under it and whose top the limit
  over the highest: together they contain the zone (taller, never shorter). Without a DEM the
  ground is flat at home's level.
- AMSL limits need home's height above the sea: the DEM's, or the one given (``home_amsl``).
- WGS84 (ellipsoidal) limits need the geoid's height above the ellipsoid there too.
- A limit that cannot be placed (no home elevation, no geoid height) is taken as the ground (a
  floor) or unlimited (a ceiling): the solid is made larger, never smaller, and a note says so.

Outlines are cut to the map's region widened by ``reach``: distances below ``reach`` from a
path inside the region are exact, and a national zone does not cost its whole outline.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import shapely

from geo.airspace.zones import Limit, Volume, Zone
from geo.city import Buildings
from geo.frame import LocalFrame
from geo.terrain.ground import GroundGrid

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
GROUND_M = -1000.0  # a floor at the ground: below any ground a map holds (the voxel map clips it)
UNLIMITED_M = 100_000.0  # a ceiling without a limit
CIRCLE_SIDES = 64
TILE_M = 50.0  # over a DEM, zones with AGL limits are cut into squares this size (see _tiled)


@dataclass
class ZoneSolids:
    """The solids of some zones: ``solids[k]`` is volume ``volume_of[k]`` of ``zones[zone_of[k]]``."""

    zones: list[Zone]
    solids: Buildings  # ENU footprints, bottoms and tops above home's ground; names are the zones'
    zone_of: IntArray
    volume_of: IntArray
    notes: list[str] = field(default_factory=list)  # limits that could not be placed, and what was assumed

    def __len__(self) -> int:
        return len(self.solids)

    def zone(self, solid: int) -> Zone:
        return self.zones[int(self.zone_of[solid])]


@dataclass(frozen=True)
class Heights:
    """What turns a zone's limits into heights above home's ground."""

    home_amsl: float | None = None  # home's ground above mean sea level; None: unknown
    geoid_height: float | None = None  # the geoid above the WGS 84 ellipsoid at home; None: unknown
    ground: GroundGrid | None = None  # the DEM's ground above home's; None: flat

    def of(self, limit: Limit, low: float, high: float, floor: bool) -> tuple[float, str | None]:
        """The limit's height above home's ground, over ground between ``low`` and ``high``.

        A floor takes the lowest ground and a ceiling the highest, so the solid holds the zone.
        Returns the height and, when the limit could not be placed, why."""
        if limit.metres is None:
            return (GROUND_M if floor else UNLIMITED_M), None
        if limit.reference == "AGL":
            return limit.metres + (low if floor else high), None
        amsl = limit.metres
        if limit.reference == "WGS84":
            if self.geoid_height is None:
                return (GROUND_M if floor else UNLIMITED_M), "a WGS84 limit needs the geoid height (--geoid-height)"
            amsl -= self.geoid_height
        if self.home_amsl is None:
            return (GROUND_M if floor else UNLIMITED_M), "an AMSL limit needs home's elevation (--home-amsl or --dem)"
        return amsl - self.home_amsl, None


def zone_solids(
    zones: Sequence[Zone],
    frame: LocalFrame,
    heights: Heights,
    within: tuple[float, float, float, float] | None = None,
    reach: float = 200.0,
) -> ZoneSolids:
    """Every volume of ``zones`` as a solid in ``frame``, cut to ``within`` (ENU xmin, ymin, xmax, ymax)
    widened by ``reach``; volumes that lie wholly outside it are left out."""
    zones = list(zones)
    pairs = [(z, v) for z, zone in enumerate(zones) for v in range(len(zone.volumes))]
    outlines = np.array([_outline_enu(zones[z].volumes[v], frame) for z, v in pairs] or [], dtype=object)
    if within is not None and len(outlines):
        xmin, ymin, xmax, ymax = within
        box = shapely.box(xmin - reach, ymin - reach, xmax + reach, ymax + reach)
        outlines = shapely.intersection(outlines, box)
    keep = np.flatnonzero(shapely.area(outlines) > 0) if len(outlines) else np.zeros(0, np.int64)
    outlines = outlines[keep]
    kept = [pairs[k] for k in keep]
    if heights.ground is not None:  # AGL limits follow the ground tile by tile, not over the whole zone
        outlines, kept = _tiled(outlines, kept, [zones[z].volumes[v] for z, v in kept])
    low, high = _ground_under(outlines, heights.ground)
    bottoms, tops, notes = np.empty(len(kept)), np.empty(len(kept)), []
    for k, (z, v) in enumerate(kept):
        volume = zones[z].volumes[v]
        bottom, why_bottom = heights.of(volume.lower, low[k], high[k], floor=True)
        top, why_top = heights.of(volume.upper, low[k], high[k], floor=False)
        for side, why in (("floor", why_bottom), ("ceiling", why_top)):
            if why is not None:
                assumed = "the ground" if side == "floor" else "unlimited"
                notes.append(f"{zones[z].describe()} volume {v}: {why}; its {side} is taken as {assumed}")
        bottoms[k], tops[k] = bottom, top
    solids = Obstacles(  # every solid a zone, described by its zone's name
        footprints=outlines,
        bottoms=bottoms,
        tops=tops,
        feature_index=np.array([zones[z].index for z, _ in kept], np.int64),
        names=[zones[z].describe() for z, _ in kept],
        first_zone=0,
    )
    return ZoneSolids(
        zones=zones,
        solids=solids,
        zone_of=np.array([z for z, _ in kept], np.int64),
        volume_of=np.array([v for _, v in kept], np.int64),
        notes=list(dict.fromkeys(notes)),  # once a volume, not once a tile
    )


def _tiled(
    outlines: npt.NDArray[np.object_], kept: list[tuple[int, int]], volumes: list[Volume]
) -> tuple[npt.NDArray[np.object_], list[tuple[int, int]]]:
    """Volumes with an AGL limit cut into TILE_M squares, each its own solid: over a DEM a solid's
    floor stands on the lowest ground under it, which for a large zone over hills would bring the
    floor down to the valley everywhere; a tile's follows the ground near it."""
    pieces: list[shapely.Geometry] = []
    owners: list[tuple[int, int]] = []
    for outline, pair, volume in zip(outlines, kept, volumes, strict=True):
        if "AGL" not in {lim.reference for lim in (volume.lower, volume.upper) if lim.metres is not None}:
            pieces.append(outline)
            owners.append(pair)
            continue
        xmin, ymin, xmax, ymax = outline.bounds
        xs = np.arange(math.floor(xmin / TILE_M), math.ceil(xmax / TILE_M)) * TILE_M
        ys = np.arange(math.floor(ymin / TILE_M), math.ceil(ymax / TILE_M)) * TILE_M
        gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
        cut = shapely.get_parts(shapely.intersection(outline, shapely.box(gx, gy, gx + TILE_M, gy + TILE_M)))
        cut = cut[(shapely.get_type_id(cut) == shapely.GeometryType.POLYGON) & (shapely.area(cut) > 0)]
        pieces.extend(cut)
        owners.extend([pair] * len(cut))
    out = np.empty(len(pieces), dtype=object)
    out[:] = pieces
    return out, owners


def _outline_enu(volume: Volume, frame: LocalFrame) -> shapely.Geometry:
    """The volume's outline in the frame: a circle as a polygon around it (its edges touch the
    circle, its vertices lie outside), a polygon vertex by vertex."""
    if volume.circle is not None:
        lon, lat, radius = volume.circle
        return circle_around(*frame.lonlat_to_en(lon, lat), radius)
    return shapely.transform(volume.outline, frame.transform_coords)


def circle_around(x: float | FloatArray, y: float | FloatArray, radius: float) -> shapely.Polygon:
    """A regular polygon around the circle: its edges touch it, its vertices lie outside."""
    # buffer's vertices lie on the circle and its edges inside; out by 1/cos(pi/n) they touch it
    centre = shapely.Point(float(x), float(y))
    return centre.buffer(radius / math.cos(math.pi / CIRCLE_SIDES), quad_segs=CIRCLE_SIDES // 4)


def _ground_under(outlines: npt.NDArray[np.object_], ground: GroundGrid | None) -> tuple[FloatArray, FloatArray]:
    if ground is None or not len(outlines):
        return np.zeros(len(outlines)), np.zeros(len(outlines))
    box = shapely.bounds(outlines).reshape(-1, 4)
    return ground.lowest(*box.T), ground.highest(*box.T)


@dataclass
class Obstacles(Buildings):
    """Buildings and zone solids as one set of obstacles: solids from ``first_zone`` on are zones,
    described by their zone's name rather than as a building of the city file."""

    first_zone: int = 0

    def describe(self, i: int) -> str:
        return (self.names[i] or "a zone") if i >= self.first_zone else super().describe(i)

    def is_zone(self, i: int) -> bool:
        return i >= self.first_zone


def with_zones(buildings: Buildings, zones: ZoneSolids) -> Buildings:
    """The buildings and the zones' solids, to plan and check against as one; the buildings alone
    when there are no zones."""
    if not len(zones):
        return buildings
    z = zones.solids
    return Obstacles(
        footprints=np.concatenate([buildings.footprints, z.footprints]),
        bottoms=np.concatenate([buildings.bottoms, z.bottoms]),
        tops=np.concatenate([buildings.tops, z.tops]),
        feature_index=np.concatenate([buildings.feature_index, z.feature_index]),
        names=[*buildings.names, *z.names],
        first_zone=len(buildings),
    )

"""Building parts over outlines: where a building's parts are in the data, they are its 3-D shape.

OSM's Simple 3D Buildings tag a building's outline ``building=*`` and its pieces
``building:part=*``, each with its own height and ``min_height``; Overture's ``building_part``
features carry the ``building_id`` of their building. As one prism, an outline would stand at its
tallest part's height over its whole footprint: a tower's podium as tall as its spire. So an
outline with parts is replaced by its parts, and by what of its footprint the parts do not
cover (kept at the outline's own height: bad or partial part data never removes an obstacle).
A part is linked to its outline by ``building_id`` (Overture), else by standing inside it (OSM).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import shapely

from geo.city.model import Buildings

# what the parts leave of an outline is kept where it is more than a sliver: thicker than twice this, and this large
_SLIVER_M = 0.05
_LEFT_M2 = 1.0
_M_PER_DEG = 111_320.0


def is_part(props: Mapping[str, Any]) -> bool:
    """A building part (OSM ``building:part``, or an Overture ``building_part`` with its ``building_id``)."""
    part = props.get("building:part")
    if part is not None and part != "no":
        return True
    return props.get("building_id") is not None and props.get("type") in (None, "building_part")


def draw_by_parts(
    buildings: Buildings, properties: Sequence[Mapping[str, Any]]
) -> tuple[Buildings, list[tuple[int, int, str]]]:
    """The buildings with each outline that has parts among them replaced by the rest the parts leave of it.

    Returns the buildings and, per outline so drawn: its feature number, how many parts, what is left.
    """
    if not any("building:part" in p or "building_id" in p for p in properties):  # nearly always: no parts
        return buildings, []
    parts = np.fromiter((is_part(p) for p in properties), bool, len(properties))
    if not parts.any() or parts.all():
        return buildings, []
    outline_of = _outlines_of_parts(buildings, properties, parts)
    if not outline_of:
        return buildings, []
    by_outline: dict[int, list[int]] = {}
    for part, outline in outline_of.items():
        by_outline.setdefault(outline, []).append(part)
    footprints = buildings.footprints.copy()
    drop: list[int] = []
    used: list[tuple[int, int, str]] = []
    for outline, members in sorted(by_outline.items()):
        left, what = _left_of(footprints[outline], footprints[members])
        used.append((int(buildings.feature_index[outline]), len(members), what))
        if left is None:
            drop.append(outline)
        else:
            footprints[outline] = left
    keep = np.setdiff1d(np.arange(len(buildings)), drop)
    drawn = Buildings(footprints, buildings.bottoms, buildings.tops, buildings.feature_index, buildings.names)
    return drawn.subset(keep), used


def _outlines_of_parts(
    buildings: Buildings, properties: Sequence[Mapping[str, Any]], parts: np.ndarray[Any, np.dtype[np.bool_]]
) -> dict[int, int]:
    """Part position -> its outline's position, for the parts whose outline is among the buildings."""
    outlines = np.flatnonzero(~parts).tolist()
    by_id = {str(properties[i]["id"]): int(i) for i in outlines if properties[i].get("id") is not None}
    linked: dict[int, int] = {}
    unlinked: list[int] = []
    for i in np.flatnonzero(parts).tolist():
        building_id = properties[i].get("building_id")
        if building_id is not None and str(building_id) in by_id:
            linked[int(i)] = by_id[str(building_id)]
        elif building_id is None:
            unlinked.append(int(i))
    if unlinked:  # OSM: the outline is the building the part stands in (the smallest, if nested)
        tree = shapely.STRtree(buildings.footprints[outlines])
        points = shapely.point_on_surface(buildings.footprints[unlinked])
        pairs = tree.query(points, predicate="within")
        areas = shapely.area(buildings.footprints[outlines])
        for p, o in sorted(zip(pairs[0], pairs[1], strict=True), key=lambda po: (po[0], -areas[po[1]])):
            linked[unlinked[p]] = int(outlines[o])  # the last written, the smallest, wins
    return linked


def _left_of(outline: Any, parts: Any) -> tuple[Any | None, str]:
    """What of the outline its parts leave uncovered, slivers aside; None when they cover it."""
    lat = float(shapely.get_coordinates(outline)[0, 1])
    deg = _SLIVER_M / (_M_PER_DEG * max(math.cos(math.radians(lat)), 0.01))
    left = shapely.difference(outline, shapely.union_all(parts))
    pieces = [p for p in shapely.get_parts(left) if p.geom_type == "Polygon"]
    square_m = (_M_PER_DEG**2) * max(math.cos(math.radians(lat)), 0.01)
    pieces = [p for p in pieces if p.area * square_m >= _LEFT_M2 and shapely.buffer(p, -deg).area > 0]
    if not pieces:
        return None, "covered by its parts"
    rest = shapely.multipolygons(pieces) if len(pieces) > 1 else pieces[0]
    return rest, f"{rest.area * square_m:.0f} m² not covered by its parts, kept at its own height"

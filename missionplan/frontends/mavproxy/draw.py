"""The plan on MAVProxy's map: the route, its numbered waypoints, and the buildings near it.

Drawn as ``mp_slipmap`` objects on one layer (cleared first, so a new plan replaces the old),
through the map module's ``map.add_object``. Without the map module nothing is drawn, quietly.
``slip`` is ``MAVProxy.modules.mavproxy_map.mp_slipmap`` (which needs wx: imported by the caller
only when the map module is loaded).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

if TYPE_CHECKING:
    from missionplan.planning.pipeline import PlanResult

LAYER = "missionplan"
NEAR_M = 30.0  # buildings this close to the route (ground track) are drawn
MAX_BUILDINGS = 400  # a map full of polygons slows MAVProxy's map down
ROUTE_COLOUR, WAYPOINT_COLOUR, BUILDING_COLOUR = (255, 0, 255), (255, 255, 255), (255, 140, 0)


def buildings_near(result: PlanResult, near_m: float = NEAR_M, limit: int = MAX_BUILDINGS) -> list[int]:
    """Indices of the buildings within ``near_m`` of the route's ground track, nearest first."""
    track = shapely.LineString(result.waypoints[:, :2]) if len(result.waypoints) > 1 else shapely.Point(0, 0)
    footprints = result.buildings.footprints
    if len(footprints) == 0:
        return []
    distance = shapely.distance(footprints, track)
    close = np.flatnonzero(distance <= near_m)
    return [int(i) for i in close[np.argsort(distance[close], kind="stable")][:limit]]


def draw_plan(map_module: Any, slip: Any, result: PlanResult) -> int:
    """Draw the plan; returns how many buildings were drawn."""
    view = map_module.map
    view.add_object(slip.SlipClearLayer(LAYER))
    near = buildings_near(result)
    for i in near:
        for k, part in enumerate(shapely.get_parts(result.city.buildings.footprints[i])):
            ring = [(float(lat), float(lon)) for lon, lat in np.asarray(part.exterior.coords)[:, :2]]
            view.add_object(
                slip.SlipPolygon(
                    f"{LAYER} building {i}.{k}",
                    ring,
                    layer=LAYER,
                    colour=BUILDING_COLOUR,
                    linewidth=1,
                    showcircles=False,
                )
            )
    route = [(float(lat), float(lon)) for lat, lon, _ in result.waypoints_lla]
    view.add_object(
        slip.SlipPolygon(f"{LAYER} route", route, layer=LAYER, colour=ROUTE_COLOUR, linewidth=3, showcircles=False)
    )
    for n, point in enumerate(route):
        view.add_object(slip.SlipLabel(f"{LAYER} waypoint {n}", point, str(n), LAYER, WAYPOINT_COLOUR))
    return len(near)


__all__ = ["LAYER", "buildings_near", "draw_plan"]

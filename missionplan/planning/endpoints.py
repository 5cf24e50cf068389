"""Where a mission starts and ends, and the region its map covers.

The start and goal come from the caller or the city file's role points; each is checked against
the data's edge, the altitude limits and the buildings before any map is built. Their altitudes
are above the ground under them: home's ground when it is flat, the DEM's with ``--dem``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.city import Buildings, City, LonLatBox
from geo.clearance import path_clearance, point_clearance
from geo.frame import LocalFrame
from geo.voxels import Region, VoxelMap
from missionplan.errors import BadInput
from missionplan.planning.params import PlanParams

FloatArray = npt.NDArray[np.float64]
LatLonAlt = Sequence[float]


def end_point(role: str, given: LatLonAlt | Any | None, city: City | None, params: PlanParams) -> FloatArray:
    if given is not None and hasattr(given, "alt_amsl"):  # a vehicle's Home: its lat/lon at default_alt
        given = (getattr(given, "lat"), getattr(given, "lon"))  # noqa: B009 (a Home, not a sequence)
    if given is not None:
        values = [float(v) for v in given]
        if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise BadInput(f"{role} must be LAT,LON or LAT,LON,ALT (finite numbers), got {given!r}")
        lat, lon = values[0], values[1]
        alt = values[2] if len(values) == 3 else params.default_alt
    else:
        end = None if city is None else city.start if role == "start" else city.goal
        if end is None:
            raise BadInput(
                f'no {role}: give --{role} LAT,LON[,ALT] or add a Point feature with "role": "{role}" to the city file'
            )
        lat, lon = end.lat, end.lon
        alt = end.alt if end.alt is not None else params.default_alt
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        raise BadInput(f"{role} {lat:g},{lon:g} is not a latitude,longitude in degrees")
    return np.array([lat, lon, alt])


def covered_region(city: City, frame: LocalFrame) -> Region:
    lon0, lat0, lon1, lat1 = city.bbox
    outline = shapely.segmentize(shapely.box(lon0, lat0, lon1, lat1), 0.0005)
    x0, y0, x1, y1 = shapely.bounds(shapely.transform(outline, frame.transform_coords))
    return Region(float(x0), float(y0), float(x1), float(y1))


def outside_data(covered: Region, p: FloatArray) -> float:
    """How far the point lies outside the area the data covers (0 inside)."""
    dx = max(covered.xmin - p[0], 0.0, p[0] - covered.xmax)
    dy = max(covered.ymin - p[1], 0.0, p[1] - covered.ymax)
    return math.hypot(dx, dy)


def check_end_point(
    name: str,
    p: FloatArray,
    covered: Region,
    buildings: Buildings,
    params: PlanParams,
    warnings: list[str],
    ground: float = 0.0,
) -> None:
    """The point is within the data's margin, its altitude above its ``ground`` within the limits,
    and it keeps the clearance from every building."""
    outside = outside_data(covered, p)
    if outside > params.margin:
        raise BadInput(
            f"{name} is off the map: {outside:.0f} m outside the area the city file covers, beyond the "
            f"{params.margin:g} m --margin within which unknown ground is taken as free"
        )
    if outside > 0:
        warnings.append(
            f"{name} is {outside:.0f} m beyond the edge of the data; buildings there are unknown "
            "and the map takes that ground as free"
        )
    agl = float(p[2] - ground)
    if agl > params.max_alt:
        raise BadInput(f"{name} altitude {agl:g} m is above the {params.max_alt:g} m ceiling (--max-alt)")
    if agl < params.min_alt:
        raise BadInput(f"{name} altitude {agl:g} m is below the {params.min_alt:g} m minimum (--min-alt)")
    dist, nearest = point_clearance(p, buildings)
    if dist[0] <= 0.0:
        raise BadInput(f"{name} is inside {buildings.describe(int(nearest[0]))}")
    if dist[0] < params.clearance_needed:
        raise BadInput(
            f"{name} is {dist[0]:.2f} m from {buildings.describe(int(nearest[0]))}, closer than the "
            f"{params.safety_distance:g} m safety distance plus the {params.tracking_margin:g} m tracking margin"
        )


def ground_column_violations(
    s: FloatArray, g: FloatArray, buildings: Buildings, safety: float, grounds: tuple[float, float] = (0.0, 0.0)
) -> list[str]:
    """The mission climbs straight up from home to the start and lands straight down at the goal
    (``grounds``: the ground's height under each)."""
    found = []
    for what, top, floor in (
        ("takeoff: the climb from the ground at home", s, grounds[0]),
        ("landing: the descent at the goal", g, grounds[1]),
    ):
        column = np.array([[top[0], top[1], floor], top])
        near = path_clearance(column, buildings)
        if near.distance < safety:
            found.append(
                f"{what} passes {near.distance:.2f} m from {buildings.describe(near.building)}, "
                f"closer than the {safety:g} m safety distance"
            )
    return found


def check_cell_free(name: str, p: FloatArray, space: VoxelMap) -> None:
    if not space.is_free(p)[0]:
        raise BadInput(
            f"{name} keeps the safety distance, but its {space.resolution:g} m voxel does not "
            "(the map inflates whole voxels); use a finer --resolution or move the point a little"
        )


def mission_region(s: FloatArray, g: FloatArray, params: PlanParams) -> Region:
    """Start and goal plus the margin, cut to where a path within the flight range can reach.

    A path no longer than R stays inside the ellipsoid with foci s and g and major axis R.
    """
    lo = np.minimum(s, g)[:2] - params.margin
    hi = np.maximum(s, g)[:2] + params.margin
    a = params.max_range / 2
    c = float(np.linalg.norm(g - s)) / 2
    if a > c:
        b = math.sqrt(a * a - c * c)
        u = (g - s) / (2 * c) if c > 0 else np.zeros(3)
        centre = (s + g) / 2
        half = np.sqrt(a * a * u[:2] ** 2 + b * b * (1 - u[:2] ** 2))
        lo = np.maximum(lo, centre[:2] - half)
        hi = np.minimum(hi, centre[:2] + half)
    return Region(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


# the buildings read around the map's region: its clearance, and this much more, so that the nearest building
# reported (when it is farther than the clearance) is the one a whole read would report, up to this far
READ_BEYOND_M = 50.0


def reading_region(start: LatLonAlt | Any, goal: LatLonAlt, params: PlanParams) -> LonLatBox:
    """The lon/lat box of the city to read for a mission from ``start`` to ``goal``, before any building is
    read: the map's region (start, goal, margin, the range's ellipse), its clearance and ``READ_BEYOND_M``."""
    s_lla, g_lla = end_point("start", start, None, params), end_point("goal", goal, None, params)
    frame = LocalFrame(s_lla[0], s_lla[1])
    s, g = frame.to_enu(np.vstack([s_lla, g_lla]))
    r = mission_region(s, g, params)
    pad = params.clearance_needed + READ_BEYOND_M
    outline = shapely.segmentize(shapely.box(r.xmin - pad, r.ymin - pad, r.xmax + pad, r.ymax + pad), 100.0)
    en = shapely.get_coordinates(outline)
    lla = frame.to_lla(np.column_stack([en, np.zeros(len(en))]))
    return float(lla[:, 1].min()), float(lla[:, 0].min()), float(lla[:, 1].max()), float(lla[:, 0].max())


def describe_region(region: Region) -> str:
    return f"{region.width:.0f} m x {region.height:.0f} m"

"""The plan's ground: a DEM under the buildings, the map and every check; or flat, as before.

With ``--dem`` every altitude stays in metres above home's ground (the frame's vertical, which
MAVLink's relative-altitude frame flies), and the ground under the route is read from the DEM:
buildings stand on it (their base on the lowest ground under the footprint, their roof on the
highest, so clearances stay conservative), the map blocks it, the altitude limits and the start
and goal altitudes are above the ground under each point (AGL), and the clearance is measured
to the ground as well as to the buildings. Without a DEM the ground is flat at home's level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from geo.city import Buildings
from geo.frame import LocalFrame
from geo.terrain.dem import DemError, Terrain, ground_under, read_dem, terrain_clearance
from geo.terrain.ground import GroundGrid
from geo.voxels import Region
from missionplan.errors import BadInput
from missionplan.planning.metrics import resampled
from missionplan.safety.rtl import RTLCheck

FloatArray = npt.NDArray[np.float64]
RTL_LINES = 400  # at most this many ways home, and samples along each, in the failsafe check over the DEM
SAMPLE_M = 0.5  # route samples this far apart: a sample's clearance less half of it bounds its leg's


@dataclass(frozen=True)
class GroundClearance:
    distance: float  # metres: a lower bound of the route's distance to the ground (inf when flat)
    segment: int  # the leg where it is smallest (-1 when flat)


def load_terrain(dem: str | None, frame: LocalFrame, region: Region, geoid_offset: float) -> Terrain | None:
    """The DEM around the mission's region, in the plan's frame; None without one."""
    if dem is None:
        return None
    # the map's box holds the route and home, so every way home (straight lines) stays over it too
    bounds = (region.xmin, region.ymin, region.xmax, region.ymax)
    try:
        return read_dem(dem, frame, bounds, geoid_offset=geoid_offset)
    except DemError as exc:
        raise BadInput(f"--dem: {exc}") from None


def describe(terrain: Terrain | None) -> str:
    if terrain is None:
        return "ground assumed flat at home's level (no --dem)"
    filled = f", {terrain.filled_posts} void post(s) filled" if terrain.filled_posts else ""
    return f"ground from {terrain.source} ({terrain.datum}; home's ground {terrain.home_amsl:.1f} m AMSL{filled})"


def on_the_ground(buildings: Buildings, ground: GroundGrid) -> Buildings:
    """The buildings standing on the DEM: heights above their own ground become heights above home's."""
    lowest, highest = ground_under(buildings.footprints, ground)
    return replace(buildings, bottoms=buildings.bottoms + lowest, tops=buildings.tops + highest)


def ground_at(terrain: Terrain | None, points: npt.ArrayLike) -> FloatArray:
    """The ground's height above home's under each (e, n[, u]) point: 0 when flat."""
    pts = np.atleast_2d(np.asarray(points, float))
    if terrain is None:
        return np.zeros(len(pts))
    return terrain.ground.at(pts[:, 0], pts[:, 1])


def _route_samples(path: FloatArray, step: float = SAMPLE_M) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Points along the route no more than ``step`` apart (``metrics.resampled``), and the leg each lies on."""
    samples = resampled(path, step)
    at = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    legs = np.clip(np.searchsorted(at, along, side="right") - 1, 0, max(len(path) - 2, 0))
    return samples, legs.astype(np.int64)


def ground_clearance(path: npt.ArrayLike, terrain: Terrain | None, reach: float = 100.0) -> GroundClearance:
    """A lower bound of the route's distance to the ground: each sample's, less half the spacing;
    ``inf`` when every sample is ``reach`` or more from it (the distance is measured only that far)."""
    pts = np.atleast_2d(np.asarray(path, float))
    if terrain is None or len(pts) < 2:
        return GroundClearance(math.inf, -1)
    samples, legs = _route_samples(pts)
    raw = terrain_clearance(samples, terrain.ground, reach)
    worst = int(np.argmin(raw))
    if raw[worst] >= reach:
        return GroundClearance(math.inf, -1)
    return GroundClearance(max(0.0, float(raw[worst]) - SAMPLE_M / 2), int(legs[worst]))


def agl_violations(path: npt.ArrayLike, terrain: Terrain | None, min_alt: float, max_alt: float) -> list[str]:
    """The above-ground limits along the whole route (not only at its waypoints)."""
    pts = np.atleast_2d(np.asarray(path, float))
    if terrain is None or len(pts) < 2:
        return []
    samples = resampled(pts, SAMPLE_M)
    agl = samples[:, 2] - terrain.ground.at(samples[:, 0], samples[:, 1])
    found = []  # the route runs from the start's altitude to the goal's: all of it is airborne
    if (low := float(agl.min())) < min_alt - 1e-6:
        found.append(
            f"altitude: the route comes down to {low:.1f} m above the ground, under the {min_alt:g} m minimum (AGL)"
        )
    if (high := float(agl.max())) > max_alt + 1e-6:
        found.append(
            f"altitude: the route rises to {high:.1f} m above the ground, over the {max_alt:g} m maximum (AGL)"
        )
    return found


def altitudes(waypoints: npt.ArrayLike, terrain: Terrain | None) -> tuple[FloatArray, FloatArray]:
    """Each waypoint's altitude above mean sea level (NaN when flat: home's is unknown) and above its ground."""
    pts = np.atleast_2d(np.asarray(waypoints, float))
    agl = pts[:, 2] - ground_at(terrain, pts)
    amsl = pts[:, 2] + terrain.home_amsl if terrain is not None else np.full(len(pts), np.nan)
    return amsl, agl


def rtl_over_ground(check: RTLCheck, route: npt.ArrayLike, terrain: Terrain | None, safety: float) -> RTLCheck:
    """The failsafe-RTL check with the ground too: RTL_ALT is above home, so a way home over a
    hill can meet the hill. Each way home (climb, straight home at the return altitude, down at
    home) is measured against the highest ground within ``safety`` of it, an exact bound of the
    DEM's bilinear surface; the check keeps whichever, building or ground, comes nearer."""
    if terrain is None:
        return check
    ground = terrain.ground
    pts = np.asarray(route, float)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    points = resampled(pts, max(5.0, ground.step, length / RTL_LINES))
    alt = np.maximum(points[:, 2], check.return_alt_m)
    # samples along each straight way home, at most half a post apart (or 1/RTL_LINES of the
    # longest way home, so a lidar DEM under a long route stays cheap), each box covering its stretch
    longest = float(np.hypot(points[:, 0], points[:, 1]).max())
    n = int(np.ceil(longest / max(ground.step / 2, longest / RTL_LINES))) + 1
    t = np.linspace(0.0, 1.0, n)
    x, y = np.outer(points[:, 0], 1 - t), np.outer(points[:, 1], 1 - t)
    half = longest / (2 * max(n - 1, 1)) + safety
    highest = ground.highest(x.ravel() - half, y.ravel() - half, x.ravel() + half, y.ravel() + half).reshape(x.shape)
    top = highest.max(axis=1)
    gap = alt - top  # a lower bound of each way home's distance to the ground
    worst = int(np.argmin(gap))
    needed = max(check.needed_alt_m, float(top.max()) + safety)
    if gap[worst] >= check.worst_clearance_m:  # the buildings stay the nearer
        return replace(check, needed_alt_m=needed)
    return replace(
        check,
        safe=bool(gap[worst] >= safety),
        worst_point=points[worst],
        worst_clearance_m=max(0.0, float(gap[worst])),
        building="the ground (DEM)",
        needed_alt_m=needed,
    )

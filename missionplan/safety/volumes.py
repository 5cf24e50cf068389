"""The planned flight as operational volumes: one 4-D volume per leg, as GeoJSON.

In the spirit of ASTM F3548-21 operational intents and U-space flight authorisations: each leg
of the flown route (the climb at home, every planned leg, the descent at the goal) is a
Polygon (its ground track buffered by the corridor width) with an altitude band (the leg's span
plus a vertical margin, metres above home) and a time window: from the mission's timeline when
one is given (``traffic.timing``: the autopilot's speeds, accelerations and corners, widened by
its stated uncertainty), else from the cruise speed, holds included. Valid RFC 7946: [lon, lat]
positions, closed rings, exteriors counter-clockwise (the right-hand rule, section 3.1.6), so
QGIS and web maps read it as is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from datetime import UTC, datetime, timedelta
from typing import TYPE_CHECKING, Any

import numpy as np
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient

from missionplan.errors import BadInput
from missionplan.safety.fence import default_width

if TYPE_CHECKING:
    from missionplan.planning.pipeline import PlanResult
    from missionplan.traffic.timing import Timeline

DIGITS = 7  # 1e-7 degree, about 1 cm: what MAVLink positions carry


def operational_volumes(
    result: PlanResult,
    speed_mps: float,
    width_m: float | None = None,
    start_time: datetime | None = None,
    *,
    vertical_margin_m: float | None = None,
    holds: Mapping[int, float] | None = None,
    timeline: Timeline | None = None,
) -> dict[str, Any]:
    """A GeoJSON FeatureCollection of the route's legs in flying order.

    ``width_m`` defaults to the fence corridor's (safety distance + tracking margin + 5 m);
    ``vertical_margin_m`` to the safety distance plus the tracking margin. ``holds`` maps
    waypoint indices to seconds hovered there (counted in the leg arriving there). Times are
    ISO 8601 UTC from ``start_time`` (a naive datetime is taken as UTC), else seconds after
    takeoff. Each feature's properties: leg, kind (climb, cruise, descent), from_waypoint,
    to_waypoint, min_alt_m, max_alt_m, time_start, time_end, duration_s.

    ``timeline`` (``traffic.timing.timeline`` of this plan): each leg's window is then
    [t_start - u, t_end + u], its estimated times widened by the timeline's uncertainty u at each
    (never before the departure), and ``speed_mps`` and ``holds`` are not used (the timeline has them);
    each feature also gives time_uncertainty_s (u at the leg's end).
    """
    params = result.params
    if not (math.isfinite(speed_mps) and speed_mps > 0):
        raise BadInput(f"the speed for the volumes' times must be positive, got {speed_mps:g} m/s")
    width = default_width(params) if width_m is None else float(width_m)
    if not (math.isfinite(width) and width > 0):
        raise BadInput(f"the volume width must be positive, got {width:g} m")
    margin = params.clearance_needed if vertical_margin_m is None else float(vertical_margin_m)
    wps = result.waypoints
    legs = [("climb", 0, 0, _ground(wps[0]), wps[0])]
    legs += [("cruise", i, i + 1, wps[i], wps[i + 1]) for i in range(len(wps) - 1)]
    last = len(wps) - 1
    legs.append(("descent", last, last, wps[-1], _ground(wps[-1])))
    if timeline is not None and len(timeline.waypoint_times) != len(wps):
        raise BadInput(f"the timeline has {len(timeline.waypoint_times)} waypoints, the plan {len(wps)}")
    features = []
    clock = 0.0
    for index, (kind, i, j, a, b) in enumerate(legs):
        spread = 0.0
        if timeline is not None:
            begin, end = _leg_times(timeline, kind, i, j)
            spread = float(timeline.uncertainty(end))
            begin, clock = max(0.0, begin - float(timeline.uncertainty(begin))), end + spread
            duration = clock - begin
        else:
            duration = float(np.linalg.norm(b - a)) / speed_mps
            if kind == "cruise":
                duration += float((holds or {}).get(j, 0.0))
            begin, clock = clock, clock + duration
        lo, hi = min(a[2], b[2]), max(a[2], b[2])
        props = {
            "leg": index,
            "kind": kind,
            "from_waypoint": i,
            "to_waypoint": j,
            "min_alt_m": round(float(max(0.0, lo - margin)), 3),
            "max_alt_m": round(float(hi + margin), 3),
            "altitude_reference": "metres above home (MAVLink relative altitude)",
            "time_start": _when(begin, start_time),
            "time_end": _when(clock, start_time),
            "duration_s": round(duration, 3),
        }
        if timeline is not None:
            props["time_uncertainty_s"] = round(spread, 3)
        features.append({"type": "Feature", "geometry": _footprint(result, a, b, width), "properties": props})
    return {"type": "FeatureCollection", "features": features}


def _leg_times(timeline: Timeline, kind: str, i: int, j: int) -> tuple[float, float]:
    """A leg's estimated (start, end): the climb from the departure to the first waypoint; a cruise leg
    from leaving ``i`` (after its hold) to leaving ``j``; the descent from leaving the goal to the end."""
    leave = timeline.reached_times
    if kind == "climb":
        return 0.0, float(timeline.waypoint_times[0])
    if kind == "descent":
        return float(leave[-1]), timeline.duration
    return float(leave[i]), float(leave[j])


def _ground(p: np.ndarray) -> np.ndarray:
    return np.array([p[0], p[1], 0.0])


def _footprint(result: PlanResult, a: np.ndarray, b: np.ndarray, width: float) -> dict[str, Any]:
    """The leg's ground track buffered by ``width``, in lon/lat, exterior counter-clockwise."""
    track = Point(a[:2]) if np.allclose(a[:2], b[:2]) else LineString([a[:2], b[:2]])
    ring = np.asarray(Polygon(track.buffer(width).exterior).exterior.coords)
    lon, lat = result.frame.en_to_lonlat(ring[:, 0], ring[:, 1])
    polygon = orient(Polygon(np.column_stack([np.round(lon, DIGITS), np.round(lat, DIGITS)])), sign=1.0)
    coords = [[float(x), float(y)] for x, y in polygon.exterior.coords]
    return {"type": "Polygon", "coordinates": [coords]}


def _when(seconds: float, start: datetime | None) -> float | str:
    if start is None:
        return round(seconds, 3)
    start = start if start.tzinfo is not None else start.replace(tzinfo=UTC)
    moment = (start + timedelta(seconds=seconds)).astimezone(UTC)
    return moment.isoformat(timespec="milliseconds").replace("+00:00", "Z")


__all__ = ["operational_volumes"]

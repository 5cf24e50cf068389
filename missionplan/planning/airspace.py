"""The sky's rules for one plan: which UAS zones apply at the flight's time, which the route must keep
out of, and what it did with each.

A zone counts while it applies at any moment of the flight: from ``--depart`` (default: now) for as
long as the longest route the plan may fly takes at the cruise speed (the flight range, twice for a
round trip, at ``--speed``, default 5 m/s, PX4's MPC_XY_CRUISE and slower than ArduCopter's
WPNAV_SPEED, so the longer window). Knowing the duration only after planning, the window is taken
at its longest before: a zone that might apply during the flight is avoided.

PROHIBITED zones are obstacles, and REQ_AUTHORISATION ones unless ``--authorised`` names them;
CONDITIONAL and NO_RESTRICTION zones are flown through and named in the report. Obstacles become
solids (``geo.airspace.solids``) beside the buildings, so every planner, the map, the exact
clearance and the checks after it keep the same safety distance from them.
"""

from __future__ import annotations

import datetime as dt
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from geo.airspace import Airspace, AirspaceError, Volume, Zone, combine, read_airspace
from geo.airspace.solids import Heights, ZoneSolids, with_zones, zone_solids
from geo.city import Buildings
from geo.clearance import Clearance, path_clearance
from geo.frame import LocalFrame
from geo.voxels import Region
from missionplan.errors import BadInput

FloatArray = npt.NDArray[np.float64]
OBSTACLES = ("PROHIBITED", "REQ_AUTHORISATION")
DEFAULT_SPEED = 5.0  # m/s: the flight window's speed when --speed is not given
REACH_M = 100.0  # zones within this of the map's region enter it; distances below it are exact
AirspaceInput = Airspace | str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | None


def load_airspace(sources: AirspaceInput) -> Airspace | None:
    """Zones from one or more files (ED-269 or GeoJSON), read and indexed once; errors are BadInput."""
    if sources is None or isinstance(sources, Airspace):
        return sources
    paths = [sources] if isinstance(sources, (str, os.PathLike)) else list(sources)
    if not paths:
        return None
    try:
        return combine([read_airspace(p) for p in paths])
    except AirspaceError as exc:
        raise BadInput(str(exc)) from None


@dataclass(frozen=True)
class FlightWindow:
    depart: dt.datetime
    until: dt.datetime  # the latest the flight can end: its longest route at the window's speed
    speed: float

    def to_dict(self) -> dict[str, Any]:
        return {"depart": self.depart.isoformat(), "until": self.until.isoformat(), "speed_m_s": self.speed}


def flight_window(depart: str | dt.datetime | None, speed: float | None, longest_m: float) -> FlightWindow:
    """From ``depart`` (ISO 8601; without a UTC offset it is UTC; None: now) for ``longest_m`` at ``speed``."""
    if depart is None:
        start = dt.datetime.now(dt.UTC)
    elif isinstance(depart, dt.datetime):
        start = depart
    else:
        try:
            start = dt.datetime.fromisoformat(depart.replace("Z", "+00:00"))
        except ValueError:
            raise BadInput(f"--depart {depart!r} is not an ISO 8601 date and time (e.g. 2027-03-01T14:30Z)") from None
    start = start.replace(tzinfo=dt.UTC) if start.tzinfo is None else start.astimezone(dt.UTC)
    pace = speed if speed is not None and speed > 0 else DEFAULT_SPEED
    return FlightWindow(start, start + dt.timedelta(seconds=longest_m / pace), pace)


@dataclass(frozen=True)
class ZoneVerdict:
    """What the plan did with one zone near its region."""

    zone: Zone
    status: str  # avoided | crossed | authorised | clear | not applicable
    distance_m: float | None  # from the route to the zone's solid; None when not measured (not applicable)

    def to_dict(self) -> dict[str, Any]:
        z = self.zone
        return {
            "identifier": z.identifier,
            "name": z.name,
            "restriction": z.restriction,
            "status": self.status,
            "distance_m": None if self.distance_m is None or math.isinf(self.distance_m) else round(self.distance_m, 3),
            "source": z.source,
            "index": z.index,
            "when": z.when(),
            "message": z.message,
            "volumes": [_volume_dict(v) for v in z.volumes],
        }


def _volume_dict(v: Volume) -> dict[str, Any]:
    ring = np.round(np.asarray(v.outline.exterior.coords), 7)
    return {
        "lower": v.lower.describe(lower=True),
        "upper": v.upper.describe(lower=False),
        "outline": ring.tolist(),
        "circle": None if v.circle is None else {"lon": v.circle[0], "lat": v.circle[1], "radius_m": v.circle[2]},
    }


@dataclass
class AirspaceUse:
    """The zones of one plan: those near its region, the obstacles among them, and the verdicts."""

    window: FlightWindow
    near: list[Zone]  # zones whose outline meets the map's region widened by REACH_M
    obstacles: ZoneSolids  # the active zones the route keeps out of
    passable: ZoneSolids  # the active zones it may fly through (conditional, unrestricted, authorised)
    authorised: tuple[str, ...]
    elsewhere: int  # zones in the files that lie away from the region
    malformed: list[str]
    verdicts: list[ZoneVerdict] = field(default_factory=list)
    clearance: Clearance = field(default_factory=lambda: Clearance(math.inf, -1, -1))  # to the obstacles

    def for_map(self, buildings: Buildings, ceiling: float) -> tuple[Buildings, Buildings | None]:
        """The map's solids: the buildings with the obstacle zones below ``ceiling`` (the map's top),
        and apart, the zones that reach above it (``build_voxel_map``'s overhangs)."""
        solids = self.obstacles.solids
        high = solids.tops >= ceiling
        low = replace(self.obstacles, solids=solids.subset(np.flatnonzero(~high)))
        return with_zones(buildings, low), (solids.subset(np.flatnonzero(high)) if high.any() else None)

    @property
    def notes(self) -> list[str]:
        return self.obstacles.notes + self.passable.notes

    @property
    def nearest(self) -> str | None:
        """The obstacle zone the route comes nearest."""
        c = self.clearance
        return self.obstacles.zone(c.building).describe() if c.building >= 0 else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "window": self.window.to_dict(),
            "authorised": list(self.authorised),
            "nearest_zone": self.nearest,
            "zone_m": None if not math.isfinite(self.clearance.distance) else round(self.clearance.distance, 6),
            "zones": [v.to_dict() for v in self.verdicts],
            "elsewhere": self.elsewhere,
            "malformed": list(self.malformed),
            "notes": self.notes,
        }


def zones_for(
    airspace: Airspace,
    frame: LocalFrame,
    region: Region,
    window: FlightWindow,
    authorised: Sequence[str],
    heights: Heights,
) -> AirspaceUse:
    """The zones near ``region`` (ENU) that apply in ``window``, split into obstacles and passable ones."""
    known = {z.identifier for z in airspace.zones}
    unknown = [a for a in authorised if a not in known]
    if unknown:
        raise BadInput(f"--authorised {', '.join(unknown)}: no such zone in the airspace file(s)")
    corners = np.array(
        [
            [region.xmin - REACH_M, region.ymin - REACH_M],
            [region.xmax + REACH_M, region.ymin - REACH_M],
            [region.xmax + REACH_M, region.ymax + REACH_M],
            [region.xmin - REACH_M, region.ymax + REACH_M],
        ]
    )
    lon, lat = frame.en_to_lonlat(corners[:, 0], corners[:, 1])
    near = airspace.near(float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max()))
    active = [z for z in near if z.applies(window.depart, window.until)]
    blocking = [z for z in active if z.restriction in OBSTACLES and not _authorised(z, authorised)]
    kept_out = {id(z) for z in blocking}
    through = [z for z in active if id(z) not in kept_out]
    box = (region.xmin, region.ymin, region.xmax, region.ymax)
    return AirspaceUse(
        window=window,
        near=near,
        obstacles=zone_solids(blocking, frame, heights, box, REACH_M),
        passable=zone_solids(through, frame, heights, box, REACH_M),
        authorised=tuple(authorised),
        elsewhere=len(airspace) - len(near),
        malformed=[str(m) for m in airspace.malformed],
    )


def _authorised(zone: Zone, authorised: Sequence[str]) -> bool:
    return zone.restriction == "REQ_AUTHORISATION" and zone.identifier in authorised


def judge_route(use: AirspaceUse, path: FloatArray, needed: float) -> None:
    """Each near zone's verdict for the flown ``path`` (ENU); obstacles closer than ``needed`` are crossed."""
    use.clearance = path_clearance(path, use.obstacles.solids) if len(use.obstacles) else use.clearance
    blocking = _distances(use.obstacles, path)
    passing = _distances(use.passable, path)
    verdicts = []
    for zone in use.near:
        if (d := blocking.get(id(zone))) is not None:
            verdicts.append(ZoneVerdict(zone, "avoided" if d >= needed - 1e-9 else "crossed", d))
        elif (d := passing.get(id(zone))) is not None:
            status = "authorised" if _authorised(zone, use.authorised) else ("crossed" if d <= 0.0 else "clear")
            verdicts.append(ZoneVerdict(zone, status, d))
        else:
            verdicts.append(ZoneVerdict(zone, "not applicable", None))
    use.verdicts = verdicts


def _distances(solids: ZoneSolids, path: FloatArray) -> dict[int, float]:
    """The route's distance to each zone's solids (its nearest volume), by the zone's id(); a zone
    whose every volume lies beyond the widened region is at least that far (infinity)."""
    out = {id(zone): math.inf for zone in solids.zones}
    for z in np.unique(solids.zone_of):
        part = solids.solids.subset(np.flatnonzero(solids.zone_of == z))
        out[id(solids.zones[int(z)])] = path_clearance(path, part).distance
    return out


def violations(use: AirspaceUse, needed: float) -> list[str]:
    """The constraint broken when the route comes closer to an obstacle zone than ``needed``."""
    c = use.clearance
    if c.building < 0 or c.distance >= needed - 1e-9:
        return []
    inside = "enters" if c.distance <= 0 else f"passes {c.distance:.2f} m from"
    return [f"airspace: the path {inside} {use.nearest}, closer than the {needed:g} m it must keep"]

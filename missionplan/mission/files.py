"""Mission files that ground stations open: QGroundControl ``.plan`` and ``QGC WPL 110`` waypoints.

``.plan`` (QGroundControl's JSON; also MAVSDK's ``import_qgroundcontrol_mission``): mission
version 2, the planned home, and SimpleItems whose ``params`` hold param1-4, lat, lon, alt,
NaN written as null. Frames are written as QGroundControl writes them (3, relative altitude;
it sends the ``_INT`` frame itself).

``.waypoints`` (QGC WPL 110; Mission Planner, MAVProxy, pymavlink's MAVWPLoader): 12
tab-separated columns, home on line 0 in frame 0 (AMSL), then the items, positions with 8
decimals. NaN parameters are written as 0, which is how those tools write an unset yaw.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from missionplan.mission.items import PARAM_FIELDS, Autopilot, Frame, Mission, MissionItem

_PLAN_FRAME = {Frame.GLOBAL_RELATIVE_ALT_INT: Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_INT: Frame.GLOBAL}
VEHICLE_QUADROTOR = 2


def _params(item: MissionItem) -> list[float]:
    """param1-4, lat, lon, alt: positions in degrees (none for items in MAV_FRAME_MISSION)."""
    values = [float(getattr(item, name)) for name in PARAM_FIELDS]
    for i in (PARAM_FIELDS.index("x"), PARAM_FIELDS.index("y")):
        values[i] = values[i] / 1e7 if item.frame != Frame.MISSION else 0.0
    return values


def plan_document(
    mission: Mission, autopilot: int, home_alt_amsl: float = 0.0, cruise_speed: float = 5.0
) -> dict[str, Any]:
    items = []
    for it in mission.items:
        params = _params(it)
        items.append(
            {
                "type": "SimpleItem",
                "autoContinue": bool(it.autocontinue),
                "command": it.command,
                "doJumpId": it.seq + 1,
                "frame": int(_PLAN_FRAME.get(Frame(it.frame), Frame(it.frame))),
                "params": [None if math.isnan(p) else p for p in params],
            }
        )
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "missionplan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": int(autopilot),
            "vehicleType": VEHICLE_QUADROTOR,
            "cruiseSpeed": cruise_speed,
            "hoverSpeed": cruise_speed,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [mission.home_lat, mission.home_lon, home_alt_amsl],
            "items": items,
        },
    }


def write_plan(path: str | Path, mission: Mission, autopilot: int = Autopilot.PX4, home_alt_amsl: float = 0.0) -> None:
    Path(path).write_text(json.dumps(plan_document(mission, autopilot, home_alt_amsl), indent=4) + "\n")


def waypoints_text(mission: Mission, home_alt_amsl: float = 0.0) -> str:
    def number(v: float) -> str:
        return f"{0.0 if math.isnan(v) else v:.8f}"

    lines = ["QGC WPL 110"]
    home = [0, 1, int(Frame.GLOBAL), 16, 0.0, 0.0, 0.0, 0.0, mission.home_lat, mission.home_lon, home_alt_amsl, 1]
    rows: list[list[Any]] = [home]
    for it in mission.items:
        frame = _PLAN_FRAME.get(Frame(it.frame), Frame(it.frame))
        rows.append([it.seq + 1, 0, int(frame), it.command, *_params(it), it.autocontinue])
    for row in rows:
        lines.append("\t".join(str(v) if isinstance(v, int) else number(v) for v in row))
    return "\n".join(lines) + "\n"


def write_waypoints(path: str | Path, mission: Mission, home_alt_amsl: float = 0.0) -> None:
    Path(path).write_text(waypoints_text(mission, home_alt_amsl))

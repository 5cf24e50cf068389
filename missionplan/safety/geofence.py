"""What the vehicle is sent as its fence: the corridor (``--fence corridor``), the zones' exclusions
(``--fence zones``), or both, as one MAV_MISSION_TYPE_FENCE plan with one altitude ceiling.

Both autopilots store one fence plan: the corridor's inclusion polygon first, then the exclusion
polygons and circles, numbered on. The ceiling (FENCE_ALT_MAX, GF_MAX_VER_DIST) is the plan's
altitude ceiling, as the corridor's is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from missionplan.mission.items import MissionItem
from missionplan.safety.fence import Fence, fence_items, plan_geofence
from missionplan.safety.zone_fence import ZoneFence, exclusion_items, plan_exclusions


@dataclass(frozen=True)
class Geofence:
    corridor: Fence | None
    zones: ZoneFence | None
    ceiling_m: float  # metres above home

    def items(self, autopilot: int | None = None) -> list[MissionItem]:
        """The fence plan's items: the corridor's vertices, then the exclusions."""
        first = fence_items(self.corridor, autopilot) if self.corridor is not None else []
        rest = exclusion_items(self.zones, autopilot, len(first)) if self.zones is not None else []
        return [*first, *rest]

    def plan_section(self) -> dict[str, Any]:
        """QGroundControl's ``.plan`` ``geoFence`` section with every part."""
        section: dict[str, Any] = (
            plan_geofence(self.corridor) if self.corridor is not None else {"version": 2, "polygons": [], "circles": []}
        )
        if self.zones is not None:
            more = plan_exclusions(self.zones)
            section["polygons"] = [*section["polygons"], *more["polygons"]]
            section["circles"] = [*section["circles"], *more["circles"]]
        return section

    @property
    def empty(self) -> bool:
        return self.corridor is None and (self.zones is None or not self.zones.exclusions)

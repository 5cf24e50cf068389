"""A planned route as the traffic layer reads it: its waypoints in its frame, its parameters, its stops.

``PlanResult`` is one; ``PlannedRoute.from_document`` makes another from a plan's ``--json``
document (a batch's results line), so that timing, intents and conflicts work on missions planned
in other processes or read back from a file, without planning them again.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from geo.frame import LocalFrame
from missionplan.planning.params import PARAMETERS, PlanParams, with_overrides

FloatArray = npt.NDArray[np.float64]


class Route(Protocol):
    """What the traffic layer reads of a plan (``PlanResult`` has it all)."""

    @property
    def waypoints(self) -> FloatArray: ...  # (N, 3) ENU metres, home at the origin, altitudes above home

    @property
    def frame(self) -> LocalFrame: ...

    @property
    def params(self) -> PlanParams: ...

    @property
    def stops(self) -> list[int]: ...


@dataclass(frozen=True)
class PlannedRoute:
    waypoints: FloatArray
    frame: LocalFrame
    params: PlanParams
    stops: list[int] = field(default_factory=list)

    @classmethod
    def from_document(cls, doc: Mapping[str, Any]) -> PlannedRoute:
        """The route of a plan document (``PlanResult.to_dict()``, a batch's results line)."""
        origin = doc["frame"]["origin"]
        points = np.array([[w["e"], w["n"], w["u"]] for w in doc["waypoints"]], dtype=np.float64)
        given = dict(doc.get("params", {}))
        if isinstance(given.get("authorised"), list):
            given["authorised"] = tuple(given["authorised"])
        params = with_overrides(None, {k: v for k, v in given.items() if k in PARAMETERS})
        return cls(points, LocalFrame(float(origin["lat"]), float(origin["lon"])), params, list(doc.get("stops", [])))

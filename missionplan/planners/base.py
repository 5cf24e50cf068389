"""What every planner is given and returns: the OMPL split of problem and solver.

A planner sees only the voxel map's interface (is a point free, is a segment free,
bounds, resolution), never GeoJSON, frames or MAVLink.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from geo.voxels import VoxelMap

FloatArray = npt.NDArray[np.float64]
Progress = Callable[[str], None]


class NoPathFound(Exception):
    """The planner searched and found no collision-free path; the message says how far it got."""


@dataclass
class PlannerOutput:
    path: FloatArray  # (N, 3) ENU polyline from start to goal; every segment is free on the map
    stats: dict[str, float | int | str] = field(default_factory=dict)


class Planner(Protocol):
    name: str

    def solve(self, space: VoxelMap, start: FloatArray, goal: FloatArray, progress: Progress | None) -> PlannerOutput:
        """Plan from start to goal (ENU points in free cells), or raise NoPathFound."""
        ...

"""The paper's path metrics: length, turning angles, time, plus clearance and altitude."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
TURN_EPSILON_RAD = 1e-6  # below this a vertex is straight, not a turn


def turn_angles(path: npt.ArrayLike) -> FloatArray:
    """Heading change θi at each interior vertex, cos θ = a·b / (|a||b|) for consecutive legs a, b."""
    pts = np.asarray(path, float)
    if len(pts) < 3:
        return np.zeros(0)
    legs = np.diff(pts, axis=0)
    a, b = legs[:-1], legs[1:]
    norms = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    cos = np.einsum("ij,ij->i", a, b) / np.where(norms > 0, norms, 1.0)
    return np.where(norms > 0, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)


def interior_angles_deg(path: npt.ArrayLike) -> FloatArray:
    """Angle inside each interior vertex between the two legs (180° = straight on)."""
    return 180.0 - np.degrees(turn_angles(path))


def path_length(path: npt.ArrayLike) -> float:
    pts = np.asarray(path, float)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0


@dataclass(frozen=True)
class Metrics:
    path_length_m: float
    turn_sum_rad: float
    turn_count: int
    min_interior_angle_deg: float
    planning_time_s: float
    min_clearance_m: float
    waypoint_count: int
    max_altitude_m: float

    def to_dict(self) -> dict[str, float | int]:
        return {k: (round(v, 6) if isinstance(v, float) and math.isfinite(v) else v) for k, v in asdict(self).items()}


def resampled(path: npt.ArrayLike, spacing: float) -> FloatArray:
    """The polyline with points added along its legs, at most ``spacing`` apart (the vertices kept)."""
    pts = np.asarray(path, float)
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.vstack(out)


def compute_metrics(
    path: npt.ArrayLike, planning_time_s: float, min_clearance_m: float, stops: Sequence[int] = ()
) -> Metrics:
    """The paper's metrics; vertices in ``stops`` (where the vehicle holds) are not turns."""
    pts = np.asarray(path, float)
    turns = np.delete(turn_angles(pts), [i - 1 for i in stops if 0 < i < len(pts) - 1])
    interior = 180.0 - np.degrees(turns)
    return Metrics(
        path_length_m=path_length(pts),
        turn_sum_rad=float(turns.sum()),
        turn_count=int((turns > TURN_EPSILON_RAD).sum()),
        min_interior_angle_deg=float(interior.min()) if len(interior) else 180.0,
        planning_time_s=float(planning_time_s),
        min_clearance_m=float(min_clearance_m),
        waypoint_count=len(pts),
        max_altitude_m=float(pts[:, 2].max()),
    )

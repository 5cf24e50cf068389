"""Path quality after the shared post-processing (issue 11, item 7): A* within 0.5 % of the best path.

A 26-grid prices a climb and a sidestep alike (each metre off the line costs sqrt(2) - 1 on the
grid), so its cheapest path can weave low between roofs where the air route climbs a few metres
and flies straight, or pass a tall building on the side that is longer in the air. Post-processing
must recover both, and stay safe: clearance is measured here with shapely against the exact
prisms, not with the product's own clearance function.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import shapely

from geo import Buildings, build_voxel_map
from geo.voxels import Region, VoxelMap
from missionplan.planners import AStar
from missionplan.planning.constraints import post_process, prune, pull_taut
from missionplan.planning.metrics import interior_angles_deg, path_length, resampled
from missionplan.planning.reroute import rerouted_copies

SAFETY = 1.0
CLEARANCE = 2.5  # the safety distance plus the default tracking margin, as the pipeline inflates
MIN_ALT, MAX_ALT = 2.0, 30.0
SAMPLE_M = 0.05


def _prisms(boxes: list[tuple[tuple[float, float, float, float], float]]) -> Buildings:
    n = len(boxes)
    footprints = np.array([shapely.box(*xy) for xy, _top in boxes], dtype=object)
    tops = np.array([top for _xy, top in boxes], float)
    return Buildings(footprints, np.zeros(n), tops, np.zeros(n, np.int64), [None] * n)


def exact_clearance(path: npt.ArrayLike, buildings: Buildings) -> float:
    """Least distance from the path, sampled every 5 cm, to any prism: footprint x [bottom, top]."""
    pts = resampled(path, SAMPLE_M)
    points = shapely.points(pts[:, 0], pts[:, 1])
    least = math.inf
    for footprint, bottom, top in zip(buildings.footprints, buildings.bottoms, buildings.tops, strict=True):
        horizontal = shapely.distance(points, footprint)
        vertical = np.maximum(0.0, np.maximum(pts[:, 2] - top, bottom - pts[:, 2]))
        least = min(least, float(np.hypot(horizontal, vertical).min()))
    return least


def _assert_flyable(out: npt.NDArray[np.float64], space: VoxelMap, buildings: Buildings) -> None:
    assert space.path_free(out)
    clearance = exact_clearance(out, buildings)
    assert clearance >= SAFETY
    assert clearance >= CLEARANCE - SAMPLE_M  # what the map promises, within the sampling
    assert (interior_angles_deg(out) >= 30.0).all()
    assert out[:, 2].min() >= MIN_ALT and out[:, 2].max() <= MAX_ALT


def test_a_low_weave_becomes_a_few_metre_climb_and_a_straight_route() -> None:
    # four 14 m blocks across the line, on alternate sides, 13 m apart: at 5.5 m the grid slaloms
    # between them (about 7 m of sidesteps cost less than a 12 m climb on the grid), while in the
    # air a climb of 12 m over 180 m costs under a metre
    roof = 14.0
    blocks = [((180.0 + 13 * k, -30.0, 184.0 + 13 * k, -1.0), roof) for k in (0, 2)]
    blocks += [((180.0 + 13 * k, 1.0, 184.0 + 13 * k, 30.0), roof) for k in (1, 3)]
    buildings = _prisms(blocks)
    space = build_voxel_map(buildings, Region(-5.0, -35.0, 405.0, 35.0), 1.0, CLEARANCE, MIN_ALT, MAX_ALT)
    s, g = np.array([0.5, 0.5, 5.5]), np.array([400.5, 0.5, 5.5])
    assert not space.segment_free(s, g)

    raw = AStar().solve(space, s, g, None).path
    assert raw[:, 2].max() < roof, "the case is meant to make the grid weave below the roofs"
    assert np.ptp(raw[:, 1]) >= 4.0

    out = post_process(raw, space, 30.0)
    _assert_flyable(out, space, buildings)
    straight = float(np.linalg.norm(g - s))
    assert path_length(out) <= 1.005 * straight  # within 0.5 % of the lower bound, so of the best path
    assert out[:, 2].max() > roof  # it got there by climbing over, not by weaving


def test_a_route_round_the_long_side_of_a_tower_is_rerouted_round_the_short_side() -> None:
    # a 60 m tower (above the 30 m ceiling) across a 600 m line (the lattice is for routes of
    # 500 m and more), reaching 4 m south of it and 60 m north
    tower = ((295.0, -4.0, 305.0, 60.0), 60.0)
    buildings = _prisms([tower])
    space = build_voxel_map(buildings, Region(-10.0, -25.0, 610.0, 80.0), 1.0, CLEARANCE, MIN_ALT, MAX_ALT)
    s, g = np.array([0.5, 0.5, 10.5]), np.array([600.5, 0.5, 10.5])
    north = np.array([s, [300.5, 70.5, 10.5], g])  # free, but round the long side
    assert space.path_free(north)
    # pruning, tightening and altitude moves keep to the north: over the tower is above the ceiling
    assert path_length(pull_taut(prune(north, space), space)) > 610.0

    rerouted = list(rerouted_copies(north, space))
    assert rerouted and all(space.path_free(r) for r in rerouted)
    out = post_process(north, space, 30.0)
    _assert_flyable(out, space, buildings)
    # the short way: past the tower's southern corners at the clearance
    south = np.array([s, [295.0, -4.0 - CLEARANCE, 10.5], [305.0, -4.0 - CLEARANCE, 10.5], g])
    assert path_length(out) <= 1.005 * path_length(south)
    assert (out[:, 1] < 0).any() and (out[:, 1] < 5.0).all()
    short = north * np.array([1 / 3, 1.0, 1.0])  # the same case at 200 m: string-pulling's part
    assert list(rerouted_copies(short, space)) == []


def test_nothing_to_reroute_when_the_straight_line_is_free() -> None:
    space = VoxelMap.empty((40, 20, 15), (0.0, 0.0, 0.0), 1.0, CLEARANCE, MIN_ALT, 15.0)
    path = np.array([[1.5, 1.5, 5.5], [20.5, 15.5, 5.5], [38.5, 1.5, 5.5]])
    assert list(rerouted_copies(path[[0, 2]], space)) == []
    assert list(rerouted_copies(path, space)) == []  # the ends see each other: pruning joins them

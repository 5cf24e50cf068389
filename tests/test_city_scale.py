"""City-scale behaviour of the pipeline: the edge of the data, and path quality at altitude."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

import missionplan
from geo import Buildings, LocalFrame, build_voxel_map, load_city, path_clearance
from geo.voxels import Region
from missionplan.errors import BadInput
from missionplan.planning.constraints import at_other_altitudes, post_process, prune
from missionplan.planning.metrics import path_length
from missionplan.study.citygen import CitySpec, generate_city
from tests.conftest import EXAMPLE

SPEC = CitySpec(width_m=240, height_m=240, coverage=0.3, seed=5)


@pytest.fixture(scope="module")
def city() -> dict[str, object]:
    return generate_city(SPEC)


def _west_of_data(city: dict[str, object], metres: float, lat: float) -> tuple[float, float]:
    """A point ``metres`` west of the westmost footprint vertex, at this latitude."""
    lon_min = load_city(city).bbox[0]
    frame = LocalFrame(lat, lon_min)
    lon, la = frame.en_to_lonlat([-metres], [0.0])
    return float(la[0]), float(lon[0])


def _inside(city: dict[str, object]) -> tuple[float, float]:
    lon0, lat0, lon1, lat1 = load_city(city).bbox
    # a street crossing near the centre (generated cities have streets on a regular grid)
    frame = LocalFrame((lat0 + lat1) / 2, (lon0 + lon1) / 2)
    buildings = load_city(city).buildings.projected(frame)
    tree = shapely.STRtree(buildings.footprints)
    for x in np.arange(-60.0, 60.0, 1.0):
        for y in np.arange(-60.0, 60.0, 1.0):
            if not len(tree.query(shapely.Point(x, y), predicate="dwithin", distance=6.0)):
                lon, lat = frame.en_to_lonlat([x], [y])
                return float(lat[0]), float(lon[0])
    raise AssertionError("no free point in the test city")


def test_a_goal_just_beyond_the_data_plans_with_a_warning(city: dict[str, object]) -> None:
    lat, lon = _inside(city)
    g_lat, g_lon = _west_of_data(city, 30.0, lat)
    result = missionplan.plan(city, (lat, lon, 20.0), (g_lat, g_lon, 20.0))
    assert result.ok, result.violations
    text = " ".join(result.warnings)
    assert "goal is 30 m beyond the edge of the data" in text
    assert "the path runs up to 30 m beyond the edge of the data" in text
    assert result.to_dict()["warnings"] == result.warnings
    # judged against the real buildings: the clearance holds all the same
    assert result.clearance.distance >= result.params.clearance_needed - 1e-6


def test_inside_the_data_there_is_no_edge_warning(city: dict[str, object]) -> None:
    lat, lon = _inside(city)
    result = missionplan.plan(city, (lat, lon, 20.0), (lat + 0.0003, lon + 0.0003, 20.0))
    assert not [w for w in result.warnings if "edge of the data" in w]


def test_beyond_the_margin_is_still_an_error(city: dict[str, object]) -> None:
    lat, lon = _inside(city)
    g_lat, g_lon = _west_of_data(city, 90.0, lat)
    with pytest.raises(BadInput, match=r"goal is off the map: 90 m outside .* beyond the 60 m --margin"):
        missionplan.plan(city, (lat, lon, 20.0), (g_lat, g_lon, 20.0))
    # a wider margin accepts it
    result = missionplan.plan(city, (lat, lon, 20.0), (g_lat, g_lon, 20.0), margin=120.0)
    assert any("goal is 90 m beyond" in w for w in result.warnings)


def _low_fence() -> Buildings:
    """A 4 m fence across x = 28..32 with a gap at y < 4: at 5 m a path weaves through the gap."""
    fence = shapely.box(28.0, 4.0, 32.0, 30.0)
    return Buildings(np.array([fence], dtype=object), np.array([0.0]), np.array([4.0]), np.array([0]), [None])


def test_shorten_also_tries_the_route_at_other_altitudes() -> None:
    buildings = _low_fence()
    space = build_voxel_map(buildings, Region(0.0, 0.0, 60.0, 30.0), 1.0, 1.0, 2.0, 20.0)
    s, g = np.array([5.5, 15.5, 5.5]), np.array([55.5, 15.5, 5.5])
    through_the_gap = np.array([s, [20.5, 1.5, 5.5], [40.5, 1.5, 5.5], g])
    assert space.path_free(through_the_gap) and not space.segment_free(s, g)

    flat = prune(through_the_gap, space)
    assert at_other_altitudes(flat, space), "raised copies of the route should be free"
    out = post_process(through_the_gap, space, 30.0)
    assert space.path_free(out)
    assert path_clearance(out, buildings).distance >= 1.0
    # over the fence, not round it: within half a metre of the straight line
    assert path_length(out) < np.linalg.norm(g - s) + 0.5
    assert path_length(out) < path_length(prune(through_the_gap, space)) - 5.0


def test_an_option_of_another_planner_is_said_to_do_nothing() -> None:
    quiet = missionplan.plan(EXAMPLE)
    assert not [w for w in quiet.warnings if "does nothing" in w]
    loud = missionplan.plan(EXAMPLE, particles=10, w_start=0.8)
    assert "--particles does nothing for astar (another planner's option)" in loud.warnings
    assert "--inertia does nothing for astar (another planner's option)" in loud.warnings
    own = missionplan.plan(EXAMPLE, algo="pso", particles=20, iterations=20, seed=1)
    assert not [w for w in own.warnings if "--particles" in w]

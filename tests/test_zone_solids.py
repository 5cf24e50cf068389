"""Zones as solids in a plan's frame (``geo.airspace.solids``) and in the column map.

Heights are worked out here by hand from each limit's reference: AGL over flat ground or a DEM
(the floor over the lowest ground, the ceiling over the highest), AMSL from home's elevation,
WGS84 from the geoid's height too; a limit that cannot be placed makes the solid larger.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from geo import LocalFrame
from geo.airspace import Limit, Volume, Zone
from geo.airspace.solids import GROUND_M, UNLIMITED_M, Heights, circle_around, with_zones, zone_solids
from geo.city import Buildings
from geo.terrain.ground import GroundGrid
from geo.voxels import Region, build_voxel_map
from tests.helpers import points_en

FRAME = LocalFrame(47.3754249, 8.5395284)


def square_zone(e: float, n: float, half: float, lower: Limit, upper: Limit, identifier: str = "Z") -> Zone:
    lon, lat = FRAME.en_to_lonlat(
        np.array([e - half, e + half, e + half, e - half]), np.array([n - half] * 2 + [n + half] * 2)
    )
    outline = shapely.Polygon(np.column_stack([lon, lat]))
    return Zone(identifier, "PROHIBITED", (Volume(outline, lower, upper),), ())


def test_agl_amsl_and_wgs84_limits_become_heights_above_home() -> None:
    heights = Heights(home_amsl=400.0, geoid_height=48.0)
    cases = [
        (Limit(30.0, "AGL"), Limit(120.0, "AGL"), 30.0, 120.0),
        (Limit(430.0, "AMSL"), Limit(550.0, "AMSL"), 30.0, 150.0),
        (Limit(478.0, "WGS84"), Limit(None, "WGS84"), 30.0, UNLIMITED_M),  # 478 - 48 - 400
        (Limit(None, "AGL"), Limit(60.0, "AGL"), GROUND_M, 60.0),
    ]
    solids = zone_solids(
        [square_zone(0, 0, 10, lo, hi, str(i)) for i, (lo, hi, _, _) in enumerate(cases)], FRAME, heights
    )
    assert solids.notes == []
    np.testing.assert_allclose(solids.solids.bottoms, [c[2] for c in cases])
    np.testing.assert_allclose(solids.solids.tops, [c[3] for c in cases])


def test_a_limit_that_cannot_be_placed_makes_the_solid_larger_and_says_so() -> None:
    zone = square_zone(0, 0, 10, Limit(430.0, "AMSL"), Limit(478.0, "WGS84"))
    solids = zone_solids([zone], FRAME, Heights())
    assert solids.solids.bottoms[0] == GROUND_M and solids.solids.tops[0] == UNLIMITED_M
    assert len(solids.notes) == 2 and "--home-amsl" in solids.notes[0] and "--geoid-height" in solids.notes[1]


def test_agl_limits_over_a_dem_hold_the_zone_over_the_lowest_and_highest_ground() -> None:
    xs = np.arange(-50.0, 51.0, 10.0)
    z = np.add.outer(xs * 0.2, np.zeros(len(xs)))  # a slope rising 2 m every 10 m east
    ground = GroundGrid(-50.0, -50.0, 10.0, z)
    solids = zone_solids(
        [square_zone(20, 0, 10, Limit(30.0, "AGL"), Limit(60.0, "AGL"))], FRAME, Heights(ground=ground)
    )
    # ground under the zone (e from 10 to 30): 2 m to 6 m above home's; the bound may take in one
    # post more (GroundGrid.lowest / highest), never less
    assert 30.0 + 0.0 <= solids.solids.bottoms[0] <= 30.0 + 2.0
    assert 60.0 + 6.0 <= solids.solids.tops[0] <= 60.0 + 8.0


def test_a_circle_becomes_a_polygon_around_it_and_zones_are_cut_to_the_region() -> None:
    lon, lat = FRAME.en_to_lonlat(np.array([40.0]), np.array([0.0]))
    outline = shapely.Point(float(lon[0]), float(lat[0])).buffer(0.001)
    zone = Zone(
        "C",
        "PROHIBITED",
        (Volume(outline, Limit(None, "AGL"), Limit(100.0, "AGL"), (float(lon[0]), float(lat[0]), 25.0)),),
        (),
    )
    solids = zone_solids([zone], FRAME, Heights())
    centre = points_en(lat, lon, FRAME.lat0, FRAME.lon0)[0]
    angles = np.linspace(0, 2 * math.pi, 720)
    circle = centre + 25.0 * np.column_stack([np.cos(angles), np.sin(angles)])
    assert shapely.covers(solids.solids.footprints[0], shapely.points(circle)).all()
    assert solids.solids.footprints[0].area < math.pi * 25.0**2 * 1.01
    assert circle_around(0.0, 0.0, 1.0).covers(shapely.Point(0.999, 0.0))
    far = zone_solids([zone], FRAME, Heights(), within=(-500, -500, -400, -400), reach=100.0)
    assert len(far) == 0, "a zone beyond the region and its reach is left out"


def test_a_zone_with_a_floor_over_a_building_leaves_the_gap_between_them_free() -> None:
    building = Buildings(
        np.array([shapely.box(-5, -5, 5, 5)], object), np.array([0.0]), np.array([20.0]), np.arange(1), [None]
    )
    zone = zone_solids([square_zone(0, 0, 8, Limit(40.0, "AGL"), Limit(None, "AGL"))], FRAME, Heights())
    region = Region(-20, -20, 20, 20)
    # as one solid among the buildings, the column keeps the hull of both: no gap
    merged = build_voxel_map(with_zones(building, zone), region, 1.0, 1.0, 2.0, 60.0)
    gap = np.array([[0.0, 0.0, 30.0]])
    assert not merged.is_free(gap)[0]
    # as an overhang (it reaches above the map), it is the column's ceiling: the gap is free
    space = build_voxel_map(building, region, 1.0, 1.0, 2.0, 60.0, overhangs=zone.solids)
    assert space.is_free(gap)[0]
    assert not space.is_free(np.array([[0.0, 0.0, 39.5], [0.0, 0.0, 20.5], [0.0, 0.0, 50.0]])).any()
    assert space.is_free(np.array([[0.0, 0.0, 37.5], [0.0, 0.0, 22.5]])).all()
    # beside the building, under the zone's edge, it is the ceiling too; beyond the zone, nothing
    assert space.is_free(np.array([[7.0, 0.0, 37.5], [12.0, 0.0, 55.0]])).all()
    assert not space.is_free(np.array([[7.0, 0.0, 39.5]]))[0]

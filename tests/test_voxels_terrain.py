"""The column map on terrain: its promise checked against exact geometry that shares no map code.

For points and segments the map calls free, with random bilinear terrains (slopes up to about
45 degrees) and box buildings standing on them:
(a) the distance to every building prism is at least d (shapely's 2D distance and the
    vertical gap, combined);
(b) the height above the bilinear ground under the point is within [min_alt, max_alt];
(c) the distance to the terrain solid (everything at or below the surface) is at least d.

The oracle for (c) is a rigorous lower bound, so it errs toward failing: the surface is cut
into sub-rectangles of side h (aligned with the posts, so each lies in one bilinear patch,
where the surface's maximum is at a corner), each sub-rectangle's solid lies inside the box
sub-rectangle x (-inf, max of its 4 corners], and the exact point-to-box distance, minimised
over the boxes, is at most the true distance. The bilinear surface is evaluated by the test's
own formula, not by GroundGrid.
"""

from __future__ import annotations

import hashlib
import itertools
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geo.city import Buildings
from geo.terrain.columns import column_extremes
from geo.terrain.ground import GroundGrid
from geo.voxels import Region, VoxelMap, build_voxel_map, grid_shape
from missionplan.planners.astar import AStar

# ---------------------------------------------------------------- the oracle's own geometry


def surface(z: np.ndarray, x0: float, y0: float, step: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear height at (x, y) from the posts, clamped at the edges (written out here on purpose)."""
    mx, my = z.shape
    u = np.clip((np.asarray(x, float) - x0) / step, 0, mx - 1)
    v = np.clip((np.asarray(y, float) - y0) / step, 0, my - 1)
    i = np.minimum(u.astype(int), mx - 2)
    j = np.minimum(v.astype(int), my - 2)
    s, t = u - i, v - j
    return z[i, j] * (1 - s) * (1 - t) + z[i + 1, j] * s * (1 - t) + z[i, j + 1] * (1 - s) * t + z[i + 1, j + 1] * s * t


def terrain_distance_lower_bound(g: GroundGrid, p: np.ndarray, reach: float, parts: int = 24) -> float:
    """A lower bound of the distance from p to the solid under the surface, exact to within the
    sub-boxes' slack; returns at least ``reach`` when nothing lies within it."""
    h = g.step / parts
    ia = math.floor((p[0] - reach - g.x0) / h)
    ib = math.ceil((p[0] + reach - g.x0) / h)
    ja = math.floor((p[1] - reach - g.y0) / h)
    jb = math.ceil((p[1] + reach - g.y0) / h)
    xs = g.x0 + h * np.arange(ia, ib + 1)
    ys = g.y0 + h * np.arange(ja, jb + 1)
    corners = surface(g.z, g.x0, g.y0, g.step, xs[:, None], ys[None, :])
    tops = np.maximum(np.maximum(corners[:-1, :-1], corners[1:, :-1]), np.maximum(corners[:-1, 1:], corners[1:, 1:]))
    dx = np.maximum(np.maximum(xs[:-1] - p[0], p[0] - xs[1:]), 0.0)[:, None]
    dy = np.maximum(np.maximum(ys[:-1] - p[1], p[1] - ys[1:]), 0.0)[None, :]
    dz = np.maximum(p[2] - tops, 0.0)
    return float(np.sqrt(dx**2 + dy**2 + dz**2).min())


def prism_distance(b: Buildings, p: np.ndarray) -> float:
    dxy = shapely.distance(b.footprints, shapely.Point(p[0], p[1]))
    dz = np.maximum(np.maximum(b.bottoms - p[2], p[2] - b.tops), 0.0)
    return float(np.sqrt(dxy**2 + dz**2).min()) if len(b) else math.inf


def no_buildings() -> Buildings:
    return Buildings(np.array([], object), np.zeros(0), np.zeros(0), np.zeros(0, np.int64), [])


# ---------------------------------------------------------------- random worlds

REGION = Region(0.0, 0.0, 36.0, 28.0)
STEP = 6.0


def random_terrain(rng: np.random.Generator, region: Region = REGION, step: float = STEP) -> GroundGrid:
    """Posts covering the region with a margin; post-to-post rises up to 0.8 step (slopes to ~45 deg)."""
    x0, y0 = region.xmin - 2 * step, region.ymin - 2 * step
    mx = math.ceil((region.xmax - x0) / step) + 3
    my = math.ceil((region.ymax - y0) / step) + 3
    gx = np.cumsum(rng.uniform(-0.6, 0.6, mx)) * step
    gy = np.cumsum(rng.uniform(-0.6, 0.6, my)) * step
    z = gx[:, None] + gy[None, :] + rng.uniform(-0.1, 0.1, (mx, my)) * step
    z -= surface(z, x0, y0, step, np.array(region.xmin + 3.0), np.array(region.ymin + 3.0))  # home's ground is 0
    return GroundGrid(x0, y0, step, z)


def buildings_on(rng: np.random.Generator, g: GroundGrid, n: int) -> Buildings:
    """Box buildings standing on the ground: base on the lowest ground under them, roof on the highest + height."""
    boxes, bottoms, tops = [], [], []
    for _ in range(n):
        w, h = rng.uniform(2, 8, 2)
        x, y = rng.uniform(REGION.xmin, REGION.xmax - w), rng.uniform(REGION.ymin, REGION.ymax - h)
        xs, ys = np.meshgrid(np.linspace(x, x + w, 30), np.linspace(y, y + h, 30))
        ground = surface(g.z, g.x0, g.y0, g.step, xs, ys)
        boxes.append(shapely.box(x, y, x + w, y + h))
        bottoms.append(ground.min() - 0.5)  # sampled: a little lower than the sampled minimum
        tops.append(ground.max() + 0.5 + rng.uniform(3, 15))
    return Buildings(np.array(boxes, object), np.array(bottoms), np.array(tops), np.arange(n), [None] * n)


def check_point(space: VoxelMap, g: GroundGrid, city: Buildings, p: np.ndarray) -> None:
    """The map's promise at one point it calls free."""
    d = space.safety_distance
    agl = p[2] - float(surface(g.z, g.x0, g.y0, g.step, np.array(p[0]), np.array(p[1])))
    assert agl >= space.min_alt - 1e-9, f"{p}: {agl:.4f} m above ground, under min_alt"
    assert agl <= space.max_alt + 1e-9, f"{p}: {agl:.4f} m above ground, over max_alt"
    assert prism_distance(city, p) >= d - 1e-9, f"{p}: too near a building"
    assert terrain_distance_lower_bound(g, p, d + 0.5) >= d - 1e-9, f"{p}: within d of the terrain"


SAFETY = st.sampled_from([0.5, 1.0, 2.5])
RES = st.sampled_from([1.0, 2.0, 3.0])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), r=RES, d=SAFETY, min_alt=st.sampled_from([0.0, 2.0, 3.5]))
def test_free_points_and_segments_keep_every_promise(seed: int, r: float, d: float, min_alt: float) -> None:
    rng = np.random.default_rng(seed)
    g = random_terrain(rng)
    city = buildings_on(rng, g, int(rng.integers(0, 4)))
    max_alt = 18.0
    space = build_voxel_map(city, REGION, r, d, min_alt, max_alt, ground=g)
    # points between the ground and a little over max_alt above it, where the map is interesting
    n = 300
    xy = rng.uniform([REGION.xmin, REGION.ymin], [REGION.xmax, REGION.ymax], (n, 2))
    z = surface(g.z, g.x0, g.y0, g.step, xy[:, 0], xy[:, 1]) + rng.uniform(-1, max_alt + 2, n)
    pts = np.column_stack([xy, z])
    free = space.is_free(pts)
    assert free.any(), "nothing free at all"
    for p in pts[free][:60]:
        check_point(space, g, city, p)
    # where the margins are thinnest: the corners of the lowest and highest free cells of columns
    nx, ny, nz = space.shape
    eps = 1e-7 * r
    for i, j in zip(rng.integers(0, nx, 40), rng.integers(0, ny, 40), strict=True):
        column = space.is_free(space.center_of([(i, j, k) for k in range(nz)]))
        if not column.any():
            continue
        low, high = space.origin + r * np.array([i, j, np.argmax(column)]), space.origin + r * np.array([i, j, 0])
        high[2] += r * (nz - np.argmax(column[::-1])) - eps
        for corner in itertools.product((eps, r - eps), (eps, r - eps)):
            for p in (low + np.array([*corner, 0.0]), high + np.array([*corner, 0.0])):
                assert space.is_free(p)[0]
                check_point(space, g, city, p)
    # segments between free points: every sampled point of a free segment keeps the promise
    a, b = pts[free][0::2][:30], pts[free][1::2][:30]
    m = min(len(a), len(b))
    ok = space.segments_free(a[:m], b[:m])
    for u, v in zip(a[:m][ok], b[:m][ok], strict=True):
        for t in np.linspace(0, 1, 17):
            check_point(space, g, city, u + t * (v - u))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.sampled_from([0.7, 2.5, 4.0, 9.0]), step=st.sampled_from([1.0, 3.0, 7.0]))
def test_column_extremes_bound_the_surface_tightly(seed: int, r: float, step: float) -> None:
    """T_max / T_min over each column square against a dense sampling of the surface: never
    below / above a sample (the safety side), and within the sampling's own slack of the best."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(-5, 5, (9, 8))  # rough on purpose: ridges and pits at posts
    g = GroundGrid(-3.0, -2.0, step, z)
    nx, ny, ox, oy = 6, 5, float(rng.uniform(-4, 2)), float(rng.uniform(-4, 2))
    tmax, tmin = column_extremes(g, ox, oy, r, nx, ny)
    n = 41
    slack = 2 * 10.0 / step * (r / (n - 1)) + 1e-9  # |gradient| <= 2 * 10 m / step, times the sample spacing
    for i, j in itertools.product(range(nx), range(ny)):
        xs = ox + r * (i + np.linspace(0, 1, n))
        ys = oy + r * (j + np.linspace(0, 1, n))
        sample = surface(z, g.x0, g.y0, step, xs[:, None], ys[None, :])
        posts_x = g.x0 + step * np.arange(9)
        posts_y = g.y0 + step * np.arange(8)
        px = posts_x[(posts_x >= xs[0]) & (posts_x <= xs[-1])]
        py = posts_y[(posts_y >= ys[0]) & (posts_y <= ys[-1])]
        at_posts = surface(z, g.x0, g.y0, step, px[:, None], py[None, :]).ravel()
        high, low = max(sample.max(), at_posts.max(initial=-np.inf)), min(sample.min(), at_posts.min(initial=np.inf))
        assert high - 1e-9 <= tmax[i, j] <= high + slack
        assert low - slack <= tmin[i, j] <= low + 1e-9


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=RES)
def test_the_map_reads_the_same_everywhere(seed: int, r: float) -> None:
    """is_free, occupied, free_volume and the traversals agree on one terrain map."""
    rng = np.random.default_rng(seed)
    g = random_terrain(rng)
    space = build_voxel_map(buildings_on(rng, g, 3), REGION, r, 1.0, 2.0, 15.0, ground=g)
    occ = space.occupied
    assert space.free_volume() == pytest.approx((occ == 0).sum() * r**3)
    cells = np.argwhere(np.ones(occ.shape, bool))
    assert (space.is_free(space.center_of(cells)) == (occ[tuple(cells.T)] == 0)).all()
    centres = space.center_of(cells[occ[tuple(cells.T)] == 0])
    assert space.segments_free(centres, centres).all()
    assert (space.segments_reach(centres, centres + np.array([0.1, 0.0, 0.0])) >= 0).all()


def test_a_flat_ground_grid_gives_exactly_the_map_without_one() -> None:
    rng = np.random.default_rng(7)
    flat = GroundGrid.flat(-20, -20, 60, 60)
    city = buildings_on(rng, flat, 6)
    for r, d, min_alt in ((1.0, 1.0, 2.0), (2.0, 1.0, 2.0), (3.0, 0.5, 4.0)):
        plain = build_voxel_map(city, REGION, r, d, min_alt, 20.0)
        on_flat = build_voxel_map(city, REGION, r, d, min_alt, 20.0, ground=flat)
        assert on_flat.top is None and on_flat.ground == plain.ground and on_flat.nz == plain.nz
        assert (on_flat.origin == plain.origin).all()
        assert (on_flat.lo == plain.lo).all() and (on_flat.hi == plain.hi).all()


def box_city(seed: int) -> Buildings:
    """Random boxes, some lifted off the ground (bridges), some with holes."""
    rng = np.random.default_rng(seed)
    shapes, bottoms, tops = [], [], []
    for _ in range(40):
        x, y = rng.uniform(0, 180, 2)
        w, h = rng.uniform(3, 25, 2)
        box = shapely.box(x, y, x + w, y + h)
        if rng.random() < 0.2:
            box = box.difference(shapely.box(x + w / 4, y + h / 4, x + w / 2, y + h / 2))
        shapes.append(box)
        lifted = rng.random() < 0.2
        bottoms.append(rng.uniform(5, 15) if lifted else 0.0)
        tops.append(bottoms[-1] + rng.uniform(2, 50))
    n = len(shapes)
    return Buildings(np.array(shapes, object), np.array(bottoms), np.array(tops), np.arange(n), [None] * n)


# sha256 of lo, hi, nz, ground, origin for box_city(s) over (0, 0)-(200, 200) at 1.5 m, d = 1.2 m,
# min_alt 2 m, max_alt 60 m, built by the map code before terrain came in
BEFORE_TERRAIN = {
    1: "89254ed40e1be6188fd244e928816152f0abf8dfba049204d3ed5d457dc52cd5",
    2: "a28c2b04c71454cc7442a5cf1542c5de0913fc4b0e0ffdd3ced1b4723f98efac",
}


def map_digest(space: VoxelMap) -> str:
    h = hashlib.sha256(space.lo.tobytes() + space.hi.tobytes())
    h.update(np.array([space.nz, space.ground], np.int64).tobytes() + space.origin.tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("seed", sorted(BEFORE_TERRAIN))
def test_without_ground_the_map_is_bit_for_bit_todays(seed: int) -> None:
    space = build_voxel_map(box_city(seed), Region(0, 0, 200, 200), 1.5, 1.2, 2.0, 60.0)
    assert space.top is None and space.terrain is None
    assert map_digest(space) == BEFORE_TERRAIN[seed]


# ---------------------------------------------------------------- hills and slopes


def plane(slope_deg: float, region: Region = REGION) -> GroundGrid:
    x0, y0, step = region.xmin - 20, region.ymin - 20, 10.0
    mx, my = math.ceil((region.width + 40) / step) + 1, math.ceil((region.height + 40) / step) + 1
    xs = x0 + step * np.arange(mx)
    z = np.tan(np.radians(slope_deg)) * (xs[:, None] - region.xmin) + np.zeros((1, my))
    return GroundGrid(x0, y0, step, z)


@pytest.mark.parametrize("r, d", [(1.0, 1.0), (2.0, 1.0), (2.0, 2.5)])
def test_the_map_is_not_absurdly_conservative_on_a_slope(r: float, d: float) -> None:
    """A point 2 (d + cell diagonal) above a 20 degree slope is free, and so is its column above it."""
    g = plane(20.0)
    space = build_voxel_map(no_buildings(), REGION, r, d, 2.0, 40.0, ground=g)
    rng = np.random.default_rng(0)
    xy = rng.uniform([REGION.xmin + 3, REGION.ymin + 3], [REGION.xmax - 3, REGION.ymax - 3], (200, 2))
    ground = surface(g.z, g.x0, g.y0, g.step, xy[:, 0], xy[:, 1])
    lift = 2 * (d + r * math.sqrt(3))
    assert space.is_free(np.column_stack([xy, ground + max(lift, space.min_alt)])).all()
    assert space.is_free(np.column_stack([xy, ground + space.max_alt - r * math.sqrt(3) - 0.01])).all()
    assert not space.is_free(np.column_stack([xy, ground + space.max_alt + 0.01])).any()
    assert not space.is_free(np.column_stack([xy, ground + min(space.min_alt, d) - 0.01])).any()


def hill(region: Region, height: float, radius: float, step: float = 5.0) -> GroundGrid:
    x0, y0 = region.xmin - 2 * step, region.ymin - 2 * step
    mx, my = math.ceil((region.width + 4 * step) / step) + 1, math.ceil((region.height + 4 * step) / step) + 1
    xs, ys = x0 + step * np.arange(mx), y0 + step * np.arange(my)
    cx, cy = (region.xmin + region.xmax) / 2, (region.ymin + region.ymax) / 2
    rr = np.hypot(xs[:, None] - cx, ys[None, :] - cy)
    return GroundGrid(x0, y0, step, height * np.exp(-((rr / radius) ** 2)))


HILL_REGION = Region(0.0, 0.0, 120.0, 60.0)


def test_astar_climbs_a_hill_keeping_clearance_above_the_slope() -> None:
    g = hill(HILL_REGION, 30.0, 25.0)
    space = build_voxel_map(no_buildings(), HILL_REGION, 1.0, 1.0, 2.0, 12.0, ground=g)
    start, goal = np.array([5.0, 30.0, 5.0]), np.array([60.0, 30.0, 34.0])  # the goal 4 m over the summit
    assert space.is_free(np.vstack([start, goal])).all()
    out = AStar().solve(space, start, goal, None)
    path = out.path
    assert space.path_free(path)
    assert path[:, 2].max() > 30.0, "the path went up the hill"
    for u, v in itertools.pairwise(path):
        for t in np.linspace(0, 1, 5):
            check_point(space, g, no_buildings(), u + t * (v - u))


def test_a_segment_through_a_hill_is_blocked_and_over_it_free() -> None:
    g = hill(HILL_REGION, 30.0, 25.0)
    space = build_voxel_map(no_buildings(), HILL_REGION, 1.0, 1.0, 2.0, 60.0, ground=g)
    a, b = np.array([5.0, 30.0, 10.0]), np.array([115.0, 30.0, 10.0])
    assert space.is_free(np.vstack([a, b])).all()
    assert not space.segment_free(a, b)
    assert 0.0 < space.segments_reach(a, b)[0] < 0.5
    assert space.segments_blocked(a, b)[0] > 20.0  # the hill is 30 m high: much of the line is inside it
    over = np.array([[5.0, 30.0, 45.0], [115.0, 30.0, 45.0]])
    assert space.is_free(over).all() and space.segment_free(*over)
    # max_alt follows the ground: 45 m high is within 60 m AGL everywhere, 62 m is not, at the ends
    assert not space.is_free([[5.0, 30.0, 62.0]])[0] and space.is_free([[60.0, 30.0, 62.0]])[0]


def test_the_grid_counts_the_relief_in_its_height_and_budget() -> None:
    g = hill(HILL_REGION, 100.0, 25.0)
    nx, ny, nz = grid_shape(HILL_REGION, 120.0, 2.0, g)
    assert (nx, ny) == (60, 30) and nz >= (100.0 + 120.0) / 2 - 1
    assert grid_shape(HILL_REGION, 120.0, 2.0) == (60, 30, 60)
    space = build_voxel_map(no_buildings(), HILL_REGION, 2.0, 1.0, 2.0, 120.0, ground=g)
    assert space.nz == nz and space.origin[2] <= 0.0
    with pytest.raises(ValueError, match="above ground"):
        build_voxel_map(no_buildings(), HILL_REGION, 0.003, 1.0, 2.0, 120.0, ground=g)


def test_a_valley_below_home_moves_the_origin_down_by_whole_cells() -> None:
    g = hill(HILL_REGION, -17.0, 25.0)  # a hollow 17 m deep
    space = build_voxel_map(no_buildings(), HILL_REGION, 2.0, 1.0, 2.0, 20.0, ground=g)
    assert space.origin[2] <= -17.0 + 1e-9 and space.origin[2] == -2.0 * round(-space.origin[2] / 2.0)
    bottom = np.array([60.0, 30.0, float(surface(g.z, g.x0, g.y0, g.step, np.array(60.0), np.array(30.0)))])
    up = np.array([0.0, 0.0, 1.0])
    assert space.is_free([bottom + 5.0 * up])[0] and not space.is_free([bottom + 0.5 * up])[0]

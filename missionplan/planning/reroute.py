"""Other ways round: the route searched again on a coarse any-angle lattice at a few cruise levels.

A 26-grid prices directions unevenly (a step along a diagonal costs its length, a heading in
between costs up to 8 % more on the grid than in the air) and prices climbs at 45°, so the grid's
cheapest path can pass a tall building on the side that is longer in the air: string-pulling and
altitude moves then shorten it only within that corridor (A* at city scale over Boston).

Here the route is searched again over a coarse lattice of the horizontal plane, each node at a
cruise level under a gentle ramp out of the start and into the goal, with edges in many headings
(up to 3 cells away: any heading within 1.3 % of its length) and the route's own points near its
ends (where the ramp is low and the streets narrow) as nodes too. Every edge is checked on the
map (``segments_free``) before the search, so what comes back is free; pruning and tightening
then pull it taut off the lattice, and ``post_process`` keeps it only if it is shorter. Only nodes
inside the ellipse where a shorter path can lie (foci start and goal, major axis the current
length) are built, and their number is bounded, so the cost stays small at city scale.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator

import numpy as np
import numpy.typing as npt

from geo.voxels import VoxelMap
from missionplan.planning.metrics import path_length, resampled

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

REROUTE_NODES = 4000  # lattice nodes per level, at most: the cell grows with the route
# below this start-goal distance string-pulling already finds the side (40 paper-scale missions of
# 60-150 m: 0.02 % shorter in all with the lattice, for 15 % more time a mission), so it is skipped
REROUTE_MIN_M = 500.0
REROUTE_MIN_CELLS = 4  # the lattice cell is at least this many map cells
REROUTE_RADIUS = 3  # edges join nodes up to this many lattice cells apart (primitive offsets)
REROUTE_END_M = 100.0  # the route's own points this close to its ends (along it) are nodes too
REROUTE_SLOPE = 0.1  # the ramp out of the start and into the goal
REROUTE_STEP_M = 10.0  # cruise levels are multiples of this (at least two map cells)
REROUTE_OPEN = 0.06  # a level is open when at most this fraction of the ellipse is blocked there
REROUTE_NEAR_MIN = 0.005  # ... and near the most open when within this of the least blocked fraction
LEVEL_SAMPLES = 20_000  # points sampled over the ellipse to measure how blocked a level is


def rerouted_copies(path: npt.ArrayLike, space: VoxelMap) -> Iterator[FloatArray]:
    """Free routes from the path's start to its goal, one per chosen cruise level (see the module)."""
    pts = np.asarray(path, float)
    if len(pts) < 3 or np.linalg.norm(pts[-1] - pts[0]) < REROUTE_MIN_M or space.segment_free(pts[0], pts[-1]):
        return
    lattice = _Lattice(pts, space)
    if lattice.cell <= 0:
        return
    for level in lattice.levels():
        route = lattice.route(level)
        if route is not None:
            yield route


def _offsets(radius: int) -> IntArray:
    """Primitive lattice offsets (di, dj) within ``radius``, one of each opposite pair."""
    out = [
        (di, dj)
        for di in range(0, radius + 1)
        for dj in range(-radius, radius + 1)
        if (di > 0 or dj > 0) and math.gcd(di, abs(dj)) == 1 and di * di + dj * dj <= radius * radius + radius
    ]
    return np.array(out, np.int64)


class _Lattice:
    """The coarse lattice over the ellipse of shorter paths, for one path and map."""

    def __init__(self, pts: FloatArray, space: VoxelMap) -> None:
        self.space, self.pts = space, pts
        self.s, self.g = pts[0], pts[-1]
        lo, hi = space.bounds
        self.lo2 = lo[:2]
        self.floor = space.min_alt + 0.5 * space.resolution
        self.ceiling = float(hi[2]) - 0.5 * space.resolution
        self.step = max(REROUTE_STEP_M, 2 * space.resolution)
        length = path_length(pts)
        focal = float(np.linalg.norm(self.g[:2] - self.s[:2]))
        self.a = length / 2  # the ellipse's semi-axes: a path shorter than ``length`` stays inside
        self.b = math.sqrt(max(length * length - focal * focal, 0.0)) / 2
        cell = REROUTE_MIN_CELLS * space.resolution
        for _ in range(2):  # the lattice covers the ellipse grown by a cell
            cell = max(cell, math.sqrt(math.pi * (self.a + cell) * (self.b + cell) / REROUTE_NODES))
        self.cell = math.ceil(cell / space.resolution) * space.resolution
        n = np.maximum(1, np.floor((hi[:2] - lo[:2]) / self.cell)).astype(np.int64)
        self.n = (int(n[0]), int(n[1]))
        # lattice cells whose centre lies within the ellipse, grown by a cell (edges reach a little out),
        # from those in its bounding box
        axis = (self.g[:2] - self.s[:2]) / max(focal, 1e-9)
        grown = np.array([self.a + self.cell, self.b + self.cell])
        half = np.sqrt((grown[0] * axis) ** 2 + (grown[1] * axis[::-1]) ** 2)
        centre = (self.s[:2] + self.g[:2]) / 2
        first = np.clip(np.floor((centre - half - self.lo2) / self.cell), 0, n).astype(np.int64)
        last = np.clip(np.ceil((centre + half - self.lo2) / self.cell), 0, n).astype(np.int64)
        ii, jj = np.meshgrid(np.arange(first[0], last[0]), np.arange(first[1], last[1]), indexing="ij")
        cells = np.column_stack([ii.ravel(), jj.ravel()])
        centres = self.lo2 + (cells + 0.5) * self.cell
        within = self._in_ellipse(centres, self.cell)
        self.cells, self.centres = cells[within], centres[within]

    def _in_ellipse(self, xy: FloatArray, grow: float) -> npt.NDArray[np.bool_]:
        """Within the ellipse with both semi-axes grown by ``grow``."""
        along, across = self._frame(xy)
        inside: npt.NDArray[np.bool_] = (along / (self.a + grow)) ** 2 + (across / (self.b + grow)) ** 2 <= 1.0
        return inside

    def _frame(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Coordinates along the start-goal axis and across it, from the ellipse's centre."""
        axis = self.g[:2] - self.s[:2]
        axis = axis / max(float(np.linalg.norm(axis)), 1e-9)
        rel = xy - (self.s[:2] + self.g[:2]) / 2
        return rel @ axis, rel @ np.array([-axis[1], axis[0]])

    def profile(self, xy: FloatArray, level: float) -> FloatArray:
        """Altitudes at ``xy``: the level, under the ramps out of the start and into the goal."""
        up = self.s[2] + REROUTE_SLOPE * np.linalg.norm(xy - self.s[:2], axis=1)
        down = self.g[2] + REROUTE_SLOPE * np.linalg.norm(xy - self.g[:2], axis=1)
        z: FloatArray = np.clip(np.minimum(np.minimum(up, down), level), self.floor, self.ceiling)
        return z

    def levels(self) -> list[float]:
        """The cruise levels to search: the lowest that is open (few roofs reach it), and the lowest
        about as open as the most open one (higher ones only add climb)."""
        first = math.floor(max(self.s[2], self.g[2]) / self.step) * self.step + self.step
        ladder = np.arange(first, self.ceiling, self.step)
        if not len(ladder):
            return []
        u = np.random.default_rng(0).uniform(-1.0, 1.0, (LEVEL_SAMPLES, 2))
        u = u[np.einsum("ij,ij->i", u, u) <= 1.0]  # uniform over the unit disc, then over the ellipse
        axis = (self.g[:2] - self.s[:2]) / max(float(np.linalg.norm(self.g[:2] - self.s[:2])), 1e-9)
        across = np.array([-axis[1], axis[0]])
        xy = (self.s[:2] + self.g[:2]) / 2 + np.outer(u[:, 0] * self.a, axis) + np.outer(u[:, 1] * self.b, across)
        blocked = np.array(
            [1.0 - self.space.is_free(np.column_stack([xy, np.full(len(xy), z)])).mean() for z in ladder]
        )
        chosen = {float(ladder[np.flatnonzero(blocked <= blocked.min() + REROUTE_NEAR_MIN)[0]])}
        if (blocked <= REROUTE_OPEN).any():
            chosen.add(float(ladder[np.flatnonzero(blocked <= REROUTE_OPEN)[0]]))
        return sorted(chosen)

    def route(self, level: float) -> FloatArray | None:
        """The shortest lattice route at this level (edges checked on the map), or None."""
        space = self.space
        nodes = np.column_stack([self.centres, self.profile(self.centres, level)])
        keep = space.is_free(nodes)
        nodes, cells = nodes[keep], self.cells[keep]
        index = np.full(self.n, -1, np.int64)
        index[cells[:, 0], cells[:, 1]] = np.arange(len(nodes))
        sources, targets = [], []
        for di, dj in _offsets(REROUTE_RADIUS):
            to = self._lookup(index, cells + np.array([di, dj]))
            sources.append(np.flatnonzero(to >= 0))
            targets.append(to[to >= 0])
        # the route's own points near its ends, joined along the route and to the lattice around them
        own = resampled(self.pts, self.cell)
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(own, axis=0), axis=1))])
        near_end = (along <= REROUTE_END_M) | (along >= along[-1] - REROUTE_END_M)
        ids = len(nodes) + np.arange(len(own))
        pair = near_end[:-1] & near_end[1:]
        sources.append(ids[:-1][pair])
        targets.append(ids[1:][pair])
        own_cells = np.floor((own[:, :2] - self.lo2) / self.cell).astype(np.int64)
        for di in range(-REROUTE_RADIUS, REROUTE_RADIUS + 1):
            for dj in range(-REROUTE_RADIUS, REROUTE_RADIUS + 1):
                to = self._lookup(index, own_cells + np.array([di, dj]))
                joined = (to >= 0) & near_end
                sources.append(ids[joined])
                targets.append(to[joined])
        every = np.vstack([nodes, own])
        a, b = np.concatenate(sources), np.concatenate(targets)
        free = space.segments_free(every[a], every[b])
        a, b = a[free], b[free]
        found = _shortest(every, a, b, int(ids[0]), int(ids[-1]))
        return None if found is None else every[found]

    def _lookup(self, index: IntArray, cells: IntArray) -> IntArray:
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < self.n[0]) & (cells[:, 1] >= 0) & (cells[:, 1] < self.n[1])
        out = np.full(len(cells), -1, np.int64)
        out[inside] = index[cells[inside, 0], cells[inside, 1]]
        return out


def _shortest(points: FloatArray, a: IntArray, b: IntArray, source: int, goal: int) -> list[int] | None:
    """A* over the undirected edges a[k]-b[k], weighted by their length; the node indices, or None."""
    both_a, both_b = np.concatenate([a, b]), np.concatenate([b, a])
    order = np.argsort(both_a, kind="stable")
    starts = np.zeros(len(points) + 1, np.int64)
    np.cumsum(np.bincount(both_a, minlength=len(points)), out=starts[1:])
    neighbour = both_b[order]
    weight = np.linalg.norm(points[both_a[order]] - points[neighbour], axis=1)
    h = np.linalg.norm(points - points[goal], axis=1).tolist()
    first, nb, w = starts.tolist(), neighbour.tolist(), weight.tolist()
    cost = [math.inf] * len(points)
    parent = list(range(len(points)))
    cost[source] = 0.0
    heap = [(h[source], source)]
    while heap:
        f, u = heapq.heappop(heap)
        cu = cost[u]
        if f > cu + h[u]:  # a stale entry: u was reached more cheaply since
            continue
        if u == goal:
            out = [u]
            while out[-1] != source:
                out.append(parent[out[-1]])
            return out[::-1]
        for k in range(first[u], first[u + 1]):
            v, c = nb[k], cu + w[k]
            if c < cost[v]:
                cost[v], parent[v] = c, u
                heapq.heappush(heap, (c + h[v], v))
    return None

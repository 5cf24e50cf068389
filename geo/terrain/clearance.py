"""Distance from points to the terrain solid: everything at or below a ``GroundGrid``'s bilinear surface.

A lower bound that is tight to a stated tolerance, by branch and bound over rectangles of the
ground, all points at once:

- The solid over a rectangle R lies in R x (-inf, highest ground over R] (the highest post of
  the cells R covers, or the highest of R's corners when R is inside one cell, both exact for
  a bilinear surface), so the distance to that box is a lower bound. Inside one cell the patch
  is also below its mean plane + |twist| / 4 (f = M + D (s - 1/2)(t - 1/2) on R's unit square),
  so the distance to that half-space is another; the larger of the two is used.
- Any surface point gives an upper bound: the one under R's point nearest the query and the
  one under the foot of the perpendicular on the mean plane.
- Rectangles whose lower bound is within ``tol`` of the query's best upper bound (or of
  ``reach``) are settled; the others are split in four, blocks of cells down to single cells,
  then cells down to dyadic sub-cells, until all are settled.

The search starts from the cells within min(height above the ground below, reach) of the
point horizontally: farther ground is farther than that. Beyond the posts the ground is the
clamped edge, as ``GroundGrid.at`` has it.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from geo.terrain.ground import GroundGrid

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
CLEARANCE_TOL = 0.02  # metres: the result is never above the true distance and at most this below it
FINEST = 2.0**-24  # cells: rectangles are not split below this (a safeguard; never reached in practice)


def terrain_clearance(
    points: npt.ArrayLike, ground: GroundGrid, reach: float, *, tol: float = CLEARANCE_TOL
) -> FloatArray:
    """A lower bound of each (x, y, z) point's distance to the terrain solid, capped at ``reach``.

    ``min(true, reach) - tol <= result <= min(true, reach)``: never above the true distance (nor
    above ``reach``), and at most ``tol`` below the smaller of the two. A point on or below the
    ground gives 0 (not a negative depth).
    """
    p = np.asarray(points, float).reshape(-1, 3)
    if not np.isfinite(p).all():
        raise ValueError("terrain clearance asked of non-finite points")
    if not (math.isfinite(reach) and reach > 0 and math.isfinite(tol) and tol > 0):
        raise ValueError("terrain clearance needs a finite reach > 0 and a tolerance > 0")
    out = np.zeros(len(p))
    depth = p[:, 2] - ground.at(p[:, 0], p[:, 1])
    idx = np.flatnonzero(depth > 0)
    if not len(idx):
        return out
    q = p[idx]
    s = ground.step
    u, v = (q[:, 0] - ground.x0) / s, (q[:, 1] - ground.y0) / s  # in cell units
    radius = np.minimum(depth[idx], reach)
    best = depth[idx].copy()  # the ground straight below is at this distance
    result = radius.copy()  # ground beyond ``radius`` horizontally is farther than min(depth, reach)
    pid, a, b, w = _first_blocks(u, v, radius / s)
    while len(pid):
        lower, upper = _bounds(ground, q, u, v, pid, a, b, w)
        np.minimum.at(best, pid, upper)
        settle = (lower >= np.minimum(best, reach)[pid] - tol) | (w <= FINEST)
        np.minimum.at(result, pid[settle], lower[settle])
        go = ~settle
        pid = np.repeat(pid[go], 4)
        a, b, w = np.repeat(a[go], 4), np.repeat(b[go], 4), np.repeat(w[go], 4) / 2
        a = a + np.tile([0.0, 1.0, 0.0, 1.0], len(w) // 4) * w
        b = b + np.tile([0.0, 0.0, 1.0, 1.0], len(w) // 4) * w
    out[idx] = np.minimum(result, reach)
    return out


def _first_blocks(u: FloatArray, v: FloatArray, r: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Aligned square blocks of 2**k cells covering each point's disk of radius r (cell units)."""
    size = float(2 ** max(0, math.ceil(math.log2(max(float(r.max()) / 2, 1.0)))))
    ia, ib = np.floor((u - r) / size).astype(np.int64), np.floor((u + r) / size).astype(np.int64)
    ja, jb = np.floor((v - r) / size).astype(np.int64), np.floor((v + r) / size).astype(np.int64)
    nx, ny = ib - ia + 1, jb - ja + 1
    count = nx * ny
    pid = np.repeat(np.arange(len(u)), count)
    k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    a = (ia[pid] + k // ny[pid]) * size
    b = (ja[pid] + k % ny[pid]) * size
    return pid, a.astype(float), b.astype(float), np.full(len(pid), size)


def _bounds(
    ground: GroundGrid,
    q: FloatArray,
    u: FloatArray,
    v: FloatArray,
    pid: IntArray,
    a: FloatArray,
    b: FloatArray,
    w: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Lower and upper bounds of the distance from point ``pid`` to the solid over each rectangle."""
    s, x0, y0 = ground.step, ground.x0, ground.y0
    pu, pv, pz = u[pid], v[pid], q[pid, 2]
    cu, cv = np.clip(pu, a, a + w), np.clip(pv, b, b + w)  # the rectangle's point nearest the query
    flat2 = ((pu - cu) ** 2 + (pv - cv) ** 2) * s * s
    near = ground.at(x0 + cu * s, y0 + cv * s)
    upper = np.sqrt(flat2 + np.maximum(pz - near, 0.0) ** 2)
    lower = np.empty(len(pid))

    big = w > 1.0
    if big.any():
        i0, j0 = a[big].astype(np.int64), b[big].astype(np.int64)
        span = w[big].astype(np.int64)
        top = ground.post_highest(i0, j0, i0 + span, j0 + span)
        lower[big] = np.sqrt(flat2[big] + np.maximum(pz[big] - top, 0.0) ** 2)

    small = ~big
    if small.any():
        sa, sb, sw = a[small], b[small], w[small]
        corners = ground.at(
            x0 + np.concatenate([sa, sa + sw, sa, sa + sw]) * s, y0 + np.concatenate([sb, sb, sb + sw, sb + sw]) * s
        ).reshape(4, -1)
        c00, c10, c01, c11 = corners
        box = np.sqrt(flat2[small] + np.maximum(pz[small] - corners.max(axis=0), 0.0) ** 2)
        half = sw * s / 2
        gx = (c10 - c00 + c11 - c01) / (4 * half)  # the mean plane's slope
        gy = (c01 - c00 + c11 - c10) / (4 * half)
        lid = corners.mean(axis=0) + np.abs(c00 - c10 - c01 + c11) / 4  # the patch is below this plane + twist/4
        ox, oy = (pu[small] - sa) * s - half, (pv[small] - sb) * s - half  # the query from the centre, metres
        dist, fx, fy = _under_plane(ox, oy, pz[small] - lid, gx, gy, half)
        lower[small] = np.maximum(box, dist)
        foot = ground.at(x0 + (sa * s + half + fx), y0 + (sb * s + half + fy))
        via_foot = np.sqrt((ox - fx) ** 2 + (oy - fy) ** 2 + np.maximum(pz[small] - foot, 0.0) ** 2)
        upper[small] = np.minimum(upper[small], via_foot)
    return lower, upper


def _under_plane(
    ox: FloatArray, oy: FloatArray, oz: FloatArray, gx: FloatArray, gy: FloatArray, half: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Distance from (ox, oy, oz) to {|x|, |y| <= half, z <= gx x + gy y}, and where below it the nearest point is.

    The squared distance F(x, y) = (x - ox)^2 + (y - oy)^2 + max(0, oz - gx x - gy y)^2 is convex
    and smooth: its minimum is the foot of the perpendicular on the plane (or the query itself
    when under the plane) if that lies in the square, else on one of the square's sides, where
    F is a convex function of one variable with a closed-form minimiser.
    """
    norm2 = 1.0 + gx * gx + gy * gy
    rise = oz - gx * ox - gy * oy  # height of the query above the plane
    lift = np.maximum(rise, 0.0) / norm2
    fx, fy = ox + lift * gx, oy + lift * gy
    inside = (np.abs(fx) <= half) & (np.abs(fy) <= half)
    best = np.where(inside, np.maximum(rise, 0.0) ** 2 / norm2, np.inf)
    bx, by = np.where(inside, fx, 0.0), np.where(inside, fy, 0.0)
    for sign in (-1.0, 1.0):
        edge = sign * half
        # side x = edge: y free; above the plane by h(y) = oz - gx edge - gy y
        h0 = oz - gx * edge
        ty = np.clip(oy + gy * np.maximum(h0 - gy * oy, 0.0) / (1.0 + gy * gy), -half, half)
        f = (edge - ox) ** 2 + (ty - oy) ** 2 + np.maximum(h0 - gy * ty, 0.0) ** 2
        won = f < best
        best, bx, by = np.where(won, f, best), np.where(won, edge, bx), np.where(won, ty, by)
        # side y = edge: x free
        h0 = oz - gy * edge
        tx = np.clip(ox + gx * np.maximum(h0 - gx * ox, 0.0) / (1.0 + gx * gx), -half, half)
        f = (tx - ox) ** 2 + (edge - oy) ** 2 + np.maximum(h0 - gx * tx, 0.0) ** 2
        won = f < best
        best, bx, by = np.where(won, f, best), np.where(won, tx, bx), np.where(won, edge, by)
    return np.sqrt(best), bx, by

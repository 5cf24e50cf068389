"""Where operational intents meet: two intents conflict when a volume of one and a volume of the
other overlap in the horizontal, in the altitude band and in time (ASTM F3548-21; all three as
closed sets, so volumes that only touch, one ending at the instant the next starts, conflict).

``IntentIndex`` holds the accepted intents for fast checks of a new one. Its index, and why:

- every volume is a row of flat numpy columns: its lon/lat bounding box, its altitude band, its
  time window in integer microseconds (exact: touching windows stay touching);
- one shapely ``STRtree`` over the rows' boxes in the plane (one horizontal axis, time). Missions
  over one city all share a few square kilometres, so a purely horizontal tree answers "nearly
  everything"; time is what tells them apart, and one horizontal axis keeps the selectivity when
  the flights are spread out instead. The axis is, at each rebuild, whichever of lon and lat is
  wider for the boxes' size. The other axis, the altitudes and the exact times then filter the
  tree's candidates in numpy, and only the survivors meet the exact geometry (shapely for two
  polygons, geodesic distances for circles);
- ``add`` appends rows (amortised O(1): the columns double); the tree covers the rows up to its
  last rebuild and the newer ones are scanned by vectorised comparisons; the tree is rebuilt,
  lazily at the next query, once those exceed an eighth of it (and MIN_TAIL). A rebuild costs
  O(n log n) every n / 8 additions: amortised O(log n) an addition, even when every addition
  follows a check, and the scan stays a few milliseconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from pyproj import Geod
from shapely.geometry import LineString, Point, Polygon

from missionplan.traffic.intents import Intent, IntentError, Volume4D

GEOD = Geod(ellps="WGS84")
EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
MIN_TAIL = 2048  # rows scanned without the tree before a rebuild is worth it

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Conflict:
    """Intents ``a`` and ``b`` conflict; ``volume_a`` and ``volume_b`` are the first pair that does
    (the smallest volume index of ``a``, then of ``b``)."""

    a: str
    b: str
    volume_a: int
    volume_b: int

    def __str__(self) -> str:
        return f"intent {self.a!r} (volume {self.volume_a}) conflicts with intent {self.b!r} (volume {self.volume_b})"


def volumes_conflict(u: Volume4D, v: Volume4D) -> bool:
    """Whether two volumes overlap in time, in the altitude band (closed intervals) and in the horizontal
    (shapely for two polygons; circles as circles, by geodesic distances)."""
    if u.end < v.start or v.end < u.start or u.upper_w84 < v.lower_w84 or v.upper_w84 < u.lower_w84:
        return False
    if u.circle is None and v.circle is None:
        return bool(u.outline.intersects(v.outline))
    if u.circle is not None and v.circle is not None:
        return bool(_circles_meet(np.array([u.circle]), np.array([v.circle]))[0])
    circle, other = (u.circle, v) if u.circle is not None else (v.circle, u)
    assert circle is not None
    return _circle_meets_polygon(circle, other.outline)


class IntentIndex:
    """Accepted intents, indexed in space and time so that checking one new intent against thousands is fast."""

    def __init__(self, intents: Iterable[Intent] = ()) -> None:
        self._intents: list[Intent] = []
        self._slots: dict[str, int] = {}  # id -> slot, of the intents still indexed
        self._alive = _Growing(np.bool_, ())
        self._rows = _Rows()
        self._tree: shapely.STRtree | None = None
        self._built = 0  # rows the tree covers
        self._axis = 0  # the horizontal axis in the tree: 0 lon, 1 lat
        for intent in intents:
            self.add(intent)

    def add(self, intent: Intent) -> None:
        """Index an intent (its id must be new)."""
        if intent.id in self._slots:
            raise IntentError(f"intent {intent.id!r} is already indexed; ids must be unique")
        slot = len(self._intents)
        self._intents.append(intent)
        self._slots[intent.id] = slot
        self._alive.append(np.array([True]))
        self._rows.append(intent.volumes, slot, prepare=True)

    def remove(self, id: str) -> None:
        """Take an intent out (e.g. pre-empted by a higher priority); its rows stay, marked dead."""
        slot = self._slots.pop(id)
        self._alive.data[slot] = False

    def __len__(self) -> int:
        return len(self._slots)

    def __contains__(self, id: object) -> bool:
        return id in self._slots

    def conflicts(self, intent: Intent) -> list[Conflict]:
        """Every indexed intent (but one with ``intent``'s id) that ``intent`` conflicts with, once
        each, in the order they were added."""
        query = _Rows()
        query.append(intent.volumes, -1, prepare=False)
        rows, alive, me = self._rows, self._alive.data, self._slots.get(intent.id, -1)

        def wanted(qi: IntArray, ri: IntArray) -> npt.NDArray[np.bool_]:
            owner = rows.owner.data[ri]
            ok: npt.NDArray[np.bool_] = alive[owner] & (owner != me)
            return ok

        qi, ri = self._matches(query, wanted)
        qi, ri = _first_hits(query, qi, rows, ri, rows.owner.data[ri])
        return [
            Conflict(intent.id, self._intents[o].id, int(u), int(v))
            for o, u, v in zip(rows.owner.data[ri], query.vol.data[qi], rows.vol.data[ri], strict=True)
        ]

    def _refresh(self, force: bool = False) -> None:
        n, built = self._rows.n, self._built
        if n == built or not (force or n - built > max(MIN_TAIL, built // 8)):
            return
        box = self._rows.box.data[:n]
        size = np.maximum(np.median(box[:, 2:] - box[:, :2], axis=0), 1e-9)
        spread = (box[:, 2:].max(axis=0) - box[:, :2].min(axis=0)) / size
        self._axis = int(np.argmax(spread))
        self._tree = shapely.STRtree(self._plane_boxes(self._rows, slice(0, n)))
        self._built = n

    def _plane_boxes(self, rows: _Rows, which: slice) -> npt.NDArray[Any]:
        """The rows' boxes in the tree's plane: (the horizontal axis, time as float microseconds, exact below 2**53)."""
        box, time = rows.box.data[which], rows.time.data[which].astype(float)
        boxes: npt.NDArray[Any] = shapely.box(box[:, self._axis], time[:, 0], box[:, self._axis + 2], time[:, 1])
        return boxes

    def _matches(
        self, query: _Rows, wanted: Callable[[IntArray, IntArray], npt.NDArray[np.bool_]], force: bool = False
    ) -> tuple[IntArray, IntArray]:
        """(query row, indexed row) pairs that ``wanted`` keeps whose boxes, altitude bands and time
        windows all overlap (closed intervals)."""
        self._refresh(force)
        rows, n, built = self._rows, self._rows.n, self._built
        parts: list[tuple[IntArray, IntArray]] = []
        if self._tree is not None and built and query.n:
            qi, ri = self._tree.query(self._plane_boxes(query, slice(0, query.n))).astype(np.int64)
            # the tree's envelopes already overlap (inclusively) in its axis and in time, exactly
            keep = wanted(qi, ri)
            qi, ri = qi[keep], ri[keep]
            other = 1 - self._axis
            for lo, hi in ((query.box, rows.box), (query.alt, rows.alt)):
                j, k = (other, other + 2) if lo is query.box else (0, 1)
                keep = (lo.data[qi, j] <= hi.data[ri, k]) & (hi.data[ri, j] <= lo.data[qi, k])
                qi, ri = qi[keep], ri[keep]
            parts.append((qi, ri))
        step = max(1, 1_000_000 // max(1, n - built))  # query rows a chunk: a bounded (chunk, tail) mask
        for at in range(0, query.n if n > built else 0, step):
            # the rows added since the rebuild: all compared at once, without gathering
            mask = np.ones((min(step, query.n - at), n - built), bool)
            for qa, ra, width in ((query.time, rows.time, 2), (query.alt, rows.alt, 2), (query.box, rows.box, 4)):
                q, r, half = qa.data[at : at + step], ra.data[built:n], width // 2
                for d in range(half):
                    mask &= (q[:, None, d] <= r[None, :, d + half]) & (r[None, :, d] <= q[:, None, d + half])
            qi, rj = np.nonzero(mask)
            qi, ri = qi.astype(np.int64) + at, rj.astype(np.int64) + built
            keep = wanted(qi, ri)
            parts.append((qi[keep], ri[keep]))
        if not parts:
            return np.empty(0, np.int64), np.empty(0, np.int64)
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def conflicting_pairs(intents: Sequence[Intent]) -> list[Conflict]:
    """Every conflicting pair of ``intents`` (ids unique), through one index: (a, b) in the order
    given, a before b, each pair once."""
    index = IntentIndex(intents)
    rows = index._rows
    owner = rows.owner.data

    def wanted(qi: IntArray, ri: IntArray) -> npt.NDArray[np.bool_]:
        ok: npt.NDArray[np.bool_] = owner[qi] < owner[ri]  # each pair once, and not an intent with itself
        return ok

    qi, ri = index._matches(rows, wanted, force=True)
    qi, ri = _first_hits(rows, qi, rows, ri, owner[qi] * max(1, len(intents)) + owner[ri])
    ids = [i.id for i in intents]
    return [
        Conflict(ids[a], ids[b], int(u), int(v))
        for a, b, u, v in zip(owner[qi], owner[ri], rows.vol.data[qi], rows.vol.data[ri], strict=True)
    ]


def _first_hits(q: _Rows, qi: IntArray, r: _Rows, ri: IntArray, group: IntArray) -> tuple[IntArray, IntArray]:
    """Of candidate pairs grouped (by intent pair), each group's first pair that truly meets (the
    smallest query volume, then indexed volume), groups in ascending order. Two rounds: every
    group's first candidate, then all candidates of the groups it did not settle, so that busy
    pairs of intents (tens of overlapping legs) cost one exact test, not all of them."""
    order = np.lexsort((r.vol.data[ri], q.vol.data[qi], group))
    qi, ri, group = qi[order], ri[order], group[order]
    if not len(group):
        return qi, ri
    head = np.r_[True, group[1:] != group[:-1]]
    settled = np.zeros(len(group), bool)
    settled[head] = _exact(q, qi[head], r, ri[head])
    done = np.isin(group, group[settled])
    rest = ~done & ~head
    hit = settled.copy()
    hit[rest] = _exact(q, qi[rest], r, ri[rest])
    qi, ri, group = qi[hit], ri[hit], group[hit]
    first = np.r_[True, group[1:] != group[:-1]] if len(group) else np.zeros(0, bool)
    return qi[first], ri[first]


class _Growing:
    """A numpy array that grows by doubling: appending is amortised O(1)."""

    def __init__(self, dtype: Any, tail: tuple[int, ...]) -> None:
        self.buffer = np.empty((16, *tail), dtype)
        self.n = 0

    @property
    def data(self) -> npt.NDArray[Any]:
        return self.buffer[: self.n]

    def append(self, values: npt.NDArray[Any]) -> None:
        if self.n + len(values) > len(self.buffer):
            bigger = np.empty(
                (max(2 * len(self.buffer), self.n + len(values)), *self.buffer.shape[1:]), self.buffer.dtype
            )
            bigger[: self.n] = self.buffer[: self.n]
            self.buffer = bigger
        self.buffer[self.n : self.n + len(values)] = values
        self.n += len(values)


class _Rows:
    """Volumes as columns: lon/lat box, altitude band, time window (microseconds), circle
    (lon, lat, radius; NaN for a polygon), outline, owner's slot, index in its intent."""

    def __init__(self) -> None:
        self.box = _Growing(np.float64, (4,))
        self.alt = _Growing(np.float64, (2,))
        self.time = _Growing(np.int64, (2,))
        self.circle = _Growing(np.float64, (3,))
        self.geom = _Growing(object, ())
        self.owner = _Growing(np.int64, ())
        self.vol = _Growing(np.int64, ())

    @property
    def n(self) -> int:
        return self.owner.n

    def append(self, volumes: Sequence[Volume4D], owner: int, prepare: bool) -> None:
        k = len(volumes)
        outlines = np.array([v.outline for v in volumes], dtype=object)
        if prepare:  # indexed outlines meet many queries: GEOS's prepared geometries answer those faster
            shapely.prepare(outlines)
        self.box.append(shapely.bounds(outlines))
        self.alt.append(np.array([[v.lower_w84, v.upper_w84] for v in volumes]))
        self.time.append(np.array([[_micros(v.start), _micros(v.end)] for v in volumes], np.int64))
        self.circle.append(np.array([v.circle if v.circle is not None else (math.nan,) * 3 for v in volumes]))
        self.geom.append(outlines)
        self.owner.append(np.full(k, owner, np.int64))
        self.vol.append(np.arange(k, dtype=np.int64))


def _micros(moment: datetime) -> int:
    return (moment - EPOCH) // timedelta(microseconds=1)


def _exact(q: _Rows, qi: IntArray, r: _Rows, ri: IntArray) -> npt.NDArray[np.bool_]:
    """Whether each (q row, r row) pair's outlines meet: circles as circles."""
    hit = np.zeros(len(qi), bool)
    qc, rc = ~np.isnan(q.circle.data[qi, 2]), ~np.isnan(r.circle.data[ri, 2])
    flat = ~qc & ~rc
    # the indexed (prepared) geometry first: shapely uses the first argument's preparation
    hit[flat] = shapely.intersects(r.geom.data[ri[flat]], q.geom.data[qi[flat]])
    both = qc & rc
    hit[both] = _circles_meet(q.circle.data[qi[both]], r.circle.data[ri[both]])
    for k in np.flatnonzero(qc ^ rc):
        if qc[k]:
            hit[k] = _circle_meets_polygon(tuple(q.circle.data[qi[k]]), r.geom.data[ri[k]])
        else:
            hit[k] = _circle_meets_polygon(tuple(r.circle.data[ri[k]]), q.geom.data[qi[k]])
    return hit


def _circles_meet(a: FloatArray, b: FloatArray) -> npt.NDArray[np.bool_]:
    """Circles (lon, lat, radius) rows meet: the centres' geodesic distance is at most the radii's sum."""
    if not len(a):
        return np.zeros(0, bool)
    _, _, distance = GEOD.inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    return np.asarray(distance) <= a[:, 2] + b[:, 2]


def _circle_meets_polygon(circle: tuple[float, ...], polygon: Polygon) -> bool:
    """The polygon holds the centre, or its boundary comes within the radius. The boundary is taken
    in the azimuthal equidistant plane around the centre (geodesic distance and azimuth to each
    vertex, as pyproj's aeqd but without building a transformer), where distances from the centre
    are exact."""
    lon, lat, radius = circle
    if polygon.intersects(Point(lon, lat)):
        return True
    ring = np.asarray(polygon.exterior.coords)
    azimuth, _, distance = GEOD.inv(np.full(len(ring), lon), np.full(len(ring), lat), ring[:, 0], ring[:, 1])
    az = np.radians(np.asarray(azimuth))
    boundary = LineString(np.column_stack([distance * np.sin(az), distance * np.cos(az)]))
    return bool(boundary.distance(Point(0.0, 0.0)) <= radius)


__all__ = ["Conflict", "IntentIndex", "conflicting_pairs", "volumes_conflict"]

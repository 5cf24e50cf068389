"""Where intents meet (traffic.conflicts): the index against a brute-force oracle of its own.

The oracle shares no code with the index: every pair of volumes of every pair of intents, closed
intervals in altitude and time, shapely ``intersects`` for two polygons, and for circles the
distance in pyproj's azimuthal equidistant projection around the circle's centre (tests.helpers
.points_en: distances from the centre are exact there). Closed intervals throughout: volumes that
only touch (one ends at the instant the other starts, one's ceiling is the other's floor, the
outlines share an edge) conflict.
"""

from __future__ import annotations

import itertools
import math
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
from pyproj import Geod
from shapely.geometry import MultiPoint, Point, Polygon

from missionplan.traffic import conflicts as conflicts_module
from missionplan.traffic.conflicts import Conflict, IntentIndex, conflicting_pairs, volumes_conflict
from missionplan.traffic.intents import Intent, IntentError, Volume4D
from tests.helpers import points_en

GEOD = Geod(ellps="WGS84")
LAT0, LON0 = 47.3754, 8.5395
T0 = datetime(2026, 5, 1, 10, tzinfo=UTC)
AMBIGUOUS_M = 1e-3  # the oracle refuses a circle this close to touching: the data must decide clearly


def at(east: float, north: float) -> tuple[float, float]:
    """lon, lat of a point east/north of the origin (geodesic offsets: an approximation is fine here)."""
    lon, lat, _ = GEOD.fwd(LON0, LAT0, math.degrees(math.atan2(east, north)), math.hypot(east, north))
    return float(lon), float(lat)


def random_intents(rng: np.random.Generator, n: int) -> list[Intent]:
    """Over 300 m square and two minutes, integer altitudes and seconds: many meet, many touch."""
    intents = []
    for i in range(n):
        volumes = []
        for _ in range(int(rng.integers(1, 6))):
            lower = float(rng.integers(400, 440))
            upper = lower + float(rng.integers(0, 15))
            start = T0 + timedelta(seconds=int(rng.integers(0, 120)))
            end = start + timedelta(seconds=int(rng.integers(0, 30)))
            if rng.random() < 0.25:
                lon, lat = at(*rng.uniform(-150, 150, 2))
                volumes.append(Volume4D.circular(lon, lat, float(rng.uniform(5, 40)), lower, upper, start, end))
            else:
                centre = rng.uniform(-150, 150, 2)
                corners = [at(*(centre + rng.normal(0, 25, 2))) for _ in range(int(rng.integers(3, 8)))]
                hull = MultiPoint(corners).convex_hull
                if not isinstance(hull, Polygon):
                    continue
                volumes.append(Volume4D(hull, lower, upper, start, end))
        if volumes:
            intents.append(Intent(f"i{i}", tuple(volumes)))
    return intents


def circle_distance(circle: tuple[float, float, float], other: Volume4D) -> float:
    """Metres from the circle's centre to the other volume's outline (0 inside), minus the radii."""
    lon, lat, radius = circle
    if other.circle is not None:
        en = points_en([other.circle[1]], [other.circle[0]], lat, lon)[0]
        return float(math.hypot(*en)) - radius - other.circle[2]
    ring = np.asarray(other.outline.exterior.coords)
    return float(Polygon(points_en(ring[:, 1], ring[:, 0], lat, lon)).distance(Point(0.0, 0.0))) - radius


def oracle_meets(u: Volume4D, v: Volume4D) -> bool:
    if u.end < v.start or v.end < u.start or u.upper_w84 < v.lower_w84 or v.upper_w84 < u.lower_w84:
        return False
    if u.circle is None and v.circle is None:
        return bool(u.outline.intersects(v.outline))
    gap = circle_distance(u.circle, v) if u.circle is not None else circle_distance(v.circle, u)  # type: ignore[arg-type]
    assert abs(gap) > AMBIGUOUS_M, "the random data put a circle within a millimetre of touching"
    return gap <= 0


class Oracle:
    """Every pair of volumes of different intents, brute force; each circle's pairs are taken
    together, so that its projection is built once (points_en caches a few)."""

    def __init__(self, intents: list[Intent]) -> None:
        self.intents = intents
        rows = [(k, i) for k, intent in enumerate(intents) for i in range(len(intent.volumes))]
        self.row = {r: n for n, r in enumerate(rows)}
        vols = [intents[k].volumes[i] for k, i in rows]
        self.meets = np.zeros((len(rows), len(rows)), bool)
        for p, q in itertools.permutations(range(len(rows)), 2):
            if rows[p][0] == rows[q][0]:
                continue
            u, v = vols[p], vols[q]
            mine = u.circle is not None and (v.circle is None or p < q)  # the pair is p's to decide
            if mine or (u.circle is None and v.circle is None and p < q):
                self.meets[p, q] = self.meets[q, p] = oracle_meets(u, v)

    def first_pair(self, x: int, y: int) -> tuple[int, int] | None:
        """The first (x's volume, then y's) pair of intents x and y that meets."""
        pairs = itertools.product(range(len(self.intents[x].volumes)), range(len(self.intents[y].volumes)))
        return next(((i, j) for i, j in pairs if self.meets[self.row[(x, i)], self.row[(y, j)]]), None)

    def conflicts(self) -> list[Conflict]:
        found = []
        for x, y in itertools.combinations(range(len(self.intents)), 2):
            first = self.first_pair(x, y)
            if first is not None:
                found.append(Conflict(self.intents[x].id, self.intents[y].id, *first))
        return found


@pytest.fixture(scope="module")
def crowd() -> list[Intent]:
    return random_intents(np.random.default_rng(20260501), 70)


@pytest.fixture(scope="module")
def oracle(crowd: list[Intent]) -> Oracle:
    return Oracle(crowd)


def test_all_pairs_match_the_oracle(crowd: list[Intent], oracle: Oracle) -> None:
    expected = oracle.conflicts()
    assert 50 < len(expected) < len(crowd) * (len(crowd) - 1) // 2  # a crowd: many pairs meet, not all
    assert sum(v.circle is not None for i in crowd for v in i.volumes) > 20
    assert conflicting_pairs(crowd) == expected


@pytest.mark.parametrize("min_tail", [conflicts_module.MIN_TAIL, 0, 7])
def test_index_matches_the_oracle(
    crowd: list[Intent], oracle: Oracle, min_tail: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every intent against the others, the index grown one by one with checks between, so the
    tree is rebuilt often (small ``MIN_TAIL``) or never (the default, for this few). The first
    pair is the new intent's smallest volume index, then the indexed one's."""
    monkeypatch.setattr(conflicts_module, "MIN_TAIL", min_tail)
    index = IntentIndex()
    for k, intent in enumerate(crowd):
        want = [(crowd[y].id, *pair) for y in range(k) if (pair := oracle.first_pair(k, y)) is not None]
        found = index.conflicts(intent)
        assert [(c.b, c.volume_a, c.volume_b) for c in found] == want
        assert all(c.a == intent.id for c in found)
        index.add(intent)
        assert len(index) == k + 1
    for k, intent in enumerate(crowd):  # again once all are in: itself (by id) is left out
        want = [(crowd[y].id, *pair) for y in range(len(crowd)) if y != k and (pair := oracle.first_pair(k, y))]
        assert [(c.b, c.volume_a, c.volume_b) for c in index.conflicts(intent)] == want


def test_volumes_conflict_matches_the_oracle(crowd: list[Intent]) -> None:
    volumes = [v for i in crowd[:30] for v in i.volumes]
    for u, v in itertools.combinations(volumes, 2):
        assert volumes_conflict(u, v) == oracle_meets(u, v)


def square(east: float, north: float, side: float, lower: float, upper: float, start: float, end: float) -> Volume4D:
    corners = [at(east, north), at(east + side, north), at(east + side, north + side), at(east, north + side)]
    return Volume4D(Polygon(corners), lower, upper, T0 + timedelta(seconds=start), T0 + timedelta(seconds=end))


def test_touching_in_time_conflicts_closed_intervals() -> None:
    """One volume ends at the instant the other starts: closed intervals, so they conflict; a
    microsecond apart, they do not."""
    a = square(0, 0, 50, 400, 450, 0, 60)
    b = square(10, 10, 50, 400, 450, 60, 90)
    assert volumes_conflict(a, b) and volumes_conflict(b, a)
    late = Volume4D(b.outline, 400, 450, a.end + timedelta(microseconds=1), b.end)
    assert not volumes_conflict(a, late)
    pairs = conflicting_pairs([Intent("a", (a,)), Intent("b", (b,)), Intent("c", (late,))])
    assert pairs == [Conflict("a", "b", 0, 0), Conflict("b", "c", 0, 0)]  # c overlaps b, not a


def test_disjoint_in_altitude_only() -> None:
    a = square(0, 0, 50, 400, 450, 0, 60)
    assert not volumes_conflict(a, square(0, 0, 50, 450.01, 500, 0, 60))
    assert volumes_conflict(a, square(0, 0, 50, 450, 500, 0, 60))  # ceiling = floor: touching conflicts
    index = IntentIndex([Intent("low", (a,))])
    assert index.conflicts(Intent("high", (square(0, 0, 50, 451, 500, 0, 60),))) == []


def test_disjoint_in_time_only() -> None:
    a = square(0, 0, 50, 400, 450, 0, 60)
    b = square(0, 0, 50, 400, 450, 61, 120)
    assert not volumes_conflict(a, b)
    assert IntentIndex([Intent("a", (a,))]).conflicts(Intent("b", (b,))) == []


def test_disjoint_in_the_horizontal_only() -> None:
    a = square(0, 0, 50, 400, 450, 0, 60)
    assert not volumes_conflict(a, square(50.01, 0, 50, 400, 450, 0, 60))
    assert volumes_conflict(
        a, Volume4D(Polygon([(x, y) for x, y in a.outline.exterior.coords][::-1]), 0, 500, a.start, a.end)
    )


def test_circle_against_polygon_and_circle_as_circles() -> None:
    """A square whose nearest edge is 30 m east of the centre; circles are circles, not polygons."""
    east_edge = Volume4D(
        Polygon([at(30, -10), at(50, -10), at(50, 10), at(30, 10)]), 400, 450, T0, T0 + timedelta(seconds=60)
    )
    lon, lat = at(0, 0)
    near = Volume4D.circular(lon, lat, 30.05, 400, 450, T0, T0 + timedelta(seconds=60))
    short = Volume4D.circular(lon, lat, 29.99, 400, 450, T0, T0 + timedelta(seconds=60))
    assert volumes_conflict(near, east_edge) and volumes_conflict(east_edge, near)
    assert short.outline.intersects(east_edge.outline)  # the polygon drawn around it reaches the square ...
    assert not volumes_conflict(short, east_edge)  # ... the circle (1 cm short) does not
    inside = Volume4D.circular(*at(40, 0), 2.0, 400, 450, T0, T0 + timedelta(seconds=60))
    assert volumes_conflict(inside, east_edge)  # wholly inside the square
    lon2, lat2, _ = GEOD.fwd(lon, lat, 90.0, 100.0)
    assert volumes_conflict(near, Volume4D.circular(lon2, lat2, 70.0, 400, 450, T0, T0))  # 30.05 + 70 > 100
    assert not volumes_conflict(near, Volume4D.circular(lon2, lat2, 69.9, 400, 450, T0, T0))
    far = Volume4D.circular(*at(-200, 0), 50.0, 400, 450, T0, T0 + timedelta(seconds=60))
    index = IntentIndex([Intent("square", (east_edge,)), Intent("far", (far,))])
    assert index.conflicts(Intent("c", (near,))) == [Conflict("c", "square", 0, 0)]


def test_each_conflicting_intent_once_its_first_pair() -> None:
    legs = tuple(square(20 * k, 0, 30, 400, 450, 10 * k, 10 * k + 15) for k in range(5))
    other = Intent("other", legs)
    mine = Intent("mine", (square(500, 500, 10, 400, 450, 0, 100), *legs[2:]))
    index = IntentIndex([other, Intent("elsewhere", (square(900, 900, 10, 400, 450, 0, 100),))])
    found = index.conflicts(mine)
    assert found == [Conflict("mine", "other", 1, 1)]  # legs[2:] meet legs[1..4]: the first pair, once
    assert str(found[0]) == "intent 'mine' (volume 1) conflicts with intent 'other' (volume 1)"
    assert index.conflicts(other) == []  # not with itself, by id
    index.remove("other")
    assert index.conflicts(mine) == [] and len(index) == 1 and "other" not in index
    with pytest.raises(IntentError, match="already indexed"):
        index.add(Intent("elsewhere", legs))

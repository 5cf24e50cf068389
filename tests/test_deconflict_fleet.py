"""``missionplan batch --deconflict`` then ``missionplan fly-batch``: a seeded batch of random missions
across the example city's middle, all departing within a minute, conflicting as asked, deconflicted
to 0 conflicting pairs and flown together on emulators keeping the buffers' promise.

Two independent oracles, sharing no code with ``traffic.conflicts`` nor ``workflow.fleet``:

- intents: OUT/intents/ID.json read as plain JSON (``tests.test_deconflict.oracle_volumes``), every
  pair of volumes tested by closed intervals of time (integer microseconds) and altitude, the
  bounding boxes in numpy, then shapely's exact ``intersects`` (``intent_pairs``; it agrees with
  ``tests.test_deconflict.pairs_in_conflict`` and scales to a thousand missions);
- tracks: OUT/tracks/ID.csv projected with pyproj (``tests.helpers.points_en``), interpolated onto
  one time grid, at the instants both vehicles are airborne (``separations``).

The promise the buffers make: each leg's track is reserved buffered laterally by L (the corridor's
width, ``params.clearance_needed`` + 5 m) and vertically by V (``params.clearance_needed``), and
deconflicted volumes are disjoint. A vehicle strays at most s horizontally and s_v vertically from
its planned track (the plan's tracking margin), so a vehicle's position lies at least L - s inside
its volume's edge, V - s_v inside its band: two vehicles in disjoint volumes at one instant are
then at least 2 (L - s) apart horizontally or 2 (V - s_v) vertically.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import shapely

from tests.helpers import cli, points_en
from tests.test_deconflict import oracle_volumes, pairs_in_conflict

ROOT = Path(__file__).resolve().parents[1]
CITY = ROOT / "examples" / "city.geojson"
DEPART = "2027-03-01T10:00:00Z"
SEED = 3
MISSIONS = 8
WINDOW_S = 60.0  # every mission departs within this of DEPART
SPEEDUP = 10.0
AIRBORNE_M = 1.0  # above home: airborne
GRID_S = 0.05  # the track oracle's time step, batch seconds
# the buffers (missionplan/traffic/intents.py::intent_of with the default PlanParams) and the strays
CLEARANCE_M = 1.0 + 1.5  # safety_distance + tracking_margin: params.clearance_needed
LATERAL_M = CLEARANCE_M + 5.0  # L: safety.fence.default_width
VERTICAL_M = CLEARANCE_M  # V
STRAY_M, STRAY_V_M = 1.5, 1.0  # s, s_v: the plan's tracking margin, horizontally and vertically
EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Promise:
    """Two vehicles airborne at one instant are ``horizontal_m`` apart horizontally or ``vertical_m`` vertically."""

    horizontal_m: float
    vertical_m: float

    @classmethod
    def of(
        cls,
        lateral: float = LATERAL_M,
        vertical: float = VERTICAL_M,
        stray: float = STRAY_M,
        stray_v: float = STRAY_V_M,
    ) -> Promise:
        return cls(2 * (lateral - stray), 2 * (vertical - stray_v))


PROMISE = Promise.of()


# ---- the intents oracle ------------------------------------------------------------------------------


def _micros(moment: datetime) -> int:
    return (moment - EPOCH) // timedelta(microseconds=1)


def intent_pairs(files: Mapping[str, Path], chunk: int = 2048) -> set[tuple[str, str]]:
    """The pairs (a < b) of intents with two volumes that meet: closed time windows and altitude bands,
    and the outlines (shapely's ``intersects``, after a bounding-box test in numpy)."""
    owners: list[str] = []
    outlines: list[shapely.Polygon] = []
    rows: list[tuple[float, float, float, float, float, float, int, int]] = []
    for ident in sorted(files):
        for outline, lo, hi, start, end in oracle_volumes(files[ident]):
            owners.append(ident)
            outlines.append(outline)
            rows.append((*outline.bounds, lo, hi, _micros(start), _micros(end)))
    if not rows:
        return set()
    box = np.array([r[:6] for r in rows], float)  # minx, miny, maxx, maxy, lower, upper
    times = np.array([r[6:] for r in rows], np.int64)
    owner = np.unique(np.array(owners), return_inverse=True)[1]
    found: set[tuple[str, str]] = set()
    for i0 in range(0, len(rows), chunk):
        i = slice(i0, i0 + chunk)
        meet = (times[i, None, 0] <= times[None, :, 1]) & (times[None, :, 0] <= times[i, None, 1])
        meet &= (box[i, None, 4] <= box[None, :, 5]) & (box[None, :, 4] <= box[i, None, 5])
        meet &= (box[i, None, 0] <= box[None, :, 2]) & (box[None, :, 0] <= box[i, None, 2])
        meet &= (box[i, None, 1] <= box[None, :, 3]) & (box[None, :, 1] <= box[i, None, 3])
        meet &= owner[i, None] < owner[None, :]  # other intents, each pair once
        for a, b in zip(*np.nonzero(meet), strict=True):
            pair = (owners[i0 + a], owners[b])
            if pair not in found and outlines[i0 + a].intersects(outlines[b]):
                found.add(pair)
    return found


def intent_files(out: Path) -> dict[str, Path]:
    """The intents of the missions results.jsonl says were planned (a refused one has none)."""
    planned = [d["id"] for d in results(out) if "error" not in d]
    return {i: out / "intents" / f"{i}.json" for i in planned}


def results(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines() if line.strip()]


# ---- the tracks oracle -------------------------------------------------------------------------------


@dataclass(frozen=True)
class PairSeparation:
    """Two vehicles' smallest distances over the instants both were airborne, and the promise's breaches."""

    a: str
    b: str
    horizontal_m: float
    vertical_m: float
    three_d_m: float
    breaches: int  # grid instants where neither the horizontal nor the vertical promise holds
    worst_t: float  # batch seconds of the smallest horizontal distance among the instants within the vertical promise


def read_track(path: Path) -> FloatArray:
    """(t_s, lat, lon, alt_rel_m, alt_amsl_m) rows of a track CSV."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    keys = ("t_s", "lat", "lon", "alt_rel_m", "alt_amsl_m")
    return np.array([[float(r[k]) for k in keys] for r in rows], float).reshape(-1, 5)


def tracks(out: Path, ids: Iterable[str]) -> dict[str, FloatArray]:
    return {i: read_track(out / "tracks" / f"{i}.csv") for i in ids}


def _airborne_enu(track: FloatArray, lat0: float, lon0: float) -> FloatArray | None:
    """(t, east, north, AMSL) from the first airborne sample to the last, times increasing."""
    up = np.flatnonzero(track[:, 3] > AIRBORNE_M)
    if len(up) == 0:
        return None
    rows = track[up[0] : up[-1] + 1]
    _, first = np.unique(rows[:, 0], return_index=True)
    rows = rows[np.sort(first)]
    return np.column_stack([rows[:, 0], points_en(rows[:, 1], rows[:, 2], lat0, lon0), rows[:, 4]])


def separations(
    flown: Mapping[str, FloatArray], promise: Promise = PROMISE, grid_s: float = GRID_S
) -> list[PairSeparation]:
    """Every pair of vehicles airborne together at some instant, on one time grid of ``grid_s``."""
    if not flown:
        return []
    origin = next(iter(flown.values()))
    lat0, lon0 = float(np.median(origin[:, 1])), float(np.median(origin[:, 2]))
    enu = {k: _airborne_enu(t, lat0, lon0) for k, t in flown.items()}
    found = []
    for a, b in itertools.combinations(sorted(enu), 2):
        ta, tb = enu[a], enu[b]
        if ta is None or tb is None:
            continue
        lo, hi = max(ta[0, 0], tb[0, 0]), min(ta[-1, 0], tb[-1, 0])
        if lo > hi:
            continue
        grid = np.arange(math.ceil(lo / grid_s) * grid_s, hi + 1e-9, grid_s)
        grid = np.unique(np.concatenate([[lo, hi], grid[(grid >= lo) & (grid <= hi)]]))
        pa = np.column_stack([np.interp(grid, ta[:, 0], ta[:, k]) for k in (1, 2, 3)])
        pb = np.column_stack([np.interp(grid, tb[:, 0], tb[:, k]) for k in (1, 2, 3)])
        d = pa - pb
        horizontal, vertical = np.hypot(d[:, 0], d[:, 1]), np.abs(d[:, 2])
        near = vertical < promise.vertical_m
        breach = near & (horizontal < promise.horizontal_m)
        worst = float(grid[near][np.argmin(horizontal[near])]) if near.any() else math.nan
        found.append(
            PairSeparation(
                a,
                b,
                float(horizontal.min()),
                float(vertical.min()),
                float(np.hypot(horizontal, vertical).min()),
                int(breach.sum()),
                worst,
            )
        )
    return found


def breaching(pairs: Sequence[PairSeparation]) -> list[PairSeparation]:
    return [p for p in pairs if p.breaches]


# ---- the batch ---------------------------------------------------------------------------------------


def street_points(city: Path, spacing: float = 6.0, free_m: float = 6.0) -> tuple[FloatArray, float, float]:
    """Points of a grid over the city at least ``free_m`` from every footprint (pyproj east/north of the
    bbox's centre, read as plain GeoJSON), and that centre (lat, lon)."""
    doc = json.loads(city.read_text())
    polygons = [shapely.geometry.shape(f["geometry"]) for f in doc["features"] if f["geometry"]["type"] == "Polygon"]
    x0, y0, x1, y1 = shapely.GeometryCollection(polygons).bounds
    lat0, lon0 = (y0 + y1) / 2, (x0 + x1) / 2
    footprints = []
    for p in polygons:
        ring = np.asarray(p.exterior.coords)
        footprints.append(shapely.Polygon(points_en(ring[:, 1], ring[:, 0], lat0, lon0)))
    (e0, n0), (e1, n1) = points_en([y0, y1], [x0, x1], lat0, lon0)
    grid = np.array([(e, n) for e in np.arange(e0, e1, spacing) for n in np.arange(n0, n1, spacing)])
    tree = shapely.STRtree(footprints)
    near = tree.query(shapely.points(grid), predicate="dwithin", distance=free_m)
    free = np.ones(len(grid), bool)
    free[near[0]] = False
    return grid[free], lat0, lon0


def crossing_rows(seed: int = SEED, n: int = MISSIONS) -> list[dict[str, Any]]:
    """``n`` missions from one side of the city's middle to the other (random bearing, 45-80 m out,
    snapped to street points), 10-13 m up, departing at random within WINDOW_S of DEPART."""
    from pyproj import Proj

    free, lat0, lon0 = street_points(CITY)
    aeqd = Proj(proj="aeqd", lat_0=lat0, lon_0=lon0, datum="WGS84")
    rng = np.random.default_rng(seed)
    depart = datetime.fromisoformat(DEPART.replace("Z", "+00:00"))
    rows = []
    for k in range(n):
        bearing, reach = rng.uniform(0, 2 * math.pi), rng.uniform(45.0, 80.0)
        ends = []
        for sign in (1.0, -1.0):
            want = sign * reach * np.array([math.cos(bearing), math.sin(bearing)])
            e, n_ = free[np.argmin(np.linalg.norm(free - want, axis=1))]
            lon, lat = aeqd(e, n_, inverse=True)
            ends.append(f"{lat:.7f},{lon:.7f},{rng.uniform(10.0, 13.0):.1f}")
        after = depart + timedelta(seconds=float(rng.uniform(0.0, WINDOW_S)))
        rows.append(
            {
                "id": f"m{k}",
                "start": ends[0],
                "goal": ends[1],
                "depart_after": after.isoformat().replace("+00:00", "Z"),
                "depart_before": (after + timedelta(minutes=10)).isoformat().replace("+00:00", "Z"),
            }
        )
    return rows


def batch(tmp: Path, rows: Sequence[Mapping[str, Any]], *extra: str) -> Path:
    tmp.mkdir(parents=True, exist_ok=True)
    requests = tmp / "requests.jsonl"
    requests.write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp / "batch"
    common = ["--requests", str(requests), "--out", str(out), "--workers", "1", "--depart", DEPART, "--quiet"]
    done = cli("batch", "--geojson", str(CITY), *common, *extra)
    assert done.returncode == 0, done.stderr
    return out


def fly(out: Path, where: Path) -> tuple[dict[str, Any], dict[str, FloatArray]]:
    """fly-batch on a copy of the batch: fleet.json and the tracks."""
    where.mkdir()
    shutil.copy(out / "results.jsonl", where / "results.jsonl")
    done = cli("fly-batch", str(where), "--speedup", f"{SPEEDUP:g}", "--quiet")
    assert done.returncode == 0, done.stderr
    fleet = json.loads((where / "fleet.json").read_text())
    assert fleet["all_landed"], fleet
    rates = [m["sim_rate"] for m in fleet["missions"]]
    assert min(rates) > 0.9, f"the machine did not keep up at --speedup {SPEEDUP:g}: sim_rate {rates}"
    return fleet, tracks(where, [m["id"] for m in fleet["missions"]])


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    rows = crossing_rows()
    tmp = tmp_path_factory.mktemp("deconflict-fleet")
    return {"asked": batch(tmp / "asked", rows), "deconflicted": batch(tmp / "deconflicted", rows, "--deconflict")}


def test_the_oracle_agrees_with_the_pairwise_one(planned: dict[str, Path]) -> None:
    for out in planned.values():
        files = intent_files(out)
        assert intent_pairs(files) == pairs_in_conflict(files)


def test_as_asked_they_conflict_and_deconflicted_not_once(planned: dict[str, Path]) -> None:
    asked = intent_pairs(intent_files(planned["asked"]))
    assert asked, "the negative control: random crossings of the middle within a minute conflict"
    done = results(planned["deconflicted"])
    assert len(done) == MISSIONS and all("error" not in d for d in done), [d.get("error") for d in done]
    assert intent_pairs(intent_files(planned["deconflicted"])) == set()
    figures = json.loads((planned["deconflicted"] / "deconflict.json").read_text())
    assert figures["conflicting_pairs_before"] == len(asked) and figures["conflicting_pairs_after"] == 0


def test_flown_together_deconflicted_they_keep_the_promise_and_as_asked_not(
    planned: dict[str, Path], tmp_path: Path
) -> None:
    _, flown = fly(planned["deconflicted"], tmp_path / "deconflicted")
    pairs = separations(flown)
    assert pairs, "no two vehicles were airborne together: the check would be empty"
    assert breaching(pairs) == [], f"closer than {PROMISE}: {breaching(pairs)}"

    _, flown = fly(planned["asked"], tmp_path / "asked")
    assert breaching(separations(flown)), "the negative control: flown as asked, some pair comes too close"

"""Helpers the test modules share: the CLI as a user runs it, city files, and an independent
clearance oracle for checking planned paths."""

from __future__ import annotations

import contextlib
import functools
import io
import itertools
import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import shapely

from geo import LocalFrame, load_city
from geo.city.heights import HeightRules

# GeoJSON builders; they live in conftest for now and are re-exported here so tests import them from one place
from tests.conftest import ROOT, collection, feature, square

if TYPE_CHECKING:
    import missionplan

__all__ = [
    "ORACLE_SPACING_M",
    "assert_keeps_safety_distance",
    "check_documents_written",
    "check_flyable",
    "city_file",
    "cli",
    "cli_process",
    "collection",
    "feature",
    "independent_clearance",
    "sampled_clearance",
    "square",
    "track_clearance",
]

ORACLE_SPACING_M = 0.05  # metres between samples along each leg; also the oracle's tolerance


def cli_process(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """``missionplan ARGS`` in a fresh interpreter, as a user runs it; a ``--json`` document it
    writes (or batch's results.jsonl) is checked against the schema, as conftest checks those
    written in this process."""
    proc = subprocess.run([sys.executable, "-m", "missionplan", *args], capture_output=True, text=True, timeout=timeout)
    check_documents_written(args, proc.stdout)
    return proc


def check_documents_written(args: tuple[str, ...] | list[str], stdout: str) -> None:
    """The ``--json`` document a ``missionplan ARGS`` run wrote, against the schema: stdout for
    ``--json -``, else the file; for ``batch``, each line of OUT/results.jsonl."""
    from tests.document_schema import check_text, check_written

    args = list(args)
    if args[:1] == ["batch"] and "--out" in args:
        results = Path(args[args.index("--out") + 1]) / "results.jsonl"
        if results.exists():
            check_written(results)
    elif "--json" in args[:-1]:
        target = args[args.index("--json") + 1]
        if target == "-" and stdout.strip():
            check_text(stdout, "the --json - document on stdout")
        elif target != "-" and Path(target).exists():
            check_written(Path(target))


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``missionplan ARGS`` in this interpreter: ``missionplan.frontends.cli.command.main`` with
    stdout and stderr captured and SystemExit taken as the exit status, so it answers as
    ``cli_process`` does without a fresh Python importing the stack again (2-4 s a call). An
    exception the CLI lets escape, which ``cli_process`` shows as a traceback on stderr, fails the
    test here. Keep ``cli_process`` where a fresh interpreter matters."""
    from missionplan.frontends.cli.command import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's errors, and the CLI's own exits
            if isinstance(exc.code, str):
                print(exc.code, file=sys.stderr)
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return subprocess.CompletedProcess(["missionplan", *args], code, out.getvalue(), err.getvalue())


def city_file(tmp_path: Path, doc: object, name: str = "city.geojson") -> str:
    """Write a GeoJSON document to ``tmp_path / name``; returns the path as a string."""
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return str(path)


def sampled_clearance(
    path: npt.ArrayLike,
    footprints: npt.ArrayLike,
    bottoms: npt.ArrayLike,
    tops: npt.ArrayLike,
    spacing: float = ORACLE_SPACING_M,
) -> float:
    """Distance from an ENU polyline to the building solids (footprint x [bottom, top]), by sampling.

    Shares no code with geo/clearance.py. Each leg is sampled with at most ``spacing`` between
    samples; the distance from a sample point to a prism is exact (the 2-D distance to the
    footprint, 0 inside it, combined with the vertical gap to the [bottom, top] band). The minimum
    over the samples is an upper bound of the true distance D and, distance being 1-Lipschitz
    along the path, at most ``spacing / 2`` above it: D <= result <= D + spacing / 2.
    """
    pts = np.atleast_2d(np.asarray(path, float))
    fps = np.asarray(footprints, dtype=object)
    lo = np.asarray(bottoms, float)
    hi = np.asarray(tops, float)
    if len(fps) == 0:
        return math.inf
    samples = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        t = np.arange(1, n + 1)[:, None] / n
        samples.append(a + t * (b - a))
    xyz = np.vstack(samples)
    points = shapely.points(xyz[:, :2])
    # a cheap upper bound first (the end points against every building) ...
    best = math.inf
    for p, z in ((points[0], xyz[0, 2]), (points[-1], xyz[-1, 2])):
        flat = shapely.distance(p, fps)
        gap = np.maximum.reduce([lo - z, z - hi, np.zeros(len(fps))])
        best = min(best, float(np.min(np.hypot(flat, gap))))
    # ... then every sample against the buildings whose 2-D distance to the samples could beat it
    flat_to_all = shapely.distance(shapely.multipoints(xyz[:, :2]), fps)
    for i in np.flatnonzero(flat_to_all <= best):
        flat = shapely.distance(points, fps[i])
        gap = np.maximum.reduce([lo[i] - xyz[:, 2], xyz[:, 2] - hi[i], np.zeros(len(xyz))])
        best = min(best, float(np.min(np.hypot(flat, gap))))
    return best


def independent_clearance(
    city: Path | str | dict[str, Any], result: missionplan.PlanResult, spacing: float = ORACLE_SPACING_M
) -> float:
    """Clearance of the planned waypoints by ``sampled_clearance``, from a fresh read of the
    original polygons (with the plan's height rules) and the waypoints as they leave: lat/lon/alt."""
    p = result.params
    rules = HeightRules(p.meters_per_level, p.default_height)
    buildings = load_city(city, rules).buildings.projected(LocalFrame(result.frame.lat0, result.frame.lon0))
    enu = result.frame.to_enu(result.waypoints_lla)
    return sampled_clearance(enu, buildings.footprints, buildings.bottoms, buildings.tops, spacing)


def assert_keeps_safety_distance(city: Path | str | dict[str, Any], result: missionplan.PlanResult) -> None:
    """By the independent oracle, the waypoints keep the safety distance, and the plan's own
    clearance figure is the true one (the oracle is at most one spacing above the truth)."""
    sampled = independent_clearance(city, result)
    assert sampled - ORACLE_SPACING_M >= result.params.safety_distance, sampled
    reported = result.metrics.min_clearance_m
    assert sampled - ORACLE_SPACING_M <= reported <= sampled + 1e-6, (reported, sampled)


def check_flyable(city: Path | str | dict[str, Any], result: missionplan.PlanResult) -> None:
    """The plan meets every constraint, and its clearance holds up against the independent oracle."""
    p = result.params
    assert result.ok, result.violations
    assert_keeps_safety_distance(city, result)
    assert result.metrics.path_length_m <= p.max_range
    assert result.metrics.min_interior_angle_deg >= p.min_turn_angle
    assert p.min_alt <= result.waypoints[:, 2].min() and result.waypoints[:, 2].max() <= p.max_alt
    assert np.allclose(result.waypoints[0], result.start) and np.allclose(result.waypoints[-1], result.goal)


def track_clearance(
    track: npt.ArrayLike,
    footprints: npt.ArrayLike,
    bottoms: npt.ArrayLike,
    tops: npt.ArrayLike,
    above: float = -math.inf,
) -> float:
    """Distance from a flown ENU track to the building solids, taken over its segments, not its points.

    Shares no code with geo/clearance.py. Each segment between consecutive points is a shapely
    LineString; against each building its 2-D distance to the footprint is combined with the
    vertical gap between the segment's height band and the building's [bottom, top]. Every point of
    the segment is at least that far from the solid, so the result never exceeds the true distance
    of the polyline; it equals it where the segment keeps one height or lies beside the solid
    (a flight at a constant altitude past walls taller than it: every test here). Only segments
    with both ends higher than ``above`` count (leave out the take-off and landing pads).
    """
    pts = np.atleast_2d(np.asarray(track, float))
    fps = np.asarray(footprints, dtype=object)
    lo = np.asarray(bottoms, float)
    hi = np.asarray(tops, float)
    if len(fps) == 0 or len(pts) == 0:
        return math.inf
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    keep = (pts[:-1, 2] > above) & (pts[1:, 2] > above)
    a, b = pts[:-1][keep], pts[1:][keep]
    if len(a) == 0:
        return math.inf
    segments = shapely.linestrings(np.stack([a[:, :2], b[:, :2]], axis=1))
    z0, z1 = np.minimum(a[:, 2], b[:, 2]), np.maximum(a[:, 2], b[:, 2])
    best = math.inf
    for i in range(len(fps)):
        flat = shapely.distance(segments, fps[i])
        gap = np.maximum.reduce([lo[i] - z1, z0 - hi[i], np.zeros(len(a))])
        best = min(best, float(np.min(np.hypot(flat, gap))))
    return best


def fly_and_record(session, timeout: float = 30.0, settle: float = 0.5) -> list[tuple[float, float, float]]:  # type: ignore[no-untyped-def]
    """Start the uploaded mission (MAV_CMD_MISSION_START) and record the GLOBAL_POSITION_INT track to the end,
    then ``settle`` seconds more of it (0 when the test reads the emulator's own track instead)."""
    from missionplan.vehicle.link import mavlink

    link = session.link
    ts, tc = link.target
    link.mav.command_long_send(ts, tc, mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    track, reached = [], []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = link.recv(["GLOBAL_POSITION_INT", "MISSION_ITEM_REACHED", "MISSION_CURRENT"], 1.0)
        if msg is None:
            continue
        if msg.get_type() == "GLOBAL_POSITION_INT":
            track.append((msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0))
        elif msg.get_type() == "MISSION_ITEM_REACHED":
            reached.append(msg.seq)
        elif msg.mission_state == mavlink.MISSION_STATE_COMPLETE and reached:
            until = time.monotonic() + settle  # the last positions, on the ground
            while (left := until - time.monotonic()) > 0:
                msg = link.recv(["GLOBAL_POSITION_INT"], left)
                if msg is not None:
                    track.append((msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0))
            return track
    raise AssertionError(f"the flight did not complete in {timeout} s (reached {reached})")


def grid_dijkstra(occ: np.ndarray, s: tuple, g: tuple) -> float:  # type: ignore[type-arg]
    """Independent reference for A*: scipy's Dijkstra over the explicit 26-neighbour graph of the free cells."""
    import itertools

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    shape = occ.shape
    index = np.arange(occ.size).reshape(shape)
    rows, cols, weights = [], [], []
    for d in itertools.product((-1, 0, 1), repeat=3):
        if d == (0, 0, 0):
            continue
        src = tuple(slice(max(0, -k), shape[i] - max(0, k)) for i, k in enumerate(d))
        dst = tuple(slice(max(0, k), shape[i] - max(0, -k)) for i, k in enumerate(d))
        ok = (occ[src] == 0) & (occ[dst] == 0)
        rows.append(index[src][ok])
        cols.append(index[dst][ok])
        weights.append(np.full(ok.sum(), np.sqrt(sum(abs(k) for k in d))))
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(occ.size,) * 2)
    return float(dijkstra(graph.tocsr(), indices=index[s])[index[g]])


def clamped_bilinear(z: np.ndarray, x0: float, y0: float, step: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:  # type: ignore[type-arg]
    """The test's own bilinear surface over posts z[i, j] at (x0 + i step, y0 + j step), clamped at the edges."""
    fx = np.clip((x - x0) / step, 0, z.shape[0] - 1)
    fy = np.clip((y - y0) / step, 0, z.shape[1] - 1)
    i = np.minimum(fx.astype(int), z.shape[0] - 2)
    j = np.minimum(fy.astype(int), z.shape[1] - 2)
    tx, ty = fx - i, fy - j
    return (
        z[i, j] * (1 - tx) * (1 - ty)
        + z[i + 1, j] * tx * (1 - ty)
        + z[i, j + 1] * (1 - tx) * ty
        + z[i + 1, j + 1] * tx * ty
    )


@functools.lru_cache(maxsize=16)
def _aeqd(lat0: float, lon0: float) -> Any:
    """lon/lat to metres east/north of (lat0, lon0): pyproj's azimuthal equidistant projection, built once."""
    from pyproj import Transformer

    return Transformer.from_crs("EPSG:4326", f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +ellps=WGS84", always_xy=True)


def points_en(lat: Any, lon: Any, lat0: float, lon0: float) -> np.ndarray:  # type: ignore[type-arg]
    """Latitudes and longitudes in metres east/north of (lat0, lon0), projected with pyproj's own
    azimuthal equidistant projection (not the product's frame)."""
    e, n = _aeqd(lat0, lon0).transform(np.asarray(lon, float), np.asarray(lat, float))
    return np.column_stack([e, n])


def track_enu(samples: Any, lat0: float, lon0: float, alt: str = "rel") -> np.ndarray:  # type: ignore[type-arg]
    """A flown track (``sitl.pilot.Sample``s) in metres east/north/up of (lat0, lon0), as
    ``points_en`` projects; ``alt`` picks the height above home (``rel``) or above mean sea level
    (``amsl``)."""
    en = points_en([s.lat for s in samples], [s.lon for s in samples], lat0, lon0)
    return np.column_stack([en, [getattr(s, alt) for s in samples]])


def flown_clearance(
    city: Path | str, samples: Any, lat0: float, lon0: float, rules: HeightRules | None = None
) -> float:
    """The smallest distance from the flown track, segment by segment between its samples, to
    the original building solids: the file's polygons projected with pyproj around (lat0, lon0)."""
    buildings = load_city(city, rules or HeightRules()).buildings
    aeqd = _aeqd(lat0, lon0)
    footprints = shapely.transform(buildings.footprints, lambda xy: np.column_stack(aeqd.transform(xy[:, 0], xy[:, 1])))
    return sampled_clearance(track_enu(samples, lat0, lon0), footprints, buildings.bottoms, buildings.tops, 0.1)


def stray(track: np.ndarray, route: np.ndarray) -> float:  # type: ignore[type-arg]
    """How far the flown track strays from the planned legs: the largest 3-D distance from a
    track point to the nearest point of the route polyline."""
    a, b = route[:-1][None], route[1:][None]
    p = track[:, None, :]
    ab = b - a
    t = np.clip(np.einsum("ijk,ijk->ij", p - a, ab) / np.maximum(np.einsum("ijk,ijk->ij", ab, ab), 1e-12), 0, 1)
    nearest = a + t[..., None] * ab
    return float(np.linalg.norm(p - nearest, axis=2).min(axis=1).max())


MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
DEADLINE_S = 90.0  # for a whole unattended MAVProxy session; it takes a few seconds


class Mavproxy:
    """``mavproxy.py`` in its own process, its output collected line by line."""

    def __init__(self, url: str, commands: list[str], cwd: Path, outputs: tuple[str, ...] = ()) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen(
            [
                sys.executable,
                str(MAVPROXY),
                f"--master={url}",
                *(f"--out={o}" for o in outputs),
                "--non-interactive",
                "--nowait",
                f"--state-basedir={cwd}",
                "--cmd",
                "; ".join(commands),
            ],
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, done: Callable[[], bool], timeout: float = DEADLINE_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            if done():
                return True
            time.sleep(0.1)
        return done()

    def stop(self) -> None:
        self.proc.kill()
        self.proc.wait(10)
        self._reader.join(5)

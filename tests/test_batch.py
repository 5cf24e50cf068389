"""``missionplan batch`` and ``plan_many``: request files, the local and Dask engines, resume, and
``compare`` on Dask, against a real ``dask scheduler`` and ``dask worker`` processes on loopback."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

import missionplan
from geo.frame import LocalFrame
from missionplan.batch import Request, RequestError, plan_many, read_requests
from missionplan.batch.requests import parse_row
from missionplan.frontends.cli.args import PLANNER_DESTS
from missionplan.frontends.cli.batch import batch_parser, main, plan_params
from missionplan.planning.params import GENERAL

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
CITY = str(ROOT / "examples" / "city.geojson")
WAIT_S = 60.0  # the longest any wait here may take: cluster start, a batch's first results


def street_requests(
    n: int, seed: int = 0, alt: float = 12.0, apart: tuple[float, float] = (60, 150)
) -> list[dict[str, str]]:
    """``n`` requests between points of a 12 m street grid at least 5 m from every building, ``apart`` metres apart."""
    city = missionplan.load(CITY)
    lon0, lat0, lon1, lat1 = city.bbox
    frame = LocalFrame((lat0 + lat1) / 2, (lon0 + lon1) / 2)
    footprints = city.buildings.projected(frame).footprints
    (x0, y0, _), (x1, y1, _) = frame.to_enu([[lat0, lon0, 0.0], [lat1, lon1, 0.0]])
    grid = np.array([(x, y) for x in np.arange(x0 + 10, x1 - 10, 12.0) for y in np.arange(y0 + 10, y1 - 10, 12.0)])
    distance = shapely.distance(shapely.points(grid)[:, None], footprints[None, :]).min(axis=1)
    free = grid[distance > 5.0]
    rng = np.random.default_rng(seed)
    out: list[dict[str, str]] = []
    while len(out) < n:
        i, j = rng.integers(len(free), size=2)
        if apart[0] < np.linalg.norm(free[i] - free[j]) < apart[1]:
            (la, lo, _), (lb, lob, _) = frame.to_lla(np.array([[*free[i], 0.0], [*free[j], 0.0]]))
            out.append(
                {"id": f"r{len(out):03d}", "start": f"{la:.7f},{lo:.7f},{alt:g}", "goal": f"{lb:.7f},{lob:.7f},{alt:g}"}
            )
    return out


def write_jsonl(path: Path, rows: list[dict[str, Any]]) -> str:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return str(path)


def results(out: Path) -> dict[str, dict[str, Any]]:
    """results.jsonl by id; fails on a repeated id."""
    docs = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    by_id = {d["id"]: d for d in docs}
    assert len(by_id) == len(docs), "an id appears twice in results.jsonl"
    return by_id


def same_paths(a: dict[str, dict[str, Any]], b: dict[str, dict[str, Any]]) -> None:
    assert a.keys() == b.keys()
    for ident in a:
        assert a[ident]["waypoints"] == b[ident]["waypoints"], ident
        assert a[ident]["metrics"]["path_length_m"] == b[ident]["metrics"]["path_length_m"], ident


def batch(*args: str) -> int:
    return main(["--geojson", CITY, "--quiet", *args])


@pytest.fixture(scope="module")
def forty(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return Path(write_jsonl(tmp_path_factory.mktemp("requests") / "forty.jsonl", street_requests(40)))


@pytest.fixture(scope="module")
def local_forty(forty: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """The 40 requests planned with --engine local: the reference for the Dask runs."""
    out = tmp_path_factory.mktemp("local")
    assert batch("--requests", str(forty), "--out", str(out), "--workers", "2") == 0
    docs = results(out)
    assert len(docs) == 40 and all(d["constraints"]["ok"] for d in docs.values())
    return docs


# --- request files ----------------------------------------------------------------------------


def test_both_row_forms_and_overrides_give_the_same_request(tmp_path: Path) -> None:
    csv_file = tmp_path / "r.csv"
    csv_file.write_text(
        "id,start_lat,start_lon,start_alt,goal_lat,goal_lon,goal_alt,algo,seed\n"
        "a,47.3754,8.5395,12,47.3762,8.5410,15,,\n"
        "b,47.3754,8.5395,,47.3762,8.5410,15,pso,7\n"
    )
    jsonl = write_jsonl(
        tmp_path / "r.jsonl",
        [
            {"id": "a", "start": "47.3754,8.5395,12", "goal": [47.3762, 8.5410, 15]},
            {"id": "b", "start": "47.3754,8.5395", "goal": "47.3762,8.5410,15", "algo": "pso", "seed": 7},
        ],
    )
    from_csv, from_jsonl = read_requests(csv_file), read_requests(jsonl)
    assert [(r.id, r.start, r.goal, r.algo, r.seed) for r in from_csv] == [
        (r.id, r.start, r.goal, r.algo, r.seed) for r in from_jsonl
    ]
    assert from_csv[0] == Request("a", (47.3754, 8.5395, 12.0), (47.3762, 8.541, 15.0), None, None, line=2)
    assert from_csv[1].start == (47.3754, 8.5395) and from_csv[1].algo == "pso" and from_csv[1].seed == 7


BAD_ROWS = [
    (
        "r.csv",
        'id,start,goal\na,"47.1,8.5,12","47.2,8.5,12"\nb,"47.1,x,12","47.2,8.5,12"\n',
        "line 3",
        "start 'x' is not a number",
    ),
    (
        "r.csv",
        "id,start_lat,start_lon,start_alt,goal_lat,goal_lon,goal_alt\na,47.1,8.5,12,47.2,8.5,12\n"
        "b,47.1,8.5,12,,8.5,12\n",
        "line 3",
        "goal_lat missing",
    ),
    (
        "r.csv",
        'id,start,goal\na,"47.1,8.5","47.2,8.5"\nb,"47.1,8.5","47.2,8.5"\na,"47.1,8.5","47.2,8.5"\n',
        "line 4",
        "id 'a' repeats line 2",
    ),
    ("r.csv", 'id,start,goal,speed\na,"47.1,8.5","47.2,8.5",3\n', "line 2", "unknown column(s) 'speed'"),
    ("r.csv", 'id,start,goal\na,"97.1,8.5","47.2,8.5"\n', "line 2", "not a latitude,longitude"),
    ("r.jsonl", '{"id": "a", "start": "47.1,8.5", "goal": "47.2,8.5"}\n{"id": "b", "start": \n', "line 2", "not JSON"),
    (
        "r.jsonl",
        '{"id": "a", "start": "47.1,8.5", "goal": "47.2,8.5", "algo": "dijkstra"}\n',
        "line 1",
        "algo 'dijkstra' is not one of",
    ),
    ("r.jsonl", '{"id": "a", "start": "47.1,8.5", "goal": "47.2,8.5", "seed": 1.5}\n', "line 1", "not an integer"),
    ("r.jsonl", '\n{"start": "47.1,8.5", "goal": "47.2,8.5"}\n', "line 2", "no id"),
]


@pytest.mark.parametrize(("name", "text", "where", "what"), BAD_ROWS)
def test_a_bad_row_is_named_and_nothing_is_planned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, text: str, where: str, what: str
) -> None:
    requests = tmp_path / name
    requests.write_text(text)
    with pytest.raises(RequestError, match=where):
        read_requests(requests)
    out = tmp_path / "out"
    assert batch("--requests", str(requests), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert f"{requests} {where}: " in err and what in err
    assert not out.exists(), "the batch planned (or wrote) something before rejecting the file"


def test_an_unreadable_requests_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert batch("--requests", str(tmp_path / "none.csv"), "--out", str(tmp_path / "out")) == 2
    assert "cannot read the requests file" in capsys.readouterr().err


def test_the_planning_options_are_the_main_commands() -> None:
    from missionplan.frontends.cli.command import plan_parser

    ours = {a.dest: a for a in batch_parser()._actions}
    planning = {*GENERAL, *PLANNER_DESTS, "algo", "end"}
    theirs = [a for a in plan_parser()._actions if a.dest in planning]
    assert len(theirs) > 20
    for action in theirs:
        assert action.dest in ours, action.option_strings
        mine = ours[action.dest]
        assert (mine.option_strings, mine.default, mine.choices, mine.type) == (
            action.option_strings,
            action.default,
            action.choices,
            action.type,
        )
    args = batch_parser().parse_args(
        [
            "--geojson",
            "c",
            "--requests",
            "r.csv",
            "--out",
            "o",
            "--resolution",
            "2",
            "--inertia",
            "0.8,0.3",
            "--end",
            "home",
            "--seed",
            "5",
        ]
    )
    params = plan_params(args)
    assert (params["resolution"], params["w_start"], params["w_end"], params["return_home"], params["seed"]) == (
        2.0,
        0.8,
        0.3,
        True,
        5,
    )


# --- the local engine and the API ---------------------------------------------------------------


def test_unplannable_requests_are_error_lines_and_exit_4(tmp_path: Path) -> None:
    city = missionplan.load(CITY)
    inside = city.buildings.footprints[0].representative_point()
    good = street_requests(3, seed=1)
    rows = [
        *good,
        {"id": "in-building", "start": f"{inside.y},{inside.x},5", "goal": good[0]["goal"]},
        {**street_requests(1, seed=5, apart=(250, 400))[0], "id": "too-far"},  # beyond the 200 m range
    ]
    out = tmp_path / "out"
    assert batch("--requests", write_jsonl(tmp_path / "r.jsonl", rows), "--out", str(out), "--workers", "2") == 4
    docs = results(out)
    assert docs["in-building"]["kind"] == "BadInput" and "inside building" in docs["in-building"]["error"]
    assert docs["in-building"]["exit_code"] == 2
    assert (docs["too-far"]["kind"], docs["too-far"]["exit_code"]) == ("Infeasible", 4)
    for row in good:  # the batch's documents are those of plan() for the same request
        alone = missionplan.plan(city, _point(row["start"]), _point(row["goal"]), "astar")
        assert docs[row["id"]]["waypoints"] == alone.to_dict()["waypoints"]
    with open(out / "summary.csv", newline="") as f:
        summary = {r["id"]: r for r in csv.DictReader(f)}
    assert summary.keys() == docs.keys()
    assert summary["too-far"]["ok"] == "false" and "flight range" in summary["too-far"]["error"]
    assert float(summary[good[1]["id"]]["length"]) == docs[good[1]["id"]]["metrics"]["path_length_m"]


def _point(text: str) -> list[float]:
    return [float(v) for v in text.split(",")]


def test_plan_many_yields_every_request_with_its_id_on_each_engine() -> None:
    city = missionplan.load(CITY)
    rows = street_requests(6, seed=2)
    rows[3]["algo"], rows[3]["seed"] = "pso", "3"  # type: ignore[assignment]
    serial = {o.id: o.doc for o in plan_many(city, rows, "serial", iterations=20, particles=20)}
    local = {o.id: o.doc for o in plan_many(CITY, rows, "local", workers=2, iterations=20, particles=20)}
    assert serial.keys() == {r["id"] for r in rows}
    same_paths(serial, local)
    assert serial[rows[3]["id"]]["algorithm"] == "pso" and serial[rows[3]["id"]]["params"]["seed"] == 3
    with pytest.raises(missionplan.BadInput, match="min altitude"):
        plan_many(CITY, rows, "serial", min_alt=50, max_alt=40)
    with pytest.raises(missionplan.BadInput, match=r"request 1: no goal"):
        next(iter(plan_many(CITY, [{"id": "x", "start": "47.37,8.54"}], "serial")))


def test_a_local_process_killed_mid_batch_is_replaced_and_nothing_is_lost(
    forty: Path, local_forty: dict[str, dict[str, Any]]
) -> None:
    import multiprocessing

    def children() -> set[int]:
        return {p.pid for p in multiprocessing.active_children() if p.pid is not None}

    rows = [json.loads(line) for line in forty.read_text().splitlines()]
    earlier = children()  # processes of other tests' pools, maybe still exiting
    docs: dict[str, dict[str, Any]] = {}
    pool: set[int] = set()
    replacements: set[int] = set()
    for outcome in plan_many(CITY, rows, "local", workers=2):
        docs[outcome.id] = outcome.doc
        if len(docs) == 3:  # the pool's processes are busy with the next ones: kill one of them
            pool = children() - earlier
            os.kill(min(pool), signal.SIGKILL)
        elif pool:
            replacements |= children() - earlier - pool
    assert replacements, "no new pool was started: the kill did not break the pool"
    assert len(docs) == 40 and all("error" not in d for d in docs.values())
    same_paths(docs, local_forty)


def test_resume_plans_only_what_is_missing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = street_requests(12, seed=3)
    requests = write_jsonl(tmp_path / "r.jsonl", rows)
    out = tmp_path / "out"
    assert batch("--requests", requests, "--out", str(out), "--workers", "2") == 0
    full = results(out)
    # an interrupted run: half the lines (one marked), an engine failure, and a line cut off mid-write
    lines = (out / "results.jsonl").read_text().splitlines()
    kept = [json.loads(line) for line in lines[:6]]
    kept[0]["marker"] = "not planned again"
    failed = {"id": json.loads(lines[6])["id"], "error": "worker died", "exit_code": 1, "kind": "KilledWorker"}
    text = "".join(json.dumps(d) + "\n" for d in [*kept, failed]) + lines[7][: len(lines[7]) // 2]
    (out / "results.jsonl").write_text(text)
    capsys.readouterr()
    assert main(["--geojson", CITY, "--requests", requests, "--out", str(out), "--workers", "2", "--resume"]) == 0
    assert "(6 from an earlier run)" in capsys.readouterr().err
    again = results(out)
    assert again.keys() == full.keys()
    assert again[kept[0]["id"]]["marker"] == "not planned again"
    assert "error" not in again[failed["id"]]
    same_paths(again, full)
    with open(out / "summary.csv", newline="") as f:
        assert sorted(r["id"] for r in csv.DictReader(f)) == sorted(full)


def test_progress_on_a_terminal_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    requests = write_jsonl(tmp_path / "r.jsonl", street_requests(3, seed=4))
    for flags, shown in (((), True), (("--quiet",), False)):
        stream = Terminal()
        monkeypatch.setattr(sys, "stderr", stream)
        args = ["--geojson", CITY, "--requests", requests, "--out", str(tmp_path / "o"), "--workers", "1", *flags]
        assert main(args) == 0
        text = stream.getvalue()
        assert ("\r\033[Kbatch: 1/3 done, 0 failed, " in text and "missions/s, ETA" in text) == shown
        assert (text == "") == (not shown)


def test_engine_dask_without_dask_says_how_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now raises ImportError
    requests = write_jsonl(tmp_path / "r.jsonl", street_requests(2))
    assert batch("--requests", requests, "--out", str(tmp_path / "out"), "--engine", "dask") == 2
    assert "pip install 'missionplan[dask]'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_an_unreachable_scheduler_exits_2_and_keeps_the_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from missionplan.batch import dask_engine

    monkeypatch.setattr(dask_engine, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.jsonl").write_text('{"id": "earlier"}\n')
    requests = write_jsonl(tmp_path / "r.jsonl", street_requests(2))
    nobody = f"tcp://127.0.0.1:{free_tcp_port()}"
    assert batch("--requests", requests, "--out", str(out), "--engine", "dask", "--scheduler", nobody) == 2
    assert f"cannot reach the Dask scheduler at {nobody}" in capsys.readouterr().err
    assert (out / "results.jsonl").read_text() == '{"id": "earlier"}\n'


# --- a real Dask cluster on loopback ---------------------------------------------------------------


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes (no nanny: a killed worker stays dead)."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.address = f"tcp://127.0.0.1:{free_tcp_port()}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._spawn(
            "scheduler", "scheduler", "--host", "127.0.0.1", "--port", self.address.rsplit(":", 1)[1], "--no-dashboard"
        )
        for name in ("w1", "w2"):
            self._spawn(
                name,
                "worker",
                self.address,
                "--host",
                "127.0.0.1",
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
                "--name",
                name,
                "--death-timeout",
                str(WAIT_S),
            )
        self.client = distributed.Client(self.address, timeout=WAIT_S)
        self.client.wait_for_workers(2, timeout=WAIT_S)

    def _spawn(self, name: str, *args: str) -> None:
        log = open(self.logs / f"{name}.log", "wb")  # noqa: SIM115 (the process holds it)
        self.procs[name] = subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=log, stderr=subprocess.STDOUT)

    def worker(self, name: str) -> str:
        return next(a for a, w in self.client.scheduler_info()["workers"].items() if w["name"] == name)

    def close(self) -> None:
        self.client.close()
        # workers first: a worker told to stop while its scheduler is closing can hang in its shutdown
        for name in sorted(self.procs, key=lambda n: n == "scheduler"):
            proc = self.procs[name]
            if proc.poll() is None:
                proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    """A cluster of the test's own, for a test that kills one of its workers."""
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def shared_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """One cluster for the tests that only need a healthy one (a cluster's start is seconds of
    process spawning). The study does not load cities through task.city_for, so the count of
    loads a worker the batch test checks is the batch's own."""
    c = Cluster(tmp_path_factory.mktemp("dask"))
    try:
        yield c
    finally:
        c.close()


def test_dask_cluster_plans_what_local_plans_loading_the_city_once_a_worker(
    shared_cluster: Cluster, forty: Path, local_forty: dict[str, dict[str, Any]], tmp_path: Path
) -> None:
    cluster = shared_cluster
    from missionplan.batch.task import cities_loaded

    out = tmp_path / "dask"
    assert batch("--requests", str(forty), "--out", str(out), "--engine", "dask", "--scheduler", cluster.address) == 0
    same_paths(results(out), local_forty)
    assert sorted(cluster.client.run(cities_loaded).values()) == [1, 1]
    # the API on the same cluster, with a loaded City (scattered to the workers once)
    city = missionplan.load(CITY)
    rows = [json.loads(line) for line in forty.read_text().splitlines()]
    docs = {o.id: o.doc for o in plan_many(city, rows, cluster.client)}
    same_paths(docs, local_forty)


def test_a_worker_killed_mid_batch_loses_nothing(
    cluster: Cluster, forty: Path, local_forty: dict[str, dict[str, Any]], tmp_path: Path
) -> None:
    out = tmp_path / "dask"
    command = [
        sys.executable,
        "-m",
        "missionplan.batch",
        "--geojson",
        CITY,
        "--requests",
        str(forty),
        "--out",
        str(out),
        "--engine",
        "dask",
        "--scheduler",
        cluster.address,
        "--quiet",
    ]
    batch_run = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    try:
        victim = cluster.worker("w1")
        deadline = time.monotonic() + WAIT_S
        # kill w1 once some results are in and it is planning one (so that one is lost with it)
        while not (_lines(out) >= 3 and cluster.client.processing(workers=[victim]).get(victim)):
            assert time.monotonic() < deadline and batch_run.poll() is None, "the batch ended before the kill"
            time.sleep(0.01)
        cluster.procs["w1"].send_signal(signal.SIGKILL)
        done_at_kill = _lines(out)
        _, err = batch_run.communicate(timeout=4 * WAIT_S)
    finally:
        if batch_run.poll() is None:
            batch_run.kill()
            batch_run.wait(10)
    assert batch_run.returncode == 0, err
    assert done_at_kill < 40, "the kill came after the batch had finished"
    assert cluster.procs["w1"].wait(10) == -signal.SIGKILL
    same_paths(results(out), local_forty)


def _lines(out: Path) -> int:
    try:
        return (out / "results.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def test_compare_on_dask_gives_the_local_study(shared_cluster: Cluster, tmp_path: Path) -> None:
    cluster = shared_cluster
    from missionplan.study.compare import run_study

    args: dict[str, Any] = {"overrides": {"iterations": 20, "particles": 20}, "workers": 2}
    local = run_study(["a"], ["astar", "pso"], 2, tmp_path / "local", **args)["rows"]
    dask = run_study(["a"], ["astar", "pso"], 2, tmp_path / "dask", engine="dask", scheduler=cluster.address, **args)[
        "rows"
    ]

    def timeless(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{k: v for k, v in r.items() if "time" not in k and k != "wall_s"} for r in rows]

    assert timeless(dask) == timeless(local)
    assert [(r["algo"], r["seed"]) for r in dask] == [("astar", 0), ("astar", 1), ("pso", 0), ("pso", 1)]
    assert all(r["ok"] and r["waypoints"] for r in dask)


def test_integer_ids_are_strings_and_booleans_are_refused() -> None:
    assert parse_row({"id": 7, "start": [47.1, 8.5], "goal": "47.2,8.5"}, "x").id == "7"
    with pytest.raises(RequestError, match="id must be a string or an integer"):
        parse_row({"id": True, "start": [47.1, 8.5], "goal": "47.2,8.5"}, "x")

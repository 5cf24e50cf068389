"""The batch driver: check the requests, plan them on an engine, write results as they come.

    DIR/results.jsonl   one line per request, in completion order, flushed line by line; a
                        planned line has its ``depart`` (RFC 3339)
    DIR/summary.csv     id, ok, length, turns, clearance, time, error (the same order)
    DIR/intents/ID.json each planned mission's operational intent (ASTM F3548 Volume4D list),
                        and ID.geojson, the same volumes for QGIS

``deconflict=True`` (``--deconflict``) plans them all first, on the engine, then accepts them in
priority order free of conflicts (``batch.deconflict``); results.jsonl is then in that order,
each line with its ``deconfliction``, and DIR/deconflict.json has the figures.

``resume=True`` keeps the lines already in results.jsonl (dropping a line cut off by an
interruption, and the lines of requests that failed through no fault of their own, e.g. a
task that kept killing its workers, so that they are tried again) and plans only the rest.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack, closing
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

from missionplan.batch.dask_engine import dask_client, import_distributed
from missionplan.batch.deconflict import (
    MAX_DELAY_S,
    Decision,
    Deconflictor,
    Summary,
    declared,
    order,
    rfc3339,
    summarise,
)
from missionplan.batch.engines import default_workers, plan_many
from missionplan.batch.requests import check_requests, iter_requests, read_requests
from missionplan.batch.task import ENGINE_FAILURE, CitySource, Options, Outcome, options_param, requests_region
from missionplan.document import jsonio
from missionplan.document.jsonio import dumps
from missionplan.errors import BadInput, ExitCode
from missionplan.planning.pipeline import load
from missionplan.traffic.intents import Intent, read_intents, write_intent
from missionplan.traffic.timing import Kinematics

RESULTS = "results.jsonl"
SUMMARY = "summary.csv"
SUMMARY_FIELDS = ("id", "ok", "length", "turns", "clearance", "time", "error")
INTENTS = "intents"
DECONFLICT = "deconflict.json"


@dataclass
class BatchReport:
    requests: int  # in the requests file
    resumed: int = 0  # already in results.jsonl, not planned again
    planned: int = 0  # this run, within every constraint
    failed: int = 0  # this run: an error line, or a path that breaks a constraint
    failed_before: int = 0  # among the resumed
    seconds: float = 0.0
    deconfliction: Summary | None = None  # --deconflict: the figures

    @property
    def exit_code(self) -> int:
        return ExitCode.OK if self.failed + self.failed_before == 0 else ExitCode.INFEASIBLE

    def line(self) -> str:
        rate = (self.planned + self.failed) / self.seconds if self.seconds > 0 else 0.0
        resumed = f" ({self.resumed} from an earlier run)" if self.resumed else ""
        line = (
            f"batch: {self.requests} requests{resumed}: {self.planned + self.failed} planned now in "
            f"{self.seconds:.1f} s ({rate:.1f} missions/s), "
            f"{self.failed + self.failed_before} not planned or outside the constraints"
        )
        d = self.deconfliction
        if d is not None:
            kinds = ", ".join(f"{n} {k}" for k, n in d.resolved.items() if n)
            line += (
                f"; deconflicted: {d.conflicts_before} conflicting pairs as asked, {d.conflicts_after} after "
                f"({kinds}), total delay {d.total_delay_s:.0f} s, extra length {d.extra_length_m:.1f} m"
            )
        return line


def summary_row(doc: dict[str, Any]) -> dict[str, Any]:
    if "error" in doc:
        return {"id": doc["id"], "ok": "false", "error": doc["error"]}
    m = doc["metrics"]
    return {
        "id": doc["id"],
        "ok": "true" if doc["constraints"]["ok"] else "false",
        "length": m["path_length_m"],
        "turns": m["turn_sum_rad"],
        "clearance": m["min_clearance_m"],
        "time": m["planning_time_s"],
        "error": "; ".join(doc["constraints"]["violations"]),
    }


def run_batch_files(
    geojson: str,
    requests_path: str,
    out_dir: str,
    *,
    algo: str,
    params: dict[str, Any],
    engine: str = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: Callable[[str], None] | None = None,
    deconflict: bool = False,
    intents: Sequence[str] = (),
    max_delay_s: float | None = None,
) -> BatchReport:
    """The whole batch; raises BadInput (exit 2) for a bad requests file, city or option, before planning.

    ``intents`` are files of other operators' intents, fixed reservations ``deconflict`` keeps clear of."""
    ids = check_requests(requests_path)
    options = Options.make(algo, params)
    if deconflict and resume:
        raise BadInput("--deconflict decides every mission against the ones before it: it cannot --resume")
    if intents and not deconflict:
        raise BadInput("--intents are the reservations --deconflict keeps clear of: give --deconflict too")
    fixed = [i for path in intents for i in read_intents(path)]
    if deconflict:
        return _run_deconflicted(
            geojson,
            requests_path,
            Path(out_dir),
            options,
            params,
            engine,
            scheduler,
            workers,
            fixed,
            max_delay_s,
            progress,
        )
    if engine == "dask":
        import_distributed()
    meters_per_level = options_param(options, "meters_per_level")
    default_height = options_param(options, "default_height")
    region = requests_region(iter_requests(requests_path), params)  # what the missions can meet, no more
    load(geojson, meters_per_level, default_height, region=region)  # a bad city fails here, once, not per request
    out = Path(out_dir)
    kept = {str(d["id"]): Outcome(d).ok for d in _keepable(out / RESULTS) if str(d["id"]) in ids} if resume else {}
    report = BatchReport(len(ids), resumed=len(kept), failed_before=sum(not ok for ok in kept.values()))
    remaining = len(ids) - len(kept)
    with ExitStack() as stack:
        # the engine first: a cluster that cannot be reached must not cost the results already written
        target: Any = engine
        if engine == "dask" and remaining:
            target = stack.enter_context(dask_client(scheduler, workers or default_workers()))
        try:
            out.mkdir(parents=True, exist_ok=True)
            _restart_files(out, resume)
            results = stack.enter_context(open(out / RESULTS, "a", encoding="utf-8"))
            summary = stack.enter_context(open(out / SUMMARY, "a", newline=""))
        except OSError as exc:
            raise BadInput(f"cannot write to {out}: {exc.strerror or exc}") from None
        writer = csv.DictWriter(summary, fieldnames=SUMMARY_FIELDS)
        todo = [r for r in iter_requests(requests_path) if r.id not in kept]
        requests_by_id = {r.id: r for r in todo}
        source = CitySource(geojson, meters_per_level, default_height, region)
        started = time.perf_counter()
        if not remaining:
            return report
        outcomes = stack.enter_context(closing(plan_many(source, todo, target, algo=algo, workers=workers, **params)))
        depart = departure(params)
        kinematics = Kinematics.of(None, params.get("speed"))
        for outcome in outcomes:
            doc = outcome.doc
            if outcome.planned:  # its departure and intent: the batch's, as asked
                request = requests_by_id.get(outcome.id)
                when = request.depart_after if request is not None and request.depart_after else depart
                doc = {**doc, "depart": rfc3339(when)}
                if request is not None:
                    _write_intent(out, declared(request, doc, when, kinematics))
            _write(results, writer, summary, doc)
            if outcome.ok:
                report.planned += 1
            else:
                report.failed += 1
            report.seconds = time.perf_counter() - started
            if progress:
                progress(_progress_line(report, remaining))
    return report


def departure(params: Mapping[str, Any]) -> datetime:
    """The batch's departure (``--depart``, default now), for requests without their own."""
    given = params.get("depart")
    if given is None:
        return datetime.now(UTC)
    try:
        moment = datetime.fromisoformat(str(given).replace("Z", "+00:00"))
    except ValueError:
        raise BadInput(f"--depart {given!r} is not an ISO 8601 date and time (e.g. 2027-03-01T14:30Z)") from None
    return moment.replace(tzinfo=UTC) if moment.tzinfo is None else moment.astimezone(UTC)


def _write_intent(out: Path, intent: Intent) -> None:
    path = intent_path(out, intent.id)
    path.parent.mkdir(exist_ok=True)
    write_intent(path, intent)
    path.with_suffix(".geojson").write_text(dumps(intent.to_geojson()) + "\n")


def intent_path(out: Path, ident: str) -> Path:
    """Where a batch writes a mission's intent: OUT/intents/ID.json."""
    return out / INTENTS / f"{_safe_name(ident)}.json"


def _safe_name(ident: str) -> str:
    """An id as a file name: what a file system refuses (a slash, a NUL) becomes an underscore."""
    return "".join("_" if c in "/\\\0" or ord(c) < 32 else c for c in ident) or "_"


def _run_deconflicted(
    geojson: str,
    requests_path: str,
    out: Path,
    options: Options,
    params: Mapping[str, Any],
    engine: str,
    scheduler: str | None,
    workers: int | None,
    fixed: Sequence[Intent],
    max_delay_s: float | None,
    progress: Callable[[str], None] | None,
) -> BatchReport:
    """The first wave on the engine, then the serial decisions; results in decision order."""
    requests = read_requests(requests_path)
    meters_per_level = options_param(options, "meters_per_level")
    default_height = options_param(options, "default_height")
    region = requests_region(requests, params)
    city = load(geojson, meters_per_level, default_height, region=region)
    depart = departure(params)
    kinematics = Kinematics.of(None, params.get("speed"))
    report = BatchReport(len(requests))
    started = time.perf_counter()
    with ExitStack() as stack:
        target: Any = engine
        if engine == "dask":
            target = stack.enter_context(dask_client(scheduler, workers or default_workers()))
        source = CitySource(geojson, meters_per_level, default_height, region)
        first = {o.id: o.doc for o in plan_many(source, requests, target, algo=options.algo, workers=workers, **params)}
    if progress:
        progress(
            f"batch --deconflict: {len(first)} planned in {time.perf_counter() - started:.1f} s; "
            "deciding in priority order"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
        _restart_files(out, resume=False)
    except OSError as exc:
        raise BadInput(f"cannot write to {out}: {exc.strerror or exc}") from None
    decider = Deconflictor(
        city, options, depart, kinematics, fixed, MAX_DELAY_S if max_delay_s is None else max_delay_s
    )
    decisions: list[Decision] = []
    asked = [decider.intent(r, first[r.id], r.depart_after or depart) for r in requests if "error" not in first[r.id]]
    with open(out / RESULTS, "a", encoding="utf-8") as results, open(out / SUMMARY, "a", newline="") as summary:
        writer = csv.DictWriter(summary, fieldnames=SUMMARY_FIELDS)
        for request in order(requests, depart):
            decision = decider.decide(request, first[request.id])
            decisions.append(decision)
            line = decision.line()
            _write(results, writer, summary, line)
            if decision.intent is not None:
                _write_intent(out, decision.intent)
            if Outcome(line).ok:
                report.planned += 1
            else:
                report.failed += 1
            report.seconds = time.perf_counter() - started
            if progress:
                progress(_progress_line(report, len(requests)))
    figures = summarise(decisions, asked, fixed, time.perf_counter() - started)
    (out / DECONFLICT).write_text(dumps(figures.to_dict()) + "\n")
    report.deconfliction = figures
    return report


def _write(results: TextIO, writer: csv.DictWriter[str], summary: TextIO, doc: dict[str, Any]) -> None:
    results.write(jsonio.document_dumps(doc, indent=None) + "\n")
    results.flush()  # an interrupted batch keeps every line written so far
    writer.writerow(summary_row(doc))
    summary.flush()


def _progress_line(report: BatchReport, total: int) -> str:
    done = report.planned + report.failed
    rate = done / report.seconds if report.seconds > 0 else 0.0
    eta = (total - done) / rate if rate > 0 else float("nan")
    eta_text = f"{eta // 60:.0f} min {eta % 60:02.0f} s" if eta == eta else "?"
    return f"batch: {done}/{total} done, {report.failed} failed, {rate:.1f} missions/s, ETA {eta_text}"


def read_results(path: Path) -> Iterator[dict[str, Any]]:
    """The complete lines of a results.jsonl (a line cut off by an interruption is skipped)."""
    try:
        with open(path, encoding="utf-8") as f:
            for text in f:
                if not text.endswith("\n"):
                    return
                try:
                    doc = json.loads(text)
                except json.JSONDecodeError:
                    continue
                if isinstance(doc, dict) and "id" in doc:
                    yield doc
    except FileNotFoundError:
        return


def _keepable(path: Path) -> Iterator[dict[str, Any]]:
    """The lines of an earlier run worth keeping: the first for each id, unless the engine (not
    the request) failed it, e.g. a task that kept killing its workers: that one is planned again."""
    seen: set[str] = set()
    for doc in read_results(path):
        ident = str(doc["id"])
        if ident not in seen and doc.get("exit_code") != ENGINE_FAILURE:
            seen.add(ident)
            yield doc


def _restart_files(out: Path, resume: bool) -> None:
    """results.jsonl and summary.csv afresh, or (resume) rewritten with the lines worth keeping,
    streamed (lines of requests no longer in the requests file stay too). Afresh, the intents of
    an earlier run go too: a mission refused now must not keep its old reservation."""
    if not resume:
        shutil.rmtree(out / INTENTS, ignore_errors=True)
    tmp = out / (RESULTS + ".tmp")
    with open(tmp, "w", encoding="utf-8") as results, open(out / SUMMARY, "w", newline="") as summary:
        writer = csv.DictWriter(summary, fieldnames=SUMMARY_FIELDS)
        writer.writeheader()
        for doc in _keepable(out / RESULTS) if resume else ():
            results.write(dumps(doc, indent=None) + "\n")
            writer.writerow(summary_row(doc))
    os.replace(tmp, out / RESULTS)

"""The paper's comparative study: every algorithm on every scenario and seed, tables, figures, verdicts.

    missionplan compare --scenarios a,b,c,d,e,f --algos astar,rrtstar,pso --seeds 10 --out results/

Runs are independent processes' work (a pool of ``--workers``, or Dask workers with ``--engine
dask``); planning time is measured inside each run, so two workers on two cores keep times
comparable. A run that finds no path, or whose path breaks a constraint, counts as a failure for
the success rate and is left out of the means.
"""

from __future__ import annotations

import csv
import math
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missionplan.document.jsonio import dumps
from missionplan.errors import BadInput, MissionPlanError
from missionplan.study.scenarios import SCENARIOS, scenario_city

METRICS = (
    "path_length_m",
    "turn_sum_rad",
    "planning_time_s",
    "min_clearance_m",
    "waypoint_count",
    "raw_path_length_m",
    "raw_turn_sum_rad",
    "raw_waypoint_count",
)
ALGO_LABEL = {"astar": "A*", "rrtstar": "RRT*", "pso": "PSO"}
# The paper's headline figures (MATLAB, i5 laptop), for the comparison
PAPER = {
    "astar_shorter_than_rrtstar": 0.20,
    "astar_shorter_than_pso": 0.05,
    "pso_turns_below_rrtstar": 0.85,
    "pso_turns_below_astar": 0.70,
    "astar_faster_than_pso": 0.90,
    "astar_faster_than_rrtstar": 0.75,
}
PAPER_E_TIMES_S = {"astar": 4.68, "rrtstar": 19.80, "pso": 141.39}
PAPER_F_TURNS_RAD = {"astar": 9.25, "rrtstar": 30.13, "pso": 3.0}


@dataclass(frozen=True)
class Case:
    scenario: str
    algo: str
    seed: int
    overrides: tuple[tuple[str, Any], ...] = ()


def run_case(case: Case) -> dict[str, Any]:
    """Plan one case; never raises for a planning failure (it is a result of the study)."""
    import missionplan

    sc = SCENARIOS[case.scenario]
    row: dict[str, Any] = {"scenario": case.scenario, "algo": case.algo, "seed": case.seed}
    started = time.perf_counter()
    try:
        result = missionplan.plan(
            scenario_city(case.scenario, case.seed),
            algo=case.algo,
            max_range=sc.max_range,
            seed=case.seed,
            tracking_margin=0.0,  # the paper's comparison: its 1 m safety distance only
            **dict(case.overrides),
        )
    except MissionPlanError as exc:
        row.update(ok=False, failure=f"{type(exc).__name__}: {exc}", wall_s=time.perf_counter() - started)
        return row
    row.update(result.metrics.to_dict())
    row.update({f"raw_{k}": v for k, v in result.raw_metrics.to_dict().items() if k != "min_clearance_m"})
    row.update(
        ok=result.ok,
        failure="; ".join(result.violations),
        wall_s=time.perf_counter() - started,
        waypoints=result.waypoints.round(3).tolist(),
    )
    return row


def run_study(
    scenarios: Sequence[str],
    algos: Sequence[str],
    seeds: int,
    out: Path,
    *,
    workers: int = 2,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
    engine: str = "local",
    scheduler: str | None = None,
) -> dict[str, Any]:
    """Every case, on local processes (``engine="local"``) or Dask (``"dask"``: the cluster at
    ``scheduler``, else a LocalCluster of ``workers``); a case's result does not depend on where it ran."""
    cases = [
        Case(s, a, seed, tuple(sorted((overrides or {}).items())))
        for s in scenarios
        for seed in range(seeds)
        for a in algos
    ]
    started = time.perf_counter()

    def report(done: int) -> None:
        if progress:
            progress(f"compare: {done}/{len(cases)} runs ({time.perf_counter() - started:.0f} s)")

    rows = _run_cases(cases, workers, engine, scheduler, report)
    rows.sort(key=lambda r: (r["scenario"], r["algo"], r["seed"]))
    summary = summarise(rows, scenarios, algos)
    verdicts = compare_with_paper(summary, scenarios)
    out.mkdir(parents=True, exist_ok=True)
    _write_outputs(out, rows, summary, verdicts, time.perf_counter() - started)
    from missionplan.study.figures import write_figures

    write_figures(out, rows, summary, scenarios, algos)
    return {"rows": rows, "summary": summary, "verdicts": verdicts}


def _run_cases(
    cases: list[Case], workers: int, engine: str, scheduler: str | None, report: Callable[[int], None]
) -> list[dict[str, Any]]:
    if engine == "dask":
        from missionplan.batch.dask_engine import dask_client, run_on_dask

        with dask_client(scheduler, workers) as client:
            return run_on_dask(client, run_case, cases, report)
    if engine != "local":
        raise BadInput(f"unknown engine {engine!r}: local or dask")
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = [pool.submit(run_case, c) for c in cases]
        for done, future in enumerate(as_completed(futures), start=1):
            rows.append(future.result())
            report(done)
    return rows


def summarise(rows: list[dict[str, Any]], scenarios: Sequence[str], algos: Sequence[str]) -> list[dict[str, Any]]:
    out = []
    for s in scenarios:
        for a in algos:
            runs = [r for r in rows if r["scenario"] == s and r["algo"] == a]
            good = [r for r in runs if r["ok"]]
            entry: dict[str, Any] = {
                "scenario": s,
                "algo": a,
                "runs": len(runs),
                "success_rate": len(good) / max(1, len(runs)),
            }
            for m in METRICS:
                values = [float(r[m]) for r in good]
                entry[m] = statistics.fmean(values) if values else math.nan
                entry[m + "_std"] = statistics.pstdev(values) if len(values) > 1 else 0.0
            out.append(entry)
    return out


def _mean(summary: list[dict[str, Any]], algo: str, metric: str, scenarios: Sequence[str]) -> float:
    values = [e[metric] for e in summary if e["algo"] == algo and e["scenario"] in scenarios]
    values = [v for v in values if math.isfinite(v)]
    return statistics.fmean(values) if values else math.nan


def _relative_below(
    summary: list[dict[str, Any]], better: str, worse: str, metric: str, scenarios: Sequence[str]
) -> float:
    """Mean over scenarios of (worse - better) / worse: how much lower ``better`` is."""
    ratios = []
    for s in scenarios:
        b = [e[metric] for e in summary if e["algo"] == better and e["scenario"] == s]
        w = [e[metric] for e in summary if e["algo"] == worse and e["scenario"] == s]
        if b and w and math.isfinite(b[0]) and math.isfinite(w[0]) and w[0] > 0:
            ratios.append((w[0] - b[0]) / w[0])
    return statistics.fmean(ratios) if ratios else math.nan


def compare_with_paper(summary: list[dict[str, Any]], scenarios: Sequence[str]) -> list[dict[str, Any]]:
    """Each of the paper's claims next to ours: reproduced (same direction, within half the claimed
    size either way), direction only, or not reproduced."""
    claims = []
    for stage, prefix in (("after the shared pruning", ""), ("as planned, before pruning (the paper's view)", "raw_")):
        claims += [
            (
                f"A* paths shorter than RRT*'s, {stage}",
                "astar",
                "rrtstar",
                prefix + "path_length_m",
                PAPER["astar_shorter_than_rrtstar"],
            ),
            (
                f"A* paths shorter than PSO's, {stage}",
                "astar",
                "pso",
                prefix + "path_length_m",
                PAPER["astar_shorter_than_pso"],
            ),
            (
                f"PSO turning-angle sum below RRT*'s, {stage}",
                "pso",
                "rrtstar",
                prefix + "turn_sum_rad",
                PAPER["pso_turns_below_rrtstar"],
            ),
            (
                f"PSO turning-angle sum below A*'s, {stage}",
                "pso",
                "astar",
                prefix + "turn_sum_rad",
                PAPER["pso_turns_below_astar"],
            ),
        ]
    claims += [
        ("A* faster than PSO", "astar", "pso", "planning_time_s", PAPER["astar_faster_than_pso"]),
        ("A* faster than RRT*", "astar", "rrtstar", "planning_time_s", PAPER["astar_faster_than_rrtstar"]),
    ]
    verdicts = []
    algos = {e["algo"] for e in summary}
    for text, better, worse, metric, claimed in claims:
        if not {better, worse} <= algos:
            continue
        ours = _relative_below(summary, better, worse, metric, scenarios)
        verdicts.append(
            {
                "claim": f"{text}: about {claimed:.0%}",
                "paper": claimed,
                "ours": ours,
                "verdict": _verdict(claimed, ours),
            }
        )
    per_scenario = (
        ("e", "planning_time_s", "scenario e algorithm time (s)", PAPER_E_TIMES_S),
        ("f", "raw_turn_sum_rad", "scenario f turning-angle sum before pruning (rad)", PAPER_F_TURNS_RAD),
    )
    for key, metric, label, paper in per_scenario:
        if key not in scenarios:
            continue
        ours_values = {
            a: next((e[metric] for e in summary if e["scenario"] == key and e["algo"] == a), math.nan) for a in paper
        }
        order_paper = sorted(paper, key=lambda a: paper[a])
        order_ours = sorted(ours_values, key=lambda a: ours_values[a] if math.isfinite(ours_values[a]) else math.inf)
        verdicts.append(
            {
                "claim": f"{label}: " + ", ".join(f"{ALGO_LABEL[a]} {paper[a]:g}" for a in paper),
                "paper": paper,
                "ours": ours_values,
                "verdict": "same order" if order_paper == order_ours else "different order",
            }
        )
    return verdicts


def _verdict(claimed: float, ours: float) -> str:
    if not math.isfinite(ours):
        return "not measured"
    if ours <= 0:
        return "not reproduced"
    return "reproduced" if 0.5 * claimed <= ours <= 1.5 * claimed else "direction only"


def format_table(summary: list[dict[str, Any]]) -> str:
    lines = [
        f"{'scen':4s} {'algo':5s} {'success':>7s} {'length m':>16s} {'turns rad':>13s} {'time s':>15s} "
        f"{'clearance m':>11s} {'wps':>5s} {'raw length m':>12s} {'raw turns':>9s}"
    ]
    for e in summary:
        lines.append(
            f"{e['scenario']:4s} {ALGO_LABEL.get(e['algo'], e['algo']):5s} {e['success_rate']:7.0%} "
            f"{e['path_length_m']:8.1f} ± {e['path_length_m_std']:5.1f} "
            f"{e['turn_sum_rad']:5.2f} ± {e['turn_sum_rad_std']:4.2f} "
            f"{e['planning_time_s']:7.3f} ± {e['planning_time_s_std']:5.3f} "
            f"{e['min_clearance_m']:11.2f} {e['waypoint_count']:5.1f} "
            f"{e['raw_path_length_m']:12.1f} {e['raw_turn_sum_rad']:9.2f}"
        )
    return "\n".join(lines)


def format_verdicts(verdicts: list[dict[str, Any]]) -> str:
    lines = []
    for v in verdicts:
        if isinstance(v["ours"], dict):
            ours = ", ".join(f"{ALGO_LABEL[a]} {x:.3g}" for a, x in v["ours"].items())
        else:
            ours = f"{v['ours']:.0%}" if math.isfinite(v["ours"]) else "n/a"
        lines.append(f"- {v['claim']}: ours {ours} → **{v['verdict']}**")
    return "\n".join(lines)


def _write_outputs(
    out: Path, rows: list[dict[str, Any]], summary: list[dict[str, Any]], verdicts: list[dict[str, Any]], seconds: float
) -> None:
    fields = [
        "scenario",
        "algo",
        "seed",
        "ok",
        *METRICS,
        "turn_count",
        "min_interior_angle_deg",
        "max_altitude_m",
        "wall_s",
        "failure",
    ]
    with open(out / "runs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    doc = {"seconds": seconds, "summary": summary, "verdicts": verdicts, "runs": rows}
    (out / "results.json").write_text(dumps(doc, indent=1) + "\n")
    table = format_table(summary)
    (out / "comparison.md").write_text(
        "# Comparison with the paper\n\n"
        f"Study time {seconds:.0f} s. Means ± standard deviation over the successful seeds.\n\n"
        f"```\n{table}\n```\n\n## The paper's claims\n\n{format_verdicts(verdicts)}\n"
    )

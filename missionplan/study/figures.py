"""The study's figures (matplotlib, files only): paths over each city, and bar charts of the metrics."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

COLOURS = {"astar": "#d62728", "rrtstar": "#1f77b4", "pso": "#2ca02c"}
LABELS = {"astar": "A*", "rrtstar": "RRT*", "pso": "PSO"}


def write_figures(
    out: Path, rows: list[dict[str, Any]], summary: list[dict[str, Any]], scenarios: Sequence[str], algos: Sequence[str]
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    written = [_bars(out, summary, scenarios, algos)]
    for s in scenarios:
        written.append(_paths(out, rows, s, algos))
    return written


def _bars(out: Path, summary: list[dict[str, Any]], scenarios: Sequence[str], algos: Sequence[str]) -> Path:
    import matplotlib.pyplot as plt

    panels = (
        ("path_length_m", "path length (m)"),
        ("turn_sum_rad", "turning-angle sum (rad)"),
        ("planning_time_s", "algorithm time (s)"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    x = np.arange(len(scenarios))
    width = 0.8 / max(1, len(algos))
    for ax, (metric, label) in zip(axes, panels, strict=True):
        for i, a in enumerate(algos):
            means = [
                next((e[metric] for e in summary if e["scenario"] == s and e["algo"] == a), math.nan) for s in scenarios
            ]
            stds = [
                next((e[metric + "_std"] for e in summary if e["scenario"] == s and e["algo"] == a), 0.0)
                for s in scenarios
            ]
            ax.bar(
                x + (i - (len(algos) - 1) / 2) * width,
                means,
                width,
                yerr=stds,
                capsize=2,
                color=COLOURS.get(a),
                label=LABELS.get(a, a),
            )
        ax.set_xticks(x, scenarios)
        ax.set_xlabel("scenario")
        ax.set_title(label)
        if metric == "planning_time_s":
            ax.set_yscale("log")
    axes[0].legend()
    fig.tight_layout()
    path = out / "metrics.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _paths(out: Path, rows: list[dict[str, Any]], scenario: str, algos: Sequence[str]) -> Path:
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    from geo import LocalFrame, load_city
    from missionplan.study.scenarios import SCENARIOS, scenario_city

    seed = min((r["seed"] for r in rows if r["scenario"] == scenario), default=0)
    city = load_city(scenario_city(scenario, seed))
    assert city.start is not None
    frame = LocalFrame(city.start.lat, city.start.lon)
    b = city.buildings.projected(frame)
    paths = {
        r["algo"]: np.array(r["waypoints"])
        for r in rows
        if r["scenario"] == scenario and r["seed"] == seed and r.get("waypoints")
    }
    every = np.vstack(list(paths.values())) if paths else np.zeros((1, 3))
    lo, hi = every[:, :2].min(axis=0) - 60, every[:, :2].max(axis=0) + 60

    fig = plt.figure(figsize=(13, 5.6))
    top = fig.add_subplot(1, 2, 2)
    polys, heights, boxes = [], [], []
    for fp, bottom, h in zip(b.footprints, b.bottoms, b.tops, strict=True):
        x0, y0, x1, y1 = fp.bounds
        if x1 < lo[0] or x0 > hi[0] or y1 < lo[1] or y0 > hi[1]:
            continue
        for part in getattr(fp, "geoms", [fp]):
            polys.append(np.asarray(part.exterior.coords)[:, :2])
            heights.append(h)
        boxes.append((x0, y0, bottom, x1 - x0, y1 - y0, h - bottom))
    coll = PolyCollection(polys, array=np.array(heights), cmap="Greys", edgecolors="none", alpha=0.8)
    top.add_collection(coll)
    fig.colorbar(coll, ax=top, label="building height (m)", shrink=0.8)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    # in 3D only the buildings along the paths, or the paths disappear behind the city
    import shapely

    lines = [shapely.LineString(p[:, :2]) for p in paths.values() if len(p) > 1]
    corridor = shapely.union_all([line.buffer(35.0) for line in lines]) if lines else None
    for x0, y0, z0, dx, dy, dz in boxes:
        if corridor is None or corridor.intersects(shapely.box(x0, y0, x0 + dx, y0 + dy)):
            ax3.bar3d(x0, y0, z0, dx, dy, dz, color="0.7", alpha=0.18, shade=True, edgecolor="none")
    ax3.view_init(elev=38, azim=-65)
    for a in algos:
        if a in paths:
            p = paths[a]
            top.plot(p[:, 0], p[:, 1], "-o", ms=3, lw=1.6, color=COLOURS.get(a), label=LABELS.get(a, a))
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], "-", lw=2, color=COLOURS.get(a), label=LABELS.get(a, a))
    if paths:
        first = next(iter(paths.values()))
        for ax in (top,):
            ax.plot(*first[0, :2], "k^", ms=8)
            ax.plot(*first[-1, :2], "k*", ms=11)
    top.set_xlim(lo[0], hi[0])
    top.set_ylim(lo[1], hi[1])
    top.set_aspect("equal")
    top.set_xlabel("east (m)")
    top.set_ylabel("north (m)")
    top.legend(loc="best")
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(0, max(60.0, float(every[:, 2].max()) + 10))
    ax3.set_xlabel("east (m)")
    ax3.set_ylabel("north (m)")
    ax3.set_zlabel("up (m)")
    sc = SCENARIOS[scenario]
    fig.suptitle(f"scenario {scenario}: {sc.title} (seed {seed})")
    fig.tight_layout()
    path = out / f"paths_{scenario}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path

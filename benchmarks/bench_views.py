"""The mission views: file sizes, render times (Python) and browser open times, from a small city to 55k buildings.

    python benchmarks/bench_views.py [--cases example,boston,busan,big] [--out DIR] [--repeat 3]

Each case is planned by the real command (``missionplan --json``, which adds the failsafe-RTL
section), then rendered from that saved document as ``missionplan show`` does: the HTML map
and the sheet as PNG, SVG and PDF. The map is opened in headless Chromium with the network off
(``missionplan.views.browser``). "Page open" is the page's own clock from navigation to the first
task after the map has been painted (``data-mp-painted-ms``); "map script" is the part spent
building the layers (``data-mp-render-ms``); "browser run" is the wall time of the whole headless
Chromium run, start-up and shutdown included, next to that of a blank page.
The big case is a 10 km route over the issue's 55,072-building city (``/tmp/cities/big.geojson``,
``missionplan city --size 8000 8000 --coverage 0.4 --seed 3``); when it cannot be planned in
time, a straight route at 60 m stands in for it (said so in the output).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from geo import LocalFrame  # noqa: E402
from missionplan.views.browser import find_chromium, open_offline  # noqa: E402
from missionplan.views.show import load_plan_city, read_document, render_view  # noqa: E402
from missionplan.views.source import read_geojson_cached  # noqa: E402

CITIES = Path(os.environ.get("MISSIONPLAN_CITIES", ROOT.parent / "shared" / "data" / "cities"))
CASES: dict[str, tuple[Path, list[str]]] = {
    "example": (ROOT / "examples" / "city.geojson", []),
    "boston": (
        CITIES / "boston-overture" / "boston_repaired.geojson",
        ["--start", "42.361666,-71.0640138,10", "--goal", "42.3612796,-71.0656314,20"],
    ),
    "busan": (
        CITIES / "busan-osm" / "export.geojson",
        ["--start", "35.1364934,129.101345,10", "--goal", "35.1376841,129.1018536,20"],
    ),
    "big": (Path("/tmp/cities/big.geojson"), ["--max-range", "20000"]),
}
PLAN_TIMEOUT_S = 600


def plan_case(city: Path, options: list[str], out: Path) -> tuple[float, str]:
    """Plan with the real command; returns its wall time and how the document was made."""
    cmd = [sys.executable, "-m", "missionplan", "--geojson", str(city), *options, "--json", str(out), "--quiet"]
    t0 = time.perf_counter()
    with contextlib.suppress(subprocess.TimeoutExpired):  # no document then: the stand-in below
        subprocess.run(cmd, capture_output=True, text=True, timeout=PLAN_TIMEOUT_S, check=False)
    seconds = time.perf_counter() - t0
    try:
        doc = json.loads(out.read_text())
    except (OSError, ValueError):
        doc = {"error": "no document"}
    if "error" in doc:
        out.write_text(json.dumps(straight_route_doc(city)))
        return seconds, f"planning gave no plan ({doc['error'][:60]}); a straight route stands in"
    return seconds, "planned"


def straight_route_doc(city_path: Path, alt: float = 60.0, spacing: float = 500.0) -> dict[str, Any]:
    """A plan document for the straight line from the file's start to its goal, a waypoint every ``spacing`` m."""
    from geo import load_city

    city = load_city(city_path)
    if city.start is None or city.goal is None:
        raise SystemExit(f"{city_path} has no start and goal points for a stand-in route")
    frame = LocalFrame(city.start.lat, city.start.lon)
    s, g = frame.to_enu([[city.start.lat, city.start.lon, alt], [city.goal.lat, city.goal.lon, alt]])
    n = max(2, int(np.linalg.norm(g - s) // spacing) + 2)
    enu = s + np.linspace(0, 1, n)[:, None] * (g - s)
    lla = frame.to_lla(enu)
    points = [
        {"lat": a[0], "lon": a[1], "alt": a[2], "e": e[0], "n": e[1], "u": e[2]}
        for a, e in zip(lla.tolist(), enu.tolist(), strict=True)
    ]
    return {
        "algorithm": "straight line (benchmark stand-in)",
        "params": {"safety_distance": 1.0, "tracking_margin": 1.5, "min_alt": 2.0, "max_alt": 120.0},
        "frame": {"origin": {"lat": frame.lat0, "lon": frame.lon0}},
        "start": points[0],
        "goal": points[-1],
        "waypoints": points,
        "metrics": {"path_length_m": float(np.linalg.norm(g - s)), "max_altitude_m": alt},
        "stops": [],
        "input": {"source": str(city_path), **city.report.to_dict()},
    }


def blank_page(out: Path) -> Path:
    """A page with nothing on it: the browser's own start-up and shutdown, to set the open times against."""
    page = out / "blank.html"
    page.write_text("<!DOCTYPE html><html><body>blank</body></html>")
    return page


def cold_render(doc: dict[str, Any], city: Any, target: Path) -> None:
    """One view as ``missionplan show`` makes it: the GeoJSON file is read again for the height tags."""
    read_geojson_cached.cache_clear()
    render_view(doc, city, target)


def timed(fn: Any, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def run_case(name: str, out: Path, repeat: int) -> dict[str, Any]:
    city_path, options = CASES[name]
    if not city_path.exists():
        return {"case": name, "skipped": f"{city_path} not found"}
    saved = out / f"{name}.json"
    plan_s, how = plan_case(city_path, options, saved)
    t0 = time.perf_counter()
    doc = read_document(saved)
    city = load_plan_city(doc, city_path)
    load_s = time.perf_counter() - t0
    row: dict[str, Any] = {"case": name, "how": how, "plan_s": plan_s, "load_s": load_s}
    row["waypoints"] = len(doc["waypoints"])
    row["route_m"] = float(doc["metrics"].get("path_length_m") or 0.0)
    row["buildings"] = len(city.buildings)
    for suffix in (".html", ".png", ".svg", ".pdf"):
        target = out / f"{name}{suffix}"
        row[f"{suffix[1:]}_s"] = timed(lambda t=target: cold_render(doc, city, t), repeat)
        row[f"{suffix[1:]}_kb"] = target.stat().st_size / 1024
    if find_chromium() is not None:
        runs = [open_offline(out / f"{name}.html", budget_ms=10000) for _ in range(repeat)]
        row["open_s"] = statistics.median(r.seconds for r in runs)
        row["blank_s"] = statistics.median(open_offline(blank_page(out)).seconds for _ in range(repeat))
        row["painted_ms"] = statistics.median(float(r.attribute("data-mp-painted-ms") or "nan") for r in runs)
        row["draw_ms"] = statistics.median(float(r.attribute("data-mp-render-ms") or "nan") for r in runs)
        row["drawn"] = int(runs[0].attribute("data-mp-buildings") or 0)
        row["errors"] = sum(len(r.errors) for r in runs)
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default=",".join(CASES))
    p.add_argument("--out", help="keep the files here (default: a temporary folder)")
    p.add_argument("--repeat", type=int, default=3, help="renders and browser runs per case (median)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        out.mkdir(parents=True, exist_ok=True)
        rows = [run_case(c.strip(), out, args.repeat) for c in args.cases.split(",") if c.strip()]
    print(
        "| case | buildings | route | drawn | html | png | svg | pdf | page open | map script | browser run "
        "(blank page) | errors |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        if "skipped" in r:
            print(f"| {r['case']} | skipped: {r['skipped']} |")
            continue
        cells = [f"{r[k + '_s']:.2f} s, {r[k + '_kb']:.0f} KB" for k in ("html", "png", "svg", "pdf")]
        browser = ("-",) * 4
        if "open_s" in r:
            run = f"{r['open_s']:.2f} s ({r['blank_s']:.2f} s)"
            browser = (f"{r['painted_ms']:.0f} ms", f"{r['draw_ms']:.0f} ms", run, str(r["errors"]))
        route = f"{r['route_m']:,.0f} m, {r['waypoints']} wp"
        head = [r["case"], f"{r['buildings']:,}", route, str(r.get("drawn", "-"))]
        print("| " + " | ".join([*head, *cells, *browser]) + " |")
    for r in rows:
        if "how" in r:
            print(f"- {r['case']}: {r['how']} in {r['plan_s']:.1f} s; plan and city read back in {r['load_s']:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Loading a city-scale GeoJSON, old loader against new (issue "City scale", item 3).

    python benchmarks/bench_load.py [--city PATH] [--repeats 3] [--old-ref REV]

The city is PATH if it exists, by default the 55k-feature synthetic city that
`missionplan city -o /tmp/cities/big.geojson --size 8000 8000 --coverage 0.4 --seed 3
--start 200 200 --goal 7600 7500 --alt 30` writes; when it is missing the same city is
generated first (about 10 s). The old loader is geo/city/geojson.py and geo/city/heights.py as
they were at REV (default: the last commit before the vectorised loader), read with
`git show` into a temporary folder and imported from there.

Prints the median of --repeats runs, old and new interleaved so that both see the same
machine load, for each stage:
  parse     the file to Python objects (the new one pauses the cyclic GC, see geo.geojson_read)
  build     coordinates to shapely footprints (old: shapely.geometry.shape per feature;
            new: geo.city.footprints.assemble_footprints, one coordinate array, vectorised constructors)
  validate  validity and area (old: per geometry; new: shapely.is_valid on the whole array)
  project   Buildings.projected(frame) for all footprints (the same code in both)
  load      load_city(path), everything (in this process, which holds the other stages' data)
  load, own process   the same in a fresh interpreter for each run, as the CLI calls it: the figure to quote
and, when orjson is installed, how long it takes to parse the same file (not a dependency:
see the figures). Then checks that both loaders give the same buildings and report.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import shapely
from shapely.geometry import shape

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geo import LocalFrame, load_city  # noqa: E402
from geo.city.footprints import assemble_footprints, validate_footprints  # noqa: E402
from geo.geojson_read import gc_paused, read_json  # noqa: E402
from missionplan.study.citygen import CitySpec, add_end_points, generate_city  # noqa: E402

BIG = Path("/tmp/cities/big.geojson")
OLD_REF = "59550f168b3b3019dd50a40ad321e1eb59b2fe06"  # geo/city/geojson.py before the vectorised loader


def make_big_city(path: Path) -> None:
    spec = CitySpec(width_m=8000, height_m=8000, coverage=0.4, seed=3)
    city = add_end_points(generate_city(spec), spec, (200, 200), (7600, 7500), alt=30)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(city))


def old_loader(ref: str) -> ModuleType | None:
    """geo/city/geojson.py at ``ref``, importing geo/city/heights.py at ``ref`` too, as a module of its own."""
    folder = Path(tempfile.mkdtemp(prefix="old_geo_"))
    for name in ("geojson", "heights"):
        shown = subprocess.run(["git", "show", f"{ref}:geo/{name}.py"], capture_output=True, text=True, cwd=ROOT)
        if shown.returncode:
            print(f"old loader at {ref} not found ({shown.stderr.strip()}); new figures only")
            return None
        source = shown.stdout.replace("from geo.city.heights import", "from old_heights import")
        (folder / f"old_{name}.py").write_text(source)
    sys.path.insert(0, str(folder))
    return importlib.import_module("old_geojson")


def polygon_geometries(doc: Any) -> list[Any]:
    return [f["geometry"] for f in doc["features"] if f["geometry"]["type"] in ("Polygon", "MultiPolygon")]


def old_build(geometries: list[Any]) -> list[Any]:
    built = []
    for geometry in geometries:  # what the old _footprint did before its validity check
        geom = shape(geometry)
        built.append(shapely.force_2d(geom) if geom.has_z else geom)
    return built


def old_validate(geoms: list[Any]) -> int:
    return sum(1 for g in geoms if g.is_valid and g.area > 0)  # what the old _footprint checked, per geometry


def new_build(geometries: list[Any]) -> Any:
    with gc_paused():
        return assemble_footprints(geometries)


def new_parse(path: Path) -> Any:
    with gc_paused():
        return read_json(path)


# A stage: make its input (not timed), then the timed step on that input.
Stage = tuple[Callable[[], Any], Callable[[Any], Any]]


def no_input() -> None:
    return None


def run_times(stage: Stage) -> tuple[float, float]:
    """Wall and CPU seconds of one run of the stage's step."""
    make_input, step = stage
    given = make_input()
    wall, cpu = time.perf_counter(), time.process_time()
    step(given)
    return time.perf_counter() - wall, time.process_time() - cpu


def median_times(stage: Stage, repeats: int) -> tuple[float, float]:
    runs = [run_times(stage) for _ in range(repeats)]
    return statistics.median(w for w, _ in runs), statistics.median(c for _, c in runs)


LOAD_IN_CHILD = """
import sys, time
sys.path[:0] = [sys.argv[1], sys.argv[2]]
load_city = __import__(sys.argv[3], fromlist=["load_city"]).load_city
wall, cpu = time.perf_counter(), time.process_time()
load_city(sys.argv[4])
print(time.perf_counter() - wall, time.process_time() - cpu)
"""


def load_in_own_process(folder: Path, module: str, path: Path) -> tuple[float, float]:
    """Wall and CPU seconds of load_city in a fresh interpreter, as the CLI runs it (imports not counted)."""
    args = [sys.executable, "-c", LOAD_IN_CHILD, str(folder), str(ROOT), module, str(path)]
    wall, cpu = subprocess.run(args, capture_output=True, text=True, check=True).stdout.split()
    return float(wall), float(cpu)


def print_row(name: str, old: list[tuple[float, float]], new: list[tuple[float, float]]) -> None:
    row = f"{name:18s}"
    for column in (0, 1):
        new_s = statistics.median(r[column] for r in new)
        if old:
            old_s = statistics.median(r[column] for r in old)
            row += f" {old_s:7.3f}s {new_s:7.3f}s {old_s / new_s:7.1f}x  "
        else:
            row += f" {'-':>8s} {new_s:7.3f}s {'':8s}  "
    print(row.rstrip())


def same_result(old: Any, new: Any) -> list[str]:
    a, b = old.buildings, new.buildings
    problems = []
    if len(a) != len(b):
        return [f"{len(a)} buildings old, {len(b)} new"]
    if not (shapely.to_wkb(a.footprints) == shapely.to_wkb(b.footprints)).all():
        problems.append("footprints differ")
    for name in ("bottoms", "tops", "feature_index"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            problems.append(f"{name} differ")
    if a.names != b.names:
        problems.append("names differ")
    old_report, new_report = old.report.to_dict(), new.report.to_dict()
    problems += [f"report {key} differs" for key in old_report if old_report[key] != new_report[key]]
    if old.bbox != new.bbox:
        problems.append("bbox differs")
    return problems


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--city", type=Path, default=BIG)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--old-ref", default=OLD_REF)
    args = parser.parse_args()
    path: Path = args.city
    if not path.exists():
        print(f"generating {path} ...")
        make_big_city(path)
    old = old_loader(args.old_ref)

    geometries = polygon_geometries(new_parse(path))
    city = load_city(path)
    frame = LocalFrame(city.start.lat, city.start.lon) if city.start else LocalFrame(*CitySpec().origin)
    vertices = len(shapely.get_coordinates(city.buildings.footprints))
    print(
        f"{path}: {path.stat().st_size / 1e6:.1f} MB, {city.report.features} features, {len(city.buildings)} "
        f"buildings, {vertices} vertices; median of {args.repeats}, old and new interleaved"
    )

    new_stages: dict[str, Stage] = {
        "parse": (no_input, lambda _: new_parse(path)),
        "build": (no_input, lambda _: new_build(geometries)),
        "validate": (lambda: new_build(geometries), validate_footprints),  # it changes its input: a fresh one each
        "project": (no_input, lambda _: city.buildings.projected(frame)),
        "load": (no_input, lambda _: load_city(path)),
    }
    old_stages: dict[str, Stage] = {}
    if old is not None:
        old_city = old.load_city(path)
        old_geoms = old_build(geometries)
        old_stages = {
            "parse": (no_input, lambda _: old._read_json(path)),
            "build": (no_input, lambda _: old_build(geometries)),
            "validate": (no_input, lambda _: old_validate(old_geoms)),
            "project": (no_input, lambda _: old_city.buildings.projected(frame)),
            "load": (no_input, lambda _: old.load_city(path)),
        }

    # The fixtures above are millions of objects that a CLI run would not hold: keep the collector off them.
    gc.collect()
    gc.freeze()
    print(f"{'':18s} {'wall time':^26s}   {'CPU time':^26s}")
    print(f"{'stage':18s} {'old':>8s} {'new':>8s} {'old/new':>8s}   {'old':>8s} {'new':>8s} {'old/new':>8s}")
    for name, new_stage in new_stages.items():
        runs: dict[str, list[tuple[float, float]]] = {"old": [], "new": []}
        for _ in range(args.repeats):  # interleaved, so that both see the same load on the machine
            for which, stage in (("old", old_stages.get(name)), ("new", new_stage)):
                if stage is not None:
                    runs[which].append(run_times(stage))
        print_row(name, runs["old"], runs["new"])
    runs = {"old": [], "new": []}
    for _ in range(args.repeats):
        if old is not None:
            runs["old"].append(load_in_own_process(Path(str(old.__file__)).parent, "old_geojson", path))
        runs["new"].append(load_in_own_process(ROOT, "geo.city", path))
    print_row("load, own process", runs["old"], runs["new"])

    try:
        import orjson
    except ImportError:
        print("orjson: not installed (pip install orjson to compare its parse time)")
    else:
        raw = path.read_bytes()
        with gc_paused():
            json_s = median_times((no_input, lambda _: json.loads(raw.decode("utf-8-sig"))), args.repeats)
            orjson_s = median_times((no_input, lambda _: orjson.loads(raw)), args.repeats)
        print(
            f"parse of the bytes in memory, GC paused, wall/CPU: json {json_s[0]:.3f}/{json_s[1]:.3f}s, "
            f"orjson {orjson_s[0]:.3f}/{orjson_s[1]:.3f}s"
        )

    if old is not None:
        problems = same_result(old_city, city)
        print("old and new give the same buildings and report" if not problems else f"DIFFER: {problems}")


if __name__ == "__main__":
    main()

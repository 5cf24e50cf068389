"""The architecture as a test: who may import whom (DESIGN.md, "one direction, no back and forth").

Data flows geo → map → planner → constraints → mission → vehicle link, and each layer knows only
the ones below it. The rules are the table just below; the rest of the file reads every ``.py``
under geo/, missionplan/ and sitl/ with ``ast`` (no import is executed), collects every import,
function-level and ``TYPE_CHECKING`` ones included, and checks the table and that the module graph
of missionplan has no cycle.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("geo", "missionplan", "sitl")

# the planning side: from a city to mission items, which never talks to a vehicle
PLANNING = (
    "missionplan.planning",
    "missionplan.planners",
    "missionplan.safety",
    "missionplan.mission",
    "missionplan.traffic",
)
NEUTRAL = ("missionplan.errors",)  # what every layer reads: the error types and the exit-code table
# what drives the layers: the workflow and every way in (commands, MAVProxy, batch, views, scripting)
FRONT_ENDS = (
    "missionplan.workflow",
    "missionplan.frontends.cli",
    "missionplan.frontends.mavproxy",
    "missionplan.batch",
    "missionplan.views",
    "missionplan.frontends.scripting",
    "missionplan.study",
)
SIDE_BY_SIDE = (
    "missionplan.frontends.cli",
    "missionplan.frontends.mavproxy",
    "missionplan.views",
    "missionplan.frontends.scripting",
)

# (who, what it must not import, even through another module; why)
RULES: list[tuple[tuple[str, ...], tuple[str, ...], str]] = [
    (("geo",), ("missionplan", "sitl"), "geo knows nothing of planners or MAVLink"),
    (("sitl",), ("missionplan", "geo"), "the emulator is an independent second opinion: it shares no code"),
    (
        NEUTRAL,
        ("geo", "missionplan.document", *PLANNING, "missionplan.vehicle", *FRONT_ENDS),
        "the error types are read by every layer and import none",
    ),
    (
        ("missionplan.document",),
        ("missionplan.planning", "missionplan.safety", "missionplan.mission", "missionplan.vehicle", *FRONT_ENDS),
        "the --json document's writer and schema read only the planners' option registry",
    ),
    (
        ("missionplan.planners",),
        ("missionplan.planning", "missionplan.safety", "missionplan.vehicle", "missionplan.mission", *FRONT_ENDS),
        "planners see a map, never the pipeline, missions, vehicles or front ends",
    ),
    (
        ("missionplan.mission",),
        (
            "geo",
            "missionplan.planning",
            "missionplan.planners",
            "missionplan.safety",
            "missionplan.vehicle",
            *FRONT_ENDS,
        ),
        "mission items are plain MAVLink data, made from points, not from maps or plans",
    ),
    (
        ("missionplan.vehicle",),
        ("geo", "missionplan.planning", "missionplan.planners", "missionplan.safety", *FRONT_ENDS),
        "the vehicle layer takes mission items, never geometry, plans or front ends",
    ),
    (PLANNING, ("missionplan.vehicle", *FRONT_ENDS), "the planning side never imports the vehicle link or a front end"),
    (("missionplan.workflow",), SIDE_BY_SIDE, "the workflow is shared by every front end, so imports none"),
    (
        ("missionplan.batch", "missionplan.study"),
        ("missionplan.workflow", *SIDE_BY_SIDE),
        "batch planning and the study plan, they do not fly, and no front end sits under them",
    ),
    (
        ("missionplan.frontends.mavproxy", "missionplan.frontends.scripting", "missionplan.views"),
        ("missionplan.frontends.cli",),
        "the front ends stand side by side: none is built on the command line's",
    ),
]
ACYCLIC = "missionplan"  # no import cycle among its modules


def modules() -> dict[str, Path | None]:
    """Every module of the packages: .py files (a package by its __init__) and compiled extensions (None)."""
    found: dict[str, Path | None] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*")):
            if path.suffix not in (".py", ".so", ".pyd"):
                continue
            parts = [*path.relative_to(ROOT).parent.parts, path.name.split(".")[0]]
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path if path.suffix == ".py" else None
    return found


def imports_of(name: str, path: Path, known: dict[str, Path | None]) -> Iterator[str]:
    """The modules ``name`` imports, anywhere in its file, resolved to modules of ``known``."""
    is_package = path.name == "__init__.py"
    package = name.split(".") if is_package else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base_parts = package[: len(package) - node.level + 1] if node.level else []
            base = ".".join([*base_parts, *([node.module] if node.module else [])])
            # ``from pkg import sub`` imports the submodule; ``from pkg import name`` the package
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            # a module's own packages are imported before it anyway: not an edge of the design
            if target and target != name and not name.startswith(target + "."):
                yield target


def import_graph() -> dict[str, set[str]]:
    known = modules()
    return {name: set(imports_of(name, path, known)) if path else set() for name, path in known.items()}


def inside(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def chain_to(graph: dict[str, set[str]], start: str, forbidden: tuple[str, ...]) -> list[str] | None:
    """The import chain from ``start`` to a forbidden module (breadth first: the shortest), if any."""
    came_from: dict[str, str | None] = {start: None}
    queue = [start]
    for here in queue:
        for there in sorted(graph[here]):
            if there in came_from:
                continue
            came_from[there] = here
            if inside(there, forbidden):
                chain = [there]
                while (back := came_from[chain[-1]]) is not None:
                    chain.append(back)
                return chain[::-1]
            queue.append(there)
    return None


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one module (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_no_layer_imports_what_it_must_not() -> None:
    graph = import_graph()
    broken = []
    for who, forbidden, why in RULES:
        # a package's __main__ is an entry point, above every layer by definition
        for module in sorted(m for m in graph if inside(m, who) and not m.endswith(".__main__")):
            chain = chain_to(graph, module, forbidden)
            # through another module of the same group: that one is named with its own chain
            if chain is not None and (len(chain) == 2 or not inside(chain[1], who)):
                broken.append(f"{' -> '.join(chain)}  ({why})")
    assert not broken, "imports against the architecture:\n  " + "\n  ".join(broken)


def test_missionplan_has_no_import_cycle() -> None:
    graph = import_graph()
    ours = {m: {t for t in targets if inside(t, (ACYCLIC,))} for m, targets in graph.items() if inside(m, (ACYCLIC,))}
    found = cycles(ours)
    assert not found, "import cycles (each set imports itself round):\n  " + "\n  ".join(map(", ".join, found))


def test_the_check_sees_every_kind_of_import(tmp_path: Path) -> None:
    """The collector itself: absolute, relative, function-level and TYPE_CHECKING imports, a
    submodule taken with ``from pkg import sub``, and a compiled extension, each resolved."""
    source = tmp_path / "mod.py"
    source.write_text(
        "from typing import TYPE_CHECKING\n"
        "import missionplan.errors\n"
        "from . import metrics\n"
        "from missionplan.planners import _astar\n"
        "if TYPE_CHECKING:\n    from missionplan.planning.pipeline import PlanResult\n"
        "def late():\n    from missionplan.frontends.cli.command import main\n"
    )
    known = modules()
    assert "missionplan.planners._astar" in known
    found = set(imports_of("missionplan.planning.fake", source, known))
    assert found == {
        "missionplan.errors",
        "missionplan.planning.metrics",
        "missionplan.planners._astar",
        "missionplan.planning.pipeline",
        "missionplan.frontends.cli.command",
    }
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert chain_to({"a": {"b"}, "b": {"c"}, "c": set()}, "a", ("c",)) == ["a", "b", "c"]


def test_every_exit_code_comes_from_the_one_table() -> None:
    """errors.ExitCode is the table: no module sets an error's exit code, or returns one, as a bare
    number; and docs/planning.md's table lists exactly its codes."""
    bare = []
    for name, path in modules().items():
        if path is None or not inside(name, ("missionplan",)):
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            sets_code = isinstance(node, ast.Assign) and any(
                getattr(t, "id", None) == "exit_code" for t in node.targets
            )
            returns_code = isinstance(node, ast.Return) and name.endswith("cli")  # what a command exits with
            number = getattr(node, "value", None) if sets_code or returns_code else None
            if isinstance(number, ast.Constant) and type(number.value) is int:
                bare.append(f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', 0)}: {number.value}")
    assert not bare, "exit codes not taken from errors.ExitCode:\n  " + "\n  ".join(bare)
    from missionplan.errors import ExitCode

    readme = (ROOT / "docs" / "planning.md").read_text().split("## Exit codes", 1)[1].split("\n#", 1)[0]
    documented = {
        int(line.split("|")[1]) for line in readme.splitlines() if line.startswith("| ") and line[2].isdigit()
    }
    assert documented == {int(code) for code in ExitCode} - {ExitCode.FAILURE}, "docs/planning.md's exit-code table"


def test_the_formatter_is_not_switched_off_anywhere() -> None:
    """ruff format's layout everywhere: tables it would lay out otherwise are written its way."""
    off = []
    for package in (*PACKAGES, "tests", "benchmarks", "tools", "examples"):
        for path in sorted((ROOT / package).rglob("*.py")):
            for number, line in enumerate(path.read_text().splitlines(), 1):
                if "fmt: " + "skip" in line or "fmt: " + "off" in line:
                    off.append(f"{path.relative_to(ROOT)}:{number}")
    assert not off, "the formatter is switched off at:\n  " + "\n  ".join(off)


def test_every_package_is_installed() -> None:
    """``pip install .`` (not editable) installs every package: a new folder missed by pyproject's
    package list would import in the tests and fail for a user."""
    import tomllib

    from setuptools import find_packages

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    installed = set(find_packages(str(ROOT), include=config["packages"]["find"]["include"]))
    folders = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for package in PACKAGES
        for p in (ROOT / package).rglob("__init__.py")
    }
    assert folders <= installed, f"not installed: {sorted(folders - installed)}"

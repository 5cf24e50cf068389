"""The planners' option registry: each option declared once, on its planner, and seen by every front end."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

import missionplan
from missionplan.errors import BadInput
from missionplan.frontends.cli.args import plan_overrides, plan_parser
from missionplan.frontends.mavproxy.settings import SETTINGS
from missionplan.planners import OPTIONS
from missionplan.planners.options import declared, option
from missionplan.planning.params import PlanParams, with_overrides
from tests.document_schema import SCHEMA

ROOT = Path(__file__).resolve().parent.parent


def test_an_option_is_declared_once_with_its_kind_default_and_flag() -> None:
    @dataclass
    class Toy:
        rate: float = option(0.5, "how often", valid=lambda r: 0 < r < 1, rule="between 0 and 1, exclusive")
        depth: int | None = option(None, "how deep", metavar="N")
        pruned: bool = option(True, "prune the tree")
        progress_every: int = 100  # not an option: no option()
        name: str = "toy"

    found = {o.name: o for o in declared(Toy, "toy")}
    assert set(found) == {"rate", "depth", "pruned"}
    assert (found["rate"].kind, found["rate"].optional, found["rate"].default) == ("float", False, 0.5)
    assert (found["depth"].kind, found["depth"].optional, found["depth"].flag) == ("int", True, "depth")
    assert found["pruned"].flag == "no-pruned", "a bool that defaults to on is turned off"
    assert found["rate"].check(1.5) == "--rate must be between 0 and 1, exclusive"
    assert found["rate"].check(0.2) is None and found["depth"].check(None) is None


def test_every_planner_option_reaches_the_cli_mavproxy_and_the_json_params() -> None:
    assert {"heuristic", "goal_bias", "time_budget", "particles", "w_start", "w_end"} <= set(OPTIONS)
    flags = {s for a in plan_parser()._actions for s in a.option_strings}
    params = SCHEMA["$defs"]["plan"]["properties"]["params"]["required"]
    for name, o in OPTIONS.items():
        assert f"--{o.flag}" in flags, name
        assert name in SETTINGS and SETTINGS[name].default == o.default, name
        assert name in params, name
    assert set(PlanParams().as_dict()) == set(params)


def test_the_cli_sets_options_that_share_a_flag_together() -> None:
    args = plan_parser().parse_args(["--geojson", "c", "--inertia", "0.8,0.3", "--no-informed", "--particles", "9"])
    given = plan_overrides(args)
    assert (given["w_start"], given["w_end"], given["informed"], given["particles"]) == (0.8, 0.3, False, 9)
    params = with_overrides(None, given)
    assert (params.value("w_start"), params.value("heuristic")) == (0.8, "octile")


def test_a_bad_option_value_is_refused_with_the_planners_rule_and_an_unknown_name_is_a_type_error() -> None:
    with pytest.raises(BadInput, match="--goal-bias must be between 0 and 1"):
        with_overrides(None, {"goal_bias": 1.5})
    with pytest.raises(BadInput, match="--heuristic must be one of octile, euclidean"):
        with_overrides(None, {"heuristic": "manhattan"})
    with pytest.raises(TypeError, match="unknown plan parameter"):
        missionplan.plan("examples/city.geojson", particle=3)


def test_a_new_option_is_one_line_in_its_planner(tmp_path: Path) -> None:
    """A copy of the package with one line added to RRT*: the option is then a CLI flag, a plan()
    keyword, a MAVProxy setting, a key of the --json params and in the schema, with nothing else."""
    for package in ("geo", "missionplan", "sitl"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    source = tmp_path / "missionplan" / "planners" / "rrtstar.py"
    text = source.read_text()
    anchor = "    informed: bool = option("
    assert anchor in text
    line = '    rewire_factor: float = option(1.0, "rewiring radius scale", valid=lambda f: f > 0, rule="positive")\n'
    source.write_text(text.replace(anchor, line + anchor, 1))
    probe = """
import contextlib, io, json
import missionplan
from missionplan.document.jsonio import document_schema
from missionplan.errors import BadInput
from missionplan.frontends.cli.args import plan_overrides, plan_parser
from missionplan.frontends.mavproxy.settings import SETTINGS
from missionplan.planning.params import with_overrides
args = plan_parser().parse_args(["--geojson", "c", "--rewire-factor", "2.5"])
params = with_overrides(None, plan_overrides(args))
try:
    with_overrides(None, {"rewire_factor": -1.0})
    refused = ""
except BadInput as exc:
    refused = str(exc)
help = io.StringIO()
with contextlib.redirect_stdout(help), contextlib.suppress(SystemExit):
    plan_parser().parse_args(["--help"])
schema = document_schema()["$defs"]["plan"]["properties"]["params"]
print(json.dumps({"value": params.value("rewire_factor"), "in_params": "rewire_factor" in params.as_dict(),
                  "setting": SETTINGS["rewire_factor"].default, "refused": refused,
                  "in_schema": "rewire_factor" in schema["required"], "help": "--rewire-factor" in help.getvalue(),
                  "module": missionplan.__file__}))
"""
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    proc = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout)
    assert seen["module"].startswith(str(tmp_path)), "the probe must run the copy"
    assert seen == {**seen, "value": 2.5, "in_params": True, "setting": 1.0, "in_schema": True, "help": True}
    assert seen["refused"] == "--rewire-factor must be positive"

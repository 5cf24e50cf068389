"""The shared workflow (missionplan.workflow.sequence) and the scripting API (missionplan.connect), against the
emulator in both dialects on loopback, and through MAVSDK where it applies.

The workflow must do what ``missionplan --upload`` does: the CLI's own output and --json document
are the reference here (same plan, same vehicle kind), so a difference between them fails.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

import pytest

import missionplan
from missionplan.document.jsonio import dumps
from missionplan.errors import BadInput, Infeasible
from missionplan.mission.items import Autopilot, MissionItem, for_autopilot
from missionplan.safety.rtl import return_altitude
from missionplan.vehicle.link import Home, LinkError
from missionplan.vehicle.session import open_session
from missionplan.vehicle.verified_upload import UploadFailed
from missionplan.vehicle.verify import compare
from missionplan.workflow.sequence import MissionOptions, run_mission
from sitl import Faults, VehicleEmulator
from tests.conftest import EXAMPLE, free_udp_port
from tests.helpers import city_file, cli
from tests.test_flight_safety import BLOCK
from tests.test_flight_safety import HOME as BLOCK_HOME

DIALECTS = ["px4", "ardupilot"]
AUTOPILOT = {"px4": Autopilot.PX4, "ardupilot": Autopilot.ARDUPILOTMEGA}


@pytest.fixture(scope="module")
def example() -> missionplan.PlanResult:
    return missionplan.plan(EXAMPLE)


@contextmanager
def emulated(dialect: str, home: tuple[float, float, float], **kw: object) -> Iterator[tuple[VehicleEmulator, str]]:
    port = free_udp_port()
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, home, **kw) as emulator:  # type: ignore[arg-type]
        yield emulator, f"udpin:127.0.0.1:{port}"


def at_start(result: missionplan.PlanResult) -> tuple[float, float, float]:
    return result.frame.lat0, result.frame.lon0, 420.0


def held_items(emulator: VehicleEmulator) -> list[MissionItem]:
    return [MissionItem(**asdict(it)) for it in emulator.mission]


class Said:
    """The workflow's callbacks, recorded."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.warnings: list[str] = []
        self.errors: list[str] = []

    def kw(self) -> dict[str, object]:
        return {"say": self.lines.append, "warn": self.warnings.append, "error": self.errors.append}


# ---- the workflow ------------------------------------------------------------------------------


@pytest.mark.parametrize("dialect", DIALECTS)
def test_plain_upload_is_verified_and_the_vehicle_holds_the_mission(
    example: missionplan.PlanResult, dialect: str
) -> None:
    said = Said()
    with emulated(dialect, at_start(example)) as (emulator, url):
        session = open_session(url, connect_timeout=10)
        try:
            out = run_mission(example, session, MissionOptions(), **said.kw())  # type: ignore[arg-type]
        finally:
            session.close()
        held = held_items(emulator)
    assert out.exit_code == 0 and out.uploaded and not out.errors, out.errors
    assert out.mission is not None and out.upload is not None
    sent = for_autopilot(out.mission, AUTOPILOT[dialect], 420.0)
    assert compare(sent, held, AUTOPILOT[dialect], 2) == [], "the emulator holds what was sent, as it stores it"
    assert out.upload.items_sent == len(held) == len(out.mission.items) + (dialect == "ardupilot")
    assert said.lines == out.lines and out.lines[0].startswith("missionplan: astar over ")
    assert "read back and compared: the vehicle holds exactly the" in out.lines[-1]
    assert {"failsafe_rtl", "mission", "upload"} <= set(out.document) and out.document["upload"]["verified"]


def _masked(text: str) -> str:
    text = re.sub(r"udpin:127\.0\.0\.1:\d+", "URL", text)
    text = re.sub(r"in \d+\.\d+ s", "in T s", text)
    return re.sub(r"built in \d+\.\d+ s|planning time +\d+\.\d+ s", "TIME", text)


@pytest.mark.parametrize("dialect", DIALECTS)
def test_the_workflow_says_and_writes_what_the_cli_does(tmp_path: Path, dialect: str) -> None:
    path = city_file(tmp_path, BLOCK)
    result = missionplan.plan(path)
    with emulated(dialect, BLOCK_HOME) as (_, url):
        proc = cli("--geojson", path, "--upload", url, "--json", str(tmp_path / "cli.json"))
        session = open_session(url, connect_timeout=10)
        try:
            ours = run_mission(result, session, MissionOptions(), home=session.read_home())
        finally:
            session.close()
    assert proc.returncode == ours.exit_code == 0, proc.stderr
    reference = json.loads((tmp_path / "cli.json").read_text())
    doc = json.loads(dumps(ours.document))
    assert set(doc) == set(reference), "the same --json keys"
    for key in ("failsafe_rtl", "mission", "waypoints", "constraints"):
        assert doc[key] == reference[key], key
    assert {k for k, v in doc["upload"].items() if v != reference["upload"][k]} <= {"url", "seconds"}
    assert _masked("\n".join(ours.lines) + "\n") == _masked(proc.stdout)


@pytest.mark.parametrize(
    ("dialect", "name", "raw"), [("ardupilot", "RTL_ALT", 2200.0), ("px4", "RTL_RETURN_ALT", 22.0)]
)
def test_the_failsafe_return_altitude_comes_from_the_vehicles_parameter(
    tmp_path: Path, dialect: str, name: str, raw: float
) -> None:
    result = missionplan.plan(BLOCK)
    with emulated(dialect, BLOCK_HOME) as (emulator, url):
        emulator.params[name] = raw
        session = open_session(url, connect_timeout=10)
        try:
            read = run_mission(result, session, MissionOptions())
            given = run_mission(result, session, MissionOptions(rtl_alt=40.0))
        finally:
            session.close()
    rtl = read.document["failsafe_rtl"]
    assert rtl["source"] == f"vehicle parameter {name}" and rtl["return_alt_m"] == 22.0
    assert rtl["safe"] is False and rtl["needed_return_alt_m"] == 31.0, "the 30 m block is in the way at 22 m"
    assert given.document["failsafe_rtl"]["source"] == "--rtl-alt" and given.document["failsafe_rtl"]["safe"]


def test_return_altitude_falls_back_to_the_autopilots_default() -> None:
    silent = return_altitude("px4", read_param=lambda name: None)
    assert (silent.metres, silent.source) == (30.0, "px4 default (the vehicle did not say RTL_RETURN_ALT)")
    offline = return_altitude(None)
    assert (offline.metres, offline.source, offline.param) == (15.0, "ardupilot default RTL_ALT", None)
    asked: list[str] = []
    given = return_altitude("ardupilot", 50.0, lambda name: asked.append(name) or 1.0)  # type: ignore[func-returns-value]
    assert given.metres == 50.0 and not asked, "--rtl-alt wins: the vehicle is not even asked"
    assert return_altitude("ardupilot", read_param=lambda name: 2500.0).metres == 25.0, "centimetres"


@pytest.mark.parametrize(
    ("dialect", "name", "raw"), [("ardupilot", "RTL_ALT", 3100.0), ("px4", "RTL_RETURN_ALT", 31.0)]
)
def test_set_rtl_alt_raises_the_parameter_and_reads_it_back(dialect: str, name: str, raw: float) -> None:
    result = missionplan.plan(BLOCK)
    with emulated(dialect, BLOCK_HOME) as (emulator, url):
        untouched = run_mission(result, lambda: open_session(url, connect_timeout=10), MissionOptions())
        before = emulator.params[name]
        raised = run_mission(result, lambda: open_session(url, connect_timeout=10), MissionOptions(set_rtl_alt=True))
        after = emulator.params[name]
    assert untouched.exit_code == 0 and before != raw, "never raised without the option"
    assert raised.exit_code == 0 and after == raw
    assert raised.document["failsafe_rtl"]["set_to_m"] == 31.0
    assert f"set {name} to {raw:g} (read back): a failsafe RTL now returns at 31 m" in raised.lines


@pytest.mark.parametrize("dialect", DIALECTS)
def test_an_infeasible_mission_is_refused_unless_forced(example: missionplan.PlanResult, dialect: str) -> None:
    tight = missionplan.plan(EXAMPLE, max_range=example.metrics.path_length_m - 1)
    assert not tight.ok
    refused, forced = Said(), Said()
    with emulated(dialect, at_start(example)) as (emulator, url):
        no = run_mission(tight, lambda: open_session(url, connect_timeout=10), MissionOptions(), **refused.kw())  # type: ignore[arg-type]
        held_after_refusal = len(emulator.mission)
        yes = run_mission(
            tight, lambda: open_session(url, connect_timeout=10), MissionOptions(force=True), **forced.kw()
        )  # type: ignore[arg-type]
    assert no.exit_code == 4 and "upload" not in no.document and held_after_refusal == 0
    assert any("not uploaded" in e and "--force" in e for e in refused.errors)
    assert isinstance(no.first_error, Infeasible)
    assert yes.exit_code == 4 and yes.uploaded, "still infeasible, though uploaded"
    assert any("--force" in w for w in forced.warnings) and not forced.errors


def test_a_vehicle_that_cannot_be_reached_exits_5_after_the_report(example: missionplan.PlanResult) -> None:
    def no_vehicle() -> missionplan.vehicle.session.Session:
        return open_session(f"udpin:127.0.0.1:{free_udp_port()}", connect_timeout=0.5)

    out = run_mission(example, no_vehicle, MissionOptions())
    assert out.exit_code == 5 and isinstance(out.first_error, LinkError)
    assert out.lines[0].startswith("missionplan: astar over "), "the report comes before the link is opened"
    assert "no vehicle heartbeat" in out.errors[0] and "upload" not in out.document


def test_files_fence_and_volumes_without_a_vehicle(example: missionplan.PlanResult, tmp_path: Path) -> None:
    plan_file, wpl, volumes = tmp_path / "m.plan", tmp_path / "m.waypoints", tmp_path / "v.geojson"
    options = MissionOptions(
        fence="corridor", plan_out=str(plan_file), waypoints_out=str(wpl), volumes_out=str(volumes)
    )
    out = run_mission(example, None, options)
    assert out.exit_code == 0, out.errors
    fence = json.loads(plan_file.read_text())["geoFence"]["polygons"][0]
    assert fence["inclusion"] and fence["polygon"] == out.document["fence"]["polygon"]
    assert out.document["fence"]["violations"] == [] and out.document["failsafe_rtl"]["source"].endswith("RTL_ALT")
    assert len(wpl.read_text().splitlines()) == 1 + 1 + len(out.document["mission"]["items"]), "header, home, items"
    legs = json.loads(volumes.read_text())["features"]
    assert len(legs) == len(example.waypoints) + 1, "the climb, every leg, the descent"
    lone = run_mission(example, None, MissionOptions(acceptance_radius=2.0, set_wp_radius=True))
    assert lone.exit_code == 2 and isinstance(lone.first_error, BadInput) and "--set-wp-radius needs" in lone.errors[0]


@pytest.mark.parametrize("dialect", DIALECTS)
def test_the_corridor_fence_goes_up_after_the_mission_and_is_switched_on(
    example: missionplan.PlanResult, dialect: str
) -> None:
    from sitl import ardupilot, px4

    said = Said()
    with emulated(dialect, at_start(example)) as (emulator, url):
        emulator.params.update(
            {**(ardupilot if dialect == "ardupilot" else px4).FENCE_PARAMETERS, **emulator.params}
        )  # the emulator's fence parameters
        plain = run_mission(
            example, lambda: open_session(url, connect_timeout=10), MissionOptions(fence="corridor"), **said.kw()
        )  # type: ignore[arg-type]
        enabled = run_mission(
            example, lambda: open_session(url, connect_timeout=10), MissionOptions(fence="corridor", fence_enable=True)
        )
        fence = emulator.missions.fence
        params = dict(emulator.params)
    assert plain.exit_code == enabled.exit_code == 0, (plain.errors, enabled.errors)
    assert plain.document["fence_upload"]["verified"] and len(fence) == enabled.document["fence"]["vertices"]
    assert [(it.x, it.y) for it in fence] == [
        (round(a * 1e7), round(b * 1e7)) for a, b in enabled.document["fence"]["polygon"]
    ]
    if dialect == "ardupilot":
        assert any("FENCE_ACTION 1" in w and "straight home" in w for w in said.warnings), "RTL on breach is said"
        assert params["FENCE_ENABLE"] == 1.0 and params["FENCE_ACTION"] == 4.0, "brake, not a blind RTL"
    else:
        assert params["GF_ACTION"] == 2.0 and params["GF_MAX_VER_DIST"] == 120.0
    assert enabled.document["fence_params"] and "fence switched on" in enabled.lines[-1]


# ---- the scripting API -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("dialect", "backend"),
    [("px4", "pymavlink"), ("ardupilot", "pymavlink"), ("px4", "mavsdk"), ("ardupilot", "mavsdk")],
)
def test_the_scripting_api_end_to_end(example: missionplan.PlanResult, dialect: str, backend: str) -> None:
    name, raw = ("RTL_ALT", 2400.0) if dialect == "ardupilot" else ("RTL_RETURN_ALT", 24.0)
    with emulated(dialect, (*at_start(example)[:2], 433.5)) as (emulator, url):
        with missionplan.connect(url, backend=backend, connect_timeout=10) as vehicle:
            home, autopilot, before = vehicle.home, vehicle.autopilot, vehicle.param(name)
            held_value = vehicle.set_param(name, raw)
            result = missionplan.plan(EXAMPLE, start=home)
            report = vehicle.upload(result, end="land")
            downloaded = vehicle.download()
            document = vehicle.last.document if vehicle.last else {}
        stored = held_items(emulator)
        value = emulator.params[name]
    assert (home.lat, home.lon) == pytest.approx(at_start(example)[:2], abs=1e-7) and home.alt_amsl == pytest.approx(
        433.5
    )
    assert autopilot == dialect and before == (1500.0 if dialect == "ardupilot" else 30.0)
    assert held_value == value == raw
    assert result.waypoints_lla[0].tolist() == pytest.approx([home.lat, home.lon, 10.0]), "a Home start: default_alt"
    assert report.verified and report.items_sent == len(stored) and "holds exactly" in report.vehicle_holds
    assert compare(downloaded, stored, AUTOPILOT[dialect], 2) == [], "download() is what the vehicle holds"
    assert (
        document["failsafe_rtl"]["source"] == f"vehicle parameter {name}" and document["upload"]["backend"] == backend
    )


def test_the_api_raises_what_the_vehicle_said(example: missionplan.PlanResult) -> None:
    with pytest.raises(LinkError, match="no vehicle heartbeat"):
        missionplan.connect(f"udpin:127.0.0.1:{free_udp_port()}", connect_timeout=0.5)
    faults = Faults(reject_seq=3, reject_result=3)  # MAV_MISSION_UNSUPPORTED at item 3
    tight = missionplan.plan(EXAMPLE, max_range=example.metrics.path_length_m - 1)
    with emulated("ardupilot", at_start(example), faults=faults) as (_, url), missionplan.connect(url) as vehicle:
        with pytest.raises(UploadFailed, match="MAV_MISSION_UNSUPPORTED") as refused:
            vehicle.upload(example)
        with pytest.raises(Infeasible, match="not uploaded"):
            vehicle.upload(tight)
        with pytest.raises(TypeError, match="MissionOptions"):
            vehicle.upload(example, ends="land")
    assert refused.value.exit_code == 6 and "The vehicle now holds" in refused.value.report.vehicle_holds


def test_home_falls_back_to_gps_with_a_warning(example: missionplan.PlanResult) -> None:
    with (
        emulated("px4", at_start(example), sends_home=False) as (_, url),
        missionplan.connect(url) as vehicle,
        pytest.warns(missionplan.VehicleWarning, match="no HOME_POSITION"),
    ):
        home = vehicle.home
    assert home.source == "GLOBAL_POSITION_INT" and (home.lat, home.lon) == pytest.approx(
        at_start(example)[:2], abs=1e-6
    )


def test_plan_takes_a_home_as_its_start() -> None:
    home = Home(47.3754249, 8.5395284, 400.0, "HOME_POSITION")
    a = missionplan.plan(EXAMPLE, start=home, default_alt=14.0)
    assert a.waypoints_lla[0].tolist() == pytest.approx([home.lat, home.lon, 14.0])
    b = missionplan.plan(EXAMPLE, start=home, params=missionplan.PlanParams(default_alt=16.0))
    assert b.waypoints_lla[0][2] == pytest.approx(16.0)


def test_rtl_direct_warns_with_the_buildings_its_blind_return_crosses(tmp_path: Path) -> None:
    said = Said()
    plan_file = tmp_path / "m.plan"
    options = MissionOptions(end="rtl-direct", autopilot="ardupilot", plan_out=str(plan_file))
    out = run_mission(missionplan.plan(BLOCK), None, options, **said.kw())  # type: ignore[arg-type]
    assert out.exit_code == 0 and not said.errors
    assert any("blind RTL" in w and "through building #0, 30 m tall" in w for w in said.warnings)
    items = json.loads(plan_file.read_text())["mission"]["items"]
    assert items[-1]["command"] == 20 and items[-1]["frame"] == 2
    assert json.loads(plan_file.read_text())["mission"]["firmwareType"] == int(Autopilot.ARDUPILOTMEGA)

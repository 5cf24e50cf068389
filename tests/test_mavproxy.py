"""The MAVProxy module: a real ``mavproxy.py`` (MAVProxy from PyPI) against the emulator on loopback,
driven unattended with ``--non-interactive --nowait --cmd``; and its parts on their own.

Each real session is bounded: the test waits for the file the last job saves (or the output it
expects) up to a deadline, then kills MAVProxy.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest

import missionplan
from missionplan.errors import BadInput
from missionplan.frontends.mavproxy.bridge import MavproxyBridge
from missionplan.frontends.mavproxy.draw import LAYER, buildings_near, draw_plan
from missionplan.frontends.mavproxy.plugin import Plugin
from missionplan.frontends.mavproxy.settings import SETTINGS, Settings
from missionplan.frontends.mavproxy.worker import JobQueue
from missionplan.frontends.mavproxy.wpsync import feed, pause
from missionplan.mission.items import Autopilot, Mission, MissionItem, for_autopilot
from missionplan.vehicle.link import mavlink
from missionplan.vehicle.verify import compare
from missionplan.workflow.sequence import mission_for
from sitl import VehicleEmulator
from tests.conftest import EXAMPLE, ROOT, free_udp_port
from tests.document_schema import check_written
from tests.helpers import Mavproxy

pytest.importorskip("MAVProxy", reason="MAVProxy is in the test extras: pip install -e '.[test]'")
START, GOAL = (47.3754249, 8.5395284), (47.3761984, 8.5410379)  # the example city's end points
WP_LINE = re.compile(r"^(\d+) (\d+) (-?\d+\.\d+) (-?\d+\.\d+) (-?\d+\.\d+) p1=")


@contextmanager
def session(dialect: str, commands: list[str], cwd: Path) -> Iterator[tuple[Mavproxy, VehicleEmulator]]:
    port = free_udp_port()  # the emulator sends there; MAVProxy listens
    with VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, (*START, 420.0)) as emulator:
        mavproxy = Mavproxy(f"udpin:127.0.0.1:{port}", ["module load missionplan", *commands], cwd)
        try:
            yield mavproxy, emulator
        finally:
            mavproxy.stop()


# ---- a real MAVProxy ---------------------------------------------------------------------------


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_unattended_city_goal_plan_upload_save_in_a_real_mavproxy(tmp_path: Path, dialect: str) -> None:
    out = tmp_path / "out.json"
    commands = [
        f"missionplan city {EXAMPLE}",
        f"missionplan goal {GOAL[0]} {GOAL[1]} 12",
        "missionplan plan",
        "missionplan upload",
        "missionplan then wp list",
        f"missionplan save {tmp_path / 'out.plan'}",
        f"missionplan save {tmp_path / 'out.waypoints'}",
        f"missionplan save {out}",
    ]
    with session(dialect, commands, tmp_path) as (mavproxy, emulator):
        saved = mavproxy.wait_for(out.exists)
        held = [MissionItem(**asdict(it)) for it in emulator.mission]
        listed = mavproxy.wait_for(lambda: len([ln for ln in mavproxy.lines if WP_LINE.match(ln)]) >= len(held), 20)
        alive = mavproxy.proc.poll() is None
    text = mavproxy.output
    assert saved and alive, text
    assert "Traceback" not in text and "missionplan: astar over" in text and "failsafe RTL at" in text
    doc = check_written(out)  # MAVProxy's own process: checked here
    assert doc["upload"]["verified"] and doc["upload"]["backend"] == "mavproxy"
    autopilot = Autopilot.ARDUPILOTMEGA if dialect == "ardupilot" else Autopilot.PX4
    nan = float("nan")  # the document writes NaN (a yaw the vehicle chooses) as null
    items = [MissionItem(**{k: nan if v is None else v for k, v in it.items()}) for it in doc["mission"]["items"]]
    sent = for_autopilot(Mission(items, *START), autopilot, 420.0)
    assert len(held) == len(sent) and compare(sent, held, autopilot, 2) == [], "the vehicle holds the saved plan"
    assert len(json.loads((tmp_path / "out.plan").read_text())["mission"]["items"]) == len(items)
    assert len((tmp_path / "out.waypoints").read_text().splitlines()) == 2 + len(items), "header, home, items"
    shown = [int(m.group(1)) for m in map(WP_LINE.match, mavproxy.lines) if m]
    assert listed and shown[-len(held) :] == [it.command for it in held], "`wp list` shows what the vehicle holds"


def test_the_module_plans_round_the_zones_it_is_set_and_fences_them(tmp_path: Path) -> None:
    from tests.test_airspace import circle_zone, zone_file

    zones = zone_file(tmp_path, circle_zone("ACROSS", 47.3758, 8.54029, 8.0))
    out = tmp_path / "out.json"
    commands = [
        f"missionplan city {EXAMPLE}",
        f"missionplan goal {GOAL[0]} {GOAL[1]} 12",
        f"missionplan set airspace {zones}",
        "missionplan set fence corridor,zones",
        "missionplan plan",
        "missionplan upload",
        f"missionplan save {out}",
    ]
    with session("ardupilot", commands, tmp_path) as (mavproxy, emulator):
        saved = mavproxy.wait_for(out.exists)
        fence = list(emulator.missions.fence)
    assert saved, mavproxy.output
    doc = check_written(out)
    assert [z["status"] for z in doc["airspace"]["zones"]] == ["avoided"], doc["airspace"]
    assert doc["fence_upload"]["verified"] and doc["zone_fence"]["exclusions"]
    assert 5001 in {it.command for it in fence} and 5004 in {it.command for it in fence}, "the corridor and the zone"
    assert "airspace" in mavproxy.output and "1 zones" in mavproxy.output


def test_bad_files_and_goals_say_why_and_mavproxy_keeps_running(tmp_path: Path) -> None:
    not_json = tmp_path / "notes.geojson"
    not_json.write_text("buildings, somewhere")
    ok = tmp_path / "ok.json"
    commands = [
        "missionplan city /nonexistent/city.geojson",
        "missionplan goal north east",
        "missionplan upload",
        "missionplan plan",
        f"missionplan city {not_json}",
        f"missionplan city {EXAMPLE}",
        "missionplan goal 95 8.5",
        "missionplan set algo teleport",
        "missionplan set max_range far",
        f"missionplan goal {GOAL[0]} {GOAL[1]} 12",
        "missionplan set algo rrtstar",
        "missionplan set seed 3",
        "missionplan plan",
        f"missionplan save {tmp_path / 'out.txt'}",
        f"missionplan save {ok}",
        "missionplan status",
    ]
    with session("px4", commands, tmp_path) as (mavproxy, _):
        saved = mavproxy.wait_for(ok.exists)
        mavproxy.wait_for(lambda: "missionplan status" in mavproxy.lines, 10)
        alive = mavproxy.proc.poll() is None
    text = mavproxy.output
    assert saved and alive, text
    expected = [
        "missionplan city /nonexistent/city.geojson: cannot read /nonexistent/city.geojson",
        "missionplan goal north east: goal north east: LAT LON [ALT] must be numbers",
        "missionplan upload: nothing to upload",
        "missionplan plan: no city",
        f"missionplan city {not_json}: {not_json} is not valid JSON",
        "missionplan goal 95 8.5: goal 95 8.5 is not a latitude and longitude",
        "missionplan set algo: algo must be one of astar, rrtstar, pso, not 'teleport'",
        "missionplan set max_range: max_range must be a number, not 'far'",
        "missionplan save",  # the .txt
    ]
    for message in expected:  # within a line: MAVProxy's own prints (its thread) can still share one
        assert any(message in line for line in mavproxy.lines), (message, text)
    assert "Traceback" not in text
    doc = check_written(ok)  # MAVProxy's own process: checked here
    assert doc["algorithm"] == "rrtstar" and doc["params"]["seed"] == 3, "the later commands still work"
    assert doc["params"]["max_range"] == 200.0, "the refused value changed nothing"
    status = text[text.rindex("missionplan status") :]
    assert "rrtstar" in status and "upload   none" in status


def test_missionplan_alone_never_imports_mavproxy() -> None:
    modules = "missionplan, missionplan.workflow.sequence, missionplan.frontends.mavproxy.plugin"
    code = f"import sys, {modules}; print('MAVProxy' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 0 and proc.stdout.strip() == "False", proc.stderr


# ---- the parts ---------------------------------------------------------------------------------


def test_settings_have_the_clis_names_and_defaults_and_refuse_bad_values() -> None:
    settings = Settings()
    assert {"algo", "resolution", "safety_distance", "tracking_margin", "max_range", "end", "fence"} <= set(SETTINGS)
    assert settings["safety_distance"] == 1.0 and settings["tracking_margin"] == 1.5 and settings["end"] == "land"
    assert settings.set("max-range", "400") == 400.0 and settings.set("resolution", "none") is None
    assert settings.set("set_rtl_alt", "on") is True and settings.set("fence", "corridor") == "corridor"
    for name, value in (("end", "orbit"), ("max_range", "far"), ("retries", "2.5"), ("force", "maybe")):
        before = dict(settings.values)
        with pytest.raises(BadInput):
            settings.set(name, value)
        assert settings.values == before, f"a bad {name} changes nothing"
    with pytest.raises(BadInput, match="no setting"):
        settings.set("warp", "9")
    settings.set("end", "home")
    assert settings["dem"] is None, "flat ground unless a DEM is set"
    assert settings.set("dem", "hills.tif") == "hills.tif" and settings.set("alt_frame", "amsl") == "amsl"
    with pytest.raises(BadInput, match="alt_frame must be one of relative, amsl, terrain"):
        settings.set("alt_frame", "sea")
    assert settings.plan_params()["return_home"] is True and settings.plan_params()["max_range"] == 400.0
    assert settings.plan_params()["dem"] == "hills.tif"
    options = settings.mission_options()
    assert options.set_rtl_alt and options.fence == ("corridor",) and options.end == "home"
    assert options.alt_frame == "amsl"
    table = settings.table()
    assert all(name in table for name in SETTINGS) and "max_range" in table.split("*")[0]


def test_jobs_run_one_at_a_time_in_order_and_a_failure_stops_only_itself() -> None:
    said: list[str] = []
    ran: list[str] = []
    jobs = JobQueue(said.append)
    release = threading.Event()

    def slow() -> None:
        assert release.wait(5)
        ran.append("plan")

    def broken() -> None:
        raise BadInput("no city")

    jobs.submit("plan", slow)
    jobs.submit("upload", broken)
    jobs.submit("bug", lambda: [][1])
    jobs.submit("save", lambda: ran.append("save"))
    assert jobs.current == "plan" or jobs.waiting[0] == "plan"
    assert ran == [] and jobs.waiting[-1] == "save", "nothing overtakes the slow job"
    release.set()
    assert jobs.wait_idle(5)
    jobs.stop()
    assert ran == ["plan", "save"] and jobs.failed == 2
    assert said == ["missionplan upload: no city", "missionplan bug failed: IndexError: list index out of range"]


class FakeWp:
    """The parts of MAVProxy's MissionItemProtocolModule that wpsync touches."""

    name = "wp"

    def __init__(self) -> None:
        from pymavlink import mavwp

        self.wploader = mavwp.MAVWPLoader()
        self.wploader.expected_count = 0
        self.wp_op: str | None = "list"
        self.loading_waypoints = False
        self.wp_requested: dict[int, float] = {}
        self.wp_received: dict[int, Any] = {}
        self.heard: list[str] = []
        self.requested = 0

    def mav_mission_type(self) -> int:
        return 0

    def mavlink_packet(self, m: Any) -> None:
        self.heard.append(m.get_type())

    def request_list_send(self) -> None:
        self.requested += 1

    def send_all_items(self) -> None:
        self.requested += 1


def test_the_wp_module_is_paused_during_a_transfer_then_fed_the_mission() -> None:
    wp, said = FakeWp(), []
    resume = pause(wp, said.append)
    assert wp.wp_op is None and "stopped the wp module's transfer" in said[0]
    wp.mavlink_packet(mavlink.MAVLink_mission_count_message(255, 230, 5, 0))
    wp.mavlink_packet(mavlink.MAVLink_mission_count_message(255, 230, 5, 1))  # a fence transfer: not wp's type
    wp.mavlink_packet(mavlink.MAVLink_mission_current_message(2))
    wp.wp_op = "list"
    wp.request_list_send()
    assert wp.heard == ["MISSION_COUNT", "MISSION_CURRENT"] and wp.requested == 0 and wp.wp_op is None
    resume()
    wp.request_list_send()
    wp.mavlink_packet(mavlink.MAVLink_mission_count_message(255, 230, 5, 0))
    assert wp.requested == 1 and wp.heard[-1] == "MISSION_COUNT", "resumed as it was"
    mission = mission_for(missionplan.plan(EXAMPLE), "land")
    feed(wp, mission.items, mavlink, (1, 1))
    loaded = [wp.wploader.wp(i) for i in range(wp.wploader.count())]
    assert [w.command for w in loaded] == [it.command for it in mission.items]
    assert [round(w.x * 1e7) for w in loaded] == [it.x for it in mission.items]
    assert wp.wploader.expected_count == len(mission.items)


class Recorder:
    def __init__(self) -> None:
        self.objects: list[Any] = []

    def add_object(self, obj: Any) -> None:
        self.objects.append(obj)


class FakeSlip:
    """mp_slipmap's constructors, recording their arguments (the real one needs wx)."""

    def __getattr__(self, kind: str) -> Callable[..., Any]:
        return lambda *args, **kw: (kind, args, kw)


def test_the_plan_is_drawn_with_the_buildings_near_it() -> None:
    result = missionplan.plan(EXAMPLE)
    view = type("MapModule", (), {"map": Recorder()})()
    drawn = draw_plan(view, FakeSlip(), result)
    objects = view.map.objects
    assert objects[0] == ("SlipClearLayer", (LAYER,), {}), "a new plan replaces the old one"
    route = next(o for o in objects if o[0] == "SlipPolygon" and o[1][0].endswith("route"))
    assert [c for point in route[1][1] for c in point] == pytest.approx(result.waypoints_lla[:, :2].ravel().tolist())
    assert len([o for o in objects if o[0] == "SlipLabel"]) == len(result.waypoints)
    near = buildings_near(result)
    assert drawn == len(near) > 0 and set(near) <= set(range(len(result.buildings)))
    assert all(o[2]["layer"] == LAYER for o in objects if o[0] == "SlipPolygon")


class FakeMav:
    def __init__(self) -> None:
        self.sent: list[tuple[Any, str]] = []

    def mission_count_encode(self, *args: Any, **kw: Any) -> tuple[str, tuple[Any, ...]]:
        return ("MISSION_COUNT", args)

    def send(self, msg: Any, force_mavlink1: bool = False) -> None:
        self.sent.append((msg, threading.current_thread().name))


def test_the_bridge_sends_only_from_mavproxys_thread_and_hears_only_while_listening() -> None:
    master = type("Master", (), {"mav": FakeMav(), "mavlink20": lambda self: True})()
    bridge = MavproxyBridge(lambda: master)
    worker = threading.Thread(target=lambda: bridge.link.mav.mission_count_send(1, 1, 7, 0), name="worker")
    worker.start()
    worker.join(5)
    assert master.mav.sent == [], "queued, not sent from the worker"
    bridge.flush()
    assert master.mav.sent == [(("MISSION_COUNT", (1, 1, 7, 0)), threading.current_thread().name)]
    ack = mavlink.MAVLink_mission_ack_message(255, 230, 0, 0)
    bridge.on_message(ack)  # nobody listening: dropped
    with bridge.link.listening():
        assert bridge.link.recv(["MISSION_ACK"], 0.05) is None
        bridge.on_message(ack)
        assert bridge.link.recv(["MISSION_ACK"], 1.0) is ack
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    heartbeat._header.srcSystem, heartbeat._header.srcComponent = 7, 1
    bridge.on_message(heartbeat)
    assert bridge.wait_vehicle(1.0).system == 7 and bridge.vehicle is not None and bridge.vehicle.autopilot == 12


def test_goal_click_takes_the_click_when_typed_and_a_bad_goal_leaves_none() -> None:
    said: list[str] = []
    clicks: list[Any] = [(47.3761, 8.5409)]
    plugin = Plugin(MavproxyBridge(lambda: None), said.append, click=lambda: clicks[-1])
    release = threading.Event()
    plugin.jobs.submit("busy", lambda: release.wait(5) and None)
    plugin.command(["goal", "click", "15"])
    clicks.append(None)  # the user clicks elsewhere (here: nowhere) before the job runs
    release.set()
    assert plugin.jobs.wait_idle(5)
    assert plugin.goal == [47.3761, 8.5409, 15.0]
    plugin.command(["goal", "click"])
    plugin.command(["goal", "200", "8.5"])
    assert plugin.jobs.wait_idle(5)
    plugin.stop()
    assert plugin.goal is None, "a failed goal leaves none to plan to"
    assert any("no click on the map yet" in line for line in said)
    assert said[-1] == "missionplan goal 200 8.5: goal 200 8.5 is not a latitude and longitude in degrees"

"""The ``missionplan`` commands, MAVProxy aside: what each does, run as jobs in the order given.

``Plugin.command`` is called in MAVProxy's thread with the words after ``missionplan``; it only
queues a job and never raises. The jobs run on the worker
(``worker.JobQueue``): a bad file or goal says so in one line, and the state it would have
replaced is cleared rather than kept, so a later ``plan`` or ``upload`` never acts on a city,
goal or plan the user meant to replace.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from missionplan.document import jsonio
from missionplan.document.jsonio import dumps
from missionplan.errors import BadInput, MissionPlanError
from missionplan.frontends.mavproxy.bridge import MavproxyBridge, MavproxySession, open_mavproxy_session
from missionplan.frontends.mavproxy.settings import Settings
from missionplan.frontends.mavproxy.worker import JobQueue
from missionplan.frontends.mavproxy.wpsync import feed, pause
from missionplan.mission import autopilots
from missionplan.mission.items import Autopilot
from missionplan.vehicle.link import Home, mavlink
from missionplan.workflow.sequence import MissionOutcome

USAGE = """usage: missionplan COMMAND
  city FILE            load a city of building footprints (GeoJSON, GeoParquet, GeoPackage, OSM PBF, ...)
  goal LAT LON [ALT]   the goal (ALT metres above home); goal click [ALT]: the map's last click
  set [NAME VALUE]     planner and mission options (no arguments: the table)
  plan                 plan from the vehicle's home to the goal
  upload               upload the plan through this link, read it back and compare
  save FILE            .json (the --json document), .plan, .waypoints, .geojson (volumes)
  status               city, goal, vehicle, last plan, last upload (after the jobs before it)
  then COMMAND...      a MAVProxy command, run once the jobs before it are done"""


class Plugin:
    def __init__(
        self,
        bridge: MavproxyBridge,
        say: Callable[[str], None],
        *,
        modules: Callable[[str], Any] = lambda name: None,
        click: Callable[[], Any] = lambda: None,
        run_command: Callable[[str], None] | None = None,
        slipmap: Callable[[], Any] | None = None,
    ) -> None:
        self.bridge = bridge
        self.say = say
        self.modules = modules  # MAVProxy's public modules by name (wp, fence, map)
        self.click = click  # mpstate.click_location
        self.run_command = run_command
        self.slipmap = slipmap  # imports mp_slipmap (it needs wx: only with the map module)
        self.settings = Settings()
        self.jobs = JobQueue(say)
        self.city: Any = None
        self.city_path: str | None = None
        self.city_rules: tuple[float, float] | None = None
        self.goal: list[float] | None = None
        self.goal_from_file = False
        self.result: Any = None
        self.home: Home | None = None
        self.document: dict[str, Any] | None = None
        self.outcome: MissionOutcome | None = None
        self.session: MavproxySession | None = None

    def stop(self) -> None:
        self.jobs.stop()

    # ---- MAVProxy's thread -------------------------------------------------------------------

    def command(self, args: list[str]) -> None:
        try:
            self._dispatch([a for a in args if a])
        except MissionPlanError as exc:
            self.say(f"missionplan: {exc}")
        except Exception as exc:  # never a traceback into MAVProxy's console
            self.say(f"missionplan: {type(exc).__name__}: {exc}")

    def _dispatch(self, args: list[str]) -> None:
        verb, rest = (args[0], args[1:]) if args else ("help", [])
        if verb == "city" and rest:
            path = " ".join(rest)
            self.jobs.submit(f"city {path}", lambda: self._city(path))
        elif verb == "goal" and rest[:1] == ["click"]:
            clicked = self.click()  # the click when the command was typed, not when it runs
            self.jobs.submit("goal click", lambda: self._goal_click(clicked, rest[1:]))
        elif verb == "goal":
            self.jobs.submit(f"goal {' '.join(rest)}", lambda: self._goal(rest))
        elif verb == "set" and not rest:
            self.jobs.submit("set", lambda: self.say(self.settings.table()))
        elif verb == "set" and len(rest) >= 2:
            self.jobs.submit(f"set {rest[0]}", lambda: self._set(rest[0], " ".join(rest[1:])))
        elif verb in ("plan", "upload"):
            self.jobs.submit(verb, self._plan if verb == "plan" else self._upload)
        elif verb == "save" and rest:
            path = " ".join(rest)
            self.jobs.submit(f"save {path}", lambda: self._save(path))
        elif verb == "status":
            running, waiting = self.jobs.current, self.jobs.waiting
            if running or waiting:  # said now, so a long job does not leave the user guessing
                self.say(f"missionplan: status once {', '.join(([running] if running else []) + waiting)} is done")
            self.jobs.submit("status", lambda: self.say(self.status()))
        elif verb == "then" and rest and self.run_command is not None:
            line, run = " ".join(rest), self.run_command
            self.jobs.submit(f"then {line}", lambda: run(line))
        else:
            self.say(USAGE)

    # ---- jobs (the worker's thread) ------------------------------------------------------------

    def _city(self, path: str) -> None:
        from missionplan.planning.pipeline import load

        self.city = self.city_path = self.city_rules = None  # a failed load leaves no city
        rules = (float(self.settings["meters_per_level"]), float(self.settings["default_height"]))
        city = load(path, *rules)
        self.city, self.city_path, self.city_rules = city, path, rules
        report = city.report
        ends = [name for name, p in (("start", city.start), ("goal", city.goal)) if p is not None]
        points = f"; {' and '.join(ends)} point in the file" if ends else ""
        self.say(
            f"missionplan: city {path}: {report.buildings} buildings used of {report.features} features, "
            f"{len(report.rejected)} rejected{points}"
        )
        for index, why in report.rejected[:5]:
            self.say(f"  feature {index}: {why}")
        if len(report.rejected) > 5:
            self.say(f"  ... and {len(report.rejected) - 5} more (missionplan save FILE.json lists them)")
        if report.height_unreadable:
            self.say(f"  {len(report.height_unreadable)} building(s) with unreadable heights, kept conservatively:")
        for index, why, _, _ in report.height_unreadable[:5]:
            self.say(f"  feature {index}: {why}")
        if len(report.height_unreadable) > 5:
            self.say(f"  ... and {len(report.height_unreadable) - 5} more (missionplan save FILE.json lists them)")

    def _goal(self, words: list[str]) -> None:
        self.goal = None  # a bad goal leaves none
        if len(words) not in (2, 3):
            raise BadInput("goal needs LAT LON [ALT] (ALT in metres above home), or `goal click [ALT]`")
        try:
            values = [float(w) for w in words]
        except ValueError:
            raise BadInput(f"goal {' '.join(words)}: LAT LON [ALT] must be numbers") from None
        if not (all(abs(v) < float("inf") for v in values) and abs(values[0]) <= 90 and abs(values[1]) <= 180):
            raise BadInput(f"goal {' '.join(words)} is not a latitude and longitude in degrees")
        self.goal = values
        alt = f" at {values[2]:g} m above home" if len(values) == 3 else " (altitude: default_alt)"
        self.say(f"missionplan: goal {values[0]:.7f} {values[1]:.7f}{alt}")

    def _goal_click(self, clicked: Any, alt: list[str]) -> None:
        if clicked is None:
            self.goal = None
            raise BadInput("no click on the map yet: click the goal on MAVProxy's map first (needs `module load map`)")
        self._goal([str(clicked[0]), str(clicked[1]), *alt])

    def _set(self, name: str, value: str) -> None:
        chosen = self.settings.set(name, value)
        self.say(f"missionplan: {name} = {'none' if chosen is None else chosen}")

    def _airspace(self) -> Any:
        """The zones of ``set airspace``, read once for as long as the setting names the same files."""
        from missionplan.planning.airspace import load_airspace

        files = self.settings["airspace"]
        if files is None:
            return None
        cached = getattr(self, "_zones", None)
        if cached is None or cached[0] != files:
            zones = load_airspace([f.strip() for f in str(files).split(",") if f.strip()])
            self._zones = (files, zones)
            if zones is not None:
                self.say(f"missionplan: airspace {files}: {len(zones)} zones, {len(zones.malformed)} malformed")
        return self._zones[1]

    def _plan(self) -> None:
        from missionplan.planning.pipeline import load, plan
        from missionplan.workflow.report import format_report
        from missionplan.workflow.sequence import check_failsafe, start_from_home

        self.result = self.document = self.outcome = None  # a failed plan leaves nothing to upload
        if self.city is None or self.city_path is None:
            raise BadInput("no city: missionplan city FILE first")
        rules = (float(self.settings["meters_per_level"]), float(self.settings["default_height"]))
        if rules != self.city_rules:  # meters_per_level or default_height changed since it was read
            self.city, self.city_rules = load(self.city_path, *rules), rules
        if self.goal is None and self.city.goal is None:
            raise BadInput("no goal: missionplan goal LAT LON [ALT], or goal click (or a goal Point in the file)")
        session = self._session(float(self.settings["home_timeout"]))
        if self.bridge.home is None:
            self.say(f"missionplan: waiting up to {self.settings['home_timeout']:g} s for the vehicle's home")
        home = session.read_home(float(self.settings["home_timeout"]), self._warn)
        start = start_from_home(home, self.city, float(self.settings["default_alt"]), self._warn)
        params = self.settings.plan_params()
        if params.get("home_amsl") is None:
            params["home_amsl"] = home.alt_amsl  # the vehicle's home, for AMSL zone limits
        result = plan(self.city, start, self.goal, self.settings["algo"], airspace=self._airspace(), **params)
        self.say(format_report(result))
        check = check_failsafe(
            result, session, self.settings.mission_options(), say=self.say, warn=self._warn, error=self._error
        )
        self.result, self.home, self.document = result, home, check.document
        drawn = self._draw(result)
        m = result.metrics
        verdict = "constraints OK" if result.ok else f"{len(result.violations)} constraint(s) broken"
        self.say(
            f"missionplan: planned {m.waypoint_count} waypoints, {m.path_length_m:.1f} m, {verdict}"
            + (f"; drawn on the map with {drawn} buildings near it" if drawn is not None else "")
        )

    def _upload(self) -> None:
        from missionplan.workflow.sequence import run_mission

        if self.result is None:
            raise BadInput("nothing to upload: missionplan plan first (a failed plan leaves none)")
        session = self._session(float(self.settings["vehicle_timeout"]))
        busy = [m for m in (self.modules("wp"), self.modules("fence")) if m is not None]
        resumes = self.bridge.in_main(lambda: [pause(m, self.say) for m in busy])
        try:
            with session.link.listening():
                outcome = run_mission(
                    self.result,
                    session,
                    self.settings.mission_options(),
                    home=self.home,
                    report=False,
                    say=self.say,
                    warn=self._warn,
                    error=self._error,
                )
        finally:
            self.bridge.in_main(lambda: [resume() for resume in resumes])
        self.outcome, self.document = outcome, outcome.document
        wp, held = self.modules("wp"), session.last_held
        if outcome.uploaded and wp is not None and held is not None:
            target = session.link.target
            self.bridge.in_main(lambda: feed(wp, held, mavlink, target))
        state = "verified: the vehicle holds exactly the mission" if outcome.uploaded else "not verified"
        self.say(f"missionplan: upload {state} (the CLI would exit {outcome.exit_code})")

    def _save(self, path: str) -> None:
        from missionplan.workflow.sequence import mission_for, write_mission_file

        if self.result is None or self.document is None:
            raise BadInput("nothing to save: missionplan plan first")
        suffix = Path(path).suffix.lower()
        options = self.settings.mission_options()
        outcome = self.outcome
        mission = outcome.mission if outcome is not None and outcome.mission is not None else None
        if mission is None:
            mission = mission_for(self.result, options.end, options.acceptance_radius, options.speed)
        temporary = f"{path}.part"  # whoever waits for the file never sees half of it
        if suffix == ".json":
            doc = dict(self.document)
            doc.setdefault("mission", {"end": options.end, "items": [asdict(it) for it in mission.items]})
            Path(temporary).write_text(jsonio.document_dumps(doc) + "\n")
        elif suffix in (".plan", ".waypoints"):
            fence = outcome.fence if outcome is not None else None
            home_alt = self.home.alt_amsl if self.home is not None else 0.0
            write_mission_file(temporary + suffix, mission, self._layout(), home_alt, fence)
            temporary += suffix
        elif suffix == ".geojson":
            from missionplan.workflow.sequence import mission_volumes

            corners = (self.document or {}).get("corners", {}).get("stops", [])
            volumes = mission_volumes(self.result, options, autopilots.dialect(self._layout()), corners)
            Path(temporary).write_text(dumps(volumes) + "\n")
        else:
            raise BadInput(f"save {path}: the name must end in .json, .plan, .waypoints or .geojson (volumes)")
        os.replace(temporary, path)
        self.say(f"missionplan: saved {path}")

    # ---- helpers -----------------------------------------------------------------------------

    def _session(self, timeout: float) -> MavproxySession:
        if self.session is None:
            if self.bridge.vehicle is None:
                self.say(f"missionplan: waiting up to {timeout:g} s for the vehicle's heartbeat")
            self.session = open_mavproxy_session(self.bridge, timeout)
        return self.session

    def _layout(self) -> int:
        """The .plan's firmware: --autopilot, else the vehicle's, else PX4's layout (as the CLI's files)."""
        chosen = autopilots.OPTIONS[self.settings["autopilot"]]
        if chosen is None and self.bridge.vehicle is not None:
            chosen = int(self.bridge.vehicle.autopilot)
        return chosen if chosen is not None else int(Autopilot.PX4)

    def _draw(self, result: Any) -> int | None:
        """The plan on MAVProxy's map, when the map module is loaded; None when not drawn."""
        view = self.modules("map")
        if view is None or self.slipmap is None:
            return None
        try:
            slip = self.slipmap()
        except ImportError:
            return None
        from missionplan.frontends.mavproxy.draw import draw_plan

        return int(self.bridge.in_main(lambda: draw_plan(view, slip, result)))

    def _warn(self, text: str) -> None:
        self.say(f"missionplan: warning: {text}")

    def _error(self, text: str) -> None:
        self.say(f"missionplan: error: {text}")

    def status(self) -> str:
        r = self.city.report if self.city is not None else None
        lines = ["missionplan status"]
        lines.append(
            f"  city     {self.city_path}: {r.buildings} buildings, {len(r.rejected)} rejected"
            if r
            else "  city     none (missionplan city FILE)"
        )
        goal = "none (missionplan goal LAT LON [ALT])"
        if self.goal:
            goal = f"{self.goal[0]:.7f} {self.goal[1]:.7f}" + (f" at {self.goal[2]:g} m" if len(self.goal) > 2 else "")
        elif self.city is not None and self.city.goal is not None:
            goal = "the file's goal point"
        lines.append(f"  goal     {goal}")
        v = self.bridge.vehicle
        home = self.bridge.home
        lines.append(f"  vehicle  {v.autopilot_name} system {v.system}" if v else "  vehicle  no heartbeat yet")
        lines[-1] += f", home {home.lat:.7f} {home.lon:.7f} {home.alt_amsl:.1f} m AMSL" if v and home else ""
        if self.result is not None:
            m = self.result.metrics
            ok = "constraints OK" if self.result.ok else "constraints broken"
            lines.append(
                f"  plan     {self.result.algorithm}: {m.waypoint_count} waypoints, {m.path_length_m:.1f} m, {ok}"
            )
        else:
            lines.append("  plan     none")
        up = self.outcome.upload if self.outcome is not None else None
        lines.append(
            f"  upload   {'verified' if up.verified else 'FAILED'}: {up.vehicle_holds}" if up else "  upload   none"
        )
        running = self.jobs.current if self.jobs.current != "status" else None  # not this one
        waiting = self.jobs.waiting
        lines.append(
            f"  jobs     {'running ' + running if running else 'idle'}"
            + (f"; waiting: {', '.join(waiting)}" if waiting else "")
        )
        changed = self.settings.changed()
        if changed:
            lines.append("  settings " + ", ".join(f"{k}={v}" for k, v in changed.items()))
        return "\n".join(lines)


__all__ = ["USAGE", "Plugin"]

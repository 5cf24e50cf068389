"""``missionplan set``: the planner's and the mission's options, with the CLI's names and defaults.

The planner's come from ``PlanParams`` and the planners' own options (plus ``algo``), the
mission's from ``MissionOptions`` (the file outputs excepted: ``missionplan save`` writes files),
and two of the module's own: how long ``plan`` waits for the vehicle's home and ``upload`` for
the vehicle. Values are typed by the field they set (``none`` clears an optional one); a bad
value is refused with the reason and changes nothing.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields
from typing import Any

from missionplan.errors import BadInput
from missionplan.mission.autopilots import OPTIONS as AUTOPILOTS
from missionplan.mission.items import ALT_FRAMES, END_ACTIONS
from missionplan.planners import ALGORITHMS
from missionplan.planners import OPTIONS as PLANNER_OPTIONS
from missionplan.planning.pipeline import PlanParams
from missionplan.workflow.sequence import FENCES, MissionOptions

FILE_OPTIONS = ("plan_out", "waypoints_out", "volumes_out")  # `missionplan save` writes these
DERIVED = ("return_home",)  # follows from `end`
CHOICES: dict[str, tuple[str, ...]] = {
    "algo": tuple(ALGORITHMS),
    **{name: o.spec.choices for name, o in PLANNER_OPTIONS.items() if o.spec.choices is not None},
    "end": END_ACTIONS,
    "fence": ("none", *FENCES, ",".join(FENCES)),
    "autopilot": tuple(AUTOPILOTS),
    "alt_frame": tuple(ALT_FRAMES),
}
TRUE, FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


@dataclass(frozen=True)
class Setting:
    name: str
    kind: str  # bool, int, float, str
    optional: bool  # None allowed
    default: Any
    group: str  # planner, mission, module

    def parse(self, text: str) -> Any:
        value = text.strip()
        if self.optional and value.lower() in ("none", "auto", "-"):
            return None
        if self.name in CHOICES:
            if value not in CHOICES[self.name]:
                raise BadInput(f"{self.name} must be one of {', '.join(CHOICES[self.name])}, not {value!r}")
            return None if self.name == "fence" and value == "none" else value
        try:
            if self.kind == "bool":
                if value.lower() not in TRUE + FALSE:
                    raise ValueError
                return value.lower() in TRUE
            if self.kind == "int":
                return int(value)
            if self.kind == "float":
                number = float(value)
                if not math.isfinite(number):
                    raise ValueError
                return number
        except ValueError:
            hint = "1 or 0" if self.kind == "bool" else f"a number{' or none' if self.optional else ''}"
            raise BadInput(f"{self.name} must be {hint}, not {value!r}") from None
        return value


def _kind(annotation: Any) -> tuple[str, bool]:
    text = str(annotation).replace(" ", "")
    optional = "|None" in text or "None|" in text
    base = text.replace("|None", "").replace("None|", "")
    return (base if base in ("bool", "int", "float", "str") else "str"), optional


def _default(f: Any) -> Any:
    return f.default if f.default is not MISSING else f.default_factory()


def _table() -> dict[str, Setting]:
    table = {"algo": Setting("algo", "str", False, "astar", "planner")}
    for group, cls in (("planner", PlanParams), ("mission", MissionOptions)):
        for f in fields(cls):
            if f.name in FILE_OPTIONS or f.name in DERIVED:
                continue
            if f.name == "planner_options":  # each planner's own, as it declares them
                for o in PLANNER_OPTIONS.values():
                    table[o.name] = Setting(o.name, o.kind, o.optional, o.default, group)
                continue
            kind, optional = _kind(f.type)
            table[f.name] = Setting(f.name, kind, optional, _default(f), group)
    # UAS zone files, comma-separated (ED-269 or GeoJSON): read once, and again when changed
    table["airspace"] = Setting("airspace", "str", True, None, "module")
    table["home_timeout"] = Setting("home_timeout", "float", False, 30.0, "module")  # plan: wait for home
    table["vehicle_timeout"] = Setting("vehicle_timeout", "float", False, 30.0, "module")  # upload: heartbeat
    return table


SETTINGS = _table()


class Settings:
    """The values in force, by name."""

    def __init__(self) -> None:
        self.values: dict[str, Any] = {s.name: s.default for s in SETTINGS.values()}

    def set(self, name: str, text: str) -> Any:
        key = name.strip().lstrip("-").replace("-", "_")
        setting = SETTINGS.get(key)
        if setting is None:
            raise BadInput(f"no setting {name!r}; `missionplan set` lists them")
        value = setting.parse(text)
        self.values[key] = value
        return value

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def plan_params(self) -> dict[str, Any]:
        """``plan()`` keyword arguments: the planner's settings, and the way home when ``end`` plans it."""
        chosen = {s.name: self.values[s.name] for s in SETTINGS.values() if s.group == "planner" and s.name != "algo"}
        chosen["return_home"] = self.values["end"] in ("home", "rtl")
        chosen["speed"] = self.values["speed"]  # a mission option the zones' flight window is timed with too
        return chosen

    def mission_options(self) -> MissionOptions:
        chosen: dict[str, Any] = {s.name: self.values[s.name] for s in SETTINGS.values() if s.group == "mission"}
        return MissionOptions(**chosen)

    def changed(self) -> dict[str, Any]:
        return {n: v for n, v in self.values.items() if v != SETTINGS[n].default}

    def table(self) -> str:
        rows = [("setting", "value", "default", "")]
        for s in SETTINGS.values():
            value = self.values[s.name]
            rows.append((s.name, _show(value), _show(s.default), "*" if value != s.default else ""))
        width = [max(len(r[i]) for r in rows) for i in range(3)]
        lines = [f"  {r[0]:<{width[0]}}  {r[1]:<{width[1]}}  {r[2]:<{width[2]}} {r[3]}".rstrip() for r in rows]
        return "\n".join([*lines, "  (* changed; `missionplan set NAME VALUE`, none clears an optional one)"])


def _show(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "1" if value else "0"
    return f"{value:g}" if isinstance(value, float) else str(value)


__all__ = ["SETTINGS", "Setting", "Settings"]

"""MAVLink mission items from planned waypoints, and the checks every item passes before it is sent.

One portable list serves PX4, ArduPilot and spec-following vehicles (docs/autopilots.md, the mission protocol):
NAV_TAKEOFF at home's lat/lon (PX4 flies a takeoff with lat/lon 0 towards 0°N 0°E), one
NAV_WAYPOINT per waypoint in GLOBAL_RELATIVE_ALT_INT, and the end action (NAV_LAND at the
goal, or RTL in frame 2, the only frame PX4 accepts for it). ArduPilot's seq 0 is home:
``for_autopilot`` prepends it there rather than losing the takeoff to it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from enum import IntEnum

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class Frame(IntEnum):
    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


class Cmd(IntEnum):
    NAV_WAYPOINT = 16
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


class Autopilot(IntEnum):
    """MAV_AUTOPILOT values that change how a mission is laid out."""

    GENERIC = 0
    ARDUPILOTMEGA = 3
    PX4 = 12


MAV_MISSION_TYPE_FENCE = 1  # MissionItem.mission_type of a fence item (0, the default: a mission item)
END_ACTIONS = ("land", "home", "rtl", "rtl-direct", "none")
# --alt-frame: the frame of the waypoints' altitudes (relative to home, above mean sea level, above the terrain)
ALT_FRAMES = {
    "relative": Frame.GLOBAL_RELATIVE_ALT_INT,
    "amsl": Frame.GLOBAL_INT,
    "terrain": Frame.GLOBAL_TERRAIN_ALT_INT,
}
GLOBAL_FRAMES = {
    Frame.GLOBAL,
    Frame.GLOBAL_RELATIVE_ALT,
    Frame.GLOBAL_INT,
    Frame.GLOBAL_RELATIVE_ALT_INT,
    Frame.GLOBAL_TERRAIN_ALT,
    Frame.GLOBAL_TERRAIN_ALT_INT,
}
NAV_WITH_POSITION = {Cmd.NAV_WAYPOINT, Cmd.NAV_LAND, Cmd.NAV_TAKEOFF}
MAX_ALTITUDE_M = 10_000.0
# The acceptance radius of a waypoint the vehicle must stop at (a hold). PX4 counts a hold down
# from the moment it is inside the item's radius (NAV_ACC_RAD without one) and flies on when the
# time is up, wherever it is: at a 10 m radius and 12 m/s a real PX4 cut a held corner by 1.8 m.
# Inside 1 m it has all but stopped (docs/autopilots.md, "Holds"). ArduCopter ignores the radius.
HOLD_RADIUS_M = 1.0


class MissionError(ValueError):
    """An item that must not be sent; the message names the item."""


@dataclass(frozen=True)
class MissionItem:
    """The fields of MISSION_ITEM_INT. ``x``/``y`` are lat/lon in degrees × 1e7."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    def describe(self) -> str:
        try:
            name = Cmd(self.command).name
        except ValueError:
            name = f"command {self.command}"
        return f"item {self.seq} ({name})"


# MISSION_ITEM_INT's fields in wire order (pymavlink's encode arguments after the target ids),
# and its seven command parameters (param1-4, x, y, z): the one list every reader and writer uses
ITEM_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(MissionItem))
PARAM_FIELDS: tuple[str, ...] = ITEM_FIELDS[ITEM_FIELDS.index("param1") : ITEM_FIELDS.index("z") + 1]
FLOAT_FIELDS = frozenset(f.name for f in fields(MissionItem) if f.type in ("float", float))


@dataclass(frozen=True)
class Mission:
    """A portable mission (no home item) and the home it was planned from."""

    items: list[MissionItem]
    home_lat: float
    home_lon: float

    def __len__(self) -> int:
        return len(self.items)


def to_e7(degrees: float) -> int:
    return round(degrees * 1e7)


def build_mission(
    waypoints_lla: npt.ArrayLike,
    *,
    end: str = "land",
    acceptance_radius: float | None = None,
    speed: float | None = None,
    holds: dict[int, float] | None = None,
    alt_frame: str = "relative",
    altitudes: npt.ArrayLike | None = None,
) -> Mission:
    """Items for the planned waypoints; the first waypoint is home at the start altitude.

    ``alt_frame`` (``ALT_FRAMES``) is the waypoints' frame and ``altitudes`` their altitudes in it
    (default: the waypoints' own, above home); the takeoff and landing stay relative to home.

    ``end``: ``land`` at the last waypoint, ``rtl-direct`` (the autopilot's own RTL: it climbs to
    its return altitude and flies straight home, blind to buildings), or ``none``. A planned way
    home (``home``/``rtl``) is already in the waypoints, so it ends with ``land`` there.
    ``holds`` maps waypoint indices to seconds to hover there (param1); a held waypoint's radius is
    at most ``HOLD_RADIUS_M``, so that PX4 holds at the waypoint rather than on its way in.
    """
    wps = np.asarray(waypoints_lla, float)
    if wps.ndim != 2 or wps.shape[1] != 3 or len(wps) < 2:
        raise MissionError("a mission needs at least a start and a goal waypoint (lat, lon, alt)")
    if end not in ("land", "rtl-direct", "rtl", "none"):
        raise MissionError(f"unknown end action {end!r}; choose from land, rtl-direct, none")
    if alt_frame not in ALT_FRAMES:
        raise MissionError(f"altitude frame must be one of {', '.join(ALT_FRAMES)}, not {alt_frame!r}")
    alts = wps[:, 2] if altitudes is None else np.asarray(altitudes, float)
    if alts.shape != (len(wps),):
        raise MissionError(f"{len(alts)} altitudes for {len(wps)} waypoints")
    home_lat, home_lon, start_alt = (float(v) for v in wps[0])
    nan = float("nan")
    raw: list[tuple[int, int, float, float, float, float, float, float, float]] = []
    raw.append((Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_TAKEOFF, 0.0, 0.0, 0.0, nan, home_lat, home_lon, start_alt))
    if speed is not None:
        raw.append((Frame.MISSION, Cmd.DO_CHANGE_SPEED, 1.0, float(speed), -1.0, 0.0, 0.0, 0.0, 0.0))
    radius = float(acceptance_radius) if acceptance_radius is not None else 0.0
    frame = ALT_FRAMES[alt_frame]
    for index, (lat, lon, _) in enumerate(wps[1:], start=1):
        hold = float((holds or {}).get(index, 0.0))
        held_radius = min(radius, HOLD_RADIUS_M) if radius > 0 else HOLD_RADIUS_M
        raw.append(
            (frame, Cmd.NAV_WAYPOINT, hold, held_radius if hold > 0 else radius, 0.0, nan, lat, lon, float(alts[index]))
        )
    goal_lat, goal_lon = float(wps[-1, 0]), float(wps[-1, 1])
    if end == "land":
        raw.append((Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_LAND, 0.0, 0.0, 0.0, nan, goal_lat, goal_lon, 0.0))
    elif end in ("rtl", "rtl-direct"):
        raw.append((Frame.MISSION, Cmd.NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    items = [
        MissionItem(
            seq=i,
            frame=int(frame),
            command=int(cmd),
            current=1 if i == 0 else 0,
            autocontinue=1,
            param1=p1,
            param2=p2,
            param3=p3,
            param4=p4,
            x=to_e7(lat) if frame != Frame.MISSION else 0,
            y=to_e7(lon) if frame != Frame.MISSION else 0,
            z=float(alt),
        )
        for i, (frame, cmd, p1, p2, p3, p4, lat, lon, alt) in enumerate(raw)
    ]
    mission = Mission(items, home_lat, home_lon)
    validate(mission.items)
    return mission


def validate(items: Sequence[MissionItem]) -> None:
    """Refuse what a vehicle might silently accept (PX4 takes latitude 95° and NaN)."""
    if not items:
        return
    if [it.seq for it in items] != list(range(len(items))):
        raise MissionError("items must be numbered 0..n-1 in order")
    if sum(it.current for it in items) != 1:
        raise MissionError("exactly one item must be marked current")
    for it in items:
        where = it.describe()
        if it.frame not in set(Frame):
            raise MissionError(f"{where}: unknown frame {it.frame}")
        if it.frame == Frame.LOCAL_NED:
            raise MissionError(f"{where}: local frames are not used in missions")
        for name in ("param1", "param2", "param3"):
            if not math.isfinite(getattr(it, name)):
                raise MissionError(f"{where}: {name} is {getattr(it, name)}")
        if math.isinf(it.param4):
            raise MissionError(f"{where}: param4 is infinite")
        if not math.isfinite(it.z) or abs(it.z) > MAX_ALTITUDE_M:
            raise MissionError(f"{where}: altitude {it.z} m is not a usable altitude")
        if it.frame in GLOBAL_FRAMES and it.command in NAV_WITH_POSITION:
            if not -900_000_000 <= it.x <= 900_000_000:
                raise MissionError(f"{where}: latitude {it.lat:g} is outside -90..90")
            if not -1_800_000_000 <= it.y <= 1_800_000_000:
                raise MissionError(f"{where}: longitude {it.lon:g} is outside -180..180")
            if it.x == 0 and it.y == 0:
                raise MissionError(f"{where}: position 0,0 (a vehicle would fly towards 0°N 0°E)")
        if it.command == Cmd.NAV_RETURN_TO_LAUNCH and it.frame != Frame.MISSION:
            raise MissionError(f"{where}: RTL must be in frame 2 (MAV_FRAME_MISSION); PX4 refuses others")


def for_autopilot(mission: Mission, autopilot: int, home_alt_amsl: float = 0.0) -> list[MissionItem]:
    """The items as this autopilot numbers them: ArduPilot's seq 0 is home, others have none."""
    if autopilot != Autopilot.ARDUPILOTMEGA:
        return list(mission.items)
    home = MissionItem(
        seq=0,
        frame=int(Frame.GLOBAL),
        command=int(Cmd.NAV_WAYPOINT),
        current=1,
        autocontinue=1,
        param1=0.0,
        param2=0.0,
        param3=0.0,
        param4=0.0,
        x=to_e7(mission.home_lat),
        y=to_e7(mission.home_lon),
        z=float(home_alt_amsl),
    )
    shifted = [replace(it, seq=it.seq + 1, current=0) for it in mission.items]
    return [home, *shifted]

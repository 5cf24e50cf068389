"""The mission and upload options, ``MissionOptions``: the CLI's names and defaults, one dataclass.

Its own module because both the workflow (``sequence.run_mission``) and its steps
(``steps.WorkflowRecord``) hold them: neither has to import the other for them.
"""

from __future__ import annotations

from dataclasses import dataclass

from missionplan.errors import BadInput
from missionplan.mission.autopilots import OPTIONS as AUTOPILOTS
from missionplan.mission.items import ALT_FRAMES, END_ACTIONS
from missionplan.vehicle.protocol.common import TransferSettings

FENCES = ("corridor", "zones")


@dataclass
class MissionOptions:
    """The CLI's mission and upload options, with its names and defaults."""

    end: str = "land"  # land | home | rtl | rtl-direct | none
    acceptance_radius: float | None = None
    speed: float | None = None
    alt_frame: str = "relative"  # relative | amsl | terrain: the waypoints' altitude frame
    rtl_alt: float | None = None  # the failsafe RTL's altitude; None: the vehicle's parameter, else the default
    set_rtl_alt: bool = False
    set_wp_radius: bool = False
    # what the vehicle is sent as its fence: () none, "corridor" the route's corridor, "zones" the
    # zones' exclusions, or both; a name, "corridor,zones" or a sequence of names
    fence: tuple[str, ...] | str | None = ()
    fence_width: float | None = None  # metres each side; None: the clearance kept plus 5 m
    fence_enable: bool = False
    volumes_out: str | None = None  # GeoJSON of the operational volumes
    force: bool = False
    autopilot: str = "auto"  # auto | px4 | ardupilot | generic: the mission layout
    timeout: float = TransferSettings().timeout
    retries: int = TransferSettings().retries
    plan_out: str | None = None
    waypoints_out: str | None = None

    def __post_init__(self) -> None:
        self.fence = fence_parts(self.fence)

    def check(self) -> None:
        if self.end not in END_ACTIONS:
            raise BadInput(f"end must be one of {', '.join(END_ACTIONS)}, not {self.end!r}")
        self.fence = fence_parts(self.fence)
        if unknown := [f for f in self.fence if f not in FENCES]:
            raise BadInput(f"fence must be none, {' or '.join(FENCES)} or both, not {', '.join(map(repr, unknown))}")
        if self.alt_frame not in ALT_FRAMES:
            raise BadInput(f"alt frame must be one of {', '.join(ALT_FRAMES)}, not {self.alt_frame!r}")
        if self.autopilot not in AUTOPILOTS:
            raise BadInput(f"autopilot must be one of {', '.join(AUTOPILOTS)}, not {self.autopilot!r}")
        if not self.timeout > 0 or self.retries < 0:
            raise BadInput("timeout must be positive and retries at least 0")

    @property
    def fences(self) -> tuple[str, ...]:
        return fence_parts(self.fence)

    @property
    def settings(self) -> TransferSettings:
        return TransferSettings(timeout=self.timeout, retries=self.retries)

    @property
    def return_home(self) -> bool:
        """What ``plan(return_home=...)`` must be for this end action: the way back is planned."""
        return self.end in ("home", "rtl")

    @property
    def wants_mission(self) -> bool:
        """Whether the mission is built without a vehicle: for its files, or to refuse a lone parameter flag."""
        return bool(
            self.plan_out
            or self.waypoints_out
            or self.volumes_out
            or self.fence
            or self.set_wp_radius
            or self.fence_enable
        )


def fence_parts(fence: tuple[str, ...] | list[str] | str | None) -> tuple[str, ...]:
    """``--fence`` as a tuple of names: None and "none" are none, "corridor,zones" is both."""
    names = [fence] if isinstance(fence, str) else list(fence or ())
    parts = [p.strip() for name in names for p in name.replace("+", ",").split(",")]
    return tuple(dict.fromkeys(p for p in parts if p and p != "none"))

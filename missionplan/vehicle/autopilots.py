"""The one table of autopilots: MAV_AUTOPILOT id, the name users and the emulator give it, the
name reports print, and MAVSDK's own number for it (``mavsdk.System.autopilot_type()``).

Everything else (the ``--autopilot`` choices, the dialect names the RTL check keys its
parameters by, the names in upload reports) is derived from it.
"""

from __future__ import annotations

from dataclasses import dataclass

from missionplan.mission import Autopilot


@dataclass(frozen=True)
class AutopilotName:
    id: int  # MAV_AUTOPILOT
    option: str  # --autopilot value; for PX4 and ArduPilot also the emulator's dialect
    label: str  # as reports print it
    mavsdk: int  # MAVSDK's Autopilot enum value
    # how PARAM_VALUE / PARAM_SET carry an integer parameter (MAVLink's parameter protocol):
    # its bytes in the float field (PX4: mavlink_parameters.cpp copies them with param_set and
    # refuses a PARAM_SET whose type differs from the parameter's), or its value cast to float
    # (ArduPilot: GCS_Param.cpp converts with set_float and ignores the type sent)
    param_bytewise: bool = False


TABLE = (
    AutopilotName(int(Autopilot.PX4), "px4", "PX4", 1, param_bytewise=True),
    AutopilotName(int(Autopilot.ARDUPILOTMEGA), "ardupilot", "ArduPilot", 2),
    AutopilotName(int(Autopilot.GENERIC), "generic", "generic (spec)", 3),
)
DIALECTS = ("ardupilot", "px4")  # autopilots with their own layout, parameters and quirks

# --autopilot: "auto" takes the vehicle's HEARTBEAT
OPTIONS: dict[str, int | None] = {"auto": None, **{a.option: a.id for a in TABLE}}


def label(autopilot: int) -> str:
    return next((a.label for a in TABLE if a.id == autopilot), f"autopilot {autopilot}")


def dialect(autopilot: int | None) -> str | None:
    """``ardupilot`` or ``px4``; None for spec-following and unknown autopilots."""
    name = next((a.option for a in TABLE if a.id == autopilot), None)
    return name if name in DIALECTS else None


def param_bytewise(autopilot: int | None) -> bool:
    """Whether the autopilot packs integer parameters' bytes into PARAM_VALUE's float (else it casts)."""
    return next((a.param_bytewise for a in TABLE if a.id == autopilot), False)


def from_mavsdk(value: int) -> int:
    """MAV_AUTOPILOT for MAVSDK's autopilot number (unknown ones are taken as spec-following)."""
    return next((a.id for a in TABLE if a.mavsdk == value), int(Autopilot.GENERIC))

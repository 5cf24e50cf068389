"""The one table of autopilots: MAV_AUTOPILOT id, the name users and the emulator give it, the
name reports print, MAVSDK's own number for it (``mavsdk.System.autopilot_type()``), and the
names of the parameters the product reads and sets on each (return altitude, waypoint radius,
fence), with the vehicle types (MAV_TYPE) those depend on and how many fence vertices each stores.

Everything else (the ``--autopilot`` choices, the dialect names the RTL check keys its
parameters by, the names in upload reports, the parameters the workflow and the vehicle layer
read and set) is derived from it. It is neutral MAVLink knowledge, below both the planning side
(``rtl``, ``fence``) and the vehicle layer, and imports nothing but ``mission``.
"""

from __future__ import annotations

from dataclasses import dataclass

from missionplan.mission.items import Autopilot

# MAV_TYPE (MAVLink common.xml): the vehicle types the tables below tell apart
MAV_TYPE_FIXED_WING = 1
MAV_TYPE_QUADROTOR = 2  # what a vehicle whose type is not known is taken to be
MAV_TYPE_GROUND_ROVER, MAV_TYPE_SURFACE_BOAT = 10, 11
MAV_TYPE_VTOL = range(19, 26)  # MAV_TYPE_VTOL_* (an ArduPlane QuadPlane reports one of these, or 1)

Param = tuple[str, float]  # a parameter's name and its units per metre


@dataclass(frozen=True)
class FenceParams:
    """The parameters that switch an uploaded polygon fence on and say what a breach does."""

    action: str  # the breach action
    ceiling: str  # the altitude ceiling, metres
    kind: str | None = None  # which fences act (a bit mask), if the autopilot has one
    enable: str | None = None  # the switch, if the autopilot has one (PX4: a fence acts unless its action is 0)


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
    # the failsafe RTL's altitude above home (ArduPilot RTL_ALT in cm, default 15 m; PX4
    # RTL_RETURN_ALT in m, default 30 m) and its default in metres
    return_alt: Param | None = None
    default_return_alt_m: float | None = None
    # the waypoint acceptance radius a multicopter flies (ArduCopter WPNAV_RADIUS in cm; PX4
    # NAV_ACC_RAD in m), and on ArduPlane and Rover builds (WP_RADIUS in m)
    wp_radius: Param | None = None
    wp_radius_plane_rover: Param | None = None
    fence: FenceParams | None = None
    # the most polygon fence vertices it stores: a multicopter's, and a Plane or Rover build's
    fence_vertices: int | None = None
    fence_vertices_plane_rover: int | None = None


ARDUCOPTER_MAX_VERTICES = 69  # (560 bytes - 4 header - 2 type/count - 1 end marker) // 8
ARDUPLANE_MAX_VERTICES = 83  # (672 - 7) // 8; Rover shares Plane's layout
PX4_MAX_VERTICES = 63  # MAX_COUNT[FENCE] on PX4 releases (64 on main)

TABLE = (
    AutopilotName(
        int(Autopilot.PX4),
        "px4",
        "PX4",
        1,
        param_bytewise=True,
        return_alt=("RTL_RETURN_ALT", 1.0),
        default_return_alt_m=30.0,
        wp_radius=("NAV_ACC_RAD", 1.0),
        fence=FenceParams(action="GF_ACTION", ceiling="GF_MAX_VER_DIST"),
        fence_vertices=PX4_MAX_VERTICES,
    ),
    AutopilotName(
        int(Autopilot.ARDUPILOTMEGA),
        "ardupilot",
        "ArduPilot",
        2,
        return_alt=("RTL_ALT", 100.0),
        default_return_alt_m=15.0,
        wp_radius=("WPNAV_RADIUS", 100.0),
        wp_radius_plane_rover=("WP_RADIUS", 1.0),
        fence=FenceParams(action="FENCE_ACTION", ceiling="FENCE_ALT_MAX", kind="FENCE_TYPE", enable="FENCE_ENABLE"),
        fence_vertices=ARDUCOPTER_MAX_VERTICES,
        fence_vertices_plane_rover=ARDUPLANE_MAX_VERTICES,
    ),
    AutopilotName(int(Autopilot.GENERIC), "generic", "generic (spec)", 3),
)
DIALECTS = ("ardupilot", "px4")  # autopilots with their own layout, parameters and quirks

# --autopilot: "auto" takes the vehicle's HEARTBEAT
OPTIONS: dict[str, int | None] = {"auto": None, **{a.option: a.id for a in TABLE}}


def entry(autopilot: int | None) -> AutopilotName | None:
    return next((a for a in TABLE if a.id == autopilot), None)


def by_dialect(dialect: str) -> AutopilotName:
    """The entry for ``ardupilot`` or ``px4``."""
    return next(a for a in TABLE if a.option == dialect)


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


def is_arduplane(vehicle_type: int) -> bool:
    """ArduPlane's HEARTBEAT type: fixed wing, or a VTOL type for a QuadPlane with Q_MAV_TYPE set."""
    return vehicle_type == MAV_TYPE_FIXED_WING or vehicle_type in MAV_TYPE_VTOL


def _plane_or_rover(vehicle_type: int) -> bool:
    return is_arduplane(vehicle_type) or vehicle_type in (MAV_TYPE_GROUND_ROVER, MAV_TYPE_SURFACE_BOAT)


def return_alt_param(dialect: str | None) -> Param | None:
    """The failsafe RTL's altitude parameter, (name, units per metre); None for other autopilots."""
    return by_dialect(dialect).return_alt if dialect in DIALECTS else None


def default_return_alt(dialect: str) -> float:
    """The autopilot's default failsafe RTL altitude, metres above home."""
    value = by_dialect(dialect).default_return_alt_m
    assert value is not None, f"{dialect} has a default return altitude in TABLE"
    return value


def wp_radius_param(autopilot: int, vehicle_type: int) -> Param | None:
    """The parameter a vehicle's waypoint acceptance radius comes from: (name, units per metre)."""
    found = entry(autopilot)
    if found is None:
        return None
    if found.wp_radius_plane_rover is not None and _plane_or_rover(vehicle_type):
        return found.wp_radius_plane_rover
    return found.wp_radius


def fence_params(autopilot: int | None) -> FenceParams | None:
    """The fence's parameters on this autopilot; None for one whose are not known."""
    found = entry(autopilot)
    return found.fence if found is not None else None


def vertex_limit(autopilot: int | None = None, vehicle_type: int = MAV_TYPE_QUADROTOR) -> int:
    """The most polygon vertices the autopilot stores; the smallest of them when it is not known."""
    found = entry(autopilot)
    if found is None or found.fence_vertices is None:
        return min(a.fence_vertices for a in TABLE if a.fence_vertices is not None)
    if found.fence_vertices_plane_rover is not None and is_arduplane(vehicle_type):
        return found.fence_vertices_plane_rover
    return found.fence_vertices

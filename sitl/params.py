"""The few vehicle parameters the planner reads and sets, in each autopilot's own units.

ArduPilot Copter: RTL_ALT and WPNAV_RADIUS in centimetres, WPNAV_ACCEL(_C) in cm/s². PX4:
RTL_RETURN_ALT and NAV_ACC_RAD in metres, MPC_ACC_HOR in m/s², MPC_JERK_AUTO in m/s³. Read with
PARAM_REQUEST_READ (by name or index) or PARAM_REQUEST_LIST, set with PARAM_SET; every change is
answered with the new PARAM_VALUE.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from sitl import ardupilot, px4
from sitl.faults import Radio
from sitl.wire import mav

# NAV_ACC_RAD: navigator_params.c defines 10 m, but rc.mc_defaults sets 2 m for every multicopter.
# The corner model (sitl.cornering) reads WPNAV_ACCEL / WPNAV_ACCEL_C (AC_WPNav: 250 cm/s², 0 = twice
# WPNAV_ACCEL) and MPC_ACC_HOR / MPC_JERK_AUTO / MPC_XY_TRAJ_P (mc_pos_control params: 3, 4, 0.5).
ARDUPILOT = {"RTL_ALT": 1500.0, "WPNAV_RADIUS": 200.0, "WPNAV_ACCEL": 250.0, "WPNAV_ACCEL_C": 0.0}
PX4 = {"RTL_RETURN_ALT": 30.0, "NAV_ACC_RAD": 2.0, "MPC_ACC_HOR": 3.0, "MPC_JERK_AUTO": 4.0, "MPC_XY_TRAJ_P": 0.5}
DEFAULTS = {  # with each autopilot's fence parameters (AC_Fence, geofence_params)
    "ardupilot": {**ARDUPILOT, **ardupilot.FENCE_PARAMETERS},
    "px4": {**PX4, **px4.FENCE_PARAMETERS},
}


# MAV_PARAM_TYPE of each parameter, from its declaration: ArduCopter's Parameters.h (AP_Int32
# rtl_altitude), AC_WPNav.h (AP_Float), AC_Fence.h (AP_Int8 _enabled, _configured_fences, _action;
# AP_Float _alt_max, _circle_radius, _margin); PX4's PARAM_DEFINE_INT32 / _FLOAT (geofence_params.c:
# GF_ACTION is an integer). Every other parameter here is a float.
INT8, INT32, REAL32 = mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_REAL32
TYPES = {
    "ardupilot": {"RTL_ALT": INT32, "FENCE_ENABLE": INT8, "FENCE_TYPE": INT8, "FENCE_ACTION": INT8},
    "px4": {"GF_ACTION": INT32},
}
INT_LIMITS = {INT8: (-128, 127), INT32: (-(2**31), 2**31 - 1)}


def _name(raw: Any) -> str:
    text = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
    return text.rstrip("\x00")


class Parameters:
    def __init__(self, radio: Radio, dialect: str, rtl_altitude: float | None = None) -> None:
        self.radio = radio
        self.dialect = dialect
        self.values: dict[str, float] = dict(DEFAULTS[dialect])
        if rtl_altitude is not None:
            if dialect == "ardupilot":
                self.values["RTL_ALT"] = rtl_altitude * 100.0
            else:
                self.values["RTL_RETURN_ALT"] = rtl_altitude

    @property
    def rtl_altitude(self) -> float:
        """The altitude RTL climbs to, metres above home."""
        if self.dialect == "ardupilot":
            return self.values["RTL_ALT"] / 100.0
        return self.values["RTL_RETURN_ALT"]

    @property
    def acceptance_radius(self) -> float:
        """The waypoint radius when an item gives none, metres."""
        if self.dialect == "ardupilot":
            return self.values["WPNAV_RADIUS"] / 100.0
        return self.values["NAV_ACC_RAD"]

    @property
    def waypoint_accel(self) -> float:
        """Horizontal acceleration on waypoint legs, m/s² (WPNAV_ACCEL, MPC_ACC_HOR)."""
        if self.dialect == "ardupilot":
            return self.values["WPNAV_ACCEL"] / 100.0
        return self.values["MPC_ACC_HOR"]

    def on_read(self, msg: Any, src: tuple[int, int], now: float) -> None:
        name = _name(msg.param_id)
        names = list(self.values)
        if not name and 0 <= msg.param_index < len(names):
            name = names[msg.param_index]
        if name in self.values:
            self._send(name)

    def on_list(self, msg: Any, src: tuple[int, int], now: float) -> None:
        for name in self.values:
            self._send(name)

    def kind(self, name: str) -> int:
        return int(TYPES[self.dialect].get(name, REAL32))

    def on_set(self, msg: Any, src: tuple[int, int], now: float) -> None:
        """ArduPilot (``AP_Param::set_float``): the float is the value whatever type was sent;
        an integer is truncated after adding 0.01 away from zero, then clamped to its type.
        PX4 (``mavlink_parameters.cpp``): a PARAM_SET of another type than the parameter's is
        ignored with no answer ("param types mismatch"); an integer's bytes are the float's."""
        name = _name(msg.param_id)
        if name not in self.values:
            return
        kind = self.kind(name)
        if self.dialect == "px4":
            if int(msg.param_type) != kind:
                return
            value = float(_float_bits_as_int(msg.param_value)) if kind != REAL32 else float(msg.param_value)
        else:
            value = float(msg.param_value)
            if not math.isfinite(value):
                return
            if kind != REAL32:
                low, high = INT_LIMITS[kind]
                value = float(min(max(math.trunc(value + math.copysign(0.01, value)), low), high))
        self.values[name] = value
        self._send(name)

    def _send(self, name: str) -> None:
        names = list(self.values)
        kind = self.kind(name)
        value = self.values[name]
        wire = _int_as_float_bits(round(value)) if self.dialect == "px4" and kind != REAL32 else value
        self.radio.send(self.radio.mav.param_value_encode(name.encode(), wire, kind, len(names), names.index(name)))


def _float_bits_as_int(value: float) -> int:
    return int(struct.unpack("<i", struct.pack("<f", value))[0])


def _int_as_float_bits(value: int) -> float:
    return float(struct.unpack("<f", struct.pack("<i", value))[0])

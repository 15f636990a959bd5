"""Flight-mode names as each autopilot names them, and small attitude helpers.

PX4: MAVLink ``custom_mode`` is main mode (bits 16-23) and sub mode (bits 24-31)
(PX4-Autopilot src/modules/commander/px4_custom_mode.h); names from
:func:`mavtraj.link.mavlink_link.px4_mode_name`. ULog ``vehicle_status.nav_state`` numbers are
PX4-Autopilot msg/VehicleStatus.msg ``NAVIGATION_STATE_*``, given the same names.
ArduPilot: mode numbers per vehicle (ArduCopter/mode.h, ArduPlane/mode.h, Rover/mode.h) via
pymavlink's mode tables.
"""

from __future__ import annotations

import math

from pymavlink import mavutil

from mavtraj.link.mavlink_link import px4_mode_name

__all__ = [
    "ardupilot_mode_name",
    "is_guided",
    "mavlink_mode_name",
    "px4_nav_state_name",
    "quat_to_euler",
]

M = mavutil.mavlink

_PX4_NAV_STATES = {
    0: "MANUAL",
    1: "ALTCTL",
    2: "POSCTL",
    3: "AUTO.MISSION",
    4: "AUTO.LOITER",
    5: "AUTO.RTL",
    6: "POSITION_SLOW",
    10: "ACRO",
    12: "DESCEND",
    13: "TERMINATION",
    14: "OFFBOARD",
    15: "STABILIZED",
    17: "AUTO.TAKEOFF",
    18: "AUTO.LAND",
    19: "AUTO.FOLLOW_TARGET",
    20: "AUTO.PRECLAND",
    21: "ORBIT",
    22: "AUTO.VTOL_TAKEOFF",
}


def px4_nav_state_name(nav_state: int) -> str:
    if 23 <= nav_state <= 30:
        return f"EXTERNAL{nav_state - 22}"
    return _PX4_NAV_STATES.get(nav_state, f"NAV_STATE{nav_state}")


def ardupilot_mode_name(mav_type: int | None, number: int) -> str:
    """ArduPilot's own name for mode ``number`` on a vehicle of ``mav_type`` (Copter if None)."""
    mapping = mavutil.mode_mapping_bynumber(M.MAV_TYPE_QUADROTOR if mav_type is None else mav_type)
    if mapping is None:
        mapping = mavutil.mode_mapping_acm
    return str(mapping.get(number, f"MODE{number}"))


def mavlink_mode_name(autopilot: int, mav_type: int, base_mode: int, custom_mode: int) -> str:
    if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"BASE_MODE{base_mode}"
    if autopilot == M.MAV_AUTOPILOT_PX4:
        return px4_mode_name(custom_mode)
    if autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ardupilot_mode_name(mav_type, custom_mode)
    return f"MODE{custom_mode}"


def is_guided(mode: str) -> bool:
    """The mode in which a companion computer flies: PX4 OFFBOARD, ArduPilot GUIDED."""
    return mode in ("OFFBOARD", "GUIDED")


def quat_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] (ZYX) of a body-FRD-to-NED quaternion."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw

# mypy: disable-error-code="no-any-return"
# (pymavlink enums are untyped module attributes: every MAV_RESULT_* is Any to mypy)
"""PX4-like mock autopilot (offboard rules as PX4 main, Feb 2025, behaved in SITL/SIH).

Modes (HEARTBEAT.custom_mode = main << 16 | sub << 24): POSCTL (3), ALTCTL (2),
OFFBOARD (6), AUTO (4) with sub TAKEOFF 2, LOITER 3 ("HOLD"), RTL 5, LAND 6. Boots in
HOLD. The offboard rules follow ``src/modules/mavlink/mavlink_receiver.cpp``
(SET_POSITION_TARGET_LOCAL_NED: LOCAL_NED per type_mask; BODY_NED velocity rotated by
yaw, acceleration by the attitude, position ignored; other frames refused with a
STATUSTEXT; FORCE with acceleration refused) and the observed commander behaviour in
``shared/DESIGN.md``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from pymavlink.dialects.v20 import common

from sitl_mocks.base import MockAutopilot, ParamSpec, iparam
from sitl_mocks.physics import NAN, Target, VehicleSim, hold_target
from sitl_mocks.posctl_px4 import PX4_INT_PARAMS, PX4_PARAM_DEFAULTS, Px4PosControl

__all__ = ["PX4_MODES", "Px4Mock"]

# PX4 main modes (px4_custom_mode.h) and AUTO sub modes
_MAIN_MANUAL, _MAIN_ALTCTL, _MAIN_POSCTL, _MAIN_AUTO, _MAIN_ACRO, _MAIN_OFFBOARD = 1, 2, 3, 4, 5, 6
_SUB_TAKEOFF, _SUB_LOITER, _SUB_MISSION, _SUB_RTL, _SUB_LAND = 2, 3, 4, 5, 6

#: mode name -> (main mode, sub mode)
PX4_MODES: dict[str, tuple[int, int]] = {
    "ALTCTL": (_MAIN_ALTCTL, 0),
    "POSCTL": (_MAIN_POSCTL, 0),
    "OFFBOARD": (_MAIN_OFFBOARD, 0),
    "TAKEOFF": (_MAIN_AUTO, _SUB_TAKEOFF),
    "HOLD": (_MAIN_AUTO, _SUB_LOITER),
    "RTL": (_MAIN_AUTO, _SUB_RTL),
    "LAND": (_MAIN_AUTO, _SUB_LAND),
}
_MODE_BY_CODE = {v: k for k, v in PX4_MODES.items()}

FORCE_ARM_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces (PX4 and ArduPilot)
STREAM_GAP_S = 0.5  # a gap longer than this breaks the "> 2 Hz" proof of life
STREAM_ESTABLISHED_S = 1.0  # setpoints must have streamed this long before arming in OFFBOARD
DISARM_PREFLIGHT_S = 10.0  # COM_DISARM_PRFLT: armed on the ground without taking off
DISARM_LAND_S = 2.0  # COM_DISARM_LAND
LAND_SPEED_M_S = 0.7  # MPC_LAND_SPEED
NO_RC_SINK_M_S = 1.0  # observed: POSCTL failsafe without RC sinks at about 1 m/s
_COM_OBL_RC_ACT_MODES = {0: "POSCTL", 1: "ALTCTL", 2: "POSCTL", 3: "RTL", 4: "LAND", 5: "HOLD"}

_T = common
_POS_BITS = (
    _T.POSITION_TARGET_TYPEMASK_X_IGNORE,
    _T.POSITION_TARGET_TYPEMASK_Y_IGNORE,
    _T.POSITION_TARGET_TYPEMASK_Z_IGNORE,
)
_VEL_BITS = (
    _T.POSITION_TARGET_TYPEMASK_VX_IGNORE,
    _T.POSITION_TARGET_TYPEMASK_VY_IGNORE,
    _T.POSITION_TARGET_TYPEMASK_VZ_IGNORE,
)
_ACC_BITS = (
    _T.POSITION_TARGET_TYPEMASK_AX_IGNORE,
    _T.POSITION_TARGET_TYPEMASK_AY_IGNORE,
    _T.POSITION_TARGET_TYPEMASK_AZ_IGNORE,
)


class Px4Mock(MockAutopilot):
    """A PX4-like autopilot on a MAVLink link (default ``udpin:127.0.0.1:0``)."""

    DIALECT = common
    AUTOPILOT_NAME = "px4"
    DEFAULT_LINK = "udpin:127.0.0.1:0"
    DEFAULT_READY_DELAY_S = 1.0
    PARAM_BYTEWISE = True
    DEFAULT_RATES_HZ: ClassVar[dict[str, float]] = {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 2.0,
        "EXTENDED_SYS_STATE": 2.0,
        "LOCAL_POSITION_NED": 50.0,
        "ODOMETRY": 30.0,
        "ATTITUDE": 25.0,
        "ATTITUDE_QUATERNION": 10.0,
        "GLOBAL_POSITION_INT": 10.0,
        "GPS_RAW_INT": 5.0,
        "HOME_POSITION": 0.5,
        "SYSTEM_TIME": 1.0,
        "POSITION_TARGET_LOCAL_NED": 10.0,
    }
    PARAMS = (
        ParamSpec("COM_OF_LOSS_T", 1.0),
        ParamSpec("COM_OBL_RC_ACT", 0, is_int=True),
        ParamSpec("COM_OBC_LOSS_T", 5.0),
        ParamSpec("MIS_TAKEOFF_ALT", 2.5),
        ParamSpec("COM_DISARM_PRFLT", DISARM_PREFLIGHT_S),
        ParamSpec("MPC_LAND_SPEED", LAND_SPEED_M_S),
        # position controller (sitl_mocks.posctl_px4), real names and defaults
        *(
            ParamSpec(name, value, is_int=name in PX4_INT_PARAMS)
            for name, value in PX4_PARAM_DEFAULTS.items()
        ),
    )

    def _make_vehicle(self) -> VehicleSim:
        sim = super()._make_vehicle()
        vp = self.vehicle_params
        hover = vp.mass_kg * vp.gravity_m_s2 / vp.max_thrust_n
        # PositionControl + attitude response, reading the served parameters every step
        sim.controller = Px4PosControl(self._params, hover_thrust=hover)
        return sim

    # ------------------------------------------------------------------ state
    def _on_boot(self) -> None:
        self.armed = False
        self._mode = "HOLD"
        self._offboard_intent = False
        self._failsafe = False
        self._rc_connected = False
        self._took_off = False
        self._landed_since_s: float | None = None
        self._last_sp_s: float | None = None
        self._stream_start_s = 0.0
        self._setpoint: Target | None = None
        self._hold_pos = self.hold_here()
        self._takeoff_down_m = self.sim.ground_down_m - 2.5
        self._rtl_phase = ""
        self._last_companion_hb_s: float | None = None
        self._companion_lost = False
        self._last_target_echo = None
        if self.options.start_airborne and self._t_s == 0.0:
            self.armed = True
            self._arm_t_s = -10.0
            self._took_off = True

    def mode_name(self) -> str:
        return self._mode

    def _mav_autopilot(self) -> int:
        return self.m.MAV_AUTOPILOT_PX4

    def _custom_mode(self) -> int:
        main, sub = PX4_MODES[self._mode]
        return (main << 16) | (sub << 24)

    def _base_mode_extra(self) -> int:
        m = self.m
        extra = m.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self._mode in ("POSCTL", "ALTCTL"):
            extra |= m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            extra |= m.MAV_MODE_FLAG_GUIDED_ENABLED
            if self._mode != "OFFBOARD":
                extra |= m.MAV_MODE_FLAG_AUTO_ENABLED
        return extra

    def _set_mode(self, mode: str) -> None:
        if mode == self._mode:
            return
        self._mode = mode
        self._hold_pos = self.hold_here()
        if mode == "TAKEOFF":
            self._takeoff_down_m = self.home_ned_m()[2] - self._params["MIS_TAKEOFF_ALT"]
        if mode == "RTL":
            self._rtl_phase = "return"
        self._counters[f"mode_{mode}"] += 1

    # ------------------------------------------------------------------ stream rules
    def _stream_live(self) -> bool:
        return self._last_sp_s is not None and self._t_s - self._last_sp_s <= STREAM_GAP_S

    def _stream_established(self) -> bool:
        return self._stream_live() and self._t_s - self._stream_start_s >= STREAM_ESTABLISHED_S

    def _armable(self) -> bool:
        if not self.ready or self._mode in ("LAND", "RTL"):
            return False
        if self._mode == "OFFBOARD" and not self._stream_established():
            return False
        return not (self._mode in ("POSCTL", "ALTCTL") and not self._rc_connected)

    # ------------------------------------------------------------------ SYS_STATUS
    def _msg_sys_status(self) -> Any:
        m = self.m
        present = (
            m.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | m.MAV_SYS_STATUS_SENSOR_3D_MAG
            | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | m.MAV_SYS_STATUS_SENSOR_GPS
            | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | m.MAV_SYS_STATUS_LOGGING
            | m.MAV_SYS_STATUS_SENSOR_BATTERY
        )
        enabled = present | m.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        health = (
            m.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | m.MAV_SYS_STATUS_SENSOR_3D_MAG
            | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | m.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
            | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | m.MAV_SYS_STATUS_AHRS
            | m.MAV_SYS_STATUS_LOGGING
            | m.MAV_SYS_STATUS_SENSOR_BATTERY
            | m.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE
        )
        if self.ready:
            health |= m.MAV_SYS_STATUS_SENSOR_GPS
        if self._armable() or self.armed:
            health |= m.MAV_SYS_STATUS_PREARM_CHECK
        if self._rc_connected:
            present |= m.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
            health |= m.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        return m.MAVLink_sys_status_message(
            present, enabled, health, 250, 16200, 100, 90, 0, 0, 0, 0, 0, 0
        )

    def _msg_autopilot_version(self) -> Any:
        m = self.m
        caps = (
            m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        )
        sw = (1 << 24) | (15 << 16) | (0 << 8) | m.FIRMWARE_VERSION_TYPE_OFFICIAL
        return m.MAVLink_autopilot_version_message(
            caps, sw, sw, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x4D4F434B00000000 + self.system_id
        )

    def _landed_state(self) -> int:
        m = self.m
        if self.sim.landed:
            return m.MAV_LANDED_STATE_ON_GROUND
        if self._mode == "LAND" or (self._mode == "RTL" and self._rtl_phase == "land"):
            return m.MAV_LANDED_STATE_LANDING
        if self._mode == "TAKEOFF":
            return m.MAV_LANDED_STATE_TAKEOFF
        return m.MAV_LANDED_STATE_IN_AIR

    # ------------------------------------------------------------------ messages
    def _on_client_heartbeat(self, msg: Any) -> None:
        m = self.m
        comp = msg.get_srcComponent()
        if msg.type == m.MAV_TYPE_ONBOARD_CONTROLLER or (
            m.MAV_COMP_ID_ONBOARD_COMPUTER <= comp <= m.MAV_COMP_ID_ONBOARD_COMPUTER4
        ):
            if self._companion_lost:
                self.statustext("Connection to mission computer regained", m.MAV_SEVERITY_INFO)
            self._companion_lost = False
            self._last_companion_hb_s = self._t_s

    def _on_set_position_target_local_ned(self, msg: Any) -> None:
        m = self.m
        if not self._targets_me(msg):
            return
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if frame == m.MAV_FRAME_LOCAL_NED:
            pos = tuple(
                NAN if mask & b else v
                for b, v in zip(_POS_BITS, (msg.x, msg.y, msg.z), strict=True)
            )
            vel = tuple(
                NAN if mask & b else v
                for b, v in zip(_VEL_BITS, (msg.vx, msg.vy, msg.vz), strict=True)
            )
            acc = tuple(
                NAN if mask & b else v
                for b, v in zip(_ACC_BITS, (msg.afx, msg.afy, msg.afz), strict=True)
            )
        elif frame == m.MAV_FRAME_BODY_NED:
            pos = (NAN, NAN, NAN)
            if any(mask & b for b in _VEL_BITS):
                vel = (NAN, NAN, NAN)
            else:
                c, s = math.cos(self.sim.yaw_rad), math.sin(self.sim.yaw_rad)
                vel = (c * msg.vx - s * msg.vy, s * msg.vx + c * msg.vy, msg.vz)
            if any(mask & b for b in _ACC_BITS):
                acc = (NAN, NAN, NAN)
            else:
                acc = self.sim.body_to_ned((msg.afx, msg.afy, msg.afz))
        else:
            self._counters["setpoint_frame_unsupported"] += 1
            self.statustext(
                f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported",
                m.MAV_SEVERITY_CRITICAL,
            )
            return
        has_acc = not all(math.isnan(a) for a in acc)
        if has_acc and mask & m.POSITION_TARGET_TYPEMASK_FORCE_SET:
            self._counters["setpoint_force_unsupported"] += 1
            self.statustext(
                "SET_POSITION_TARGET_LOCAL_NED force not supported", m.MAV_SEVERITY_CRITICAL
            )
            return
        if all(math.isnan(x) for x in (*pos, *vel, *acc)):
            self._counters["setpoint_invalid"] += 1
            self.statustext("SET_POSITION_TARGET_LOCAL_NED invalid", m.MAV_SEVERITY_CRITICAL)
            return
        yaw = NAN if mask & m.POSITION_TARGET_TYPEMASK_YAW_IGNORE else msg.yaw
        yaw_rate = NAN if mask & m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else msg.yaw_rate
        t = self._t_s
        if self._last_sp_s is None or t - self._last_sp_s > STREAM_GAP_S:
            self._stream_start_s = t
        self._last_sp_s = t
        self._counters["setpoints"] += 1
        self._setpoint = Target(pos, vel, acc, yaw, yaw_rate)  # type: ignore[arg-type]
        self._last_target_echo = m.MAVLink_position_target_local_ned_message(
            self.boot_time_ms(),
            frame,
            mask,
            msg.x,
            msg.y,
            msg.z,
            msg.vx,
            msg.vy,
            msg.vz,
            msg.afx,
            msg.afy,
            msg.afz,
            msg.yaw,
            msg.yaw_rate,
        )
        if self._failsafe and self._offboard_intent and self.armed:
            # the OFFBOARD intention is kept: a resumed stream takes the vehicle back
            self._failsafe = False
            self._set_mode("OFFBOARD")
            self.statustext("Offboard control regained", m.MAV_SEVERITY_INFO)

    def _on_set_mode(self, msg: Any) -> None:
        if msg.target_system not in (0, self.system_id):
            return
        main = (msg.custom_mode >> 16) & 0xFF
        sub = (msg.custom_mode >> 24) & 0xFF
        self._request_mode(main, sub)

    # ------------------------------------------------------------------ commands
    def _handle_command(self, msg: Any, command: int, p: tuple[float, ...]) -> int | None:
        m = self.m
        if command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            if iparam(p[0]) == 1:
                return self._arm(force=iparam(p[1]) == FORCE_ARM_MAGIC)
            return self._disarm(force=iparam(p[1]) == FORCE_ARM_MAGIC)
        if command == m.MAV_CMD_DO_SET_MODE:
            if not iparam(p[0]) & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return m.MAV_RESULT_UNSUPPORTED
            return self._request_mode(iparam(p[1]), iparam(p[2]))
        if command == m.MAV_CMD_NAV_TAKEOFF:
            if self.faults.refuse_mode:
                self.statustext("Mode change denied (injected fault)", m.MAV_SEVERITY_CRITICAL)
                return m.MAV_RESULT_DENIED
            if not self.ready:
                return m.MAV_RESULT_TEMPORARILY_REJECTED
            self._offboard_intent = False
            self._failsafe = False
            self._set_mode("TAKEOFF")
            if math.isfinite(p[6]):
                _, _, home_alt = self.geodetic(self.home_ned_m())
                self._takeoff_down_m = self.home_ned_m()[2] - (p[6] - home_alt)
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_NAV_LAND:
            return self._request_mode(*PX4_MODES["LAND"])
        if command == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._request_mode(*PX4_MODES["RTL"])
        return m.MAV_RESULT_UNSUPPORTED

    def _request_mode(self, main: int, sub: int) -> int:
        m = self.m
        if main != _MAIN_AUTO:
            sub = 0
        if self.faults.refuse_mode:
            self.statustext("Mode change denied (injected fault)", m.MAV_SEVERITY_CRITICAL)
            return m.MAV_RESULT_DENIED
        name = _MODE_BY_CODE.get((main, sub))
        if name is None:
            return m.MAV_RESULT_UNSUPPORTED
        if name == "OFFBOARD":
            if self.armed and not self._stream_live():
                self.statustext(
                    "Switching to Offboard is currently not available", m.MAV_SEVERITY_CRITICAL
                )
                return m.MAV_RESULT_TEMPORARILY_REJECTED
            self._offboard_intent = True
            self._failsafe = False
            self._set_mode("OFFBOARD")
            return m.MAV_RESULT_ACCEPTED
        self._offboard_intent = False
        self._failsafe = False
        self._set_mode(name)
        return m.MAV_RESULT_ACCEPTED

    def _arm(self, force: bool) -> int:
        m = self.m
        if self.armed:
            return m.MAV_RESULT_ACCEPTED
        if self.faults.refuse_arm:
            self.statustext("Arming denied: injected fault", m.MAV_SEVERITY_CRITICAL)
            return m.MAV_RESULT_DENIED
        if not force and not self._armable():
            if self._mode in ("LAND", "RTL"):
                self.statustext("Arming denied: not possible in this mode", m.MAV_SEVERITY_CRITICAL)
            else:
                self.statustext(
                    "Arming denied: Resolve system health failures first", m.MAV_SEVERITY_CRITICAL
                )
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self._arm_t_s = self._t_s
        self._took_off = not self.sim.landed
        self._landed_since_s = None
        self._hold_pos = self.hold_here()
        if self._mode == "TAKEOFF":
            self._takeoff_down_m = min(
                self._takeoff_down_m, self.home_ned_m()[2] - self._params["MIS_TAKEOFF_ALT"]
            )
        self.statustext("Armed by external command", m.MAV_SEVERITY_INFO)
        return m.MAV_RESULT_ACCEPTED

    def _disarm(self, force: bool) -> int:
        m = self.m
        if not self.armed:
            return m.MAV_RESULT_ACCEPTED
        if not self.sim.landed and not force:
            self.statustext("Disarming denied: not landed", m.MAV_SEVERITY_CRITICAL)
            return m.MAV_RESULT_DENIED
        self._do_disarm("Disarmed by external command")
        return m.MAV_RESULT_ACCEPTED

    def _do_disarm(self, why: str) -> None:
        self.armed = False
        self._failsafe = False
        self.statustext(why, self.m.MAV_SEVERITY_INFO)
        if self._mode in ("LAND", "RTL", "TAKEOFF"):
            self._set_mode("HOLD")

    # ------------------------------------------------------------------ faults
    def _on_pilot_takeover(self, mode: str | None) -> None:
        self._rc_connected = True
        self._offboard_intent = False
        self._failsafe = False
        target = mode or "POSCTL"
        if target not in PX4_MODES:
            target = "POSCTL"
        self._set_mode(target)
        self.statustext("Pilot took over (RC)", self.m.MAV_SEVERITY_WARNING)

    def _on_estimator_reset(self, offset_ned_m: tuple[float, float, float]) -> None:
        # PX4's flight tasks shift their own setpoints on an estimator reset; the
        # offboard setpoint comes from outside and is not shifted.
        h = self._hold_pos
        self._hold_pos = (h[0] + offset_ned_m[0], h[1] + offset_ned_m[1], h[2] + offset_ned_m[2])

    # ------------------------------------------------------------------ logic
    def _update_logic(self) -> None:
        m = self.m
        t = self._t_s
        # companion (mission computer) heartbeat loss
        obc = self._params["COM_OBC_LOSS_T"]
        if (
            self._last_companion_hb_s is not None
            and not self._companion_lost
            and obc > 0
            and t - self._last_companion_hb_s > obc
        ):
            self._companion_lost = True
            self.statustext("Connection to mission computer lost", m.MAV_SEVERITY_CRITICAL)
        if not self.armed:
            return
        if not self.sim.landed:
            self._took_off = True
        # offboard loss failsafe
        if self._mode == "OFFBOARD":
            last = self._last_sp_s if self._last_sp_s is not None else self._arm_t_s
            if t - last > self._params["COM_OF_LOSS_T"]:
                action = _COM_OBL_RC_ACT_MODES.get(int(self._params["COM_OBL_RC_ACT"]), "POSCTL")
                self.statustext("Failsafe activated", m.MAV_SEVERITY_CRITICAL)
                if int(self._params["COM_OBL_RC_ACT"]) == 7:
                    self._failsafe = True
                    self._do_disarm("Disarmed by failsafe")
                    return
                self._set_mode(action)
                self._failsafe = True
        if self._mode == "TAKEOFF":
            p = self.sim.estimated_position_ned_m()
            if abs(p[2] - self._takeoff_down_m) < 0.1:
                h = self._hold_pos
                self._set_mode("HOLD")
                self._hold_pos = (h[0], h[1], self._takeoff_down_m)  # loiter at takeoff alt
        if self._mode == "RTL" and self._rtl_phase == "return":
            p = self.sim.estimated_position_ned_m()
            h = self.home_ned_m()
            if math.hypot(p[0] - h[0], p[1] - h[1]) < 0.5:
                self._rtl_phase = "land"
        # auto-disarm
        if self.sim.landed:
            if self._landed_since_s is None:
                self._landed_since_s = t
            if not self._took_off:
                if t - self._arm_t_s > self._params["COM_DISARM_PRFLT"] and self._mode != "TAKEOFF":
                    self._do_disarm("Disarmed: no takeoff")
            elif t - self._landed_since_s > DISARM_LAND_S:
                self._do_disarm("Landing detected, disarmed")
        else:
            self._landed_since_s = None

    def _motor_authority(self) -> float:
        spool = self.options.spool_up_s
        if spool <= 0.0:
            return 1.0
        return min(1.0, max(0.0, (self._t_s - self._arm_t_s) / spool))

    def _control_target(self) -> Target | None:
        mode = self._mode
        sim = self.sim
        yaw = sim.yaw_rad
        if mode == "OFFBOARD":
            if self._setpoint is None:
                return self.ground_idle_target() if sim.landed else hold_target(self._hold_pos, yaw)
            return self._setpoint
        if mode == "TAKEOFF":
            h = self._hold_pos
            return Target((h[0], h[1], self._takeoff_down_m), (0.0, 0.0, NAN), (NAN, NAN, NAN), yaw)
        if mode == "LAND" or (mode == "RTL" and self._rtl_phase == "land"):
            h = self._hold_pos if mode == "LAND" else self.home_ned_m()
            speed = self._params["MPC_LAND_SPEED"]
            return Target((h[0], h[1], NAN), (0.0, 0.0, speed), (NAN, NAN, NAN), yaw)
        if mode == "RTL":
            h = self.home_ned_m()
            return hold_target((h[0], h[1], self._hold_pos[2]), yaw)
        if mode in ("POSCTL", "ALTCTL"):
            h = self._hold_pos
            if self._rc_connected:
                return hold_target(h, yaw)
            # no RC: PX4's position mode with no stick input sinks (observed ~1 m/s)
            return Target((h[0], h[1], NAN), (0.0, 0.0, NO_RC_SINK_M_S), (NAN, NAN, NAN), yaw)
        # HOLD
        if sim.landed and not self._took_off:
            return self.ground_idle_target()
        if sim.landed:
            return self.ground_idle_target()
        return hold_target(self._hold_pos, yaw)

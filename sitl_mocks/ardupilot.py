# mypy: disable-error-code="no-any-return"
# (pymavlink enums are untyped module attributes: every MAV_RESULT_* is Any to mypy)
"""ArduPilot-Copter-like mock autopilot (GUIDED rules as ArduCopter master, 2025).

HEARTBEAT.custom_mode is the Copter mode number (STABILIZE 0, ALT_HOLD 2, AUTO 3,
GUIDED 4, LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17). Boots in STABILIZE.
SET_POSITION_TARGET_LOCAL_NED follows ``ArduCopter/GCS_Mavlink.cpp``
(``handle_message_set_position_target_local_ned``): ignored outside GUIDED; a frame other
than LOCAL_NED / LOCAL_OFFSET_NED / BODY_NED / BODY_OFFSET_NED, FORCE with acceleration,
or a mask combination it cannot use (position + acceleration without velocity, nothing)
makes it stop and hold, without an ACK; a quantity is used only if all three of its
axes are present; body frames rotate by yaw; offset/body frames add the current
position. Velocity/acceleration targets time out after GUID_TIMEOUT and the vehicle
stops at the (propagated) position target.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega

from sitl_mocks.base import MockAutopilot, ParamSpec, iparam
from sitl_mocks.physics import NAN, Target, VehicleSim, hold_target
from sitl_mocks.posctl_ardupilot import (
    ARDUCOPTER_PARAM_DEFAULTS,
    ArduCopterPosControl,
    stopping_point,
)
from sitl_mocks.px4 import FORCE_ARM_MAGIC

__all__ = ["COPTER_MODES", "ArduPilotMock"]

#: Copter mode name -> mode number (ArduCopter/mode.h)
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "POSHOLD": 16,
    "BRAKE": 17,
}
_MODE_BY_NUMBER = {v: k for k, v in COPTER_MODES.items()}
_NEEDS_POSITION = {"GUIDED", "LOITER", "RTL", "AUTO", "CIRCLE", "POSHOLD", "BRAKE"}
_ARMABLE_MODES = {"STABILIZE", "ACRO", "ALT_HOLD", "GUIDED", "LOITER", "POSHOLD"}
_SUPPORTED_FRAMES_NAMES = (
    "MAV_FRAME_LOCAL_NED",
    "MAV_FRAME_LOCAL_OFFSET_NED",
    "MAV_FRAME_BODY_NED",
    "MAV_FRAME_BODY_OFFSET_NED",
)

_A = ardupilotmega
_POS_IGNORE = (
    _A.POSITION_TARGET_TYPEMASK_X_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_VEL_IGNORE = (
    _A.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_ACC_IGNORE = (
    _A.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)

TAKEOFF_DONE_M = 0.1  # takeoff complete within this of the target altitude


class ArduPilotMock(MockAutopilot):
    """An ArduCopter-like autopilot on a MAVLink link (default ``tcpin:127.0.0.1:0``)."""

    DIALECT = ardupilotmega
    AUTOPILOT_NAME = "ardupilot"
    DEFAULT_LINK = "tcpin:127.0.0.1:0"
    DEFAULT_READY_DELAY_S = 2.0
    PARAM_BYTEWISE = False
    HANDLED_MESSAGES = MockAutopilot.HANDLED_MESSAGES | {"REQUEST_DATA_STREAM"}
    DEFAULT_RATES_HZ: ClassVar[dict[str, float]] = {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 1.0,
        "EKF_STATUS_REPORT": 1.0,
        "EXTENDED_SYS_STATE": 1.0,
        "LOCAL_POSITION_NED": 10.0,
        "GLOBAL_POSITION_INT": 10.0,
        "ATTITUDE": 10.0,
        "GPS_RAW_INT": 2.0,
        "SYSTEM_TIME": 1.0,
        "HOME_POSITION": 0.5,
        "POSITION_TARGET_LOCAL_NED": 4.0,
    }
    PARAMS = (
        ParamSpec("GUID_TIMEOUT", 3.0),
        ParamSpec("FS_GCS_ENABLE", 0, is_int=True),
        ParamSpec("FS_GCS_TIMEOUT", 5.0),
        ParamSpec("DISARM_DELAY", 10, is_int=True),
        ParamSpec("LAND_SPEED", 50, is_int=True),  # [cm/s]
        ParamSpec("RTL_ALT", 1500, is_int=True),  # [cm]
        # position controller (sitl_mocks.posctl_ardupilot), real names and defaults
        *(
            ParamSpec(name, value, is_int=name == "ANGLE_MAX")
            for name, value in ARDUCOPTER_PARAM_DEFAULTS.items()
        ),
    )

    def _make_vehicle(self) -> VehicleSim:
        sim = super()._make_vehicle()
        # AC_PosControl + attitude response, reading the served parameters every step
        sim.controller = ArduCopterPosControl(self._params)
        return sim

    # ------------------------------------------------------------------ state
    def _on_boot(self) -> None:
        self.armed = False
        self._mode = "STABILIZE"
        self._mode_set_t_s = self._t_s
        self._flying = False  # taken off (auto_armed) since arming
        self._taking_off = False
        self._takeoff_down_m = 0.0
        self._hold_pos = self.hold_here()
        self._rtl_phase = ""
        self._gt_submode = "pos"
        self._gt_p = list(self.hold_here())
        self._gt_v = [0.0, 0.0, 0.0]
        self._gt_a = [0.0, 0.0, 0.0]
        self._gt_yaw = NAN
        self._gt_yaw_rate = NAN
        self._gt_update_s = self._t_s
        self._landed_since_s: float | None = None
        self._gcs_failsafe = False
        self._last_target_echo = None
        if self.options.start_airborne and self._t_s == 0.0:
            self.armed = True
            self._arm_t_s = -10.0
            self._flying = True
            self._mode = "LOITER"

    def mode_name(self) -> str:
        return self._mode

    def _mav_autopilot(self) -> int:
        return self.m.MAV_AUTOPILOT_ARDUPILOTMEGA

    def _custom_mode(self) -> int:
        return COPTER_MODES[self._mode]

    def _base_mode_extra(self) -> int:
        m = self.m
        extra = m.MAV_MODE_FLAG_STABILIZE_ENABLED | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self._mode in ("GUIDED", "AUTO", "RTL", "LAND"):
            extra |= m.MAV_MODE_FLAG_GUIDED_ENABLED
        if self._mode == "AUTO":
            extra |= m.MAV_MODE_FLAG_AUTO_ENABLED
        return extra

    def _set_mode(self, mode: str) -> None:
        if mode == self._mode:
            return
        self._mode = mode
        self._mode_set_t_s = self._t_s - self._boot_t_s
        self._hold_pos = self.hold_here()
        self._taking_off = False
        if mode == "GUIDED":
            self._guided_stop()
        if mode == "RTL":
            self._rtl_phase = "return"
        self._counters[f"mode_{mode}"] += 1

    def _guided_stop(self) -> None:
        """ModeGuided::init(true): hold at the stopping point (``pos_control_start``)."""
        self._gt_submode = "pos"
        self._gt_p = list(self.hold_here())
        if self.armed and not self.sim.landed:
            v = self.sim.velocity_ned_m_s
            self._gt_p = list(stopping_point(self.hold_here(), (v[0], v[1], v[2]), self._params))
        self._gt_v = [0.0, 0.0, 0.0]
        self._gt_a = [0.0, 0.0, 0.0]
        self._gt_yaw = self.sim.yaw_rad
        self._gt_yaw_rate = NAN
        self._gt_update_s = self._t_s

    # ------------------------------------------------------------------ telemetry
    def _msg_sys_status(self) -> Any:
        m = self.m
        sensors = (
            m.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | m.MAV_SYS_STATUS_SENSOR_3D_MAG
            | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | m.MAV_SYS_STATUS_SENSOR_GPS
            | m.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | m.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | m.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | m.MAV_SYS_STATUS_AHRS
            | m.MAV_SYS_STATUS_SENSOR_BATTERY
            | m.MAV_SYS_STATUS_PREARM_CHECK
        )
        health = sensors
        if not self.ready:
            health &= ~(m.MAV_SYS_STATUS_SENSOR_GPS | m.MAV_SYS_STATUS_AHRS)
        if not (self._armable() or self.armed):
            health &= ~m.MAV_SYS_STATUS_PREARM_CHECK
        return m.MAVLink_sys_status_message(
            sensors, sensors, health, 200, 12600, 100, 95, 0, 0, 0, 0, 0, 0
        )

    def _msg_ekf_status_report(self) -> Any:
        m = self.m
        flags = m.EKF_ATTITUDE | m.EKF_VELOCITY_VERT | m.EKF_POS_VERT_ABS
        if self.ready:
            flags |= (
                m.EKF_VELOCITY_HORIZ
                | m.EKF_POS_HORIZ_REL
                | m.EKF_POS_HORIZ_ABS
                | m.EKF_PRED_POS_HORIZ_REL
                | m.EKF_PRED_POS_HORIZ_ABS
            )
        return m.MAVLink_ekf_status_report_message(flags, 0.02, 0.02, 0.02, 0.01, 0.0, 0.0)

    def _msg_local_position_ned(self) -> Any:
        if not self.ready:  # no EKF origin yet
            return None
        return super()._msg_local_position_ned()

    def _msg_global_position_int(self) -> Any:
        if not self.ready:
            return None
        return super()._msg_global_position_int()

    def _msg_position_target_local_ned(self) -> Any:
        if self._mode != "GUIDED":
            return None
        m = self.m
        p, v, a = self._gt_p, self._gt_v, self._gt_a
        mask = m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        yaw = self._gt_yaw if math.isfinite(self._gt_yaw) else self.sim.yaw_rad
        return m.MAVLink_position_target_local_ned_message(
            self.boot_time_ms(), m.MAV_FRAME_LOCAL_NED, mask, p[0], p[1], p[2], v[0], v[1], v[2],
            a[0], a[1], a[2], yaw, 0.0,
        )  # fmt: skip

    def _msg_autopilot_version(self) -> Any:
        m = self.m
        caps = (
            m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | m.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
            | m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )
        sw = (4 << 24) | (6 << 16) | (0 << 8) | m.FIRMWARE_VERSION_TYPE_OFFICIAL
        return m.MAVLink_autopilot_version_message(
            caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x4D4F434B00000000 + self.system_id
        )

    def _landed_state(self) -> int:
        m = self.m
        if self.sim.landed:
            return m.MAV_LANDED_STATE_ON_GROUND
        if self._mode == "LAND" or (self._mode == "RTL" and self._rtl_phase == "land"):
            return m.MAV_LANDED_STATE_LANDING
        if self._taking_off:
            return m.MAV_LANDED_STATE_TAKEOFF
        return m.MAV_LANDED_STATE_IN_AIR

    def _armable(self) -> bool:
        return self.ready and self._mode in _ARMABLE_MODES

    # ------------------------------------------------------------------ messages
    def _on_request_data_stream(self, msg: Any) -> None:
        if not self._targets_me(msg):
            return
        m = self.m
        groups = {
            m.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "EKF_STATUS_REPORT"),
            m.MAV_DATA_STREAM_POSITION: ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"),
            m.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
            m.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "EXTENDED_SYS_STATE"),
        }
        if msg.req_stream_id == m.MAV_DATA_STREAM_ALL:
            names: tuple[str, ...] = tuple(n for g in groups.values() for n in g)
        else:
            names = groups.get(msg.req_stream_id, ())
        for name in names:
            if msg.start_stop == 0 or msg.req_message_rate == 0:
                self._streams.pop(name, None)
            else:
                hz = min(float(msg.req_message_rate), self.MAX_RATE_HZ)
                self._streams[name] = [1.0 / hz, self._t_s]

    def _on_set_mode(self, msg: Any) -> None:
        if msg.target_system not in (0, self.system_id):
            return
        self._request_mode(int(msg.custom_mode))

    def _on_set_position_target_local_ned(self, msg: Any) -> None:
        m = self.m
        if not self._targets_me(msg):
            return
        if self._mode != "GUIDED":
            self._counters["setpoint_ignored_not_guided"] += 1
            return
        frame = msg.coordinate_frame
        frames = {getattr(m, n) for n in _SUPPORTED_FRAMES_NAMES}
        if frame not in frames:
            self._counters["setpoint_stop_bad_frame"] += 1
            self._guided_stop()
            return
        mask = msg.type_mask
        pos_ignore = bool(mask & _POS_IGNORE)
        vel_ignore = bool(mask & _VEL_IGNORE)
        acc_ignore = bool(mask & _ACC_IGNORE)
        yaw_ignore = bool(mask & m.POSITION_TARGET_TYPEMASK_YAW_IGNORE)
        yaw_rate_ignore = bool(mask & m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        if mask & m.POSITION_TARGET_TYPEMASK_FORCE_SET and not acc_ignore:
            self._counters["setpoint_stop_force"] += 1
            self._guided_stop()
            return
        body = frame in (m.MAV_FRAME_BODY_NED, m.MAV_FRAME_BODY_OFFSET_NED)
        offset = frame != m.MAV_FRAME_LOCAL_NED
        c, s = math.cos(self.sim.yaw_rad), math.sin(self.sim.yaw_rad)

        def rot(x: float, y: float) -> tuple[float, float]:
            return (c * x - s * y, s * x + c * y) if body else (x, y)

        pos = [msg.x, msg.y, msg.z]
        if not pos_ignore:
            pos[0], pos[1] = rot(pos[0], pos[1])
            if offset:
                here = self.hold_here()
                pos = [pos[i] + here[i] for i in range(3)]
        vel = [msg.vx, msg.vy, msg.vz]
        vel[0], vel[1] = rot(vel[0], vel[1])
        acc = [msg.afx, msg.afy, msg.afz]
        acc[0], acc[1] = rot(acc[0], acc[1])
        used = (
            ([] if pos_ignore else pos) + ([] if vel_ignore else vel) + ([] if acc_ignore else acc)
        )
        if not all(math.isfinite(x) for x in used):
            self._guided_stop()
            return
        zero = [0.0, 0.0, 0.0]
        if not pos_ignore and not vel_ignore:
            sub, p, v, a = "posvelaccel", pos, vel, (zero if acc_ignore else acc)
        elif pos_ignore and not vel_ignore:
            keep = self._gt_submode in ("velaccel", "accel")
            p = list(self._gt_p) if keep else list(self.hold_here())
            sub, v, a = "velaccel", vel, (zero if acc_ignore else acc)
        elif pos_ignore and vel_ignore and not acc_ignore:
            keep = self._gt_submode in ("velaccel", "accel")
            p = list(self._gt_p) if keep else list(self.hold_here())
            v = list(self._gt_v) if keep else list(self.sim.velocity_ned_m_s)
            sub, a = "accel", acc
        elif not pos_ignore and vel_ignore and acc_ignore:
            sub, p, v, a = "pos", pos, zero, zero
        else:
            # position + acceleration without velocity, or nothing: stop and hold, no ACK
            self._counters["setpoint_stop_bad_mask"] += 1
            self._guided_stop()
            return
        self._counters["setpoints"] += 1
        self._gt_submode = sub
        self._gt_p, self._gt_v, self._gt_a = list(p), list(v), list(a)
        if not yaw_ignore:
            self._gt_yaw = msg.yaw + (self.sim.yaw_rad if body else 0.0)
        self._gt_yaw_rate = NAN if yaw_rate_ignore else msg.yaw_rate
        self._gt_update_s = self._t_s

    # ------------------------------------------------------------------ commands
    def _handle_command(self, msg: Any, command: int, p: tuple[float, ...]) -> int | None:
        m = self.m
        if command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            force = iparam(p[1]) == FORCE_ARM_MAGIC
            return self._arm(force) if iparam(p[0]) == 1 else self._disarm(force)
        if command == m.MAV_CMD_DO_SET_MODE:
            if not iparam(p[0]) & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return m.MAV_RESULT_UNSUPPORTED
            return self._request_mode(iparam(p[1]))
        if command == m.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(p[6])
        if command == m.MAV_CMD_NAV_LAND:
            return self._request_mode(COPTER_MODES["LAND"])
        if command == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._request_mode(COPTER_MODES["RTL"])
        return m.MAV_RESULT_UNSUPPORTED

    def _request_mode(self, number: int) -> int:
        m = self.m
        name = _MODE_BY_NUMBER.get(number)
        if name is None:
            return m.MAV_RESULT_FAILED
        if self.faults.refuse_mode:
            self.statustext("Flight mode change failed (injected fault)", m.MAV_SEVERITY_WARNING)
            return m.MAV_RESULT_DENIED
        if self.armed and name in _NEEDS_POSITION and not self.ready:
            self.statustext(
                f"Flight mode change failed: {name} requires position", m.MAV_SEVERITY_WARNING
            )
            return m.MAV_RESULT_FAILED
        self._set_mode(name)
        return m.MAV_RESULT_ACCEPTED

    def _arm(self, force: bool) -> int:
        m = self.m
        if self.armed:
            return m.MAV_RESULT_ACCEPTED
        if self.faults.refuse_arm:
            self.statustext("PreArm: injected fault", m.MAV_SEVERITY_CRITICAL)
            return m.MAV_RESULT_FAILED
        if not force:
            if not self.ready:
                self.statustext("PreArm: Need Position Estimate", m.MAV_SEVERITY_CRITICAL)
                return m.MAV_RESULT_FAILED
            if self._mode not in _ARMABLE_MODES:
                self.statustext("Arm: Mode not armable", m.MAV_SEVERITY_CRITICAL)
                return m.MAV_RESULT_FAILED
        self.armed = True
        self._arm_t_s = self._t_s
        self._flying = not self.sim.landed
        self._landed_since_s = None
        self._hold_pos = self.hold_here()
        if self._mode == "GUIDED":
            self._guided_stop()
        return m.MAV_RESULT_ACCEPTED

    def _disarm(self, force: bool) -> int:
        m = self.m
        if not self.armed:
            return m.MAV_RESULT_ACCEPTED
        if not self.sim.landed and not force:
            self.statustext("Disarm: not landed", m.MAV_SEVERITY_WARNING)
            return m.MAV_RESULT_FAILED
        self._do_disarm()
        return m.MAV_RESULT_ACCEPTED

    def _do_disarm(self) -> None:
        self.armed = False
        self._flying = False
        self._taking_off = False
        self.statustext("Disarming motors", self.m.MAV_SEVERITY_INFO)

    def _takeoff(self, alt_m: float) -> int:
        m = self.m
        if self._mode != "GUIDED" or not self.armed or not self.sim.landed or self._flying:
            return m.MAV_RESULT_FAILED
        if not (math.isfinite(alt_m) and alt_m > 0.0):
            return m.MAV_RESULT_FAILED
        here = self.hold_here()
        self._takeoff_down_m = here[2] - alt_m
        self._taking_off = True
        self._flying = True
        self._landed_since_s = None
        self._gt_submode = "pos"
        self._gt_p = [here[0], here[1], self._takeoff_down_m]
        self._gt_v = [0.0, 0.0, 0.0]
        self._gt_a = [0.0, 0.0, 0.0]
        self._gt_update_s = self._t_s
        return m.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ faults
    def _on_pilot_takeover(self, mode: str | None) -> None:
        target = mode if mode in COPTER_MODES else "LOITER"
        self._set_mode(target)
        self.statustext(f"RC mode switch: {target}", self.m.MAV_SEVERITY_WARNING)

    def _on_estimator_reset(self, offset_ned_m: tuple[float, float, float]) -> None:
        h = self._hold_pos
        self._hold_pos = (h[0] + offset_ned_m[0], h[1] + offset_ned_m[1], h[2] + offset_ned_m[2])

    # ------------------------------------------------------------------ logic
    def _update_logic(self) -> None:
        m = self.m
        t = self._t_s
        dt = self.TICK_S
        # an early GUIDED request is overridden by the RC mode switch (observed in SITL)
        window = self.options.early_mode_override_s
        if (
            window > 0.0
            and self._mode != "STABILIZE"
            and self._mode_set_t_s < window <= t - self._boot_t_s
            and t - self._boot_t_s - dt < window
        ):
            self._set_mode("STABILIZE")
        # GCS failsafe
        fs = int(self._params["FS_GCS_ENABLE"])
        if (
            fs > 0
            and self.armed
            and self._last_client_hb_s is not None
            and not self._gcs_failsafe
            and t - self._last_client_hb_s > self._params["FS_GCS_TIMEOUT"]
        ):
            self._gcs_failsafe = True
            self.statustext("GCS Failsafe", m.MAV_SEVERITY_CRITICAL)
            self._set_mode("LAND" if fs == 5 or self.sim.landed else "RTL")
        if self._last_client_hb_s is not None and t - self._last_client_hb_s < 1.0:
            self._gcs_failsafe = False
        if not self.armed:
            return
        # guided target propagation and GUID_TIMEOUT
        if self._mode == "GUIDED":
            if (
                self._gt_submode in ("posvelaccel", "velaccel", "accel")
                and t - self._gt_update_s > self._params["GUID_TIMEOUT"]
            ):
                self._gt_v = [0.0, 0.0, 0.0]
                self._gt_a = [0.0, 0.0, 0.0]
            p, v, a = self._gt_p, self._gt_v, self._gt_a
            for i in range(3):
                p[i] += v[i] * dt + 0.5 * a[i] * dt * dt
                v[i] += a[i] * dt
            if self._taking_off:
                here = self.hold_here()
                if abs(here[2] - self._takeoff_down_m) < TAKEOFF_DONE_M:
                    self._taking_off = False
        if self._mode == "RTL" and self._rtl_phase == "return":
            here = self.hold_here()
            h = self.home_ned_m()
            if math.hypot(here[0] - h[0], here[1] - h[1]) < 0.5:
                self._rtl_phase = "land"
        # auto-disarm on the ground
        if self.sim.landed:
            if self._landed_since_s is None:
                self._landed_since_s = t
            if not self._flying:
                if t - self._arm_t_s > self._params["DISARM_DELAY"] and not self._taking_off:
                    self._do_disarm()
            elif t - self._landed_since_s > (1.0 if self._mode in ("LAND", "RTL") else 2.0):
                self._do_disarm()  # landing detected
        else:
            self._landed_since_s = None

    def _control_target(self) -> Target | None:
        mode = self._mode
        sim = self.sim
        yaw = sim.yaw_rad
        if mode == "GUIDED":
            if not self._flying and sim.landed:
                return self.ground_idle_target()
            # velocity/acceleration targets have no position to shape toward
            # (input_vel_accel_NE_cm: the desired position follows the desired velocity)
            pos = (NAN, NAN, NAN) if self._gt_submode in ("velaccel", "accel") else self._gt_p
            return Target(
                tuple(pos),  # type: ignore[arg-type]
                tuple(self._gt_v),  # type: ignore[arg-type]
                tuple(self._gt_a),  # type: ignore[arg-type]
                self._gt_yaw,
                self._gt_yaw_rate,
            )
        if sim.landed:
            return self.ground_idle_target()
        if mode == "LAND" or (mode == "RTL" and self._rtl_phase == "land"):
            h = self._hold_pos if mode == "LAND" else self.home_ned_m()
            speed = self._params["LAND_SPEED"] / 100.0
            return Target((h[0], h[1], NAN), (0.0, 0.0, speed), (NAN, NAN, NAN), yaw)
        if mode == "RTL":
            h = self.home_ned_m()
            alt_down = min(self._hold_pos[2], h[2] - self._params["RTL_ALT"] / 100.0)
            return hold_target((h[0], h[1], alt_down), yaw)
        if mode in ("STABILIZE", "ALT_HOLD", "ACRO"):
            h = self._hold_pos
            return Target((NAN, NAN, h[2]), (0.0, 0.0, 0.0), (NAN, NAN, NAN), yaw)
        return hold_target(self._hold_pos, yaw)

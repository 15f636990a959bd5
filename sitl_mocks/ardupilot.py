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
stops at the (propagated) position target. SET_POSITION_TARGET_GLOBAL_INT, DO_REPOSITION,
MISSION_ITEM(_INT) with current = 2 and SET_ATTITUDE_TARGET follow ``GCS_MAVLink_Copter.cpp``
(handle_message_set_position_target_global_int, handle_command_int_do_reposition,
handle_message_set_attitude_target; ``GCS_Common.cpp`` handle_mission_item). Parameters: the
full table of ArduCopter SITL (``sitl_mocks/data/arducopter.tsv``), values cast to float
with their own MAV_PARAM_TYPE.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega

from sitl_mocks.autonav import CMD_TAKEOFF, MissionRunner, RunnerEvent
from sitl_mocks.base import MockAutopilot
from sitl_mocks.commands import Command, iparam
from sitl_mocks.mission import MissionItem
from sitl_mocks.navigation import Leg, LegLimits
from sitl_mocks.physics import NAN, Target, VehicleSim, hold_target
from sitl_mocks.posctl_ardupilot import ArduCopterPosControl, stopping_point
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
    PARAM_TABLE = "arducopter.tsv"
    PARAM_SET_REPLY_INDEX = False
    MISSION_HOME_IS_ITEM0 = True
    HANDLED_MESSAGES = MockAutopilot.HANDLED_MESSAGES | {
        "REQUEST_DATA_STREAM",
        "SET_POSITION_TARGET_GLOBAL_INT",
        "SET_ATTITUDE_TARGET",
    }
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
        "VFR_HUD": 4.0,
        "MISSION_CURRENT": 1.0,
    }

    def _make_vehicle(self) -> VehicleSim:
        sim = super()._make_vehicle()
        # AC_PosControl + attitude response, reading the parameter store (self.params) by
        # real name every step, so a PARAM_SET changes the controller in flight; a
        # DO_CHANGE_SPEED / RTL_SPEED overrides WPNAV_SPEED* for it (_update_speed_overrides)
        self._psc_overrides: dict[str, float] = {}
        sim.controller = ArduCopterPosControl(self.params.view(self._psc_overrides))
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
        self._gt_leg: Leg | None = None
        self._gt_leg_limits: dict[str, float] = {}
        self._angle_vz = 0.0
        self._speed_override: dict[str, float] = {}
        self._fixed_yaw = NAN  # CONDITION_YAW target [rad] (auto_yaw fixed mode)
        self._rtl_leg: Leg | None = None
        self._rtl_loiter_until_s: float | None = None
        self._origin_sent = False
        # AUTO waypoints go to AC_PosControl as positions: its shaping (WPNAV_SPEED /
        # WPNAV_ACCEL / PSC_JERK_XY) flies the leg, as the real position controller does
        self._runner = MissionRunner(
            self,
            self._nav_limits,
            lambda: self.params.get("WPNAV_RADIUS") / 100.0,
            goal_targets=True,
        )
        self._auto_land_at: tuple[float, float, float] | None = None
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
        self._speed_override = {}
        self._fixed_yaw = NAN
        if mode == "GUIDED":
            self._guided_stop()
        if mode == "RTL":
            self._start_rtl()
        if mode == "AUTO":
            self._auto_land_at = None
            seq = self.mission.current_seq if self.mission.current_seq >= 1 else 1
            if self.mission.finished:
                seq = 1
            self._runner.start(seq)
        elif self.mission.state_active:
            self.mission.state_active = False
        self._counters[f"mode_{mode}"] += 1

    # ------------------------------------------------------------------ navigation
    def _nav_limits(self) -> LegLimits:
        """WPNAV_SPEED, WPNAV_ACCEL, WPNAV_SPEED_UP, WPNAV_SPEED_DN, WPNAV_ACCEL_Z
        [cm/s, cm/s^2] in SI, or a DO_CHANGE_SPEED override."""
        g = self.params.get
        o = self._speed_override
        return LegLimits(
            o.get("xy", g("WPNAV_SPEED") / 100.0),
            g("WPNAV_ACCEL") / 100.0,
            o.get("up", g("WPNAV_SPEED_UP") / 100.0),
            o.get("down", g("WPNAV_SPEED_DN") / 100.0),
            g("WPNAV_ACCEL_Z") / 100.0,
        )

    def _start_rtl(self) -> None:
        """ModeRTL (simplified): climb to RTL_ALT (or stay higher), return at RTL_SPEED
        (0: WPNAV_SPEED), loiter RTL_LOIT_TIME above home, then land at LAND_SPEED."""
        here = self.hold_here()
        home = self.home_ned_m()
        climb_d = min(here[2], home[2] - self.params.get("RTL_ALT") / 100.0)
        self._rtl_phase = "climb"
        self._rtl_leg = Leg(here, (here[0], here[1], climb_d))
        self._rtl_loiter_until_s = None
        rtl_speed = self.params.get("RTL_SPEED")
        if rtl_speed > 0:
            self._speed_override["xy"] = rtl_speed / 100.0

    def _yaw_target(self) -> float:
        return self._fixed_yaw if math.isfinite(self._fixed_yaw) else self.sim.yaw_rad

    def _guided_stop(self) -> None:
        """ModeGuided::init(true): hold at the stopping point (``pos_control_start``)."""
        self._gt_submode = "pos"
        self._gt_leg = None
        self._gt_p = list(self.hold_here())
        if self.armed and not self.sim.landed:
            v = self.sim.estimated_velocity_ned_m_s()
            self._gt_p = list(stopping_point(self.hold_here(), v, self.params.view()))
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
        # geofence: healthy unless breached (GCS_Common.cpp update_sensor_status_flags:
        # health set when the fence has not failed); present/enabled with FENCE_ENABLE
        present, enabled = sensors, sensors
        health |= m.MAV_SYS_STATUS_GEOFENCE
        if self.params.get("FENCE_ENABLE") > 0:
            present |= m.MAV_SYS_STATUS_GEOFENCE
            enabled |= m.MAV_SYS_STATUS_GEOFENCE
        return m.MAVLink_sys_status_message(
            present, enabled, health, 200, 12600, 100, 95, 0, 0, 0, 0, 0, 0
        )

    def _system_status(self) -> int:
        """GCS_MAVLink_Copter.cpp vehicle_system_status: CRITICAL in a failsafe, STANDBY
        while landed (armed or not), ACTIVE in flight."""
        m = self.m
        if self._gcs_failsafe:
            return m.MAV_STATE_CRITICAL
        if self.now() < 0.5:
            return m.MAV_STATE_BOOT
        if self.sim.landed:
            return m.MAV_STATE_STANDBY
        return m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY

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
        return self.telemetry.msg_local_position_ned()

    def _msg_global_position_int(self) -> Any:
        if not self.ready:
            return None
        return self.telemetry.msg_global_position_int()

    def _msg_position_target_local_ned(self) -> Any:
        """GCS_MAVLink_Copter.cpp send_position_target_local_ned: only in GUIDED; the mask
        says which targets the sub-mode has; yaw and yaw rate always ignored (sent as 0)."""
        if self._mode != "GUIDED":
            return None
        m = self.m
        sub = self._gt_submode
        if sub == "angle":
            return None
        p, v, a = list(self._gt_p), list(self._gt_v), list(self._gt_a)
        yaw_bits = (
            m.POSITION_TARGET_TYPEMASK_YAW_IGNORE | m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        )
        if sub in ("pos", "wp", "takeoff"):
            mask = _VEL_IGNORE | _ACC_IGNORE | yaw_bits
            v, a = [0.0] * 3, [0.0] * 3
            if self._gt_leg is not None:
                p = list(self._gt_leg.goal)
        elif sub == "posvelaccel":
            mask = yaw_bits
        elif sub == "velaccel":
            mask = _POS_IGNORE | yaw_bits
            p = [0.0] * 3
        else:  # accel
            mask = _POS_IGNORE | _VEL_IGNORE | yaw_bits
            p, v = [0.0] * 3, [0.0] * 3
        return m.MAVLink_position_target_local_ned_message(
            self.boot_time_ms(), m.MAV_FRAME_LOCAL_NED, mask, p[0], p[1], p[2], v[0], v[1], v[2],
            a[0], a[1], a[2], 0.0, 0.0,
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
        if self._mode == "AUTO" and self._auto_land_at is not None:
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
        # GCS_MAVLink_Copter.cpp STREAM_* lists (the messages the mock builds)
        groups = {
            m.MAV_DATA_STREAM_EXTENDED_STATUS: (
                "SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT", "POSITION_TARGET_LOCAL_NED",
            ),
            m.MAV_DATA_STREAM_POSITION: ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"),
            m.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
            m.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
            m.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "EKF_STATUS_REPORT", "EXTENDED_SYS_STATE"),
        }  # fmt: skip
        if msg.req_stream_id == m.MAV_DATA_STREAM_ALL:
            names: tuple[str, ...] = tuple(n for g in groups.values() for n in g)
        else:
            names = groups.get(msg.req_stream_id, ())
        for name in names:
            on = msg.start_stop != 0 and msg.req_message_rate != 0
            self.telemetry.set_rate_hz(name, float(msg.req_message_rate) if on else 0.0)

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
        yaw = msg.yaw + (self.sim.yaw_rad if body else 0.0)
        self._guided_apply(
            pos, vel, acc, (pos_ignore, vel_ignore, acc_ignore, yaw_ignore, yaw_rate_ignore),
            yaw, msg.yaw_rate,
        )  # fmt: skip

    def _on_set_position_target_global_int(self, msg: Any) -> None:
        """handle_message_set_position_target_global_int: as the local message, the position
        given as lat/lon degE7 and alt [m] in the frame's altitude reference; a position
        alone is a destination (the ``wp`` sub-mode here: a straight leg at WPNAV_SPEED)."""
        m = self.m
        if not self._targets_me(msg):
            return
        if self._mode != "GUIDED":
            self._counters["setpoint_ignored_not_guided"] += 1
            return
        mask = msg.type_mask
        pos_ignore = bool(mask & _POS_IGNORE)
        vel_ignore = bool(mask & _VEL_IGNORE)
        acc_ignore = bool(mask & _ACC_IGNORE)
        if mask & m.POSITION_TARGET_TYPEMASK_FORCE_SET and not acc_ignore:
            self._counters["setpoint_stop_force"] += 1
            self._guided_stop()
            return
        pos = [NAN, NAN, NAN]
        if not pos_ignore:
            ned = self._global_to_ned(msg.lat_int, msg.lon_int, msg.alt, msg.coordinate_frame)
            if ned is None:
                self._counters["setpoint_stop_bad_frame"] += 1
                self._guided_stop()
                return
            pos = list(ned)
        flags = (
            pos_ignore, vel_ignore, acc_ignore,
            bool(mask & m.POSITION_TARGET_TYPEMASK_YAW_IGNORE),
            bool(mask & m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE),
        )  # fmt: skip
        vel = [msg.vx, msg.vy, msg.vz]
        acc = [msg.afx, msg.afy, msg.afz]
        if not pos_ignore and vel_ignore and acc_ignore:
            self._counters["setpoints"] += 1
            self._guided_goto((pos[0], pos[1], pos[2]))
            if not flags[3]:
                self._gt_yaw = msg.yaw
            return
        self._guided_apply(pos, vel, acc, flags, msg.yaw, msg.yaw_rate)

    def _global_to_ned(
        self, lat_e7: int, lon_e7: int, alt_m: float, frame: int | None
    ) -> tuple[float, float, float] | None:
        """A global position in ``frame`` (None: GLOBAL_RELATIVE_ALT, what ArduPilot assumes
        for COMMAND_LONG) -> local NED; lat/lon 0/0 is the current position (sanitize)."""
        m = self.m
        if frame is None or frame in (
            m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            m.MAV_FRAME_GLOBAL_TERRAIN_ALT, m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        ):  # fmt: skip
            amsl = self.home_alt_amsl_m() + alt_m
        elif frame in (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT):
            amsl = alt_m
        else:
            return None
        if not (
            math.isfinite(amsl) and abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000
        ):
            return None
        here = self.hold_here()
        n, e, d = self.local_ned(lat_e7 / 1e7, lon_e7 / 1e7, amsl)
        if lat_e7 == 0 and lon_e7 == 0:
            n, e = here[0], here[1]
        return n, e, d

    def _guided_goto(self, goal: tuple[float, float, float], yaw: float = NAN) -> None:
        """ModeGuided::set_destination: fly a straight leg to ``goal`` (local NED)."""
        self._gt_submode = "wp"
        self._gt_leg = Leg(self.hold_here(), goal, yaw)
        self._gt_p = list(goal)
        self._gt_v = [0.0, 0.0, 0.0]
        self._gt_a = [0.0, 0.0, 0.0]
        self._gt_update_s = self._t_s

    def _guided_apply(
        self,
        pos: list[float],
        vel: list[float],
        acc: list[float],
        flags: tuple[bool, bool, bool, bool, bool],
        yaw_in: float,
        yaw_rate_in: float,
    ) -> None:
        pos_ignore, vel_ignore, acc_ignore, yaw_ignore, yaw_rate_ignore = flags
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
        self._gt_leg = None
        self._gt_p, self._gt_v, self._gt_a = list(p), list(v), list(a)
        if not yaw_ignore:
            self._gt_yaw = yaw_in
        self._gt_yaw_rate = NAN if yaw_rate_ignore else yaw_rate_in
        self._gt_update_s = self._t_s

    def _on_set_attitude_target(self, msg: Any) -> None:
        """handle_message_set_attitude_target (GUIDED ``angle`` sub-mode, simplified): the
        attitude's roll/pitch become a horizontal acceleration g·tan(tilt), yaw the heading
        target, thrust a climb rate (0.5 hover, 1 WPNAV_SPEED_UP, 0 WPNAV_SPEED_DN, as with
        GUID_OPTIONS bit 3 clear). Ignored thrust or a non-unit quaternion: stop and hold."""
        m = self.m
        if not self._targets_me(msg) or self._mode != "GUIDED":
            return
        mask = msg.type_mask
        if mask & m.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            self._guided_stop()
            return
        w, x, y, z = msg.q
        if mask & m.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            roll = pitch = 0.0
            yaw = NAN
        else:
            norm = math.sqrt(w * w + x * x + y * y + z * z)
            if not (math.isfinite(norm) and abs(norm - 1.0) <= 1e-3):  # is_unit_length()
                self._guided_stop()
                return
            roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
            pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
            yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        g = self.vehicle_params.gravity_m_s2
        lim = math.radians(self.params.get("ANGLE_MAX") / 100.0)
        ax_h = -g * math.tan(max(-lim, min(lim, pitch)))
        ay_h = g * math.tan(max(-lim, min(lim, roll)))
        c, s_ = math.cos(self.sim.yaw_rad), math.sin(self.sim.yaw_rad)
        if not math.isfinite(msg.thrust):
            self._guided_stop()
            return
        thrust = max(0.0, min(1.0, msg.thrust))
        if thrust >= 0.5:
            climb = (thrust - 0.5) * 2.0 * self.params.get("WPNAV_SPEED_UP") / 100.0
        else:
            climb = -(0.5 - thrust) * 2.0 * self.params.get("WPNAV_SPEED_DN") / 100.0
        self._counters["attitude_targets"] += 1
        self._gt_submode = "angle"
        self._gt_leg = None
        self._gt_a = [c * ax_h - s_ * ay_h, s_ * ax_h + c * ay_h, 0.0]
        self._gt_v = [0.0, 0.0, 0.0]
        self._angle_vz = -climb
        self._gt_yaw = yaw
        self._gt_yaw_rate = NAN
        self._gt_update_s = self._t_s

    # ------------------------------------------------------------------ commands
    def _handle_command(
        self, msg: Any, command: int, p: tuple[float, ...], cmd: Command
    ) -> int | None:
        m = self.m
        if command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            force = iparam(p[1]) == FORCE_ARM_MAGIC
            return self._arm(force) if iparam(p[0]) == 1 else self._disarm(force)
        if command == m.MAV_CMD_DO_SET_MODE:
            if not iparam(p[0]) & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return m.MAV_RESULT_UNSUPPORTED
            return self._request_mode(iparam(p[1]))
        if command == m.MAV_CMD_NAV_TAKEOFF:
            if cmd.frame is not None and cmd.frame != m.MAV_FRAME_GLOBAL_RELATIVE_ALT:
                return m.MAV_RESULT_DENIED  # handle_MAV_CMD_NAV_TAKEOFF
            return self._takeoff(p[6])
        if command == m.MAV_CMD_NAV_LAND:
            return self._request_mode(COPTER_MODES["LAND"])
        if command == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._request_mode(COPTER_MODES["RTL"])
        if command == m.MAV_CMD_NAV_LOITER_UNLIM:
            return self._request_mode(COPTER_MODES["LOITER"])
        if command == m.MAV_CMD_DO_REPOSITION:
            return self._cmd_reposition(cmd)
        if command == m.MAV_CMD_DO_CHANGE_SPEED:
            return self._cmd_change_speed(cmd)
        if command == m.MAV_CMD_CONDITION_YAW:
            return self._cmd_condition_yaw(cmd)
        if command == m.MAV_CMD_MISSION_START:
            # handle_MAV_CMD_MISSION_START: first/last item not supported; set AUTO
            if (math.isfinite(p[0]) and p[0] != 0) or (math.isfinite(p[1]) and p[1] != 0):
                return m.MAV_RESULT_DENIED
            result = self._request_mode(COPTER_MODES["AUTO"])
            return m.MAV_RESULT_ACCEPTED if result == m.MAV_RESULT_ACCEPTED else m.MAV_RESULT_FAILED
        return m.MAV_RESULT_UNSUPPORTED

    def _cmd_reposition(self, cmd: Command) -> int:
        """handle_command_int_do_reposition: outside GUIDED only with the CHANGE_MODE flag
        (else DENIED); the location (COMMAND_LONG: relative altitude) becomes the GUIDED
        destination; yaw and speed parameters are not used."""
        m = self.m
        change_mode = iparam(cmd.p[1]) & m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if self._mode != "GUIDED" and not change_mode:
            return m.MAV_RESULT_DENIED
        lat, lon = cmd.lat_lon_deg
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return m.MAV_RESULT_DENIED
        goal = self._global_to_ned(round(lat * 1e7), round(lon * 1e7), cmd.p[6], cmd.frame)
        if goal is None:
            return m.MAV_RESULT_DENIED
        if self._mode != "GUIDED" and (
            self._request_mode(COPTER_MODES["GUIDED"]) != m.MAV_RESULT_ACCEPTED
        ):
            return m.MAV_RESULT_FAILED
        if not self.armed or (self.sim.landed and not self._flying):
            return m.MAV_RESULT_FAILED  # set_destination fails before takeoff
        self._guided_goto(goal)
        return m.MAV_RESULT_ACCEPTED

    def _cmd_change_speed(self, cmd: Command) -> int:
        """handle_MAV_CMD_DO_CHANGE_SPEED: param2 > 0 m/s; param1 0/1 horizontal, 2 climb,
        3 descent; the mode's navigator takes it (GUIDED, AUTO, RTL), others FAILED."""
        m = self.m
        kind, speed = iparam(cmd.p[0], 1), cmd.p[1]
        if not (math.isfinite(speed) and speed > 0.0):
            return m.MAV_RESULT_DENIED
        if kind not in (0, 1, 2, 3):
            return m.MAV_RESULT_DENIED
        if self._mode not in ("GUIDED", "AUTO", "RTL"):
            return m.MAV_RESULT_FAILED
        self._speed_override[{0: "xy", 1: "xy", 2: "up", 3: "down"}[kind]] = speed
        if kind in (0, 1):
            self._runner.speed_override_m_s = speed
        return m.MAV_RESULT_ACCEPTED

    def _cmd_condition_yaw(self, cmd: Command) -> int:
        """handle_MAV_CMD_CONDITION_YAW: param1 angle [0, 360] deg, param3 direction,
        param4 1 relative / 0 absolute; held as the auto-yaw target."""
        m = self.m
        angle, rel = cmd.p[0], cmd.p[3]
        if not (math.isfinite(angle) and 0.0 <= angle <= 360.0 and rel in (0.0, 1.0)):
            return m.MAV_RESULT_FAILED
        if rel == 1.0:
            direction = -1.0 if iparam(cmd.p[2]) < 0 else 1.0
            yaw = self.sim.yaw_rad + direction * math.radians(angle)
        else:
            yaw = math.radians(angle)
        yaw = (yaw + math.pi) % (2.0 * math.pi) - math.pi
        self._fixed_yaw = yaw
        if self._mode == "GUIDED":
            self._gt_yaw = yaw
            self._gt_yaw_rate = NAN
            if self._gt_leg is not None:
                self._gt_leg.yaw_rad = yaw
        return m.MAV_RESULT_ACCEPTED

    def _on_mission_item_outside_upload(self, msg: Any, item: MissionItem) -> None:
        """GCS_Common.cpp handle_mission_item: current = 2 is a guided goto (GUIDED only),
        current = 3 an altitude change; answered with MISSION_ACK."""
        m = self.m
        if msg.current not in (2, 3):
            self._counters["mission_item_no_transfer"] += 1
            return
        result = m.MAV_MISSION_ERROR
        if self._mode == "GUIDED" and self.armed and self._flying:
            goal = self._global_to_ned(item.x, item.y, item.z, item.frame)
            if goal is not None:
                if msg.current == 3:  # altitude only
                    here = self.hold_here()
                    goal = (here[0], here[1], goal[2])
                self._guided_goto(goal)
                result = m.MAV_MISSION_ACCEPTED
        self.send(
            m.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), result, item.mission_type
            )
        )

    def _on_mission_set_current(self, seq: int) -> None:
        if self._mode == "AUTO":
            self._auto_land_at = None
            self._runner.start(seq)

    def _on_mission_changed(self) -> None:
        if self._mode == "AUTO" and self.mission.count() <= 1:
            self._set_mode("LOITER")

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
        if name == "AUTO":
            # ModeAuto::init (mode_auto.cpp): a mission beyond home, and no start on the
            # ground without a takeoff first (AP_Mission::starts_with_takeoff_cmd); a failed
            # init is reported by Copter::set_mode as "Mode change to AUTO failed: init failed"
            first = self.mission.item(max(self.mission.current_seq, 1))
            if (
                self.mission.count() > 1
                and self.armed
                and self.sim.landed
                and (first is None or first.command != CMD_TAKEOFF)
            ):
                self.statustext("Auto: Missing Takeoff Cmd", m.MAV_SEVERITY_CRITICAL)
            elif self.mission.count() > 1:
                self._set_mode(name)
                return m.MAV_RESULT_ACCEPTED
            self.statustext("Mode change to AUTO failed: init failed", m.MAV_SEVERITY_WARNING)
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
            # AP_Arming_Copter.cpp: a position estimate is needed only in modes that use GPS
            # (mandatory_gps_checks: flightmode->requires_GPS())
            if not self.ready and self._mode in _NEEDS_POSITION:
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
        """GUIDED takeoff (ModeGuided::do_user_takeoff_start): climb param7 m above the
        current position at WPNAV_SPEED_UP."""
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
        self._gt_submode = "takeoff"
        self._gt_leg = Leg(here, (here[0], here[1], self._takeoff_down_m))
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
        if self.ready and not self._origin_sent:
            self._origin_sent = True  # the EKF origin is announced once it is set
            self.telemetry.send_named("GPS_GLOBAL_ORIGIN")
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
        fs = int(self.params.get("FS_GCS_ENABLE"))
        if (
            fs > 0
            and self.armed
            and self._last_client_hb_s is not None
            and not self._gcs_failsafe
            and t - self._last_client_hb_s > self.params.get("FS_GCS_TIMEOUT")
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
            timeout = self.params.get("GUID_TIMEOUT")
            stale = t - self._gt_update_s > timeout
            if self._gt_submode in ("posvelaccel", "velaccel", "accel") and stale:
                self._gt_v = [0.0, 0.0, 0.0]
                self._gt_a = [0.0, 0.0, 0.0]
            if self._gt_submode == "angle" and stale:
                self._gt_a = [0.0, 0.0, 0.0]  # level and hold altitude
                self._angle_vz = 0.0
            if self._gt_submode in ("posvelaccel", "velaccel", "accel"):
                p, v, a = self._gt_p, self._gt_v, self._gt_a
                for i in range(3):
                    p[i] += v[i] * dt + 0.5 * a[i] * dt * dt
                    v[i] += a[i] * dt
            if self._taking_off:
                here = self.hold_here()
                leg = self._gt_leg
                if (leg is None or leg.done) and abs(
                    here[2] - self._takeoff_down_m
                ) < TAKEOFF_DONE_M:
                    self._taking_off = False
        if self._mode == "RTL":
            self._rtl_logic()
        # auto-disarm on the ground
        if self.sim.landed:
            if self._landed_since_s is None:
                self._landed_since_s = t
            if not self._flying:
                delay = self.params.get("DISARM_DELAY")
                if delay > 0 and t - self._arm_t_s > delay and not self._taking_off:
                    self._do_disarm()
            elif t - self._landed_since_s > (1.0 if self._mode in ("LAND", "RTL", "AUTO") else 2.0):
                self._do_disarm()  # landing detected
        else:
            self._landed_since_s = None

    def _rtl_logic(self) -> None:
        here = self.hold_here()
        home = self.home_ned_m()
        leg = self._rtl_leg
        if self._rtl_phase == "loiter":
            if self._rtl_loiter_until_s is not None and self._t_s >= self._rtl_loiter_until_s:
                self._rtl_phase = "land"
            return
        if leg is None or not leg.done:
            return
        if sum((here[i] - leg.goal[i]) ** 2 for i in range(3)) > 0.5**2:
            return
        if self._rtl_phase == "climb":
            self._rtl_phase = "return"
            self._rtl_leg = Leg(here, (home[0], home[1], here[2]))
        elif self._rtl_phase == "return":
            self._rtl_phase = "loiter"
            self._rtl_loiter_until_s = self._t_s + self.params.get("RTL_LOIT_TIME") / 1000.0

    def _land_target(self, where: tuple[float, float, float]) -> Target:
        """LAND_SPEED [cm/s] below LAND_ALT_LOW [cm], LAND_SPEED_HIGH (0: WPNAV_SPEED_DN) above."""
        g = self.params.get
        height = self.home_ned_m()[2] - self.hold_here()[2]
        speed = g("LAND_SPEED") / 100.0
        if height > g("LAND_ALT_LOW") / 100.0:
            high = g("LAND_SPEED_HIGH") if "LAND_SPEED_HIGH" in self.params else 0.0
            speed = (high if high > 0 else g("WPNAV_SPEED_DN")) / 100.0
        return Target(
            (where[0], where[1], NAN), (0.0, 0.0, speed), (NAN, NAN, NAN), self._yaw_target()
        )

    def _tilt_limit_deg(self) -> float:
        return self.params.get("ANGLE_MAX") / 100.0

    def _update_speed_overrides(self) -> None:
        """DO_CHANGE_SPEED (and RTL_SPEED) reach the position controller as
        ``ModeGuided::set_speed_xy`` / ``set_speed_up`` / ``set_speed_down`` and
        ``AC_WPNav::set_speed_NE_cms`` pass them on (``pos_control->set_max_speed_accel_NE_cm``
        / ``_U_cm``): the shaping's speed limits, without changing the stored WPNAV_SPEED*."""
        o = dict(self._speed_override)
        if self._mode == "AUTO" and self._runner.speed_override_m_s is not None:
            o["xy"] = self._runner.speed_override_m_s
        ov = self._psc_overrides
        ov.clear()
        for key, name in (("xy", "WPNAV_SPEED"), ("up", "WPNAV_SPEED_UP"),
                          ("down", "WPNAV_SPEED_DN")):  # fmt: skip
            if key in o:
                ov[name] = o[key] * 100.0  # [cm/s], as stored

    def _control_target(self) -> Target | None:
        self._update_speed_overrides()
        mode = self._mode
        sim = self.sim
        yaw = self._yaw_target()
        dt = self.TICK_S
        if mode == "GUIDED":
            if not self._flying and sim.landed:
                return self.ground_idle_target()
            sub = self._gt_submode
            if sub in ("wp", "takeoff") and self._gt_leg is not None:
                # the destination itself goes to AC_PosControl (ModeGuided::pos_control_run:
                # input_pos_NEU_cm; takeoff: input_pos_vel_accel_U_cm), whose shaping limits
                # speed, acceleration and jerk; the leg only times "arrived"
                leg = self._gt_leg
                t = leg.step(dt, self._nav_limits())
                leg_yaw = self._gt_yaw if math.isfinite(self._gt_yaw) else t.yaw_rad
                return Target(leg.goal, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), leg_yaw)
            if sub == "angle":
                a = self._gt_a
                return Target((NAN, NAN, NAN), (NAN, NAN, self._angle_vz), (a[0], a[1], NAN),
                              self._gt_yaw)  # fmt: skip
            # velocity/acceleration targets have no position to shape toward
            # (input_vel_accel_NE_cm: the desired position follows the desired velocity)
            pos = (NAN, NAN, NAN) if sub in ("velaccel", "accel") else self._gt_p
            return Target(
                tuple(pos),  # type: ignore[arg-type]
                tuple(self._gt_v),  # type: ignore[arg-type]
                tuple(self._gt_a),  # type: ignore[arg-type]
                self._gt_yaw,
                self._gt_yaw_rate,
            )
        if mode == "AUTO":
            if sim.landed and (not self._flying or self._auto_land_at is not None):
                return self.ground_idle_target()
            if self._auto_land_at is not None:
                return self._land_target(self._auto_land_at)
            out = self._runner.step(dt)
            if isinstance(out, RunnerEvent):
                if out.kind == "rtl":
                    self._set_mode("RTL")
                    return hold_target(self.hold_here(), yaw)
                self._auto_land_at = out.where or self.hold_here()
                return self._land_target(self._auto_land_at)
            return Target(out.position_ned_m, out.velocity_ned_m_s, out.acceleration_ned_m_s2, yaw)
        if sim.landed:
            return self.ground_idle_target()
        if mode == "LAND":
            return self._land_target(self._hold_pos)
        if mode == "RTL":
            if self._rtl_phase == "land":
                return self._land_target(self.home_ned_m())
            if self._rtl_phase == "loiter" or self._rtl_leg is None:
                h = self.home_ned_m()
                return hold_target((h[0], h[1], self.hold_here()[2]), yaw)
            self._rtl_leg.step(dt, self._nav_limits())  # times "arrived"
            return Target(self._rtl_leg.goal, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw)
        if mode in ("STABILIZE", "ALT_HOLD", "ACRO"):
            h = self._hold_pos
            return Target((NAN, NAN, h[2]), (0.0, 0.0, 0.0), (NAN, NAN, NAN), yaw)
        return hold_target(self._hold_pos, yaw)

# mypy: disable-error-code="no-any-return"
# (pymavlink enums are untyped module attributes: every MAV_RESULT_* is Any to mypy)
"""PX4-like mock autopilot (offboard rules as PX4 main, Feb 2025, behaved in SITL/SIH).

Modes (HEARTBEAT.custom_mode = main << 16 | sub << 24): POSCTL (3), ALTCTL (2),
OFFBOARD (6), AUTO (4) with sub TAKEOFF 2, LOITER 3 ("HOLD"), MISSION 4, RTL 5, LAND 6.
Boots in HOLD. Parameters: the full table of PX4 SIH (``sitl_mocks/data/px4.tsv``).
The offboard rules follow ``src/modules/mavlink/mavlink_receiver.cpp``
(SET_POSITION_TARGET_LOCAL_NED: LOCAL_NED per type_mask; BODY_NED velocity rotated by
yaw, acceleration by the attitude, position ignored; other frames refused with a
STATUSTEXT; FORCE with acceleration refused) and the observed commander behaviour in
``shared/DESIGN.md``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from pymavlink.dialects.v20 import common

from sitl_mocks.autonav import MissionRunner, RunnerEvent, item_goal_ned
from sitl_mocks.base import MockAutopilot
from sitl_mocks.commands import Command, iparam
from sitl_mocks.navigation import Leg, LegLimits
from sitl_mocks.physics import NAN, Target, VehicleSim, hold_target
from sitl_mocks.posctl_px4 import Px4PosControl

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
    "MISSION": (_MAIN_AUTO, _SUB_MISSION),
    "RTL": (_MAIN_AUTO, _SUB_RTL),
    "LAND": (_MAIN_AUTO, _SUB_LAND),
}
_MODE_BY_CODE = {v: k for k, v in PX4_MODES.items()}

FORCE_ARM_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces (PX4 and ArduPilot)
STREAM_GAP_S = 0.5  # a gap longer than this breaks the "> 2 Hz" proof of life
STREAM_ESTABLISHED_S = 1.0  # setpoints must have streamed this long before arming in OFFBOARD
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
    PARAM_TABLE = "px4.tsv"
    HANDLED_MESSAGES = MockAutopilot.HANDLED_MESSAGES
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
        "VFR_HUD": 4.0,
        "MISSION_CURRENT": 1.0,
        "GPS_GLOBAL_ORIGIN": 0.1,
    }

    def _make_vehicle(self) -> VehicleSim:
        sim = super()._make_vehicle()
        vp = self.vehicle_params
        hover = vp.mass_kg * vp.gravity_m_s2 / vp.max_thrust_n
        # PositionControl + attitude response, reading the parameter store (self.params) by
        # real name every step, so a PARAM_SET changes the controller in flight
        sim.controller = Px4PosControl(self.params.view(), hover_thrust=hover)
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
        self._takeoff_leg: Leg | None = None
        self._rtl_phase = ""
        self._rtl_leg: Leg | None = None
        self._reposition_leg: Leg | None = None
        self._speed_override: dict[str, float] = {}
        self._runner = MissionRunner(self, self._nav_limits, lambda: self.params.get("NAV_ACC_RAD"))
        self._mission_land_at: tuple[float, float, float] | None = None
        self._takeoff_refused = False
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
            # OFFBOARD too: PX4 commander sets AUTO_ENABLED for every nav state that is not
            # manual (Commander.cpp, get_base_mode / vehicle_status base mode)
            extra |= m.MAV_MODE_FLAG_GUIDED_ENABLED | m.MAV_MODE_FLAG_AUTO_ENABLED
        return extra

    def _set_mode(self, mode: str) -> None:
        if mode == self._mode:
            return
        self._mode = mode
        self._hold_pos = self.hold_here()
        self._reposition_leg = None
        self._takeoff_leg = None
        self._speed_override = {}
        if mode == "TAKEOFF":
            self._takeoff_down_m = self.home_ned_m()[2] - self.params.get("MIS_TAKEOFF_ALT")
        if mode == "RTL":
            self._start_rtl()
        if mode == "MISSION":
            self._start_mission()
        elif self.mission.state_active:
            self.mission.state_active = False
        self._counters[f"mode_{mode}"] += 1

    # ------------------------------------------------------------------ navigation
    def _nav_limits(self) -> LegLimits:
        """Leg limits from MPC_XY_CRUISE, MPC_ACC_HOR, MPC_Z_V_AUTO_UP/DN (+ DO_CHANGE_SPEED)."""
        g = self.params.get
        o = self._speed_override
        return LegLimits(
            o.get("xy", g("MPC_XY_CRUISE")),
            g("MPC_ACC_HOR"),
            o.get("up", g("MPC_Z_V_AUTO_UP")),
            o.get("down", g("MPC_Z_V_AUTO_DN")),
            min(g("MPC_ACC_UP_MAX"), g("MPC_ACC_DOWN_MAX")),
        )

    def _start_rtl(self) -> None:
        """RTL (navigator/rtl.cpp, simplified): climb to RTL_RETURN_ALT above home if lower,
        fly home at cruise speed, descend to RTL_DESCEND_ALT, then land at MPC_LAND_SPEED."""
        here = self.hold_here()
        home = self.home_ned_m()
        climb_d = min(here[2], home[2] - self.params.get("RTL_RETURN_ALT"))
        self._rtl_phase = "climb"
        self._rtl_leg = Leg(here, (here[0], here[1], climb_d))

    def _start_mission(self) -> None:
        self._mission_land_at = None
        mission = self.mission
        if mission.current_seq >= mission.count() or mission.finished:
            mission.current_seq = 0
        if self.armed and not self.sim.landed:
            self._runner.start(mission.current_seq)
        elif self.armed:
            self._mission_takeoff()  # armed on the ground: take off, then fly the items
        else:
            mission.state_active = False

    def _mission_valid(self) -> bool:
        return self.mission.count() > 0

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
        if self._mode == "MISSION" and self._mission_land_at is not None:
            return m.MAV_LANDED_STATE_LANDING
        if self._mode == "TAKEOFF" and self._takeoff_leg is not None:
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
    def _handle_command(
        self, msg: Any, command: int, p: tuple[float, ...], cmd: Command
    ) -> int | None:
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
            return self._cmd_takeoff(cmd)
        if command == m.MAV_CMD_NAV_LAND:
            return self._request_mode(*PX4_MODES["LAND"])
        if command == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._request_mode(*PX4_MODES["RTL"])
        if command == m.MAV_CMD_DO_REPOSITION:
            return self._cmd_reposition(cmd)
        if command == m.MAV_CMD_DO_CHANGE_SPEED:
            return self._cmd_change_speed(cmd)
        if command == m.MAV_CMD_MISSION_START:
            # Commander.cpp VEHICLE_CMD_MISSION_START: param1 = first item, then AUTO.MISSION
            first = iparam(p[0], -1)
            if 0 <= first < self.mission.count():
                self.mission.current_seq = first
            return self._request_mode(*PX4_MODES["MISSION"])
        return m.MAV_RESULT_UNSUPPORTED

    def _alt_amsl(self, cmd: Command, z: float) -> float:
        """A command's altitude as AMSL: COMMAND_LONG param7 is AMSL on PX4; COMMAND_INT by
        its frame (relative frames add the home altitude)."""
        if cmd.frame is not None and cmd.frame in (
            self.m.MAV_FRAME_GLOBAL_RELATIVE_ALT, self.m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            self.m.MAV_FRAME_GLOBAL_TERRAIN_ALT, self.m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        ):  # fmt: skip
            return self.home_alt_amsl_m() + z
        return z

    def _cmd_takeoff(self, cmd: Command) -> int:
        m = self.m
        if self.faults.refuse_mode:
            self.statustext("Mode change denied (injected fault)", m.MAV_SEVERITY_CRITICAL)
            return m.MAV_RESULT_DENIED
        if not self.ready:
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        self._offboard_intent = False
        self._failsafe = False
        self._set_mode("TAKEOFF")
        z = cmd.p[6]
        if math.isfinite(z):
            down = self.local_ned(self.options.home_lat_deg, self.options.home_lon_deg,
                                  self._alt_amsl(cmd, z))[2]  # fmt: skip
            if down >= self.hold_here()[2] - 0.1:
                # navigator/takeoff.cpp: a takeoff altitude below the vehicle is not flown
                # (observed on SIH: MAVProxy "takeoff 5" sends 5 m AMSL)
                self.statustext("Already higher than takeoff altitude", m.MAV_SEVERITY_INFO)
                self._takeoff_down_m = self.hold_here()[2]
                self._takeoff_refused = True
                return m.MAV_RESULT_ACCEPTED
            self._takeoff_down_m = down
        self._takeoff_refused = False
        if self.armed:
            self._begin_takeoff()
        return m.MAV_RESULT_ACCEPTED

    def _begin_takeoff(self) -> None:
        here = self.hold_here()
        self._took_off = self._took_off or not self.sim.landed
        self._takeoff_leg = Leg(here, (here[0], here[1], self._takeoff_down_m))

    def _cmd_reposition(self, cmd: Command) -> int:
        """DO_REPOSITION (navigator_main.cpp): bit 0 of param2 switches to Hold, which then
        flies to the position (lat/lon NaN or 0 keep the current one, alt NaN keeps the
        altitude), at param1 ground speed if > 0, yaw param4 [rad] if finite."""
        m = self.m
        if self.faults.refuse_mode:
            self.statustext("Mode change denied (injected fault)", m.MAV_SEVERITY_CRITICAL)
            return m.MAV_RESULT_DENIED
        if iparam(cmd.p[1]) & 1 or self._mode == "HOLD":
            if self._mode != "HOLD":
                self._offboard_intent = False
                self._failsafe = False
                self._set_mode("HOLD")
        else:
            return m.MAV_RESULT_ACCEPTED  # not in Hold: the position is not used
        if not self.armed or self.sim.landed:
            return m.MAV_RESULT_ACCEPTED  # navigator ignores a reposition on the ground
        here = self.hold_here()
        lat, lon = cmd.lat_lon_deg
        valid = math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180
        if valid and (lat != 0.0 or lon != 0.0):  # INT32_MAX / NaN / 0: keep the position
            goal_n, goal_e, _ = self.local_ned(lat, lon, 0.0)
        else:
            goal_n, goal_e = here[0], here[1]
        z = cmd.p[6]
        goal_d = here[2]
        if math.isfinite(z):
            goal_d = self.local_ned(
                self.options.home_lat_deg, self.options.home_lon_deg, self._alt_amsl(cmd, z)
            )[2]
        yaw = cmd.p[3] if math.isfinite(cmd.p[3]) else NAN
        if cmd.p[0] > 0:
            self._speed_override["xy"] = cmd.p[0]
        self._reposition_leg = Leg(here, (goal_n, goal_e, goal_d), yaw)
        return m.MAV_RESULT_ACCEPTED

    def _cmd_change_speed(self, cmd: Command) -> int:
        """DO_CHANGE_SPEED: param1 0/1 ground speed, 2 climb, 3 descent; param2 m/s (> 0)."""
        m = self.m
        kind, speed = iparam(cmd.p[0], 1), cmd.p[1]
        if not (math.isfinite(speed) and speed > 0.0) or kind not in (0, 1, 2, 3):
            return m.MAV_RESULT_DENIED
        key = {0: "xy", 1: "xy", 2: "up", 3: "down"}[kind]
        self._speed_override[key] = speed
        if key == "xy":
            self._runner.speed_override_m_s = speed
        return m.MAV_RESULT_ACCEPTED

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
        if name == "MISSION" and not self._mission_valid():
            self.statustext(
                "Switching to Mission is currently not available", m.MAV_SEVERITY_CRITICAL
            )
            return m.MAV_RESULT_TEMPORARILY_REJECTED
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
        self.statustext("Armed by external command", m.MAV_SEVERITY_INFO)
        if self._mode == "TAKEOFF":
            alt = self.params.get("MIS_TAKEOFF_ALT")
            if (
                getattr(self, "_takeoff_refused", False)
                or self._takeoff_down_m >= self.hold_here()[2] - 0.1
            ):
                # observed on SIH: arming in TAKEOFF after a refused altitude
                self.statustext(f"Using default takeoff altitude: {alt:.1f} m", m.MAV_SEVERITY_INFO)
                self._takeoff_down_m = self.home_ned_m()[2] - alt
                self._takeoff_refused = False
            self._begin_takeoff()
        if self._mode == "MISSION":
            self._mission_takeoff()
        return m.MAV_RESULT_ACCEPTED

    def _mission_takeoff(self) -> None:
        """Armed on the ground in AUTO.MISSION: PX4 takes off to max(MIS_TAKEOFF_ALT, first
        item's altitude) (mission.cpp inserts a takeoff), then flies the items."""
        here = self.hold_here()
        first = self.mission.item(self.mission.current_seq)
        goal_d = self.home_ned_m()[2] - self.params.get("MIS_TAKEOFF_ALT")
        if first is not None:
            g = item_goal_ned(self, first, here)
            if g is not None:
                goal_d = min(goal_d, g[2])
        self._takeoff_down_m = goal_d
        self._takeoff_leg = Leg(here, (here[0], here[1], goal_d))
        self.mission.set_current(self.mission.current_seq, active=True)

    def _disarm(self, force: bool) -> int:
        m = self.m
        if not self.armed:
            return m.MAV_RESULT_ACCEPTED
        if not self.sim.landed and not force:
            # Commander.cpp disarm(): "Disarming denied: not landed" -> TEMPORARILY_REJECTED
            self.statustext("Disarming denied: not landed", m.MAV_SEVERITY_CRITICAL)
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        self._do_disarm("Disarmed by external command")
        return m.MAV_RESULT_ACCEPTED

    def _do_disarm(self, why: str, keep_mode: bool = False) -> None:
        self.armed = False
        self._failsafe = False
        self._takeoff_leg = None
        self.statustext(why, self.m.MAV_SEVERITY_INFO)
        if self._mode in ("LAND", "RTL", "TAKEOFF") and not keep_mode:
            self._set_mode("HOLD")

    def on_unknown_param_set(self, name: str) -> None:
        # mavlink_parameters.cpp: send_statustext_info
        self.statustext(f"[pm] unknown param: {name}", self.m.MAV_SEVERITY_INFO)

    def _on_mission_changed(self) -> None:
        if self._mode == "MISSION" and self.mission.count() == 0:
            self._set_mode("HOLD")

    def _on_mission_set_current(self, seq: int) -> None:
        if self._mode == "MISSION" and self.armed and not self.sim.landed:
            self._runner.start(seq)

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
        obc = self.params.get("COM_OBC_LOSS_T")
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
            if t - last > self.params.get("COM_OF_LOSS_T"):
                act = int(self.params.get("COM_OBL_RC_ACT"))
                self.statustext("Failsafe activated", m.MAV_SEVERITY_CRITICAL)
                if act == 7:
                    self._failsafe = True
                    self._do_disarm("Disarmed by failsafe")
                    return
                self._set_mode(_COM_OBL_RC_ACT_MODES.get(act, "POSCTL"))
                self._failsafe = True
        if self._mode == "TAKEOFF" and self._takeoff_leg is not None:
            p = self.sim.estimated_position_ned_m()
            if self._takeoff_leg.done and abs(p[2] - self._takeoff_down_m) < 0.1:
                h = self._hold_pos
                self._set_mode("HOLD")
                self._hold_pos = (h[0], h[1], self._takeoff_down_m)  # loiter at takeoff alt
        if self._mode == "MISSION" and self._takeoff_leg is not None:
            p = self.sim.estimated_position_ned_m()
            if self._takeoff_leg.done and abs(p[2] - self._takeoff_down_m) < 0.2:
                self._takeoff_leg = None
                self._runner.start(self.mission.current_seq)
        if self._mode == "RTL":
            self._rtl_logic()
        # auto-disarm (Commander.cpp auto-disarm: COM_DISARM_PRFLT / COM_DISARM_LAND)
        if self.sim.landed:
            if self._landed_since_s is None:
                self._landed_since_s = t
            if not self._took_off:
                climbing = self._takeoff_leg is not None
                prflt = self.params.get("COM_DISARM_PRFLT")
                if prflt > 0 and t - self._arm_t_s > prflt and not climbing:
                    self._do_disarm("Disarmed: no takeoff", keep_mode=True)
            elif t - self._landed_since_s > self.params.get("COM_DISARM_LAND") >= 0:
                self._do_disarm("Landing detected, disarmed")
        else:
            self._landed_since_s = None

    def _rtl_logic(self) -> None:
        leg = self._rtl_leg
        here = self.hold_here()
        if leg is None or not leg.done:
            return
        if sum((here[i] - leg.goal[i]) ** 2 for i in range(3)) > 0.5**2:
            return
        home = self.home_ned_m()
        if self._rtl_phase == "climb":
            self._rtl_phase = "return"
            self._rtl_leg = Leg(here, (home[0], home[1], here[2]))
        elif self._rtl_phase == "return":
            self._rtl_phase = "descend"
            descend_d = max(here[2], home[2] - self.params.get("RTL_DESCEND_ALT"))
            self._rtl_leg = Leg(here, (home[0], home[1], descend_d))
        elif self._rtl_phase == "descend":
            self._rtl_phase = "land"
            self._rtl_leg = None

    def _motor_authority(self) -> float:
        spool = self.options.spool_up_s
        if spool <= 0.0:
            return 1.0
        return min(1.0, max(0.0, (self._t_s - self._arm_t_s) / spool))

    def _land_target(self, where: tuple[float, float, float]) -> Target:
        speed = self.params.get("MPC_LAND_SPEED")
        return Target(
            (where[0], where[1], NAN), (0.0, 0.0, speed), (NAN, NAN, NAN), self.sim.yaw_rad
        )

    def _control_target(self) -> Target | None:
        mode = self._mode
        sim = self.sim
        yaw = sim.yaw_rad
        dt = self.TICK_S
        if mode == "OFFBOARD":
            if self._setpoint is None:
                return self.ground_idle_target() if sim.landed else hold_target(self._hold_pos, yaw)
            return self._setpoint
        if mode in ("TAKEOFF", "MISSION") and self._takeoff_leg is not None:
            return self._takeoff_leg.step(dt, self._takeoff_limits())
        if mode == "TAKEOFF":
            return self.ground_idle_target() if sim.landed else hold_target(self._hold_pos, yaw)
        if mode == "LAND":
            return self._land_target(self._hold_pos)
        if mode == "RTL":
            if self._rtl_phase == "land":
                return self._land_target(self.home_ned_m())
            if self._rtl_leg is not None:
                return self._rtl_leg.step(dt, self._nav_limits())
            return hold_target(self._hold_pos, yaw)
        if mode == "MISSION":
            if sim.landed and (not self._took_off or self._mission_land_at is not None):
                return self.ground_idle_target()
            if self._mission_land_at is not None:
                return self._land_target(self._mission_land_at)
            out = self._runner.step(dt)
            if isinstance(out, RunnerEvent):
                if out.kind == "rtl":
                    self._set_mode("RTL")
                    return hold_target(self.hold_here(), yaw)
                self._mission_land_at = out.where or self.hold_here()
                return self._land_target(self._mission_land_at)
            return out
        if mode in ("POSCTL", "ALTCTL"):
            h = self._hold_pos
            if self._rc_connected:
                return hold_target(h, yaw)
            # no RC: PX4's position mode with no stick input sinks (observed ~1 m/s)
            return Target((h[0], h[1], NAN), (0.0, 0.0, NO_RC_SINK_M_S), (NAN, NAN, NAN), yaw)
        # HOLD (with a reposition target: fly there, then loiter)
        if sim.landed:
            return self.ground_idle_target()
        leg = self._reposition_leg
        if leg is not None:
            target = leg.step(dt, self._nav_limits())
            if leg.done:
                self._hold_pos = leg.goal
                self._reposition_leg = None
            return target
        return hold_target(self._hold_pos, yaw)

    def _tilt_limit_deg(self) -> float:
        return self.params.get("MPC_TILTMAX_AIR")

    def _takeoff_limits(self) -> LegLimits:
        """Takeoff: MPC_TKO_SPEED, reached over MPC_TKO_RAMP_T (PX4's takeoff ramp)."""
        lim = self._nav_limits()
        g = self.params.get
        speed = g("MPC_TKO_SPEED")
        ramp = g("MPC_TKO_RAMP_T")
        accel_z = min(g("MPC_ACC_UP_MAX"), speed / ramp) if ramp > 0 else g("MPC_ACC_UP_MAX")
        return LegLimits(lim.speed_m_s, lim.accel_m_s2, speed, lim.down_m_s, accel_z)

# mypy: disable-error-code="no-any-return"
"""Telemetry-streams microservice: the stream scheduler and the messages both autopilots send.

A stream is a message name with an interval; ``DEFAULT_RATES_HZ`` of the personality gives
the boot rates, MAV_CMD_SET_MESSAGE_INTERVAL changes them (-1 off, 0 default, else µs,
capped at ``MAX_RATE_HZ``), MAV_CMD_GET_MESSAGE_INTERVAL reports them with MESSAGE_INTERVAL
(-1: off, 0: not available; as ``GCS_Common.cpp`` handle_command_get_message_interval and
PX4 ``mavlink_receiver.cpp`` get_message_interval do). A message is sendable when a builder
exists for it: a personality's ``_msg_<name>`` method or a service's ``msg_<name>``; a
builder returning None sends nothing (e.g. no position before the EKF has one).

Frames: LOCAL_POSITION_NED, ODOMETRY in local NED [m, m/s]; GLOBAL_POSITION_INT, GPS_RAW_INT
in WGS-84 degE7 and mm (flat earth around home, see ``MockAutopilot.geodetic``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from sitl_mocks.physics import NAN

if TYPE_CHECKING:
    from sitl_mocks.base import MockAutopilot

__all__ = ["TelemetryService"]

Builder = Callable[[], Any]


class TelemetryService:
    """Stream scheduler + the common message builders (``msg_<name>``)."""

    HANDLES: tuple[str, ...] = ()

    def __init__(self, mock: MockAutopilot, default_rates_hz: dict[str, float]) -> None:
        self.mock = mock
        self.default_rates_hz = dict(default_rates_hz)
        self.streams: dict[str, list[float]] = {}  # name -> [interval_s, next_due_s]
        self.builders: dict[str, Builder] = {}

    def register_builders(self, owner: object, prefix: str) -> None:
        """Every ``owner.<prefix><name>`` method becomes the builder of message NAME."""
        for attr in dir(owner):
            if attr.startswith(prefix):
                self.builders[attr[len(prefix) :].upper()] = getattr(owner, attr)

    def on_boot(self) -> None:
        t = self.mock.sim_time_s()
        self.streams = {
            name: [1.0 / hz, t + 0.001 * i]
            for i, (name, hz) in enumerate(self.default_rates_hz.items())
        }

    # --- intervals ---
    def stream_name(self, msg_id: int) -> str | None:
        cls = self.mock.m.mavlink_map.get(msg_id)
        if cls is None:
            return None
        name = cls.msgname if hasattr(cls, "msgname") else cls.name
        return str(name)

    def can_send(self, msg_id: int) -> bool:
        name = self.stream_name(msg_id)
        return name is not None and name in self.builders

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        m = self.mock.m
        name = self.stream_name(msg_id)
        if name is None or name not in self.builders or not math.isfinite(interval_us):
            return m.MAV_RESULT_UNSUPPORTED
        t = self.mock.sim_time_s()
        if interval_us < 0:
            self.streams.pop(name, None)
        elif interval_us == 0:
            hz = self.default_rates_hz.get(name)
            if hz is None:
                self.streams.pop(name, None)
            else:
                self.streams[name] = [1.0 / hz, t]
        else:
            interval_s = max(interval_us * 1e-6, 1.0 / self.mock.MAX_RATE_HZ)
            self.streams[name] = [interval_s, t]
        return m.MAV_RESULT_ACCEPTED

    def set_rate_hz(self, name: str, hz: float) -> None:
        """Start ``name`` at ``hz`` (capped), or stop it for hz <= 0 (REQUEST_DATA_STREAM)."""
        if hz <= 0:
            self.streams.pop(name, None)
        else:
            hz = min(hz, self.mock.MAX_RATE_HZ)
            self.streams[name] = [1.0 / hz, self.mock.sim_time_s()]

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: the current interval, -1 off, 0 not available."""
        name = self.stream_name(msg_id)
        if name is None or name not in self.builders:
            return 0
        slot = self.streams.get(name)
        return -1 if slot is None else round(slot[0] * 1e6)

    def send_once(self, msg_id: int) -> None:
        name = self.stream_name(msg_id)
        if name is not None:
            self.send_named(name)

    def send_named(self, name: str) -> None:
        builder = self.builders.get(name)
        if builder is None:
            return
        msg = builder()
        if msg is not None:
            self.mock.send(msg)

    def tick(self) -> None:
        t = self.mock.sim_time_s()
        for name, slot in list(self.streams.items()):
            interval, due = slot
            if t + 1e-9 < due:
                continue
            slot[1] = due + interval if due + interval > t else t + interval
            self.send_named(name)

    # ------------------------------------------------------------------ builders
    def msg_attitude(self) -> Any:
        s = self.mock.sim
        return self.mock.m.MAVLink_attitude_message(
            self.mock.boot_time_ms(), s.roll_rad, s.pitch_rad, s.yaw_rad,
            s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s,
        )  # fmt: skip

    def msg_attitude_quaternion(self) -> Any:
        s = self.mock.sim
        w, x, y, z = s.quaternion()
        return self.mock.m.MAVLink_attitude_quaternion_message(
            self.mock.boot_time_ms(), w, x, y, z,
            s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s, (1.0, 0.0, 0.0, 0.0),
        )  # fmt: skip

    def msg_local_position_ned(self) -> Any:
        p = self.mock.sim.estimated_position_ned_m()
        v = self.mock.sim.estimated_velocity_ned_m_s()  # the estimator's (wander included)
        return self.mock.m.MAVLink_local_position_ned_message(
            self.mock.boot_time_ms(), p[0], p[1], p[2], v[0], v[1], v[2]
        )

    def msg_global_position_int(self) -> Any:
        mock = self.mock
        p = mock.sim.estimated_position_ned_m()
        v = mock.sim.estimated_velocity_ned_m_s()
        lat, lon, alt = mock.geodetic(p)
        rel_alt_m = mock.home_ned_m()[2] - p[2]
        hdg = round(math.degrees(mock.sim.yaw_rad) % 360.0 * 100) % 36000
        return mock.m.MAVLink_global_position_int_message(
            mock.boot_time_ms(), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            round(rel_alt_m * 1000), round(v[0] * 100), round(v[1] * 100), round(v[2] * 100),
            hdg,
        )  # fmt: skip

    def msg_gps_raw_int(self) -> Any:
        mock = self.mock
        m = mock.m
        p = mock.sim.position_ned_m  # GPS measures the true position
        v = mock.sim.velocity_ned_m_s
        lat, lon, alt = mock.geodetic((p[0], p[1], p[2]))
        ground_speed = math.hypot(v[0], v[1])
        cog = round(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100) % 36000
        fix = m.GPS_FIX_TYPE_3D_FIX if mock.ready else m.GPS_FIX_TYPE_NO_FIX
        return m.MAVLink_gps_raw_int_message(
            mock.boot_time_us(), fix, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            80, 120, round(ground_speed * 100), cog, 12 if mock.ready else 0,
        )  # fmt: skip

    def msg_home_position(self) -> Any:
        mock = self.mock
        if not mock.ready:
            return None
        h = mock.home_ned_m()
        lat, lon, alt = mock.geodetic(h)
        return mock.m.MAVLink_home_position_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), h[0], h[1], h[2],
            (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, mock.boot_time_us(),
        )  # fmt: skip

    def msg_gps_global_origin(self) -> Any:
        """The EKF origin (local NED 0, 0, 0), once the estimator has a position."""
        mock = self.mock
        if not mock.ready:
            return None
        lat, lon, alt = mock.geodetic((0.0, 0.0, 0.0))
        return mock.m.MAVLink_gps_global_origin_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), mock.boot_time_us()
        )

    def msg_vfr_hud(self) -> Any:
        mock = self.mock
        s = mock.sim
        v = s.velocity_ned_m_s
        _, _, alt = mock.geodetic(s.estimated_position_ned_m())
        ground = math.hypot(v[0], v[1])
        heading = round(math.degrees(s.yaw_rad)) % 360
        throttle = round(100.0 * min(1.0, s.thrust_n() / s.params.max_thrust_n))
        return mock.m.MAVLink_vfr_hud_message(ground, ground, heading, throttle, alt, -v[2])

    def msg_extended_sys_state(self) -> Any:
        return self.mock.m.MAVLink_extended_sys_state_message(
            self.mock.m.MAV_VTOL_STATE_UNDEFINED, self.mock._landed_state()
        )

    def msg_odometry(self) -> Any:
        mock = self.mock
        m = mock.m
        s = mock.sim
        p = s.estimated_position_ned_m()
        vb = s.ned_to_body(s.estimated_velocity_ned_m_s())
        nan21 = [NAN] + [0.0] * 20
        return m.MAVLink_odometry_message(
            mock.boot_time_us(), m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_BODY_FRD,
            p[0], p[1], p[2], s.quaternion(), vb[0], vb[1], vb[2],
            s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s, nan21, nan21,
            mock._reset_counter, m.MAV_ESTIMATOR_TYPE_GPS_INS, 100,
        )  # fmt: skip

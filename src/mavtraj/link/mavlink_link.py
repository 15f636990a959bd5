"""pymavlink autopilot link with PX4 and ArduPilot (Copter) dialects.

Identity: HEARTBEAT at 1 Hz as MAV_TYPE_ONBOARD_CONTROLLER / MAV_AUTOPILOT_INVALID from
component MAV_COMP_ID_ONBOARD_COMPUTER (191), using the vehicle's system id once known
(pymavlink sends no heartbeat by itself). A receive thread keeps the state fresh; commands
go out as COMMAND_LONG with retries and wait for COMMAND_ACK, and mode/arming changes are
confirmed from the autopilot's HEARTBEAT, never from the ACK alone.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2 framing (pymavlink reads this at dialect load)

from pymavlink import mavutil

from mavtraj.clock import AutopilotClock, Clock, TimeSync, WallClock
from mavtraj.errors import (
    AutopilotMismatchError,
    EngagementError,
    InvalidInputError,
    LinkError,
    LinkTimeoutError,
)
from mavtraj.link.base import (
    AutopilotIdentity,
    AutopilotKind,
    AutopilotLink,
    FlightMode,
    LandedState,
    LinkHealth,
    PositionSample,
    VehicleState,
)
from mavtraj.link.mission import MISSION_MESSAGE_TYPES, MissionClient, MissionItem, Outgoing
from mavtraj.link.params import PARAM_MESSAGE_TYPES, ParamClient, ParamEncoding, ParamReadResult
from mavtraj.link.tlog import TlogWriter
from mavtraj.setpoints import Setpoint, type_mask

__all__ = ["ClockMode", "MavlinkLink", "check_connection", "px4_mode_name"]

log = logging.getLogger(__name__)
M = mavutil.mavlink

COMPANION_COMPONENT_ID = M.MAV_COMP_ID_ONBOARD_COMPUTER
HEARTBEAT_PERIOD_S = 1.0
_RECV_POLL_S = 0.02

# PX4 custom_mode: main mode in bits 16-23, sub mode in bits 24-31 (px4_custom_mode.h).
PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 5, 6, 7
PX4_SUB_AUTO_TAKEOFF, PX4_SUB_AUTO_LOITER, PX4_SUB_AUTO_MISSION = 2, 3, 4
PX4_SUB_AUTO_RTL, PX4_SUB_AUTO_LAND = 5, 6
_PX4_MAIN_NAMES = {
    PX4_MAIN_MANUAL: "MANUAL",
    PX4_MAIN_ALTCTL: "ALTCTL",
    PX4_MAIN_POSCTL: "POSCTL",
    PX4_MAIN_AUTO: "AUTO",
    PX4_MAIN_ACRO: "ACRO",
    PX4_MAIN_OFFBOARD: "OFFBOARD",
    PX4_MAIN_STABILIZED: "STABILIZED",
}
_PX4_AUTO_SUB_NAMES = {
    1: "READY",
    PX4_SUB_AUTO_TAKEOFF: "TAKEOFF",
    PX4_SUB_AUTO_LOITER: "LOITER",
    PX4_SUB_AUTO_MISSION: "MISSION",
    PX4_SUB_AUTO_RTL: "RTL",
    PX4_SUB_AUTO_LAND: "LAND",
}
# ArduCopter mode numbers (ArduCopter/mode.h, enum class Mode::Number).
COPTER_STABILIZE, COPTER_GUIDED, COPTER_LOITER, COPTER_LAND, COPTER_BRAKE = 0, 4, 5, 9, 17

_LANDED = {
    M.MAV_LANDED_STATE_UNDEFINED: LandedState.UNDEFINED,
    M.MAV_LANDED_STATE_ON_GROUND: LandedState.ON_GROUND,
    M.MAV_LANDED_STATE_IN_AIR: LandedState.IN_AIR,
    M.MAV_LANDED_STATE_TAKEOFF: LandedState.TAKEOFF,
    M.MAV_LANDED_STATE_LANDING: LandedState.LANDING,
}

# Telemetry we ask for, [Hz] (autopilot time).
_TELEMETRY_RATES_HZ = {
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 2.0,
}


_NET_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
_LISTEN_SCHEMES = ("udpin", "udp", "tcpin")
_CONNECTION_FORMS = (
    "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial device"
)


def check_connection(connection: str) -> tuple[str, str, int | None]:
    """Validate a pymavlink connection string before anything is opened.

    Returns ``(scheme, host_or_device, port)``; scheme ``"serial"`` for a device path (port
    None). Raises :class:`InvalidInputError` naming the string and what is wrong with it.
    """
    if not isinstance(connection, str) or not connection.strip():
        raise InvalidInputError(f"connection {connection!r}: expected {_CONNECTION_FORMS}")
    scheme, sep, rest = connection.partition(":")
    if sep and scheme in _NET_SCHEMES:
        host, sep2, port_text = rest.rpartition(":")
    elif sep and not connection.startswith(("/", ".")) and connection.count(":") == 1:
        scheme, host, sep2, port_text = "udp", scheme, ":", rest  # HOST:PORT: UDP input
    else:
        if not os.path.exists(connection):
            raise InvalidInputError(
                f"connection {connection!r}: no such serial device (expected {_CONNECTION_FORMS})"
            )
        return "serial", connection, None
    if not sep2 or not host:
        raise InvalidInputError(f"connection {connection!r}: expected {scheme}:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise InvalidInputError(
            f"connection {connection!r}: port {port_text!r} is not a number"
        ) from None
    low = 0 if scheme in _LISTEN_SCHEMES else 1
    if not low <= port <= 65535:
        raise InvalidInputError(f"connection {connection!r}: port {port} is outside [{low}, 65535]")
    return scheme, host, port


def _refuse_taken_udp_port(host: str, port: int, connection: str) -> None:
    """pymavlink binds udpin with SO_REUSEADDR, so a second listener on the same port would
    start and share (or steal) the traffic: probe with a plain bind first and refuse."""
    if port == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise InvalidInputError(
                    f"connection {connection!r}: UDP port {port} is already in use "
                    "(another mavtraj or ground station listens there)"
                ) from None
            raise LinkError(f"cannot open {connection!r}: {exc}") from None


class _SendErrorTrap:
    """Wraps pymavlink's UDP socket: ``mavudp.write`` swallows ``socket.error``, so a failed
    send would never be seen; the trap keeps the error for :meth:`MavlinkLink._send`."""

    def __init__(self, sock: Any) -> None:
        self._sock = sock
        self.error: OSError | None = None

    def sendto(self, *args: Any) -> Any:
        try:
            return self._sock.sendto(*args)
        except OSError as exc:
            self.error = exc
            raise

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


class ClockMode:
    AUTO = "auto"  # follow the autopilot's clock if it runs off real time by more than 2 %
    WALL = "wall"
    AUTOPILOT = "autopilot"
    ALL = (AUTO, WALL, AUTOPILOT)


def px4_mode_name(custom_mode: int) -> str:
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    name = _PX4_MAIN_NAMES.get(main, f"MAIN{main}")
    if main == PX4_MAIN_AUTO:
        name += "." + _PX4_AUTO_SUB_NAMES.get(sub, f"SUB{sub}")
    return name


def _px4_main_sub(mode: FlightMode) -> tuple[int, int]:
    if mode is FlightMode.GUIDED:
        return PX4_MAIN_OFFBOARD, 0
    if mode is FlightMode.HOLD:
        return PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER
    return PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND


def _copter_mode(mode: FlightMode) -> int:
    return {
        FlightMode.GUIDED: COPTER_GUIDED,
        FlightMode.HOLD: COPTER_LOITER,
        FlightMode.LAND: COPTER_LAND,
    }[mode]


def _result_name(result: int) -> str:
    entry = M.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else str(result)


def _cmd_name(cmd: int) -> str:
    entry = M.enums["MAV_CMD"].get(cmd)
    return entry.name if entry is not None else str(cmd)


@dataclass
class _Ack:
    result: int
    local_s: float


class _Rate:
    """Arrival rate over a sliding window [Hz]."""

    def __init__(self, window_s: float = 3.0) -> None:
        self._t: deque[float] = deque()
        self._w = window_s

    def add(self, t: float) -> None:
        self._t.append(t)
        while self._t and self._t[0] < t - self._w:
            self._t.popleft()

    def hz(self, now: float) -> float:
        while self._t and self._t[0] < now - self._w:
            self._t.popleft()
        if len(self._t) < 2:
            return 0.0
        return (len(self._t) - 1) / max(self._t[-1] - self._t[0], 1e-9)


class MavlinkLink(AutopilotLink):
    """A pymavlink link to a PX4 or ArduPilot autopilot.

    ``connection`` is a pymavlink connection string (``udpout:127.0.0.1:14540``,
    ``udpin:127.0.0.1:14540``, ``tcp:127.0.0.1:5760``, a serial device). ``expected``
    (if given) must match what the autopilot's HEARTBEAT says, or :meth:`identify` raises.
    """

    def __init__(
        self,
        connection: str,
        expected: AutopilotKind | None = None,
        *,
        system_id: int | None = None,
        baud: int = 57600,
        record_path: str | None = None,
        clock_mode: str = ClockMode.AUTO,
        time_source: Callable[[], float] = time.monotonic,
    ) -> None:
        if clock_mode not in ClockMode.ALL:
            raise InvalidInputError(
                f"clock_mode must be one of {ClockMode.ALL}, got {clock_mode!r}"
            )
        if system_id is not None and not 1 <= system_id <= 255:
            raise InvalidInputError(f"system_id must be in [1, 255], got {system_id}")
        self._connection = connection
        self._expected = expected
        self._sysid_hint = system_id
        self._baud = baud
        self._record_path = record_path
        self._clock_mode = clock_mode
        self._mono = time_source
        self._conn: Any = None
        self._recorder: TlogWriter | None = None
        self._send_lock = threading.Lock()
        self._cv = threading.Condition()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._t_open = self._mono()
        self.sync = TimeSync()
        self._clock: Clock | None = None
        # state (guarded by _cv)
        self._ident: AutopilotIdentity | None = None
        self._hb_local: float | None = None
        self._base_mode = 0
        self._custom_mode = 0
        self._pos: tuple[float, float, float] | None = None
        self._vel: tuple[float, float, float] | None = None
        self._pos_local: float | None = None
        self._pos_ap: float | None = None
        self._yaw: float | None = None
        self._landed = LandedState.UNDEFINED
        self._acks: dict[int, _Ack] = {}
        self._statustext: deque[tuple[float, str]] = deque(maxlen=20)
        self._ekf_flags: int | None = None
        self._hb_rate = _Rate()
        self._pos_rate = _Rate()
        self._setpoints_sent = 0
        self._recv_error: BaseException | None = None
        self._thread_error: BaseException | None = None
        self._telemetry_rejected = 0
        self._send_trap: _SendErrorTrap | None = None
        self._record_final: dict[str, object] | None = None
        self._timesync_sent: deque[int] = deque(maxlen=8)
        self._positions: deque[PositionSample] = deque(maxlen=20000)
        self._param_client: ParamClient | None = None
        self._mission_client: MissionClient | None = None

    # ------------------------------------------------------------------ transport
    @property
    def kind(self) -> AutopilotKind:
        if self._ident is None:
            return self._expected or AutopilotKind.OTHER
        return self._ident.kind

    def connect(self) -> None:
        if self._conn is not None:
            return
        scheme, host, port = check_connection(self._connection)
        if scheme in ("udpin", "udp") and port is not None:
            _refuse_taken_udp_port(host, port, self._connection)
        try:
            self._conn = mavutil.mavlink_connection(
                self._connection,
                baud=self._baud,
                source_system=self._sysid_hint or 1,
                source_component=COMPANION_COMPONENT_ID,
                dialect="ardupilotmega",
                autoreconnect=False,
                retries=2,
            )
        except Exception as exc:  # OSError, serial.SerialException, OverflowError, ...
            raise LinkError(f"cannot open {self._connection!r}: {exc}") from exc
        port_obj = getattr(self._conn, "port", None)
        if isinstance(self._conn, mavutil.mavudp) and port_obj is not None:
            self._send_trap = _SendErrorTrap(port_obj)
            self._conn.port = self._send_trap
        if self._record_path is not None:
            try:
                self._recorder = TlogWriter(self._record_path)
            except LinkError:
                with contextlib.suppress(Exception):
                    self._conn.close()
                self._conn = None
                raise
            # Sent frames are queued for the log just before they go on the wire (pymavlink's
            # MAVLink.send packs, then calls file.write): recorded after the send, a reply that
            # the receive thread logs at once could stand before its request in the log.
            wire_write = self._conn.write
            recorder = self._recorder

            def write_and_record(buf: bytes) -> Any:
                recorder.write(buf)
                return wire_write(buf)

            self._conn.write = write_and_record
        self._t_open = self._mono()
        for target, name in ((self._recv_loop, "recv"), (self._heartbeat_loop, "heartbeat")):
            th = threading.Thread(target=target, name=f"mavtraj-link-{name}", daemon=True)
            th.start()
            self._threads.append(th)
        log.info("opened %s", self._connection)

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            if th is not threading.current_thread():
                th.join(2.0)
        self._threads.clear()
        if self._conn is not None:
            with contextlib.suppress(OSError):  # closing a dead socket
                self._conn.close()
            self._conn = None
        if self._recorder is not None:
            self._recorder.close()
            self._record_final = self._recorder.stats()
            self._recorder = None

    def _send(self, msg: Any) -> None:
        conn = self._conn
        if conn is None:
            raise LinkError("link is not open")
        with self._send_lock:
            trap = self._send_trap
            try:
                conn.mav.send(msg)
            except OSError as exc:
                raise LinkError(f"send failed on {self._connection!r}: {exc}") from exc
            if trap is not None and trap.error is not None:
                err, trap.error = trap.error, None
                raise LinkError(f"send failed on {self._connection!r}: {err}") from err

    @property
    def thread_error(self) -> BaseException | None:
        """An unexpected error that stopped the heartbeat or receive thread (else None)."""
        return self._thread_error

    @property
    def telemetry_rejected(self) -> int:
        """LOCAL_POSITION_NED samples ignored because a field was not finite."""
        with self._cv:
            return self._telemetry_rejected

    def record_stats(self) -> dict[str, object] | None:
        """What the --record tlog writer did (None when not recording)."""
        if self._recorder is not None:
            return self._recorder.stats()
        return self._record_final

    def _heartbeat_loop(self) -> None:
        try:
            next_t = self._mono()
            while not self._stop.is_set():
                conn = self._conn
                if conn is None:
                    return
                try:
                    self._send(
                        conn.mav.heartbeat_encode(
                            M.MAV_TYPE_ONBOARD_CONTROLLER,
                            M.MAV_AUTOPILOT_INVALID,
                            0,
                            0,
                            M.MAV_STATE_ACTIVE,
                        )
                    )
                    if self._ident is not None:
                        # TIMESYNC request: the answer gives the autopilot's clock offset
                        # (PX4 Timesync, ArduPilot GCS_MAVLINK::handle_timesync).
                        ts1 = int(self._mono() * 1e9)
                        self._timesync_sent.append(ts1)
                        self._send(conn.mav.timesync_encode(0, ts1))
                except LinkError as exc:
                    log.debug("heartbeat not sent: %s", exc)
                next_t += HEARTBEAT_PERIOD_S
                self._stop.wait(max(0.0, next_t - self._mono()))
        except Exception as exc:  # the flight must hear of it: hand over
            self._thread_error = exc
            log.error("heartbeat thread stopped by an error: %r", exc)

    def _recv_loop(self) -> None:
        while not self._stop.is_set():
            conn = self._conn
            if conn is None:
                return
            try:
                msg = conn.recv_match(blocking=True, timeout=_RECV_POLL_S)
            except Exception as exc:  # OSError, ValueError, struct.error, ... from pymavlink
                if self._stop.is_set():
                    return
                log.debug("receive error: %s", exc)
                self._recv_error = exc
                time.sleep(_RECV_POLL_S)
                continue
            if msg is None:
                continue
            try:
                self._handle(msg)
            except Exception:  # one malformed message must not kill the receiver
                log.exception("error handling %s", msg.get_type())

    # ------------------------------------------------------------------ receive
    def _handle(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        now = self._mono()
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        with self._cv:
            ident = self._ident
            if mtype == "HEARTBEAT" and ident is None:
                if msg.autopilot == M.MAV_AUTOPILOT_INVALID or msg.type in (
                    M.MAV_TYPE_GCS,
                    M.MAV_TYPE_ONBOARD_CONTROLLER,
                ):
                    return
                if self._sysid_hint is not None and src_sys != self._sysid_hint:
                    return
                kind = {
                    M.MAV_AUTOPILOT_PX4: AutopilotKind.PX4,
                    M.MAV_AUTOPILOT_ARDUPILOTMEGA: AutopilotKind.ARDUPILOT,
                }.get(msg.autopilot, AutopilotKind.OTHER)
                ident = AutopilotIdentity(kind, src_sys, src_comp, msg.autopilot, msg.type)
                self._ident = ident
                self._conn.mav.srcSystem = src_sys  # speak as part of this vehicle
                log.info("autopilot %s: system %d component %d", kind.value, src_sys, src_comp)
            if ident is None or src_sys != ident.system_id:
                return
            if self._recorder is not None:
                self._recorder.write(msg.get_msgbuf())
            if mtype in PARAM_MESSAGE_TYPES:
                if self._param_client is not None:
                    self._param_client.handle(msg)  # takes only the client's own lock
                return
            if mtype in MISSION_MESSAGE_TYPES:
                if self._mission_client is not None:
                    self._mission_client.handle(msg)  # takes only the client's own lock
                if mtype != "HOME_POSITION":
                    return
            if mtype == "COMMAND_ACK":
                self._acks[msg.command] = _Ack(msg.result, now)
                self._cv.notify_all()
                return
            if mtype == "STATUSTEXT":
                text = msg.text if isinstance(msg.text, str) else str(msg.text)
                self._statustext.append((now, text.rstrip("\x00")))
                log.info("autopilot says: %s", text)
                return
            if src_comp != ident.component_id:
                return
            if mtype == "HEARTBEAT":
                self._hb_local = now
                self._hb_rate.add(now)
                self._base_mode = msg.base_mode
                self._custom_mode = msg.custom_mode
                self._cv.notify_all()
            elif mtype == "LOCAL_POSITION_NED":
                fields = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
                if not all(math.isfinite(x) for x in fields):
                    # Non-finite telemetry is no telemetry: the sample is not taken, so the
                    # watchdog sees it as lost (stale) and holds.
                    self._telemetry_rejected += 1
                    if self._telemetry_rejected == 1:
                        log.warning("non-finite LOCAL_POSITION_NED ignored: %s", fields)
                    return
                self._pos = (msg.x, msg.y, msg.z)
                self._vel = (msg.vx, msg.vy, msg.vz)
                self._pos_local = now
                self._pos_ap = msg.time_boot_ms / 1000.0
                self._pos_rate.add(now)
                self._positions.append(PositionSample(self._pos_ap, now, self._pos, self._vel))
                self.sync.observe(msg.time_boot_ms / 1000.0, now)
                self._cv.notify_all()
            elif mtype == "ATTITUDE":
                self._yaw = msg.yaw
                self.sync.observe(msg.time_boot_ms / 1000.0, now)
            elif mtype == "SYSTEM_TIME":
                if msg.time_boot_ms > 0:
                    self.sync.observe(msg.time_boot_ms / 1000.0, now)
            elif mtype == "EXTENDED_SYS_STATE":
                self._landed = _LANDED.get(msg.landed_state, LandedState.UNDEFINED)
                self._cv.notify_all()
            elif mtype == "EKF_STATUS_REPORT":
                self._ekf_flags = msg.flags
            elif mtype == "TIMESYNC" and msg.tc1 != 0 and msg.ts1 in self._timesync_sent:
                self.sync.observe_roundtrip(msg.tc1 / 1e9, msg.ts1 / 1e9, now)

    def _wait_for(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        deadline = self._mono() + timeout_s
        with self._cv:
            while not pred():
                remaining = deadline - self._mono()
                if remaining <= 0:
                    return False
                self._cv.wait(min(remaining, 0.1))
            return True

    def drain_positions(self) -> list[PositionSample]:
        with self._cv:
            out = list(self._positions)
            self._positions.clear()
        return out

    def recent_statustext(self, since_local_s: float) -> list[str]:
        with self._cv:
            return [t for (ts, t) in self._statustext if ts >= since_local_s]

    # ------------------------------------------------------------------ state
    def identify(self, timeout_s: float) -> AutopilotIdentity:
        if self._conn is None:
            self.connect()
        if not self._wait_for(
            lambda: self._ident is not None and self._hb_local is not None, timeout_s
        ):
            raise LinkTimeoutError(
                f"no autopilot HEARTBEAT on {self._connection!r} within {timeout_s:g} s "
                "(is the autopilot running, and is the connection string right?)"
            )
        ident = self._ident
        assert ident is not None
        if self._expected is not None and ident.kind is not self._expected:
            raise AutopilotMismatchError(
                f"--autopilot {self._expected.value} given, but system {ident.system_id} "
                f"identifies as {ident.kind.value} (HEARTBEAT.autopilot={ident.autopilot_code})"
            )
        return ident

    def _in_guided(self) -> bool:
        kind = self.kind
        if not self._base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return False
        if kind is AutopilotKind.PX4:
            return (self._custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD
        if kind is AutopilotKind.ARDUPILOT:
            return self._custom_mode == COPTER_GUIDED
        return False

    def _mode_name(self) -> str:
        if self.kind is AutopilotKind.PX4:
            return px4_mode_name(self._custom_mode)
        if self.kind is AutopilotKind.ARDUPILOT:
            return str(mavutil.mode_mapping_acm.get(self._custom_mode, f"MODE{self._custom_mode}"))
        return f"MODE{self._custom_mode}"

    def state(self) -> VehicleState:
        with self._cv:
            return VehicleState(
                position_ned_m=self._pos,
                velocity_ned_m_s=self._vel,
                position_local_s=self._pos_local,
                position_autopilot_s=self._pos_ap,
                yaw_rad=self._yaw,
                mode_name=self._mode_name(),
                custom_mode=self._custom_mode,
                in_guided_mode=self._in_guided(),
                armed=bool(self._base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
                landed=self._landed,
                heartbeat_local_s=self._hb_local,
            )

    def health(self) -> LinkHealth:
        now = self._mono()
        with self._cv:
            hb = now - self._hb_local if self._hb_local is not None else math.inf
            tel = now - self._pos_local if self._pos_local is not None else math.inf
            return LinkHealth(
                heartbeat_age_s=hb,
                telemetry_age_s=tel,
                heartbeat_rate_hz=self._hb_rate.hz(now),
                telemetry_rate_hz=self._pos_rate.hz(now),
                setpoints_sent=self._setpoints_sent,
            )

    def clock(self) -> Clock:
        if self._clock is None:
            mode = self._clock_mode
            if mode == ClockMode.AUTO:
                fit = self.sync.estimate()
                rate = 1.0 if fit is None else fit[1]
                mode = ClockMode.AUTOPILOT if abs(rate - 1.0) > 0.02 else ClockMode.WALL
                log.info("autopilot clock runs at %.3f x real time: using the %s clock", rate, mode)
            self._clock = (
                AutopilotClock(self.sync) if mode == ClockMode.AUTOPILOT else WallClock(self.sync)
            )
        return self._clock

    def wait_ready(self, timeout_s: float) -> VehicleState:
        t_start = self._mono()
        for msg_id, hz in _TELEMETRY_RATES_HZ.items():
            try:
                self.command(
                    M.MAV_CMD_SET_MESSAGE_INTERVAL,
                    (float(msg_id), 1e6 / hz, 0, 0, 0, 0, 0),
                    timeout_s=1.0,
                    retries=2,
                )
            except (EngagementError, LinkTimeoutError) as exc:
                log.warning("telemetry rate request for message %d not honoured: %s", msg_id, exc)

        def ready() -> bool:
            if self._pos is None or self._vel is None or self._hb_local is None:
                return False
            if self.kind is AutopilotKind.ARDUPILOT and self._ekf_flags is not None:
                need = M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS
                if self._ekf_flags & need != need:
                    return False
            # enough time-stamped samples over >= 1 s to know the autopilot's clock rate
            return self._mono() - t_start >= 1.0 and self.sync.sample_count >= 10

        remaining = timeout_s - (self._mono() - t_start)
        if not self._wait_for(ready, max(0.0, remaining)):
            raise LinkTimeoutError(
                f"autopilot on {self._connection!r} gave no local position estimate within "
                f"{timeout_s:g} s (LOCAL_POSITION_NED missing or EKF not using position)"
            )
        return self.state()

    # ------------------------------------------------------------------ commands
    def command(
        self,
        cmd: int,
        params: tuple[float, float, float, float, float, float, float],
        timeout_s: float = 3.0,
        retries: int = 3,
    ) -> int:
        """COMMAND_LONG with retries; returns the ACK's MAV_RESULT (IN_PROGRESS waited out).

        Raises :class:`LinkTimeoutError` if no ACK arrives within ``timeout_s`` in all.
        """
        ident = self._ident
        if ident is None:
            raise LinkError("command before the autopilot was identified")
        attempts = max(1, retries)
        per_try = timeout_s / attempts
        for confirmation in range(attempts):
            with self._cv:
                self._acks.pop(cmd, None)
            self._send(
                self._conn.mav.command_long_encode(
                    ident.system_id, ident.component_id, cmd, confirmation, *params
                )
            )
            deadline = self._mono() + per_try
            while True:
                got = self._wait_for(lambda: cmd in self._acks, max(0.0, deadline - self._mono()))
                if not got:
                    break
                with self._cv:
                    ack = self._acks.pop(cmd)
                if ack.result == M.MAV_RESULT_IN_PROGRESS:
                    deadline = self._mono() + per_try
                    continue
                return ack.result
            log.debug(
                "no COMMAND_ACK for %s (try %d/%d)", _cmd_name(cmd), confirmation + 1, attempts
            )
        raise LinkTimeoutError(
            f"no COMMAND_ACK for {_cmd_name(cmd)} from system {ident.system_id} "
            f"after {attempts} tries in {timeout_s:g} s"
        )

    def _refusal(self, what: str, result: int, since: float) -> EngagementError:
        texts = self.recent_statustext(since)
        why = f" ({'; '.join(texts[-3:])})" if texts else ""
        return EngagementError(f"{what} refused by the autopilot: {_result_name(result)}{why}")

    def _mode_params(
        self, mode: FlightMode
    ) -> tuple[float, float, float, float, float, float, float]:
        flag = float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if self.kind is AutopilotKind.PX4:
            main, sub = _px4_main_sub(mode)
            return (flag, float(main), float(sub), 0, 0, 0, 0)
        if self.kind is AutopilotKind.ARDUPILOT:
            return (flag, float(_copter_mode(mode)), 0, 0, 0, 0, 0)
        raise EngagementError(f"cannot command modes on a {self.kind.value} autopilot")

    def _mode_is(self, mode: FlightMode) -> bool:
        if not self._base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return False
        if self.kind is AutopilotKind.PX4:
            main, sub = _px4_main_sub(mode)
            got_main = (self._custom_mode >> 16) & 0xFF
            got_sub = (self._custom_mode >> 24) & 0xFF
            return got_main == main and (sub == 0 or got_sub == sub)
        return self._custom_mode == _copter_mode(mode)

    def set_mode(self, mode: FlightMode, timeout_s: float = 5.0) -> None:
        """Request ``mode`` (MAV_CMD_DO_SET_MODE) until HEARTBEAT shows it, or raise.

        A TEMPORARILY_REJECTED or an accepted-then-overridden request is retried until
        ``timeout_s``; DENIED/UNSUPPORTED/FAILED end at once.
        """
        params = self._mode_params(mode)
        t0 = self._mono()
        deadline = t0 + timeout_s
        last = M.MAV_RESULT_ACCEPTED
        while True:
            remaining = deadline - self._mono()
            if remaining <= 0:
                break
            if self._mode_is(mode):
                return
            result = self.command(
                M.MAV_CMD_DO_SET_MODE, params, timeout_s=min(3.0, max(remaining, 0.5))
            )
            last = result
            if result in (M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED):
                raise self._refusal(f"mode {mode.value}", result, t0)
            wait = min(1.5 * HEARTBEAT_PERIOD_S, max(0.0, deadline - self._mono()))
            if self._wait_for(lambda: self._mode_is(mode), wait):
                log.info("mode %s confirmed by HEARTBEAT (%s)", mode.value, self._mode_name())
                return
        if self._mode_is(mode):
            return
        if last == M.MAV_RESULT_ACCEPTED:
            raise EngagementError(
                f"mode {mode.value} was acknowledged but HEARTBEAT still shows "
                f"{self._mode_name()} after {timeout_s:g} s "
                "(overridden, e.g. by the RC mode switch)"
            )
        raise self._refusal(f"mode {mode.value}", last, t0)

    def arm(self, timeout_s: float = 5.0) -> None:
        """Arm (MAV_CMD_COMPONENT_ARM_DISARM) and wait until HEARTBEAT says armed."""
        t0 = self._mono()
        deadline = t0 + timeout_s
        last = M.MAV_RESULT_ACCEPTED

        def armed() -> bool:
            return bool(self._base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

        while self._mono() < deadline:
            if armed():
                return
            result = self.command(
                M.MAV_CMD_COMPONENT_ARM_DISARM,
                (1, 0, 0, 0, 0, 0, 0),
                timeout_s=min(3.0, max(deadline - self._mono(), 0.5)),
            )
            last = result
            if result in (M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED):
                raise self._refusal("arming", result, t0)
            wait = min(1.5 * HEARTBEAT_PERIOD_S, max(0.0, deadline - self._mono()))
            if result == M.MAV_RESULT_TEMPORARILY_REJECTED:
                time.sleep(min(0.5, wait))
                continue
            if self._wait_for(armed, wait):
                log.info("armed (confirmed by HEARTBEAT)")
                return
        if armed():
            return
        raise self._refusal("arming", last, t0)

    def disarm(self, timeout_s: float = 5.0) -> None:
        """Disarm (MAV_CMD_COMPONENT_ARM_DISARM 0, not forced) and wait for HEARTBEAT.

        Only used on the ground after mavtraj itself armed and the engagement failed; the
        autopilot refuses it in the air (neither PX4 nor ArduPilot disarm a flying vehicle
        without the force magic number, which mavtraj never sends)."""
        t0 = self._mono()
        deadline = t0 + timeout_s
        last = M.MAV_RESULT_ACCEPTED

        def disarmed() -> bool:
            return not self._base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED

        while self._mono() < deadline:
            if disarmed():
                return
            last = self.command(
                M.MAV_CMD_COMPONENT_ARM_DISARM,
                (0, 0, 0, 0, 0, 0, 0),
                timeout_s=min(3.0, max(deadline - self._mono(), 0.5)),
            )
            if last in (M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED):
                raise self._refusal("disarming", last, t0)
            wait = min(1.5 * HEARTBEAT_PERIOD_S, max(0.0, deadline - self._mono()))
            if self._wait_for(disarmed, wait):
                log.info("disarmed (confirmed by HEARTBEAT)")
                return
        if disarmed():
            return
        raise self._refusal("disarming", last, t0)

    def takeoff(self, altitude_m: float, timeout_s: float = 5.0) -> None:
        if not (math.isfinite(altitude_m) and altitude_m > 0):
            raise InvalidInputError(f"takeoff altitude must be > 0 m, got {altitude_m!r}")
        t0 = self._mono()
        result = self.command(
            M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, 0, 0, altitude_m), timeout_s
        )
        if result != M.MAV_RESULT_ACCEPTED:
            raise self._refusal("takeoff", result, t0)

    # ------------------------------------------------------------------ parameters
    def param_client(self) -> ParamClient:
        """The PARAM protocol client of this link (made on first use, after identify()).

        Integers are decoded bytewise on PX4 and as C casts on ArduPilot
        (``../shared/data/conformance/README.md``).
        """
        ident = self._ident
        if ident is None:
            raise LinkError("parameters before the autopilot was identified")
        if self._param_client is None:
            encoding = (
                ParamEncoding.BYTEWISE if ident.kind is AutopilotKind.PX4 else ParamEncoding.C_CAST
            )

            def send_request(name: str) -> None:
                self._send(
                    self._conn.mav.param_request_read_encode(
                        ident.system_id, ident.component_id, name.encode("ascii"), -1
                    )
                )

            self._param_client = ParamClient(
                send_request, encoding, component_id=ident.component_id, time_source=self._mono
            )
        return self._param_client

    def read_params(self, names: Iterable[str], timeout_s: float | None = None) -> ParamReadResult:
        """Read named parameters (pipelined, 3 tries of 0.75 s a name); missing ones are listed."""
        return self.param_client().read(names, timeout_s=timeout_s)

    # ------------------------------------------------------------------ mission
    def mission_client(self) -> MissionClient:
        """The mission protocol client of this link (made on first use, after identify())."""
        ident = self._ident
        if ident is None:
            raise LinkError("mission before the autopilot was identified")
        if self._mission_client is None:

            def send(out: Outgoing) -> None:
                mav = self._conn.mav
                sysid, compid = ident.system_id, ident.component_id
                if out.kind == "REQUEST_LIST":
                    msg = mav.mission_request_list_encode(sysid, compid, 0)
                elif out.kind == "REQUEST_INT":
                    msg = mav.mission_request_int_encode(sysid, compid, out.seq, 0)
                elif out.kind == "REQUEST":
                    msg = mav.mission_request_encode(sysid, compid, out.seq, 0)
                else:
                    msg = mav.mission_ack_encode(sysid, compid, out.result, 0)
                self._send(msg)

            def request_message(msg_id: int) -> None:
                self._send(
                    self._conn.mav.command_long_encode(
                        ident.system_id, ident.component_id, M.MAV_CMD_REQUEST_MESSAGE, 0,
                        msg_id, 0, 0, 0, 0, 0, 0,
                    )
                )  # fmt: skip

            self._mission_client = MissionClient(
                send,
                request_message=request_message,
                component_id=ident.component_id,
                time_source=self._mono,
            )
        return self._mission_client

    def download_mission(self, timeout_s: float | None = None) -> list[MissionItem]:
        """Download the autopilot's stored mission (see :mod:`mavtraj.link.mission`)."""
        return self.mission_client().download(timeout_s=timeout_s)

    # ------------------------------------------------------------------ setpoints
    def send_setpoint(self, sp: Setpoint) -> None:
        ident = self._ident
        if ident is None:
            raise LinkError("setpoint before the autopilot was identified")
        p = sp.position_ned_m or (0.0, 0.0, 0.0)
        v = sp.velocity_ned_m_s or (0.0, 0.0, 0.0)
        a = sp.acceleration_ned_m_s2 or (0.0, 0.0, 0.0)
        boot_ms = int((self._mono() - self._t_open) * 1000.0) & 0xFFFFFFFF
        msg = self._conn.mav.set_position_target_local_ned_encode(
            boot_ms,
            ident.system_id,
            ident.component_id,
            M.MAV_FRAME_LOCAL_NED,
            type_mask(sp),
            p[0], p[1], p[2],
            v[0], v[1], v[2],
            a[0], a[1], a[2],
            sp.yaw_rad if sp.yaw_rad is not None else 0.0,
            sp.yaw_rate_rad_s if sp.yaw_rate_rad_s is not None else 0.0,
        )  # fmt: skip
        self._send(msg)
        with self._cv:
            self._setpoints_sent += 1

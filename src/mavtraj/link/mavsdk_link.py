"""MAVSDK backend (PX4 only) behind the same :class:`~mavtraj.link.base.AutopilotLink`.

MAVSDK (Python package ``mavsdk`` 4.x, a ctypes wrapper around the C++ library) keeps
resending the last offboard setpoint at 20 Hz by itself: a client that dies leaves the
vehicle on a stale command (MAVSDK-Python issues 374, 741). This link therefore ends
every stream deliberately: Hold through ``Offboard.stop()`` on a hand-over, and the
Offboard plugin destroyed (which ends the resend without commanding anything) when the
stream stops for any reason, including a pilot's takeover.

MAVSDK runs on the wall clock (its own timeouts and resend), so this backend always
times setpoints on the wall clock.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from typing import Any

from mavtraj.clock import Clock, WallClock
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
from mavtraj.setpoints import Setpoint

__all__ = ["MavsdkLink", "mavsdk_url"]

log = logging.getLogger(__name__)

_POSITION_RATE_HZ = 50.0
_ARM_RETRY_S = 0.5  # [s] between arming attempts refused for now


def mavsdk_url(connection: str, baud: int = 57600) -> str:
    """A pymavlink connection string -> a MAVSDK connection URL.

    ``udpout:H:P`` -> ``udpout://H:P``, ``udpin:H:P`` -> ``udpin://H:P``,
    ``tcp:H:P`` -> ``tcpout://H:P``, ``tcpin:H:P`` -> ``tcpin://H:P``,
    ``/dev/ttyX`` -> ``serial:///dev/ttyX:BAUD``; a URL with ``://`` is passed through.
    """
    if "://" in connection:
        return connection
    for prefix, scheme in (
        ("udpout:", "udpout"),
        ("udpin:", "udpin"),
        ("udp:", "udpin"),
        ("tcpin:", "tcpin"),
        ("tcp:", "tcpout"),
    ):
        if connection.startswith(prefix):
            return f"{scheme}://{connection[len(prefix) :]}"
    if connection.startswith("/dev/") or connection.upper().startswith("COM"):
        return f"serial://{connection}:{baud}"
    raise InvalidInputError(f"cannot translate connection {connection!r} to a MAVSDK URL")


class MavsdkLink(AutopilotLink):
    """PX4 through MAVSDK. ``connection`` is a pymavlink string or a MAVSDK URL."""

    def __init__(self, connection: str, *, system_id: int | None = None, baud: int = 57600) -> None:
        self._url = mavsdk_url(connection, baud)
        self._sysid_hint = system_id
        self._sdk: Any = None
        self._system: Any = None
        self._telemetry: Any = None
        self._action: Any = None
        self._offboard: Any = None
        self._lock = threading.Lock()
        self._positions: deque[PositionSample] = deque(maxlen=20000)
        self._pos: tuple[float, float, float] | None = None
        self._vel: tuple[float, float, float] | None = None
        self._pos_local: float | None = None
        self._connected_since: float | None = None
        self._disconnected_at: float | None = None
        self._ident: AutopilotIdentity | None = None
        self._sent = 0
        self._pos_times: deque[float] = deque(maxlen=200)
        self._clock = WallClock()
        self._fm: Any = None  # mavsdk FlightMode enum

    @property
    def kind(self) -> AutopilotKind:
        return AutopilotKind.PX4

    def connect(self) -> None:
        if self._sdk is not None:
            return
        try:
            from mavsdk import ComponentType, Configuration, Mavsdk
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise LinkError(
                "--backend mavsdk needs the 'mavsdk' package (pip install mavsdk)"
            ) from exc
        self._sdk = Mavsdk(
            Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        )
        result = self._sdk.add_any_connection(self._url)
        if int(result) != 0:
            raise LinkError(f"MAVSDK cannot open {self._url!r}: {result!r}")
        log.info("MAVSDK %s on %s", getattr(self._sdk, "version", lambda: "?")(), self._url)

    def identify(self, timeout_s: float) -> AutopilotIdentity:
        from mavsdk.autopilot import Autopilot
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.telemetry import FlightMode, Telemetry

        self.connect()
        system = self._sdk.first_autopilot(timeout_s)
        if system is None:
            raise LinkTimeoutError(
                f"no autopilot HEARTBEAT on {self._url!r} within {timeout_s:g} s (MAVSDK)"
            )
        self._system = system
        self._fm = FlightMode
        ap = system.autopilot_type()
        if ap != Autopilot.PX4:
            raise AutopilotMismatchError(
                f"--backend mavsdk flies PX4, but system {system.get_system_id()} "
                f"identifies as {ap.name.lower()}"
            )
        self._telemetry = Telemetry(system)
        self._action = Action(system)
        self._offboard = Offboard(system)
        self._connected_since = time.monotonic()
        system.subscribe_is_connected(self._on_connected)
        self._telemetry.subscribe_position_velocity_ned(self._on_position)
        self._ident = AutopilotIdentity(AutopilotKind.PX4, system.get_system_id(), 1, 12, 2)
        return self._ident

    def _on_connected(self, connected: bool, _ud: Any = None) -> None:
        with self._lock:
            self._disconnected_at = None if connected else time.monotonic()

    def _on_position(self, pv: Any, _ud: Any = None) -> None:
        now = time.monotonic()
        p = (float(pv.position.north_m), float(pv.position.east_m), float(pv.position.down_m))
        v = (float(pv.velocity.north_m_s), float(pv.velocity.east_m_s), float(pv.velocity.down_m_s))
        if not all(math.isfinite(x) for x in (*p, *v)):
            return  # non-finite telemetry is no telemetry: the watchdog sees it stale
        with self._lock:
            self._pos, self._vel, self._pos_local = p, v, now
            self._positions.append(PositionSample(None, now, p, v))
            self._pos_times.append(now)

    def wait_ready(self, timeout_s: float) -> VehicleState:
        if self._telemetry is None:
            raise LinkError("wait_ready before identify")
        try:
            self._telemetry.set_rate_position_velocity_ned(_POSITION_RATE_HZ)
        except Exception as exc:  # MAVSDK raises its own TelemetryError
            log.warning("position rate request not honoured: %s", exc)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            h = self._telemetry.health()
            with self._lock:
                have = self._pos is not None
            if have and h.is_local_position_ok:
                return self.state()
            time.sleep(0.05)
        raise LinkTimeoutError(f"MAVSDK: no local position estimate within {timeout_s:g} s")

    def state(self) -> VehicleState:
        fm = self._telemetry.flight_mode() if self._telemetry is not None else None
        armed = bool(self._telemetry.armed()) if self._telemetry is not None else False
        landed = LandedState.UNDEFINED
        yaw: float | None = None
        if self._telemetry is not None:
            landed = {
                1: LandedState.ON_GROUND,
                2: LandedState.IN_AIR,
                3: LandedState.TAKEOFF,
                4: LandedState.LANDING,
            }.get(int(self._telemetry.landed_state()), LandedState.UNDEFINED)
            heading = float(self._telemetry.heading().heading_deg)
            yaw = math.radians(heading) if math.isfinite(heading) else None  # NaN until ATTITUDE
        name = fm.name if fm is not None else "UNKNOWN"
        with self._lock:
            return VehicleState(
                position_ned_m=self._pos,
                velocity_ned_m_s=self._vel,
                position_local_s=self._pos_local,
                position_autopilot_s=None,
                yaw_rad=yaw,
                mode_name=name,
                custom_mode=0,
                in_guided_mode=fm is not None and fm == self._fm.OFFBOARD,
                armed=armed,
                landed=landed,
                heartbeat_local_s=None,
            )

    def health(self) -> LinkHealth:
        now = time.monotonic()
        with self._lock:
            # MAVSDK does not expose heartbeat times: connected counts as fresh, and a
            # disconnect (MAVSDK's own heartbeat timeout) ages from when it was reported.
            if self._connected_since is None:
                hb = math.inf
            elif self._disconnected_at is not None:
                hb = now - self._disconnected_at + 3.0
            else:
                hb = 0.0
            tel = now - self._pos_local if self._pos_local is not None else math.inf
            times = [t for t in self._pos_times if t > now - 3.0]
            rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0
            return LinkHealth(hb, tel, 1.0 if hb < 2.0 else 0.0, rate, self._sent)

    def drain_positions(self) -> list[PositionSample]:
        with self._lock:
            out = list(self._positions)
            self._positions.clear()
        return out

    def clock(self) -> Clock:
        return self._clock

    def send_setpoint(self, sp: Setpoint) -> None:
        from mavsdk.plugins.offboard import AccelerationNed, PositionNedYaw, VelocityNedYaw

        off = self._offboard
        if off is None:
            raise LinkError("MAVSDK offboard is not available (stopped or not identified)")
        if sp.yaw_rad is not None:
            yaw_deg = math.degrees(sp.yaw_rad)
        else:  # MAVSDK always sends a yaw: hold the current heading
            yaw_deg = float(self._telemetry.heading().heading_deg)
            if not math.isfinite(yaw_deg):
                yaw_deg = 0.0
        p = sp.position_ned_m
        v = sp.velocity_ned_m_s or (0.0, 0.0, 0.0)
        a = sp.acceleration_ned_m_s2
        if p is None:
            raise InvalidInputError("the MAVSDK backend streams position setpoints only")
        pos = PositionNedYaw(p[0], p[1], p[2], yaw_deg)
        if a is not None:
            off.set_position_velocity_acceleration_ned(
                pos, VelocityNedYaw(v[0], v[1], v[2], yaw_deg), AccelerationNed(a[0], a[1], a[2])
            )
        else:
            off.set_position_velocity_ned(pos, VelocityNedYaw(v[0], v[1], v[2], yaw_deg))
        with self._lock:
            self._sent += 1

    def _wait_mode(self, want: Any, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._telemetry.flight_mode() == want:
                return True
            time.sleep(0.02)
        return False

    def set_mode(self, mode: FlightMode, timeout_s: float = 5.0) -> None:
        from mavsdk.plugins.action import ActionError
        from mavsdk.plugins.offboard import OffboardError

        try:
            if mode is FlightMode.GUIDED:
                self._offboard.start()  # needs a setpoint already set (we stream first)
                want = self._fm.OFFBOARD
            elif mode is FlightMode.HOLD:
                if self._offboard is not None and self._offboard.is_active():
                    self._offboard.stop()  # explicit: ends MAVSDK's resend, PX4 goes to Hold
                else:
                    self._action.hold()
                want = self._fm.HOLD
            else:
                self._action.land()
                want = self._fm.LAND
        except (OffboardError, ActionError) as exc:
            raise EngagementError(f"mode {mode.value} refused (MAVSDK): {exc}") from exc
        if not self._wait_mode(want, timeout_s):
            raise EngagementError(
                f"mode {mode.value} was accepted but telemetry still shows "
                f"{self._telemetry.flight_mode().name} after {timeout_s:g} s"
            )

    def arm(self, timeout_s: float = 5.0) -> None:
        """Arm and wait until telemetry says armed, retrying a temporary refusal.

        MAVSDK reports PX4's TEMPORARILY_REJECTED (e.g. pre-arm checks not yet passed right
        after boot) as COMMAND_DENIED, the same as DENIED (MAVSDK
        ``src/mavsdk/plugins/action/action_impl.cpp``, ``action_result_from_command_result``).
        So, like the pymavlink backend retries TEMPORARILY_REJECTED, COMMAND_DENIED, BUSY and
        TIMEOUT are retried every 0.5 s until ``timeout_s``; other results end at once. A
        blocking ``arm()`` that is under way when the time runs out is waited for.
        """
        from mavsdk.plugins.action import ActionError, ActionResult

        retry = {ActionResult.COMMAND_DENIED, ActionResult.BUSY, ActionResult.TIMEOUT}
        deadline = time.monotonic() + timeout_s
        tries = 0
        while True:
            if self._telemetry.armed():
                return
            tries += 1
            try:
                self._action.arm()
                break
            except ActionError as exc:
                if exc.result not in retry or time.monotonic() + _ARM_RETRY_S >= deadline:
                    why = f" after {tries} tries in {timeout_s:g} s" if tries > 1 else ""
                    raise EngagementError(f"arming refused (MAVSDK): {exc}{why}") from exc
                log.info("arming refused (%s), retrying", exc.result.name)
                time.sleep(_ARM_RETRY_S)
        confirm_by = max(deadline, time.monotonic() + 1.5)  # telemetry may trail the ACK
        while time.monotonic() < confirm_by:
            if self._telemetry.armed():
                return
            time.sleep(0.02)
        raise EngagementError(f"arming accepted but not armed after {timeout_s:g} s")

    def disarm(self, timeout_s: float = 5.0) -> None:
        from mavsdk.plugins.action import ActionError

        try:
            self._action.disarm()
        except ActionError as exc:
            raise EngagementError(f"disarming refused (MAVSDK): {exc}") from exc
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not self._telemetry.armed():
                return
            time.sleep(0.02)
        raise EngagementError(f"disarming accepted but still armed after {timeout_s:g} s")

    def takeoff(self, altitude_m: float, timeout_s: float = 5.0) -> None:
        raise EngagementError("the MAVSDK backend takes off through offboard setpoints (PX4)")

    def stop_setpoints(self) -> None:
        """End MAVSDK's own 20 Hz resend without commanding anything: destroy Offboard."""
        off, self._offboard = self._offboard, None
        if off is not None:
            off.destroy()
            log.info("MAVSDK offboard plugin destroyed: no more setpoints are resent")

    def close(self) -> None:
        self.stop_setpoints()
        for name in ("_action", "_telemetry", "_system"):
            obj = getattr(self, name)
            setattr(self, name, None)
            if obj is not None:
                try:
                    obj.destroy()
                except Exception as exc:  # pragma: no cover - teardown of a C object
                    log.debug("MAVSDK %s destroy: %s", name, exc)
        if self._sdk is not None:
            self._sdk.destroy()
            self._sdk = None

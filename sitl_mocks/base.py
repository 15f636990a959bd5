# mypy: disable-error-code="no-any-return"
# (pymavlink enums are untyped module attributes: every MAV_RESULT_* is Any to mypy)
"""The shared machinery of the mock autopilots: clock, sim loop, telemetry scheduler,
command/parameter protocol, fault schedule. PX4 and ArduPilot rules live in subclasses.

Time: sim time advances in fixed ticks of ``TICK_S`` (physics sub-steps of
``PHYSICS_DT_S``, 200 Hz). In threaded mode the loop paces ticks against
``time.perf_counter()`` scaled by ``speedup`` (deadline scheduling: tick k is due at
``wall0 + k * TICK_S / speedup``; a late loop does not sleep). Every protocol timeout is
measured in sim time, so all of them scale with ``speedup``. In manual-clock mode the
caller drives ``advance(dt_s)`` and no thread runs.
"""

from __future__ import annotations

import collections
import logging
import math
import random
import select
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType, TracebackType
from typing import Any, ClassVar

from sitl_mocks.link import LinkEndpoint
from sitl_mocks.options import (
    FAULT_KINDS,
    Faults,
    MockConfigError,
    MockOptions,
    ScheduledFault,
    load_vehicle,
)
from sitl_mocks.physics import NAN, Target, VehicleSim, hold_target

__all__ = ["MockAutopilot", "ParamSpec", "Truth"]

log = logging.getLogger(__name__)

EARTH_RADIUS_M = 6_378_137.0
REBOOT_SILENT_S = 1.5


@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth of the simulated vehicle (local NED, SI units).

    position_ned_m is the true position; estimated_position_ned_m is what the autopilot
    reports (they differ after a ``position_jump``).
    """

    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    armed: bool
    mode: str
    landed: bool
    sim_time_s: float
    estimated_position_ned_m: tuple[float, float, float]
    yaw_rad: float
    wind_ned_m_s: tuple[float, float, float]
    rebooting: bool


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """A parameter the mock serves: name, default and MAVLink type (REAL32 or INT32)."""

    name: str
    default: float
    is_int: bool = False


class MockAutopilot:
    """Base class; see :class:`sitl_mocks.Px4Mock` and :class:`sitl_mocks.ArduPilotMock`."""

    DIALECT: ClassVar[ModuleType]
    AUTOPILOT_NAME: ClassVar[str] = "generic"
    DEFAULT_LINK: ClassVar[str] = "udpin:127.0.0.1:0"
    DEFAULT_READY_DELAY_S: ClassVar[float] = 1.0
    DEFAULT_RATES_HZ: ClassVar[dict[str, float]] = {}
    PARAMS: ClassVar[tuple[ParamSpec, ...]] = ()
    PARAM_BYTEWISE: ClassVar[bool] = False  # PX4 encodes INT32 params bytewise in the float
    TICK_S: ClassVar[float] = 0.01
    PHYSICS_DT_S: ClassVar[float] = 0.005
    MAX_RATE_HZ: ClassVar[float] = 100.0
    #: received message types with an ``_on_<type>`` handler; everything else is counted
    HANDLED_MESSAGES: ClassVar[frozenset[str]] = frozenset(
        {
            "HEARTBEAT",
            "COMMAND_LONG",
            "COMMAND_INT",
            "PARAM_REQUEST_LIST",
            "PARAM_REQUEST_READ",
            "PARAM_SET",
            "TIMESYNC",
            "SET_MODE",
            "SET_POSITION_TARGET_LOCAL_NED",
        }
    )

    def __init__(
        self,
        link: str | None = None,
        options: MockOptions | None = None,
        faults: Faults | None = None,
        system_id: int = 1,
        component_id: int = 1,
        manual_clock: bool = False,
    ) -> None:
        self.link_string = link or self.DEFAULT_LINK
        self.options = options or MockOptions()
        self.faults = faults or Faults()
        if not 1 <= system_id <= 255:
            raise MockConfigError(f"system_id must be 1..255, got {system_id}")
        self.system_id = system_id
        self.component_id = component_id
        self.manual_clock = manual_clock
        self.vehicle_params = load_vehicle(self.options.vehicle_toml)
        self.m = self.DIALECT  # enums and message classes of the dialect in use
        seed = self.options.seed
        self._rng_link = random.Random(f"{seed}-link")
        self._rng_wind = random.Random(f"{seed}-wind")
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop_event = threading.Event()
        self._link: LinkEndpoint | None = None
        self._t_s = 0.0  # sim time since start()
        self._boot_t_s = 0.0  # sim time of the last boot
        self._started = False
        self._epoch0_s = time.time()
        self._counters: collections.Counter[str] = collections.Counter()
        self._overruns = 0
        self.ready_delay_s = (
            self.options.ready_delay_s
            if self.options.ready_delay_s is not None
            else self.DEFAULT_READY_DELAY_S
        )
        self._params: dict[str, float] = {p.name: p.default for p in self.PARAMS}
        self._param_specs = {p.name: p for p in self.PARAMS}
        self._schedule: list[ScheduledFault] = sorted(self.faults.schedule, key=lambda f: f.at_s)
        self._cut_until_s: float | None = None
        self._transient_gust_until_s: float | None = None
        self._rebooting_until_s: float | None = None
        self._reset_counter = 0
        self._last_client_hb_s: float | None = None
        self._client_sysid = 255
        self._client_compid = 190
        self.sim = self._make_vehicle()
        self.armed = False
        self._arm_t_s = 0.0
        self._streams: dict[str, list[float]] = {}
        self._last_target_echo: Any = None
        self._boot()

    # ------------------------------------------------------------------ lifecycle
    def _make_vehicle(self) -> VehicleSim:
        o = self.options
        sim = VehicleSim(
            self.vehicle_params,
            o.start_position_ned_m,
            o.start_airborne,
            self._rng_wind,
        )
        sim.wind_base_ned_m_s = o.wind_ned_m_s
        sim.gust_sigma_m_s = self.faults.gust_m_s
        if self.faults.wander_m_s > 0.0:
            sim.velocity_bias_sigma_m_s = self.faults.wander_m_s
            sim.wander_rng = random.Random(f"{self.options.seed}-wander")
        return sim

    def _boot(self) -> None:
        """(Re)boot the autopilot software: streams, mode and timers; physics keeps going."""
        self._boot_t_s = self._t_s
        self._streams = {
            name: [1.0 / hz, self._t_s + 0.001 * i]
            for i, (name, hz) in enumerate(self.DEFAULT_RATES_HZ.items())
        }
        self._on_boot()

    def start(self) -> MockAutopilot:
        """Open the socket and start the sim thread (none with ``manual_clock``)."""
        with self._lock:
            if self._started:
                return self
            self._link = LinkEndpoint(
                self.link_string,
                self.DIALECT,
                self.system_id,
                self.component_id,
                self.faults,
                self._rng_link,
                allow_remote=self.options.allow_remote,
                record_path=self.options.record_path,
                epoch_offset_s=self._epoch0_s,
            )
            self._started = True
        log.info("%s mock on %s", self.AUTOPILOT_NAME, self._link.description())
        if not self.manual_clock:
            self._stop_event.clear()
            self._thread = threading.Thread(
                target=self._run, name=f"{self.AUTOPILOT_NAME}-mock", daemon=True
            )
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the sim thread and close the socket and the recording. Idempotent."""
        self._stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        with self._lock:
            if self._link is not None:
                self._link.close()
            self._started = False

    def __enter__(self) -> MockAutopilot:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # ------------------------------------------------------------------ public API
    @property
    def port(self) -> int:
        """The bound port (udpin/tcpin), or the remote port (udpout/tcp)."""
        if self._link is None:
            raise RuntimeError("mock not started")
        return self._link.port

    @property
    def link_description(self) -> str:
        if self._link is None:
            return self.link_string
        return self._link.description()

    def now(self) -> float:
        """Sim time [s] since the (last) boot; time_boot_ms and SYSTEM_TIME follow it."""
        with self._lock:
            return self._t_s - self._boot_t_s

    def sim_time_s(self) -> float:
        """Sim time [s] since start(), across reboots (scheduled faults use this)."""
        with self._lock:
            return self._t_s

    def truth(self) -> Truth:
        with self._lock:
            s = self.sim
            return Truth(
                position_ned_m=tuple(s.position_ned_m),  # type: ignore[arg-type]
                velocity_ned_m_s=tuple(s.velocity_ned_m_s),  # type: ignore[arg-type]
                armed=self.armed,
                mode=self.mode_name(),
                landed=s.landed,
                sim_time_s=self._t_s,
                estimated_position_ned_m=s.estimated_position_ned_m(),
                yaw_rad=s.yaw_rad,
                wind_ned_m_s=s.wind_ned_m_s(),
                rebooting=self._rebooting_until_s is not None,
            )

    def stats(self) -> dict[str, int]:
        """Traffic and robustness counters (rx_msgs, rx_bad, rx_dropped, tx_msgs, ...)."""
        with self._lock:
            out: dict[str, int] = {}
            if self._link is not None:
                out.update(self._link.counters)
            out.update(self._counters)
            out["overruns"] = self._overruns
            return out

    def param(self, name: str) -> float:
        """Current value of a served parameter."""
        with self._lock:
            return self._params[name]

    def wait_until(
        self, predicate: Callable[[Truth], bool], timeout_s: float, poll_s: float = 0.01
    ) -> Truth:
        """Block (wall clock) until ``predicate(truth())`` holds; raise TimeoutError.

        With ``manual_clock`` the sim is advanced instead, ``timeout_s`` in sim time.
        """
        if self.manual_clock:
            t_end = self._t_s + timeout_s
            while self._t_s < t_end:
                tr = self.truth()
                if predicate(tr):
                    return tr
                self.advance(self.TICK_S)
        else:
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                tr = self.truth()
                if predicate(tr):
                    return tr
                time.sleep(poll_s)
        tr = self.truth()
        if predicate(tr):
            return tr
        raise TimeoutError(f"condition not met within {timeout_s} s; last truth: {tr}")

    def inject(
        self,
        kind: str,
        *,
        offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        duration_s: float = 0.0,
        mode: str | None = None,
    ) -> None:
        """Trigger a fault now. kind: one of ``sitl_mocks.FAULT_KINDS``.

        position_jump: the estimate jumps by offset_ned_m [m] (ODOMETRY.reset_counter + 1);
        pilot_takeover: RC pilot switches to ``mode`` (PX4 POSCTL / ArduPilot LOITER);
        link_cut: drop all traffic (for duration_s if > 0); link_restore: end the cut;
        reboot: autopilot goes silent ~1.5 s and boots disarmed;
        gust: add offset_ned_m [m/s] of wind for duration_s.
        """
        if kind not in FAULT_KINDS:
            raise MockConfigError(f"unknown fault kind {kind!r} (known: {', '.join(FAULT_KINDS)})")
        with self._lock:
            self._apply_fault(ScheduledFault(self._t_s, kind, offset_ned_m, duration_s, mode))

    def advance(self, dt_s: float) -> None:
        """Manual clock: process input, step physics and send telemetry for ``dt_s`` [s]."""
        if not self.manual_clock:
            raise RuntimeError("advance() needs manual_clock=True")
        if not self._started:
            raise RuntimeError("mock not started")
        n = max(1, round(dt_s / self.TICK_S))
        with self._lock:
            for _ in range(n):
                self._tick()

    # ------------------------------------------------------------------ sim loop
    def _run(self) -> None:
        speedup = self.options.speedup
        wall0 = time.perf_counter()
        ticks = 0
        try:
            while not self._stop_event.is_set():
                ticks += 1
                deadline = wall0 + ticks * self.TICK_S / speedup
                while True:
                    remaining = deadline - time.perf_counter()
                    if remaining <= 0.0:
                        if remaining < -0.05:
                            self._overruns += 1
                        break
                    socks = self._link.fileno_list() if self._link is not None else []
                    if socks:
                        try:
                            readable, _, _ = select.select(socks, [], [], remaining)
                        except (OSError, ValueError):
                            readable = []
                            time.sleep(min(remaining, 0.005))
                        if readable:
                            with self._lock:
                                self._service_input()
                    else:
                        time.sleep(remaining)
                    if self._stop_event.is_set():
                        return
                with self._lock:
                    if self._waiting_for_peer():
                        wall0, ticks = time.perf_counter(), 0  # the clock has not started
                        continue
                    self._tick()
        except Exception:  # pragma: no cover - a crash here must be loud
            log.exception("%s mock sim loop crashed", self.AUTOPILOT_NAME)
            raise

    def _waiting_for_peer(self) -> bool:
        """clock_starts_on_connect: hold sim time at 0 until a peer has connected."""
        if not self.options.clock_starts_on_connect or self._t_s > 0.0 or self._link is None:
            return False
        self._service_input()  # accepts a TCP client / hears a UDP peer
        return not self._link.connected

    def _service_input(self) -> None:
        link = self._link
        if link is None:
            return
        for msg in link.poll(self._t_s):
            if self._rebooting_until_s is not None:
                self._counters["rx_while_rebooting"] += 1
                continue
            try:
                self._handle_message(msg)
            except Exception:
                self._counters["handler_errors"] += 1
                log.exception("error handling %s", msg.get_type())
        link.flush(self._t_s)

    def _tick(self) -> None:
        self._t_s += self.TICK_S
        t = self._t_s
        self._service_input()
        while self._schedule and self._schedule[0].at_s <= t + 1e-9:
            self._apply_fault(self._schedule.pop(0))
        if self._cut_until_s is not None and t >= self._cut_until_s:
            self._set_cut(False)
        if self._transient_gust_until_s is not None and t >= self._transient_gust_until_s:
            self.sim.transient_gust_ned_m_s = (0.0, 0.0, 0.0)
            self._transient_gust_until_s = None
        if self._rebooting_until_s is not None:
            if t >= self._rebooting_until_s:
                self._rebooting_until_s = None
                self._boot()
                log.info("%s mock rebooted", self.AUTOPILOT_NAME)
            else:
                self._step_physics(None, 0.0)
                return
        self._update_logic()
        target = self._control_target() if self.armed else None
        self._step_physics(target, self._motor_authority() if self.armed else 0.0)
        self._send_due_telemetry()
        if self._link is not None:
            self._link.flush(t)

    def _step_physics(self, target: Target | None, authority: float) -> None:
        n = max(1, round(self.TICK_S / self.PHYSICS_DT_S))
        dt = self.TICK_S / n
        for _ in range(n):
            self.sim.step(dt, target, authority)

    # ------------------------------------------------------------------ faults
    def _set_cut(self, cut: bool) -> None:
        if self._link is not None:
            self._link.cut = cut
        if not cut:
            self._cut_until_s = None
        self._counters["link_cuts" if cut else "link_restores"] += 1

    def _apply_fault(self, f: ScheduledFault) -> None:
        log.info("fault %s at sim %.2f s", f.kind, self._t_s)
        self._counters[f"fault_{f.kind}"] += 1
        if f.kind == "position_jump":
            o = self.sim.estimate_offset_ned_m
            for i in range(3):
                o[i] += f.offset_ned_m[i]
            self._reset_counter = (self._reset_counter + 1) % 256
            self._on_estimator_reset(f.offset_ned_m)
        elif f.kind == "pilot_takeover":
            self._on_pilot_takeover(f.mode)
        elif f.kind == "link_cut":
            self._set_cut(True)
            self._cut_until_s = self._t_s + f.duration_s if f.duration_s > 0.0 else None
        elif f.kind == "link_restore":
            self._set_cut(False)
        elif f.kind == "reboot":
            self._begin_reboot()
        elif f.kind == "gust":
            self.sim.transient_gust_ned_m_s = f.offset_ned_m
            self._transient_gust_until_s = self._t_s + (f.duration_s if f.duration_s > 0 else 1.0)

    def _begin_reboot(self) -> None:
        self.armed = False
        self._rebooting_until_s = self._t_s + REBOOT_SILENT_S
        self.sim.estimate_offset_ned_m = [0.0, 0.0, 0.0]
        self._reset_counter = (self._reset_counter + 1) % 256

    # ------------------------------------------------------------------ helpers for subclasses
    def boot_time_ms(self) -> int:
        return round((self._t_s - self._boot_t_s) * 1000.0) & 0xFFFFFFFF

    def boot_time_us(self) -> int:
        return round((self._t_s - self._boot_t_s) * 1e6)

    @property
    def ready(self) -> bool:
        """Armable / position estimate available (at once when started airborne)."""
        if self.options.start_airborne and self._boot_t_s == 0.0:
            return True
        return self._t_s - self._boot_t_s >= self.ready_delay_s

    def send(self, msg: Any) -> None:
        if self._link is not None and self._rebooting_until_s is None:
            self._link.send(msg, self._t_s)

    def statustext(self, text: str, severity: int | None = None) -> None:
        sev = self.m.MAV_SEVERITY_INFO if severity is None else severity
        log.info("STATUSTEXT %s", text)
        data = text.encode()
        if len(data) <= 50:
            self.send(self.m.MAVLink_statustext_message(sev, data, 0, 0))
            return
        # MAVLink 2 chunking: same id, chunk_seq 0, 1, ...; a short last chunk ends it
        self._statustext_id = getattr(self, "_statustext_id", 0) % 65535 + 1
        for seq, i in enumerate(range(0, len(data), 50)):
            chunk = data[i : i + 50]
            self.send(self.m.MAVLink_statustext_message(sev, chunk, self._statustext_id, seq))

    def ack(self, msg: Any, command: int, result: int) -> None:
        self.send(
            self.m.MAVLink_command_ack_message(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _targets_me(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    def geodetic(self, p_ned: tuple[float, float, float]) -> tuple[float, float, float]:
        """Local NED [m] -> (lat_deg, lon_deg, alt_amsl_m), flat earth at home."""
        o = self.options
        lat = o.home_lat_deg + math.degrees(p_ned[0] / EARTH_RADIUS_M)
        lon = o.home_lon_deg + math.degrees(
            p_ned[1] / (EARTH_RADIUS_M * math.cos(math.radians(o.home_lat_deg)))
        )
        alt = o.home_alt_m - (p_ned[2] - self.sim.ground_down_m)
        return lat, lon, alt

    def home_ned_m(self) -> tuple[float, float, float]:
        sp = self.options.start_position_ned_m
        return (sp[0], sp[1], self.sim.ground_down_m)

    def ground_idle_target(self) -> Target:
        """Armed on the ground, not taking off: push lightly into the ground (idle)."""
        p = self.sim.estimated_position_ned_m()
        return hold_target((p[0], p[1], self.sim.ground_down_m + 0.5), self.sim.yaw_rad)

    def hold_here(self) -> tuple[float, float, float]:
        return self.sim.estimated_position_ned_m()

    # ------------------------------------------------------------------ message handling
    def _handle_message(self, msg: Any) -> None:
        mtype = msg.get_type()
        if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
            self._counters["rx_own_echo"] += 1
            return
        handler = (
            getattr(self, f"_on_{mtype.lower()}", None) if mtype in self.HANDLED_MESSAGES else None
        )
        if handler is None:
            self._counters["rx_ignored"] += 1
            return
        handler(msg)

    def _on_heartbeat(self, msg: Any) -> None:
        self._last_client_hb_s = self._t_s
        self._client_sysid = msg.get_srcSystem()
        self._client_compid = msg.get_srcComponent()
        self._on_client_heartbeat(msg)

    def _on_command_long(self, msg: Any) -> None:
        if not self._targets_me(msg):
            return
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        self._dispatch_command(msg, msg.command, params)

    def _on_command_int(self, msg: Any) -> None:
        if not self._targets_me(msg):
            return
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.x / 1e7 if msg.frame != self.m.MAV_FRAME_LOCAL_NED else float(msg.x),
            msg.y / 1e7 if msg.frame != self.m.MAV_FRAME_LOCAL_NED else float(msg.y),
            msg.z,
        )
        self._dispatch_command(msg, msg.command, params)

    def _dispatch_command(self, msg: Any, command: int, p: tuple[float, ...]) -> None:
        m = self.m
        self._counters["commands"] += 1
        self._counters[f"cmd_{command}"] += 1
        result: int | None
        if command in (m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAV_CMD_REQUEST_MESSAGE):
            self._counters[f"cmd_{command}_msg_{iparam(p[0])}"] += 1
        if command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._cmd_set_message_interval(iparam(p[0]), p[1])
        elif command == m.MAV_CMD_REQUEST_MESSAGE:
            self.ack(
                msg,
                command,
                m.MAV_RESULT_ACCEPTED
                if self._can_send_once(iparam(p[0]))
                else m.MAV_RESULT_UNSUPPORTED,
            )
            self._send_once(iparam(p[0]))
            return
        elif command == m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(msg, command, m.MAV_RESULT_ACCEPTED)
            self._send_once(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            return
        elif command == m.MAV_CMD_GET_HOME_POSITION:
            self.ack(msg, command, m.MAV_RESULT_ACCEPTED)
            self._send_once(m.MAVLINK_MSG_ID_HOME_POSITION)
            return
        elif command == m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if iparam(p[0]) != 1:
                result = m.MAV_RESULT_UNSUPPORTED
            elif self.armed:
                result = m.MAV_RESULT_DENIED
            else:
                self.ack(msg, command, m.MAV_RESULT_ACCEPTED)
                if self._link is not None:
                    self._link.flush(self._t_s)
                self._begin_reboot()
                return
        else:
            result = self._handle_command(msg, command, p)
        if result is not None:
            self.ack(msg, command, result)

    def _stream_name(self, msg_id: int) -> str | None:
        cls = self.m.mavlink_map.get(msg_id)
        if cls is None:
            return None
        name = cls.msgname if hasattr(cls, "msgname") else cls.name
        return str(name)

    def _cmd_set_message_interval(self, msg_id: int, interval_us: float) -> int:
        m = self.m
        name = self._stream_name(msg_id)
        if name is None or not hasattr(self, f"_msg_{name.lower()}"):
            return m.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self._streams.pop(name, None)
        elif interval_us == 0:
            hz = self.DEFAULT_RATES_HZ.get(name)
            if hz is None:
                self._streams.pop(name, None)
            else:
                self._streams[name] = [1.0 / hz, self._t_s]
        else:
            interval_s = max(interval_us * 1e-6, 1.0 / self.MAX_RATE_HZ)
            self._streams[name] = [interval_s, self._t_s]
        return m.MAV_RESULT_ACCEPTED

    def _can_send_once(self, msg_id: int) -> bool:
        name = self._stream_name(msg_id)
        return name is not None and hasattr(self, f"_msg_{name.lower()}")

    def _send_once(self, msg_id: int) -> None:
        name = self._stream_name(msg_id)
        if name is None:
            return
        builder = getattr(self, f"_msg_{name.lower()}", None)
        if builder is None:
            return
        msg = builder()
        if msg is not None:
            self.send(msg)

    def _send_due_telemetry(self) -> None:
        t = self._t_s
        for name, slot in self._streams.items():
            interval, due = slot
            if t + 1e-9 < due:
                continue
            slot[1] = due + interval if due + interval > t else t + interval
            builder = getattr(self, f"_msg_{name.lower()}", None)
            if builder is None:
                continue
            msg = builder()
            if msg is not None:
                self.send(msg)

    # --- parameters ---
    def _encode_param(self, name: str) -> tuple[float, int]:
        m = self.m
        spec = self._param_specs[name]
        value = self._params[name]
        if spec.is_int:
            if self.PARAM_BYTEWISE:
                return struct.unpack("<f", struct.pack("<i", int(value)))[0], m.MAV_PARAM_TYPE_INT32
            return float(int(value)), m.MAV_PARAM_TYPE_INT32
        return float(value), m.MAV_PARAM_TYPE_REAL32

    def _decode_param(self, name: str, raw: float) -> float:
        spec = self._param_specs[name]
        if spec.is_int:
            if self.PARAM_BYTEWISE:
                return float(struct.unpack("<i", struct.pack("<f", raw))[0])
            return float(int(raw))
        return float(raw)

    def _send_param(self, name: str) -> None:
        names = list(self._param_specs)
        value, ptype = self._encode_param(name)
        self.send(
            self.m.MAVLink_param_value_message(
                name.encode(), value, ptype, len(names), names.index(name)
            )
        )

    def _on_param_request_list(self, msg: Any) -> None:
        if not self._targets_me(msg):
            return
        for name in self._param_specs:
            self._send_param(name)

    def _on_param_request_read(self, msg: Any) -> None:
        if not self._targets_me(msg):
            return
        names = list(self._param_specs)
        pid = _param_id(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send_param(names[msg.param_index])
        elif pid in self._param_specs:
            self._send_param(pid)
        else:
            self._counters["param_unknown"] += 1

    def _on_param_set(self, msg: Any) -> None:
        if not self._targets_me(msg):
            return
        pid = _param_id(msg.param_id)
        if pid not in self._param_specs:
            self._counters["param_unknown"] += 1
            return
        value = self._decode_param(pid, msg.param_value)
        if not math.isfinite(value):
            self._counters["param_rejected"] += 1
            return
        self._params[pid] = value
        log.info("param %s = %s", pid, value)
        self._send_param(pid)

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            now_ns = round((self._t_s - self._boot_t_s) * 1e9)
            self.send(self.m.MAVLink_timesync_message(now_ns, msg.ts1))

    # ------------------------------------------------------------------ common telemetry
    def _msg_heartbeat(self) -> Any:
        m = self.m
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | self._base_mode_extra()
        if self.armed:
            base |= m.MAV_MODE_FLAG_SAFETY_ARMED
        return m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR,
            self._mav_autopilot(),
            base,
            self._custom_mode(),
            self._system_status(),
            3,
        )

    def _system_status(self) -> int:
        m = self.m
        if not self.ready:
            return m.MAV_STATE_BOOT if self.now() < 0.5 else m.MAV_STATE_STANDBY
        return m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY

    def _msg_system_time(self) -> Any:
        return self.m.MAVLink_system_time_message(
            int((self._epoch0_s + self._t_s) * 1e6), self.boot_time_ms()
        )

    def _msg_attitude(self) -> Any:
        s = self.sim
        return self.m.MAVLink_attitude_message(
            self.boot_time_ms(),
            s.roll_rad,
            s.pitch_rad,
            s.yaw_rad,
            s.roll_rate_rad_s,
            s.pitch_rate_rad_s,
            s.yaw_rate_rad_s,
        )

    def _msg_attitude_quaternion(self) -> Any:
        s = self.sim
        w, x, y, z = s.quaternion()
        return self.m.MAVLink_attitude_quaternion_message(
            self.boot_time_ms(),
            w,
            x,
            y,
            z,
            s.roll_rate_rad_s,
            s.pitch_rate_rad_s,
            s.yaw_rate_rad_s,
            (1.0, 0.0, 0.0, 0.0),
        )

    def _msg_local_position_ned(self) -> Any:
        p = self.sim.estimated_position_ned_m()
        v = self.sim.estimated_velocity_ned_m_s()
        return self.m.MAVLink_local_position_ned_message(
            self.boot_time_ms(), p[0], p[1], p[2], v[0], v[1], v[2]
        )

    def _msg_global_position_int(self) -> Any:
        p = self.sim.estimated_position_ned_m()
        v = self.sim.estimated_velocity_ned_m_s()
        lat, lon, alt = self.geodetic(p)
        rel_alt_m = self.home_ned_m()[2] - p[2]
        hdg = round(math.degrees(self.sim.yaw_rad) % 360.0 * 100) % 36000
        return self.m.MAVLink_global_position_int_message(
            self.boot_time_ms(),
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            round(rel_alt_m * 1000),
            round(v[0] * 100),
            round(v[1] * 100),
            round(v[2] * 100),
            hdg,
        )

    def _msg_gps_raw_int(self) -> Any:
        m = self.m
        p = self.sim.position_ned_m  # GPS measures the true position
        v = self.sim.velocity_ned_m_s
        lat, lon, alt = self.geodetic((p[0], p[1], p[2]))
        ground_speed = math.hypot(v[0], v[1])
        cog = round(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100) % 36000
        fix = m.GPS_FIX_TYPE_3D_FIX if self.ready else m.GPS_FIX_TYPE_NO_FIX
        return m.MAVLink_gps_raw_int_message(
            self.boot_time_us(),
            fix,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            80,
            120,
            round(ground_speed * 100),
            cog,
            12 if self.ready else 0,
        )

    def _msg_home_position(self) -> Any:
        if not self.ready:
            return None
        h = self.home_ned_m()
        lat, lon, alt = self.geodetic(h)
        return self.m.MAVLink_home_position_message(
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            h[0],
            h[1],
            h[2],
            (1.0, 0.0, 0.0, 0.0),
            0.0,
            0.0,
            0.0,
            self.boot_time_us(),
        )

    def _msg_extended_sys_state(self) -> Any:
        return self.m.MAVLink_extended_sys_state_message(
            self.m.MAV_VTOL_STATE_UNDEFINED, self._landed_state()
        )

    def _landed_state(self) -> int:
        m = self.m
        if self.sim.landed:
            return m.MAV_LANDED_STATE_ON_GROUND
        return m.MAV_LANDED_STATE_IN_AIR

    def _msg_odometry(self) -> Any:
        m = self.m
        s = self.sim
        p = s.estimated_position_ned_m()
        vb = s.ned_to_body(s.estimated_velocity_ned_m_s())
        nan21 = [NAN] + [0.0] * 20
        return m.MAVLink_odometry_message(
            self.boot_time_us(),
            m.MAV_FRAME_LOCAL_NED,
            m.MAV_FRAME_BODY_FRD,
            p[0],
            p[1],
            p[2],
            s.quaternion(),
            vb[0],
            vb[1],
            vb[2],
            s.roll_rate_rad_s,
            s.pitch_rate_rad_s,
            s.yaw_rate_rad_s,
            nan21,
            nan21,
            self._reset_counter,
            m.MAV_ESTIMATOR_TYPE_GPS_INS,
            100,
        )

    def _msg_position_target_local_ned(self) -> Any:
        return self._last_target_echo

    # ------------------------------------------------------------------ subclass hooks
    def _mav_autopilot(self) -> int:
        raise NotImplementedError

    def _on_boot(self) -> None:
        raise NotImplementedError

    def mode_name(self) -> str:
        raise NotImplementedError

    def _custom_mode(self) -> int:
        raise NotImplementedError

    def _base_mode_extra(self) -> int:
        return 0

    def _update_logic(self) -> None:
        raise NotImplementedError

    def _control_target(self) -> Target | None:
        raise NotImplementedError

    def _motor_authority(self) -> float:
        return 1.0

    def _handle_command(self, msg: Any, command: int, p: tuple[float, ...]) -> int | None:
        return self.m.MAV_RESULT_UNSUPPORTED

    def _on_client_heartbeat(self, msg: Any) -> None:
        pass

    def _on_pilot_takeover(self, mode: str | None) -> None:
        raise NotImplementedError

    def _on_estimator_reset(self, offset_ned_m: tuple[float, float, float]) -> None:
        pass


def iparam(x: float, default: int = 0) -> int:
    """A command parameter as an int; NaN/inf (MAVSDK sends NaN for unused) -> default."""
    return round(x) if math.isfinite(x) else default


def _param_id(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]

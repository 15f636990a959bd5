# mypy: disable-error-code="no-any-return"
# (pymavlink enums are untyped module attributes: every MAV_RESULT_* is Any to mypy)
"""The core of the mock autopilots: clock, sim loop, message routing, fault schedule.

Each MAVLink microservice is a module of its own, configured by the two personalities
(``px4.py``, ``ardupilot.py``), the way ArduPilot keeps ``GCS_Param``, ``GCS_Mission`` and
the command handlers apart and MAVSDK keeps one plugin per microservice:
``identity`` (HEARTBEAT, PING), ``params`` (tables, PARAM_*), ``commands`` (COMMAND_LONG/
INT -> COMMAND_ACK), ``telemetry`` (streams, message intervals, common messages),
``mission`` (MISSION_* protocol), ``timesync`` (TIMESYNC, SYSTEM_TIME). The flight rules
(modes, arming, setpoints, autonomous navigation) live in the personalities.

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
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType, TracebackType
from typing import Any, ClassVar

from sitl_mocks.commands import Command, CommandService, iparam
from sitl_mocks.identity import IdentityService
from sitl_mocks.link import LinkEndpoint
from sitl_mocks.mission import MissionService
from sitl_mocks.options import (
    FAULT_KINDS,
    Faults,
    MockConfigError,
    MockOptions,
    ScheduledFault,
    load_vehicle,
)
from sitl_mocks.params import ParamService, ParamStore, cached_table
from sitl_mocks.physics import Target, VehicleSim, hold_target
from sitl_mocks.telemetry import TelemetryService
from sitl_mocks.timesync import TimeSyncService

__all__ = ["MockAutopilot", "Truth", "iparam"]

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


class MockAutopilot:
    """Base class; see :class:`sitl_mocks.Px4Mock` and :class:`sitl_mocks.ArduPilotMock`."""

    DIALECT: ClassVar[ModuleType]
    AUTOPILOT_NAME: ClassVar[str] = "generic"
    DEFAULT_LINK: ClassVar[str] = "udpin:127.0.0.1:0"
    DEFAULT_READY_DELAY_S: ClassVar[float] = 1.0
    DEFAULT_RATES_HZ: ClassVar[dict[str, float]] = {}
    PARAM_TABLE: ClassVar[str] = ""  # a file in sitl_mocks/data/
    PARAM_BYTEWISE: ClassVar[bool] = False  # PX4 encodes INT32 params bytewise in the float
    PARAM_SET_REPLY_INDEX: ClassVar[bool] = True  # ArduPilot answers PARAM_SET with index -1
    MISSION_HOME_IS_ITEM0: ClassVar[bool] = False  # ArduPilot: mission item 0 is home
    TICK_S: ClassVar[float] = 0.01
    PHYSICS_DT_S: ClassVar[float] = 0.005
    MAX_RATE_HZ: ClassVar[float] = 100.0
    #: received message types the personality handles itself (``_on_<type>``); the
    #: services route theirs; everything else is counted as rx_ignored
    HANDLED_MESSAGES: ClassVar[frozenset[str]] = frozenset(
        {"SET_MODE", "SET_POSITION_TARGET_LOCAL_NED"}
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
        self.params = (
            ParamStore(cached_table(self.PARAM_TABLE)) if self.PARAM_TABLE else (ParamStore(()))
        )
        self._init_params()
        try:
            self.params.update(self.options.params)
        except KeyError as exc:
            raise MockConfigError(f"{self.AUTOPILOT_NAME} mock: {exc}") from None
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
        self._last_target_echo: Any = None
        # the microservices
        self.identity = IdentityService(self)
        self.param_service = ParamService(
            self, self.params, bytewise=self.PARAM_BYTEWISE,
            set_reply_index=self.PARAM_SET_REPLY_INDEX,
        )  # fmt: skip
        self.commands = CommandService(self)
        self.telemetry = TelemetryService(self, self.DEFAULT_RATES_HZ)
        self.mission = MissionService(self, home_is_item0=self.MISSION_HOME_IS_ITEM0)
        self.timesync = TimeSyncService(self)
        self._services: tuple[Any, ...] = (
            self.identity, self.param_service, self.commands, self.telemetry, self.mission,
            self.timesync,
        )  # fmt: skip
        self._routes: dict[str, Callable[[Any], None]] = {}
        for service in self._services:
            for mtype in service.HANDLES:
                self._routes[mtype] = getattr(service, f"on_{mtype.lower()}")
            self.telemetry.register_builders(service, "msg_")
        for mtype in self.HANDLED_MESSAGES:
            self._routes[mtype] = getattr(self, f"_on_{mtype.lower()}")
        self.telemetry.register_builders(self, "_msg_")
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

    def _init_params(self) -> None:
        """Personality hook: map options (vehicle profile, ...) onto the parameter table."""

    def _boot(self) -> None:
        """(Re)boot the autopilot software: streams, mode and timers; physics keeps going.

        Parameters persist across a reboot; the mission too (both keep it in storage).
        """
        self._boot_t_s = self._t_s
        for service in self._services:
            on_boot = getattr(service, "on_boot", None)
            if on_boot is not None:
                on_boot()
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
        """Current value of a parameter (same as ``mock.params.get(name)``)."""
        return self.params.get(name)

    def count(self, name: str, n: int = 1) -> None:
        """Add ``n`` to the traffic/robustness counter ``name`` (see :meth:`stats`)."""
        self._counters[name] += n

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
        self.sim.max_tilt_deg = min(max(self._tilt_limit_deg(), 1.0), 85.0)
        target = self._control_target() if self.armed else None
        self._step_physics(target, self._motor_authority() if self.armed else 0.0)
        self.param_service.tick()
        self.mission.tick()
        self.telemetry.tick()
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

    def flush(self) -> None:
        """Send what is queued on the link now (before a reboot silences it)."""
        if self._link is not None:
            self._link.flush(self._t_s)

    def targets_me(self, msg: Any) -> bool:
        """target_system/target_component address this mock (0 is broadcast)."""
        return self._targets_me(msg)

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

    def local_ned(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float
    ) -> tuple[float, float, float]:
        """Inverse of :meth:`geodetic`: (lat, lon, alt AMSL) -> local NED [m]."""
        o = self.options
        n = math.radians(lat_deg - o.home_lat_deg) * EARTH_RADIUS_M
        e = (
            math.radians(lon_deg - o.home_lon_deg)
            * EARTH_RADIUS_M
            * math.cos(math.radians(o.home_lat_deg))
        )
        d = self.sim.ground_down_m - (alt_amsl_m - o.home_alt_m)
        return n, e, d

    def home_alt_amsl_m(self) -> float:
        return self.geodetic(self.home_ned_m())[2]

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
        if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
            self._counters["rx_own_echo"] += 1
            return
        handler = self._routes.get(msg.get_type())
        if handler is None:
            self._counters["rx_ignored"] += 1
            return
        handler(msg)

    def _system_status(self) -> int:
        m = self.m
        if not self.ready:
            return m.MAV_STATE_BOOT if self.now() < 0.5 else m.MAV_STATE_STANDBY
        return m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY

    def _landed_state(self) -> int:
        m = self.m
        if self.sim.landed:
            return m.MAV_LANDED_STATE_ON_GROUND
        return m.MAV_LANDED_STATE_IN_AIR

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

    def _tilt_limit_deg(self) -> float:
        """The autopilot's tilt limit from its parameters [deg]; the physics flies it."""
        return self.vehicle_params.max_tilt_deg

    def _handle_command(
        self, msg: Any, command: int, p: tuple[float, ...], cmd: Command
    ) -> int | None:
        return self.m.MAV_RESULT_UNSUPPORTED

    def on_unknown_param_set(self, name: str) -> None:
        """A PARAM_SET named a parameter the table lacks (PX4 says so in a STATUSTEXT)."""

    def _on_mission_changed(self) -> None:
        """The stored mission was replaced or cleared (personality hook)."""

    def _on_mission_item_outside_upload(self, msg: Any, item: Any) -> None:
        """A MISSION_ITEM(_INT) arrived while no upload runs (ArduPilot: guided goto)."""
        self._counters["mission_item_no_transfer"] += 1

    def _on_mission_set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT chose item ``seq`` (hook)."""

    def _on_client_heartbeat(self, msg: Any) -> None:
        pass

    def _on_pilot_takeover(self, mode: str | None) -> None:
        raise NotImplementedError

    def _on_estimator_reset(self, offset_ned_m: tuple[float, float, float]) -> None:
        pass

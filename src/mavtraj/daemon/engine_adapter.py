"""TEMPORARY ADAPTER: the daemon's :class:`~mavtraj.daemon.engine_api.Engine` over the public
``mavtraj.fly.fly()`` API, one goal at a time on one persistent link.

This is not a second flight engine and holds no flight logic: engaging, taking off,
streaming, the watchdog and the hand-over are all ``fly()``'s. It exists so that the daemon is
usable end to end today; it is replaced by the flight state machine extracted from
``mavtraj.fly`` (issue 9, item 1), which takes goals one after another on one stream.

What that costs until then (also reported in ``status.notes``):

- every goal is its own engagement: ``fly()`` engages, flies, holds ``hold_s`` and hands over
  (PX4: Hold, ArduPilot: GUIDED holding the last target) before the next goal re-engages;
- ``hold``, ``cancel``, ``land``, a new ``goto`` and a geofence breach stop a flight through
  the only stop ``fly()`` offers, its Ctrl-C path (a one-shot ``KeyboardInterrupt`` subclass
  raised from the link's ``state()`` in the flight's own thread, at its next 50 ms watchdog
  tick): ``fly()`` then hands over cleanly exactly as for Ctrl-C;
- the whole-plan geofence check solves each leg with the public solver from the previous goal
  (the first from the vehicle, or its take-off point) before flying; ``fly()`` replans from
  the measured state, so its plan differs slightly from the checked one (the in-flight breach
  check covers the difference);
- link loss: in flight, fly()'s watchdog stops streaming and the flight ends; between flights
  a silent autopilot puts the engine back to ``waiting_for_autopilot`` (goals refused) until
  it is heard again (a UDP link recovers by itself; a dropped TCP connection is not reopened);
- no MAVLink signing, component id 191 only (the link rework),
  one tlog per daemon run with ``--record`` rather than one per flight.
"""

from __future__ import annotations

import dataclasses
import datetime
import logging
import math
import threading
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

from mavtraj.clock import Clock
from mavtraj.config import load_vehicle
from mavtraj.daemon.config import COMPANION_COMPONENT_ID, DaemonConfig
from mavtraj.daemon.engine_api import (
    EngineEvent,
    EnginePolicy,
    EngineState,
    EngineStatus,
    FlightEnded,
    Goal,
    GotoRequest,
    Progress,
    RequestRefused,
    StateChanged,
    SubmitReceipt,
    resolve_waypoints,
)
from mavtraj.daemon.geofence import FenceViolation, Geofence
from mavtraj.envelope import PlanningLimits, combine_limits, profile_limits
from mavtraj.errors import ConfigError, EngagementError, LinkError, MavtrajError
from mavtraj.fly import (
    EXIT_ABORTED,
    EXIT_INTERRUPTED,
    EXIT_LINK_LOST,
    EXIT_REFUSED,
    FlightResult,
    FlyOptions,
    fly,
    load_vehicle_ned_or_enu,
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
from mavtraj.watchdog import WatchdogLimits

if TYPE_CHECKING:
    from mavtraj.link.params import ParamReadResult

__all__ = ["FlyAdapterEngine"]

log = logging.getLogger(__name__)

MONITOR_PERIOD_S = 0.1  # geofence breach check and progress cadence [s, wall]
PROGRESS_EVERY = 5  # progress events every 5 monitor ticks (2 Hz)
COMMAND_TIMEOUT_S = 6.0
NOTES = (
    "engine: temporary adapter over mavtraj.fly.fly() (issue 9 item 1 replaces it)",
    "each goal is a separate engagement: PX4 goes to Hold between goals",
    "hold/cancel/land/new goto stop a flight via fly()'s Ctrl-C hand-over",
    "link loss: in flight fly() stops streaming; between flights the daemon waits for the "
    "autopilot (a UDP link recovers; a TCP link is not reopened); no MAVLink signing",
)

# `mavtraj fly`'s summary keys, all unknown (strict JSON: null), for a flight that never began.
EMPTY_SUMMARY: dict[str, Any] = {
    "status": None,
    "planned_duration_s": None,
    "actual_duration_s": None,
    "cost": None,
    "final_position_error_m": None,
    "final_velocity_error_m_s": None,
    "max_tracking_error_m": None,
    "rms_tracking_error_m": None,
    "setpoint_interval_s": {"p50": None, "p99": None, "max": None},
    "overruns": 0,
    "replans": 0,
    "stalls": 0,
    "telemetry_rejected": 0,
    "limits": {},
    "arrival_position_error_m": None,
    "settle_time_s": None,
    "lead_s": None,
    "lead_source": None,
}

# Why a flight stopped when the daemon stopped it (FlightEnded.status, exit code).
_STOP_OUTCOMES = {
    "held": EXIT_INTERRUPTED,
    "cancelled": EXIT_INTERRUPTED,
    "landing": EXIT_INTERRUPTED,
    "superseded": EXIT_INTERRUPTED,
    "shutdown": EXIT_INTERRUPTED,
    "geofence_breach": EXIT_ABORTED,
}


class _StopFlight(KeyboardInterrupt):
    """fly()'s only stop is Ctrl-C; this is it, raised in the flight's thread only."""


class _StoppableLink(AutopilotLink):
    """Delegates to the real link; :meth:`request_stop` makes the next ``state()`` call in the
    flight thread raise :class:`_StopFlight` once (fly() then hands over as for Ctrl-C)."""

    def __init__(self, inner: AutopilotLink) -> None:
        self.inner = inner
        self._stop_reason: str | None = None
        self._flight_thread: int | None = None
        self._lock = threading.Lock()

    def arm_for(self, thread_id: int | None) -> None:
        """Only ``state()`` calls from this thread (the one running fly()) may raise."""
        with self._lock:
            self._flight_thread = thread_id

    def stop_pending(self) -> bool:
        with self._lock:
            return self._stop_reason is not None

    def request_stop(self, reason: str) -> None:
        with self._lock:
            if self._stop_reason is None:
                self._stop_reason = reason

    def take_stop_reason(self) -> str | None:
        with self._lock:
            r, self._stop_reason = self._stop_reason, None
            return r

    def state(self) -> VehicleState:
        with self._lock:
            fire = self._stop_reason is not None and self._flight_thread == threading.get_ident()
            if fire:
                self._flight_thread = None  # one shot: hand_over() must see real state
        if fire:
            raise _StopFlight(self._stop_reason)
        return self.inner.state()

    # pure delegation
    def connect(self) -> None:
        self.inner.connect()

    def identify(self, timeout_s: float) -> AutopilotIdentity:
        return self.inner.identify(timeout_s)

    def wait_ready(self, timeout_s: float) -> VehicleState:
        return self.inner.wait_ready(timeout_s)

    def health(self) -> LinkHealth:
        return self.inner.health()

    def clock(self) -> Clock:
        return self.inner.clock()

    def send_setpoint(self, sp: Setpoint) -> None:
        self.inner.send_setpoint(sp)

    def set_mode(self, mode: FlightMode, timeout_s: float) -> None:
        self.inner.set_mode(mode, timeout_s)

    def arm(self, timeout_s: float) -> None:
        self.inner.arm(timeout_s)

    def disarm(self, timeout_s: float) -> None:
        self.inner.disarm(timeout_s)

    def read_params(self, names: Iterable[str], timeout_s: float | None = None) -> ParamReadResult:
        return self.inner.read_params(names, timeout_s)

    def takeoff(self, altitude_m: float, timeout_s: float) -> None:
        self.inner.takeoff(altitude_m, timeout_s)

    def close(self) -> None:
        self.inner.close()

    @property
    def kind(self) -> AutopilotKind:
        return self.inner.kind

    def drain_positions(self) -> list[PositionSample]:
        return self.inner.drain_positions()

    def stop_setpoints(self) -> None:
        self.inner.stop_setpoints()


@dataclasses.dataclass
class _Job:
    plan_id: int
    goals: tuple[Goal, ...]
    arm: bool


def _make_link(cfg: DaemonConfig) -> AutopilotLink:
    from mavtraj.link.mavlink_link import MavlinkLink

    record: str | None = None
    if cfg.record_dir is not None:
        try:
            cfg.record_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(
                f"record dir {str(cfg.record_dir)!r}: cannot create it: {exc.strerror or exc}"
            ) from None
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
        record = str(cfg.record_dir / f"mavtraj-daemon-{stamp}.tlog")
    return MavlinkLink(
        cfg.link.connect,
        AutopilotKind(cfg.link.autopilot),
        system_id=cfg.link.system_id,
        baud=cfg.link.baud,
        record_path=record,
        clock_mode=cfg.link.clock,
    )


class FlyAdapterEngine:
    """See the module docstring. ``link_factory`` (tests) builds the autopilot link."""

    def __init__(
        self,
        cfg: DaemonConfig,
        *,
        link_factory: Callable[[DaemonConfig], AutopilotLink] = _make_link,
    ) -> None:
        if cfg.link.component_id != COMPANION_COMPONENT_ID:
            raise ConfigError(
                f"{cfg.source}: link.component_id = {cfg.link.component_id}: only "
                f"{COMPANION_COMPONENT_ID} is supported by the current link"
            )
        if cfg.link.signing_key_file is not None:
            raise ConfigError(
                f"{cfg.source}: link.signing_key_file = {str(cfg.link.signing_key_file)!r}: "
                "MAVLink 2 signing is not wired into the link yet; refusing to fly unsigned "
                "when signing was asked for"
            )
        self._cfg = cfg
        self._vehicle = load_vehicle_ned_or_enu(
            str(cfg.flight.vehicle) if cfg.flight.vehicle is not None else None, "ned"
        )
        # the profile's limits are one layer of every flight's envelope (fly() combines them
        # with the autopilot's, read at engage, and the config's)
        self._profile = load_vehicle(cfg.flight.vehicle) if cfg.flight.vehicle is not None else None
        self._policy = EnginePolicy(allow_arm=cfg.flight.allow_arm, fence=cfg.geofence)
        self._link = _StoppableLink(link_factory(cfg))
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._pending: _Job | None = None
        self._current: _Job | None = None
        self._goal_index: int | None = None
        self._state = EngineState.WAITING_FOR_AUTOPILOT
        self._subs: dict[int, Callable[[EngineEvent], None]] = {}
        self._next_sub = 0
        self._next_plan = 0
        self._last_result: dict[str, Any] | None = None
        self._land_requested = False
        self._stop = threading.Event()
        self._ident: AutopilotIdentity | None = None
        self._ready_once = False  # the first connection completed (then the monitor watches)
        self._threads: list[threading.Thread] = []

    # ------------------------------------------------------------------ Engine API
    def start(self) -> None:
        for target, name in ((self._worker, "flight"), (self._monitor, "monitor")):
            th = threading.Thread(target=target, name=f"mavtraj-daemon-{name}", daemon=True)
            th.start()
            self._threads.append(th)

    def subscribe(self, callback: Callable[[EngineEvent], None]) -> Callable[[], None]:
        with self._lock:
            key = self._next_sub
            self._next_sub += 1
            self._subs[key] = callback

        def unsubscribe() -> None:
            with self._lock:
                self._subs.pop(key, None)

        return unsubscribe

    def set_policy(self, policy: EnginePolicy) -> None:
        with self._lock:
            self._policy = policy

    def submit(self, request: GotoRequest) -> SubmitReceipt:
        goals = resolve_waypoints(request.waypoints, self._cfg.origin)
        with self._lock:
            policy, state = self._policy, self._state
        if state is EngineState.WAITING_FOR_AUTOPILOT:
            raise RequestRefused("not_ready", "the autopilot is not connected yet (see status)")
        if request.arm and not policy.allow_arm:
            raise RequestRefused(
                "arming_not_allowed",
                "arm = true, but the daemon's config has flight.allow_arm = false",
                "arm",
            )
        st = self._link.inner.state()
        if not st.armed and not request.arm:
            raise RequestRefused(
                "disarmed", "the vehicle is disarmed; ask for arm = true (--arm)", "arm"
            )
        if policy.fence is not None:
            self._check_plans(goals, st, policy.fence)
        with self._lock:
            self._next_plan += 1
            job = _Job(self._next_plan, goals, request.arm)
            superseded = self._pending
            self._pending = job
            self._land_requested = False
            if self._current is not None:
                self._link.request_stop("superseded")
            self._wake.notify_all()
        if superseded is not None:
            self._emit(
                FlightEnded(
                    superseded.plan_id,
                    0,
                    len(superseded.goals),
                    "superseded",
                    EXIT_INTERRUPTED,
                    "replaced by a newer goto before it began",
                )
            )
        log.info("goto accepted: plan %d, %d goal(s)", job.plan_id, len(goals))
        return SubmitReceipt(job.plan_id, goals)

    def hold(self) -> None:
        self._stop_current("held")

    def cancel(self) -> None:
        with self._lock:
            dropped, self._pending = self._pending, None
        if dropped is not None:
            self._emit(
                FlightEnded(
                    dropped.plan_id,
                    0,
                    len(dropped.goals),
                    "cancelled",
                    EXIT_INTERRUPTED,
                    "cancelled before it began",
                )
            )
        self._stop_current("cancelled")

    def land(self) -> None:
        with self._lock:
            self._pending = None
            self._land_requested = True
            self._wake.notify_all()
        self._stop_current("landing")

    def status(self) -> EngineStatus:
        st = self._link.inner.state()
        h = self._link.inner.health()
        with self._lock:
            job = self._current
            return EngineStatus(
                state=self._state,
                autopilot=self._link.kind.value,
                plan_id=job.plan_id if job else None,
                goal_index=self._goal_index,
                goals=job.goals if job else (),
                position_ned_m=st.position_ned_m,
                mode=st.mode_name,
                armed=st.armed if st.heartbeat_local_s is not None else None,
                link={
                    "heartbeat_age_s": h.heartbeat_age_s,
                    "telemetry_age_s": h.telemetry_age_s,
                    "heartbeat_rate_hz": h.heartbeat_rate_hz,
                    "telemetry_rate_hz": h.telemetry_rate_hz,
                    "setpoints_sent": float(h.setpoints_sent),
                },
                origin=self._cfg.origin,
                last_result=self._last_result,
                notes=NOTES,
            )

    def shutdown(self, timeout_s: float) -> None:
        self._stop.set()
        with self._lock:
            self._pending = None
            self._wake.notify_all()
        self._stop_current("shutdown")
        for th in self._threads:
            th.join(timeout_s)
        self._threads.clear()
        self._link.close()

    # ------------------------------------------------------------------ internals
    def _emit(self, ev: EngineEvent) -> None:
        with self._lock:
            subs = list(self._subs.values())
        for cb in subs:
            try:
                cb(ev)
            except Exception:  # a subscriber's bug must not stop the flight
                log.exception("event subscriber failed")

    def _set_state(self, state: EngineState, reason: str) -> None:
        with self._lock:
            if state is self._state and reason != "goal":
                return
            self._state = state
            job, idx = self._current, self._goal_index
        log.info("engine state: %s (%s)", state.value, reason)
        self._emit(StateChanged(state, job.plan_id if job else None, idx, reason))

    def _stop_current(self, reason: str) -> None:
        with self._lock:
            flying = self._current is not None
        if flying:
            self._link.request_stop(reason)

    def _check_plans(self, goals: tuple[Goal, ...], st: VehicleState, fence: Geofence) -> None:
        """Refuse goals whose planned legs leave the fence (public solver, no flight logic)."""
        from mavtraj.solver import BoundaryState, solve

        if st.position_ned_m is None:
            raise RequestRefused("not_ready", "no position estimate from the autopilot yet")
        p = st.position_ned_m
        v = st.velocity_ned_m_s or (0.0, 0.0, 0.0)
        if not st.armed or st.landed in (LandedState.ON_GROUND, LandedState.TAKEOFF):
            p, v = (p[0], p[1], p[2] - self._cfg.flight.takeoff_alt_m), (0.0, 0.0, 0.0)
        for i, g in enumerate(goals):
            v_goal = g.position_ned_m, g.velocity_ned_m_s
            # the profile's and the config's limits, combined as fly() combines them (the
            # autopilot's envelope joins at engage)
            limits = combine_limits(
                profile=profile_limits(self._profile) if self._profile is not None else None,
                flags=PlanningLimits(
                    max_speed_m_s=g.max_speed_m_s, max_tilt_deg=self._cfg.flight.max_tilt_deg
                ),
            ).limits
            sol = solve(
                BoundaryState(p, v),
                BoundaryState(*v_goal),
                self._vehicle_for(g),
                g.duration_s,
                limits=limits.to_solver_limits(),
            )
            if sol.status == "infeasible" or sol.trajectory is None:
                raise RequestRefused(
                    "infeasible", f"goals[{i}]: no feasible plan: {sol.message}", f"goals[{i}]"
                )
            bad: FenceViolation | None = fence.check_plan(sol.trajectory)
            if bad is not None:
                raise RequestRefused(
                    "geofence",
                    f"goals[{i}]: the plan leaves the fence: {bad.message}",
                    f"goals[{i}]",
                )
            p, v = g.position_ned_m, g.velocity_ned_m_s

    def _vehicle_for(self, g: Goal) -> Any:
        if g.time_weight is None:
            return self._vehicle
        return dataclasses.replace(self._vehicle, time_weight=g.time_weight)

    def _options(self, g: Goal, arm: bool) -> FlyOptions:
        fl = self._cfg.flight
        return FlyOptions(
            goal_position_m=g.position_ned_m,
            goal_velocity_m_s=g.velocity_ned_m_s,
            frame="ned",
            vehicle=self._vehicle_for(g),
            arm=arm,
            takeoff_alt_m=fl.takeoff_alt_m,
            duration_s=g.duration_s,
            max_speed_m_s=g.max_speed_m_s,
            max_tilt_deg=fl.max_tilt_deg,
            profile=self._profile,
            rate_hz=fl.rate_hz,
            on_end="handover",
            hold_s=g.hold_s,
        )

    def _wait_for_autopilot(self) -> bool:
        rc = self._cfg.reconnect
        delay = rc.initial_s
        link = self._link.inner
        while not self._stop.is_set():
            try:
                link.connect()
                self._ident = link.identify(max(delay, 1.0))
                link.wait_ready(max(delay, 5.0))
                return True
            except EngagementError as exc:  # wrong autopilot kind: retrying will not help
                log.error("autopilot refused: %s", exc)
            except LinkError as exc:
                log.warning("waiting for the autopilot: %s (next try in %.1f s)", exc, delay)
            self._stop.wait(delay)
            delay = min(rc.max_s, delay * rc.factor)
        return False

    def _worker(self) -> None:
        if not self._wait_for_autopilot():
            return
        self._ready_once = True
        self._set_state(EngineState.IDLE, "autopilot ready")
        while not self._stop.is_set():
            with self._lock:
                while self._pending is None and not self._land_requested:
                    if self._stop.is_set():
                        return
                    self._wake.wait(0.5)
                job, self._pending = self._pending, None
                land = self._land_requested and job is None
                self._land_requested = False
                self._current = job
                self._link.take_stop_reason()  # a stop asked for before this job is not for it
            if land:
                self._do_land()
                continue
            assert job is not None
            try:
                self._fly_job(job)
            except Exception as exc:  # a bug here must not leave the daemon deaf
                log.exception("plan %d failed", job.plan_id)
                self._emit(
                    FlightEnded(
                        job.plan_id,
                        0,
                        len(job.goals),
                        "internal_error",
                        EXIT_ABORTED,
                        f"{type(exc).__name__}: {exc}",
                    )
                )
            finally:
                with self._lock:
                    self._current = None
                    self._goal_index = None
                    land_next = self._land_requested
            if land_next:
                continue  # the loop lands it
            if not self._stop.is_set():
                self._set_state(EngineState.IDLE, "flight ended")

    def _fly_job(self, job: _Job) -> None:
        result: FlightResult | None = None
        status, code, message = "ok", 0, "all goals reached"
        done = 0
        for i, goal in enumerate(job.goals):
            with self._lock:
                self._goal_index = i
            if self._link.stop_pending():  # stopped between two goals: do not start the next
                stop = self._link.take_stop_reason() or "cancelled"
                status, code = stop, _STOP_OUTCOMES.get(stop, EXIT_INTERRUPTED)
                message = f"stopped: {stop} before goal {i}"
                break
            self._link.arm_for(threading.get_ident())
            self._set_state(EngineState.ENGAGING, "goal")
            try:
                with self._lock:  # the policy now: a reload may have withdrawn allow_arm
                    arm = job.arm and self._policy.allow_arm
                result = fly(self._link, self._options(goal, arm), on_phase=self._on_phase)
            except EngagementError as exc:
                status, code, message = "refused", EXIT_REFUSED, f"engagement refused: {exc}"
                break
            except LinkError as exc:
                status, code, message = "link_lost", EXIT_LINK_LOST, f"link: {exc}"
                break
            except MavtrajError as exc:
                status, code, message = "refused", EXIT_REFUSED, str(exc)
                break
            finally:
                self._link.arm_for(None)
            reached = result.exit_code == 0
            done += reached
            why = self._link.take_stop_reason()
            if why is not None:
                status, code = why, _STOP_OUTCOMES.get(why, EXIT_INTERRUPTED)
                message = f"stopped: {why} (handed over; the autopilot holds)"
                break
            if not reached:
                status, code, message = result.summary["status"], result.exit_code, result.message
                break
        summary: dict[str, Any] = dict(result.summary if result is not None else EMPTY_SUMMARY)
        summary["status"] = status
        ev = FlightEnded(job.plan_id, done, len(job.goals), status, code, message, summary)
        with self._lock:
            self._last_result = {
                k: getattr(ev, k)
                for k in ("plan_id", "goals_done", "goals_total", "status", "exit_code", "message")
            }
            self._last_result["summary"] = summary  # replans, setpoint timing, errors
        log.info("plan %d ended: %s (%d/%d goals)", job.plan_id, status, done, len(job.goals))
        self._emit(ev)

    def _on_phase(self, name: str) -> None:
        state = {
            "engage": EngineState.ENGAGING,
            "takeoff": EngineState.TAKING_OFF,
            "fly": EngineState.FLYING,
            "hold": EngineState.HOLDING,
            "handover": EngineState.HANDING_OVER,
        }.get(name)
        if state is not None:
            self._set_state(state, f"phase {name}")

    def _do_land(self) -> None:
        if not self._link.inner.state().armed:
            self._set_state(EngineState.IDLE, "land request: disarmed already, nothing to do")
            return
        self._set_state(EngineState.LANDING, "land request")
        try:
            self._link.inner.set_mode(FlightMode.LAND, COMMAND_TIMEOUT_S)
        except (EngagementError, LinkError) as exc:
            log.error("land refused: %s", exc)
            self._set_state(EngineState.IDLE, f"land refused: {exc}")

    def _watch_idle_link(self, state: EngineState) -> None:
        """Between flights: a silent autopilot -> waiting_for_autopilot (goals are refused);
        heartbeats and telemetry back -> idle. (In flight, fly()'s watchdog owns link loss.)"""
        if not self._ready_once or state not in (
            EngineState.IDLE,
            EngineState.WAITING_FOR_AUTOPILOT,
        ):
            return
        h = self._link.inner.health()
        limits = WatchdogLimits()
        lost = not h.heartbeat_age_s <= limits.heartbeat_timeout_s
        fresh = h.telemetry_age_s <= limits.telemetry_timeout_s
        if state is EngineState.IDLE and lost:
            target, why = EngineState.WAITING_FOR_AUTOPILOT, "autopilot heartbeat lost"
        elif state is EngineState.WAITING_FOR_AUTOPILOT and not lost and fresh:
            target, why = EngineState.IDLE, "autopilot heard again"
        else:
            return
        with self._lock:  # only while no plan is queued or flying (else the worker owns it)
            if self._current is not None or self._pending is not None or self._state is not state:
                return
            self._state = target
        log.warning(
            "engine state: %s (%s; heartbeat %.1f s ago)", target.value, why, h.heartbeat_age_s
        )
        self._emit(StateChanged(target, None, None, why))

    def _monitor(self) -> None:
        """Geofence breach -> hold; progress events; landing -> idle once on the ground."""
        tick = 0
        while not self._stop.wait(MONITOR_PERIOD_S):
            tick += 1
            with self._lock:
                state, job, idx, fence = (
                    self._state,
                    self._current,
                    self._goal_index,
                    self._policy.fence,
                )
            if state is EngineState.LANDING:
                st = self._link.inner.state()
                if not st.armed or st.landed is LandedState.ON_GROUND:
                    self._set_state(EngineState.IDLE, "landed")
                continue
            if job is None or idx is None:
                self._watch_idle_link(state)
                continue
            st = self._link.inner.state()
            if state is EngineState.FLYING and fence is not None:
                bad = fence.breach(st.position_ned_m)
                if bad is not None:
                    log.error("geofence breach: %s: holding", bad.message)
                    self._link.request_stop("geofence_breach")
                    self._set_state(EngineState.HOLDING, bad.message)
            if tick % PROGRESS_EVERY == 0:
                p = st.position_ned_m
                g = job.goals[idx].position_ned_m
                dist = math.dist(p, g) if p is not None else None
                self._emit(Progress(job.plan_id, idx, p, dist))

"""Fly one planned trajectory: plan from the measured state, engage, stream, monitor, end cleanly.

The sequence per autopilot (see docs/streaming.md):

PX4: stream hold setpoints >= 1 s, DO_SET_MODE OFFBOARD (confirmed from HEARTBEAT), arm
only if allowed, take off through offboard setpoints (a planned climb), then stream the plan.
ArduPilot Copter: GUIDED (confirmed from HEARTBEAT; an early override by the RC switch is
retried), arm only if allowed, MAV_CMD_NAV_TAKEOFF and wait for the altitude, then stream
pos+vel+acc targets.

The stream runs in its own thread so it never lapses while a command blocks. Any exit
(success, refusal, lost link, Ctrl-C) stops the stream deliberately: PX4 is handed over to
Hold while the stream still runs, ArduPilot is left holding its last position target in
GUIDED. A pilot's mode change is respected: the stream stops at once and nothing is commanded.
"""

from __future__ import annotations

import importlib
import inspect
import logging
import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtraj.clock import Clock
from mavtraj.errors import ConfigError, EngagementError, InvalidInputError, LinkError
from mavtraj.frames import enu_to_ned, ned_to_enu
from mavtraj.link.base import (
    AutopilotKind,
    AutopilotLink,
    FlightMode,
    LandedState,
    PositionSample,
    VehicleState,
)
from mavtraj.setpoints import HoldSource, SetpointSource, TrajectorySource, YawMode, YawPolicy
from mavtraj.stream import DEFAULT_RATE_HZ, Streamer, validate_rate_hz
from mavtraj.watchdog import Action, Reason, WatchdogLimits, decide

__all__ = [
    "EXIT_ABORTED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_LINK_LOST",
    "EXIT_OK",
    "EXIT_PILOT_TAKEOVER",
    "EXIT_REFUSED",
    "FlightResult",
    "FlyOptions",
    "fly",
    "load_vehicle_ned_or_enu",
]

log = logging.getLogger(__name__)

# Exit codes of `mavtraj fly` (documented in docs/streaming.md).
EXIT_OK = 0
EXIT_BAD_INPUT = 2  # bad flags/config (also any other MavtrajError before engaging)
EXIT_REFUSED = 3  # engagement refused: mode/arming refused or overridden, wrong --autopilot
EXIT_LINK_LOST = 4  # no autopilot / link lost / no answer to a command
EXIT_PILOT_TAKEOVER = 5  # someone else changed the mode (or disarmed) during the flight
EXIT_ABORTED = 6  # the flight was stopped by the watchdog (telemetry lost, deviation) or no plan
EXIT_INTERRUPTED = 130  # Ctrl-C

STATUS_EXIT = {
    "ok": EXIT_OK,
    "pilot_takeover": EXIT_PILOT_TAKEOVER,
    "disarmed": EXIT_PILOT_TAKEOVER,
    "link_lost": EXIT_LINK_LOST,
    "telemetry_lost": EXIT_ABORTED,
    "deviation": EXIT_ABORTED,
    "large_deviation": EXIT_ABORTED,
    "infeasible": EXIT_ABORTED,
    "interrupted": EXIT_INTERRUPTED,
}

PRESTREAM_S = 1.2  # PX4 wants setpoints >= 1 s before OFFBOARD (autopilot seconds)
MONITOR_PERIOD_S = 0.05  # watchdog cadence [s, stream clock]
ON_GROUND_AGL_M = 0.3  # below this height above the start the vehicle counts as on the ground
ARRIVAL_TOLERANCE_M = 0.3

# The paper's Case-1 small rotorcraft (DJI Phantom 4 Pro), used when no --vehicle is given.
DEFAULT_MASS_KG = 1.388
DEFAULT_DRAG_KG_S = 0.08
DEFAULT_TIME_WEIGHT = 10.0
DEFAULT_GRAVITY_M_S2 = 9.81

Vec3 = tuple[float, float, float]


def _vec(v: Any) -> Vec3:
    a = [float(x) for x in v]
    return (a[0], a[1], a[2])


@dataclass(frozen=True, slots=True)
class FlyOptions:
    """What to fly. ``goal_*`` are in ``frame`` ("ned" or "enu", local, metres from the
    autopilot's local origin). ``vehicle`` must be in the same frame (gravity direction)."""

    goal_position_m: Vec3
    goal_velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    frame: str = "ned"
    vehicle: Any = None  # mavtraj.solver.Vehicle in ``frame``; None: the Case-1 defaults
    arm: bool = False
    takeoff_alt_m: float = 2.0
    duration_s: float | None = None
    max_speed_m_s: float | None = None
    max_thrust_n: float | None = None
    max_tilt_deg: float | None = None  # stretch free-time plans whose thrust tilts beyond this
    rate_hz: float = DEFAULT_RATE_HZ
    yaw: YawPolicy = field(default_factory=YawPolicy)
    on_end: str = "handover"  # "handover" (PX4 Hold / ArduPilot GUIDED position hold) | "hold"
    hold_s: float | None = 1.0  # how long to hold the goal after the plan ends (None: until Ctrl-C)
    limits: WatchdogLimits = field(default_factory=WatchdogLimits)
    identify_timeout_s: float = 10.0
    ready_timeout_s: float = 90.0
    command_timeout_s: float = 6.0
    takeoff_timeout_s: float = 30.0

    def __post_init__(self) -> None:
        if self.frame not in ("ned", "enu"):
            raise InvalidInputError(f"frame must be 'ned' or 'enu', got {self.frame!r}")
        for name in ("goal_position_m", "goal_velocity_m_s"):
            v = getattr(self, name)
            if len(v) != 3:
                raise InvalidInputError(f"{name} must have 3 components, got {len(v)}")
            for axis, x in zip(("x", "y", "z"), v, strict=True):
                if not math.isfinite(x):
                    raise InvalidInputError(f"{name} axis {axis} must be finite, got {x!r}")
            object.__setattr__(self, name, _vec(v))
        validate_rate_hz(self.rate_hz)
        if not (math.isfinite(self.takeoff_alt_m) and 0.5 <= self.takeoff_alt_m <= 100.0):
            raise InvalidInputError(
                f"takeoff_alt_m must be in [0.5, 100] m, got {self.takeoff_alt_m!r}"
            )
        if self.max_tilt_deg is not None and not 5.0 <= self.max_tilt_deg <= 85.0:
            raise InvalidInputError(
                f"max_tilt_deg must be in [5, 85] deg, got {self.max_tilt_deg!r}"
            )
        for name in ("duration_s", "max_speed_m_s", "max_thrust_n"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be > 0, got {v!r}")
        if self.on_end not in ("handover", "hold"):
            raise InvalidInputError(f"on_end must be 'handover' or 'hold', got {self.on_end!r}")
        if self.hold_s is not None and not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise InvalidInputError(f"hold_s must be >= 0, got {self.hold_s!r}")

    @property
    def goal_position_ned_m(self) -> Vec3:
        if self.frame == "ned":
            return self.goal_position_m
        return _vec(enu_to_ned(self.goal_position_m))

    @property
    def goal_velocity_ned_m_s(self) -> Vec3:
        if self.frame == "ned":
            return self.goal_velocity_m_s
        return _vec(enu_to_ned(self.goal_velocity_m_s))


def load_vehicle_ned_or_enu(path: str | None, frame: str) -> Any:
    """A ``mavtraj.solver.Vehicle`` with gravity pointing down in ``frame``.

    Uses ``mavtraj.config.load_vehicle`` when available; otherwise reads the profile's
    ``[vehicle]`` table (mass_kg, drag_kg_s, time_weight, gravity_m_s2 magnitude).
    """
    from mavtraj.solver import Vehicle

    g_sign = 1.0 if frame == "ned" else -1.0
    if path is None:
        return Vehicle(
            mass_kg=DEFAULT_MASS_KG,
            drag_kg_s=DEFAULT_DRAG_KG_S,
            time_weight=DEFAULT_TIME_WEIGHT,
            gravity_m_s2=(0.0, 0.0, g_sign * DEFAULT_GRAVITY_M_S2),
        )
    try:
        config: Any = importlib.import_module("mavtraj.config")
    except ImportError:
        config = None
    loader = getattr(config, "load_vehicle", None)
    if loader is not None:
        # The contract is load_vehicle(path, frame) -> Vehicle; an earlier shape returned a
        # frame-free profile with .vehicle(frame). Accept both.
        if "frame" in inspect.signature(loader).parameters:
            return loader(path, frame=frame)
        profile = loader(path)
        return profile.vehicle(frame) if hasattr(profile, "vehicle") else profile
    try:
        with open(path, "rb") as f:
            table = tomllib.load(f)["vehicle"]
        return Vehicle(
            mass_kg=float(table["mass_kg"]),
            drag_kg_s=float(table["drag_kg_s"]),
            time_weight=float(table["time_weight"]),
            gravity_m_s2=(0.0, 0.0, g_sign * float(table.get("gravity_m_s2", 9.81))),
        )
    except (OSError, KeyError, TypeError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read vehicle profile {path!r}: {exc}") from exc


@dataclass
class _Leg:
    source: TrajectorySource
    solution: Any


@dataclass
class FlightResult:
    """The outcome. ``summary`` has exactly the keys of issue 3; the rest is for plots/tests."""

    summary: dict[str, Any]
    exit_code: int
    message: str
    planned: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))  # t, N, E, D
    flown: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 7)))  # t, pos, vel
    autopilot: str = ""


class _Flight:
    def __init__(self, link: AutopilotLink, opts: FlyOptions) -> None:
        self.link = link
        self.opts = opts
        self.clock: Clock | None = None
        self.streamer: Streamer | None = None
        self.engaged = False  # we changed the mode: we owe a handover
        self.legs: list[tuple[float, _Leg]] = []  # (stream time the leg took over, leg)
        self.samples: list[tuple[float, Vec3, Vec3]] = []  # (stream time, pos, vel)
        self.track: list[tuple[float, float]] = []  # (stream time, tracking error) main legs
        self.replans = 0
        self.status = "ok"
        self.message = ""
        self.vehicle: Any = None
        self.start_state: VehicleState | None = None

    # ------------------------------------------------------------------ helpers
    def _now(self) -> float:
        assert self.clock is not None
        return self.clock.now()

    def _sleep(self, dt_s: float) -> None:
        assert self.clock is not None
        self.clock.sleep_until(self.clock.now() + dt_s)

    def _collect(self) -> list[PositionSample]:
        assert self.clock is not None
        new = self.link.drain_positions()
        for s in new:
            t = self.clock.stamp(s.autopilot_s, s.local_s)
            self.samples.append((t, s.position_ned_m, s.velocity_ned_m_s))
        return new

    def _start_stream(self, source: SetpointSource) -> Streamer:
        assert self.clock is not None
        if self.streamer is None:
            self.streamer = Streamer(self.link, source, self.clock, self.opts.rate_hz)
            self.streamer.start_thread()
        else:
            self.streamer.source = source
        return self.streamer

    def _yaw_now(self, st: VehicleState) -> YawPolicy:
        if st.yaw_rad is None and self.opts.yaw.yaw_rad is None:
            return YawPolicy(YawMode.FREE)  # yaw unknown: do not command one
        return self.opts.yaw.with_current(st.yaw_rad if st.yaw_rad is not None else 0.0)

    def _plan(self, st: VehicleState, goal_p_ned: Vec3, goal_v_ned: Vec3, main: bool) -> Any:
        assert st.position_ned_m is not None and st.velocity_ned_m_s is not None
        return self._solve(st.position_ned_m, st.velocity_ned_m_s, goal_p_ned, goal_v_ned, main)

    def _solve(self, p0: Vec3, v0: Vec3, goal_p_ned: Vec3, goal_v_ned: Vec3, main: bool) -> Any:
        """Solve in the planning frame (NED, or ENU converted here and nowhere else)."""
        from mavtraj.solver import BoundaryState, solve

        if self.opts.frame == "enu":
            p0, v0 = _vec(ned_to_enu(p0)), _vec(ned_to_enu(v0))
            goal_p, goal_v = _vec(ned_to_enu(goal_p_ned)), _vec(ned_to_enu(goal_v_ned))
        else:
            goal_p, goal_v = goal_p_ned, goal_v_ned
        duration: float | None = None
        max_speed = max_thrust = None
        if main:
            if self.opts.duration_s is not None:
                if not self.legs:
                    duration = self.opts.duration_s
                else:  # a replan keeps the original arrival time when there is time left
                    remaining = self.legs[0][0] + self.opts.duration_s - self._now()
                    duration = remaining if remaining > 0.5 else None
            max_speed, max_thrust = self.opts.max_speed_m_s, self.opts.max_thrust_n
        start, goal = BoundaryState(p0, v0), BoundaryState(goal_p, goal_v)

        # The tilt limit is the solver's: the thrust must stay within max_tilt_deg of "up".
        sol = solve(
            start,
            goal,
            self.vehicle,
            duration,
            max_speed_m_s=max_speed,
            max_thrust_n=max_thrust,
            max_tilt_deg=self.opts.max_tilt_deg,
        )
        log.info(
            "plan: %s, %.2f s, cost %.1f (%s) from %s to %s",
            sol.status,
            sol.duration_s,
            sol.cost,
            sol.method,
            p0,
            goal_p,
        )
        return sol

    def _max_tilt_deg(self, sol: Any) -> float:
        """Largest angle [deg] between the planned thrust and "up" (against gravity)."""
        return float(sol.trajectory.max_tilt()[0])

    # ------------------------------------------------------------------ phases
    def engage(self) -> VehicleState:
        link, opts = self.link, self.opts
        link.connect()
        ident = link.identify(opts.identify_timeout_s)
        if ident.kind not in (AutopilotKind.PX4, AutopilotKind.ARDUPILOT):
            raise EngagementError(
                f"system {ident.system_id} is neither PX4 nor ArduPilot "
                f"(HEARTBEAT.autopilot={ident.autopilot_code}); mavtraj will not engage"
            )
        st = link.wait_ready(opts.ready_timeout_s)
        self.start_state = st
        self.clock = link.clock()
        if not st.armed and not opts.arm:
            raise EngagementError(
                f"the vehicle is disarmed ({st.mode_name}); pass --arm to let mavtraj arm it"
            )
        assert st.position_ned_m is not None
        hold_yaw = self._yaw_now(st).yaw_rad
        if ident.kind is AutopilotKind.PX4:
            # Proof of life first: PX4 refuses OFFBOARD (armed) or arming (disarmed) without it.
            self._start_stream(HoldSource(st.position_ned_m, hold_yaw))
            self._sleep(PRESTREAM_S)
            self.engaged = True
            link.set_mode(FlightMode.GUIDED, opts.command_timeout_s)
            if not link.state().armed:
                link.arm(opts.command_timeout_s)
        else:
            self.engaged = True
            link.set_mode(FlightMode.GUIDED, opts.command_timeout_s)
            if not link.state().armed:
                link.arm(opts.command_timeout_s)
        return link.state()

    def needs_takeoff(self) -> bool:
        """On the ground when the flight was asked for (EXTENDED_SYS_STATE, else: disarmed)."""
        st = self.start_state
        if st is None:
            return False
        if st.landed in (LandedState.ON_GROUND, LandedState.TAKEOFF):
            return True
        if st.landed is LandedState.IN_AIR:
            return False
        return not st.armed

    def take_off(self, st: VehicleState) -> VehicleState:
        """Climb ``takeoff_alt_m`` above the current position and settle."""
        link, opts = self.link, self.opts
        assert st.position_ned_m is not None
        target = (
            st.position_ned_m[0],
            st.position_ned_m[1],
            st.position_ned_m[2] - opts.takeoff_alt_m,
        )
        t_deadline = self._now() + opts.takeoff_timeout_s
        if link.kind is AutopilotKind.ARDUPILOT:
            # MAV_CMD_NAV_TAKEOFF's altitude is above home; the local origin is home for Copter.
            link.takeoff(-target[2], opts.command_timeout_s)
        else:
            sol = self._solve(st.position_ned_m, (0.0, 0.0, 0.0), target, (0.0, 0.0, 0.0), False)
            if sol.status == "infeasible":
                raise EngagementError(f"take-off climb cannot be planned: {sol.message}")
            src = TrajectorySource(
                sol.trajectory, self._now(), self._yaw_now(st), frame=self.opts.frame
            )
            self._start_stream(src)
        while True:
            self._sleep(MONITOR_PERIOD_S)
            self._collect()
            cur = link.state()
            self._check_engaged(cur)
            p, v = cur.position_ned_m, cur.velocity_ned_m_s
            settled = p is not None and v is not None and math.hypot(*v) < 0.2
            if settled and p is not None and abs(p[2] - target[2]) < 0.15:
                return cur
            if self._now() > t_deadline:
                raise EngagementError(
                    f"take-off did not reach {opts.takeoff_alt_m:g} m within "
                    f"{opts.takeoff_timeout_s:g} s (at {p})"
                )

    def _check_engaged(self, st: VehicleState) -> None:
        h = self.link.health()
        d = decide(None, st, h, 0, self.opts.limits)
        if d.action is Action.ABORT:
            raise _Abort(d.reason)
        if self.streamer is not None and self.streamer.error is not None:
            raise _Abort(Reason.LINK_LOST)

    def fly_plan(self, st: VehicleState) -> None:
        opts = self.opts
        goal_p, goal_v = opts.goal_position_ned_m, opts.goal_velocity_ned_m_s
        sol = self._plan(st, goal_p, goal_v, main=True)
        if sol.status == "infeasible":
            self.status, self.message = "infeasible", f"no feasible plan: {sol.message}"
            return
        src = TrajectorySource(sol.trajectory, self._now(), self._yaw_now(st), frame=opts.frame)
        leg = _Leg(src, sol)
        self.legs.append((src.t_start_s, leg))
        self._start_stream(src)
        self._collect()  # samples from before the leg are not tracking samples
        while True:
            self._sleep(MONITOR_PERIOD_S)
            now = self._now()
            for s in self._collect():
                assert self.clock is not None
                t = self.clock.stamp(s.autopilot_s, s.local_s)
                cur_src = self._source_at(t)
                if cur_src is not None and t <= cur_src.t_start_s + cur_src.duration_s:
                    p_plan = cur_src.sample_ned(np.array([t - cur_src.t_start_s]))[0][0]
                    self.track.append((t, math.dist(s.position_ned_m, _vec(p_plan))))
            cur = self.link.state()
            src = self.legs[-1][1].source
            expected: Vec3 | None = None
            if cur.position_ned_m is not None and cur.position_local_s is not None:
                assert self.clock is not None
                t_s = self.clock.stamp(cur.position_autopilot_s, cur.position_local_s)
                if t_s <= src.t_start_s + src.duration_s:
                    expected = _vec(src.sample_ned(np.array([t_s - src.t_start_s]))[0][0])
            if self.streamer is not None and self.streamer.error is not None:
                raise _Abort(Reason.LINK_LOST)
            d = decide(expected, cur, self.link.health(), self.replans, opts.limits)
            if d.action is Action.ABORT:
                raise _Abort(d.reason)
            if d.action is Action.HOLD:
                log.warning("watchdog: hold (%s, deviation %s m)", d.reason.value, d.deviation_m)
                if cur.position_ned_m is not None:
                    self._start_stream(HoldSource(cur.position_ned_m, self._yaw_now(cur).yaw_rad))
                self.status = d.reason.value
                self.message = f"watchdog held the vehicle: {d.reason.value}"
                if d.reason is Reason.TELEMETRY_LOST:
                    self._watch_silence()
                return
            if d.action is Action.REPLAN:
                log.warning("watchdog: replan (deviation %.2f m)", d.deviation_m or 0.0)
                new = self._plan(cur, goal_p, goal_v, main=True)
                if new.status != "infeasible":
                    nsrc = TrajectorySource(
                        new.trajectory, self._now(), self._yaw_now(cur), opts.frame
                    )
                    self.legs.append((nsrc.t_start_s, _Leg(nsrc, new)))
                    self._start_stream(nsrc)
                    src = nsrc
                self.replans += 1
            t_end = src.t_start_s + src.duration_s
            if opts.hold_s is not None and now >= t_end + opts.hold_s:
                return

    def _watch_silence(self) -> None:
        """Telemetry stopped: keep holding and watching until it returns or the link is lost
        (the watchdog then raises the abort)."""
        wall_deadline = time.monotonic() + self.opts.limits.heartbeat_timeout_s + 0.5
        while time.monotonic() < wall_deadline:
            self._sleep(MONITOR_PERIOD_S)
            h = self.link.health()
            d = decide(None, self.link.state(), h, self.replans, self.opts.limits)
            if d.action is Action.ABORT:
                raise _Abort(d.reason)
            if h.telemetry_age_s <= self.opts.limits.telemetry_timeout_s:
                return

    def _source_at(self, t: float) -> TrajectorySource | None:
        found = None
        for t0, leg in self.legs:
            if t0 <= t:
                found = leg.source
        return found

    def hand_over(self) -> None:
        """Stop streaming deliberately. PX4: Hold while the stream still runs, then stop."""
        link = self.link
        try:
            st = link.state()
            if (
                self.streamer is not None
                and self.streamer.running
                and st.position_ned_m is not None
            ):
                last = self.streamer.last_setpoint
                pos = last.position_ned_m if last and last.position_ned_m else st.position_ned_m
                self.streamer.source = HoldSource(pos, last.yaw_rad if last else None)
            if self.engaged and st.in_guided_mode and link.kind is AutopilotKind.PX4:
                link.set_mode(FlightMode.HOLD, self.opts.command_timeout_s)
            elif self.streamer is not None and self.streamer.running:
                self._sleep(0.1)  # ArduPilot: the last (position-only, zero velocity) target holds
        except (LinkError, EngagementError) as exc:
            log.error("hand-over after the flight failed: %s", exc)
        finally:
            self.stop_stream()

    def stop_stream(self) -> None:
        if self.streamer is not None:
            self.streamer.stop()
        self.link.stop_setpoints()

    # ------------------------------------------------------------------ summary
    def result(self) -> FlightResult:
        summary = self._summary()
        code = STATUS_EXIT.get(self.status, EXIT_ABORTED)
        planned = np.zeros((0, 4))
        if self.legs:
            rows = []
            for i, (t0, leg) in enumerate(self.legs):
                t_stop = (
                    self.legs[i + 1][0] if i + 1 < len(self.legs) else t0 + leg.source.duration_s
                )
                tt = np.linspace(t0, max(t0, t_stop), 200)
                p = leg.source.sample_ned(tt - t0)[0]
                rows.append(np.column_stack([tt, p]))
            planned = np.vstack(rows)
        flown = (
            np.array([(t, *p, *v) for t, p, v in self.samples])
            if self.samples
            else np.zeros((0, 7))
        )
        return FlightResult(summary, code, self.message, planned, flown, self.link.kind.value)

    def _summary(self) -> dict[str, Any]:
        stats = self.streamer.stats() if self.streamer is not None else None
        nan = math.nan
        first = self.legs[0][1] if self.legs else None
        last = self.legs[-1][1] if self.legs else None
        s: dict[str, Any] = {
            "status": self.status,
            "planned_duration_s": float(first.solution.duration_s) if first else nan,
            "actual_duration_s": nan,
            "cost": float(first.solution.cost) if first else nan,
            "final_position_error_m": nan,
            "final_velocity_error_m_s": nan,
            "max_tracking_error_m": max((e for _, e in self.track), default=nan),
            "rms_tracking_error_m": (
                math.sqrt(sum(e * e for _, e in self.track) / len(self.track))
                if self.track
                else nan
            ),
            "setpoint_interval_s": stats.as_dict()
            if stats
            else {"p50": nan, "p99": nan, "max": nan},
            "overruns": stats.overruns if stats else 0,
            "replans": self.replans,
        }
        if first is not None and last is not None and self.samples:
            t_begin = self.legs[0][0]
            t_end = last.source.t_start_s + last.source.duration_s
            ts = np.array([t for t, _, _ in self.samples])
            ps = np.array([p for _, p, _ in self.samples])
            vs = np.array([v for _, _, v in self.samples])
            if ts[0] <= t_end <= ts[-1]:
                p_end = np.array([np.interp(t_end, ts, ps[:, i]) for i in range(3)])
                v_end = np.array([np.interp(t_end, ts, vs[:, i]) for i in range(3)])
                goal_p = np.array(last.source.goal_position_ned_m)
                goal_v = np.array(last.source.goal_velocity_ned_m_s)
                s["final_position_error_m"] = float(np.linalg.norm(p_end - goal_p))
                s["final_velocity_error_m_s"] = float(np.linalg.norm(v_end - goal_v))
                after = ts >= t_begin
                dist = np.linalg.norm(ps - goal_p, axis=1)
                within = np.nonzero(after & (dist <= ARRIVAL_TOLERANCE_M))[0]
                if within.size:
                    s["actual_duration_s"] = float(ts[within[0]] - t_begin)
                elif np.any(after):
                    idx = np.nonzero(after)[0]
                    s["actual_duration_s"] = float(ts[idx[np.argmin(dist[idx])]] - t_begin)
        return s


class _Abort(Exception):
    def __init__(self, reason: Reason) -> None:
        super().__init__(reason.value)
        self.reason = reason


def fly(
    link: AutopilotLink,
    opts: FlyOptions,
    *,
    vehicle: Any = None,
    on_phase: Callable[[str], None] | None = None,
) -> FlightResult:
    """Fly ``opts`` on ``link`` (connected here, not closed). Raises
    :class:`~mavtraj.errors.EngagementError` / :class:`~mavtraj.errors.LinkError` when the
    flight cannot start; once streaming, outcomes are reported in the result's status."""
    flight = _Flight(link, opts)
    flight.vehicle = (
        vehicle
        if vehicle is not None
        else (
            opts.vehicle if opts.vehicle is not None else load_vehicle_ned_or_enu(None, opts.frame)
        )
    )

    def phase(name: str) -> None:
        log.info("phase: %s", name)
        if on_phase is not None:
            on_phase(name)

    try:
        phase("engage")
        st = flight.engage()
        if flight.needs_takeoff():
            phase("takeoff")
            st = flight.take_off(st)
        phase("fly")
        flight.fly_plan(st)
        if flight.status == "ok" and opts.hold_s is None:
            phase("hold")
            while True:  # until Ctrl-C
                flight._sleep(MONITOR_PERIOD_S)
                flight._collect()
                flight._check_engaged(link.state())
        phase("handover")
        flight.hand_over()
    except _Abort as ab:
        flight.status = ab.reason.value
        flight.stop_stream()  # at once, and command nothing: a pilot or a dead link owns it now
        flight.message = {
            Reason.PILOT_TAKEOVER: "the mode was changed by someone else: streaming stopped",
            Reason.LINK_LOST: "autopilot link lost (no HEARTBEAT): streaming stopped",
            Reason.DISARMED: "the vehicle was disarmed: streaming stopped",
        }.get(ab.reason, f"flight aborted: {ab.reason.value}")
        log.error("%s", flight.message)
    except KeyboardInterrupt:
        flight.status = "interrupted"
        flight.message = "interrupted: handed over and stopped streaming"
        flight.hand_over()
    except BaseException:
        if flight.engaged:
            flight.hand_over()
        else:
            flight.stop_stream()
        raise
    return flight.result()

"""Fly one planned trajectory: plan from the measured state, engage, stream, monitor, end cleanly.

The sequence per autopilot (see docs/streaming.md):

PX4: stream hold setpoints >= 1 s, DO_SET_MODE OFFBOARD (confirmed from HEARTBEAT), arm
only if allowed, take off through offboard setpoints (a planned climb), then stream the plan.
ArduPilot Copter: GUIDED (confirmed from HEARTBEAT; an early override by the RC switch is
retried), arm only if allowed, MAV_CMD_NAV_TAKEOFF and wait for the altitude, then stream
pos+vel+acc targets.

Safety rules (issue 7), each enforced in one place here:

- mavtraj sends an arm command only with ``FlyOptions.arm`` and only to a vehicle that was
  disarmed when the flight was asked for (:meth:`_Flight._ensure_armed` is the only caller of
  ``link.arm``). A vehicle that disarms or reboots during the engagement is not re-armed.
- Before anything is commanded, the goal and the whole planned path are checked against an
  altitude floor (``min_altitude_m`` above home/the start, ``allow_below`` to override) and
  a maximum distance (:func:`check_goal`, :func:`floor_violation`).
- Every exit hands over: success, refusal, Ctrl-C/SIGTERM/SIGHUP (:class:`SignalGuard`
  defers further signals until the hand-over is done), a dead stream or heartbeat thread.
  Only a pilot's mode change, a disarm or a lost link stop the stream without commanding.
  If mavtraj armed the vehicle and the engagement failed on the ground, it disarms it.
- Non-finite telemetry is telemetry lost (the watchdog holds). After a stall of the process
  longer than the telemetry timeout the stream holds the last setpoint until the watchdog has
  looked at the vehicle again (no jump ahead in the plan).
- Memory is flat: samples are a ring buffer, tracking errors streaming statistics.

The envelope (issue 8): at engage the autopilot's tracking limits are read with the PARAM
protocol (:func:`mavtraj.envelope.read_envelope`; a backend without a PARAM client plans at
the autopilot's stock limits, said so in the source) and combined with the profile's limits and
the flags into the tightest set (:func:`mavtraj.envelope.combine_limits`, the one resolution of
``plan``, ``fly`` and the daemon). The main plan, the take-off climb, replans and the
deceleration of a hold all plan within it. A replan plans within what the vehicle achieved
(the accelerations lowered to the measured ones), never the plan it just failed to follow.
A flight is ``ok`` only after arrival (:class:`mavtraj.arrival.ArrivalDetector`), else
``not_arrived`` (exit 7). Setpoints can lead the plan (``lead``, :mod:`mavtraj.lead`).

The stream runs in its own thread so it never lapses while a command blocks.
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtraj.arrival import EXIT_NOT_ARRIVED, ArrivalConfig, ArrivalDetector
from mavtraj.clock import Clock
from mavtraj.envelope import (
    STOCK_PARAMS,
    AutopilotEnvelope,
    PlanningLimits,
    ResolvedLimits,
    autopilot_limits,
    combine_limits,
    profile_limits,
    read_envelope,
)
from mavtraj.errors import EngagementError, InvalidInputError, LinkError
from mavtraj.frames import enu_to_ned, ned_to_enu
from mavtraj.lead import LagIdentifier, LeadPolicy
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
from mavtraj.watchdog import Action, Reason, WatchdogLimits, decide, finite3

__all__ = [
    "EXIT_ABORTED",
    "EXIT_BAD_INPUT",
    "EXIT_HANGUP",
    "EXIT_INTERRUPTED",
    "EXIT_LINK_LOST",
    "EXIT_NOT_ARRIVED",
    "EXIT_OK",
    "EXIT_PILOT_TAKEOVER",
    "EXIT_REFUSED",
    "EXIT_TERMINATED",
    "FlightResult",
    "FlyOptions",
    "Interrupted",
    "SignalGuard",
    "check_goal",
    "floor_violation",
    "fly",
    "ground_down_m",
    "load_vehicle_ned_or_enu",
    "strict_json_value",
]

log = logging.getLogger(__name__)

# Exit codes of `mavtraj fly` (documented in docs/streaming.md).
EXIT_OK = 0
EXIT_BAD_INPUT = 2  # bad flags/config (also any other MavtrajError before engaging)
EXIT_REFUSED = 3  # engagement refused: mode/arming refused or overridden, wrong --autopilot
EXIT_LINK_LOST = 4  # no autopilot / link lost / no answer to a command
EXIT_PILOT_TAKEOVER = 5  # someone else changed the mode (or disarmed) during the flight
EXIT_ABORTED = 6  # the flight was stopped by the watchdog (telemetry lost, deviation) or no plan
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
EXIT_TERMINATED = 143  # SIGTERM (systemd stop, docker stop)
EXIT_HANGUP = 129  # SIGHUP (the SSH session closed)

STATUS_EXIT = {
    "ok": EXIT_OK,
    "pilot_takeover": EXIT_PILOT_TAKEOVER,
    "disarmed": EXIT_PILOT_TAKEOVER,
    "link_lost": EXIT_LINK_LOST,
    "telemetry_lost": EXIT_ABORTED,
    "deviation": EXIT_ABORTED,
    "large_deviation": EXIT_ABORTED,
    "invalid_plan": EXIT_ABORTED,
    "below_floor": EXIT_ABORTED,
    "stream_failed": EXIT_ABORTED,
    "stalled": EXIT_ABORTED,
    "infeasible": EXIT_ABORTED,
    "not_arrived": EXIT_NOT_ARRIVED,
    "interrupted": EXIT_INTERRUPTED,
    "terminated": EXIT_TERMINATED,
    "hangup": EXIT_HANGUP,
}

PRESTREAM_S = 1.2  # PX4 wants setpoints >= 1 s before OFFBOARD (autopilot seconds)
MONITOR_PERIOD_S = 0.05  # watchdog cadence [s, stream clock]
ON_GROUND_AGL_M = 0.3  # below this height above the start the vehicle counts as on the ground
ARRIVAL_TOLERANCE_M = 0.3  # actual_duration_s: first time this close to the goal [m]
REPLAN_DERATE_MIN = 0.3  # a replan lowers the accelerations to at least this fraction
REPLAN_DERATE_MAX = 0.8  # ... and to at most this fraction (never the same plan again)
HOLD_DECEL_SPEED_M_S = 0.5  # a hold from above this speed is a planned deceleration
HOLD_DECEL_ACCEL_M_S2 = 1.5  # its acceleration when the envelope gives none [m/s^2]
LEAD_WINDOW_S = 3.0  # --lead auto: identify the lag from the first seconds of tracking
# --lead auto's value until (or unless) the lag is identified, per autopilot [s]: PX4 offboard
# lags its setpoints (conformance README: best-fit lag 0.4-0.6 s); ArduCopter's shaper does not
# lag a jerk-limited plan (0.04-0.08 s), and a lead makes it worse (DESIGN.md).
LEAD_FALLBACK_S = {AutopilotKind.PX4: 0.0, AutopilotKind.ARDUPILOT: 0.0}
NO_PARAM_CLIENT = "stock (backend has no PARAM client)"
MAX_SAMPLES = 30_000  # flown samples kept for the plot (10 min at 50 Hz): a ring buffer
MAX_STALL_RECOVERIES = 5  # then the flight holds and ends
STALL_RESYNC_S = 0.3  # after a stall, telemetry must arrive this much later to count [s, wall]
FLOOR_CHECK_SAMPLES = 400  # points of a plan checked against the altitude floor
FLOOR_TOLERANCE_M = 0.05
MAX_TIMEOUT_S = 3600.0  # sane upper bound of every timeout/duration option [s]
MAX_DISTANCE_LIMIT_M = 1e6  # the largest --max-distance accepted [m]

# The paper's Case-1 small rotorcraft (DJI Phantom 4 Pro), used when no --vehicle is given.
DEFAULT_MASS_KG = 1.388
DEFAULT_DRAG_KG_S = 0.08
DEFAULT_TIME_WEIGHT = 10.0
DEFAULT_GRAVITY_M_S2 = 9.81

Vec3 = tuple[float, float, float]


def _vec(v: Any) -> Vec3:
    a = [float(x) for x in v]
    return (a[0], a[1], a[2])


def _check_seconds(name: str, v: float | None, *, allow_zero: bool = False) -> None:
    if v is None:
        return
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (v >= 0 if allow_zero else v > 0) and v <= MAX_TIMEOUT_S
    if not ok:
        low = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(
            f"{name} must be finite, {low} and <= {MAX_TIMEOUT_S:g} s, got {v!r}"
        )


@dataclass(frozen=True, slots=True)
class FlyOptions:
    """What to fly. ``goal_*`` are in ``frame`` ("ned" or "enu", local, metres from the
    autopilot's local origin). ``vehicle`` must be in the same frame (gravity direction).

    ``min_altitude_m``: the goal and every planned point stay at least this high above the
    ground reference (:func:`ground_down_m`) unless ``allow_below``; ``max_distance_m``: the
    goal is at most this far from the start. ``max_speed_m_s``/``max_thrust_n``/
    ``max_tilt_deg`` are the flags' limits; the plan uses the tightest of them, ``profile``'s
    limits and (``autopilot_limits``) the autopilot's envelope. ``limit_sources`` names the flag
    of each (reported in the summary's ``limits``). ``lead``: setpoints ahead of the plan;
    ``arrival``: when the flight counts as arrived."""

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
    min_altitude_m: float = 1.0
    allow_below: bool = False
    max_distance_m: float = 1000.0
    limit_sources: Mapping[str, str] = field(default_factory=dict)
    profile: Any = None  # mavtraj.config.VehicleProfile: its limits (and vehicle if none given)
    autopilot_limits: bool = True  # read the autopilot's envelope at engage (PARAM protocol)
    lead: LeadPolicy = field(default_factory=lambda: LeadPolicy("auto"))
    arrival: ArrivalConfig = field(default_factory=ArrivalConfig)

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
        if math.hypot(*self.goal_velocity_m_s) > 100.0:
            raise InvalidInputError(
                f"goal_velocity_m_s must be at most 100 m/s, got {self.goal_velocity_m_s!r}"
            )
        validate_rate_hz(self.rate_hz)
        if not (math.isfinite(self.takeoff_alt_m) and 0.5 <= self.takeoff_alt_m <= 100.0):
            raise InvalidInputError(
                f"takeoff_alt_m must be in [0.5, 100] m, got {self.takeoff_alt_m!r}"
            )
        if self.max_tilt_deg is not None and not 5.0 <= self.max_tilt_deg <= 85.0:
            raise InvalidInputError(
                f"max_tilt_deg must be in [5, 85] deg, got {self.max_tilt_deg!r}"
            )
        _check_seconds("duration_s", self.duration_s)
        for name, upper in (("max_speed_m_s", 1e3), ("max_thrust_n", 1e9)):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and 0 < v <= upper):
                raise InvalidInputError(f"{name} must be > 0 and <= {upper:g}, got {v!r}")
        if not isinstance(self.lead, LeadPolicy):
            raise InvalidInputError(f"lead must be a LeadPolicy, got {self.lead!r}")
        if not isinstance(self.arrival, ArrivalConfig):
            raise InvalidInputError(f"arrival must be an ArrivalConfig, got {self.arrival!r}")
        if self.on_end not in ("handover", "hold"):
            raise InvalidInputError(f"on_end must be 'handover' or 'hold', got {self.on_end!r}")
        _check_seconds("hold_s", self.hold_s, allow_zero=True)
        for name in (
            "identify_timeout_s",
            "ready_timeout_s",
            "command_timeout_s",
            "takeoff_timeout_s",
        ):
            _check_seconds(name, getattr(self, name))
        if not (math.isfinite(self.min_altitude_m) and 0.0 <= self.min_altitude_m <= 1e4):
            raise InvalidInputError(
                f"min_altitude_m must be in [0, 10000] m, got {self.min_altitude_m!r}"
            )
        if not (
            math.isfinite(self.max_distance_m) and 0.0 < self.max_distance_m <= MAX_DISTANCE_LIMIT_M
        ):
            raise InvalidInputError(
                f"max_distance_m must be in (0, {MAX_DISTANCE_LIMIT_M:g}] m, "
                f"got {self.max_distance_m!r}"
            )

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
    """A ``mavtraj.solver.Vehicle`` with gravity pointing down in ``frame``, from the one
    profile loader (:func:`mavtraj.config.load_vehicle`); the Case-1 quad without a path."""
    from mavtraj.config import DEFAULT_PROFILE, load_vehicle

    profile = DEFAULT_PROFILE if path is None else load_vehicle(path)
    return profile.vehicle("enu" if frame == "enu" else "ned")


# ---------------------------------------------------------------------- pure decisions
def ground_down_m(start: VehicleState, on_ground: bool) -> float:
    """The ground's D [m, local NED] the altitude floor is measured from: the start position
    when the vehicle starts on the ground; in the air, home (the local origin, where PX4's
    EKF and ArduCopter put it) unless the vehicle is already below it."""
    assert start.position_ned_m is not None
    d = start.position_ned_m[2]
    return d if on_ground else max(0.0, d)


def check_goal(goal_ned: Vec3, start_ned: Vec3, ground_d: float, opts: FlyOptions) -> None:
    """Refuse a goal below the floor or out of reach (raises InvalidInputError)."""
    dist = math.dist(goal_ned, start_ned)
    if not dist <= opts.max_distance_m:
        raise InvalidInputError(
            f"--to is {dist:.6g} m from the vehicle, beyond --max-distance "
            f"{opts.max_distance_m:g} m"
        )
    if opts.allow_below:
        return
    floor_d = ground_d - opts.min_altitude_m
    if not goal_ned[2] <= floor_d + 1e-9:
        height = ground_d - goal_ned[2]
        raise InvalidInputError(
            f"--to D={goal_ned[2]:g} m (NED, down positive) is {height:.2f} m above the ground "
            f"(D={ground_d:.2f}), below the floor of --min-altitude {opts.min_altitude_m:g} m "
            "(D must be <= "
            f"{floor_d:.2f}); --allow-below overrides"
        )


def floor_violation(down_m: NDArray[np.float64], floor_d: float, start_d: float) -> float | None:
    """The lowest planned D [m] if the path dips below the floor (or below its start, when it
    starts under the floor), else None. NaN counts as a violation."""
    allowed = max(floor_d, start_d) + FLOOR_TOLERANCE_M
    if down_m.size == 0:
        return None
    worst = float(np.max(down_m))
    if not (np.all(np.isfinite(down_m)) and worst <= allowed):
        return worst
    return None


def strict_json_value(x: Any) -> Any:
    """NaN/inf -> None (JSON null), recursively; everything else unchanged."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: strict_json_value(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [strict_json_value(v) for v in x]
    return x


# ---------------------------------------------------------------------- signals
class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP turned into an interrupt; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_SIGNAL_STATUS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}
if hasattr(signal, "SIGHUP"):
    _SIGNAL_STATUS[signal.SIGHUP] = "hangup"


class SignalGuard:
    """SIGINT/SIGTERM/SIGHUP raise :class:`Interrupted` in the main thread, except inside
    :meth:`deferred` (the hand-over), where they are only noted: a second Ctrl-C must not
    cut the hand-over short or lose the summary."""

    def __init__(self) -> None:
        self._deferring = 0
        self.tripped = False
        self.pending: int | None = None
        self._old: dict[int, Any] = {}

    def install(self) -> SignalGuard:
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in _SIGNAL_STATUS:
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def _handler(self, signum: int, _frame: FrameType | None) -> None:
        if self._deferring or self.tripped:
            self.pending = signum
            log.warning("%s during the hand-over: finishing it first", signal.Signals(signum).name)
            return
        # The first signal ends the flight; every later one waits for the hand-over and the
        # summary (no window between this raise and the hand-over's deferral).
        self.tripped = True
        raise Interrupted(signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        self._deferring += 1
        try:
            yield
        finally:
            self._deferring -= 1


@contextlib.contextmanager
def _no_guard() -> Iterator[None]:
    yield


# ---------------------------------------------------------------------- the flight
@dataclass
class _Leg:
    source: TrajectorySource
    solution: Any


@dataclass
class FlightResult:
    """The outcome. ``summary`` is strict-JSON-ready (None for unknown values)."""

    summary: dict[str, Any]
    exit_code: int
    message: str
    planned: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))  # t, N, E, D
    flown: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 7)))  # t, pos, vel
    autopilot: str = ""


class _ErrorStats:
    """Streaming RMS and max of the tracking error (flat memory)."""

    def __init__(self) -> None:
        self.n = 0
        self.sum_sq = 0.0
        self.max = -math.inf

    def add(self, e: float) -> None:
        if not math.isfinite(e):
            return
        self.n += 1
        self.sum_sq += e * e
        self.max = max(self.max, e)

    @property
    def rms(self) -> float | None:
        return math.sqrt(self.sum_sq / self.n) if self.n else None


class _Abort(Exception):
    """Ends the flight. ``hand_over``: command the hand-over (the stream or heartbeat thread
    failed); otherwise stop streaming at once and command nothing (pilot, disarm, lost link)."""

    def __init__(self, reason: Reason, hand_over: bool = False, status: str | None = None) -> None:
        super().__init__(reason.value)
        self.reason = reason
        self.hand_over = hand_over
        self.status = status or reason.value


class _Flight:
    def __init__(self, link: AutopilotLink, opts: FlyOptions) -> None:
        self.link = link
        self.opts = opts
        self.clock: Clock | None = None
        self.streamer: Streamer | None = None
        self.engaged = False  # we changed the mode: we owe a handover
        self.arm_allowed = False  # --arm and the vehicle was disarmed when asked
        self.armed_by_us = False
        self.disarmed_after_failure = False
        self.legs: list[tuple[float, _Leg]] = []  # (stream time the leg took over, leg)
        self.samples: deque[tuple[float, Vec3, Vec3]] = deque(maxlen=MAX_SAMPLES)
        self.track = _ErrorStats()  # tracking error of the main legs
        self.replans = 0
        self.stall_recoveries = 0
        self.status = "ok"
        self.message = ""
        self.vehicle: Any = None
        self.start_state: VehicleState | None = None
        self.ground_d: float | None = None
        self.guard: SignalGuard | None = None
        # online summary values (the samples are a ring buffer)
        self._prev: tuple[float, Vec3, Vec3] | None = None
        self._end_capture: tuple[float, Vec3, Vec3] | None = None  # (t_end, p, v)
        self._arrived_t: float | None = None
        self._closest: tuple[float, float] | None = None  # (distance, t)
        self._last_monitor_wall: float | None = None
        # Real time (stalls and link silence are real-time events); injectable for tests and
        # for the daemon's engine. Link stamps (heartbeat_local_s, ...) use the same base.
        self.wall: Callable[[], float] = time.monotonic
        self.wall_sleep: Callable[[float], None] = time.sleep
        # the envelope (resolved at engage) and what replans learnt of the vehicle
        self.resolved: ResolvedLimits | None = None
        self.accel_factor = 1.0  # replans: fraction of the envelope's accelerations achieved
        self.arrival: ArrivalDetector | None = None
        self.lead_s = 0.0
        self.lead_source = "off"
        self.lag_id: LagIdentifier | None = None
        self.lag_estimate: Any = None
        self.hold_decelerated = False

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
            cur = (t, s.position_ned_m, s.velocity_ned_m_s)
            self.samples.append(cur)
            self._observe_online(cur)
            if (
                self.arrival is not None
                and finite3(s.position_ned_m)
                and finite3(s.velocity_ned_m_s)
            ):
                with contextlib.suppress(InvalidInputError):  # a sample out of order: skipped
                    self.arrival.update(t, s.position_ned_m, s.velocity_ned_m_s)
            if self.lag_id is not None:
                self.lag_id.add_measurement(t, s.position_ned_m)
            self._prev = cur
        return new

    def _observe_online(self, cur: tuple[float, Vec3, Vec3]) -> None:
        """The final error at the planned arrival and the arrival time, as samples arrive."""
        if not self.legs:
            return
        t, p, v = cur
        t_begin = self.legs[0][0]
        last = self.legs[-1][1].source
        t_end = last.t_start_s + last.duration_s
        prev = self._prev
        if prev is not None and prev[0] < t_end <= t:
            w = (t_end - prev[0]) / (t - prev[0]) if t > prev[0] else 1.0
            p_end = tuple(a + w * (b - a) for a, b in zip(prev[1], p, strict=True))
            v_end = tuple(a + w * (b - a) for a, b in zip(prev[2], v, strict=True))
            self._end_capture = (t_end, _vec(p_end), _vec(v_end))
        if t >= t_begin:
            dist = math.dist(p, last.goal_position_ned_m)
            if self._arrived_t is None and dist <= ARRIVAL_TOLERANCE_M:
                self._arrived_t = t
            if self._closest is None or dist < self._closest[0]:
                self._closest = (dist, t)

    def _start_stream(self, source: SetpointSource) -> Streamer:
        assert self.clock is not None
        if self.streamer is None:
            self.streamer = Streamer(
                self.link,
                source,
                self.clock,
                self.opts.rate_hz,
                stall_hold_s=self.opts.limits.telemetry_timeout_s,
                wall=self.wall,
            )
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

    def planning_limits(self) -> PlanningLimits:
        """The limits plans use now: the resolved envelope, its accelerations lowered to what
        the vehicle achieved when a replan found it could not follow (``accel_factor``)."""
        lim = self.resolved.limits if self.resolved is not None else self._flag_limits()
        if self.accel_factor < 1.0:
            lim = lim.scaled_accelerations(self.accel_factor)
        return lim

    def _flag_limits(self) -> PlanningLimits:
        o = self.opts
        return PlanningLimits(
            max_speed_m_s=o.max_speed_m_s, max_thrust_n=o.max_thrust_n, max_tilt_deg=o.max_tilt_deg
        )

    def resolve_limits(self) -> ResolvedLimits:
        """At engage: the tightest of the flags, the profile and the autopilot's envelope (read
        over the PARAM protocol; ``autopilot_limits=False`` leaves it out), with sources."""
        opts = self.opts
        prof = opts.profile
        autopilot: AutopilotEnvelope | None = None
        if opts.autopilot_limits:
            autopilot = self._read_envelope()
        res = combine_limits(
            profile=profile_limits(prof) if prof is not None else None,
            autopilot=autopilot,
            flags=self._flag_limits(),
            flag_sources=opts.limit_sources,
            profile_source=f"profile {prof.source}" if prof is not None else "profile",
        )
        self.resolved = res
        log.info("planning limits: %s", res.to_json())
        return res

    def _read_envelope(self) -> AutopilotEnvelope:
        kind = self.link.kind
        env: AutopilotEnvelope | None = None
        try:
            env = read_envelope(self.link, self.opts.command_timeout_s)
        except (LinkError, InvalidInputError) as exc:
            log.warning("could not read the autopilot's envelope parameters: %s", exc)
        if env is None or not env.sources:
            # Nothing read (a backend without a PARAM client, e.g. MAVSDK's here): plan at the
            # autopilot's stock limits, and say so in each source.
            log.warning("no envelope parameters read: planning at %s's stock limits", kind.value)
            return autopilot_limits(kind, STOCK_PARAMS.get(kind, {}), (), prefix=NO_PARAM_CLIENT)
        if env.missing:
            log.info("envelope parameters the autopilot lacks: %s", ", ".join(env.missing))
        return env

    def _admit_start_speed(self, lim: PlanningLimits, v0: Vec3) -> PlanningLimits:
        """A replan (or a hold) from a state already faster than a speed limit (a gust, a
        stall, a vehicle that overshot): no plan can start inside it, so that limit is raised
        to the start's speed for this plan (the plan then slows down; accelerations and tilt
        stay as they are). ``v0`` in the planning frame."""
        g = np.asarray(getattr(self.vehicle, "gravity_m_s2", (0.0, 0.0, 9.81)), dtype=float)
        gn = float(np.linalg.norm(g))
        v = np.asarray(v0, dtype=float)
        down = float(v @ g / gn) if gn > 0 else 0.0  # along gravity: descent
        horiz = float(np.linalg.norm(v - down * g / gn)) if gn > 0 else float(np.linalg.norm(v))
        start = {
            "max_speed_m_s": float(np.linalg.norm(v)),
            "max_horizontal_speed_m_s": horiz,
            "max_descent_speed_m_s": max(down, 0.0),
            "max_climb_speed_m_s": max(-down, 0.0),
        }
        raised: dict[str, float] = {}
        for name, value in start.items():
            cur = getattr(lim, name)
            if cur is not None and value >= cur:
                raised[name] = value * 1.05 + 0.05
        if not raised:
            return lim
        log.warning("the vehicle is faster than %s at the plan's start: raised to %s for this "
                    "plan", ", ".join(raised), raised)  # fmt: skip
        return replace(lim, **raised)

    def _solve(self, p0: Vec3, v0: Vec3, goal_p_ned: Vec3, goal_v_ned: Vec3, main: bool) -> Any:
        """Solve in the planning frame (NED, or ENU converted here and nowhere else), within
        :meth:`planning_limits`."""
        from mavtraj.solver import BoundaryState, solve

        if self.opts.frame == "enu":
            p0, v0 = _vec(ned_to_enu(p0)), _vec(ned_to_enu(v0))
            goal_p, goal_v = _vec(ned_to_enu(goal_p_ned)), _vec(ned_to_enu(goal_v_ned))
        else:
            goal_p, goal_v = goal_p_ned, goal_v_ned
        duration: float | None = None
        if main and self.opts.duration_s is not None:
            if not self.legs:
                duration = self.opts.duration_s
            else:  # a replan keeps the original arrival time when there is time left
                remaining = self.legs[0][0] + self.opts.duration_s - self._now()
                duration = remaining if remaining > 0.5 else None
        start, goal = BoundaryState(p0, v0), BoundaryState(goal_p, goal_v)
        lim = self._admit_start_speed(self.planning_limits(), v0)
        sol = solve(start, goal, self.vehicle, duration, limits=lim.to_solver_limits())
        if sol.status == "infeasible" and duration is not None and self.legs:
            # a replan cannot keep the arrival time within the envelope: the cheapest one that is
            sol = solve(start, goal, self.vehicle, None, limits=lim.to_solver_limits())
        log.info(
            "plan: %s, %.2f s, cost %.1f (%s) from %s to %s, binding %s",
            sol.status,
            sol.duration_s,
            sol.cost,
            sol.method,
            p0,
            goal_p,
            getattr(sol, "binding_limits", ()),
        )
        return sol

    def _max_tilt_deg(self, sol: Any) -> float:
        """Largest angle [deg] between the planned thrust and "up" (against gravity)."""
        return float(sol.trajectory.max_tilt()[0])

    def _path_down(self, sol: Any) -> NDArray[np.float64]:
        """Planned D [m, NED] at FLOOR_CHECK_SAMPLES points (ends included)."""
        src = TrajectorySource(sol.trajectory, 0.0, YawPolicy(YawMode.FREE), frame=self.opts.frame)
        tt = np.linspace(0.0, float(sol.duration_s), FLOOR_CHECK_SAMPLES)
        return np.asarray(src.sample_ned(tt)[0][:, 2], dtype=np.float64)

    def _below_floor(self, sol: Any, start_d: float) -> float | None:
        if self.opts.allow_below or self.ground_d is None:
            return None
        floor_d = self.ground_d - self.opts.min_altitude_m
        return floor_violation(self._path_down(sol), floor_d, start_d)

    def _on_ground(self, st: VehicleState) -> bool:
        if st.landed is LandedState.ON_GROUND:
            return True
        if st.landed in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING):
            return False
        start = self.start_state
        if start is None or start.position_ned_m is None or st.position_ned_m is None:
            return False
        return start.position_ned_m[2] - st.position_ned_m[2] < ON_GROUND_AGL_M

    def _healthy_or_raise(self) -> None:
        """A dead stream or heartbeat/receive thread ends the flight through the hand-over."""
        err = self.streamer.error if self.streamer is not None else None
        thread_err = getattr(self.link, "thread_error", None)
        if err is None and thread_err is None:
            return
        failed = err if err is not None else thread_err
        status = "link_lost" if isinstance(failed, LinkError) else "stream_failed"
        self.message = f"setpoint stream or link thread failed: {failed!r}"
        raise _Abort(Reason.STREAM_FAILED, hand_over=True, status=status)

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
        if not (finite3(st.position_ned_m) and finite3(st.velocity_ned_m_s)):
            raise EngagementError(f"the autopilot's position estimate is not finite: {st}")
        self.start_state = st
        self.clock = link.clock()
        if not st.armed and not opts.arm:
            raise EngagementError(
                f"the vehicle is disarmed ({st.mode_name}); pass --arm to let mavtraj arm it"
            )
        self.arm_allowed = opts.arm and not st.armed
        self.resolve_limits()  # before anything is commanded: the plan must fit the envelope
        self.preflight(st)
        assert st.position_ned_m is not None
        hold_yaw = self._yaw_now(st).yaw_rad
        if ident.kind is AutopilotKind.PX4:
            # Proof of life first: PX4 refuses OFFBOARD (armed) or arming (disarmed) without it.
            self._start_stream(HoldSource(st.position_ned_m, hold_yaw))
            self._sleep(PRESTREAM_S)
            self._healthy_or_raise()
        self.engaged = True
        link.set_mode(FlightMode.GUIDED, opts.command_timeout_s)
        self._ensure_armed()
        return link.state()

    def preflight(self, st: VehicleState) -> None:
        """Before anything is commanded: the goal and the planned path against the floor and
        the distance limit (InvalidInputError), and a feasible plan (else ``infeasible``)."""
        assert st.position_ned_m is not None
        opts = self.opts
        on_ground = self.needs_takeoff()
        self.ground_d = ground_down_m(st, on_ground)
        goal_p, goal_v = opts.goal_position_ned_m, opts.goal_velocity_ned_m_s
        check_goal(goal_p, st.position_ned_m, self.ground_d, opts)
        if on_ground:  # the main plan starts at rest after the climb
            p0 = st.position_ned_m
            p_start: Vec3 = (p0[0], p0[1], p0[2] - opts.takeoff_alt_m)
            v_start: Vec3 = (0.0, 0.0, 0.0)
        else:
            assert st.velocity_ned_m_s is not None
            p_start, v_start = st.position_ned_m, st.velocity_ned_m_s
        sol = self._solve(p_start, v_start, goal_p, goal_v, True)
        if sol.status == "infeasible":
            raise _Preflight("infeasible", f"no feasible plan: {sol.message}")
        worst = self._below_floor(sol, p_start[2])
        if worst is not None:
            assert self.ground_d is not None
            raise InvalidInputError(
                f"the plan to --to {opts.goal_position_m} dips to D={worst:.2f} m, below the "
                f"floor D={self.ground_d - opts.min_altitude_m:.2f} m (--min-altitude "
                f"{opts.min_altitude_m:g} m above the ground); --allow-below overrides"
            )

    def _ensure_armed(self) -> None:
        """The only place mavtraj arms: with --arm, a vehicle that was disarmed when asked."""
        st = self.link.state()
        if st.armed:
            return
        start = self.start_state
        if not self.arm_allowed:
            if start is not None and start.armed:
                raise EngagementError(
                    "the vehicle disarmed during the engagement (it was armed when the flight "
                    "was asked for: rebooted, or disarmed by someone else); mavtraj will not "
                    "arm it"
                )
            raise EngagementError(
                f"the vehicle is disarmed ({st.mode_name}); pass --arm to let mavtraj arm it"
            )
        self.armed_by_us = True  # set first: an arm that lands after a timeout is still ours
        self.link.arm(self.opts.command_timeout_s)

    def disarm_if_ours_on_ground(self) -> None:
        """Engagement failed after mavtraj armed the vehicle: disarm it if it is on the ground."""
        if not self.armed_by_us:
            return
        try:
            st = self.link.state()
            if not st.armed:
                return
            if not self._on_ground(st):
                log.warning("the vehicle mavtraj armed is in the air: left armed, handed over")
                return
            self.link.disarm(self.opts.command_timeout_s)
            self.disarmed_after_failure = True
            log.warning("engagement failed on the ground: disarmed the vehicle mavtraj armed")
        except Exception as exc:  # report, never mask the original failure
            log.error("could not disarm the vehicle after the failed engagement: %s", exc)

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
            if self.streamer is not None and self.streamer.stalled:
                raise EngagementError("the process stalled during the take-off: handing over")
            p, v = cur.position_ned_m, cur.velocity_ned_m_s
            settled = (
                p is not None and v is not None and finite3(p) and finite3(v)
                and math.hypot(*v) < 0.2 and abs(p[2] - target[2]) < 0.15
            )  # fmt: skip
            if settled:
                return cur
            if self._now() > t_deadline:
                raise EngagementError(
                    f"take-off did not reach {opts.takeoff_alt_m:g} m within "
                    f"{opts.takeoff_timeout_s:g} s (at {p})"
                )

    def _check_engaged(self, st: VehicleState) -> None:
        self._healthy_or_raise()
        h = self.link.health()
        d = decide(None, st, h, 0, self.opts.limits)
        if d.action is Action.ABORT:
            raise _Abort(d.reason)

    def _process_stalled(self) -> bool:
        """True if this process did not run for longer than the telemetry timeout (SIGSTOP,
        a frozen machine) or the stream noticed such a gap. Wall clock: a stall is real time."""
        now = self.wall()
        last, self._last_monitor_wall = self._last_monitor_wall, now
        gap = 0.0 if last is None else now - last
        stalled_stream = self.streamer is not None and self.streamer.stalled
        return stalled_stream or gap > self.opts.limits.telemetry_timeout_s

    def _recover_from_stall(self, goal_p: Vec3, goal_v: Vec3) -> None:
        """The stream holds the last setpoint; wait for telemetry that arrived after the
        stall, let the watchdog decide on it, then fly on with a plan from where the vehicle
        is (or abort/hold as the watchdog says)."""
        streamer = self.streamer
        assert streamer is not None
        streamer.freeze()
        self.stall_recoveries += 1
        t_resume = self.wall()
        log.warning("the process stalled: holding the last setpoint until the watchdog decides")
        # Telemetry buffered during the stall arrives first, in a burst: wait for a heartbeat
        # and for positions arriving after the burst (fresh ones, the clock resynchronised).
        fresh_after = t_resume + STALL_RESYNC_S
        deadline = t_resume + self.opts.limits.heartbeat_timeout_s
        while self.wall() < deadline:
            st = self.link.state()
            hb, pos = st.heartbeat_local_s, st.position_local_s
            if hb is not None and pos is not None and hb >= t_resume and pos >= fresh_after:
                break
            self.wall_sleep(0.02)
        self._now()  # let the stream clock catch up now, while the stream holds
        self._collect()
        cur = self.link.state()
        self._healthy_or_raise()
        d = decide(None, cur, self.link.health(), self.replans, self.opts.limits)
        if d.action is Action.ABORT:
            raise _Abort(d.reason)
        if d.action is Action.HOLD:
            raise _Hold(d.reason, d.reason.value)
        if self.stall_recoveries > MAX_STALL_RECOVERIES:
            raise _Hold(Reason.NOMINAL, "stalled")
        assert cur.position_ned_m is not None
        new = self._plan(cur, goal_p, goal_v, main=True)
        if new.status == "infeasible" or self._below_floor(new, cur.position_ned_m[2]):
            raise _Hold(Reason.BELOW_FLOOR, "stalled")
        nsrc = TrajectorySource(new.trajectory, self._now(), self._yaw_now(cur), self.opts.frame)
        self.legs.append((nsrc.t_start_s, _Leg(nsrc, new)))
        streamer.resume(nsrc)
        self._last_monitor_wall = self.wall()
        log.warning("after the stall: replanned from the measured state")

    def fly_plan(self, st: VehicleState) -> None:
        opts = self.opts
        goal_p, goal_v = opts.goal_position_ned_m, opts.goal_velocity_ned_m_s
        sol = self._plan(st, goal_p, goal_v, main=True)
        if sol.status == "infeasible":
            self.status, self.message = "infeasible", f"no feasible plan: {sol.message}"
            return
        assert st.position_ned_m is not None
        worst = self._below_floor(sol, st.position_ned_m[2])
        if worst is not None:
            self.status = "below_floor"
            self.message = f"the plan from here dips to D={worst:.2f} m, below the floor: held"
            return
        self._collect()  # samples from before the leg are not tracking samples
        self._setup_lead()
        src = TrajectorySource(sol.trajectory, self._now(), self._yaw_now(st), frame=opts.frame)
        self._begin_leg(src, sol)
        self._start_stream(src)
        self._last_monitor_wall = self.wall()
        try:
            self._monitor(goal_p, goal_v)
        except _Hold as h:
            self._hold_here(h.reason, h.status)

    def _setup_lead(self) -> None:
        """``--lead``: a fixed lead, or auto (the autopilot's typical lag until the first
        seconds of tracking identify it, :class:`mavtraj.lead.LagIdentifier`)."""
        policy = self.opts.lead
        if policy.mode == "fixed":
            assert policy.seconds is not None
            self.lead_s, self.lead_source = policy.seconds, "flag" if policy.seconds else "off"
            return
        self.lead_s = LEAD_FALLBACK_S.get(self.link.kind, 0.0)
        self.lead_source = f"default ({self.link.kind.value})"
        self.lag_id = LagIdentifier(LEAD_WINDOW_S)

    def _begin_leg(self, src: TrajectorySource, sol: Any) -> None:
        """A new main leg: it leads by the current lead; arrival is judged at its end."""
        src.lead_s = self.lead_s
        self.legs.append((src.t_start_s, _Leg(src, sol)))
        opts = self.opts
        self.arrival = ArrivalDetector(
            opts.goal_position_ned_m,
            src.t_start_s + src.duration_s,
            opts.goal_velocity_ned_m_s,
            opts.arrival,
        )

    def _identify_lag(self, t: float, src: TrajectorySource) -> None:
        """--lead auto: record the setpoint as sent; once the window is full, identify the
        lag and lead by it from then on (identified against the setpoints as sent, the
        estimate is the autopilot's own lag whatever lead was in use)."""
        ident = self.lag_id
        if ident is None:
            return
        sent = src.sample_ned(np.array([t - src.t_start_s + src.lead_s]))[0][0]
        ident.add_command(t, _vec(sent))
        if not ident.full:
            return
        est = ident.estimate()
        self.lag_id = None
        self.lag_estimate = est
        lead, source = self.opts.lead.resolve(est, self.lead_s, self.lead_source)
        log.info("lag: %s (%s): lead %.3f s (%s)", est.status, est.reason, lead, source)
        self.lead_s, self.lead_source = lead, source
        for _, leg in self.legs:
            leg.source.lead_s = lead

    def _monitor(self, goal_p: Vec3, goal_v: Vec3) -> None:
        opts = self.opts
        assert self.clock is not None
        while True:
            self._sleep(MONITOR_PERIOD_S)
            if self._process_stalled():
                self._recover_from_stall(goal_p, goal_v)
                continue
            now = self._now()
            for s in self._collect():
                t = self.clock.stamp(s.autopilot_s, s.local_s)
                cur_src = self._source_at(t)
                if cur_src is not None and t <= cur_src.t_start_s + cur_src.duration_s:
                    # against the plan itself, not the led setpoints
                    p_plan = cur_src.sample_ned(np.array([t - cur_src.t_start_s]))[0][0]
                    self.track.add(math.dist(s.position_ned_m, _vec(p_plan)))
            src = self.legs[-1][1].source
            self._identify_lag(now, src)
            cur = self.link.state()
            expected: Vec3 | None = None
            if cur.position_ned_m is not None and cur.position_local_s is not None:
                t_s = self.clock.stamp(cur.position_autopilot_s, cur.position_local_s)
                if t_s <= src.t_start_s + src.duration_s:
                    expected = _vec(src.sample_ned(np.array([t_s - src.t_start_s]))[0][0])
            self._healthy_or_raise()
            d = decide(expected, cur, self.link.health(), self.replans, opts.limits)
            if d.action is Action.ABORT:
                raise _Abort(d.reason)
            if d.action is Action.HOLD:
                log.warning("watchdog: hold (%s, deviation %s m)", d.reason.value, d.deviation_m)
                raise _Hold(d.reason, d.reason.value)
            if d.action is Action.REPLAN:
                log.warning("watchdog: replan (deviation %.2f m)", d.deviation_m or 0.0)
                self._derate_to_achieved(src)
                new = self._plan(cur, goal_p, goal_v, main=True)
                self.replans += 1
                if new.status != "infeasible":
                    assert cur.position_ned_m is not None
                    if self._below_floor(new, cur.position_ned_m[2]) is not None:
                        raise _Hold(Reason.BELOW_FLOOR, Reason.BELOW_FLOOR.value)
                    nsrc = TrajectorySource(
                        new.trajectory, self._now(), self._yaw_now(cur), opts.frame
                    )
                    self._begin_leg(nsrc, new)
                    self._start_stream(nsrc)
                    src = nsrc
            if self._ended(now, src):
                return

    def _ended(self, now: float, src: TrajectorySource) -> bool:
        """After the plan: ``ok`` once arrived (and held ``hold_s``), ``not_arrived`` when the
        settle timeout passes first (the stream holds the goal meanwhile)."""
        opts = self.opts
        t_end = src.t_start_s + src.duration_s
        if now < t_end or self.arrival is None:
            return False
        state = self.arrival.expire(now)
        if state == "not_arrived":
            r = self.arrival.result()
            self.status = "not_arrived"
            err = r.arrival_position_error_m
            self.message = (
                f"not arrived: {'n/a' if err is None else format(err, '.2f')} m from the goal "
                f"{opts.arrival.timeout_s:g} s after the planned arrival (arrival: within "
                f"{opts.arrival.radius_m:g} m and {opts.arrival.speed_m_s:g} m/s for "
                f"{opts.arrival.settle_s:g} s)"
            )
            return True
        if state != "arrived":
            return False
        if self.arrival.fly_through and now <= self.arrival.deadline_s():
            # passed through the goal at speed; the stream holds the goal: hand over only once
            # the vehicle has come back to rest there (a hand-over holds where it is)
            prev = self._prev
            if prev is None:
                return False
            far = math.dist(prev[1], opts.goal_position_ned_m) > opts.arrival.radius_m
            if far or math.hypot(*prev[2]) > opts.arrival.speed_m_s:
                return False
        # hold_s None: the "hold" phase goes on holding the goal
        return now >= t_end + (opts.hold_s if opts.hold_s is not None else 0.0)

    def _derate_to_achieved(self, src: TrajectorySource) -> None:
        """Before a replan: the vehicle did not follow the last plan, so plan the next one
        within the accelerations it achieved (measured from the velocity telemetry of the
        leg), at most REPLAN_DERATE_MAX of the last plan's: never the same plan again."""
        t0 = src.t_start_s
        rows = [(t, v) for t, _, v in self.samples if t >= t0]
        planned_peak = self._peak_horizontal_accel(src)
        factor = REPLAN_DERATE_MAX
        achieved = _peak_accel_from_velocity(rows)
        if achieved is not None and planned_peak is not None and planned_peak > 1e-6:
            factor = min(REPLAN_DERATE_MAX, max(REPLAN_DERATE_MIN, achieved / planned_peak))
        self.accel_factor *= factor
        log.warning(
            "replan within the achieved envelope: peak horizontal acceleration achieved %s, "
            "planned %s m/s^2: accelerations x%.2f (now x%.2f of the envelope)",
            "n/a" if achieved is None else f"{achieved:.2f}",
            "n/a" if planned_peak is None else f"{planned_peak:.2f}",
            factor,
            self.accel_factor,
        )

    def _peak_horizontal_accel(self, src: TrajectorySource) -> float | None:
        tt = np.linspace(0.0, src.duration_s, 200)
        a = src.sample_ned(tt)[2]
        if a.size == 0:
            return None
        return float(np.max(np.hypot(a[:, 0], a[:, 1])))

    def _hold_here(self, reason: Reason, status: str) -> None:
        """Stop the plan, hold where the vehicle is (the stream keeps running)."""
        cur = self.link.state()
        self.status = status
        self.message = f"watchdog held the vehicle: {status}"
        if self.streamer is not None:
            if cur.position_ned_m is not None and finite3(cur.position_ned_m):
                if reason is not Reason.TELEMETRY_LOST and self._decelerate(cur):
                    return
                hold = HoldSource(cur.position_ned_m, self._yaw_now(cur).yaw_rad)
                self.streamer.resume(hold)
            else:  # no (finite) position: keep holding the last setpoint sent
                self.streamer.freeze()
        if reason is Reason.TELEMETRY_LOST:
            self._watch_silence()

    def _decelerate(self, cur: VehicleState) -> bool:
        """A hold from speed: a planned stop within the envelope (to where the vehicle stops
        at the envelope's horizontal acceleration), streamed until it ends; never a position
        setpoint at the current position while moving fast. False when slow or unplannable."""
        p, v = cur.position_ned_m, cur.velocity_ned_m_s
        if p is None or v is None or not finite3(v):
            return False
        speed = math.hypot(*v)
        if speed <= HOLD_DECEL_SPEED_M_S:
            return False
        lim = self.planning_limits()
        a = lim.max_horizontal_accel_m_s2 or HOLD_DECEL_ACCEL_M_S2
        reach = speed / (2.0 * a)  # stopping distance / speed [s]
        stop = _vec(np.asarray(p) + np.asarray(v) * reach)
        if not self.opts.allow_below and self.ground_d is not None:  # never stop lower
            floor_d = self.ground_d - self.opts.min_altitude_m
            stop = (stop[0], stop[1], min(stop[2], max(p[2], floor_d)))
        sol = self._solve(p, v, stop, (0.0, 0.0, 0.0), False)
        if sol.status == "infeasible" or self._below_floor(sol, p[2]) is not None:
            log.warning("hold from %.1f m/s: no deceleration plan, holding in place", speed)
            return False
        assert self.streamer is not None
        src = TrajectorySource(sol.trajectory, self._now(), self._yaw_now(cur), self.opts.frame)
        self.streamer.resume(src)
        self.hold_decelerated = True
        log.warning("hold from %.1f m/s: decelerating over %.2f s", speed, src.duration_s)
        t_end = src.t_start_s + src.duration_s
        while self._now() < t_end:
            self._sleep(MONITOR_PERIOD_S)
            self._collect()
            self._check_engaged(self.link.state())
        return True

    def _watch_silence(self) -> None:
        """Telemetry stopped: keep holding and watching until it returns or the link is lost
        (the watchdog then raises the abort)."""
        wall_deadline = self.wall() + self.opts.limits.heartbeat_timeout_s + 0.5
        while self.wall() < wall_deadline:
            self._sleep(MONITOR_PERIOD_S)
            self._healthy_or_raise()
            h = self.link.health()
            d = decide(None, self.link.state(), h, self.replans, self.opts.limits)
            if d.action is Action.ABORT:
                raise _Abort(d.reason)
            if h.telemetry_age_s <= self.opts.limits.telemetry_timeout_s:
                return

    def hold_until_interrupted(self) -> None:
        while True:  # until Ctrl-C / SIGTERM
            self._sleep(MONITOR_PERIOD_S)
            self._collect()
            self._check_engaged(self.link.state())
            if self.streamer is not None and self.streamer.stalled:
                self.streamer.resume()  # the goal hold is the same point: nothing ran ahead

    def _source_at(self, t: float) -> TrajectorySource | None:
        found = None
        for t0, leg in self.legs:
            if t0 <= t:
                found = leg.source
        return found

    def hand_over(self) -> None:
        """Stop streaming deliberately. PX4: Hold while the stream still runs, then stop.

        Completes whatever happens: further signals are deferred (SignalGuard), a second
        KeyboardInterrupt or any error in a step is logged and the stream is still stopped."""
        guard = self.guard.deferred() if self.guard is not None else _no_guard()
        with guard:
            log.info("handing over")
            try:
                self._hand_over_steps()
            except KeyboardInterrupt:
                log.warning("interrupted again during the hand-over: stopping the stream now")
            except Exception as exc:
                log.error("hand-over after the flight failed: %s", exc)
            finally:
                self.stop_stream()

    def _hand_over_steps(self) -> None:
        link = self.link
        st = link.state()
        streaming = self.streamer is not None and self.streamer.running
        if self.streamer is not None and streaming:
            last = self.streamer.last_setpoint
            pos = last.position_ned_m if last and last.position_ned_m else st.position_ned_m
            if finite3(pos):
                assert pos is not None
                self.streamer.resume(HoldSource(pos, last.yaw_rad if last else None))
        if self.engaged and st.in_guided_mode and link.kind is AutopilotKind.PX4:
            link.set_mode(FlightMode.HOLD, self.opts.command_timeout_s)
        elif streaming:
            self._sleep(0.1)  # ArduPilot: the last (position-only, zero velocity) target holds

    def stop_stream(self) -> None:
        try:
            if self.streamer is not None:
                self.streamer.stop()
        finally:
            try:
                self.link.stop_setpoints()
            except Exception as exc:
                log.error("stopping the backend's setpoints failed: %s", exc)

    # ------------------------------------------------------------------ summary
    def result(self) -> FlightResult:
        summary = strict_json_value(self._summary())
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

    def limits_summary(self) -> dict[str, dict[str, Any]]:
        """Each planning limit with its source (strict JSON, null for unknown), the floor and
        the reach. Before engage (no envelope read) the flags' limits alone."""
        opts = self.opts
        src = opts.limit_sources
        res = self.resolved
        if res is None:
            res = combine_limits(
                profile=profile_limits(opts.profile) if opts.profile is not None else None,
                flags=self._flag_limits(),
                flag_sources=src,
                profile_source=(
                    f"profile {opts.profile.source}" if opts.profile is not None else "profile"
                ),
            )
        out: dict[str, dict[str, Any]] = dict(res.to_json())
        if self.accel_factor < 1.0:
            lim = self.planning_limits()
            for name in ("max_horizontal_accel_m_s2", "max_up_accel_m_s2",
                         "max_down_accel_m_s2", "max_tilt_deg"):  # fmt: skip
                if out[name]["value"] is not None:
                    out[name]["replanned_value"] = getattr(lim, name)
        out["min_altitude_m"] = {
            "value": None if opts.allow_below else opts.min_altitude_m,
            "source": src.get("min_altitude_m", "--allow-below" if opts.allow_below else "default"),
        }
        out["max_distance_m"] = {
            "value": opts.max_distance_m,
            "source": src.get("max_distance_m", "default"),
        }
        return out

    def _summary(self) -> dict[str, Any]:
        stats = self.streamer.stats() if self.streamer is not None else None
        first = self.legs[0][1] if self.legs else None
        last = self.legs[-1][1] if self.legs else None
        s: dict[str, Any] = {
            "status": self.status,
            "planned_duration_s": float(first.solution.duration_s) if first else None,
            "actual_duration_s": None,
            "cost": float(first.solution.cost) if first else None,
            "final_position_error_m": None,
            "final_velocity_error_m_s": None,
            "max_tracking_error_m": self.track.max if self.track.n else None,
            "rms_tracking_error_m": self.track.rms,
            "setpoint_interval_s": stats.as_dict()
            if stats
            else {"p50": None, "p99": None, "max": None},
            "overruns": stats.overruns if stats else 0,
            "replans": self.replans,
            # The stream counts the stalls it noticed first; the monitor may notice one first
            # (and freeze the stream itself): every stall in flight leads to one recovery.
            "stalls": max(
                self.streamer.stalls if self.streamer is not None else 0, self.stall_recoveries
            ),
            "telemetry_rejected": int(getattr(self.link, "telemetry_rejected", 0)),
            "limits": self.limits_summary(),
            "arrival_position_error_m": None,
            "settle_time_s": None,
            "lead_s": self.lead_s if self.legs else None,
            "lead_source": self.lead_source if self.legs else None,
        }
        if self.arrival is not None and self.legs:
            r = self.arrival.result()
            s["arrival_position_error_m"] = r.arrival_position_error_m
            s["settle_time_s"] = r.settle_time_s
            if r.arrived_at_s is not None:
                s["actual_duration_s"] = float(r.arrived_at_s - self.legs[0][0])
        if self.disarmed_after_failure:
            s["disarmed_after_failure"] = True
        if first is not None and last is not None:
            t_begin = self.legs[0][0]
            t_end = last.source.t_start_s + last.source.duration_s
            cap = self._end_capture
            if cap is not None and cap[0] == t_end:
                goal_p = np.array(last.source.goal_position_ned_m)
                goal_v = np.array(last.source.goal_velocity_ned_m_s)
                s["final_position_error_m"] = float(np.linalg.norm(np.array(cap[1]) - goal_p))
                s["final_velocity_error_m_s"] = float(np.linalg.norm(np.array(cap[2]) - goal_v))
            if s["actual_duration_s"] is not None:
                pass  # arrived (settled)
            elif self._arrived_t is not None:
                s["actual_duration_s"] = float(self._arrived_t - t_begin)
            elif self._closest is not None and cap is not None:
                s["actual_duration_s"] = float(self._closest[1] - t_begin)
        return s


def _peak_accel_from_velocity(
    rows: list[tuple[float, Vec3]], window_s: float = 0.2
) -> float | None:
    """Peak horizontal acceleration [m/s^2] from (t, v) telemetry: velocity differences over
    ``window_s`` (smooths telemetry noise); None with less than one window of samples."""
    if len(rows) < 3:
        return None
    t = np.array([r[0] for r in rows])
    v = np.array([r[1][:2] for r in rows], dtype=np.float64)
    j = np.searchsorted(t, t + window_s)
    ok = j < len(t)
    if not np.any(ok):
        return None
    i = np.nonzero(ok)[0]
    dt = t[j[ok]] - t[i]
    good = dt > 0
    if not np.any(good):
        return None
    dv = v[j[ok]][good] - v[i][good]
    return float(np.max(np.hypot(dv[:, 0], dv[:, 1]) / dt[good]))


class _Hold(Exception):
    """The watchdog stopped the plan: hold where the vehicle is, then hand over."""

    def __init__(self, reason: Reason, status: str) -> None:
        super().__init__(status)
        self.reason = reason
        self.status = status


class _Preflight(Exception):
    """The flight is refused before anything was commanded (status, message)."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


_ABORT_MESSAGES = {
    Reason.PILOT_TAKEOVER: "the mode was changed by someone else: streaming stopped",
    Reason.LINK_LOST: "autopilot link lost (no HEARTBEAT): streaming stopped",
    Reason.DISARMED: "the vehicle was disarmed: streaming stopped",
}


def fly(
    link: AutopilotLink,
    opts: FlyOptions,
    *,
    vehicle: Any = None,
    on_phase: Callable[[str], None] | None = None,
    guard: SignalGuard | None = None,
) -> FlightResult:
    """Fly ``opts`` on ``link`` (connected here, not closed). Raises
    :class:`~mavtraj.errors.EngagementError` / :class:`~mavtraj.errors.LinkError` when the
    flight cannot start (after disarming a vehicle mavtraj armed on the ground) and
    :class:`~mavtraj.errors.InvalidInputError` for a goal or plan refused before anything was
    commanded; once streaming, outcomes are reported in the result's status."""
    flight = _Flight(link, opts)
    flight.guard = guard
    if vehicle is None:
        vehicle = opts.vehicle
    if vehicle is None and opts.profile is not None:
        vehicle = opts.profile.vehicle("enu" if opts.frame == "enu" else "ned")
    flight.vehicle = vehicle if vehicle is not None else load_vehicle_ned_or_enu(None, opts.frame)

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
            flight.hold_until_interrupted()
        phase("handover")
        flight.hand_over()
    except _Preflight as pf:
        flight.stop_stream()
        flight.status, flight.message = pf.status, pf.message
    except _Abort as ab:
        flight.status = ab.status
        if ab.hand_over:
            log.error("%s: handing over", flight.message or ab.status)
            flight.hand_over()
        else:
            flight.stop_stream()  # at once, and command nothing: a pilot or a dead link owns it
            flight.message = _ABORT_MESSAGES.get(ab.reason, f"flight aborted: {ab.reason.value}")
        if ab.reason is not Reason.LINK_LOST:
            flight.disarm_if_ours_on_ground()  # e.g. the RC switch reverted the mode pre-climb
        log.error("%s", flight.message)
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        flight.status = _SIGNAL_STATUS.get(signum, "interrupted")
        flight.message = (
            f"{signal.Signals(signum).name}: handed over and stopped streaming"
            if flight.engaged
            else f"{signal.Signals(signum).name}: stopped before engaging"
        )
        if flight.engaged:
            flight.hand_over()
        else:
            flight.stop_stream()
        flight.disarm_if_ours_on_ground()
    except BaseException:
        if flight.engaged:
            flight.hand_over()
        else:
            flight.stop_stream()
        flight.disarm_if_ours_on_ground()
        raise
    return flight.result()

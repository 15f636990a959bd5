"""The replay: one streaming pass over a log's state timeline, segments and analyses.

``replay_file(path, options)`` returns a JSON-ready dict (strict JSON: None, never NaN).
Everything is accumulated while the reader streams; per-segment sample buffers are bounded
(:class:`~mavtraj.replay.analyses.Decimator`), so memory does not grow with log length.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavtraj.config import VehicleProfile, load_vehicle
from mavtraj.errors import ConfigError, InvalidInputError, MavtrajError
from mavtraj.fly import MONITOR_PERIOD_S
from mavtraj.replay.analyses import Decimator, DragFit, Quantiles, body_z_ned
from mavtraj.replay.csv_reader import CsvReader
from mavtraj.replay.dataflash_reader import DataflashReader
from mavtraj.replay.detect import detect_format
from mavtraj.replay.tlog_reader import TlogReader
from mavtraj.replay.types import LogReader, Setpoint, StateSample
from mavtraj.replay.ulog_reader import UlogReader
from mavtraj.replay.watchdog_adapter import WatchdogInput, replay_decide
from mavtraj.solver import BoundaryState, Solution, Trajectory, solve
from mavtraj.watchdog import Action, WatchdogLimits

__all__ = ["DEFAULT_PROFILE", "ReplayOptions", "open_reader", "replay_file"]

log = logging.getLogger(__name__)

DEFAULT_PROFILE = (
    Path(__file__).resolve().parents[3] / "configs" / "vehicles" / "dji_phantom4pro.toml"
)
SETPOINT_TIMEOUT_S = 1.0  # a setpoint older than this is not a reference any more
GAP_WARN_S = 2.0  # telemetry gaps longer than this are reported
DERIV_MIN_DT_S = 0.1  # velocity differences over at least this long (noise)
DERIV_MAX_DT_S = 1.0  # ... and at most this long for the drag fit
EFFORT_MAX_DT_S = 5.0  # ... and for the flown effort (the mean acceleration over a short gap)
MIN_EFFORT_COVERAGE = 0.9  # the flown effort is reported where it covers this much
MIN_WHATIF_S = 1.0
REPLAN_SETTLE_S = 1.0  # against recorded setpoints: how long a replan may take to show
MAX_EVENTS = 50
_READERS: dict[str, Callable[[Path], LogReader]] = {
    "tlog": TlogReader,
    "ulog": UlogReader,
    "dataflash": DataflashReader,
    "csv": CsvReader,
}


@dataclass(frozen=True)
class ReplayOptions:
    profile: VehicleProfile | None = None  # None: the shipped DJI Phantom 4 Pro profile
    mode: str | None = None  # analyse only segments of this mode (case-insensitive)
    window_s: tuple[float, float] | None = None  # only samples in [start, end] (log clock)
    list_only: bool = False  # segments without analyses
    limits: WatchdogLimits = field(default_factory=WatchdogLimits)
    plot_points: int = 5000

    def vehicle_profile(self) -> VehicleProfile:
        if self.profile is not None:
            return self.profile
        if not DEFAULT_PROFILE.is_file():  # an install without the repository's configs/
            raise ConfigError(
                f"the default vehicle profile {str(DEFAULT_PROFILE)!r} is not there: "
                "give --vehicle FILE.toml"
            )
        return load_vehicle(DEFAULT_PROFILE)


def open_reader(path: str | Path) -> LogReader:
    p = Path(path)
    fmt = detect_format(p)
    return _READERS[fmt](p)


def _f(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _v(x: tuple[float, float, float] | None) -> list[float | None] | None:
    return None if x is None else [_f(c) for c in x]


class _Watch:
    """Steps the live watchdog over one segment at the live cadence, against a reference."""

    def __init__(self, limits: WatchdogLimits, as_if_guided: bool, reference: str) -> None:
        self.limits = limits
        self.as_if_guided = as_if_guided
        self.reference = reference
        self.replans = 0
        self.counts: dict[str, int] = {}
        self.events: list[dict[str, Any]] = []
        self.stopped: dict[str, Any] | None = None
        self.next_tick: float | None = None
        self.ticks = 0
        self._last_key: tuple[str, str] | None = None
        self.engaged = False
        self.engaged_at: float | None = None
        self.handover: dict[str, Any] | None = None
        # live, a replan replaces the plan at once; against recorded setpoints the new plan
        # shows as the setpoints recorded after the replan: until one arrives, no deviation
        self.replanned_at: float | None = None

    def run_until(
        self,
        t_end: float,
        state: StateSample,
        expected: Callable[[float, StateSample], tuple[float, float, float] | None],
        replan: Callable[[float, StateSample], None] | None = None,
    ) -> None:
        """Grid ticks from the next tick up to ``t_end`` (exclusive), ``state`` the latest."""
        if self.next_tick is None:
            self.next_tick = state.t_s
        while self.next_tick < t_end and self.stopped is None:
            t = self.next_tick
            self.next_tick = t + MONITOR_PERIOD_S
            self._tick(t, state, expected, replan)

    def on_sample(
        self,
        state: StateSample,
        expected: Callable[[float, StateSample], tuple[float, float, float] | None],
        replan: Callable[[float, StateSample], None] | None = None,
    ) -> None:
        """One evaluation as each sample arrives. Live, the 20 Hz tick may or may not fall
        between a deviating sample and the companion's own replan that the recording then
        shows; evaluating every sample makes the replay see what the live tick could see."""
        if self.next_tick is None:
            self.next_tick = state.t_s + MONITOR_PERIOD_S
        if self.stopped is None:
            self._tick(state.t_s, state, expected, replan)

    def _tick(
        self,
        t: float,
        state: StateSample,
        expected: Callable[[float, StateSample], tuple[float, float, float] | None],
        replan: Callable[[float, StateSample], None] | None,
    ) -> None:
        if not self.engaged:
            # live, the watchdog runs once the companion has engaged (armed): so here
            if state.armed is False:
                return
            self.engaged = True
            self.engaged_at = t
        d = replay_decide(
            WatchdogInput(t, state, expected(t, state), self.replans, self.as_if_guided),
            self.limits,
        )
        self.ticks += 1
        key = (d.action.value, d.reason.value)
        self.counts[f"{key[0]}:{key[1]}"] = self.counts.get(f"{key[0]}:{key[1]}", 0) + 1
        if d.action is Action.CONTINUE:
            self._last_key = key
            return
        if len(self.events) < MAX_EVENTS and key != self._last_key:
            self.events.append(
                {"t_s": t, "action": key[0], "reason": key[1], "deviation_m": _f(d.deviation_m)}
            )
        self._last_key = key
        if d.action is Action.REPLAN:
            self.replans += 1
            self.replanned_at = t
            if replan is not None:
                replan(t, state)
        else:  # HOLD or ABORT: the live flight would end here
            self.stopped = {"t_s": t, "action": key[0], "reason": key[1]}

    def boundary(self, t: float, nxt: StateSample) -> None:
        """The mode left GUIDED/OFFBOARD: live, the next watchdog tick sees the new mode.

        A change the log shows as commanded (a GCS/companion DO_SET_MODE, ArduPilot's
        ModeReason GCS_COMMAND) is a hand-over, not a takeover: the flight ended there.
        """
        if self.stopped is not None or not self.engaged:
            return
        if nxt.mode_commanded:
            self.handover = {"t_s": t, "to_mode": nxt.mode}
            return
        d = replay_decide(WatchdogInput(t, nxt, None, self.replans, False), self.limits)
        self.ticks += 1
        key = (d.action.value, d.reason.value)
        self.counts[f"{key[0]}:{key[1]}"] = self.counts.get(f"{key[0]}:{key[1]}", 0) + 1
        if d.action is not Action.CONTINUE:
            ev = {"t_s": t, "action": key[0], "reason": key[1], "deviation_m": None}
            if nxt.mode_commanded is None:
                ev["note"] = "the log does not say whether this mode change was commanded"
            if len(self.events) < MAX_EVENTS:
                self.events.append(ev)
            self.stopped = {"t_s": t, "action": key[0], "reason": key[1], "to_mode": nxt.mode}

    def summary(self) -> dict[str, Any]:
        return {
            "handover": self.handover,
            "reference": self.reference,
            "as_if_guided": self.as_if_guided,
            "ticks": self.ticks,
            "engaged_at_s": self.engaged_at,
            "period_s": MONITOR_PERIOD_S,  # plus one evaluation at each state sample
            "replans": self.replans,
            "decisions": dict(sorted(self.counts.items())),
            "events": self.events,
            "stopped": self.stopped,
            "outcome": (
                "not engaged (disarmed throughout)"
                if not self.engaged
                else "completed"
                if self.stopped is None
                else self.stopped["action"]
            ),
        }


class _Segment:
    def __init__(self, s: StateSample, label: str, analyse: bool, opts: ReplayOptions) -> None:
        self.mode = label
        self.first = s
        self.last = s
        self.n = 0
        self.analyse = analyse
        self.guided = s.guided
        self.distance = 0.0
        self.max_speed = 0.0
        self.effort = 0.0
        self.effort_time = 0.0
        self.track_pos = Quantiles()
        self.track_vel = Quantiles()
        self.setpoint_samples = 0
        self.buffer = Decimator(4096)
        self.watch: _Watch | None = None
        self.opts = opts

    def json(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "start_s": self.first.t_s,
            "end_s": self.last.t_s,
            "duration_s": self.last.t_s - self.first.t_s,
            "state_samples": self.n,
            "guided": self.guided,
            "armed": self.last.armed,
        }


class _Replay:
    def __init__(self, reader: LogReader, opts: ReplayOptions, profile: VehicleProfile) -> None:
        self.r = reader
        self.opts = opts
        self.prof = profile
        self.m = profile.mass_kg
        self.kd = profile.drag_kg_s
        self.ci = profile.time_weight
        self.g = profile.gravity_m_s2
        self.warn = reader.warnings
        self.segments: list[dict[str, Any]] = []
        self.all_segments = 0
        self.seg: _Segment | None = None
        self.sp: Setpoint | None = None
        self.sp_hist: deque[Setpoint] = deque(maxlen=256)  # recent setpoints (bounded)
        self.setpoints = 0
        self.states = 0
        self.first_t: float | None = None
        self.last: StateSample | None = None
        self.anchor: StateSample | None = None
        self.drag = DragFit(self.g)
        self.plot = Decimator(opts.plot_points)
        self.markers: list[tuple[float, str]] = []
        self.track_all = Quantiles()

    # -------------------------------------------------------------- streaming
    def feed_setpoint(self, sp: Setpoint) -> None:
        if self.sp is not None and sp.t_s < self.sp.t_s:
            self.warn.add("sp-order", "setpoints out of time order were ignored")
            return
        self.sp = sp
        self.sp_hist.append(sp)
        self.setpoints += 1

    def _ref(self, t: float) -> Setpoint | None:
        """The setpoint in force at ``t`` (the latest recorded at or before it), if fresh."""
        sp = None
        for cand in reversed(self.sp_hist):
            if cand.t_s <= t:
                sp = cand
                break
        if sp is None or t - sp.t_s > SETPOINT_TIMEOUT_S:
            return None
        return sp

    def feed_state(self, s: StateSample) -> None:
        p, v = s.position_ned_m, s.velocity_ned_m_s
        if not all(math.isfinite(c) for c in (*p, *v)) or not math.isfinite(s.t_s):
            self.warn.add("nonfinite", "state samples with NaN/inf position or velocity skipped")
            return
        last = self.last
        if last is not None:
            if s.t_s <= last.t_s:
                self.warn.add(
                    "order",
                    f"state samples out of time order or repeated were skipped (first at "
                    f"t = {s.t_s:.3f} s after {last.t_s:.3f} s)",
                )
                return
            if s.t_s - last.t_s > GAP_WARN_S:
                self.warn.add(
                    "gap",
                    f"telemetry gap of {s.t_s - last.t_s:.1f} s at t = {last.t_s:.1f} s",
                )
        w = self.opts.window_s
        if w is not None and not (w[0] <= s.t_s <= w[1]):
            return
        self.states += 1
        if self.first_t is None:
            self.first_t = s.t_s
        seg = self.seg
        if seg is None or s.mode != seg.mode:
            if seg is not None:
                # the watchdog runs on to the new sample's arrival with the old state
                self._close(seg, s.t_s, s)
            analyse = not self.opts.list_only and (
                self.opts.mode is None or s.mode.upper() == self.opts.mode.upper()
            )
            seg = self.seg = _Segment(s, s.mode, analyse, self.opts)
            self.all_segments += 1
            self.anchor = None
            if analyse:
                seg.watch = (
                    _Watch(self.opts.limits, not s.guided, "recorded setpoints")
                    if self._ref(s.t_s) is not None or self.r_has_setpoints()
                    else None
                )
        seg.n += 1
        if last is not None and seg.n > 1:
            seg.distance += math.dist(p, seg.last.position_ned_m)
        speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        seg.max_speed = max(seg.max_speed, speed)
        err = math.nan
        if seg.analyse:
            ref = self._ref(s.t_s)
            if ref is not None:
                seg.setpoint_samples += 1
                if ref.position_ned_m is not None:
                    err = math.dist(p, ref.position_ned_m)
                    seg.track_pos.add(err)
                    self.track_all.add(err)
                if ref.velocity_ned_m_s is not None:
                    seg.track_vel.add(math.dist(v, ref.velocity_ned_m_s))
            if seg.watch is not None:
                if seg.n > 1:
                    seg.watch.run_until(s.t_s, seg.last, self._expected_sp)
                seg.watch.on_sample(s, self._expected_sp)
            # for the own-plan watchdog at the segment's end (NaN = unknown)
            seg.buffer.add(
                (
                    s.t_s,
                    *p,
                    *v,
                    math.nan if s.armed is None else float(s.armed),
                    math.nan if s.heartbeat_t_s is None else s.heartbeat_t_s,
                    math.nan if s.host_t_s is None else s.host_t_s,
                )
            )
            self._derivatives(seg, s)
        seg.last = s
        self.last = s
        self.plot.add((s.t_s, *p, speed, err))

    def r_has_setpoints(self) -> bool:
        return self.setpoints > 0 or bool(getattr(self.r, "setpoint_source", None))

    def _expected_sp(self, t: float, st: StateSample) -> tuple[float, float, float] | None:
        # live, the state is compared with the plan at the state's own sample time
        ref = self._ref(st.t_s)
        if ref is None or ref.position_ned_m is None:
            return None
        w = self.seg.watch if self.seg is not None else None
        if w is not None and w.replanned_at is not None:
            # live, a replan restarts the plan from the measured state. Against recorded
            # setpoints, wait (at most REPLAN_SETTLE_S) for a setpoint recorded after the
            # replan that is back within the replan threshold: mavtraj's own new plan.
            settled = ref.t_s > w.replanned_at and (
                math.dist(ref.position_ned_m, st.position_ned_m) <= w.limits.replan_deviation_m
            )
            if not settled and t - w.replanned_at < REPLAN_SETTLE_S:
                return None
            w.replanned_at = None
        return ref.position_ned_m

    def _derivatives(self, seg: _Segment, s: StateSample) -> None:
        a0 = self.anchor
        t = s.autopilot_t_s if s.autopilot_t_s is not None else s.t_s
        if a0 is None:
            self.anchor = s
            return
        t0 = a0.autopilot_t_s if a0.autopilot_t_s is not None else a0.t_s
        dt = t - t0
        if dt < DERIV_MIN_DT_S:
            return
        self.anchor = s
        if dt > EFFORT_MAX_DT_S:
            return
        v0, v1 = a0.velocity_ned_m_s, s.velocity_ned_m_s
        a = ((v1[0] - v0[0]) / dt, (v1[1] - v0[1]) / dt, (v1[2] - v0[2]) / dt)
        vm = ((v1[0] + v0[0]) / 2, (v1[1] + v0[1]) / 2, (v1[2] + v0[2]) / 2)
        # flown effort: T = m (a - g) + kd v (NED, g = (0, 0, +g)); J = int 1/2 |T|^2 + C_I dt
        tx = self.m * a[0] + self.kd * vm[0]
        ty = self.m * a[1] + self.kd * vm[1]
        tz = self.m * (a[2] - self.g) + self.kd * vm[2]
        seg.effort += (0.5 * (tx * tx + ty * ty + tz * tz) + self.ci) * dt
        seg.effort_time += dt
        airborne = s.armed is not False and s.landed != "on_ground" and a0.landed != "on_ground"
        if dt <= DERIV_MAX_DT_S and airborne and s.roll_rad is not None and s.pitch_rad is not None:
            yaw = s.yaw_rad if s.yaw_rad is not None else 0.0
            self.drag.add(s.t_s, a, vm, body_z_ned(s.roll_rad, s.pitch_rad, yaw))

    # -------------------------------------------------------------- segment end
    def _close(self, seg: _Segment, t_next: float | None, nxt: StateSample | None = None) -> None:
        if not seg.analyse and not self.opts.list_only:
            return  # --segment MODE: other modes are counted in segments_total only
        out = seg.json()
        if seg.analyse:
            if seg.watch is not None and t_next is not None:
                seg.watch.run_until(t_next, seg.last, self._expected_sp)
            out["flown"] = {
                "distance_m": seg.distance,
                "max_speed_m_s": seg.max_speed,
                "effort": seg.effort if seg.effort_time > 0 else None,
                "effort_time_s": seg.effort_time,
            }
            out["tracking"] = self._tracking(seg)
            sol = self._what_if(seg, out)
            if seg.watch is None or seg.setpoint_samples == 0:
                # no recorded setpoint in this segment: mavtraj's own plan is the reference
                seg.watch = self._own_plan_watch(seg, sol, t_next)
            if t_next is not None and nxt is not None and seg.guided and not nxt.guided:
                seg.watch.boundary(t_next, nxt)
            out["watchdog"] = seg.watch.summary()
            for ev in seg.watch.events:
                self.markers.append((ev["t_s"], ev["action"]))
            out["watchdog"]["reference_note"] = (
                "recorded setpoints"
                if seg.watch.reference == "recorded setpoints"
                else "mavtraj's own free-time plan from the segment's start to its end state"
            )
        self.segments.append(out)

    def _tracking(self, seg: _Segment) -> dict[str, Any]:
        if seg.track_pos.n == 0 and seg.track_vel.n == 0:
            return {
                "available": False,
                "reason": "no recorded setpoints in this segment"
                if not self.r_has_setpoints()
                else "no setpoint within 1 s of the samples of this segment",
            }
        return {
            "available": True,
            "setpoint_source": self.sp.source if self.sp is not None else None,
            "position_error_m": seg.track_pos.summary(),
            "velocity_error_m_s": seg.track_vel.summary(),
        }

    def _what_if(self, seg: _Segment, out: dict[str, Any]) -> Solution | None:
        dur = seg.last.t_s - seg.first.t_s
        res: dict[str, Any] = {"available": False}
        out["what_if"] = res
        if dur < MIN_WHATIF_S or seg.n < 3:
            res["reason"] = f"segment too short ({dur:.2f} s, {seg.n} samples)"
            return None
        a = BoundaryState(seg.first.position_ned_m, seg.first.velocity_ned_m_s)
        b = BoundaryState(seg.last.position_ned_m, seg.last.velocity_ned_m_s)
        veh = self.prof.vehicle("ned")
        try:
            free = solve(
                a,
                b,
                veh,
                max_speed_m_s=self.prof.max_speed_m_s,
                max_thrust_n=self.prof.max_thrust_n,
                max_tilt_deg=self.prof.max_tilt_deg,
            )
            fixed = solve(a, b, veh, dur)
        except (InvalidInputError, ValueError, ArithmeticError) as exc:
            res["reason"] = f"the solver refused the segment: {exc}"
            return None
        coverage = seg.effort_time / dur
        # the effort integral covers the intervals with velocity differences (0.1-5 s); where
        # that is most of the segment it is scaled to the whole, else it is not claimed
        flown = seg.effort * dur / seg.effort_time if coverage >= MIN_EFFORT_COVERAGE else None
        res.update(
            effort_coverage=coverage,
            available=True,
            vehicle=self.prof.name,
            start={"position_ned_m": _v(a.position_m), "velocity_ned_m_s": _v(a.velocity_m_s)},
            end={"position_ned_m": _v(b.position_m), "velocity_ned_m_s": _v(b.velocity_m_s)},
            flown_duration_s=dur,
            flown_effort=_f(flown),
            optimum_status=free.status,
            optimum_message=free.message,
            optimum_duration_s=_f(free.duration_s) if free.ok else None,
            optimum_effort=_f(free.cost) if free.ok else None,
            same_duration_effort=_f(fixed.cost) if fixed.ok else None,
            excess_effort_same_duration=(
                _f(flown - fixed.cost) if flown is not None and fixed.ok else None
            ),
            effort_ratio_flown_to_same_duration=(
                _f(flown / fixed.cost)
                if flown is not None and fixed.ok and fixed.cost > 0
                else None
            ),
        )
        return free if free.ok else None

    def _own_plan_watch(self, seg: _Segment, sol: Solution | None, t_next: float | None) -> _Watch:
        w = _Watch(self.opts.limits, not seg.guided, "mavtraj plan")
        if sol is None or sol.trajectory is None:
            w.reference = "none (no plan for this segment)"
        plan: dict[str, Any] = {
            "traj": sol.trajectory if sol is not None else None,
            "t0": seg.first.t_s,
        }
        goal = BoundaryState(seg.last.position_ned_m, seg.last.velocity_ned_m_s)
        veh = self.prof.vehicle("ned")

        def expected(t: float, _st: StateSample) -> tuple[float, float, float] | None:
            tr: Trajectory | None = plan["traj"]
            if tr is None:
                return None
            dt = t - plan["t0"]
            if dt > tr.duration_s:
                return None
            pos = tr.sample(np.array([max(0.0, dt)])).position[0]
            return (float(pos[0]), float(pos[1]), float(pos[2]))

        def replan(t: float, st: StateSample) -> None:
            try:
                new = solve(BoundaryState(st.position_ned_m, st.velocity_ned_m_s), goal, veh)
            except MavtrajError:
                return
            if new.ok and new.trajectory is not None:
                plan["traj"], plan["t0"] = new.trajectory, t

        rows = seg.buffer.rows
        if seg.buffer.stride > 1:
            self.warn.add(
                "decimated",
                "long segments: the own-plan watchdog ran on a thinned copy of the samples",
            )
        prev: StateSample | None = None

        def opt(x: float) -> float | None:
            return None if math.isnan(x) else x

        for row in rows:
            armed = opt(row[7])
            st = StateSample(
                row[0],
                (row[1], row[2], row[3]),
                (row[4], row[5], row[6]),
                seg.last.yaw_rad,
                None,
                None,
                seg.mode,
                seg.guided,
                None if armed is None else armed != 0.0,
                seg.last.landed,
                opt(row[8]),
                None,
                opt(row[9]),
            )
            if prev is not None:
                w.run_until(st.t_s, prev, expected, replan)
            w.on_sample(st, expected, replan)
            prev = st
        if prev is not None and t_next is not None:
            w.run_until(t_next, prev, expected, replan)
        return w

    def finish(self) -> None:
        if self.seg is not None:
            self._close(self.seg, None)
            self.seg = None


def replay_file(
    path: str | Path,
    options: ReplayOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Replay one log; :class:`LogFormatError` / :class:`MavtrajError` for unreadable input."""
    opts = options or ReplayOptions()
    profile = opts.vehicle_profile()
    t_start = time.perf_counter()
    reader = open_reader(path)
    rp = _Replay(reader, opts, profile)
    k = 0
    try:
        for ev in reader.events():
            if isinstance(ev, StateSample):
                rp.feed_state(ev)
            else:
                rp.feed_setpoint(ev)
            k += 1
            if progress is not None and k % 4096 == 0:
                progress(reader.bytes_done, reader.bytes_total)
    except MavtrajError:
        raise  # the file is not a log (e.g. a CSV without its columns): a clear error
    except Exception as exc:  # untrusted bytes: a reader giving up part-way keeps what it read
        log.debug("reader stopped", exc_info=True)
        reader.warnings.add(
            "reader-stopped",
            f"reading stopped early at byte {reader.bytes_done} of {reader.bytes_total}: "
            f"{type(exc).__name__}: {exc}",
        )
    rp.finish()
    if progress is not None:
        progress(reader.bytes_total, reader.bytes_total)
    if rp.states == 0:
        reader.warnings.add("no-states", "no usable state samples: nothing to analyse")
    duration = (rp.last.t_s - rp.first_t) if rp.last is not None and rp.first_t is not None else 0.0
    result: dict[str, Any] = {
        "file": str(path),
        "format": reader.format,
        "time_base": reader.time_base,
        "frame": "local NED (x north, y east, z down) [m, m/s]",
        "duration_s": duration,
        # the whole recording, where the reader knows it (tlog: first to last frame)
        "recording_span_s": getattr(reader, "span_s", None) or duration,
        "start_s": rp.first_t,
        "state_samples": rp.states,
        "setpoint_samples": rp.setpoints,
        "setpoint_source": getattr(reader, "setpoint_source", None) or None,
        "position_source": getattr(reader, "position_source", None),
        "vehicle_profile": profile.name,
        "segments": rp.segments,
        "segments_total": rp.all_segments,
        "warnings": reader.warnings.as_list(),
    }
    if not opts.list_only:
        result["tracking"] = rp.track_all.summary() if rp.track_all.n else None
        result["drag"] = rp.drag.result(profile.mass_kg) if rp.states else None
        if result["drag"] is not None and not rp.drag.samples:
            result["drag"]["reason"] = (
                "the log has no attitude (or no airborne samples): the thrust direction is "
                "unknown, so drag is not identifiable"
            )
    result["replay_time_s"] = time.perf_counter() - t_start
    clean: dict[str, Any] = sanitize(result)
    # for --plot only (NaN = no setpoint); never in the JSON (output.to_json drops "_" keys)
    clean["_plot"] = {"rows": rp.plot.rows, "markers": rp.markers}
    return clean


def sanitize(x: Any) -> Any:
    """Strict-JSON values: NaN/inf -> None, tuples -> lists, numpy scalars -> Python."""
    if isinstance(x, dict):
        return {k: sanitize(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [sanitize(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x

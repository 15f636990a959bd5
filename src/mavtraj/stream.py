"""Fixed-rate setpoint streamer, deadline-scheduled on an injected clock.

Setpoint k is due at ``t0 + k · period``; the source is sampled at the *actual* send time;
a send that happens a full period or more after its deadline counts as an overrun and the
schedule skips to the next deadline still ahead (no burst of catch-up sends). The stream can
run in the calling thread (:meth:`Streamer.run_for`, :meth:`Streamer.step`) or in its own
thread (:meth:`Streamer.start_thread`) so that it never lapses while a command blocks.

A gap longer than ``stall_hold_s`` between two sends (the process was stopped, the machine
stalled) freezes the stream: it holds the last position sent instead of jumping ahead in
the plan, until the owner has looked at the vehicle again and calls :meth:`Streamer.resume`.
Memory is flat: the interval statistics keep the last :data:`INTERVAL_WINDOW` intervals.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mavtraj.clock import Clock
from mavtraj.errors import InvalidInputError, LinkError
from mavtraj.setpoints import HoldSource, Setpoint, SetpointSource

__all__ = [
    "INTERVAL_WINDOW",
    "MAX_CONSECUTIVE_SEND_ERRORS",
    "MAX_RATE_HZ",
    "MIN_RATE_HZ",
    "IntervalStats",
    "SetpointSink",
    "Streamer",
    "validate_rate_hz",
]

log = logging.getLogger(__name__)


class _Stopped(Exception):
    """stop() was called while the stream waited for a deadline."""


MIN_RATE_HZ = 10.0
MAX_RATE_HZ = 100.0
DEFAULT_RATE_HZ = 50.0
INTERVAL_WINDOW = 65536  # intervals kept for the percentiles (~22 min at 50 Hz)
MAX_CONSECUTIVE_SEND_ERRORS = 10  # then the stream stops with the error (0.2 s at 50 Hz)


def validate_rate_hz(rate_hz: float) -> float:
    """The stream rate, checked against [10, 100] Hz (PX4 needs > 2 Hz; more buys nothing)."""
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz)):
        raise InvalidInputError(f"rate_hz must be a finite number, got {rate_hz!r}")
    if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
        raise InvalidInputError(
            f"rate_hz must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz, got {rate_hz:g}"
        )
    return float(rate_hz)


class SetpointSink(Protocol):
    def send_setpoint(self, sp: Setpoint) -> None: ...


@dataclass(frozen=True, slots=True)
class IntervalStats:
    """Send-interval statistics [s] (on the stream clock) and counts."""

    count: int
    overruns: int
    p50_s: float
    p99_s: float
    max_s: float

    def as_dict(self) -> dict[str, float]:
        return {"p50": self.p50_s, "p99": self.p99_s, "max": self.max_s}


class Streamer:
    """Sends ``source.at(now)`` to ``sink`` every ``1/rate_hz`` seconds of ``clock`` time.

    ``stall_hold_s`` (seconds of ``wall``, real time, None: off): after a gap this long
    between sends (the process was stopped: a real-time event, whatever the stream clock
    does) the stream holds the last position sent until :meth:`resume`.
    """

    def __init__(
        self,
        sink: SetpointSink,
        source: SetpointSource,
        clock: Clock,
        rate_hz: float = DEFAULT_RATE_HZ,
        stall_hold_s: float | None = None,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        if stall_hold_s is not None and not (math.isfinite(stall_hold_s) and stall_hold_s > 0):
            raise InvalidInputError(f"stall_hold_s must be > 0, got {stall_hold_s!r}")
        self.stall_hold_s = stall_hold_s
        self._wall = wall
        self._last_send_wall: float | None = None
        self.rate_hz = validate_rate_hz(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self._sink = sink
        self._source = source
        self._clock = clock
        self._lock = threading.Lock()
        self._t0: float | None = None
        self._k = 0
        self._last_send: float | None = None
        self._intervals: deque[float] = deque(maxlen=INTERVAL_WINDOW)
        self._max_interval = -math.inf
        self._overruns = 0
        self._stalled = False
        self._stall_source: SetpointSource = source
        self._stalls = 0
        self._send_errors = 0
        self._consecutive_send_errors = 0
        self._count = 0
        self._last_setpoint: Setpoint | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self.on_send: Callable[[float, Setpoint], None] | None = None

    # --- source switching (thread-safe) ---
    @property
    def source(self) -> SetpointSource:
        with self._lock:
            return self._source

    @source.setter
    def source(self, src: SetpointSource) -> None:
        with self._lock:
            self._source = src

    @property
    def last_setpoint(self) -> Setpoint | None:
        with self._lock:
            return self._last_setpoint

    @property
    def count(self) -> int:
        with self._lock:
            return self._count

    @property
    def started_at_s(self) -> float | None:
        return self._t0

    @property
    def stalled(self) -> bool:
        """True while the stream holds after a stall (until :meth:`resume`)."""
        with self._lock:
            return self._stalled

    @property
    def stalls(self) -> int:
        with self._lock:
            return self._stalls

    @property
    def send_errors(self) -> int:
        with self._lock:
            return self._send_errors

    def freeze(self) -> None:
        """Hold the last position sent (as after a stall) until :meth:`resume`."""
        with self._lock:
            last = self._last_setpoint
            if self._stalled or last is None or last.position_ned_m is None:
                return
            self._stalled = True
            self._stall_source = HoldSource(last.position_ned_m, last.yaw_rad)

    def resume(self, source: SetpointSource | None = None) -> None:
        """End a stall hold, optionally with a new source (e.g. a plan from the new state)."""
        with self._lock:
            if source is not None:
                self._source = source
            self._stalled = False

    # --- the loop ---
    def step(self) -> Setpoint:
        """Wait for the next deadline, sample the source at the send time, send."""
        if self._t0 is None:
            self._t0 = self._clock.now()
            self._k = 0
        due = self._t0 + self._k * self.period_s
        # Wait in slices of at most one period so that stop() is honoured within a period
        # even if the clock stalls or jumps (an autopilot reboot restarts its time base).
        while True:
            now = self._clock.now()
            if now >= due:
                break
            if self._stop.is_set():
                raise _Stopped
            self._clock.sleep_until(min(due, now + self.period_s))
        t = self._clock.now()
        late = t - due
        if late >= self.period_s:
            missed = math.floor(late / self.period_s)
            with self._lock:
                self._overruns += 1
            self._k += missed
            log.debug("setpoint %d overran its deadline by %.1f ms", self._k, late * 1e3)
        self._k += 1
        wall_now = self._wall()
        with self._lock:
            gap = None if self._last_send is None else t - self._last_send
            wall_gap = None if self._last_send_wall is None else wall_now - self._last_send_wall
            if (
                self.stall_hold_s is not None
                and wall_gap is not None
                and not wall_gap <= self.stall_hold_s
                and not self._stalled
                and self._last_setpoint is not None
                and self._last_setpoint.position_ned_m is not None
            ):
                # The process (or machine) stalled: the plan has run ahead of the vehicle.
                # Hold what was last sent until the owner has decided (resume()).
                self._stalled = True
                self._stalls += 1
                self._stall_source = HoldSource(
                    self._last_setpoint.position_ned_m, self._last_setpoint.yaw_rad
                )
                log.warning("setpoint stream stalled %.2f s: holding the last setpoint", wall_gap)
            src = self._stall_source if self._stalled else self._source
        sp = src.at(t)
        try:
            self._sink.send_setpoint(sp)
        except LinkError as exc:
            with self._lock:
                self._send_errors += 1
                self._consecutive_send_errors += 1
                n = self._consecutive_send_errors
            if n == 1:
                log.warning("setpoint not sent: %s", exc)
            if n >= MAX_CONSECUTIVE_SEND_ERRORS:
                raise
            return sp
        with self._lock:
            self._consecutive_send_errors = 0
            if gap is not None:
                self._intervals.append(gap)
                self._max_interval = max(self._max_interval, gap)
            self._last_send = t
            self._last_send_wall = wall_now
            self._count += 1
            self._last_setpoint = sp
        if self.on_send is not None:
            self.on_send(t, sp)
        return sp

    def run_for(self, duration_s: float) -> None:
        """Stream in the calling thread for ``duration_s`` of clock time."""
        t_end = self._clock.now() + duration_s
        while self.next_due_s() < t_end - 1e-9:
            self.step()

    def next_due_s(self) -> float:
        """Deadline of the next setpoint on the stream clock."""
        if self._t0 is None:
            return self._clock.now()
        return self._t0 + self._k * self.period_s

    def _loop(self) -> None:
        try:
            while not self._stop.is_set():
                self.step()
        except _Stopped:
            pass
        except BaseException as exc:  # reported by stop()/error, never lost
            self._error = exc
            log.error("setpoint stream stopped by an error: %s", exc)

    def start_thread(self) -> None:
        """Stream in a daemon thread until :meth:`stop`."""
        if self._thread is not None:
            raise RuntimeError("streamer already started")
        self._thread = threading.Thread(target=self._loop, name="mavtraj-stream", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def error(self) -> BaseException | None:
        return self._error

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the stream thread (idempotent); no setpoint is sent after this returns."""
        self._stop.set()
        th = self._thread
        if th is not None and th is not threading.current_thread():
            th.join(timeout_s)
            if th.is_alive():
                log.error("setpoint stream thread did not stop within %.1f s", timeout_s)

    def stats(self) -> IntervalStats:
        with self._lock:
            iv = np.asarray(self._intervals, dtype=np.float64)
            overruns, count, mx = self._overruns, self._count, self._max_interval
        if iv.size == 0:
            return IntervalStats(count, overruns, math.nan, math.nan, math.nan)
        return IntervalStats(
            count=count,
            overruns=overruns,
            p50_s=float(np.percentile(iv, 50)),
            p99_s=float(np.percentile(iv, 99)),
            max_s=float(mx),
        )

    def reset_stats(self) -> None:
        with self._lock:
            self._intervals.clear()
            self._max_interval = -math.inf
            self._overruns = 0
            self._last_send = None
            self._last_send_wall = None

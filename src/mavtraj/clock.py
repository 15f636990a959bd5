"""Clocks for deadline scheduling: one protocol, a wall clock, an autopilot-following clock, a
manual clock for tests.

Every clock counts seconds on its own time base. The streamer asks ``now()`` and
``sleep_until(t)`` only, so the same code runs on the wall clock, on the autopilot's clock
(when the autopilot simulation runs faster than real time) and on a simulated clock in tests.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Protocol, runtime_checkable

from mavtraj.errors import InvalidInputError

__all__ = ["AutopilotClock", "Clock", "ManualClock", "TimeSync", "WallClock"]

_MAX_SLEEP_CHUNK_S = 0.05  # re-read the autopilot clock at least this often [s, wall]


@runtime_checkable
class Clock(Protocol):
    """A monotonic time source that can sleep until a deadline on its own time base."""

    def now(self) -> float:
        """Current time [s] on this clock's time base (monotonic, never decreasing)."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Return once ``now() >= t_s`` (at once if that is already so)."""
        ...

    def stamp(self, autopilot_time_s: float | None, local_s: float) -> float:
        """Map a telemetry sample to this clock's time base.

        ``autopilot_time_s`` is the autopilot's own stamp (time_boot_ms / 1000) or None;
        ``local_s`` is :func:`time.monotonic` when the sample arrived.
        """
        ...


class WallClock:
    """The monotonic wall clock; sleeps to an absolute deadline (no accumulation).

    With a :class:`TimeSync` that has TIMESYNC round trips, telemetry is stamped with the
    autopilot's own sample time (time_boot_ms mapped to local time) instead of its arrival,
    so link latency does not show up as tracking error.
    """

    #: an autopilot stamp mapped further than this before its arrival is not believed [s]
    MAX_STAMP_AGE_S = 5.0

    def __init__(self, sync: TimeSync | None = None) -> None:
        self._sync = sync

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        while True:
            remaining = t_s - time.monotonic()
            if remaining <= 0.0:
                return
            time.sleep(remaining)

    def stamp(self, autopilot_time_s: float | None, local_s: float) -> float:
        if self._sync is not None and autopilot_time_s is not None:
            t = self._sync.local_time_of(autopilot_time_s)
            if t is not None and local_s - self.MAX_STAMP_AGE_S <= t <= local_s + 0.01:
                return t
        return local_s


class ManualClock:
    """A simulated clock for tests: ``sleep_until`` jumps time forward, nothing really waits.

    ``on_advance`` (optional) is called with the new time after each jump, so a test can
    step a simulated vehicle in lock-step with the streamer.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return self._t

    def advance(self, dt_s: float) -> None:
        """Move time forward by ``dt_s`` (>= 0) [s]."""
        if not dt_s >= 0.0:
            raise InvalidInputError(f"ManualClock.advance: dt_s must be >= 0, got {dt_s!r}")
        with self._lock:
            self._t += dt_s

    def sleep_until(self, t_s: float) -> None:
        with self._lock:
            if t_s > self._t:
                self._t = float(t_s)

    def stamp(self, autopilot_time_s: float | None, local_s: float) -> float:
        return local_s


class TimeSync:
    """Estimates the autopilot's clock from (autopilot stamp, local arrival time) pairs.

    Fits ``autopilot = offset + rate · local`` by least squares over a sliding window, so a
    simulated autopilot running K times faster than real time gives ``rate ≈ K``. A reboot
    (the autopilot's stamp jumps back) clears the history, but only once
    :data:`REBOOT_CONFIRM_SAMPLES` consecutive stamps agree on the new time base: one bogus
    stamp is dropped and counted (:attr:`rejected`), not believed. TIMESYNC round trips
    (:meth:`observe_roundtrip`) give the offset without the link's latency. Thread-safe: the
    link's receive thread calls :meth:`observe`, the streamer reads :meth:`estimate`.
    """

    REBOOT_CONFIRM_SAMPLES = 3
    STALL_GAP_S = 1.0  # a receive gap this long [s, local] restarts the fit ...
    RESYNC_S = 0.2  # ... after skipping this long [s, local] of the buffered burst
    _ROUNDTRIPS_KEPT = 16
    _MAX_RTT_S = 5.0

    def __init__(self, window_s: float = 3.0, refit_every: int = 5) -> None:
        if not window_s > 0.0:
            raise InvalidInputError(f"TimeSync: window_s must be > 0, got {window_s!r}")
        self._window_s = window_s
        self._refit_every = max(1, int(refit_every))
        self._samples: deque[tuple[float, float]] = deque()
        self._count = 0
        self._fit: tuple[float, float] | None = None  # (offset_s, rate)
        self._pending: list[tuple[float, float]] = []  # (local, autopilot) after a jump back
        self._roundtrips: deque[tuple[float, float]] = deque(maxlen=self._ROUNDTRIPS_KEPT)
        self._resync_until: float | None = None
        self.rejected = 0  # stamps not believed (inconsistent jumps back)
        self.reboots = 0
        self._lock = threading.Lock()

    def observe(self, autopilot_time_s: float, local_s: float) -> None:
        """Add one sample: the autopilot's stamp [s] and local arrival time [s, monotonic]."""
        if not (math.isfinite(autopilot_time_s) and math.isfinite(local_s)):
            with self._lock:
                self.rejected += 1
            return
        with self._lock:
            if self._samples and autopilot_time_s < self._samples[-1][1] - 1.0:
                if not self._confirm_reboot(autopilot_time_s, local_s):
                    return
                # REBOOT_CONFIRM_SAMPLES stamps agree: the autopilot rebooted.
                pending, self._pending = self._pending, []
                self._samples.clear()
                self._roundtrips.clear()
                self._fit = None
                self.reboots += 1
                for loc, ap in pending[:-1]:
                    self._samples.append((loc, ap))
            elif self._pending:
                self.rejected += len(self._pending)  # the jump back was bogus
                self._pending = []
            if self._samples and local_s - self._samples[-1][0] > self.STALL_GAP_S:
                # Nothing arrived for a while (this process stalled, the link dropped): what
                # arrives first is a burst of old, buffered samples that would drag the fit
                # back; skip RESYNC_S of them, then fit afresh (keeping the last rate).
                self._resync_until = local_s + self.RESYNC_S
            if self._resync_until is not None:
                if local_s < self._resync_until:
                    self._samples.clear()
                    return
                self._resync_until = None
            self._samples.append((local_s, autopilot_time_s))
            while self._samples and self._samples[0][0] < local_s - self._window_s:
                self._samples.popleft()
            self._count += 1
            if self._fit is None or self._count % self._refit_every == 0:
                self._refit()

    def _confirm_reboot(self, ap: float, loc: float) -> bool:
        """Collect stamps below the history; True once enough of them agree."""
        if self._pending:
            loc_prev, ap_prev = self._pending[-1]
            rate = self._fit[1] if self._fit is not None else 1.0
            ahead_max = 2.0 * max(rate, 1.0) * max(loc - loc_prev, 0.0) + 0.5
            if not ap_prev <= ap <= ap_prev + ahead_max:
                self.rejected += len(self._pending)
                self._pending = []
        self._pending.append((loc, ap))
        return len(self._pending) >= self.REBOOT_CONFIRM_SAMPLES

    def observe_roundtrip(
        self, autopilot_time_s: float, sent_local_s: float, recv_local_s: float
    ) -> None:
        """A TIMESYNC answer: the autopilot's time [s] when it saw our request sent at
        ``sent_local_s`` and answered by ``recv_local_s`` [s, monotonic]."""
        rtt = recv_local_s - sent_local_s
        if not (math.isfinite(autopilot_time_s) and 0.0 <= rtt <= self._MAX_RTT_S):
            return
        with self._lock:
            self._roundtrips.append((rtt, autopilot_time_s - (sent_local_s + 0.5 * rtt)))

    def roundtrip_offset(self) -> tuple[float, float] | None:
        """``(offset_s, rtt_s)`` of the fastest recent TIMESYNC round trip (autopilot time =
        local + offset, rate 1), or None without one."""
        with self._lock:
            if not self._roundtrips:
                return None
            rtt, off = min(self._roundtrips)
            return off, rtt

    def local_time_of(self, autopilot_time_s: float) -> float | None:
        """The local (monotonic) time at which the autopilot's clock read ``autopilot_time_s``,
        from TIMESYNC round trips (None without them)."""
        best = self.roundtrip_offset()
        if best is None:
            return None
        return autopilot_time_s - best[0]

    def _refit(self) -> None:
        n = len(self._samples)
        if n < 2:
            loc, ap = self._samples[-1]
            self._fit = (ap - loc, 1.0)
            return
        l0 = self._samples[0][0]
        sx = sy = sxx = sxy = 0.0
        for loc, ap in self._samples:
            x = loc - l0
            sx += x
            sy += ap
            sxx += x * x
            sxy += x * ap
        den = n * sxx - sx * sx
        if den <= 1e-12 or (self._samples[-1][0] - l0) < 0.2:
            rate = self._fit[1] if self._fit is not None else 1.0
            offset_at_l0 = sy / n - rate * (sx / n)
        else:
            rate = (n * sxy - sx * sy) / den
            offset_at_l0 = (sy - rate * sx) / n
        # Lower envelope: arrival delay only ever makes the autopilot look late, never early.
        lead = max(ap - (offset_at_l0 + rate * (loc - l0)) for loc, ap in self._samples)
        self._fit = (offset_at_l0 + lead - rate * l0, rate)

    def estimate(self) -> tuple[float, float] | None:
        """``(offset_s, rate)``: autopilot ≈ offset + rate · local; None before any sample."""
        with self._lock:
            return self._fit

    @property
    def sample_count(self) -> int:
        with self._lock:
            return self._count


class AutopilotClock:
    """Follows the autopilot's time base (time_boot_ms / SYSTEM_TIME) through a :class:`TimeSync`.

    Use this when the autopilot (or its simulator) runs faster or slower than real time:
    setpoint deadlines and telemetry stamps are then on the autopilot's own seconds.
    """

    #: a refit moves the clock by at most this fraction of the elapsed time (slewing, so a new
    #: fit does not show up as setpoint-interval jitter); larger errors than JUMP_S jump.
    SLEW_FRACTION = 0.05
    JUMP_S = 0.5

    def __init__(self, sync: TimeSync) -> None:
        self._sync = sync
        self._last = float("-inf")
        self._last_local: float | None = None
        self._lock = threading.Lock()

    @property
    def rate(self) -> float:
        """Autopilot seconds per wall second (1.0 before any sample)."""
        fit = self._sync.estimate()
        return 1.0 if fit is None else fit[1]

    def _raw(self, local_s: float) -> float:
        fit = self._sync.estimate()
        if fit is None:
            return local_s
        offset, rate = fit
        return offset + rate * local_s

    def now(self) -> float:
        local = time.monotonic()
        target = self._raw(local)
        rate = self.rate
        with self._lock:
            if self._last_local is None:
                t = target  # first call
            elif target < self._last - self.JUMP_S:
                # The autopilot's time went back (a reboot restarts time_boot_ms): keep this
                # clock monotonic and ticking at the last rate instead of freezing until the
                # new boot time catches up (which would stall every deadline on it).
                t = self._last + rate * (local - self._last_local)
            elif abs(target - self._last) > self.JUMP_S + rate * (local - self._last_local):
                t = target  # far ahead (a long stall): jump
            else:
                step = rate * (local - self._last_local)
                predicted = self._last + step
                max_fix = self.SLEW_FRACTION * step
                t = predicted + min(max(target - predicted, -max_fix), max_fix)
            t = max(t, self._last)  # never backwards
            self._last, self._last_local = t, local
            return t

    def sleep_until(self, t_s: float) -> None:
        while True:
            remaining = t_s - self.now()
            if remaining <= 0.0:
                return
            rate = self.rate
            wall = remaining / rate if rate > 1e-6 else remaining
            time.sleep(min(wall, _MAX_SLEEP_CHUNK_S))

    def stamp(self, autopilot_time_s: float | None, local_s: float) -> float:
        if autopilot_time_s is not None:
            return autopilot_time_s
        return self._raw(local_s)

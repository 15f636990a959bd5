"""Response-lag identification and the lead policy (``--lead auto|SECONDS|0``).

An autopilot follows a position command late: PX4 offboard by about 0.4-0.6 s, ArduCopter
GUIDED by 0.04-0.08 s (``../shared/data/conformance/README.md``, "best-fit lag"). Feeding the
setpoints ahead by that lag (the setpoint sent at t is the plan at t + lead) cancels most of a
pure delay.

:func:`estimate_lag` finds the pure delay ``d`` (and optionally a first-order time constant
``tau``) that best explains the measured positions from the commanded ones:

    minimise over d (and tau)   RMS_k | p(t_k) - F_tau[c](t_k - d) |

where ``c`` is the commanded path (linear interpolation between command samples, held before
the first and after the last), ``F_tau`` a first-order low-pass (identity for tau = 0) started
at the first measured position, and the RMS runs over the measured samples. The search is a
grid (``step_s``, bounded to ``[0, max_delay_s]``) refined by a parabola through the best three
points; with ``tau = 0`` and the default grid this is exactly the conformance README's best-fit
lag. The estimate says when the lag is not identifiable: too short a window, too little
commanded motion, a best fit on the search bound, or an error curve too flat to tell delays apart.

Positions in any Cartesian frame (NED for MAVLink) [m], times on one clock [s].
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from mavtraj.errors import InvalidInputError

__all__ = [
    "MAX_LEAD_S",
    "LagEstimate",
    "LagIdentifier",
    "LeadPolicy",
    "estimate_lag",
    "parse_lead",
    "shifted_rms",
]

MAX_LEAD_S = 2.0  # [s] the largest lead accepted from a flag (and the default search bound)

LagStatus = Literal["ok", "too_short", "too_little_motion", "at_bound", "flat"]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LagEstimate:
    """The result of :func:`estimate_lag`.

    ``status`` "ok" when identified, else why not (``reason`` in words). ``delay_s`` [s] pure
    delay and ``time_constant_s`` [s] first-order time constant (0 when not fitted); None when
    not identified. ``rms_m`` [m] the fit's RMS; ``rms_unled_m`` [m] RMS of |p(t) - c(t)| (no
    shift); ``samples`` measured samples used. :attr:`lead_s` is the lead that compensates it.
    """

    status: LagStatus
    delay_s: float | None
    time_constant_s: float | None
    rms_m: float | None
    rms_unled_m: float | None
    samples: int
    reason: str = ""

    @property
    def identified(self) -> bool:
        return self.status == "ok"

    @property
    def lead_s(self) -> float | None:
        """delay + time constant: a first-order lag delays a slow ramp by its time constant."""
        if self.delay_s is None:
            return None
        return self.delay_s + (self.time_constant_s or 0.0)


def _as_series(
    t: Sequence[float] | FloatArray, x: object, what: str
) -> tuple[FloatArray, FloatArray]:
    ta = np.asarray(t, dtype=np.float64)
    xa = np.asarray(x, dtype=np.float64)
    given = xa.shape
    if ta.ndim != 1:
        raise InvalidInputError(f"{what} times must be a 1-D array, got shape {ta.shape}")
    if xa.ndim == 1:
        xa = xa[:, None]
    if xa.ndim != 2 or xa.shape[0] != ta.shape[0]:
        raise InvalidInputError(f"{what} positions must have shape ({ta.shape[0]}, D), got {given}")
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(xa))):
        raise InvalidInputError(f"{what} samples must be finite (NaN or inf found)")
    if ta.size >= 2 and np.any(np.diff(ta) < 0):
        raise InvalidInputError(f"{what} times must be non-decreasing")
    return ta, xa


def _interp(tc: FloatArray, c: FloatArray, tq: FloatArray) -> FloatArray:
    """c at times tq (any shape), linear between samples, held outside: shape tq.shape + (D,)."""
    flat = tq.reshape(-1)
    out = np.empty((flat.size, c.shape[1]))
    for j in range(c.shape[1]):
        out[:, j] = np.interp(flat, tc, c[:, j])
    return out.reshape((*tq.shape, c.shape[1]))


def _lowpass(x: FloatArray, t: FloatArray, tau: float, x0: FloatArray) -> FloatArray:
    """First-order low-pass of x (..., N, D) along the sample axis, exact for a held input."""
    if tau <= 0:
        return x
    out = np.empty_like(x)
    y = np.broadcast_to(x0, x[..., 0, :].shape).copy()
    dt = np.diff(t, prepend=t[0])
    alpha = 1.0 - np.exp(-dt / tau)
    for k in range(x.shape[-2]):
        y = y + alpha[k] * (x[..., k, :] - y)
        out[..., k, :] = y
    return out


def _rms_rows(err: FloatArray) -> FloatArray:
    """RMS over samples of the 3-D error norm; err (..., N, D) -> (...)."""
    return np.asarray(np.sqrt(np.mean(np.sum(err * err, axis=-1), axis=-1)), dtype=np.float64)


def shifted_rms(
    t_s: Sequence[float] | FloatArray,
    measured_m: object,
    command_t_s: Sequence[float] | FloatArray,
    command_m: object,
    shift_s: float,
) -> float:
    """RMS_k |p(t_k) - c(t_k - shift_s)| [m] (``c`` interpolated linearly, held outside).

    At ``shift_s = 0`` this is the tracking error against the command. At ``shift_s = L`` it is
    the error a flight with the command fed ``L`` ahead would have had *if the autopilot's
    response were time-invariant* (its answer to c(. + L) being p(. + L)): the offline
    "would-have" metric for a lead.
    """
    t, p = _as_series(t_s, measured_m, "measured")
    tc, c = _as_series(command_t_s, command_m, "command")
    if t.size == 0 or tc.size == 0:
        raise InvalidInputError("shifted_rms needs at least one measured and one command sample")
    if p.shape[1] != c.shape[1]:
        raise InvalidInputError(f"measured has {p.shape[1]} axes, command {c.shape[1]}")
    if not math.isfinite(shift_s):
        raise InvalidInputError(f"shift_s must be finite, got {shift_s!r}")
    return float(_rms_rows(p - _interp(tc, c, t - shift_s)))


def estimate_lag(
    t_s: Sequence[float] | FloatArray,
    measured_m: object,
    command_t_s: Sequence[float] | FloatArray,
    command_m: object,
    *,
    max_delay_s: float = MAX_LEAD_S,
    step_s: float = 0.01,
    fit_time_constant: bool = False,
    max_time_constant_s: float = 1.0,
    time_constant_step_s: float = 0.02,
    min_duration_s: float = 1.0,
    min_motion_m: float = 0.5,
    min_contrast: float = 0.1,
) -> LagEstimate:
    """Identify the response delay from measured and commanded positions (see module doc).

    ``t_s`` (N,), ``measured_m`` (N, D): the measured samples; ``command_t_s`` (M,),
    ``command_m`` (M, D): the commanded path (include the commands from ``max_delay_s`` before
    the first measured sample where there are any, or the path is held at its first sample).
    Not identifiable (status not "ok"): the measured window is shorter than ``min_duration_s``;
    the commanded path moves less than ``min_motion_m`` over the window; the best delay is on
    the search bound; or the RMS curve varies by less than ``min_contrast`` (relative) across
    the searched delays. Raises :class:`InvalidInputError` for malformed input.
    """
    for name, v in (
        ("max_delay_s", max_delay_s),
        ("step_s", step_s),
        ("max_time_constant_s", max_time_constant_s),
        ("time_constant_step_s", time_constant_step_s),
    ):
        if not (math.isfinite(v) and v > 0):
            raise InvalidInputError(f"{name} must be finite and > 0, got {v!r}")
    if step_s > max_delay_s:
        raise InvalidInputError(
            f"step_s ({step_s:g}) must not exceed max_delay_s ({max_delay_s:g})"
        )
    for name, v in (
        ("min_duration_s", min_duration_s),
        ("min_motion_m", min_motion_m),
        ("min_contrast", min_contrast),
    ):
        if not (math.isfinite(v) and v >= 0):
            raise InvalidInputError(f"{name} must be finite and >= 0, got {v!r}")
    t, p = _as_series(t_s, measured_m, "measured")
    tc, c = _as_series(command_t_s, command_m, "command")
    if p.shape[1] != c.shape[1]:
        raise InvalidInputError(f"measured has {p.shape[1]} axes, command {c.shape[1]}")
    n = int(t.size)

    def fail(status: LagStatus, reason: str) -> LagEstimate:
        unled = float(_rms_rows(p - _interp(tc, c, t))) if n and tc.size else None
        return LagEstimate(status, None, None, None, unled, n, reason)

    if n < 3 or tc.size == 0 or t[-1] - t[0] < min_duration_s:
        span = float(t[-1] - t[0]) if n else 0.0
        return fail("too_short", f"{n} samples over {span:.2f} s (need {min_duration_s:g} s)")
    # commanded motion that can have influenced the window
    tq = np.linspace(t[0] - max_delay_s, t[-1], 200)
    cq = _interp(tc, c, tq)
    motion = float(np.max(np.linalg.norm(cq - cq[0], axis=1)))
    if motion < min_motion_m:
        return fail(
            "too_little_motion",
            f"the command moved {motion:.2f} m over the window (need {min_motion_m:g} m)",
        )
    delays = np.arange(0.0, max_delay_s + 0.5 * step_s, step_s)
    shifted = _interp(tc, c, t[None, :] - delays[:, None])  # (nd, N, D)
    taus = (
        np.arange(0.0, max_time_constant_s + 0.5 * time_constant_step_s, time_constant_step_s)
        if fit_time_constant
        else np.zeros(1)
    )
    grid = np.empty((taus.size, delays.size))
    for i, tau in enumerate(taus):
        grid[i] = _rms_rows(p[None] - _lowpass(shifted, t, float(tau), p[0]))
    i_tau, i_d = np.unravel_index(int(np.argmin(grid)), grid.shape)
    curve = grid[i_tau]
    best = float(curve[i_d])
    unled = float(grid[0, 0])
    contrast = (float(np.max(curve)) - best) / max(best, 1e-9)
    if contrast < min_contrast:
        return LagEstimate(
            "flat", None, None, best, unled, n,
            f"the error changes by {contrast:.1%} across delays 0-{max_delay_s:g} s "
            f"(need {min_contrast:.0%})",
        )  # fmt: skip
    if i_d == delays.size - 1 and delays.size > 1:
        return LagEstimate(
            "at_bound", None, None, best, unled, n,
            f"best delay on the search bound {max_delay_s:g} s",
        )  # fmt: skip
    d = float(delays[i_d])
    if 0 < i_d < delays.size - 1:  # parabola through the best three
        y0, y1, y2 = (float(v) for v in curve[i_d - 1 : i_d + 2])
        den = y0 - 2 * y1 + y2
        if den > 0:
            d += 0.5 * step_s * (y0 - y2) / den
    d = min(max(d, 0.0), max_delay_s)
    tau_fit = float(taus[i_tau])
    rms = float(_rms_rows(p - _lowpass(_interp(tc, c, t - d), t, tau_fit, p[0])))
    return LagEstimate("ok", d, tau_fit, min(rms, best), unled, n, "")


class LagIdentifier:
    """Collects the first seconds of tracking and identifies the lag once (bounded memory).

    Feed it the setpoints *as sent* (:meth:`add_command`) and the measured positions
    (:meth:`add_measurement`), both on one clock [s]; positions [m] in one frame (NED). Samples
    from ``window_s`` after the first command on are not kept (at most ``max_samples`` of
    each). :meth:`estimate` fits delay and time constant (:func:`estimate_lag`,
    ``fit_time_constant=True`` by default: PX4's response is first-order-like, and a pure delay
    fitted to the first seconds alone is biased low on it). Identified against the setpoints as
    sent, the estimate is the autopilot's own lag whatever lead was in use meanwhile.
    """

    def __init__(
        self,
        window_s: float = 3.0,
        *,
        max_samples: int = 2000,
        fit_time_constant: bool = True,
        max_delay_s: float = MAX_LEAD_S,
    ) -> None:
        if not (math.isfinite(window_s) and window_s > 0):
            raise InvalidInputError(f"window_s must be finite and > 0, got {window_s!r}")
        if isinstance(max_samples, bool) or not isinstance(max_samples, int) or max_samples < 3:
            raise InvalidInputError(f"max_samples must be an integer >= 3, got {max_samples!r}")
        self.window_s = float(window_s)
        self.fit_time_constant = fit_time_constant
        self.max_delay_s = max_delay_s
        self._cmd: deque[tuple[float, float, float, float]] = deque(maxlen=max_samples)
        self._meas: deque[tuple[float, float, float, float]] = deque(maxlen=max_samples)
        self._t0: float | None = None
        self._last_meas_s: float | None = None

    @property
    def full(self) -> bool:
        """Measurements have reached the window's end: :meth:`estimate` has all it will get."""
        return (
            self._t0 is not None
            and self._last_meas_s is not None
            and self._last_meas_s >= self._t0 + self.window_s
        )

    def _keep(self, t_s: float) -> bool:
        return self._t0 is not None and t_s <= self._t0 + self.window_s

    def add_command(self, t_s: float, position_m: Sequence[float]) -> None:
        if self._t0 is None:
            self._t0 = float(t_s)
        if self._keep(t_s):
            x, y, z = (float(c) for c in position_m)
            self._cmd.append((float(t_s), x, y, z))

    def add_measurement(self, t_s: float, position_m: Sequence[float]) -> None:
        if self._t0 is not None:
            self._last_meas_s = float(t_s)
        if self._keep(t_s):
            x, y, z = (float(c) for c in position_m)
            self._meas.append((float(t_s), x, y, z))

    def estimate(self) -> LagEstimate:
        cmd = np.array(self._cmd, dtype=np.float64).reshape(-1, 4)
        meas = np.array(self._meas, dtype=np.float64).reshape(-1, 4)
        return estimate_lag(
            meas[:, 0],
            meas[:, 1:],
            cmd[:, 0],
            cmd[:, 1:],
            fit_time_constant=self.fit_time_constant,
            max_delay_s=self.max_delay_s,
        )


# ---------------------------------------------------------------------- the lead policy
@dataclass(frozen=True, slots=True)
class LeadPolicy:
    """``--lead``: "auto" (identify in flight), or a fixed lead [s] (0 = off)."""

    mode: Literal["auto", "fixed"]
    seconds: float | None = None  # [s] for "fixed"

    def __post_init__(self) -> None:
        if self.mode == "auto":
            if self.seconds is not None:
                raise InvalidInputError("an automatic lead takes no fixed seconds")
        elif self.mode == "fixed":
            s = self.seconds
            if s is None or isinstance(s, bool) or not math.isfinite(s) or not 0 <= s <= MAX_LEAD_S:
                raise InvalidInputError(
                    f"--lead must be 'auto' or seconds in [0, {MAX_LEAD_S:g}], got {s!r}"
                )
        else:
            raise InvalidInputError(f"lead mode must be 'auto' or 'fixed', got {self.mode!r}")

    @property
    def enabled(self) -> bool:
        return self.mode == "auto" or bool(self.seconds)

    def resolve(
        self,
        estimate: LagEstimate | None,
        fallback_s: float = 0.0,
        fallback_source: str = "default",
    ) -> tuple[float, str]:
        """The lead to use [s] and its source: "flag", "identified", or ``fallback_source``.

        "auto" uses an identified estimate's :attr:`LagEstimate.lead_s` (bounded to
        ``[0, MAX_LEAD_S]``), else ``fallback_s`` (e.g. a profile value, or 0).
        """
        if self.mode == "fixed":
            assert self.seconds is not None
            return self.seconds, "flag"
        if estimate is not None and estimate.identified and estimate.lead_s is not None:
            return min(max(estimate.lead_s, 0.0), MAX_LEAD_S), "identified"
        if not (math.isfinite(fallback_s) and 0 <= fallback_s <= MAX_LEAD_S):
            raise InvalidInputError(
                f"fallback lead must be in [0, {MAX_LEAD_S:g}] s, got {fallback_s!r}"
            )
        return fallback_s, fallback_source


def parse_lead(text: str) -> LeadPolicy:
    """Parse ``--lead``: "auto", "0" (off) or seconds in [0, 2] ("0.4", "0.4s")."""
    if not isinstance(text, str):
        raise InvalidInputError(f"--lead must be a string, got {text!r}")
    s = text.strip().lower()
    if s == "auto":
        return LeadPolicy("auto")
    if s in ("off", "none"):
        return LeadPolicy("fixed", 0.0)
    num = s[:-1] if s.endswith("s") else s
    try:
        value = float(num)
    except ValueError:
        raise InvalidInputError(
            f"--lead must be 'auto' or seconds in [0, {MAX_LEAD_S:g}], got {text!r}"
        ) from None
    return LeadPolicy("fixed", value)

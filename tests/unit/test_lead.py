"""Lag identification on synthetic responses with known delay/time constant; the --lead policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtraj.errors import InvalidInputError
from mavtraj.lead import LagEstimate, LeadPolicy, estimate_lag, parse_lead, shifted_rms

RATE_HZ = 50.0


def _quintic(t: np.ndarray, dist_m: float = 10.0, dur_s: float = 4.0) -> np.ndarray:
    s = np.clip(t / dur_s, 0.0, 1.0)
    x = dist_m * (10 * s**3 - 15 * s**4 + 6 * s**5)
    return np.stack([x, 0.5 * x, np.zeros_like(x)], axis=1)  # NED: north-east move, level


def _response(delay_s: float, tau_s: float = 0.0, noise_m: float = 0.0, seed: int = 0):  # type: ignore[no-untyped-def]
    cmd_t = np.arange(-2.0, 8.0, 1.0 / RATE_HZ)
    cmd_p = _quintic(cmd_t)
    t = np.arange(0.0, 8.0, 1.0 / RATE_HZ) + 0.003  # samples off the command grid
    p = _quintic(t - delay_s)
    if tau_s > 0:
        y = p[0].copy()
        out = np.empty_like(p)
        a = 1.0 - math.exp(-(1.0 / RATE_HZ) / tau_s)
        for k in range(t.size):
            y += a * (p[k] - y)
            out[k] = y
        p = out
    rng = np.random.default_rng(seed)
    return t, p + rng.normal(0.0, noise_m, p.shape), cmd_t, cmd_p


@pytest.mark.parametrize("delay_s", [0.0, 0.043, 0.25, 0.5, 1.2])
def test_pure_delay_is_recovered(delay_s: float) -> None:
    t, p, ct, cp = _response(delay_s)
    est = estimate_lag(t, p, ct, cp)
    assert est.identified, est.reason
    assert est.delay_s == pytest.approx(delay_s, abs=0.003)
    assert est.time_constant_s == 0.0
    assert est.rms_m is not None and est.rms_m < 0.01
    if delay_s > 0.1:
        assert est.rms_unled_m is not None and est.rms_unled_m > 10 * est.rms_m


def test_noise_does_not_bias_the_delay() -> None:
    t, p, ct, cp = _response(0.4, noise_m=0.2, seed=3)  # PX4 SIH hover noise is about this
    est = estimate_lag(t, p, ct, cp)
    assert est.identified
    assert est.delay_s == pytest.approx(0.4, abs=0.02)


def test_delay_and_time_constant_are_recovered() -> None:
    t, p, ct, cp = _response(0.1, tau_s=0.3)
    est = estimate_lag(t, p, ct, cp, fit_time_constant=True)
    assert est.identified
    assert est.time_constant_s == pytest.approx(0.3, abs=0.021)
    assert est.delay_s == pytest.approx(0.1, abs=0.02)
    assert est.lead_s == pytest.approx(0.4, abs=0.03)
    pure = estimate_lag(t, p, ct, cp)  # a pure delay absorbs most of it
    assert pure.delay_s == pytest.approx(0.4, abs=0.06)
    assert pure.rms_m is not None and est.rms_m is not None and est.rms_m < pure.rms_m


def test_shifted_rms_is_zero_at_the_true_delay() -> None:
    t, p, ct, cp = _response(0.5)
    assert shifted_rms(t, p, ct, cp, 0.5) < 1e-3
    assert shifted_rms(t, p, ct, cp, 0.0) > 0.3


def test_not_identifiable_cases() -> None:
    t, p, ct, cp = _response(0.3)
    short = estimate_lag(t[:20], p[:20], ct, cp)
    assert short.status == "too_short" and short.delay_s is None and "20 samples" in short.reason
    still = np.zeros_like(p) + 0.01
    hover = estimate_lag(t, still, ct, np.zeros_like(cp))
    assert hover.status == "too_little_motion"
    assert hover.rms_unled_m == pytest.approx(math.sqrt(3) * 0.01)
    bound = estimate_lag(t, p, ct, cp, max_delay_s=0.2)
    assert bound.status == "at_bound" and not bound.identified
    # a big random walk with a tiny command: the fit cannot tell delays apart
    rng = np.random.default_rng(1)
    wander = np.cumsum(rng.normal(0, 0.5, p.shape), axis=0)
    flat = estimate_lag(t, wander, ct, 0.06 * cp, min_motion_m=0.1)
    assert flat.status == "flat" and "changes by" in flat.reason


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"max_delay_s": 0.0}, "max_delay_s must be finite and > 0, got 0.0"),
        ({"step_s": math.nan}, "step_s must be finite and > 0, got nan"),
        ({"step_s": 3.0}, r"step_s \(3\) must not exceed max_delay_s \(2\)"),
        ({"min_motion_m": -1.0}, "min_motion_m must be finite and >= 0, got -1.0"),
    ],
)
def test_bad_settings(kw: dict, match: str) -> None:
    t, p, ct, cp = _response(0.3)
    with pytest.raises(InvalidInputError, match=match):
        estimate_lag(t, p, ct, cp, **kw)


def test_bad_samples() -> None:
    t, p, ct, cp = _response(0.3)
    bad = p.copy()
    bad[5, 1] = math.nan
    with pytest.raises(InvalidInputError, match="measured samples must be finite"):
        estimate_lag(t, bad, ct, cp)
    with pytest.raises(InvalidInputError, match=r"command positions must have shape \(500, D\)"):
        estimate_lag(t, p, ct, cp[:-1])
    with pytest.raises(InvalidInputError, match="measured times must be non-decreasing"):
        estimate_lag(t[::-1], p, ct, cp)
    with pytest.raises(InvalidInputError, match="measured has 3 axes, command 2"):
        estimate_lag(t, p, ct, cp[:, :2])


# ---------------------------------------------------------------- --lead
@pytest.mark.parametrize(
    ("text", "mode", "seconds"),
    [("auto", "auto", None), (" AUTO ", "auto", None), ("0", "fixed", 0.0), ("0.4", "fixed", 0.4),
     ("0.4s", "fixed", 0.4), ("off", "fixed", 0.0), ("2", "fixed", 2.0)],
)  # fmt: skip
def test_parse_lead(text: str, mode: str, seconds: float | None) -> None:
    pol = parse_lead(text)
    assert pol.mode == mode and pol.seconds == seconds
    assert pol.enabled == (mode == "auto" or bool(seconds))


@pytest.mark.parametrize("text", ["-0.1", "2.5", "nan", "inf", "soon", ""])
def test_parse_lead_rejects(text: str) -> None:
    with pytest.raises(InvalidInputError, match=r"--lead must be 'auto' or seconds in \[0, 2\]"):
        parse_lead(text)


def test_lead_policy_resolve() -> None:
    ok = LagEstimate("ok", 0.3, 0.2, 0.1, 0.5, 400)
    flat = LagEstimate("flat", None, None, 0.4, 0.4, 400, "flat")
    assert parse_lead("0.25").resolve(ok) == (0.25, "flag")
    assert parse_lead("auto").resolve(ok) == (pytest.approx(0.5), "identified")
    assert parse_lead("auto").resolve(flat) == (0.0, "default")
    assert parse_lead("auto").resolve(None, 0.4, "profile") == (0.4, "profile")
    with pytest.raises(InvalidInputError, match="fallback lead must be in"):
        parse_lead("auto").resolve(None, -1.0)
    with pytest.raises(InvalidInputError, match="takes no fixed seconds"):
        LeadPolicy("auto", 0.3)
    with pytest.raises(InvalidInputError, match="lead mode must be"):
        LeadPolicy("sometimes")  # type: ignore[arg-type]


# ---------------------------------------------------------------- the online identifier
def test_identifier_keeps_only_the_window_and_identifies() -> None:
    from mavtraj.lead import LagIdentifier

    t, p, ct, cp = _response(0.3, tau_s=0.2)
    ident = LagIdentifier(window_s=3.0, max_samples=1000)
    for tk, pk in zip(t, p, strict=True):
        ident.add_measurement(tk, pk)  # before any command: not kept
    assert not ident.full
    k = 0
    for tc, pc in zip(ct[ct >= 0], cp[ct >= 0], strict=True):
        ident.add_command(tc, pc)
        while k < t.size and t[k] <= tc:
            ident.add_measurement(t[k], p[k])
            k += 1
    assert ident.full
    assert 149 <= len(ident._meas) <= 151 and 149 <= len(ident._cmd) <= 151  # 3 s at 50 Hz
    est = ident.estimate()
    assert est.identified
    assert est.lead_s == pytest.approx(0.5, abs=0.05)


def test_identifier_memory_is_bounded_and_empty_is_too_short() -> None:
    from mavtraj.lead import LagIdentifier

    ident = LagIdentifier(window_s=100.0, max_samples=10)
    assert ident.estimate().status == "too_short"
    for k in range(100):
        ident.add_command(k * 0.02, (k * 0.1, 0.0, 0.0))
        ident.add_measurement(k * 0.02, (k * 0.1, 0.0, 0.0))
    assert len(ident._cmd) == 10 and len(ident._meas) == 10
    with pytest.raises(InvalidInputError, match="window_s must be finite and > 0"):
        LagIdentifier(window_s=0.0)
    with pytest.raises(InvalidInputError, match="max_samples must be an integer >= 3"):
        LagIdentifier(max_samples=2)

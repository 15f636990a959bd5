"""Lag identification on the real autopilots' recordings (../shared/data/conformance/).

The README's best-fit lag: the pure delay d (0-2 s) minimising RMS |p(t) - c(t - d)| over
0 <= t <= T + 4, c interpolated linearly. ArduCopter SITL: smooth 0.06, aggressive 0.82,
diagonal 0.04 s; PX4 SIH: smooth 0.50, aggressive 0.38, diagonal 0.20 s.

The "would-have" metric: RMS |p(t) - c(t - L)| is the error a flight with the command fed L
ahead would have had if the autopilot's response were time-invariant (the recording cannot
show the response to a led command; the flight tests on the mocks can).
"""

from __future__ import annotations

import pytest

from mavtraj.lead import estimate_lag, shifted_rms
from tests.replay.conformance import HOLD_S, load

README_LAG_S = {
    ("ardupilot", "smooth"): 0.06,
    ("ardupilot", "aggressive"): 0.82,
    ("ardupilot", "diagonal"): 0.04,
    ("px4", "smooth"): 0.50,
    ("px4", "aggressive"): 0.38,
    ("px4", "diagonal"): 0.20,
}
README_RMS_MOVE_HOLD_M = {
    ("ardupilot", "smooth"): 0.13,
    ("ardupilot", "diagonal"): 0.13,
    ("px4", "smooth"): 0.86,
    ("px4", "diagonal"): 0.60,
}
LAG_TOL_S = 0.015  # README values are on a 0.01 s grid, rounded; ours is refined
RMS_TOL_M = 0.03  # our reader against the README's (time base, interpolation)


def _full(autopilot: str, name: str):  # type: ignore[no-untyped-def]
    e = load(autopilot)[name]
    t, p = e.window(0.0, e.move_s + HOLD_S)
    return e, t, p


@pytest.mark.parametrize(("autopilot", "name"), sorted(README_LAG_S))
def test_estimator_recovers_the_readme_lags(autopilot: str, name: str) -> None:
    e, t, p = _full(autopilot, name)
    est = estimate_lag(t, p, e.cmd_t, e.cmd_p)
    assert est.identified, est.reason
    assert est.delay_s == pytest.approx(README_LAG_S[(autopilot, name)], abs=LAG_TOL_S)
    assert est.samples > 40 * (e.move_s + HOLD_S)  # ~50 Hz telemetry, all of it used


@pytest.mark.parametrize(("autopilot", "name"), sorted(README_RMS_MOVE_HOLD_M))
def test_reader_matches_the_readme_tracking_rms(autopilot: str, name: str) -> None:
    e, t, p = _full(autopilot, name)
    rms = shifted_rms(t, p, e.cmd_t, e.cmd_p, 0.0)
    assert rms == pytest.approx(README_RMS_MOVE_HOLD_M[(autopilot, name)], abs=RMS_TOL_M)


@pytest.mark.parametrize(
    ("autopilot", "name", "min_cut"),
    [
        ("px4", "smooth", 0.45),  # measured: 0.868 -> 0.444 m (-49 %)
        ("px4", "aggressive", 0.35),  # 1.259 -> 0.758 m (-40 %)
        ("px4", "diagonal", 0.15),  # 0.605 -> 0.494 m (-18 %)
        ("ardupilot", "smooth", 0.20),  # 0.135 -> 0.099 m (-27 %)
        ("ardupilot", "diagonal", 0.15),  # 0.138 -> 0.110 m (-20 %)
    ],
)
def test_leading_by_the_identified_lag_lowers_the_would_have_rms(
    autopilot: str, name: str, min_cut: float
) -> None:
    e, t, p = _full(autopilot, name)
    est = estimate_lag(t, p, e.cmd_t, e.cmd_p)
    assert est.identified and est.delay_s is not None and est.rms_unled_m is not None
    led = shifted_rms(t, p, e.cmd_t, e.cmd_p, est.delay_s)
    assert led == pytest.approx(est.rms_m, rel=1e-6)
    assert led <= (1.0 - min_cut) * est.rms_unled_m, (est.rms_unled_m, led)


def test_px4_lag_from_the_first_seconds_with_a_time_constant() -> None:
    """In flight only the first seconds are known. A pure delay fitted to them is biased low on
    PX4 (0.27 / 0.37 / 0.44 s from the first 2 / 3 / 4 s of the smooth move, 0.50 from all),
    because PX4 responds like a first-order lag; delay + time constant is not (0.54 / 0.46 /
    0.52 s)."""
    e, t_all, p_all = _full("px4", "smooth")
    for first_s in (2.0, 3.0, 4.0):
        t, p = e.window(0.0, first_s)
        est = estimate_lag(t, p, e.cmd_t, e.cmd_p, fit_time_constant=True)
        assert est.identified, est.reason
        assert est.lead_s == pytest.approx(0.50, abs=0.06), first_s
        pure = estimate_lag(t, p, e.cmd_t, e.cmd_p)
        assert pure.delay_s is not None and pure.delay_s < 0.47
        # the early lead, used over the whole move and hold, cuts the would-have RMS by >= 40 %
        assert est.lead_s is not None
        unled = shifted_rms(t_all, p_all, e.cmd_t, e.cmd_p, 0.0)
        assert shifted_rms(t_all, p_all, e.cmd_t, e.cmd_p, est.lead_s) <= 0.6 * unled


def test_arducopter_first_seconds_say_the_lag_is_small() -> None:
    e = load("ardupilot")["smooth"]
    t, p = e.window(0.0, 3.0)
    est = estimate_lag(t, p, e.cmd_t, e.cmd_p, fit_time_constant=True)
    assert est.identified and est.lead_s is not None
    assert 0.0 <= est.lead_s <= 0.1  # DESIGN: 0.3 s of lead makes ArduCopter 2-3x worse


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_hover_before_the_step_is_not_identifiable(autopilot: str) -> None:
    e = load(autopilot)["step"]
    t, p = e.window(-2.9, -0.05)  # the settle phase: a constant position command
    est = estimate_lag(t, p, e.cmd_t[e.cmd_t < 0], e.cmd_p[e.cmd_t < 0])
    assert est.status == "too_little_motion" and est.delay_s is None
    assert "the command moved 0.00 m" in est.reason

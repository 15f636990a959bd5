"""Clocks: manual clock semantics, wall-clock deadlines, autopilot clock-rate estimation."""

import time

import pytest

from mavtraj.clock import AutopilotClock, ManualClock, TimeSync, WallClock
from mavtraj.errors import InvalidInputError


def test_manual_clock_jumps_to_deadline_and_never_back():
    c = ManualClock(5.0)
    c.sleep_until(7.5)
    assert c.now() == 7.5
    c.sleep_until(6.0)  # in the past: no-op
    assert c.now() == 7.5
    c.advance(0.5)
    assert c.now() == 8.0
    with pytest.raises(InvalidInputError, match="dt_s"):
        c.advance(-1.0)


def test_wall_clock_sleep_until_reaches_deadline():
    c = WallClock()
    t = c.now() + 0.01
    c.sleep_until(t)
    assert c.now() >= t


def test_time_sync_estimates_rate_and_offset_of_a_sped_up_autopilot():
    sync = TimeSync(window_s=10.0, refit_every=1)
    # autopilot = 100 + 4 * local, arrivals delayed by 0..2 ms (delays only ever make it look late)
    delays = [0.0, 0.002, 0.001, 0.0, 0.0015] * 20
    for i, d in enumerate(delays):
        local = 10.0 + 0.02 * i
        sync.observe(100.0 + 4.0 * (local - d), local)
    offset, rate = sync.estimate()
    assert rate == pytest.approx(4.0, rel=0.01)
    assert offset + rate * 11.0 == pytest.approx(100.0 + 4.0 * 11.0, abs=0.02)


def test_time_sync_restarts_after_autopilot_reboot():
    sync = TimeSync(refit_every=1)
    for i in range(20):
        sync.observe(500.0 + 0.02 * i, 1.0 + 0.02 * i)
    for k in range(TimeSync.REBOOT_CONFIRM_SAMPLES):  # rebooted: stamps went back, consistently
        sync.observe(0.5 + 0.02 * k, 1.5 + 0.02 * k)
    offset, rate = sync.estimate()
    assert offset + rate * 1.54 == pytest.approx(0.54)
    assert sync.reboots == 1 and sync.rejected == 0


def test_autopilot_clock_follows_sync_and_is_monotonic():
    sync = TimeSync(refit_every=1)
    now = time.monotonic()
    for i in range(30):
        local = now - 1.5 + 0.05 * i
        sync.observe(1000.0 + 2.0 * (local - now), local)
    clock = AutopilotClock(sync)
    assert clock.rate == pytest.approx(2.0, rel=1e-6)
    t1 = clock.now()
    assert t1 == pytest.approx(1000.0, abs=0.05)
    target = t1 + 0.02  # 10 ms of wall time at rate 2
    clock.sleep_until(target)
    assert clock.now() >= target
    assert clock.stamp(123.0, 0.0) == 123.0


def test_autopilot_clock_slews_small_refits_instead_of_jumping():
    sync = TimeSync(refit_every=1)
    now = time.monotonic()
    for i in range(30):
        local = now - 1.5 + 0.05 * i
        sync.observe(100.0 + (local - now), local)
    clock = AutopilotClock(sync)
    t1 = clock.now()
    # a refit that says the autopilot is 10 ms ahead: the clock catches up gradually
    sync.observe(100.0 + (time.monotonic() - now) + 0.010, time.monotonic())
    time.sleep(0.02)
    t2 = clock.now()
    assert t2 - t1 < 0.02 * 1.0 * (1 + AutopilotClock.SLEW_FRACTION) + 0.005
    assert t2 > t1


def test_autopilot_clock_keeps_ticking_through_a_reboot():
    """A reboot restarts time_boot_ms: the clock must stay monotonic *and* keep advancing
    (frozen, every deadline on it would stall until the new boot time caught up)."""
    sync = TimeSync(refit_every=1)
    now = time.monotonic()
    for i in range(30):
        local = now - 1.5 + 0.05 * i
        sync.observe(600.0 + (local - now), local)
    clock = AutopilotClock(sync)
    t1 = clock.now()
    assert t1 == pytest.approx(600.0, abs=0.05)
    sync.observe(0.2, time.monotonic())  # rebooted
    time.sleep(0.02)
    t2 = clock.now()
    time.sleep(0.02)
    t3 = clock.now()
    assert t1 < t2 < t3
    assert t3 - t1 == pytest.approx(0.04, abs=0.03)

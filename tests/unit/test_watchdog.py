"""Watchdog: pure decisions from state and health."""

import math

import pytest

from mavtraj.errors import InvalidInputError
from mavtraj.link.base import LandedState, LinkHealth, VehicleState
from mavtraj.watchdog import Action, Reason, WatchdogLimits, decide


def state(pos=(0.0, 0.0, -5.0), guided=True, armed=True):
    return VehicleState(pos, (0.0, 0.0, 0.0), 1.0, 1.0, 0.0, "OFFBOARD", 0, guided, armed,
                        LandedState.IN_AIR, 1.0)  # fmt: skip


def health(hb=0.2, tel=0.02):
    return LinkHealth(hb, tel, 1.0, 50.0, 100)


def test_nominal_continue():
    d = decide((0.0, 0.0, -5.1), state(), health(), 0)
    assert d.action is Action.CONTINUE and d.deviation_m == pytest.approx(0.1)


def test_lost_heartbeat_aborts_before_anything_else():
    d = decide((0.0, 0.0, -5.0), state(guided=False), health(hb=math.inf), 0)
    assert (d.action, d.reason) == (Action.ABORT, Reason.LINK_LOST)


def test_pilot_mode_change_aborts():
    d = decide((0.0, 0.0, -5.0), state(guided=False), health(), 0)
    assert (d.action, d.reason) == (Action.ABORT, Reason.PILOT_TAKEOVER)


def test_disarm_aborts():
    assert decide(None, state(armed=False), health(), 0).reason is Reason.DISARMED


def test_everything_silent_is_a_lost_link():
    d = decide((0.0, 0.0, -5.0), state(), health(hb=1.6, tel=1.6), 0)
    assert (d.action, d.reason) == (Action.ABORT, Reason.LINK_LOST)


def test_stale_telemetry_holds():
    d = decide((0.0, 0.0, -5.0), state(), health(tel=2.0), 0)
    assert (d.action, d.reason) == (Action.HOLD, Reason.TELEMETRY_LOST)


def test_deviation_replans_then_holds_when_replans_are_spent():
    lim = WatchdogLimits(replan_deviation_m=1.0, max_replans=2)
    assert decide((2.0, 0.0, -5.0), state(), health(), 0, lim).action is Action.REPLAN
    assert decide((2.0, 0.0, -5.0), state(), health(), 2, lim).action is Action.HOLD
    assert decide((50.0, 0.0, -5.0), state(), health(), 0, lim).reason is Reason.LARGE_DEVIATION


def test_limits_validated():
    with pytest.raises(InvalidInputError, match="hold_deviation_m"):
        WatchdogLimits(replan_deviation_m=5.0, hold_deviation_m=4.0)

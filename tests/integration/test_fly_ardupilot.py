"""ArduPilot (Copter) mock over TCP in GUIDED: same bounds as PX4, plus its own quirks."""

from __future__ import annotations

import math

import pytest

from mavtraj.errors import EngagementError
from mavtraj.fly import EXIT_PILOT_TAKEOVER
from sitl_mocks import ArduPilotMock, Faults, MockOptions
from tests.integration.test_fly_support import (
    SPEEDUP,
    after_sim_s,
    ardupilot_link,
    assert_bounds,
    no_stream_threads,
    run,
    setpoints_stopped,
)


@pytest.mark.parametrize(
    ("goal_p", "goal_v", "limits"),
    [
        ((10.0, 2.0, -5.0), (0.0, 2.0, 0.0), {"max_speed_m_s": 4.0}),
        ((-5.0, -5.0, -4.0), (0.0, 0.0, 0.0), {"duration_s": 6.0}),
        ((2.0, 1.0, -3.0), (0.0, 0.0, 0.0), {}),
        ((10.0, 2.0, -5.0), (0.0, 2.0, 0.0), {}),  # the README's flight, default flags
    ],
    ids=["moving-goal-speed-limit", "fixed-time", "free-time-hop", "readme-default-flags"],
)
def test_from_the_ground_guided_takeoff_then_targets(goal_p, goal_v, limits):
    with ArduPilotMock(options=MockOptions(speedup=SPEEDUP)) as mock:
        r = run(ardupilot_link(mock), goal_position_m=goal_p, goal_velocity_m_s=goal_v, **limits)
        assert_bounds(r)
        tr = mock.truth()
        assert tr.armed and tr.mode == "GUIDED" and not tr.landed
        assert setpoints_stopped(mock) and no_stream_threads()
        # stopped deliberately at rest: GUIDED holds there (no drift at the last velocity)
        p0 = tr.position_ned_m
        mock.wait_until(lambda t: t.sim_time_s > tr.sim_time_s + 4.0, timeout_s=5.0)
        assert math.dist(mock.truth().position_ned_m, p0) < 0.5


def test_from_hover():
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    with ArduPilotMock(options=opts) as mock:
        r = run(ardupilot_link(mock), goal_position_m=(6.0, -4.0, -7.0), max_speed_m_s=5.0)
        assert_bounds(r)


def test_waits_for_the_ekf_and_retries_an_early_rc_override():
    # EKF position only after 8 s of sim time; GUIDED requests in the first 3 s are reverted.
    opts = MockOptions(speedup=SPEEDUP, ready_delay_s=8.0, early_mode_override_s=3.0)
    with ArduPilotMock(options=opts) as mock:
        r = run(ardupilot_link(mock), goal_position_m=(3.0, 0.0, -3.0), max_speed_m_s=4.0)
        assert_bounds(r)


@pytest.mark.parametrize(
    ("faults", "match"),
    [
        (Faults(refuse_mode=True), "mode guided refused.*DENIED"),
        (Faults(refuse_arm=True), "arming refused"),
    ],
    ids=["guided-refused", "arming-denied"],
)
def test_engagement_refused(faults, match):
    with ArduPilotMock(options=MockOptions(speedup=SPEEDUP), faults=faults) as mock:
        with pytest.raises(EngagementError, match=match):
            run(ardupilot_link(mock), goal_position_m=(1.0, 0.0, -2.0))
        assert no_stream_threads()
        assert mock.stats().get("setpoints", 0) == 0
        assert not mock.truth().armed or faults.refuse_mode


def test_pilot_takeover_to_loiter_is_respected():
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    with ArduPilotMock(options=opts) as mock:
        r = run(ardupilot_link(mock), goal_position_m=(10.0, 0.0, -5.0), duration_s=12.0,
                on_phase=after_sim_s(mock, 1.0, mock.inject, "pilot_takeover"))  # fmt: skip
        assert r.summary["status"] == "pilot_takeover" and r.exit_code == EXIT_PILOT_TAKEOVER
        assert setpoints_stopped(mock) and no_stream_threads()
        assert mock.truth().mode == "LOITER"

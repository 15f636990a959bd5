"""PX4 mock over UDP: flights from the ground and from hover with the shipped profile and
default flags (the autopilot's envelope read at engage), issue 8's bounds."""

from __future__ import annotations

import math

import pytest

from sitl_mocks import MockOptions, Px4Mock
from tests.integration.test_fly_support import (
    SPEEDUP,
    assert_bounds,
    no_stream_threads,
    px4_link,
    run,
    setpoints_stopped,
)

KEYS = {
    "status",
    "planned_duration_s",
    "actual_duration_s",
    "cost",
    "final_position_error_m",
    "final_velocity_error_m_s",
    "max_tracking_error_m",
    "rms_tracking_error_m",
    "setpoint_interval_s",
    "overruns",
    "replans",
    "stalls",
    "telemetry_rejected",
    "limits",
    "arrival_position_error_m",
    "settle_time_s",
    "lead_s",
    "lead_source",
}


@pytest.mark.parametrize(
    ("goal_p", "goal_v", "limits"),
    [
        ((10.0, 2.0, -5.0), (0.0, 2.0, 0.0), {"max_speed_m_s": 4.0}),  # Case-1-like, moving goal
        ((-4.0, 6.0, -3.0), (0.0, 0.0, 0.0), {"duration_s": 5.0}),  # fixed time
        ((0.0, 0.0, -6.0), (0.0, 0.0, 0.0), {}),  # free time, straight up
        ((10.0, 2.0, -5.0), (0.0, 2.0, 0.0), {}),  # the README's flight, default flags
    ],
    ids=["moving-goal-speed-limit", "fixed-time", "free-time-climb", "readme-default-flags"],
)
def test_from_the_ground(goal_p, goal_v, limits):
    with Px4Mock(options=MockOptions(speedup=SPEEDUP)) as mock:
        r = run(px4_link(mock), goal_position_m=goal_p, goal_velocity_m_s=goal_v, **limits)
        assert set(r.summary) == KEYS
        assert_bounds(r)
        truth = mock.truth()
        assert truth.armed and not truth.landed
        assert truth.mode == "HOLD"  # handed over deliberately
        assert setpoints_stopped(mock) and no_stream_threads()
        if "duration_s" in limits:
            assert r.summary["planned_duration_s"] == pytest.approx(5.0)


@pytest.mark.parametrize(
    ("goal_p", "goal_v"),
    [((8.0, -3.0, -8.0), (0.0, 0.0, 0.0)), ((3.0, 3.0, -5.0), (1.0, 0.0, 0.0))],
)
def test_from_hover(goal_p, goal_v):
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    with Px4Mock(options=opts) as mock:
        r = run(px4_link(mock), goal_position_m=goal_p, goal_velocity_m_s=goal_v, max_speed_m_s=5.0)
        assert_bounds(r)
        assert math.dist(mock.truth().position_ned_m, goal_p) < 1.0  # settled near the goal


def test_hover_start_does_not_need_arm_permission():
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    with Px4Mock(options=opts) as mock:
        r = run(px4_link(mock), goal_position_m=(2.0, 0.0, -5.0), arm=False)
        assert_bounds(r)


@pytest.mark.realtime
def test_real_time_flight_on_the_wall_clock():
    opts = MockOptions(speedup=1.0, start_airborne=True, start_position_ned_m=(0.0, 0.0, -4.0))
    with Px4Mock(options=opts) as mock:
        r = run(px4_link(mock, clock_mode="wall"), goal_position_m=(3.0, 1.0, -4.0), hold_s=0.5)
        assert_bounds(r)


def test_other_system_id_is_learned_from_the_heartbeat(tmp_path):
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -3.0))
    tlog = tmp_path / "sys7.tlog"
    with Px4Mock(options=opts, system_id=7) as mock:
        r = run(px4_link(mock, record_path=str(tlog)), goal_position_m=(2.0, 1.0, -3.0))
        assert_bounds(r)
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    ours = set()
    while (msg := log.recv_match(type=["HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED"])) is not None:
        if msg.get_srcComponent() == 191:
            ours.add(msg.get_srcSystem())
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                assert msg.target_system == 7
    log.close()
    assert 7 in ours

"""Watchdog in flight: replan after an estimator jump; Ctrl-C hands over cleanly (exit 130)."""

from __future__ import annotations

import _thread

from mavtraj.fly import EXIT_INTERRUPTED
from sitl_mocks import MockOptions, Px4Mock
from tests.integration.test_fly_support import (
    SPEEDUP,
    after_sim_s,
    no_stream_threads,
    px4_link,
    run,
    setpoints_stopped,
)

HOVER = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))


def test_position_jump_triggers_a_replan_and_the_goal_is_still_reached():
    with Px4Mock(options=HOVER) as mock:
        jump = after_sim_s(mock, 1.0, mock.inject, "position_jump", offset_ned_m=(0.0, 3.0, 0.0))
        r = run(px4_link(mock), goal_position_m=(8.0, 0.0, -5.0), duration_s=10.0, on_phase=jump)
        s = r.summary
        assert s["replans"] >= 1
        assert s["status"] == "ok", r.message
        assert s["final_position_error_m"] <= 0.3


def test_ctrl_c_hands_over_to_hold_and_stops_the_stream():
    with Px4Mock(options=HOVER) as mock:
        ctrl_c = after_sim_s(mock, 1.0, _thread.interrupt_main)  # a real KeyboardInterrupt
        r = run(px4_link(mock), goal_position_m=(10.0, 0.0, -5.0), duration_s=20.0,
                on_phase=ctrl_c)  # fmt: skip
        assert r.summary["status"] == "interrupted"
        assert r.exit_code == EXIT_INTERRUPTED
        assert mock.truth().mode == "HOLD"
        assert setpoints_stopped(mock) and no_stream_threads()


def test_on_end_hold_streams_the_goal_until_ctrl_c():
    with Px4Mock(options=HOVER) as mock:
        ctrl_c = after_sim_s(mock, 1.0, _thread.interrupt_main, phase="hold")
        r = run(px4_link(mock), goal_position_m=(2.0, 0.0, -5.0), on_end="hold", hold_s=None,
                on_phase=ctrl_c)  # fmt: skip
        assert r.summary["status"] == "interrupted" and r.exit_code == EXIT_INTERRUPTED
        assert r.summary["final_position_error_m"] <= 0.3
        assert mock.truth().mode == "HOLD"
        assert setpoints_stopped(mock) and no_stream_threads()

"""Still-air bounds hold under the mock's link and weather faults; a reboot ends the flight."""

from __future__ import annotations

import pytest

from sitl_mocks import Faults, MockOptions, Px4Mock
from tests.integration.test_fly_support import (
    SPEEDUP,
    after_sim_s,
    assert_bounds,
    no_stream_threads,
    px4_link,
    run,
)

START = (0.0, 0.0, -5.0)


@pytest.mark.parametrize(
    ("wind", "faults"),
    [
        ((2.0, 0.0, 0.0), Faults()),  # steady 2 m/s wind: the planner assumes still air
        ((0.0, 0.0, 0.0), Faults(loss_up=0.05, loss_down=0.05)),  # 5 % loss both ways
        ((0.0, 0.0, 0.0), Faults(latency_s=0.02, jitter_s=0.01)),  # 20-30 ms one way
        ((0.0, 0.0, 0.0), Faults(gust_m_s=1.0)),
    ],
    ids=["wind-2ms", "loss-5pct", "latency-20ms", "gusts-1ms"],
)
def test_case1_flight_under_faults(wind, faults):
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=START,
                       wind_ned_m_s=wind, seed=3)  # fmt: skip
    with Px4Mock(options=opts, faults=faults) as mock:
        r = run(px4_link(mock), goal_position_m=(10.0, 2.0, -5.0),
                goal_velocity_m_s=(0.0, 2.0, 0.0))  # fmt: skip
        # Issue 3's position bounds hold under faults too (timing: benchmarks/).
        assert_bounds(r)


def test_autopilot_reboot_ends_the_flight_without_a_dangling_stream():
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=START)
    with Px4Mock(options=opts) as mock:
        r = run(px4_link(mock), goal_position_m=(10.0, 0.0, -5.0), duration_s=12.0,
                on_phase=after_sim_s(mock, 1.0, mock.inject, "reboot"))  # fmt: skip
        assert r.summary["status"] in ("pilot_takeover", "disarmed", "link_lost")
        assert r.exit_code != 0
        assert no_stream_threads()

"""Issue 8's pure pieces of `fly`: the led setpoints, the achieved acceleration a replan plans
within, the exit code of not_arrived, option validation. (Flights: tests/integration.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtraj.arrival import EXIT_NOT_ARRIVED, ArrivalConfig
from mavtraj.errors import InvalidInputError
from mavtraj.fly import STATUS_EXIT, FlyOptions, _peak_accel_from_velocity
from mavtraj.setpoints import TrajectorySource, YawMode, YawPolicy
from mavtraj.solver import BoundaryState, Limits, Vehicle, solve

NED = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, 9.81))


def _source(goal_v=(0.0, 0.0, 0.0)) -> TrajectorySource:
    sol = solve(
        BoundaryState((0.0, 0.0, -3.0), (0.0, 0.0, 0.0)),
        BoundaryState((6.0, 0.0, -3.0), goal_v),
        NED,
        limits=Limits(max_horizontal_acceleration_m_s2=2.0, max_tilt_deg=25.0),
    )
    return TrajectorySource(sol.trajectory, 10.0, YawPolicy(YawMode.FREE))


def test_lead_sends_the_plan_ahead_and_the_plan_itself_is_not_shifted():
    src = _source()
    plan_at_1_4 = src.sample_ned(np.array([1.4]))[0][0]
    src.lead_s = 0.4
    sp = src.at(11.0)  # stream time 11 = plan time 1.0, led to 1.4
    assert sp.position_ned_m == pytest.approx(tuple(plan_at_1_4))
    assert src.sample_ned(np.array([1.0]))[0][0][0] < plan_at_1_4[0]  # reference unshifted
    end = src.at(10.0 + src.duration_s + 1.0)  # past the end: the goal, at rest
    assert end.position_ned_m == pytest.approx((6.0, 0.0, -3.0))
    assert end.velocity_ned_m_s == (0.0, 0.0, 0.0)


def test_led_fly_through_goal_continues_at_the_goal_velocity_until_the_plan_ends():
    src = _source(goal_v=(2.0, 0.0, 0.0))
    src.lead_s = 0.3
    sp = src.at(10.0 + src.duration_s - 0.1)  # plan not over; led 0.2 s past its end
    assert sp.position_ned_m == pytest.approx((6.0 + 2.0 * 0.2, 0.0, -3.0))
    assert sp.velocity_ned_m_s == pytest.approx((2.0, 0.0, 0.0))
    after = src.at(10.0 + src.duration_s + 0.5)  # the plan is over: hold the goal
    assert after.position_ned_m == pytest.approx((6.0, 0.0, -3.0))


def test_peak_acceleration_from_velocity_telemetry():
    t = np.arange(0.0, 2.0, 0.02)
    a = 1.5  # m/s^2 north, then constant speed
    rows = [(float(ti), (min(a * ti, 1.5), 0.0, 0.0)) for ti in t]
    rows = [(ti, (v[0], v[1], v[2])) for ti, v in rows]
    peak = _peak_accel_from_velocity(rows)
    assert peak == pytest.approx(1.5, rel=0.05)
    assert _peak_accel_from_velocity(rows[:2]) is None  # too little telemetry: unknown
    diag = [(float(ti), (0.6 * ti, 0.8 * ti, 0.0)) for ti in t]  # 1 m/s^2 diagonal
    assert _peak_accel_from_velocity(diag) == pytest.approx(1.0, rel=0.02)


def test_not_arrived_has_its_own_exit_code():
    assert STATUS_EXIT["not_arrived"] == EXIT_NOT_ARRIVED == 7
    assert STATUS_EXIT["ok"] == 0
    assert len(set(STATUS_EXIT.values()) & {7}) == 1


def test_options_validate_lead_and_arrival():
    with pytest.raises(InvalidInputError, match="lead must be a LeadPolicy"):
        FlyOptions((1.0, 0.0, -2.0), lead=0.4)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="arrival must be an ArrivalConfig"):
        FlyOptions((1.0, 0.0, -2.0), arrival={"radius_m": 0.5})  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="radius_m must be finite and > 0, got nan"):
        ArrivalConfig(radius_m=math.nan)
    opts = FlyOptions((1.0, 0.0, -2.0))
    assert opts.autopilot_limits and opts.lead.mode == "auto"
    assert opts.arrival == ArrivalConfig(0.5, 0.5, 0.5, 10.0)

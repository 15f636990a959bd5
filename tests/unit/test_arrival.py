"""Arrival: within radius and below speed for the settle time, before the settle timeout."""

from __future__ import annotations

import json
import math

import pytest

from mavtraj.arrival import EXIT_NOT_ARRIVED, ArrivalConfig, ArrivalDetector
from mavtraj.errors import InvalidInputError

GOAL = (10.0, 5.0, -5.0)  # NED [m]
DT = 0.02  # 50 Hz telemetry


def _feed(det: ArrivalDetector, t0: float, t1: float, pos, vel=(0.0, 0.0, 0.0)) -> None:  # type: ignore[no-untyped-def]
    n = round((t1 - t0) / DT)
    for k in range(n):
        t = t0 + k * DT
        p = pos(t) if callable(pos) else pos
        det.update(t, p, vel(t) if callable(vel) else vel)


def test_defaults_are_the_issues() -> None:
    cfg = ArrivalConfig()
    assert (cfg.radius_m, cfg.speed_m_s, cfg.settle_s, cfg.timeout_s) == (0.5, 0.5, 0.5, 10.0)
    assert EXIT_NOT_ARRIVED == 7


def test_settled_vehicle_arrives_after_the_settle_time() -> None:
    det = ArrivalDetector(GOAL, planned_arrival_s=5.0)
    # approaching: outside until 5.3 s, then 0.2 m off and still
    _feed(det, 0.0, 5.3, (8.0, 5.0, -5.0), (1.0, 0.0, 0.0))
    assert det.state == "pending"
    _feed(det, 5.3, 5.79, (10.2, 5.0, -5.0))
    assert det.state == "pending"  # 0.48 s inside: not yet
    _feed(det, 5.8, 6.0, (10.2, 5.0, -5.0))
    res = det.result()
    assert res.state == "arrived" and res.arrived
    assert res.arrived_at_s == pytest.approx(5.8)
    assert res.settle_time_s == pytest.approx(0.3)
    assert res.arrival_position_error_m == pytest.approx(0.2)
    json.dumps(res.as_json(), allow_nan=False)


def test_early_settling_arrives_at_the_planned_time() -> None:
    det = ArrivalDetector(GOAL, planned_arrival_s=2.0)
    _feed(det, 0.0, 2.2, GOAL)
    res = det.result()
    assert res.state == "arrived" and res.arrived_at_s == pytest.approx(2.0)
    assert res.settle_time_s == 0.0


def test_still_moving_at_the_goal_is_not_arrival() -> None:
    # the issue's PX4 mock: 0.38 m off at the planned end, still moving at 1.1 m/s
    det = ArrivalDetector(GOAL, planned_arrival_s=3.0, config=ArrivalConfig(timeout_s=2.0))
    _feed(det, 0.0, 5.1, (10.38, 5.0, -5.0), (1.1, 0.0, 0.0))
    res = det.result()
    assert res.state == "not_arrived" and not res.arrived
    assert res.settle_time_s is None and res.arrived_at_s is None
    assert res.arrival_position_error_m == pytest.approx(0.38)
    assert res.as_json() == {
        "arrival": "not_arrived",
        "arrival_position_error_m": pytest.approx(0.38),
        "settle_time_s": None,
    }


def test_leaving_the_radius_restarts_the_settle_window() -> None:
    det = ArrivalDetector(GOAL, planned_arrival_s=0.0)

    def pos(t: float) -> tuple[float, float, float]:
        # inside, bounces out at 0.4 s for one sample, back in
        return (10.6, 5.0, -5.0) if abs(t - 0.4) < 1e-9 else (10.1, 5.0, -5.0)

    _feed(det, 0.0, 0.9, pos)
    assert det.state == "pending"  # the run restarted at 0.42
    _feed(det, 0.9, 1.0, pos)
    assert det.state == "arrived"
    assert det.result().settle_time_s == pytest.approx(0.42)


def test_a_telemetry_gap_restarts_the_window_and_expire_ends_it() -> None:
    det = ArrivalDetector(GOAL, planned_arrival_s=0.0, config=ArrivalConfig(timeout_s=3.0))
    det.update(0.0, GOAL, (0, 0, 0))
    det.update(0.45, GOAL, (0, 0, 0))  # 0.45 s gap < max_gap_s: the run continues
    assert det.state == "pending"
    det.update(1.2, GOAL, (0, 0, 0))  # 0.75 s gap: no evidence in between, run restarts
    assert det.state == "pending"
    assert det.expire(2.0) == "pending"
    assert det.expire(3.5) == "not_arrived"  # telemetry stopped
    assert det.result().arrival_position_error_m == 0.0
    det.update(4.0, GOAL, (0, 0, 0))  # final: later samples do not change it
    assert det.state == "not_arrived" and det.result().samples == 4


def test_fly_through_goal_arrives_without_settling() -> None:
    vgoal = (3.0, 0.0, 0.0)
    det = ArrivalDetector(GOAL, planned_arrival_s=4.0, goal_velocity_m_s=vgoal)
    assert det.fly_through

    def pos(t: float) -> tuple[float, float, float]:
        return (GOAL[0] + 3.0 * (t - 4.05), GOAL[1], GOAL[2])

    _feed(det, 3.0, 4.6, pos, vgoal)
    res = det.result()
    assert res.state == "arrived"
    # judged at the planned arrival (4.0 s), not where the radius was first brushed (3.88 s)
    assert res.arrived_at_s is not None and 4.0 <= res.arrived_at_s < 4.05
    assert res.arrival_position_error_m == pytest.approx(0.15, abs=0.035)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"radius_m": 0.0}, "arrival radius_m must be finite and > 0, got 0.0"),
        ({"speed_m_s": math.nan}, "arrival speed_m_s must be finite and > 0, got nan"),
        ({"timeout_s": "10"}, "arrival timeout_s must be a number, got '10'"),
        ({"settle_s": -0.1}, "arrival settle_s must be finite and >= 0, got -0.1"),
        ({"settle_s": 20.0}, r"settle_s \(20 s\) must not exceed timeout_s \(10 s\)"),
    ],
)
def test_bad_config(kw: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        ArrivalConfig(**kw)


def test_bad_samples() -> None:
    with pytest.raises(InvalidInputError, match="goal_position_m must be finite"):
        ArrivalDetector((math.nan, 0, 0), 1.0)
    with pytest.raises(InvalidInputError, match="planned_arrival_s must be finite"):
        ArrivalDetector(GOAL, math.inf)
    det = ArrivalDetector(GOAL, 1.0)
    with pytest.raises(InvalidInputError, match="velocity_m_s must be 3 numbers"):
        det.update(0.0, GOAL, (0.0, 0.0))
    det.update(1.0, GOAL, (0, 0, 0))
    with pytest.raises(InvalidInputError, match="before the last one"):
        det.update(0.5, GOAL, (0, 0, 0))
    with pytest.raises(InvalidInputError, match="position_m must be finite"):
        det.update(1.5, (0.0, math.nan, 0.0), (0, 0, 0))

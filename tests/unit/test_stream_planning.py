"""Planning around the stream (pure, no socket): FlyOptions validation, ENU goals, tilt limit."""

from __future__ import annotations

import pytest

from mavtraj.errors import InvalidInputError
from mavtraj.fly import FlyOptions, _Flight
from mavtraj.solver import Vehicle

CASE1_NED = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, 9.81))
CASE1_ENU = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, -9.81))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"goal_position_m": (1.0, float("nan"), 0.0)}, "goal_position_m axis y"),
        ({"rate_hz": 5.0}, "rate_hz"),
        ({"frame": "xyz"}, "frame"),
        ({"takeoff_alt_m": 0.1}, "takeoff_alt_m"),
        ({"max_tilt_deg": 90.0}, "max_tilt_deg"),
        ({"duration_s": -1.0}, "duration_s"),
        ({"on_end": "land"}, "on_end"),
    ],
)
def test_options_are_validated_with_named_fields(kwargs, match):
    args = {"goal_position_m": (1.0, 0.0, -2.0), **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        FlyOptions(**args)


def test_enu_goal_is_converted_once():
    o = FlyOptions((-2.0, 6.0, 5.0), (1.0, 0.0, 0.0), frame="enu")
    assert o.goal_position_ned_m == (6.0, -2.0, -5.0)
    assert o.goal_velocity_ned_m_s == (0.0, 1.0, 0.0)


def _flight(vehicle, **kw):
    f = _Flight(link=None, opts=FlyOptions((10.0, 2.0, -5.0), (0.0, 2.0, 0.0), **kw))  # type: ignore[arg-type]
    f.vehicle = vehicle
    return f


@pytest.mark.parametrize(("vehicle", "frame"), [(CASE1_NED, "ned"), (CASE1_ENU, "enu")])
def test_tilt_limit_stretches_the_free_time_plan_to_the_shortest_feasible(vehicle, frame):
    free = _flight(vehicle, frame=frame)._solve((0, 0, -2), (0, 0, 0), (10, 2, -5), (0, 2, 0), True)
    f = _flight(vehicle, frame=frame, max_tilt_deg=30.0)
    assert f._max_tilt_deg(free) > 50.0  # the Case-1 optimum leans ~55 deg
    limited = f._solve((0, 0, -2), (0, 0, 0), (10, 2, -5), (0, 2, 0), True)
    assert f._max_tilt_deg(limited) <= 30.0
    assert limited.duration_s > free.duration_s
    # shortest: 2 % less time would break the limit
    from mavtraj.solver import BoundaryState, solve

    p0, g = ((0, 0, -2), (10, 2, -5)) if frame == "ned" else ((0, 0, 2), (2, 10, 5))
    v_goal = (0, 2, 0) if frame == "ned" else (2, 0, 0)
    shorter = solve(BoundaryState(p0, (0, 0, 0)), BoundaryState(g, v_goal), vehicle,
                    0.98 * limited.duration_s)  # fmt: skip
    assert f._max_tilt_deg(shorter) > 30.0

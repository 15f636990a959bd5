"""Frames on a real flight: NED goals land where NED says; an ENU goal gives the same flight."""

from __future__ import annotations

import math

import pytest

from mavtraj.solver import Vehicle
from sitl_mocks import MockOptions, Px4Mock
from tests.integration.test_fly_support import SPEEDUP, assert_bounds, px4_link, run

START = (0.0, 0.0, -3.0)
GOAL_NED = (6.0, -2.0, -5.0)  # 6 m north, 2 m west, 5 m up
GOAL_ENU = (-2.0, 6.0, 5.0)  # the same point: x east, y north, z up
CASE1_ENU = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, -9.81))


def _hover_mock():
    return Px4Mock(
        options=MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=START)
    )


def test_ned_goal_lands_where_ned_says_and_enu_goal_flies_the_same():
    with _hover_mock() as mock:
        ned = run(px4_link(mock), goal_position_m=GOAL_NED, max_speed_m_s=4.0)
        end_ned = mock.truth().position_ned_m
    assert_bounds(ned)
    north, east, down = end_ned
    assert north == pytest.approx(6.0, abs=0.3)  # north is north
    assert east == pytest.approx(-2.0, abs=0.3)  # negative east is west
    assert down == pytest.approx(-5.0, abs=0.3)  # down is down: 5 m up is D = -5

    with _hover_mock() as mock:
        enu = run(
            px4_link(mock),
            goal_position_m=GOAL_ENU,
            frame="enu",
            vehicle=CASE1_ENU,
            max_speed_m_s=4.0,
        )
        end_enu = mock.truth().position_ned_m
    assert_bounds(enu)
    # the same plan (the solver is frame-agnostic: gravity says which way is down) ...
    assert enu.summary["planned_duration_s"] == pytest.approx(
        ned.summary["planned_duration_s"], rel=1e-3
    )
    assert enu.summary["cost"] == pytest.approx(ned.summary["cost"], rel=1e-3)
    # ... streamed as the same NED setpoints, so the vehicle ends at the same place
    assert math.dist(end_enu, end_ned) < 0.1
    assert enu.planned[-1, 1:] == pytest.approx(ned.planned[-1, 1:], abs=1e-6)

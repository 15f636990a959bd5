"""The pure geofence: points, plans (dense samples), breaches; named reasons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtraj.daemon.geofence import FenceReason, Geofence
from mavtraj.errors import InvalidInputError
from mavtraj.solver import BoundaryState, Vehicle, solve

CYL = Geofence(shape="cylinder", radius_m=10.0, floor_m=0.0, ceiling_m=20.0)
BOX = Geofence(shape="box", north_min_m=-5, north_max_m=5, east_min_m=-2, east_max_m=8,
               floor_m=1.0, ceiling_m=20.0)  # fmt: skip
NED_QUAD = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0, 0, 9.81))


@pytest.mark.parametrize(
    ("fence", "p", "reason"),
    [
        (CYL, (0.0, 0.0, -5.0), None),
        (CYL, (6.0, 8.0, -5.0), None),  # exactly on the radius: inside
        (CYL, (6.0, 8.01, -5.0), FenceReason.OUTSIDE_RADIUS),
        (CYL, (0.0, 0.0, 0.5), FenceReason.BELOW_FLOOR),
        (CYL, (0.0, 0.0, -20.5), FenceReason.ABOVE_CEILING),
        (CYL, (math.nan, 0.0, -1.0), FenceReason.NOT_FINITE),
        (BOX, (4.0, 7.0, -2.0), None),
        (BOX, (-6.0, 0.0, -2.0), FenceReason.NORTH_BELOW_MIN),
        (BOX, (6.0, 0.0, -2.0), FenceReason.NORTH_ABOVE_MAX),
        (BOX, (0.0, -3.0, -2.0), FenceReason.EAST_BELOW_MIN),
        (BOX, (0.0, 9.0, -2.0), FenceReason.EAST_ABOVE_MAX),
        (BOX, (0.0, 0.0, -0.5), FenceReason.BELOW_FLOOR),
        (BOX, (50.0, 0.0, -2.0), FenceReason.NORTH_ABOVE_MAX),  # the box ignores radius_m
        (Geofence(shape="none", ceiling_m=5.0), (1e5, 1e5, -4.0), None),
    ],
)
def test_points(fence, p, reason):
    v = fence.check_point(p)
    assert (v.reason if v else None) is reason
    if v is not None:
        assert v.reason.value in v.message


def test_violation_message_names_value_and_limit():
    v = CYL.check_point((0.0, 0.0, -25.0))
    assert v is not None
    assert v.value == 25.0 and v.limit == 20.0
    assert "height 25.00 m > ceiling 20 m" in v.message


def test_breach_unknown_position_is_not_a_breach():
    assert CYL.breach(None) is None
    assert CYL.breach((20.0, 0.0, -5.0)) is not None


def test_plan_that_leaves_the_fence_is_found_with_its_time():
    # A straight line from inside to outside, as any object with sample(t) and duration_s.
    class Line:
        duration_s = 10.0

        def sample(self, t):
            t = np.asarray(t)
            return np.column_stack([t * 1.5, np.zeros_like(t), np.full_like(t, -5.0)])

    v = CYL.check_plan(Line())
    assert v is not None and v.reason is FenceReason.OUTSIDE_RADIUS
    assert v.t_s is not None and 10.0 / 1.5 - 0.05 < v.t_s <= 10.0 / 1.5 + 0.05


def test_solver_trajectory_overshoot_is_caught_between_inside_endpoints():
    # Start and goal are inside; flying fast through the goal overshoots past the ceiling.
    fence = Geofence(shape="cylinder", radius_m=50.0, floor_m=0.0, ceiling_m=6.0)
    start = BoundaryState((0.0, 0.0, -1.0), (0.0, 0.0, -15.0))  # climbing fast
    goal = BoundaryState((0.0, 0.0, -5.0), (0.0, 0.0, 0.0))
    sol = solve(start, goal, NED_QUAD, 2.0)
    assert fence.check_point(start.position_m) is None
    assert fence.check_point(goal.position_m) is None
    heights = -sol.trajectory.sample(np.linspace(0, 2, 400)).position[:, 2]
    assert heights.max() > 6.0  # the premise: the plan really overshoots
    v = fence.check_plan(sol.trajectory)
    assert v is not None and v.reason is FenceReason.ABOVE_CEILING
    assert v.t_s is not None and 0.0 < v.t_s < 2.0
    tame = solve(BoundaryState((0, 0, -1), (0, 0, 0)), goal, NED_QUAD)
    assert fence.check_plan(tame.trajectory) is None


@pytest.mark.parametrize(
    ("kw", "fragment"),
    [
        ({"shape": "sphere"}, "geofence.shape"),
        ({"radius_m": 0.0}, "geofence.radius_m must be > 0"),
        ({"radius_m": math.inf}, "geofence.radius_m must be finite"),
        ({"floor_m": 5.0, "ceiling_m": 5.0}, "floor_m must be < ceiling_m"),
        ({"north_min_m": 1.0, "north_max_m": 0.0}, "north_min_m must be < north_max_m"),
        ({"east_min_m": 1.0, "east_max_m": 1.0}, "east_min_m must be < east_max_m"),
    ],
)
def test_bad_fence_parameters(kw, fragment):
    with pytest.raises(InvalidInputError, match=fragment):
        Geofence(**kw)


def test_plan_with_non_finite_duration_is_refused():
    class Broken:
        duration_s = math.nan

        def sample(self, t):
            raise AssertionError("not sampled")

    v = CYL.check_plan(Broken())
    assert v is not None and v.reason is FenceReason.NOT_FINITE

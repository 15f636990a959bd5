"""Regressions: solve_many (numpy batch) and solve (scalar / C kernel) agree in free time.

Both found by tests/property/test_solver_properties.py::test_solve_many_agrees_with_solve.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtraj.solver import BoundaryState, Vehicle, _batch, solve, solve_many
from tests._reference.conditioning import root_uncertainty
from tests._reference.mp_closed_form import cost_mp


def _one(x0: list[float], xf: list[float], veh: Vehicle):  # type: ignore[no-untyped-def]
    return solve(
        BoundaryState(tuple(x0[:3]), tuple(x0[3:])),
        BoundaryState(tuple(xf[:3]), tuple(xf[3:])),
        veh,
        method="exact",
    )


@pytest.mark.parametrize(
    ("m", "goal"),
    [
        (1.0, (0.001, 0.0, 0.0)),  # batch cost was 0.1807 vs 0.1461 (tf 0.0387 vs 0.0548)
        (1.0, (0.0, 0.0, 0.001)),  # the same along gravity
        (4.0, (0.0, 0.0, 0.001)),  # batch cost was 2.892 vs 2.337
    ],
)
def test_batch_keeps_an_exact_root_of_h(m: float, goal: tuple[float, float, float]) -> None:
    # Rest to rest, kd = 0, C_I = 0, g = (0, 0, 2): J(T) = 6 m² d²/T³ + c T (c = ½ m²|g|²)
    # and the batch's first guess (18 m² d²/c)^(1/4) IS the root, where the computed
    # H + c is exactly 0.0. The batch then stepped off it to the geometric middle of its
    # bracket [T/2, T] (a worse duration, J 24% too high) instead of keeping T.
    veh = Vehicle(mass_kg=m, drag_kg_s=0.0, time_weight=0.0, gravity_m_s2=(0.0, 0.0, 2.0))
    x0 = [0.0] * 6
    xf = [*goal, 0.0, 0.0, 0.0]
    batch = solve_many(np.array([x0]), np.array([xf]), veh)
    one = _one(x0, xf, veh)
    c = 0.5 * m * m * 4.0
    t_exact = (18.0 * m * m * 1e-6 / c) ** 0.25
    assert one.duration_s == pytest.approx(t_exact, rel=1e-12)
    assert batch.duration_s[0] == pytest.approx(t_exact, rel=1e-12)
    assert batch.cost[0] == pytest.approx(one.cost, rel=1e-12)
    assert one.cost == pytest.approx(8.0 * c * t_exact / 6.0, rel=1e-12)  # J = (4/3) c T


def test_batch_newton_returns_its_guess_when_h_is_zero_there() -> None:
    # the unit of the fix: H(guess) + c == 0.0 exactly -> the guess comes back unchanged
    x0 = np.zeros((1, 6))
    xf = np.array([[0.001, 0.0, 0.0, 0.0, 0.0, 0.0]])
    g = np.array([(18.0 * 1e-6 / 2.0) ** 0.25])
    h = _batch._exact_v(x0, xf, 1.0, np.zeros(1), g)[1] + 2.0
    assert h[0] == 0.0  # the premise: an exact zero of the computed H
    tf = _batch._newton_v(x0, xf, 1.0, 0.0, 2.0, g)
    assert tf[0] == g[0]


def test_high_drag_root_is_ill_conditioned_and_both_lie_within_it() -> None:
    # m = 1, kd = 18258.7, C_I = 0, g = (0, 0, 2): from rest to a 10 m/s climb at the same
    # point, tf ~ 5 s, Q ~ 9e4. The durations differed at 2.6e-7 relative (batch
    # 5.000106216, scalar 5.000104897) with J equal to 16 digits. Not a solver bug: the
    # computed H + c is noisy at ~2e-5 around its root (H's terms are ~1e9 and cancel),
    # J'' = 0.8, so float64 knows the root only to ~5e-6 relative.
    veh = Vehicle(mass_kg=1.0, drag_kg_s=18258.7, time_weight=0.0, gravity_m_s2=(0.0, 0.0, 2.0))
    x0 = [0.0] * 6
    xf = [0.0, 0.0, 0.0, 0.0, 0.0, 10.0]
    batch = solve_many(np.array([x0]), np.array([xf]), veh)
    one = _one(x0, xf, veh)
    rel_tf, abs_j = root_uncertainty(x0, xf, 1.0, 18258.7, 2.0, one.duration_s)
    assert rel_tf > 1e-7  # the premise: the fixed 1e-7 would ask more than float64 holds
    assert rel_tf < 1e-4  # ... and the measured uncertainty is still small
    diff = abs(batch.duration_s[0] / one.duration_s - 1.0)
    assert diff <= 2.0 * rel_tf
    assert batch.cost[0] == pytest.approx(one.cost, rel=1e-12, abs=abs_j)
    # both are minima of the exact (mpmath) J to within that uncertainty
    args = (x0, xf, 1.0, 18258.7, 0.0, (0.0, 0.0, 2.0))
    j_one = float(cost_mp(*args, one.duration_s, dps=50))
    j_batch = float(cost_mp(*args, float(batch.duration_s[0]), dps=50))
    for t in (one.duration_s * (1 - 1e-3), one.duration_s * (1 + 1e-3)):
        j = float(cost_mp(*args, t, dps=50))
        assert j > j_one and j > j_batch
    assert math.isclose(j_one, j_batch, rel_tol=1e-13)


def test_batch_finds_the_cheaper_of_two_minima_like_the_scalar() -> None:
    # kd = 0, C_I = 0, g = -9.81 z, a fast start towards the goal: J*(tf) has two local
    # minima (the drag-free quartic has three positive roots), the smaller one cheaper.
    # The batch started its Newton search from that root (computed H + c there rounds to
    # a tiny negative) by *doubling* until H changed sign, which jumped over the local
    # maximum and converged to the other minimum: cost 45.939 at tf 3.615 instead of
    # 45.320 at tf 1.006. It now runs the scalar search's own steps (Newton first).
    m = 0.285216561646722
    veh = Vehicle(mass_kg=m, drag_kg_s=0.0, time_weight=0.0, gravity_m_s2=(0.0, 0.0, -9.81))
    x0 = [0.0, 0.0, 0.0, -22.264, -7.933, -12.03]
    xf = [-9.049, -3.218, -4.559, -0.003, 0.051, -0.233]
    batch = solve_many(np.array([x0]), np.array([xf]), veh)
    one = _one(x0, xf, veh)
    assert one.duration_s == pytest.approx(1.0064359757936, rel=1e-10)
    assert batch.duration_s[0] == pytest.approx(one.duration_s, rel=1e-12)
    assert batch.cost[0] == pytest.approx(one.cost, rel=1e-12)
    # and it is the global one: the other local minimum costs more (mpmath)
    args = (x0, xf, m, 0.0, 0.0, (0.0, 0.0, -9.81))
    assert float(cost_mp(*args, 3.61467265395163, dps=40)) > one.cost * (1 + 1e-3)


def test_both_report_no_solution_when_the_optimum_is_beyond_float_range() -> None:
    # found by the property test: C_I = 1.65e-278, no gravity, no drag: tf ~ C_I^(-1/4)
    veh = Vehicle(
        mass_kg=1.0,
        drag_kg_s=0.0,
        time_weight=1.6546962481188286e-278,
        gravity_m_s2=(0.0, 0.0, 0.0),
    )
    x0, xf = [0.0] * 6, [0.0, 0.0, 0.0, 0.0, 0.0, 0.001]
    batch = solve_many(np.array([x0]), np.array([xf]), veh)
    one = _one(x0, xf, veh)
    assert one.status == "infeasible" and one.message
    assert not batch.converged[0]
    assert math.isnan(batch.duration_s[0]) and math.isnan(batch.cost[0])

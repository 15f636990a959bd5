"""Statuses, method choice, reproducibility and purity of the solver core."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mpmath
import numpy as np
import pytest

from mavtraj.solver import (
    LONG_HAUL_TOL_M,
    AeroDrag,
    BoundaryState,
    Problem,
    Vehicle,
    solve,
    solve_many,
)
from mavtraj.solver._kernel import gram

START = BoundaryState((-1.5, 0.0, 1.0), (1.0, 0.0, -1.0))
GOAL = BoundaryState((10.0, 2.0, 5.0), (0.0, 2.0, 0.0))
VEH = Vehicle(1.388, 0.08, 10.0, (0.0, 0.0, -9.81))
FIREFLY_START = BoundaryState((-1.5, 0.0, 10.0), (30.0, 5.0, 3.0))
FIREFLY_GOAL = BoundaryState((17810.0, 26370.0, 3645.0), (4.0, 32.0, 0.0))
FIREFLY = Vehicle(930.0, 0.0, 10.0, (0.0, 0.0, -9.81), aero=AeroDrag(0.3, 2.54, 1.0251))


def test_core_imports_without_io_packages() -> None:
    """The solver is pure math: importing it must not pull in MAVLink, plotting or I/O layers."""
    code = (
        "import sys\n"
        "BLOCK = ('pymavlink', 'mavsdk', 'matplotlib', 'sitl_mocks')\n"
        "ALLOWED = ('mavtraj', 'mavtraj.errors', 'mavtraj.solver')\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        top = name.split('.')[0]\n"
        "        if top in BLOCK or (top == 'mavtraj' and not name.startswith(ALLOWED)):\n"
        "            raise ImportError('blocked: ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "from mavtraj.solver import solve, Vehicle, BoundaryState\n"
        "s = solve(BoundaryState((0,0,0)), BoundaryState((1,0,0)), Vehicle(1.0, 0.1, 1.0), 2.0)\n"
        "assert s.status == 'ok'\n"
        "print('pure')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "pure"


@pytest.mark.parametrize(
    "x", [0.0, 1e-12, 1e-6, 1e-3, 0.0999, 0.1, 0.3, 0.4999, 0.5, 0.7, 3.0, 50.0, 800.0]
)
def test_gramian_functions_against_mpmath(x: float) -> None:
    mpmath.mp.dps = 40
    f1q, g11, g12, g22, e = gram(x)
    if x == 0.0:
        assert (f1q, g11, g12, g22, e) == (1.0, 1.0 / 3.0, 0.5, 1.0, 1.0)
        return
    X = mpmath.mpf(x)

    def f1(y: mpmath.mpf) -> mpmath.mpf:
        return -mpmath.expm1(-y) / y

    ref = {
        "f1": f1(X),
        "g11": (1 - 2 * f1(X) + f1(2 * X)) / X**2,
        "g12": (f1(X) - f1(2 * X)) / X,
        "g22": f1(2 * X),
    }
    got = {"f1": f1q, "g11": g11, "g12": g12, "g22": g22}
    for k, r in ref.items():
        assert abs(got[k] - r) <= 5e-15 * abs(r), (k, got[k], r)


def test_speed_limit_below_boundary_speed_is_infeasible() -> None:
    sol = solve(START, GOAL, VEH, max_speed_m_s=1.5)
    assert sol.status == "infeasible"
    assert sol.trajectory is None
    assert "below the goal speed 2.0" in sol.message
    assert math.isnan(sol.cost)


def test_fixed_duration_breaking_limit_is_infeasible_not_wrong() -> None:
    sol = solve(START, GOAL, VEH, 1.0, max_speed_m_s=6.0)
    assert sol.status == "infeasible"
    assert sol.trajectory is None
    assert "fixed duration_s=1.0 breaks the limit" in sol.message


def test_speed_limit_binding_is_shortest_feasible() -> None:
    opt = solve(START, GOAL, VEH)
    sol = solve(START, GOAL, VEH, max_speed_m_s=5.0)
    assert opt.status == "ok"
    assert sol.status == "limit_binding"
    assert sol.duration_s > opt.duration_s
    assert sol.trajectory is not None
    assert sol.trajectory.max_speed()[0] == pytest.approx(5.0, rel=1e-12, abs=0)
    assert sol.trajectory.max_speed()[0] <= 5.0 * (1 + 1e-12)
    shorter = solve(START, GOAL, VEH, sol.duration_s * (1 - 1e-9))
    assert shorter.trajectory is not None
    assert shorter.trajectory.max_speed()[0] > 5.0


def test_loose_limit_returns_the_optimum() -> None:
    opt = solve(START, GOAL, VEH)
    sol = solve(START, GOAL, VEH, max_speed_m_s=20.0, max_thrust_n=100.0)
    assert sol.status == "ok"
    assert sol.duration_s == opt.duration_s
    assert sol.cost == opt.cost


def test_thrust_limit_binding() -> None:
    opt = solve(START, GOAL, VEH)
    assert opt.trajectory is not None
    peak = opt.trajectory.max_thrust()[0]
    sol = solve(START, GOAL, VEH, max_thrust_n=0.9 * peak)
    assert sol.status == "limit_binding"
    assert sol.trajectory is not None
    t = np.linspace(0.0, sol.duration_s, 4001)
    thrust = np.linalg.norm(sol.trajectory.sample(t).thrust, axis=1)
    assert thrust.max() <= 0.9 * peak * (1 + 1e-9)
    assert thrust.max() >= 0.9 * peak * (1 - 1e-6)


def test_thrust_limit_below_hover_is_infeasible() -> None:
    sol = solve(START, GOAL, VEH, max_thrust_n=1.388 * 9.81 * 0.5)
    assert sol.status == "infeasible"
    assert "no duration from" in sol.message


def test_no_gravity_no_time_weight_free_time_infeasible() -> None:
    veh = Vehicle(1.0, 0.1, 0.0, (0.0, 0.0, 0.0))
    sol = solve(START, GOAL, veh)
    assert sol.status == "infeasible"
    assert "no finite optimal duration" in sol.message
    assert solve(START, GOAL, veh, 3.0).status == "ok"


def test_start_equals_goal_hover_free_time() -> None:
    s = BoundaryState((1.0, 2.0, 3.0))
    sol = solve(s, s, VEH)
    assert sol.status == "infeasible"
    assert "nothing to fly" in sol.message
    fixed = solve(s, s, VEH, 2.0)
    assert fixed.status == "ok"
    assert fixed.trajectory is not None
    smp = fixed.trajectory.sample(np.linspace(0, 2, 11))
    np.testing.assert_allclose(smp.position, np.tile([1.0, 2.0, 3.0], (11, 1)), atol=1e-15)
    # hover thrust is m g, and the cost is (1/2 m^2 g^2 + C_I) tf
    np.testing.assert_allclose(smp.thrust, np.tile([0, 0, 1.388 * 9.81], (11, 1)), atol=1e-12)
    assert fixed.cost == pytest.approx((0.5 * (1.388 * 9.81) ** 2 + 10.0) * 2.0, rel=1e-14)


def test_auto_method_uses_long_haul_only_when_defect_small() -> None:
    sol = solve(FIREFLY_START, FIREFLY_GOAL, FIREFLY)
    assert sol.method == "long_haul"
    assert 0 < sol.boundary_defect_m <= LONG_HAUL_TOL_M
    exact = solve(FIREFLY_START, FIREFLY_GOAL, FIREFLY, method="exact")
    assert exact.method == "exact"
    assert exact.boundary_defect_m == 0.0
    assert sol.cost == pytest.approx(exact.cost, rel=1e-12)
    # Case 1 never qualifies (Q = 0.157)
    assert solve(START, GOAL, VEH).method == "exact"
    # With a tolerance below the defect, auto falls back to exact
    tight = solve(FIREFLY_START, FIREFLY_GOAL, FIREFLY, long_haul_tol_m=1e-12)
    assert tight.method == "exact"


def test_forced_long_haul_reports_its_defect_at_moderate_q() -> None:
    veh = Vehicle(1.0, 1.0, 1.0, (0.0, 0.0, -9.81))  # Q = tf
    sol = solve(START, GOAL, veh, 4.0, method="long_haul")
    assert sol.method == "long_haul"
    assert sol.trajectory is not None
    p_end, _ = sol.trajectory.state_at(4.0)
    err = float(np.linalg.norm(p_end - np.array(GOAL.position_m)))
    assert err > 1e-3  # visible at Q = 4
    assert sol.boundary_defect_m >= err * (1 - 1e-9)
    auto = solve(START, GOAL, veh, 4.0)
    assert auto.method == "exact"


def test_problem_round_trips_through_json_and_repr() -> None:
    sol = solve(FIREFLY_START, FIREFLY_GOAL, FIREFLY, max_speed_m_s=45.0)
    data = json.loads(sol.to_json())
    again = Problem.from_dict(data["problem"]).solve()
    assert again.duration_s == sol.duration_s
    assert again.cost == sol.cost
    ns: dict[str, object] = {}
    exec("from mavtraj.solver import *", ns)
    redo = eval(repr(sol.problem), ns)  # repr is a pasteable solve(...) call
    assert redo.duration_s == sol.duration_s
    assert "solve(BoundaryState(" in repr(sol)


def test_sample_clamps_and_rejects_nan() -> None:
    sol = solve(START, GOAL, VEH, 3.0)
    assert sol.trajectory is not None
    s = sol.trajectory.sample(np.array([-1.0, 0.0, 3.0, 5.0]))
    np.testing.assert_array_equal(s.t, [0.0, 0.0, 3.0, 3.0])
    np.testing.assert_allclose(s.position[0], START.position_m, atol=1e-14)
    np.testing.assert_allclose(s.position[3], GOAL.position_m, atol=1e-13)
    with pytest.raises(ValueError, match="sample times must be finite, got nan"):
        sol.trajectory.sample(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="1-D"):
        sol.trajectory.sample(np.zeros((2, 2)))


def test_solve_many_matches_solve_fixed_and_free() -> None:
    rng = np.random.default_rng(7)
    n = 64
    x0 = rng.normal(scale=5.0, size=(n, 6))
    xf = rng.normal(scale=5.0, size=(n, 6))
    tf = rng.uniform(0.5, 20.0, n)
    for veh in (VEH, Vehicle(2.0, 0.0, 1.0, (0, 0, 9.81)), Vehicle(1.0, 3.0, 5.0, (0, 0, -9.81))):
        fixed = solve_many(x0, xf, veh, tf)
        free = solve_many(x0, xf, veh)
        assert free.converged.all()
        for i in range(n):
            a, b = BoundaryState.from_array(x0[i]), BoundaryState.from_array(xf[i])
            s = solve(a, b, veh, float(tf[i]), method="exact")
            assert fixed.cost[i] == pytest.approx(s.cost, rel=1e-12)
            f = solve(a, b, veh, method="exact")
            assert free.duration_s[i] == pytest.approx(f.duration_s, rel=1e-10)
            assert free.cost[i] == pytest.approx(f.cost, rel=1e-12)


def test_wind_is_drag_on_air_relative_velocity() -> None:
    """Hover in a steady wind: holding position costs the drag force kd*|w| in thrust."""
    w = (3.0, -1.0, 0.0)
    veh = Vehicle(1.0, 0.5, 1.0, (0.0, 0.0, -9.81), wind_m_s=w)
    p = BoundaryState((0.0, 0.0, 0.0))
    sol = solve(p, p, veh, 5.0)
    assert sol.trajectory is not None
    s = sol.trajectory.sample(np.linspace(0, 5, 7))
    np.testing.assert_allclose(s.position, 0.0, atol=1e-12)
    # m a = T - kd (v - w) + m g = 0 with v = 0  =>  T = -kd w - m g
    np.testing.assert_allclose(s.thrust, np.tile([-1.5, 0.5, 9.81], (7, 1)), atol=1e-12)


def test_tilt_limit_binding_and_exact_at_the_ends() -> None:
    """The Case-1 vehicle needs ~55 deg of tilt on a free-time hop; 30 deg stretches it."""
    veh = Vehicle(1.388, 0.08, 10.0, (0.0, 0.0, 9.81))  # NED
    a, b = BoundaryState((0.0, 0.0, -2.0)), BoundaryState((10.0, 2.0, -5.0), (0.0, 2.0, 0.0))
    free = solve(a, b, veh)
    assert free.trajectory is not None
    assert free.trajectory.max_tilt()[0] > 50.0
    sol = solve(a, b, veh, max_tilt_deg=30.0)
    assert sol.status == "limit_binding"
    assert sol.trajectory is not None
    t = np.linspace(0.0, sol.duration_s, 20001)
    thrust = sol.trajectory.sample(t).thrust
    dense = np.degrees(np.arctan2(np.linalg.norm(thrust[:, :2], axis=1), -thrust[:, 2]))
    assert dense.max() <= 30.0 + 1e-9
    assert dense.max() >= 30.0 - 1e-6
    shorter = solve(a, b, veh, sol.duration_s * (1 - 1e-6))
    assert shorter.trajectory is not None
    assert shorter.trajectory.max_tilt()[0] > 30.0
    with pytest.raises(ValueError, match=r"max_tilt_deg must be in \(0, 90\) deg, got 90.0"):
        solve(a, b, veh, max_tilt_deg=90.0)
    with pytest.raises(ValueError, match="needs gravity"):
        solve(a, b, Vehicle(1.0, 0.1, 1.0, (0.0, 0.0, 0.0)), max_tilt_deg=30.0)

"""Independent cross-checks of mavtraj.solver: quadrature, ODE integration, a direct-transcription
QP, a duration grid, dense sampling, Remark 3, wind, and the drag-free cubic.

None of these compare the solver with itself: each recomputes the quantity by a different method
(tests/_reference) from the problem data and, at most, the solver's thrust history.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests._reference.mp_closed_form import cost_mp
from tests._reference.numerics import (
    cubic_min_energy,
    integrate_dynamics,
    quad_cost,
    simpson_cost,
)
from tests._reference.solver_io import sample, states, thrust_fn, vehicle
from tests._reference.transcription import solve_transcription

solver = pytest.importorskip("mavtraj.solver")
solve = solver.solve

# (name, x0, xf, m, kd, C_I, gravity vector, tf, wind)
PROBLEMS = [
    (
        "case1_fixed_kd",
        [-1.5, 0.0, 1.0, 1.0, 0.0, -1.0],
        [10.0, 2.0, 5.0, 0.0, 2.0, 0.0],
        1.388,
        0.08135543289028135,
        10.0,
        (0.0, 0.0, -9.81),
        2.6813,
        (0.0, 0.0, 0.0),
    ),
    (
        "tilted_gravity_3d",
        [3.0, -2.0, 7.0, -1.5, 2.5, 0.5],
        [-20.0, 15.0, 1.0, 2.0, -1.0, -3.0],
        4.2,
        1.7,
        3.0,
        (1.0, -2.0, -9.5),
        6.0,
        (0.0, 0.0, 0.0),
    ),
    (
        "high_drag_q30",
        [0.0, 0.0, 10.0, 5.0, 0.0, 0.0],
        [400.0, -100.0, 60.0, 0.0, 8.0, 1.0],
        2.0,
        1.5,
        20.0,
        (0.0, 0.0, -9.81),
        40.0,
        (0.0, 0.0, 0.0),
    ),
    (
        "case2_firefly",
        [-1.5, 0.0, 10.0, 30.0, 5.0, 3.0],
        [17810.0, 26370.0, 3645.0, 4.0, 32.0, 0.0],
        930.0,
        33.89062716162314,
        10.0,
        (0.0, 0.0, -9.81),
        736.3341511862307,
        (0.0, 0.0, 0.0),
    ),
    (
        "windy_ned",
        [0.0, 0.0, -5.0, 0.0, 0.0, 0.0],
        [30.0, -12.0, -25.0, 1.0, 0.0, 0.0],
        1.5,
        0.4,
        8.0,
        (0.0, 0.0, 9.81),
        7.0,
        (6.0, -3.0, 0.5),
    ),
]
IDS = [p[0] for p in PROBLEMS]


def _solve(p: tuple, **kw: object):
    _, x0, xf, m, kd, ci, g, tf, w = p
    start, goal = states(x0, xf)
    kw.setdefault("duration_s", tf)
    kw.setdefault("method", "exact")
    return solve(start, goal, vehicle(m, kd, ci, g, wind=w), **kw)


def _scale(x0: list, xf: list, tf: float) -> float:
    """Distance scale of a problem: the straight line, or the speed·time if that is larger."""
    dist = math.dist(x0[:3], xf[:3])
    return max(dist, tf * max(np.linalg.norm(x0[3:]), np.linalg.norm(xf[3:])), 1.0)


@pytest.mark.parametrize("p", PROBLEMS, ids=IDS)
def test_cost_equals_quadrature_of_thrust(p: tuple) -> None:
    sol = _solve(p)
    tf, ci = p[7], p[5]
    # adaptive Gauss-Kronrod asked for 1e-13: agreement to 1e-11 leaves room for its own error
    jq = quad_cost(thrust_fn(sol), tf, ci)
    assert sol.cost == pytest.approx(jq, rel=1e-11)
    # composite Simpson on 20001 samples: error (h/τ)^4/180 with τ = min(tf, m/kd)
    # boundary-layer width; ≤ 1e-10 for every problem here
    t = np.linspace(0.0, tf, 20001)
    js = simpson_cost(sample(sol, t).thrust, t, ci)
    assert sol.cost == pytest.approx(js, rel=1e-10)


@pytest.mark.parametrize("p", PROBLEMS, ids=IDS)
def test_ode_under_solver_thrust_reaches_goal(p: tuple) -> None:
    _, x0, xf, m, kd, _ci, g, tf, w = p
    sol = _solve(p)
    scale = _scale(x0, xf, tf)
    xend = integrate_dynamics(
        thrust_fn(sol), x0, m, kd, g, tf, wind=w, rtol=1e-10, atol_scale=scale
    )
    # DOP853 at rtol 1e-10 over the flight: global error ~1e-9 of the scale (measured
    # ~1e-11); the bound 1e-8 of the scale (and of scale/tf for velocity) is what it guarantees.
    assert np.max(np.abs(xend[:3] - np.asarray(xf[:3]))) <= 1e-8 * scale
    assert np.max(np.abs(xend[3:] - np.asarray(xf[3:]))) <= 1e-8 * scale / tf
    # the solver's own samples agree with the integrated path midway too
    xmid = integrate_dynamics(thrust_fn(sol), x0, m, kd, g, tf / 2, wind=w, atol_scale=scale)
    s = sample(sol, [tf / 2])
    assert np.max(np.abs(s.position[0] - xmid[:3])) <= 1e-8 * scale
    assert np.max(np.abs(s.velocity[0] - xmid[3:])) <= 1e-8 * scale / tf
    # and acceleration is dv/dt of the model: (T - kd (v - w))/m + g
    sm = sample(sol, np.linspace(0, tf, 9))
    acc = (sm.thrust - kd * (sm.velocity - np.asarray(w))) / m + np.asarray(g)
    assert np.max(np.abs(sm.acceleration - acc)) <= 1e-9 * np.max(np.abs(acc)) + 1e-12


@pytest.mark.parametrize("p", PROBLEMS, ids=IDS)
def test_direct_transcription_converges_to_solver_cost(p: tuple) -> None:
    _, x0, xf, m, kd, ci, g, tf, w = p
    sol = _solve(p)
    ns = [100, 200, 400, 800]
    res = [solve_transcription(x0, xf, m, kd, ci, g, tf, n, wind=w) for n in ns]
    errs = np.array([(r.cost - sol.cost) / sol.cost for r in res])
    # a piecewise-constant thrust is admissible, so the QP optimum bounds J* from above
    assert np.all(errs > -1e-13), errs
    rates = np.log2(errs[:-1] / errs[1:])
    # O(h²): the last doubling (resolved boundary layers) must show a rate ≈ 2
    assert 1.8 <= rates[-1] <= 2.2, (errs, rates)
    assert errs[-1] <= 2e-3
    # Richardson on the last pair cancels the h² term; what is left is O(h⁴)
    rich = (4 * res[-1].cost - res[-2].cost) / 3
    assert rich == pytest.approx(sol.cost, rel=max(1e-9, errs[-1] ** 2 * 10))
    # the QP's nodal states approach the solver's path at the same O(h²)
    scale = _scale(x0, xf, tf)
    perr = np.array(
        [np.max(np.abs(r.position - sample(sol, r.t_nodes).position)) / scale for r in res]
    )
    prates = np.log2(perr[:-1] / perr[1:])
    assert 1.8 <= prates[-1] <= 2.2, (perr, prates)
    assert perr[-1] <= 1e-4


@pytest.mark.parametrize("p", PROBLEMS[:3] + PROBLEMS[4:], ids=IDS[:3] + IDS[4:])
def test_free_time_is_grid_minimum(p: tuple) -> None:
    _, x0, xf, m, kd, ci, g, _tf, w = p
    sol = _solve(p, duration_s=None)
    tf_opt = sol.duration_s
    grid = np.linspace(0.7 * tf_opt, 1.4 * tf_opt, 141)  # spacing 0.5 % of tf_opt
    # J(tf) at each grid duration from the independent mpmath closed form
    j_grid = np.array([float(cost_mp(x0, xf, m, kd, ci, g, t, wind=w, dps=30)) for t in grid])
    j_opt = float(cost_mp(x0, xf, m, kd, ci, g, tf_opt, wind=w, dps=30))
    assert j_opt <= j_grid.min() * (1 + 1e-14)
    spacing = grid[1] - grid[0]
    assert abs(grid[np.argmin(j_grid)] - tf_opt) <= spacing
    assert sol.cost == pytest.approx(j_opt, rel=1e-11)


def test_free_time_is_grid_minimum_case2() -> None:
    p = PROBLEMS[3]
    _, x0, xf, m, kd, ci, g, _tf, _w = p
    sol = _solve(p, duration_s=None)
    grid = np.linspace(0.8 * sol.duration_s, 1.25 * sol.duration_s, 91)
    j_grid = np.array([float(cost_mp(x0, xf, m, kd, ci, g, t, dps=30)) for t in grid])
    j_opt = float(cost_mp(x0, xf, m, kd, ci, g, sol.duration_s, dps=30))
    assert j_opt <= j_grid.min() * (1 + 1e-14)
    assert abs(grid[np.argmin(j_grid)] - sol.duration_s) <= grid[1] - grid[0]


@pytest.mark.parametrize("p", PROBLEMS, ids=IDS)
def test_peaks_agree_with_dense_sampling(p: tuple) -> None:
    tf = p[7]
    sol = _solve(p)
    t = np.linspace(0.0, tf, 200001)
    s = sample(sol, t)
    speed = np.linalg.norm(s.velocity, axis=1)
    thrust = np.linalg.norm(s.thrust, axis=1)
    vmax, tv = sol.trajectory.max_speed()
    tmax, tt = sol.trajectory.max_thrust()
    # the true peak can only exceed the sampled one, by ≤ ½|f''| h² (h = tf/2e5) ~ 1e-10 rel
    assert vmax >= speed.max() * (1 - 1e-12)
    assert vmax <= speed.max() * (1 + 1e-8)
    assert tmax >= thrust.max() * (1 - 1e-12)
    assert tmax <= thrust.max() * (1 + 1e-8)
    # and the reported times are where those values occur
    s_at = sample(sol, [tv, tt])
    assert np.linalg.norm(s_at.velocity[0]) == pytest.approx(vmax, rel=1e-12)
    assert np.linalg.norm(s_at.thrust[1]) == pytest.approx(tmax, rel=1e-12)


@pytest.mark.parametrize("p", PROBLEMS, ids=IDS)
@pytest.mark.parametrize("kind", ["speed", "thrust"])
def test_remark3_limit_binds_exactly(p: tuple, kind: str) -> None:
    free = _solve(p, duration_s=None)
    if kind == "speed":
        peak0 = free.trajectory.max_speed()[0]
        # below the free optimum's peak, above the boundary speeds → must bind
        v_bc = max(np.linalg.norm(p[1][3:]), np.linalg.norm(p[2][3:]))
        limit = v_bc + 0.8 * (peak0 - v_bc)
        sol = _solve(p, duration_s=None, max_speed_m_s=limit)
    else:
        peak0 = free.trajectory.max_thrust()[0]
        limit = 0.97 * peak0
        sol = _solve(p, duration_s=None, max_thrust_n=limit)
    if kind == "thrust" and sol.status == "infeasible":
        pytest.skip(f"thrust limit {limit:.4g} N infeasible here: {sol.message}")
    assert sol.status == "limit_binding", sol.message

    def peak(s):
        tr = s.trajectory
        return tr.max_speed()[0] if kind == "speed" else tr.max_thrust()[0]

    assert peak(sol) == pytest.approx(limit, rel=1e-9)
    # dense samples respect the limit
    t = np.linspace(0.0, sol.duration_s, 50001)
    ss = sample(sol, t)
    vals = np.linalg.norm(ss.velocity if kind == "speed" else ss.thrust, axis=1)
    assert vals.max() <= limit * (1 + 1e-9)
    # a slightly shorter flight violates it (speed rises as tf shrinks: that is Remark 3)
    if kind == "speed":
        shorter = _solve(p, duration_s=sol.duration_s * (1 - 1e-6))
        assert peak(shorter) > limit
    # a binding limit slows the flight down: longer than the unconstrained optimum
    assert sol.duration_s > free.duration_s
    assert sol.cost > free.cost


@pytest.mark.parametrize("wind", [(6.0, -3.0, 0.5), (-15.0, 0.0, 0.0), (0.0, 0.0, 0.0)])
def test_wind_matches_independent_transcription_and_mp(wind: tuple) -> None:
    x0 = [0.0, 0.0, 2.0, 1.0, 0.0, 0.0]
    xf = [40.0, 10.0, 12.0, 0.0, 3.0, 0.0]
    m, kd, ci, g, tf = 2.5, 0.9, 5.0, (0.0, 0.0, -9.81), 8.0
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(m, kd, ci, g, wind=wind), duration_s=tf, method="exact")
    jmp = float(cost_mp(x0, xf, m, kd, ci, g, tf, wind=wind, dps=50))
    assert sol.cost == pytest.approx(jmp, rel=1e-12)
    r1 = solve_transcription(x0, xf, m, kd, ci, g, tf, 400, wind=wind)
    r2 = solve_transcription(x0, xf, m, kd, ci, g, tf, 800, wind=wind)
    assert (4 * r2.cost - r1.cost) / 3 == pytest.approx(sol.cost, rel=1e-9)
    # wind must matter: the no-wind cost differs (the comparison above would not be vacuous)
    if any(wind):
        calm = solve(start, goal, vehicle(m, kd, ci, g), duration_s=tf, method="exact")
        assert abs(calm.cost - sol.cost) > 1e-3 * sol.cost
    xend = integrate_dynamics(thrust_fn(sol), x0, m, kd, g, tf, wind=wind, atol_scale=50.0)
    assert np.max(np.abs(xend - np.asarray(xf))) <= 1e-8 * 50.0


@pytest.mark.parametrize(
    ("x0", "xf", "tf"),
    [
        ([-1.5, 0.0, 1.0, 1.0, 0.0, -1.0], [10.0, 2.0, 5.0, 0.0, 2.0, 0.0], 2.6813),
        ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [1e4, -3e3, 50.0, 0.0, 0.0, 0.0], 300.0),
        ([5.0, 5.0, 5.0, 3.0, -2.0, 1.0], [5.0, 5.0, 5.0, -3.0, 2.0, -1.0], 0.01),
    ],
)
def test_no_drag_is_the_minimum_energy_cubic(x0: list, xf: list, tf: float) -> None:
    m, ci, g = 1.7, 4.0, np.array([0.0, 0.0, -9.81])
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(m, 0.0, ci, tuple(g)), duration_s=tf)
    assert sol.characteristic_q == 0.0
    t = np.linspace(0.0, tf, 101)
    p, v, a = cubic_min_energy(x0, xf, tf, t)
    s = sample(sol, t)
    scale = _scale(x0, xf, tf)
    # "exactly" up to float64 rounding of polynomials of this size: 1e-13 of the scale
    assert np.max(np.abs(s.position - p)) <= 1e-13 * scale
    assert np.max(np.abs(s.velocity - v)) <= 1e-13 * scale / tf
    assert np.max(np.abs(s.acceleration - a)) <= 1e-13 * scale / tf**2
    thrust = m * (a - g)
    assert np.max(np.abs(s.thrust - thrust)) <= 1e-13 * (np.max(np.abs(thrust)))
    # J of the cubic: ∫½|m(a - g)|² dt + C_I tf, a linear in t → exact Simpson on 3 points
    tt = np.array([0.0, tf / 2, tf])
    _, _, a3 = cubic_min_energy(x0, xf, tf, tt)
    f = 0.5 * np.sum((m * (a3 - g)) ** 2, axis=1)
    j_cubic = tf / 6 * (f[0] + 4 * f[1] + f[2]) + ci * tf
    assert sol.cost == pytest.approx(j_cubic, rel=1e-13)


def test_gravity_frame_mirror_ned_equals_enu() -> None:
    # The solver is frame-agnostic: mirroring z (ENU → NED-like, gravity (0,0,+g)) mirrors
    # the path and leaves the cost unchanged.
    x0 = [1.0, 2.0, 3.0, 0.5, -0.5, 1.0]
    xf = [20.0, -4.0, 15.0, 0.0, 1.0, -1.0]
    flip = np.array([1, 1, -1, 1, 1, -1], float)
    m, kd, ci, tf = 1.2, 0.3, 6.0, 4.0
    s_up, g_up = states(x0, xf)
    s_dn, g_dn = states(list(np.multiply(x0, flip)), list(np.multiply(xf, flip)))
    up = solve(s_up, g_up, vehicle(m, kd, ci, (0.0, 0.0, -9.81)), duration_s=tf)
    dn = solve(s_dn, g_dn, vehicle(m, kd, ci, (0.0, 0.0, 9.81)), duration_s=tf)
    assert dn.cost == pytest.approx(up.cost, rel=1e-14)
    t = np.linspace(0.0, tf, 11)
    assert np.allclose(
        sample(dn, t).position, sample(up, t).position * flip[:3], rtol=0, atol=1e-12
    )
    assert np.allclose(sample(dn, t).thrust, sample(up, t).thrust * flip[:3], rtol=0, atol=1e-12)


# --- findings: small flights at high drag, degenerate rows in a batch -----------------------


@pytest.mark.parametrize("free", [True, False])
def test_auto_method_meets_relative_boundary_tolerance_on_small_flight(free: bool) -> None:
    # A 0.4 mm hop at Q ≈ 12.7 (m = 1 kg, kd = 354 kg/s): the long-haul defect is
    # 2.75e-9 m, below an absolute 1e-6 m tolerance but 7e-6 of the flight's size. The
    # issue asks for boundary conditions within 1e-9 of the distance and cost to ~1e-12:
    # "auto" must then pick the exact method (or the defect tolerance must be relative).
    x0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    xf = [0.0, 0.0, 0.0, 0.0, 0.0, 0.297]
    m, kd, ci, g = 1.0, 354.0, 0.0, (0.0, 0.0, -9.81)
    start, goal = states(x0, xf)
    veh = vehicle(m, kd, ci, g)
    tf = 0.03592260228923104  # the exact free-time optimum (mpmath: H(tf) = 0)
    sol = solve(start, goal, veh) if free else solve(start, goal, veh, duration_s=tf)
    exact = solve(start, goal, veh, duration_s=None if free else tf, method="exact")
    jmp = float(cost_mp(x0, xf, m, kd, ci, g, sol.duration_s, dps=50))
    assert sol.cost == pytest.approx(jmp, rel=1e-12), (sol.method, sol.boundary_defect_m)
    assert sol.cost == pytest.approx(exact.cost, rel=1e-12)
    path = sample(exact, np.linspace(0, exact.duration_s, 201)).position
    size = float(np.max(np.abs(path - path[0])))  # the flight's extent, ~4e-4 m
    assert sol.boundary_defect_m <= 1e-9 * size


def test_solve_many_with_a_degenerate_row_does_not_raise() -> None:
    # a batch row with start == goal at rest has no flight (optimal duration 0); the
    # other rows must still be solved, and no RuntimeWarning must escape (filterwarnings=error)
    m, kd, ci, g = 1.0, 0.2, 5.0, (0.0, 0.0, -9.81)
    starts = np.array([[0.0] * 6, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    goals = np.array([[0.0] * 6, [10.0, 0.0, 2.0, 0.0, 0.0, 0.0]])
    veh = vehicle(m, kd, ci, g)
    batch = solver.solve_many(starts, goals, veh, duration_s=None)
    start, goal = states(list(starts[1]), list(goals[1]))
    one = solve(start, goal, veh, method="exact")
    assert batch.cost[1] == pytest.approx(one.cost, rel=1e-12)
    assert batch.duration_s[1] == pytest.approx(one.duration_s, rel=1e-10)


def test_zero_gravity_zero_time_weight_with_wind_has_finite_optimum() -> None:
    # g = 0 and C_I = 0, but drag on a 3 m/s wind makes holding still cost ½|kd w|² per
    # second, so J(tf) has a finite minimum (mpmath: J(5 s) = 5.90, J(10 s) = 5.81,
    # J(20 s) = 15.8). Valid input: must not raise, and must find that minimum.
    x0 = [0.0] * 6
    xf = [10.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    m, kd, ci, g, w = 1.0, 0.5, 0.0, (0.0, 0.0, 0.0), (3.0, 0.0, 0.0)
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(m, kd, ci, g, wind=w))
    assert sol.status == "ok", sol.message
    grid = np.linspace(2.0, 20.0, 181)
    j_grid = np.array([float(cost_mp(x0, xf, m, kd, ci, g, t, wind=w, dps=30)) for t in grid])
    assert abs(sol.duration_s - grid[np.argmin(j_grid)]) <= grid[1] - grid[0]
    j_opt = float(cost_mp(x0, xf, m, kd, ci, g, sol.duration_s, wind=w, dps=30))
    assert j_opt <= j_grid.min() * (1 + 1e-14)
    assert sol.cost == pytest.approx(j_opt, rel=1e-11)
    batch = solver.solve_many(np.array([x0]), np.array([xf]), vehicle(m, kd, ci, g, wind=w))
    assert batch.duration_s[0] == pytest.approx(sol.duration_s, rel=1e-8)


@pytest.mark.parametrize("wind", [(0.0, 0.0, 0.0), (5.0, -2.0, 1.0)])
@pytest.mark.parametrize("q", [4.0, 8.0, 30.0])
def test_long_haul_reported_defect_is_the_actual_miss(wind: tuple, q: float) -> None:
    # the long-haul plan misses the boundary states by e^{-Q}-small amounts; what it reports
    # must be what the sampled trajectory actually misses by (max over both ends), and its
    # cost must agree with the independent mpmath J to the same relative order
    x0 = [0.0, 0.0, 10.0, 3.0, 0.0, 0.0]
    xf = [300.0, 80.0, 40.0, 0.0, 4.0, 0.0]
    m, ci, g, tf = 2.0, 10.0, (0.0, 0.0, -9.81), 40.0
    kd = q * m / tf
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(m, kd, ci, g, wind=wind), duration_s=tf, method="long_haul")
    assert sol.method == "long_haul"
    s = sample(sol, [0.0, tf])
    miss = max(
        float(np.linalg.norm(s.position[0] - np.asarray(x0[:3]))),
        float(np.linalg.norm(s.position[1] - np.asarray(xf[:3]))),
    )
    # float64 rounding of ~300 m coordinates: ~1e-13 m
    assert miss == pytest.approx(sol.boundary_defect_m, rel=1e-6, abs=1e-12)
    assert miss > 0.0
    dist = math.dist(x0[:3], xf[:3])
    assert sol.boundary_defect_m <= 10 * math.exp(-q) * (dist + tf * 5.0)
    jmp = float(cost_mp(x0, xf, m, kd, ci, g, tf, wind=wind, dps=40))
    # the approximation's cost error is O(e^{-Q}) relative
    assert abs(sol.cost - jmp) <= 10 * math.exp(-q) * jmp + 1e-12 * jmp


@pytest.mark.parametrize("q", [5.0, 30.0, 300.0])
def test_long_haul_peaks_agree_with_dense_sampling(q: float) -> None:
    x0 = [0.0, 0.0, 10.0, 3.0, 0.0, 0.0]
    xf = [300.0, 80.0, 40.0, 0.0, 4.0, 0.0]
    m, ci, g, tf = 2.0, 10.0, (0.0, 0.0, -9.81), 40.0
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(m, q * m / tf, ci, g), duration_s=tf, method="long_haul")
    t = np.linspace(0.0, tf, 400001)
    ss = sample(sol, t)
    speed = np.linalg.norm(ss.velocity, axis=1)
    thrust = np.linalg.norm(ss.thrust, axis=1)
    vmax, _ = sol.trajectory.max_speed()
    tmax, _ = sol.trajectory.max_thrust()
    assert speed.max() * (1 - 1e-12) <= vmax <= speed.max() * (1 + 1e-7)
    assert thrust.max() * (1 - 1e-12) <= tmax <= thrust.max() * (1 + 1e-7)


def test_free_time_finds_the_global_minimum_when_there_are_two() -> None:
    # J*(tf) is not always unimodal: here (found by Hypothesis) it has a global minimum at
    # tf = 0.12930 s (J = 1.09439) and a shallow local one at 0.55219 s (J = 5.50242), with a
    # local maximum near 0.50 s in between. Both values checked with the mpmath closed form
    # and the direct-transcription QP (Richardson N = 400/800: 1.0943937131680).
    x0 = [0.0, 0.0, 1.402, 0.0, 0.0, 7.246]
    xf = [0.0, 0.0, 1.999, 0.0, 0.0, 2.364]
    m, kd, ci, g = 10**-0.75, 0.3651741272548377, 3.0, (0.0, 0.0, -9.81)
    grid = np.linspace(0.05, 1.5, 291)
    j_grid = np.array([float(cost_mp(x0, xf, m, kd, ci, g, t, dps=30)) for t in grid])
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(m, kd, ci, g), method="exact")
    assert sol.status == "ok"
    assert sol.cost <= j_grid.min() * (1 + 1e-12), (sol.duration_s, sol.cost)
    assert sol.duration_s == pytest.approx(0.12930022721231604, rel=1e-6)
    batch = solver.solve_many(np.array([x0]), np.array([xf]), vehicle(m, kd, ci, g))
    assert batch.cost[0] <= j_grid.min() * (1 + 1e-12), (batch.duration_s[0], batch.cost[0])


@pytest.mark.parametrize("wind", [(0.0, 0.0, 0.0), (0.0, 0.0, -0.973)])
def test_peak_speed_of_extreme_q_long_haul_plan(wind: tuple) -> None:
    # Found by Hypothesis: rest-to-rest 134 m climb, m = 1 kg, kd = 356 kg/s, C_I = 0, speed
    # limit 1 m/s. The plan is long-haul at Q ≈ 5e4 (cruise at ~0.96-1 m/s reached within
    # ~0.01 s), yet max_speed() must report the true peak and the limit must hold at dense
    # samples. (Q = 3.5e4 was fine; Q ≥ ~4.8e4 returned (0.0, 0.0), wind or not.)
    x0 = [0.0] * 6
    xf = [0.0, 0.0, 133.951, 0.0, 0.0, 0.0]
    start, goal = states(x0, xf)
    veh = vehicle(1.0, 356.0, 0.0, (0.0, 0.0, -9.81), wind=wind)
    for kw in ({"duration_s": 140.0}, {"max_speed_m_s": 1.0}):
        sol = solve(start, goal, veh, **kw)
        assert sol.status != "infeasible", sol.message
        t = np.linspace(0.0, sol.duration_s, 400001)
        speed = np.linalg.norm(sample(sol, t).velocity, axis=1)
        vmax, tv = sol.trajectory.max_speed()
        assert vmax >= speed.max() * (1 - 1e-12), (sol.method, vmax, tv, speed.max())
        if "max_speed_m_s" in kw:
            assert speed.max() <= 1.0 * (1 + 1e-9), (sol.method, sol.duration_s)


def test_free_time_small_flight_without_time_weight_has_an_optimum() -> None:
    # Found by Hypothesis: a 7 mm hop, kd = 0, C_I = 0, gravity on. J(tf) → ∞ at both ends
    # (energy ∝ 1/tf³ at 0, hover cost ½ m²g² tf at ∞), so a finite optimum exists: the
    # mpmath closed form has J = 5.4638 at tf ≈ 0.0192 s on a log grid.
    x0 = [0.0, 0.0, -0.007, 0.0, 0.0, 0.302]
    xf = [0.001, 0.001, 0.0, 0.0, 0.0, 0.482]
    m, kd, ci, g = 1.0, 0.0, 0.0, (0.0, 0.0, -9.81)
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(m, kd, ci, g))
    assert sol.status == "ok", sol.message
    grid = np.geomspace(1e-4, 10.0, 301)
    j_grid = np.array([float(cost_mp(x0, xf, m, kd, ci, g, t, dps=30)) for t in grid])
    assert sol.cost <= j_grid.min() * (1 + 1e-12)
    assert sol.cost == pytest.approx(
        float(cost_mp(x0, xf, m, kd, ci, g, sol.duration_s)), rel=1e-11
    )


TILTED_G = (0.0, 5.87331084309411, -6.254984087912343)


def test_free_time_global_minimum_drag_free_tilted_gravity() -> None:
    # Found by Hypothesis: kd = 0, C_I = 0, a tilted gravity vector. J*(tf) has local minima at
    # tf ≈ 1.029 s (J = 350.395) and ≈ 3.398 s (J = 356.842) on an mpmath grid; the free-time
    # answer must be the global one.
    x0 = [-13.373, 0.0, 0.0, 0.0, 6.423, -13.373]
    xf = [-13.373, 0.0, -8.975, 0.0, 6.423, -8.975]
    start, goal = states(x0, xf)
    veh = vehicle(1.0, 0.0, 0.0, TILTED_G)
    grid = np.geomspace(0.2, 20.0, 401)
    j_grid = np.array([float(cost_mp(x0, xf, 1.0, 0.0, 0.0, TILTED_G, t, dps=30)) for t in grid])
    sol = solve(start, goal, veh)
    assert sol.status == "ok", sol.message
    assert sol.cost <= j_grid.min() * (1 + 1e-12), (sol.duration_s, sol.cost)
    batch = solver.solve_many(np.array([x0]), np.array([xf]), veh)
    assert batch.cost[0] <= j_grid.min() * (1 + 1e-12), (batch.duration_s[0], batch.cost[0])


def test_free_time_solve_finds_the_optimum_that_solve_many_finds() -> None:
    # Found by Hypothesis: kd = 0, C_I = 0, tilted gravity, a 10.5 m flight. J*(tf) has one
    # minimum (tf ≈ 0.962 s, J ≈ 224.53 on an mpmath grid; solve_many returns it), but solve
    # answered "infeasible: no finite optimal duration found (dJ/dtf does not change sign)".
    x0 = [-13.372, 0.0, 0.0, 0.0, 5.082, -13.372]
    xf = [-13.372, 0.0, -10.545, 0.0, 5.082, -10.545]
    start, goal = states(x0, xf)
    veh = vehicle(1.0, 0.0, 0.0, TILTED_G)
    sol = solve(start, goal, veh)
    assert sol.status == "ok", sol.message
    batch = solver.solve_many(np.array([x0]), np.array([xf]), veh)
    assert sol.duration_s == pytest.approx(batch.duration_s[0], rel=1e-7)
    assert sol.cost == pytest.approx(batch.cost[0], rel=1e-12)
    j_opt = float(cost_mp(x0, xf, 1.0, 0.0, 0.0, TILTED_G, sol.duration_s, dps=30))
    for f in (1 - 1e-4, 1 + 1e-4):
        assert float(cost_mp(x0, xf, 1.0, 0.0, 0.0, TILTED_G, sol.duration_s * f, dps=30)) >= j_opt


def test_aero_rule_without_time_pressure_has_no_optimum() -> None:
    # g = 0, C_I = 0, no wind, the paper's drag rule: J_b(tf) = ∫½|u|² only, which falls to 0
    # as tf → ∞, so there is no finite optimum; with a fixed kd the solver says so
    # ("infeasible"), with the rule it returned "ok" at tf = 6.6e36 s.
    start, goal = states([0.0] * 6, [10.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    fixed = solve(start, goal, vehicle(1.0, 0.1, 0.0, (0.0, 0.0, 0.0)))
    assert fixed.status == "infeasible"
    rule = solve(start, goal, vehicle(1.0, 0.0, 0.0, (0.0, 0.0, 0.0), aero=(0.3, 0.35, 1.225)))
    assert rule.status == "infeasible", (rule.duration_s, rule.cost)
    assert rule.trajectory is None


def test_max_tilt_beyond_90_degrees_is_not_at_an_end() -> None:
    # kd = 0, so the thrust is m(a - g) of the classic cubic (written out independently):
    # a 1.635 m rest-to-rest sideways move while accelerating downward at 2 g, in 1 s.
    # T(t) runs from (9.81, 0, -9.81) to (-9.81, 0, -9.81) through (0, 0, -9.81): tilt 135°
    # at both ends, 180° (pointing straight down) at t = 0.5 s. The end-point argument
    # (convex cone) only holds for angles below 90°.
    x0 = [0.0] * 6
    xf = [1.635, 0.0, -9.81, 0.0, 0.0, -19.62]
    g = np.array([0.0, 0.0, -9.81])
    start, goal = states(x0, xf)
    sol = solve(start, goal, vehicle(1.0, 0.0, 10.0, tuple(g)), duration_s=1.0)
    t = np.linspace(0.0, 1.0, 10001)
    _, _, a = cubic_min_energy(x0, xf, 1.0, t)
    thrust = a - g
    along = -thrust @ (g / 9.81)
    across = np.linalg.norm(thrust - np.outer(along, -g / 9.81), axis=1)
    tilt = np.degrees(np.arctan2(across, along))
    assert tilt.max() == pytest.approx(180.0, abs=1e-9)
    peak, when = sol.trajectory.max_tilt()
    assert peak == pytest.approx(tilt.max(), abs=1e-6), (peak, when)


def _thrust_feasible_grid(start, goal, veh, limit: float, lo: float, hi: float) -> list:
    out = []
    for t in np.geomspace(lo, hi, 400):
        s = solve(start, goal, veh, duration_s=float(t), method="exact")
        if s.trajectory.max_thrust()[0] <= limit:
            out.append((float(t), s.cost))
    return out


def test_thrust_limit_infeasible_although_a_window_of_durations_is_feasible() -> None:
    # Found by Hypothesis: the limit (0.75 × the free optimum's peak, 5.276 N) is below the
    # hover thrust m|g| = 6.32 N, so long flights can't meet it, but short, partly ballistic
    # ones can: fixed-duration solves in tf ∈ [0.082, 0.106] s peak below the limit
    # (cheapest J = 0.7513 at 0.0822 s). The solver answered "infeasible: no duration up to
    # 1.5e11 s respects the limits".
    start, goal = states([0.0, 0.0, -0.005, 0.002, 0.0, 0.0], [0.0, 0.0, 0.004, 0.0, 0.013, 0.183])
    veh = vehicle(1.0, 0.0, 0.0, (0.0, 2.0, 6.0))
    limit = 5.276045668664458
    feasible = _thrust_feasible_grid(start, goal, veh, limit, 1e-3, 10.0)
    assert feasible  # the independent scan: such durations exist
    sol = solve(start, goal, veh, max_thrust_n=limit)
    assert sol.status != "infeasible", sol.message
    assert sol.trajectory.max_thrust()[0] <= limit * (1 + 1e-9)
    assert sol.cost <= min(j for _, j in feasible) * (1 + 1e-9)


def test_thrust_limit_answer_is_the_cheapest_feasible_duration() -> None:
    # Found by Hypothesis: with kd = 50 kg/s and an updraft, the feasible durations under
    # max_thrust_n = 24.94 N (0.75 × the free optimum's peak) are not one interval: a window
    # *shorter* than the free optimum (0.0108 s) is feasible too, from 0.0082 s, with
    # J = 2.014 at 0.0086 s; the solver stretched to 0.0326 s, J = 2.433.
    start, goal = states([0.0, 0.0, -0.001, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.225])
    veh = vehicle(1.0, 50.0, 0.0, (0.0, 0.0, -9.81), wind=(0.0, 0.0, 0.404))
    free = solve(start, goal, veh)
    limit = 0.75 * free.trajectory.max_thrust()[0]
    feasible = _thrust_feasible_grid(start, goal, veh, limit, 1e-4, 1.0)
    sol = solve(start, goal, veh, max_thrust_n=limit)
    assert sol.status == "limit_binding"
    assert sol.cost <= min(j for _, j in feasible) * (1 + 1e-9), (sol.duration_s, sol.cost)


def test_thrust_limit_picks_the_near_window_not_a_far_one() -> None:
    # Found by Hypothesis, a realistic case: 1 kg, no drag, C_I = 1, a 3.47 m sideways move
    # ending at 6.93 m/s. Free optimum tf = 0.9099 s, J = 71.868, peak thrust 13.945 N.
    # Under max_thrust_n = 12.2022 N (0.875 × that peak) the feasible durations form two
    # windows, [0.995, 1.023] s and [2.798, ∞) s (fixed-duration scan; the plan at 0.9954 s
    # peaks at 12.102 N by dense sampling, J = 73.004 by mpmath). The solver returned the far
    # window, tf = 2.7913 s, J = 156.31: more than twice the cost.
    start, goal = states([0.0, 3.469, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, -6.928, 0.0])
    veh = vehicle(1.0, 0.0, 1.0, 9.81)
    limit = 12.202162846192472
    feasible = _thrust_feasible_grid(start, goal, veh, limit, 0.1, 10.0)
    best_t, best_j = min(feasible, key=lambda f: f[1])
    assert best_t < 1.1
    sol = solve(start, goal, veh, max_thrust_n=limit)
    assert sol.status == "limit_binding"
    assert sol.trajectory.max_thrust()[0] <= limit * (1 + 1e-9)
    assert sol.cost <= best_j * (1 + 1e-9), (sol.duration_s, sol.cost, best_t, best_j)


def test_free_time_short_takeoff_with_usual_time_weight_has_an_optimum() -> None:
    # Found by Hypothesis with drone-like inputs: from rest to 8 mm away at 0.71 m/s, C_I = 13.
    # mpmath grid minimum J = 12.521 near tf = 0.028 s; solve_many finds tf = 0.02803 s.
    x0 = [0.0] * 6
    xf = [0.008, 0.0, 0.0, 0.711, 0.0, 0.054]
    start, goal = states(x0, xf)
    veh = vehicle(1.0, 0.0, 13.0, 9.81)
    sol = solve(start, goal, veh)
    assert sol.status == "ok", sol.message
    grid = np.geomspace(1e-3, 10.0, 400)
    j_grid = np.array(
        [float(cost_mp(x0, xf, 1.0, 0.0, 13.0, (0, 0, -9.81), t, dps=30)) for t in grid]
    )
    assert sol.cost <= j_grid.min() * (1 + 1e-12)


@pytest.mark.parametrize("ci", [1e-200, 1e-300, 2.2250738585072014e-308])
def test_tiny_time_weight_without_gravity_does_not_raise(ci: float) -> None:
    # Found by Hypothesis after the 5388bd7 fixes: C_I tiny but positive, g = 0, kd = 0.
    # The optimum is at tf ~ C_I^(-1/4) (1e50-1e77 s): a plan or an "infeasible" status are
    # both fine answers, an OverflowError from the drag-free quartic seeds is not.
    start, goal = states([0.0] * 6, [0.0, 0.0, 0.001, 0.0, 0.0, 0.001])
    sol = solve(start, goal, vehicle(1.0, 0.0, ci, (0.0, 0.0, 0.0)))
    assert sol.status in ("ok", "infeasible")
    assert (sol.trajectory is None) == (sol.status == "infeasible")
    if sol.status == "infeasible":
        assert sol.message

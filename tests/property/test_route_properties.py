"""Hypothesis properties of solve_route over random routes and vehicles.

Random routes of 2-9 waypoints (legs 0.5 m to 2 km), masses 0.2-1000 kg, drag from exactly 0
to Q ~ 50 per leg, time weights 0.1-100, NED or ENU gravity, end velocities up to 10 m/s.
Deterministic (derandomize=True) so failures reproduce.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mavtraj.solver import Vehicle, route_cost, solve_route, stop_at_each

PROFILE = settings(
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=80,
    suppress_health_check=[HealthCheck.too_slow],
)

coord = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def routes(draw: st.DrawFn) -> tuple[np.ndarray, Vehicle, np.ndarray, np.ndarray]:
    k = draw(st.integers(2, 9))
    scale = draw(st.sampled_from([1.0, 20.0, 300.0, 2000.0]))
    steps = np.array([[draw(coord) for _ in range(3)] for _ in range(k)]) * scale
    wp = np.cumsum(steps, axis=0)
    lens = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    assume(bool(np.all(lens > 0.05 * scale)))
    m = draw(st.floats(0.2, 1000.0))
    kd = draw(st.sampled_from([0.0, 0.01, 0.1, 1.0])) * m
    ci = draw(st.floats(0.1, 100.0))
    g = draw(st.sampled_from([(0.0, 0.0, 9.81), (0.0, 0.0, -9.81)]))
    v0 = np.array([draw(st.floats(-10, 10)) for _ in range(3)])
    vf = np.array([draw(st.floats(-10, 10)) for _ in range(3)])
    return wp, Vehicle(m, kd, ci, g), v0, vf


@PROFILE
@given(routes())
def test_route_is_optimal_continuous_and_hits_its_waypoints(case) -> None:
    wp, veh, v0, vf = case
    sol = solve_route(wp, veh, start_velocity_m_s=v0, end_velocity_m_s=vf)
    assert sol.status == "ok", sol.message
    base = stop_at_each(wp, veh, start_velocity_m_s=v0, end_velocity_m_s=vf)
    j_stop = sum(b.cost for b in base)
    assert sol.cost <= j_stop + 1e-9 * abs(j_stop)
    rc = route_cost(wp, sol.velocities_m_s, sol.leg_durations_s, veh)
    scale = max(abs(sol.cost), 1.0)
    assert np.abs(rc.d_velocity[1:-1]).max(initial=0.0) <= 1e-8 * scale
    assert np.abs(rc.d_duration * sol.leg_durations_s).max() <= 1e-8 * scale
    tr = sol.trajectory
    size = max(1.0, float(np.abs(wp).max()))
    s = tr.sample(sol.arrival_times_s)
    np.testing.assert_allclose(s.position, wp, rtol=0, atol=1e-9 * size)
    np.testing.assert_allclose(s.velocity[0], v0, rtol=0, atol=1e-9 * max(1.0, size / 10))
    vscale = max(1.0, float(np.abs(sol.velocities_m_s).max()))
    for k in range(1, wp.shape[0] - 1):
        a, b = tr.legs[k - 1], tr.legs[k]
        sa, sb = a.sample([a.duration_s]), b.sample([0.0])
        np.testing.assert_allclose(sa.position, sb.position, rtol=0, atol=1e-9 * size)
        np.testing.assert_allclose(sa.velocity, sb.velocity, rtol=0, atol=1e-9 * vscale)
        ascale = max(1.0, float(np.abs(sa.acceleration).max()))
        np.testing.assert_allclose(sa.acceleration, sb.acceleration, rtol=0, atol=1e-9 * ascale)


@settings(PROFILE, max_examples=25)
@given(routes(), st.floats(0.3, 0.9))
def test_speed_limit_holds_at_dense_samples(case, frac) -> None:
    wp, veh, _, _ = case
    free = solve_route(wp, veh)
    vmax = frac * free.trajectory.max_speed()[0]
    sol = solve_route(wp, veh, max_speed_m_s=vmax)
    assert sol.status == "limit_binding", sol.message
    t = np.linspace(0.0, sol.duration_s, 20001)
    speed = np.linalg.norm(sol.trajectory.sample(t).velocity, axis=1)
    assert speed.max() <= vmax * (1 + 1e-9)
    assert sol.cost >= free.cost
    # the per-leg refinement never loses against the uniform stretch
    uniform = solve_route(wp, veh, max_speed_m_s=vmax, refine_limits=False)
    assert sol.cost <= uniform.cost

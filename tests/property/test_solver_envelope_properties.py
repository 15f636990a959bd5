"""Hypothesis properties of the envelope limits (horizontal / climb / descent speed,
horizontal / up / down acceleration; vertical = along gravity) over random 3-D problems.

The problems are those of test_solver_properties (mm resolution, masses 0.1-1000 kg, Q from
0 to 800, arbitrary gravity vectors and winds). Checked: each exact peak bounds dense samples
and is attained at its reported time; each limit, alone or with others, holds at dense samples;
a non-binding limit returns the unconstrained optimum; a binding one is not beaten by any
feasible duration on a grid; infeasible answers carry a message and no plan, and a grid of
durations confirms none is feasible; the kinematic necessary conditions that prune the search
never reject a feasible duration.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tests._reference.solver_io import sample, states, vehicle
from tests.property.test_solver_properties import (
    _no_time_pressure,
    _same_state,
    _solve,
    log_uniform,
    problems,
    q_any,
)

solver = pytest.importorskip("mavtraj.solver")
Limits = solver.Limits
solve = solver.solve

PROFILE = settings(
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
NEW = (
    "max_horizontal_speed_m_s",
    "max_climb_speed_m_s",
    "max_descent_speed_m_s",
    "max_horizontal_acceleration_m_s2",
    "max_up_acceleration_m_s2",
    "max_down_acceleration_m_s2",
)
PEAK = {
    "max_speed_m_s": "max_speed",
    "max_thrust_n": "max_thrust",
    "max_tilt_deg": "max_tilt",
    "max_horizontal_speed_m_s": "max_horizontal_speed",
    "max_climb_speed_m_s": "max_climb_speed",
    "max_descent_speed_m_s": "max_descent_speed",
    "max_horizontal_acceleration_m_s2": "max_horizontal_acceleration",
    "max_up_acceleration_m_s2": "max_up_acceleration",
    "max_down_acceleration_m_s2": "max_down_acceleration",
}
with_gravity = problems(windy=True).filter(lambda pb: any(pb["g"]))


def _up(g) -> np.ndarray:
    ga = np.asarray(g, float)
    ga = ga / np.abs(ga).max()  # scale first: |g| of a subnormal gravity underflows
    return -ga / np.linalg.norm(ga)


def sampled(sol, n: int = 4001) -> dict[str, np.ndarray]:
    """Each envelope quantity at n dense samples (independent of the peak functions)."""
    t = np.linspace(0.0, sol.duration_s, n)
    s = sample(sol, t)
    up = _up(sol.trajectory.vehicle.gravity_m_s2)
    vu, au = s.velocity @ up, s.acceleration @ up
    return {
        "t": t,
        "max_speed_m_s": np.linalg.norm(s.velocity, axis=1),
        "max_thrust_n": np.linalg.norm(s.thrust, axis=1),
        "max_horizontal_speed_m_s": np.linalg.norm(s.velocity - np.outer(vu, up), axis=1),
        "max_climb_speed_m_s": vu,
        "max_descent_speed_m_s": -vu,
        "max_horizontal_acceleration_m_s2": np.linalg.norm(
            s.acceleration - np.outer(au, up), axis=1
        ),
        "max_up_acceleration_m_s2": au,
        "max_down_acceleration_m_s2": -au,
    }


def _scale(vals: np.ndarray) -> float:
    return float(np.max(np.abs(vals))) + 1e-300


@PROFILE
@given(
    pb=problems(q=st.one_of(q_any, st.sampled_from([1e4, 5e4])), windy=True).filter(
        lambda pb: any(pb["g"])
    ),
    method=st.sampled_from(["auto", "exact", "long_haul"]),
)
def test_envelope_peaks_bound_dense_samples_and_are_attained(pb: dict, method: str) -> None:
    q = pb["kd"] * pb["tf"] / pb["m"]
    if method == "long_haul" and q < 3.0:
        method = "exact"
    sol = _solve(pb, duration_s=pb["tf"], method=method)
    event(f"basis: {'exp' if q >= 1 else 'poly'}, {sol.method}")
    d = sampled(sol)
    tr = sol.trajectory
    for name in NEW:
        peak, when = getattr(tr, PEAK[name])()
        vals = d[name]
        scale = _scale(vals)
        # never below a sample (only a lower bound: a boundary layer of width tf/Q can fall
        # between samples), and attained at the reported time
        assert peak >= vals.max() - 1e-12 * scale, (name, peak, vals.max())
        assert 0.0 <= when <= pb["tf"]
        one = sampled_at(sol, when)[name]
        assert peak == pytest.approx(one, rel=1e-9, abs=1e-12 * scale), name


def sampled_at(sol, t: float) -> dict[str, float]:
    s = sample(sol, [t])
    up = _up(sol.trajectory.vehicle.gravity_m_s2)
    v, a = s.velocity[0], s.acceleration[0]
    vu, au = float(v @ up), float(a @ up)
    return {
        "max_horizontal_speed_m_s": float(np.linalg.norm(v - vu * up)),
        "max_climb_speed_m_s": vu,
        "max_descent_speed_m_s": -vu,
        "max_horizontal_acceleration_m_s2": float(np.linalg.norm(a - au * up)),
        "max_up_acceleration_m_s2": au,
        "max_down_acceleration_m_s2": -au,
    }


def _grid(pb: dict, around: float, limits, n: int = 31) -> list[tuple[float, float]]:
    """(duration, J) of fixed-duration exact plans on a log grid whose exact peaks respect
    every limit."""
    out = []
    for tf in np.geomspace(around / 10, around * 10, n):
        s = _solve(pb, duration_s=float(tf), method="exact")
        if limits.excess(s.trajectory) <= 0.0:
            out.append((float(tf), s.cost))
    return out


def _boundary_part(pb: dict, name: str) -> float:
    """The limited quantity at the boundary states (velocity limits only; 0 otherwise)."""
    up = _up(pb["g"])
    worst = 0.0
    for v in (np.asarray(pb["x0"][3:], float), np.asarray(pb["xf"][3:], float)):
        vu = float(v @ up)
        val = {
            "max_horizontal_speed_m_s": float(np.linalg.norm(v - vu * up)),
            "max_climb_speed_m_s": vu,
            "max_descent_speed_m_s": -vu,
        }.get(name, 0.0)
        worst = max(worst, val)
    return worst


@settings(PROFILE, max_examples=150)
@given(pb=with_gravity, name=st.sampled_from(NEW), frac=st.floats(0.3, 1.3))
def test_each_limit_respected_at_dense_samples(pb: dict, name: str, frac: float) -> None:
    free = _solve(pb)
    if _same_state(pb) or (_no_time_pressure(pb) and free.status == "infeasible"):
        return
    if free.status == "infeasible":
        return  # no finite free optimum (covered by test_solver_properties)
    peak = getattr(free.trajectory, PEAK[name])()[0]
    bc = _boundary_part(pb, name)
    lim = max(frac * peak, 1e-3)
    limits = Limits(**{name: lim})
    sol = _solve(pb, limits=limits)
    event(f"{name}: {sol.status}")
    if sol.status == "infeasible":
        assert sol.trajectory is None
        assert sol.message
        assert name in sol.message
        if lim >= bc * (1 + 1e-6):
            # a grid of durations around the optimum has no feasible plan either
            assert not _grid(pb, free.duration_s, limits), sol.message
        return
    assert lim >= bc * (1 - 1e-12)
    d = sampled(sol)
    assert d[name].max() <= lim * (1 + 1e-9) + 1e-12 * _scale(d[name])
    if sol.status == "ok":
        assert peak <= lim * (1 + 1e-9)  # only where the optimum respects it
        assert sol.duration_s == pytest.approx(free.duration_s, rel=1e-9)
    elif lim > bc * (1 + 1e-9):  # (at a boundary speed, feasibility is decided by rounding)
        assert peak > lim
        # at its bound, or a local minimum of J among the feasible durations (J*(tf) can
        # have two local minima)
        assert sol.binding_limits or "local minimum" in sol.message, sol.message
        grid = _grid(pb, sol.duration_s, limits)
        assert all(j >= sol.cost * (1 - 1e-9) - 1e-9 * abs(sol.cost) for _, j in grid), (
            sol.duration_s,
            sol.cost,
            grid,
        )


@PROFILE
@given(
    pb=with_gravity,
    fracs=st.lists(st.floats(0.4, 1.5), min_size=6, max_size=6),
    tilt=st.one_of(st.none(), st.floats(20.0, 85.0)),
)
def test_combined_envelope_respected_at_dense_samples(
    pb: dict, fracs: list[float], tilt: float | None
) -> None:
    free = _solve(pb)
    if free.status == "infeasible":
        return
    kw = {}
    for name, f in zip(NEW, fracs, strict=True):
        peak = getattr(free.trajectory, PEAK[name])()[0]
        lim = max(f * abs(peak), 1.05 * _boundary_part(pb, name), 1e-3)
        kw[name] = lim
    limits = Limits(**kw, max_tilt_deg=tilt)
    sol = _solve(pb, limits=limits)
    event(f"combined: {sol.status}")
    if sol.status == "infeasible":
        assert sol.trajectory is None
        assert sol.message
        # a grid of durations around the optimum has no feasible plan either
        assert not _grid(pb, free.duration_s, limits), sol.message
        return
    d = sampled(sol)
    for name, lim in kw.items():
        assert d[name].max() <= lim * (1 + 1e-9) + 1e-12 * _scale(d[name]), name
    if tilt is not None:
        assert sol.trajectory.max_tilt()[0] <= tilt + 1e-9


@PROFILE
@given(
    pb=problems(windy=True),
    name=st.sampled_from((*NEW, "max_speed_m_s")),
    lim=log_uniform(1e-2, 1e2),
    tfac=log_uniform(1e-3, 1e3),
)
def test_kinematic_pruning_never_rejects_a_feasible_duration(
    pb: dict, name: str, lim: float, tfac: float
) -> None:
    # the lower bound that lets the search skip durations must hold for the plans themselves
    from mavtraj.solver._solve import _Case, _kinematic_bounds

    if name != "max_speed_m_s" and not any(pb["g"]):
        return
    start, goal = states(pb["x0"], pb["xf"])
    veh = vehicle(pb["m"], pb["kd"], pb["ci"], pb["g"], wind=pb["w"])
    lb, floor = _kinematic_bounds(_Case(start, goal, veh), [(name, lim)], 1e-6)
    tf = pb["tf"] * tfac
    if not (1e-6 < tf < 1e7):
        return
    sol = solve(start, goal, veh, duration_s=tf, method="exact")
    true_excess = getattr(sol.trajectory, PEAK[name])()[0] / lim - 1.0
    bound = lb(tf)
    assert bound <= true_excess + 1e-9 * max(1.0, abs(true_excess)), (bound, true_excess)
    if tf < floor:
        assert true_excess > 0.0
    assert math.isfinite(floor)


small = st.integers(-50_000, 50_000).map(lambda k: k / 1000.0)
slow = st.integers(-3_000, 3_000).map(lambda k: k / 1000.0)


@st.composite
def drone_problems(draw: st.DrawFn) -> dict:
    """Multirotor-scale hops: 50 m, 3 m/s ends, 0.5-5 kg, kd 0-1 kg/s, NED or ENU."""
    return {
        "x0": [draw(small), draw(small), draw(small), draw(slow), draw(slow), draw(slow)],
        "xf": [draw(small), draw(small), draw(small), draw(slow), draw(slow), draw(slow)],
        "m": draw(st.floats(0.5, 5.0)),
        "kd": draw(st.one_of(st.just(0.0), st.floats(0.0, 1.0))),
        "ci": draw(st.floats(0.5, 50.0)),
        "g": draw(st.sampled_from([(0.0, 0.0, 9.81), (0.0, 0.0, -9.81)])),
        "tf": 1.0,
        "w": (0.0, 0.0, 0.0),
    }


@settings(PROFILE, max_examples=80)
@given(pb=drone_problems(), scale=st.floats(0.3, 1.0))
def test_drone_scale_autopilot_envelope_is_cheapest_feasible(pb: dict, scale: float) -> None:
    # PX4's default envelope scaled down (tighter): the answer respects every limit at dense
    # samples, and a binding answer is not beaten by a feasible duration on a grid
    px4 = {
        "max_horizontal_speed_m_s": 12.0,
        "max_climb_speed_m_s": 3.0,
        "max_descent_speed_m_s": 1.5,
        "max_horizontal_acceleration_m_s2": 5.0,
        "max_up_acceleration_m_s2": 4.0,
        "max_down_acceleration_m_s2": 3.0,
    }
    kw = {k: max(v * scale, 1.01 * _boundary_part(pb, k), 0.2) for k, v in px4.items()}
    limits = Limits(**kw)
    if _same_state(pb):
        return
    sol = _solve(pb, limits=limits)
    event(f"drone envelope: {sol.status}")
    if sol.status == "infeasible":
        assert sol.message
        free = _solve(pb)
        assert not _grid(pb, free.duration_s, limits), sol.message
        return
    d = sampled(sol)
    for name, lim in kw.items():
        assert d[name].max() <= lim * (1 + 1e-9) + 1e-12 * _scale(d[name]), name
    if sol.status == "limit_binding":
        assert sol.binding_limits or "local minimum" in sol.message, sol.message
        grid = _grid(pb, sol.duration_s, limits, n=41)
        assert all(j >= sol.cost * (1 - 1e-9) for _, j in grid), (sol.duration_s, sol.cost)


@PROFILE
@given(pb=problems(windy=True), fracs=st.lists(st.floats(0.5, 1.5), min_size=4, max_size=4))
def test_speed_upper_bounds_bound_and_search_excess_keeps_the_sign(
    pb: dict, fracs: list[float]
) -> None:
    # the cheap bounds the limit search uses to skip exact peaks are upper bounds, and the
    # search's excess is positive exactly where the exact excess is
    from mavtraj.solver._limits import max_excess, search_excess

    sol = _solve(pb, duration_s=pb["tf"], method="exact")
    tr = sol.trajectory
    names = ["max_speed_m_s"] + (list(NEW[:3]) if any(pb["g"]) else [])
    bounds = tr.speed_upper_bounds()
    assert bounds is not None
    exact = {n: getattr(tr, PEAK[n])()[0] for n in names}
    for n in names:
        assert bounds[n] >= exact[n] - 1e-12 * max(1.0, abs(exact[n])), (n, bounds[n], exact[n])
    items = [(n, max(f * abs(exact[n]), 1e-6)) for n, f in zip(names, fracs, strict=False)]
    fresh = _solve(pb, duration_s=pb["tf"], method="exact").trajectory  # no cached peaks
    se, me = search_excess(items, fresh), max_excess(items, tr)
    assert (se > 0.0) == (me > 0.0), (se, me)
    if se > 0.0:
        assert se == pytest.approx(me, rel=1e-12)

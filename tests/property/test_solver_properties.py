"""Hypothesis properties of mavtraj.solver over random 3-D problems.

Random start/goal states (mm and mm/s resolution, up to 1 km and 40 m/s per axis), masses
0.1-1000 kg, drag from exactly 0 to Q = kd·tf/m = 800 (2e5 for the peak checks), durations
1 ms-10^4 s, gravity vectors (z-up, NED, arbitrary), time weights 0-100, winds up to 20 m/s.
Deterministic (derandomize=True, no database) so failures reproduce; every failing example
is printed by Hypothesis as pasteable input. The independent references are the mpmath
closed form (tests/_reference/mp_closed_form.py) and dense sampling.

Longer random runs (max_examples 1000-2000, derandomize=False) found the solver
disagreements listed in tests/_reference/FINDINGS.md; the deterministic tests for them live
in tests/unit/test_solver_crosscheck.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tests._reference.conditioning import root_uncertainty
from tests._reference.mp_closed_form import cost_mp, solve_mp
from tests._reference.solver_io import sample, states, vehicle

solver = pytest.importorskip("mavtraj.solver")
solve = solver.solve
solve_many = solver.solve_many

PROFILE = settings(
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=150,
    suppress_health_check=[HealthCheck.too_slow],
)
EPS = np.finfo(float).eps


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


# mm and mm/s resolution: keeps Hypothesis out of the 1e-200 m corner (flights of ~1e-22 s
# that no vehicle flies and where only the 0-duration limit is meaningful)
coord = st.integers(-1_000_000, 1_000_000).map(lambda k: k / 1000.0)
vel = st.integers(-40_000, 40_000).map(lambda k: k / 1000.0)
state6 = st.tuples(coord, coord, coord, vel, vel, vel).map(list)
# Q values: exactly 0, the float64 trouble spots of the printed formulas (NOTES.md:
# small Q cancellation, e^{2Q} overflow at 354.9, e^{Q} overflow at 709.8), and log-uniform.
q_special = st.sampled_from(
    [0.0, 1e-12, 1e-8, 1e-4, 0.5, 3.0, 5.0, 50.0, 354.0, 356.0, 709.0, 711.0, 800.0]
)
q_any = st.one_of(q_special, log_uniform(1e-12, 800.0))
gravity = st.one_of(
    st.just((0.0, 0.0, -9.81)),
    st.just((0.0, 0.0, 9.81)),
    st.tuples(*(st.floats(-12.0, 12.0),) * 3),
)


wind = st.one_of(
    st.just((0.0, 0.0, 0.0)),
    st.tuples(*(st.integers(-20_000, 20_000).map(lambda k: k / 1000.0),) * 3),
)


@st.composite
def problems(draw: st.DrawFn, q: st.SearchStrategy[float] = q_any, windy: bool = False) -> dict:
    m = draw(log_uniform(0.1, 1000.0))
    tf = draw(log_uniform(1e-3, 1e4))
    qv = draw(q)
    return {
        "x0": draw(state6),
        "xf": draw(state6),
        "m": m,
        "kd": qv * m / tf,
        "ci": draw(st.floats(0.0, 100.0)),
        "g": draw(gravity),
        "tf": tf,
        "w": draw(wind) if windy else (0.0, 0.0, 0.0),
    }


def _solve(pb: dict, **kw: object):
    start, goal = states(pb["x0"], pb["xf"])
    veh = vehicle(pb["m"], pb["kd"], pb["ci"], pb["g"], wind=pb["w"])
    return solve(start, goal, veh, **kw)


def _scales(pb: dict, tf: float) -> tuple[float, float]:
    """(position, velocity) error scales: the flight's distance scale, plus float64 rounding
    of the absolute coordinates (a 1e3 m coordinate carries ~1e-13 m of representation error)."""
    x0, xf = np.asarray(pb["x0"]), np.asarray(pb["xf"])
    dist = max(
        float(np.linalg.norm(xf[:3] - x0[:3])),
        tf * float(max(np.linalg.norm(x0[3:]), np.linalg.norm(xf[3:]))),
    )
    pos_abs = float(np.max(np.abs(np.r_[x0[:3], xf[:3]])))
    vel_abs = float(np.max(np.abs(np.r_[x0[3:], xf[3:]])))
    # velocity: also the rounding of the positions it is solved from, spread over tf
    return (
        1e-9 * dist + 8 * EPS * pos_abs,
        1e-9 * dist / tf + 8 * EPS * (vel_abs + pos_abs / tf),
    )


def _same_state(pb: dict) -> bool:
    """Start and goal the same hover (J(tf) = (½|mg|² + C_I)·tf: its infimum is at tf = 0)."""
    return list(pb["x0"]) == list(pb["xf"]) and not any(pb["x0"][3:])


def _no_time_pressure(pb: dict) -> bool:
    """C_I = 0 and m g + kd w = 0: every longer flight is cheaper, no finite optimum."""
    c = np.asarray(pb["g"]) * pb["m"] + pb["kd"] * np.asarray(pb["w"])
    return pb["ci"] == 0.0 and not np.any(c)


def _check_no_optimum(sol) -> bool:
    """True (after checking the status) when the free-time problem has no finite optimum."""
    if sol.status == "infeasible" and sol.trajectory is None and sol.message:
        return True
    raise AssertionError(f"expected infeasible (no finite optimum), got {sol.status}")


def _check_degenerate(sol) -> None:
    # start == goal, at rest: no flight, the "optimal" duration is 0 → an infeasible status, no plan
    assert sol.status == "infeasible"
    assert sol.trajectory is None
    assert sol.message


@PROFILE
@given(pb=problems())
def test_boundary_conditions_met(pb: dict) -> None:
    sol = _solve(pb, duration_s=pb["tf"], method="exact")
    assert sol.status == "ok"
    s = sample(sol, [0.0, pb["tf"]])
    tol_p, tol_v = _scales(pb, pb["tf"])
    x0, xf = np.asarray(pb["x0"]), np.asarray(pb["xf"])
    assert np.max(np.abs(s.position[0] - x0[:3])) <= tol_p
    assert np.max(np.abs(s.velocity[0] - x0[3:])) <= tol_v
    assert np.max(np.abs(s.position[1] - xf[:3])) <= tol_p
    assert np.max(np.abs(s.velocity[1] - xf[3:])) <= tol_v
    assert np.all(np.isfinite(sample(sol, np.linspace(0, pb["tf"], 33)).thrust))


@PROFILE
@given(pb=problems(windy=True))
def test_auto_method_boundary_error_within_reported_defect(pb: dict) -> None:
    sol = _solve(pb, duration_s=pb["tf"])
    event(f"auto picked {sol.method}")
    s = sample(sol, [pb["tf"]])
    tol_p, _ = _scales(pb, pb["tf"])
    miss = float(np.linalg.norm(s.position[0] - np.asarray(pb["xf"][:3])))
    assert miss <= tol_p * math.sqrt(3) + sol.boundary_defect_m * (1 + 1e-6)
    # and "auto" flies the approximation only where that is invisible: defect within the
    # issue's 1e-9 of the flight's size, cost within ~1e-12 of the exact J (mpmath)
    assert sol.boundary_defect_m <= tol_p * math.sqrt(3)
    ref = solve_mp(
        pb["x0"], pb["xf"], pb["m"], pb["kd"], pb["ci"], pb["g"], pb["tf"], wind=pb["w"], dps=40
    )
    rel = max(2e-12, _cost_tolerance(pb, ref))
    assert sol.cost == pytest.approx(float(ref.cost), rel=rel), sol.method


def _cost_tolerance(pb: dict, ref) -> float:
    """1e-12 relative, widened only where J itself is ill-conditioned in float64: J is
    ∫½|u|² - c·(mΔv + kdΔp) + ½|c|² tf + C_I tf (c = m g), and when those terms cancel
    (a flight that is nearly free fall) a float64 result can't be better than eps·Σ|terms|."""
    j = abs(float(ref.cost))
    m, kd, tf = pb["m"], pb["kd"], pb["tf"]
    c = np.asarray(pb["g"]) * m + kd * np.asarray(pb["w"])
    dp = np.subtract(pb["xf"][:3], pb["x0"][:3])
    dv = np.subtract(pb["xf"][3:], pb["x0"][3:])
    terms = (
        sum(abs(float(ax.energy)) for ax in ref.axes)
        + float(np.sum(np.abs(c * (m * dv + kd * dp))))
        + 0.5 * float(c @ c) * tf
        + pb["ci"] * tf
    )
    if j == 0.0:  # a zero-length flight without gravity: J = 0, approx's abs 1e-12 applies
        return 1e-12
    return max(1e-12, 64 * EPS * terms / j)


@PROFILE
@given(pb=problems(windy=True))
def test_cost_matches_mpmath_closed_form(pb: dict) -> None:
    sol = _solve(pb, duration_s=pb["tf"], method="exact")
    ref = solve_mp(
        pb["x0"], pb["xf"], pb["m"], pb["kd"], pb["ci"], pb["g"], pb["tf"], wind=pb["w"], dps=60
    )
    assert sol.cost == pytest.approx(float(ref.cost), rel=_cost_tolerance(pb, ref))


@PROFILE
@given(pb=problems(q=q_special))
def test_samples_match_mpmath_at_extreme_q(pb: dict) -> None:
    sol = _solve(pb, duration_s=pb["tf"], method="exact")
    ref = solve_mp(pb["x0"], pb["xf"], pb["m"], pb["kd"], pb["ci"], pb["g"], pb["tf"], dps=60)
    ts = [0.13 * pb["tf"], 0.5 * pb["tf"], 0.91 * pb["tf"]]
    s = sample(sol, ts)
    tol_p, tol_v = _scales(pb, pb["tf"])
    # thrust scale: the flight's (ends, where it peaks for these plans, and the samples),
    # not the sample's own: mid-flight T can pass near 0 while it is 5e7 N at the ends
    ends = [ref.sample_float(t)["T"] for t in (0.0, pb["tf"])]
    refs = [ref.sample_float(t) for t in ts]
    tscale = max(
        float(np.max(np.abs(np.r_[ends[0], ends[1], *[r["T"] for r in refs]]))),
        pb["m"] * float(np.max(np.abs(pb["g"]))),
    )
    for k, r in enumerate(refs):
        assert np.max(np.abs(s.position[k] - r["p"])) <= tol_p
        assert np.max(np.abs(s.velocity[k] - r["v"])) <= tol_v
        assert np.max(np.abs(s.thrust[k] - r["T"])) <= 1e-9 * tscale + 1e-9 * pb["m"] * tol_v


def _feasible_grid(pb: dict, around: float, kind: str, limit: float) -> list[tuple[float, float]]:
    """(duration, J) of fixed-duration solves on a log grid around ``around`` whose peak
    speed/thrust respects ``limit``: what a limit-aware answer must not be beaten by."""
    out = []
    for tf in np.geomspace(around / 10, around * 10, 41):
        sol = _solve(pb, duration_s=float(tf), method="exact")
        tr = sol.trajectory
        peak = tr.max_speed()[0] if kind == "speed" else tr.max_thrust()[0]
        if peak <= limit:
            out.append((float(tf), sol.cost))
    return out


@PROFILE
@given(pb=problems(windy=True), frac=st.floats(0.3, 1.5))
def test_speed_limit_respected_at_dense_samples(pb: dict, frac: float) -> None:
    v_bc = max(np.linalg.norm(pb["x0"][3:]), np.linalg.norm(pb["xf"][3:]))
    limit = max(0.5, frac * float(v_bc) * 1.5 + 1.0)
    sol = _solve(pb, max_speed_m_s=limit)
    event(f"speed limit: {sol.status}")
    if _same_state(pb):
        _check_degenerate(sol)
        return
    if limit < v_bc:
        assert sol.status == "infeasible"
    if limit > v_bc * (1 + 1e-6) and not _no_time_pressure(pb):
        # slow enough flights exist above the boundary speeds: never infeasible
        assert sol.status != "infeasible", sol.message
    if sol.status == "infeasible":
        assert sol.trajectory is None
        assert sol.message
        return
    t = np.linspace(0.0, sol.duration_s, 4001)
    speed = np.linalg.norm(sample(sol, t).velocity, axis=1)
    # tiny tolerance: the limit may be hit exactly at a peak (binding case), 1e-9 relative
    assert speed.max() <= limit * (1 + 1e-9)
    assert sol.trajectory.max_speed()[0] <= limit * (1 + 1e-9)
    if sol.status == "ok":  # non-binding: it is the unconstrained optimum
        free = _solve(pb)
        assert sol.duration_s == pytest.approx(free.duration_s, rel=1e-9)
    else:  # binding: no feasible duration on a grid is cheaper
        grid = _feasible_grid(pb, sol.duration_s, "speed", limit)
        assert all(j >= sol.cost * (1 - 1e-9) for _, j in grid), (sol.duration_s, sol.cost, grid)


@PROFILE
@given(pb=problems(windy=True), frac=st.floats(0.5, 1.2))
def test_thrust_limit_respected_at_dense_samples(pb: dict, frac: float) -> None:
    free = _solve(pb)
    if _same_state(pb):
        _check_degenerate(free)
        return
    if _no_time_pressure(pb) and _check_no_optimum(free):
        return
    assert free.status == "ok", free.message
    limit = frac * free.trajectory.max_thrust()[0]
    sol = _solve(pb, max_thrust_n=limit)
    event(f"thrust limit: {sol.status}")
    if sol.status == "infeasible":
        assert sol.trajectory is None
        assert sol.message
        # then no duration may respect the limit (checked on a grid around the free optimum)
        assert not _feasible_grid(pb, free.duration_s, "thrust", limit), sol.message
        return
    t = np.linspace(0.0, sol.duration_s, 4001)
    thrust = np.linalg.norm(sample(sol, t).thrust, axis=1)
    assert thrust.max() <= limit * (1 + 1e-9)
    if frac > 1.0 + 1e-9:  # (at frac = 1 exactly, rounding may call the limit binding)
        assert sol.status == "ok"
    if sol.status == "limit_binding":  # no feasible duration on a grid is cheaper
        grid = _feasible_grid(pb, sol.duration_s, "thrust", limit)
        assert all(j >= sol.cost * (1 - 1e-9) for _, j in grid), (sol.duration_s, sol.cost, grid)


@PROFILE
@given(pb=problems(q=st.one_of(st.just(0.0), log_uniform(1e-9, 400.0)), windy=True))
def test_free_time_is_local_minimum(pb: dict) -> None:
    sol = _solve(pb, method="exact")
    if _same_state(pb):
        _check_degenerate(sol)
        return
    if _no_time_pressure(pb) and _check_no_optimum(sol):
        return
    c = np.asarray(pb["g"]) * pb["m"] + pb["kd"] * np.asarray(pb["w"])
    if pb["ci"] < 1e-12 and not np.any(c):
        # only a vanishing C_I pushes time: the optimum is at tf ~ C_I^(-1/4), possibly
        # 1e77 s; "infeasible" is as good an answer as a plan (but no exception)
        assert sol.status in ("ok", "infeasible")
        return
    assert sol.status == "ok", sol.message
    tf = sol.duration_s
    args = (pb["x0"], pb["xf"], pb["m"], pb["kd"], pb["ci"], pb["g"])
    j0 = cost_mp(*args, tf, wind=pb["w"], dps=40)
    for f in (1 - 1e-4, 1 + 1e-4):
        # mpmath values carry no rounding noise; a relative slack of 1e-15 only covers the
        # conversion of the final comparison
        assert cost_mp(*args, tf * f, wind=pb["w"], dps=40) >= j0 * (1 - 1e-15)
    assert sol.cost == pytest.approx(
        float(j0), rel=_cost_tolerance(pb, solve_mp(*args, tf, wind=pb["w"], dps=40))
    )
    # and global, as far as a coarse log grid over [tf/30, 30 tf] can tell (J*(tf) may have
    # two local minima: test_free_time_finds_the_global_minimum_when_there_are_two)
    grid = np.geomspace(tf / 30, tf * 30, 25)
    j_grid = min(cost_mp(*args, t, wind=pb["w"], dps=30) for t in grid)
    assert j0 <= j_grid * (1 + 1e-12), f"grid J = {float(j_grid)!r} < J(tf) = {float(j0)!r}"


@settings(PROFILE, max_examples=60)
@given(
    pb0=problems(windy=True).filter(lambda pb: not _no_time_pressure(pb)),
    rows=st.lists(
        st.tuples(state6, state6, log_uniform(1e-3, 1e4)).filter(
            lambda r: not (r[0] == r[1] and not any(r[0][3:]))
        ),
        min_size=1,
        max_size=12,
    ),
    free=st.booleans(),
    aero=st.one_of(st.none(), st.just((0.3, 0.35, 1.225)), st.just((0.3, 2.54, 1.0251))),
)
def test_solve_many_agrees_with_solve(
    pb0: dict, rows: list, free: bool, aero: tuple | None
) -> None:
    # One vehicle (pb0's, optionally with the paper's drag rule) and a batch of start/goal
    # states and durations. Compared with the exact single solve: "auto" may pick the
    # long-haul approximation, whose (reported) error the batch need not share.
    if aero is not None and any(r[0][:3] == r[1][:3] for r in rows):
        return  # the drag rule needs a non-zero distance (a single solve says infeasible)
    veh = vehicle(pb0["m"], pb0["kd"], pb0["ci"], pb0["g"], wind=pb0["w"], aero=aero)
    starts = np.array([r[0] for r in rows], float)
    goals = np.array([r[1] for r in rows], float)
    tfs = None if free else np.array([r[2] for r in rows], float)
    batch = solve_many(starts, goals, veh, duration_s=tfs)
    assert np.shape(batch.cost) == (len(rows),)
    for k, r in enumerate(rows):
        st_, gl = states(r[0], r[1])
        one = solve(st_, gl, veh, duration_s=None if free else r[2], method="exact")
        if one.status == "infeasible" or not batch.converged[k]:
            # both or neither: e.g. a vanishing C_I (1.7e-278) without gravity puts the
            # optimum beyond float range (tf ~ C_I^(-1/4)); then both report no solution
            assert one.status == "infeasible" and not batch.converged[k], (one, batch)
            assert math.isnan(batch.cost[k]) and math.isnan(batch.duration_s[k])
            continue
        # Same maths, different vectorisation: costs to 1e-12, or to J's own float64
        # conditioning where its terms cancel (seen: a drag-supported 3 mm descent at
        # Q = 4e7, J = 2.7e-4 out of terms ~1e4). Free durations to the reference file's
        # tf_opt tolerance 1e-7: J is flat at the optimum, so root solvers stopping at
        # slightly different |H| leave tf different by ~|H|/J'' (seen: 1.8e-8 at Q ≈ 8e3)
        # with J equal to 16 digits.
        pbk = {**pb0, "x0": r[0], "xf": r[1], "kd": one.drag_kg_s}
        ref = solve_mp(
            r[0],
            r[1],
            pb0["m"],
            one.drag_kg_s,
            pb0["ci"],
            pb0["g"],
            one.duration_s,
            wind=pb0["w"],
            dps=30,
        )
        # Widened only where float64 itself cannot do better: at high drag the computed H
        # is noisy near the root (seen: kd = 18258.7, m = 1, Q ~ 9e4: H known to 2e-5 with
        # J'' = 0.8, so tf only to 5e-6 relative, and J to ½ J'' dtf²); the noise is
        # measured, not assumed (tests/_reference/conditioning.py).
        rel_tf, abs_j = 0.0, 0.0
        if free and aero is None:
            ge = np.asarray(pb0["g"]) + one.drag_kg_s / pb0["m"] * np.asarray(pb0["w"])
            c = 0.5 * pb0["m"] ** 2 * float(ge @ ge) + pb0["ci"]
            rel_tf, abs_j = root_uncertainty(r[0], r[1], pb0["m"], one.drag_kg_s, c, one.duration_s)
        assert batch.cost[k] == pytest.approx(one.cost, rel=_cost_tolerance(pbk, ref), abs=abs_j)
        assert batch.duration_s[k] == pytest.approx(
            one.duration_s, rel=max(1e-7, 2.0 * rel_tf) if free else 0
        )


@PROFILE
@given(
    pb=problems(q=st.just(0.0)),
    cd=st.floats(0.05, 1.5),
    length=log_uniform(0.05, 20.0),
    rho=st.floats(0.3, 1.3),
)
def test_aero_rule_fixed_duration_matches_mpmath(
    pb: dict, cd: float, length: float, rho: float
) -> None:
    # the paper's rule: kd = ½ C_D ρ (π l²/4) · |pf - p0| / tf, here at a given duration
    start, goal = states(pb["x0"], pb["xf"])
    veh = vehicle(pb["m"], 0.0, pb["ci"], pb["g"], aero=(cd, length, rho))
    sol = solve(start, goal, veh, duration_s=pb["tf"], method="exact")
    dist = math.dist(pb["x0"][:3], pb["xf"][:3])
    kd = 0.5 * cd * rho * math.pi * length**2 / 4 * dist / pb["tf"]
    assert sol.drag_kg_s == pytest.approx(kd, rel=1e-14, abs=1e-300)
    ref = solve_mp(pb["x0"], pb["xf"], pb["m"], kd, pb["ci"], pb["g"], pb["tf"], dps=60)
    assert sol.cost == pytest.approx(float(ref.cost), rel=_cost_tolerance({**pb, "kd": kd}, ref))


@settings(PROFILE, max_examples=60)
@given(
    pb=problems(q=st.just(0.0), windy=True),
    cd=st.floats(0.05, 1.5),
    length=log_uniform(0.05, 20.0),
    rho=st.floats(0.3, 1.3),
    vfac=st.one_of(st.none(), st.floats(1.01, 4.0)),
)
def test_aero_rule_free_time_is_a_minimum_of_its_own_cost(
    pb: dict, cd: float, length: float, rho: float, vfac: float | None
) -> None:
    # rule (b): kd(tf) = coef·dist/tf, so J_b(tf) = J*(tf; kd(tf)); the free-time answer must
    # be a local minimum of J_b (no limit) or the shortest duration meeting the limit
    dist = math.dist(pb["x0"][:3], pb["xf"][:3])
    coef = 0.5 * cd * rho * math.pi * length**2 / 4
    v_bc = max(np.linalg.norm(pb["x0"][3:]), np.linalg.norm(pb["xf"][3:]), 0.5)
    vlim = None if vfac is None else vfac * float(v_bc)
    start, goal = states(pb["x0"], pb["xf"])
    veh = vehicle(pb["m"], 0.0, pb["ci"], pb["g"], wind=pb["w"], aero=(cd, length, rho))
    sol = solve(start, goal, veh, max_speed_m_s=vlim, method="exact")
    event(f"aero free time: {sol.status}")
    if pb["ci"] == 0.0 and not any(pb["g"]) and not any(pb["w"]) and vfac is None:
        # no time pressure at all: J_b(tf) → 0 as tf → ∞, no finite optimum
        assert sol.status == "infeasible", (sol.duration_s, sol.cost)
    if sol.status == "infeasible":
        assert sol.trajectory is None
        assert sol.message
        return
    tf = sol.duration_s
    assert sol.drag_kg_s == pytest.approx(coef * dist / tf, rel=1e-13, abs=1e-300)

    def jb(t: float):
        args = (pb["x0"], pb["xf"], pb["m"], coef * dist / t, pb["ci"], pb["g"], t)
        return cost_mp(*args, wind=pb["w"], dps=40)

    j0 = jb(tf)
    assert sol.cost == pytest.approx(float(j0), rel=1e-10)
    if sol.status == "ok":
        for f in (1 - 1e-4, 1 + 1e-4):
            assert jb(tf * f) >= j0 * (1 - 1e-15)
    else:  # limit_binding: at the limit, and a slightly shorter flight breaks it
        assert vlim is not None
        assert sol.trajectory.max_speed()[0] == pytest.approx(vlim, rel=1e-8)
        shorter = solve(start, goal, veh, duration_s=tf * (1 - 1e-6), method="exact")
        assert shorter.trajectory.max_speed()[0] > vlim
    t = np.linspace(0.0, tf, 2001)
    if vlim is not None:
        assert np.linalg.norm(sample(sol, t).velocity, axis=1).max() <= vlim * (1 + 1e-9)


@PROFILE
@given(
    pb=problems(q=st.one_of(q_any, st.sampled_from([1e4, 5e4, 2e5])), windy=True),
    method=st.sampled_from(["auto", "exact", "long_haul"]),
)
def test_reported_peaks_bound_dense_samples(pb: dict, method: str) -> None:
    # Theorem 4's peak (and the thrust peak) can't be below any sampled value, and must be
    # attained at the reported time. Only a lower bound is asserted against the samples: a
    # narrow boundary-layer peak (width tf/Q) can fall between samples. Q up to 2e5: free-time
    # and limit-stretched plans reach such Q (edgeQ_700's optimum has Q = 8e4).
    q = pb["kd"] * pb["tf"] / pb["m"]
    if method == "long_haul" and q < 3.0:
        method = "exact"
    sol = _solve(pb, duration_s=pb["tf"], method=method)
    event(f"peaks: {sol.method}")
    t = np.linspace(0.0, pb["tf"], 2001)
    s = sample(sol, t)
    at_speed = np.linalg.norm(s.velocity, axis=1)
    at_thrust = np.linalg.norm(s.thrust, axis=1)
    for name, (peak, when), vals in (
        ("velocity", sol.trajectory.max_speed(), at_speed),
        ("thrust", sol.trajectory.max_thrust(), at_thrust),
    ):
        assert peak >= vals.max() * (1 - 1e-12), (name, peak, when, vals.max(), t[vals.argmax()])
        assert 0.0 <= when <= pb["tf"]
        there = float(np.linalg.norm(getattr(sample(sol, [when]), name)[0]))
        assert peak == pytest.approx(there, rel=1e-12), name


def _tilt_deg(thrust: np.ndarray, g: tuple) -> np.ndarray:
    ga = np.asarray(g, float)
    ga = ga / np.abs(ga).max()  # scale first: |g| of a subnormal gravity underflows to 0
    up = -ga / np.linalg.norm(ga)
    along = thrust @ up
    across = np.linalg.norm(thrust - np.outer(along, up), axis=1)
    return np.degrees(np.arctan2(across, along))


@PROFILE
@given(pb=problems(windy=True), lim=st.one_of(st.none(), st.floats(5.0, 85.0)))
def test_tilt_peak_and_limit_against_dense_samples(pb: dict, lim: float | None) -> None:
    # the thrust's angle from "up" (-g): the reported peak bounds every sample, and a tilt
    # limit (free time) holds at dense samples whenever the answer is not infeasible
    if not any(pb["g"]):
        return  # tilt needs gravity to define "up" (the solver rejects it)
    if lim is None:
        sol = _solve(pb, duration_s=pb["tf"], method="exact")
    else:
        sol = _solve(pb, max_tilt_deg=lim)
        event(f"tilt limit: {sol.status}")
        if sol.status == "infeasible":
            assert sol.trajectory is None
            assert sol.message
            return
    t = np.linspace(0.0, sol.duration_s, 4001)
    tilt = _tilt_deg(sample(sol, t).thrust, pb["g"])
    peak, when = sol.trajectory.max_tilt()
    assert peak >= tilt.max() - 1e-9, (peak, when, tilt.max(), t[tilt.argmax()])
    if lim is not None:
        assert tilt.max() <= lim + 1e-9


@PROFILE
@given(
    pb=problems(windy=True),
    vfac=st.floats(1.05, 3.0),
    tfac=st.floats(0.6, 1.5),
    tilt=st.one_of(st.none(), st.floats(20.0, 85.0)),
)
def test_combined_limits_respected_at_dense_samples(
    pb: dict, vfac: float, tfac: float, tilt: float | None
) -> None:
    # speed and thrust limits (and optionally tilt) together: every limit holds at dense
    # samples whenever the answer is not infeasible
    if not any(pb["g"]) and tilt is not None:
        tilt = None  # tilt needs gravity to define "up"
    free = _solve(pb)
    if free.status == "infeasible":
        return
    v_bc = max(np.linalg.norm(pb["x0"][3:]), np.linalg.norm(pb["xf"][3:]), 0.1)
    vlim = vfac * float(v_bc)
    tlim = tfac * free.trajectory.max_thrust()[0]
    sol = _solve(pb, max_speed_m_s=vlim, max_thrust_n=tlim, max_tilt_deg=tilt)
    event(f"combined: {sol.status}")
    if sol.status == "infeasible":
        assert sol.trajectory is None
        assert sol.message
        return
    t = np.linspace(0.0, sol.duration_s, 4001)
    s = sample(sol, t)
    assert np.linalg.norm(s.velocity, axis=1).max() <= vlim * (1 + 1e-9)
    assert np.linalg.norm(s.thrust, axis=1).max() <= tlim * (1 + 1e-9)
    if tilt is not None:
        assert _tilt_deg(s.thrust, pb["g"]).max() <= tilt + 1e-9

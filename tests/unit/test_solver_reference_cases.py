"""mavtraj.solver against the independently computed values in reference_cases.json and the
reproduction targets stated in prose in ../shared/paper/NOTES.md.

Tolerances follow the file's ``suggested_tolerances`` (J 1e-10 relative, samples 1e-9 of the
quantity's scale, peak speed 1e-8, optimal durations 1e-7); where one is looser it says why.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests._reference.mp_closed_form import solve_mp, speed_mp
from tests._reference.numerics import (
    REFERENCE_CASES_PATH,
    SHARED_REFERENCE_CASES,
    load_reference_cases,
    long_haul_reference,
    paper_kd_coef,
)
from tests._reference.solver_io import case_problem, sample, states, vehicle

solver = pytest.importorskip("mavtraj.solver")
solve = solver.solve

DATA = load_reference_cases()
CASES = {c["name"]: c for c in DATA["cases"]}
TOL = DATA["suggested_tolerances"]
J_REL = TOL["J_rel"]  # 1e-10
SAMPLE_REL = TOL["samples_rel_to_scale"]  # 1e-9
VMAX_REL = TOL["max_speed_rel"]  # 1e-8
TF_REL = TOL["tf_opt_rel"]  # 1e-7

CASE1_X0 = [-1.5, 0.0, 1.0, 1.0, 0.0, -1.0]
CASE1_XF = [10.0, 2.0, 5.0, 0.0, 2.0, 0.0]
CASE1_AERO = (0.3, 0.35, 1.225)  # C_D, l [m], rho [kg/m^3]
CASE2_X0 = [-1.5, 0.0, 10.0, 30.0, 5.0, 3.0]
CASE2_XF = [17810.0, 26370.0, 3645.0, 4.0, 32.0, 0.0]
CASE2_AERO = (0.3, 2.54, 1.0251)


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def _assert_samples(got: np.ndarray, ref: list, what: str, rel: float = SAMPLE_REL) -> float:
    ref_a = np.asarray(ref, float)
    scale = float(np.max(np.abs(ref_a)))
    err = float(np.max(np.abs(np.asarray(got) - ref_a))) / scale
    assert err <= rel, f"{what}: max error {err:.3e} of scale {scale:.4g} > {rel:.1e}"
    return err


def with_key(key: str) -> list:
    return [pytest.param(c, id=c["name"]) for c in DATA["cases"] if key in c["expected"]]


ALL = with_key("J")


def test_bundled_reference_file_is_the_shared_one() -> None:
    if not SHARED_REFERENCE_CASES.exists():
        pytest.skip("../shared/paper not present in this checkout")
    assert REFERENCE_CASES_PATH.read_bytes() == SHARED_REFERENCE_CASES.read_bytes()


# --- fixed final time (Theorems 1, 2) -------------------------------------------------------


@pytest.mark.parametrize("case", ALL)
def test_fixed_time_cost(case: dict) -> None:
    start, goal, veh = case_problem(case)
    sol = solve(start, goal, veh, duration_s=case["inputs"]["tf"], method="exact")
    assert sol.status == "ok"
    assert sol.method == "exact"
    assert sol.duration_s == case["inputs"]["tf"]
    assert _rel(sol.cost, case["expected"]["J"]) <= J_REL
    assert sol.characteristic_q == pytest.approx(case["Q"], rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("case", ALL)
def test_fixed_time_cost_auto_method(case: dict) -> None:
    # "auto" may pick long_haul, but only where its defect (∝ e^{-Q}) is negligible: the
    # issue's boundary tolerance (1e-9 of the distance) and the file's J tolerance must hold
    # whichever method it picked.
    start, goal, veh = case_problem(case)
    sol = solve(start, goal, veh, duration_s=case["inputs"]["tf"])
    assert sol.method in ("exact", "long_haul")
    assert _rel(sol.cost, case["expected"]["J"]) <= J_REL
    if sol.method == "exact":
        assert sol.boundary_defect_m == 0.0
    else:
        assert sol.boundary_defect_m <= 1e-9 * math.dist(
            case["inputs"]["x0"][:3], case["inputs"]["xf"][:3]
        )


@pytest.mark.parametrize("case", ALL)
def test_fixed_time_samples(case: dict) -> None:
    start, goal, veh = case_problem(case)
    sol = solve(start, goal, veh, duration_s=case["inputs"]["tf"], method="exact")
    ref = case["expected"]["samples"]
    s = sample(sol, ref["t"])
    _assert_samples(s.position, ref["p"], "position")
    _assert_samples(s.velocity, ref["v"], "velocity")
    _assert_samples(s.acceleration, ref["a"], "acceleration")
    _assert_samples(s.thrust, ref["T"], "thrust")


@pytest.mark.parametrize("case", ALL)
def test_max_speed(case: dict) -> None:
    i, e = case["inputs"], case["expected"]
    start, goal, veh = case_problem(case)
    sol = solve(start, goal, veh, duration_s=i["tf"], method="exact")
    vmax, t_vmax = sol.trajectory.max_speed()
    assert _rel(vmax, e["max_speed"]) <= VMAX_REL
    assert 0.0 <= t_vmax <= i["tf"]
    # The returned time must be a true argmax: the (mpmath) reference speed there equals the
    # peak. Checked by value because several cases have a flat peak (a cruise, or |v| = |vf|
    # reached long before tf at Q = 700), where the argmax itself is ill-conditioned.
    ref = solve_mp(i["x0"], i["xf"], i["m"], i["kd"], i["C_I"], (0, 0, -i["g"]), i["tf"], dps=40)
    assert speed_mp(ref, t_vmax) >= e["max_speed"] * (1 - VMAX_REL)
    # Where the peak is sharp (Case 1, hover-to-hover...), also the time itself. The JSON time
    # is a float64 argmax, good to ~sqrt(eps) relative, hence 1e-7 of tf.
    h = 1e-3 * i["tf"]
    sharp = (
        e["t_max_speed"] - h > 0
        and e["t_max_speed"] + h < i["tf"]
        and max(speed_mp(ref, e["t_max_speed"] - h), speed_mp(ref, e["t_max_speed"] + h))
        < e["max_speed"] * (1 - 1e-6)
    )
    if sharp:
        assert abs(t_vmax - e["t_max_speed"]) <= 1e-7 * i["tf"]


# --- free final time, kd held fixed ---------------------------------------------------------


@pytest.mark.parametrize("case", with_key("free_time_fixed_kd"))
def test_free_time_fixed_kd(case: dict) -> None:
    f = case["expected"]["free_time_fixed_kd"]
    start, goal, veh = case_problem(case)
    sol = solve(start, goal, veh, method="exact")
    assert sol.status == "ok"
    assert _rel(sol.duration_s, f["tf_opt"]) <= TF_REL
    # J is flat at the optimum (error ~ J'' δtf²), so the cost keeps the full 1e-10.
    assert _rel(sol.cost, f["J_opt"]) <= J_REL
    assert sol.characteristic_q == pytest.approx(f["Q_at_opt"], rel=2 * TF_REL, abs=1e-300)
    # peak speed moves to first order with tf: allow 10·TF_REL.
    assert _rel(sol.trajectory.max_speed()[0], f["max_speed_at_opt"]) <= 10 * TF_REL


# --- the paper's drag rule (b): kd = ½ C_D ρ (π l²/4) dist / tf re-evaluated per tf ---------


@pytest.mark.parametrize("case", with_key("paper_rule_b"))
def test_paper_rule_b_free_time(case: dict) -> None:
    i, rb = case["inputs"], case["expected"]["paper_rule_b"]
    start, goal, veh = case_problem(case, aero=CASE1_AERO)
    sol = solve(start, goal, veh, method="exact")
    assert sol.status == "ok"
    assert _rel(sol.duration_s, rb["tf_opt"]) <= TF_REL
    assert _rel(sol.cost, rb["J_opt"]) <= J_REL
    assert _rel(paper_kd_coef(*CASE1_AERO), rb["kd_coef"]) <= 1e-15  # our own rule
    assert _rel(sol.drag_kg_s, rb["kd_coef"] * rb["dist"] / sol.duration_s) <= 1e-12
    # rule (b) makes Q ≡ CV for every tf
    assert _rel(sol.characteristic_q, case["Q"]) <= 1e-12
    # and the fixed-time solve at the optimum uses the same kd as the case inputs
    fixed = solve(start, goal, veh, duration_s=i["tf"], method="exact")
    assert _rel(fixed.drag_kg_s, i["kd"]) <= 1e-12
    assert _rel(fixed.cost, case["expected"]["J"]) <= J_REL


# --- Remark 3 (shortest feasible duration under a speed limit), Case 1 ---------------------

REMARK3 = CASES["case1_rule_b_stated_g9.81_CI10"]["expected"]["remark3"]


@pytest.mark.parametrize("vmax_key", list(REMARK3))
@pytest.mark.parametrize("setting", ["g=9.81,CI=10", "g=9.8,CI=1"])
def test_remark3_case1_rule_b(vmax_key: str, setting: str) -> None:
    r = REMARK3[vmax_key]
    g, ci = (9.81, 10.0) if setting == "g=9.81,CI=10" else (9.8, 1.0)
    start, goal = states(CASE1_X0, CASE1_XF)
    veh = vehicle(1.388, 0.0, ci, g, aero=CASE1_AERO)
    sol = solve(start, goal, veh, max_speed_m_s=r["Vmax"])
    tf_exp, j_exp = r[f"constrained_opt {setting}"]
    binding = tf_exp == r["tf_rule_b"]
    assert sol.status == ("limit_binding" if binding else "ok")
    assert _rel(sol.duration_s, tf_exp) <= TF_REL
    # At a binding limit J has slope ~J/tf in tf, so the cost inherits the 1e-7 of tf.
    assert _rel(sol.cost, j_exp) <= (TF_REL if binding else J_REL)
    assert sol.trajectory.max_speed()[0] <= r["Vmax"] * (1 + 1e-9)


@pytest.mark.parametrize("vmax_key", list(REMARK3))
def test_remark3_case1_shortest_duration_is_at_the_limit(vmax_key: str) -> None:
    # tf_rule_b / tf_kd_fixed are the shortest durations with peak speed <= Vmax: at them the
    # fixed-duration solve peaks at exactly Vmax (rule b with AeroDrag; fixed kd without).
    r = REMARK3[vmax_key]
    # tf_kd_fixed holds kd at the value of the paper's tf = 2.6813 (case1_fixed_tf_paper's kd,
    # 0.0813554 kg/s: verified with the mpmath reference, which peaks at Vmax to 1e-15 there)
    case = CASES["case1_fixed_tf_paper"]
    start, goal = states(CASE1_X0, CASE1_XF)
    veh_b = vehicle(1.388, 0.0, 10.0, 9.81, aero=CASE1_AERO)
    sol_b = solve(start, goal, veh_b, duration_s=r["tf_rule_b"], method="exact")
    assert _rel(sol_b.trajectory.max_speed()[0], r["Vmax"]) <= VMAX_REL
    veh_k = vehicle(1.388, case["inputs"]["kd"], 10.0, 9.81)
    sol_k = solve(start, goal, veh_k, duration_s=r["tf_kd_fixed"], method="exact")
    assert _rel(sol_k.trajectory.max_speed()[0], r["Vmax"]) <= VMAX_REL
    # with kd held fixed, the limit-aware free-time solve returns tf_kd_fixed when it binds
    sol = solve(start, goal, veh_k, max_speed_m_s=r["Vmax"])
    free_opt = case["expected"]["free_time_fixed_kd"]
    if free_opt["max_speed_at_opt"] > r["Vmax"]:
        assert sol.status == "limit_binding"
        assert _rel(sol.duration_s, r["tf_kd_fixed"]) <= TF_REL
    else:
        assert sol.status == "ok"
        assert _rel(sol.duration_s, free_opt["tf_opt"]) <= TF_REL


# --- Approximation 1 (long haul) and Theorem 3 --------------------------------------------


@pytest.mark.parametrize("case", with_key("approx1"))
def test_long_haul_fixed_time(case: dict) -> None:
    i, a = case["inputs"], case["expected"]["approx1"]
    start, goal, veh = case_problem(case)
    sol = solve(start, goal, veh, duration_s=i["tf"], method="long_haul")
    assert sol.method == "long_haul"
    assert _rel(sol.cost, a["J_eq26_at_tf"]) <= J_REL
    s = sample(sol, case["expected"]["samples"]["t"])
    _assert_samples(s.position, a["p"], "long-haul position")
    _assert_samples(s.velocity, a["v"], "long-haul velocity")
    _assert_samples(s.thrust, a["T"], "long-haul thrust")
    # the reported defect is the closed form one (∝ e^{-Q}), here written out independently
    lh = long_haul_reference(i["x0"], i["xf"], i["m"], i["kd"], i["tf"], np.array([0.0]))
    # the approximation misses both ends (start by lf·e^{-Q}, goal by ((m/kd)Δv + lf)·e^{-Q});
    # the reported position defect is the larger of the two
    defect = max(float(np.linalg.norm(lh["defect_p0"])), float(np.linalg.norm(lh["defect_pf"])))
    assert sol.boundary_defect_m == pytest.approx(defect, rel=1e-6, abs=1e-300)
    # exact vs long-haul cost: the file's own rel_err_vs_exact (all ≤ 1e-13)
    exact = solve(start, goal, veh, duration_s=i["tf"], method="exact")
    assert _rel(sol.cost, exact.cost) <= max(10 * abs(a["rel_err_vs_exact"]), 1e-14)


@pytest.mark.parametrize("case", with_key("approx1"))
def test_long_haul_free_time_theorem3(case: dict) -> None:
    a = case["expected"]["approx1"]
    start, goal, veh = case_problem(case)
    sol = solve(start, goal, veh, method="long_haul")
    assert sol.method == "long_haul"
    # Theorem 3 is closed form: its tf is known to ~1e-15; 1e-12 leaves room for rounding.
    assert _rel(sol.duration_s, a["tf_theorem3"]) <= 1e-12
    assert _rel(sol.cost, a["J_eq26_at_tf_theorem3"]) <= J_REL


# --- Case 2 (Sikorsky Firefly) ---------------------------------------------------------------

C2 = CASES["case2_remark3_vmax45"]


def _case2(rho: float = 1.0251, g: float = 9.81, ci: float = 10.0) -> tuple:
    start, goal = states(CASE2_X0, CASE2_XF)
    return start, goal, vehicle(930.0, 0.0, ci, g, aero=(0.3, 2.54, rho))


@pytest.mark.parametrize("method", ["auto", "exact", "long_haul"])
def test_case2_remark3_vmax45(method: str) -> None:
    r = C2["expected"]["remark3"]
    start, goal, veh = _case2()
    sol = solve(start, goal, veh, max_speed_m_s=45.0, method=method)
    assert sol.status == "limit_binding"
    tf_exp = r["tf_approx"] if sol.method == "long_haul" else r["tf"]
    assert _rel(sol.duration_s, tf_exp) <= TF_REL
    assert round(sol.duration_s, 4) == 736.3342  # NOTES.md: "736.3342 s with rho = 1.0251"
    assert _rel(sol.cost, C2["expected"]["J"]) <= TF_REL  # J slope at a binding limit
    assert _rel(sol.drag_kg_s, C2["inputs"]["kd"]) <= TF_REL
    assert sol.trajectory.max_speed()[0] <= 45.0 * (1 + 1e-9)
    assert sol.characteristic_q == pytest.approx(26.83315, abs=5e-6)  # NOTES: CV = 26.83315


def test_case2_printed_tf_needs_rho_for_cv_26_8335() -> None:
    r = C2["expected"]["remark3"]
    start, goal, veh = _case2(rho=r["rho_for_CV_26_8335"])
    sol = solve(start, goal, veh, max_speed_m_s=45.0, method="exact")
    assert _rel(sol.duration_s, r["tf_with_rho_for_CV_26_8335"]) <= TF_REL
    assert round(sol.duration_s, 4) == 736.3338  # the paper's printed value
    assert round(sol.characteristic_q, 4) == 26.8335


def test_case2_exact_and_long_haul_agree_and_defect() -> None:
    i = C2["inputs"]
    start, goal, veh = case_problem(C2)
    ex = solve(start, goal, veh, duration_s=i["tf"], method="exact")
    lh = solve(start, goal, veh, duration_s=i["tf"], method="long_haul")
    # NOTES: exact and long-haul agree to ~5e-16 in cost
    assert _rel(lh.cost, ex.cost) <= 5e-15
    # NOTES: the printed "final position error 1.99e-9 m" is the long-haul defect 1.993e-9 m
    assert lh.boundary_defect_m == pytest.approx(1.993e-9, rel=5e-4)
    assert ex.boundary_defect_m == 0.0
    # and it is the actual final miss of the long-haul trajectory (float64 rounding of
    # positions ~3e4 m is ~4e-12 m, far below the 2e-9 m measured)
    end = sample(lh, [i["tf"]]).position[0]
    miss = float(np.linalg.norm(end - np.asarray(i["xf"][:3])))
    assert miss == pytest.approx(lh.boundary_defect_m, rel=1e-2)
    end_ex = sample(ex, [i["tf"]]).position[0]
    assert float(np.linalg.norm(end_ex - np.asarray(i["xf"][:3]))) <= 1e-9 * 32028.7317
    # NOTES: peak acceleration 1.19 m/s² (paper "< 1.5")
    t = np.linspace(0.0, i["tf"], 20001)
    amax = float(np.max(np.linalg.norm(sample(ex, t).acceleration, axis=1)))
    assert round(amax, 2) == 1.19


@pytest.mark.parametrize("method", ["exact", "long_haul"])
def test_case2_free_time_rule_b(method: str) -> None:
    f = C2["expected"]["free_time_rule_b"]
    start, goal, veh = _case2()
    sol = solve(start, goal, veh, method=method)
    assert sol.status == "ok"
    tf_exp, j_exp = (
        (f["tf_exact"], f["J_exact"]) if method == "exact" else (f["tf_approx"], f["J_approx"])
    )
    assert _rel(sol.duration_s, tf_exp) <= TF_REL
    assert _rel(sol.cost, j_exp) <= J_REL
    assert round(sol.duration_s, 5) == 407.21163  # NOTES: free-time optimum 407.21163 s
    assert _rel(sol.drag_kg_s, f["kd"]) <= TF_REL
    assert _rel(sol.trajectory.max_speed()[0], f["vmax"]) <= 10 * TF_REL


# --- NOTES.md reproduction targets in prose ------------------------------------------------


def test_case1_paper_print_needs_g98_ci1() -> None:
    start, goal = states(CASE1_X0, CASE1_XF)
    sol = solve(start, goal, vehicle(1.388, 0.0, 1.0, 9.8, aero=CASE1_AERO))
    assert round(sol.duration_s, 4) == 2.6813  # printed tf
    assert round(sol.duration_s, 7) == 2.6813056
    assert round(sol.cost, 1) == 355.8  # printed J
    assert round(sol.cost, 5) == 355.80801
    assert round(sol.characteristic_q, 8) == 0.15716017  # CV (paper 0.15716)
    assert round(math.dist(CASE1_X0[:3], CASE1_XF[:3]), 6) == 12.338963
    t = np.linspace(0.0, sol.duration_s, 20001)
    tn = np.linalg.norm(sample(sol, t).thrust, axis=1)
    assert (round(float(tn.min()), 2), round(float(tn.max()), 2)) == (12.80, 23.19)
    tmax, _ = sol.trajectory.max_thrust()
    assert round(tmax, 2) == 23.19
    assert tmax >= float(tn.max()) * (1 - 1e-12)
    v, tv = sol.trajectory.max_speed()
    assert (round(v, 4), round(tv, 4)) == (6.6945, 1.3209)


def test_case1_stated_settings() -> None:
    start, goal = states(CASE1_X0, CASE1_XF)
    sol = solve(start, goal, vehicle(1.388, 0.0, 10.0, 9.81, aero=CASE1_AERO))
    assert round(sol.duration_s, 7) == 2.6198728
    assert round(sol.cost, 5) == 380.18233
    # the printed pair is NOT what the stated C_I = 10 gives
    assert abs(sol.duration_s - 2.6813) > 0.05
    lim = solve(start, goal, vehicle(1.388, 0.0, 10.0, 9.81, aero=CASE1_AERO), max_speed_m_s=5.0)
    assert lim.status == "limit_binding"
    assert round(lim.duration_s, 6) == 3.559904

"""solve_many(): the exact solution vectorised over many boundary-value problems (numpy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mavtraj.errors import InvalidInputError
from mavtraj.solver._kernel import C11, C12, G_SERIES_MAX_X
from mavtraj.solver._solve import _MAX_STRETCH, _TF_RTOL
from mavtraj.solver._trajectory import FloatArray
from mavtraj.solver._types import BoundaryState, Vehicle

__all__ = ["BatchSolution", "solve_many"]

NDArrayBool = NDArray[np.bool_]
_CHUNK = 8192  # rows per pass: keeps the temporaries in cache


@dataclass(frozen=True, slots=True)
class BatchSolution:
    """Costs J (N,) and durations [s] (N,) of N exact solves; ``converged`` (N,) bool."""

    cost: FloatArray
    duration_s: FloatArray
    drag_kg_s: FloatArray
    converged: NDArrayBool


def _gram_v(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    em = np.expm1(-x)
    e = 1.0 + em
    with np.errstate(divide="ignore", invalid="ignore"):
        f1 = np.where(x > 0.0, -em / x, 1.0)
        f2 = np.where(x > 0.0, -em * (2.0 + em) / (2.0 * x), 1.0)
        g11 = (1.0 - 2.0 * f1 + f2) / (x * x)
        g12 = (f1 - f2) / x
    small = x < G_SERIES_MAX_X
    if np.any(small):
        xs = x[small]
        s11 = np.zeros_like(xs)
        for c in reversed(C11):
            s11 *= xs
            s11 += c
        s12 = np.zeros_like(xs)
        for c in reversed(C12):
            s12 *= xs
            s12 += c
        g11[small] = s11
        g12[small] = s12
    return f1, g11, g12, f2, e


def _exact_v(
    x0: FloatArray,
    xf: FloatArray,
    m: float,
    kd: FloatArray,
    tf: FloatArray,
    derivative: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """(J_u, H_u, dH_u/dtf or None) for rows of x0, xf (n, 6), kd (n,), tf (n,).

    The vectorised twin of ``_kernel.exact_axes`` / ``exact_hamiltonian_dt``.
    """
    alpha = kd / m
    q = alpha * tf
    f1, g11, g12, g22, e = _gram_v(q)
    a11 = tf**3 * g11
    a12 = tf * tf * g12
    a22 = tf * g22
    m2 = m * m
    inv = 1.0 / (a11 * a22 - a12 * a12)
    p0, v0, pf, vf = x0[:, :3], x0[:, 3:], xf[:, :3], xf[:, 3:]
    tf1 = (tf * f1)[:, None]
    ec = e[:, None]
    d1 = pf - p0 - v0 * tf1
    d2 = vf - v0 * ec
    a11c, a12c, a22c, invc = a11[:, None], a12[:, None], a22[:, None], (m2 * inv)[:, None]
    l1 = (a22c * d1 - a12c * d2) * invc
    l2 = (a11c * d2 - a12c * d1) * invc
    ju = 0.5 * (np.einsum("ij,ij->i", d1, l1) + np.einsum("ij,ij->i", d2, l2))
    al = alpha[:, None]
    hu = -0.5 * np.einsum("ij,ij->i", l2, l2) / m2 - np.einsum("ij,ij->i", vf, l1 - al * l2)
    if not derivative:
        return ju, hu, None
    sc = tf1 * l1 + ec * l2
    r1 = -m2 * v0 * ec - sc * tf1
    r2 = m2 * al * v0 * ec - sc * ec
    ic = inv[:, None]
    dl1 = (a22c * r1 - a12c * r2) * ic
    dl2 = (a11c * r2 - a12c * r1) * ic
    dh = -np.einsum("ij,ij->i", l2, dl2) / m2 - np.einsum("ij,ij->i", vf, dl1 - al * dl2)
    return ju, hu, dh


def _as_states(name: str, a: ArrayLike) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise InvalidInputError(
            f"solve_many.{name} must have shape (N, 6) (position then velocity), got {arr.shape}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InvalidInputError(
            f"solve_many.{name}[{r}, {c}] must be finite, got {float(arr[r, c])!r}"
        )
    return arr


def solve_many(
    starts: ArrayLike,
    goals: ArrayLike,
    vehicle: Vehicle,
    duration_s: ArrayLike | None = None,
) -> BatchSolution:
    """Exact solves for N problems at once: fixed ``duration_s`` (N,) or free time (None).

    Args:
        starts, goals: (N, 6) arrays, position then velocity, in the vehicle's frame.
        vehicle: shared by all rows.
        duration_s: (N,) fixed durations [s], or None for the optimal free final time
            (the root of dJ/dtf = 0: the scalar search's seeds and safeguarded Newton
            iteration, vectorised, so the same local minimum of J*(tf) wins).
    """
    x0 = _as_states("starts", starts)
    xf = _as_states("goals", goals)
    if x0.shape != xf.shape:
        raise InvalidInputError(
            f"solve_many.starts and goals must have the same shape, got {x0.shape} and {xf.shape}"
        )
    n = x0.shape[0]
    m = vehicle.mass_kg
    dp = xf[:, :3] - x0[:, :3]
    dv = xf[:, 3:] - x0[:, 3:]
    dist = np.sqrt(np.einsum("ij,ij->i", dp, dp))
    if duration_s is None:
        tf, ok = _free_time_v(x0, xf, vehicle, dist)
    else:
        tf = np.asarray(duration_s, dtype=np.float64).reshape(-1)
        if tf.shape != (n,):
            raise InvalidInputError(f"solve_many.duration_s must have shape ({n},), got {tf.shape}")
        bad = ~(np.isfinite(tf) & (tf > 0.0))
        if bad.any():
            i = int(np.argmax(bad))
            raise InvalidInputError(
                f"solve_many.duration_s[{i}] must be finite and > 0, got {float(tf[i])!r}"
            )
        ok = np.ones(n, dtype=bool)
    kd = _kd_v(vehicle, dist, tf)
    cost = np.full(n, np.nan)
    solvable = np.flatnonzero(ok)
    for s in range(0, solvable.shape[0], _CHUNK):
        sl = solvable[s : s + _CHUNK]
        ju, _, _ = _exact_v(x0[sl], xf[sl], m, kd[sl], tf[sl])
        ge = np.asarray(vehicle.gravity_m_s2) + (kd[sl] / m)[:, None] * np.asarray(vehicle.wind_m_s)
        bnd = -m * np.einsum("ij,ij->i", ge, m * dv[sl] + kd[sl, None] * dp[sl])
        hover = 0.5 * m * m * np.einsum("ij,ij->i", ge, ge) + vehicle.time_weight
        cost[sl] = ju + bnd + hover * tf[sl]
    return BatchSolution(cost=cost, duration_s=tf, drag_kg_s=kd, converged=ok)


def _kd_v(vehicle: Vehicle, dist: FloatArray, tf: FloatArray) -> FloatArray:
    if vehicle.aero is None:
        return np.full(tf.shape, vehicle.drag_kg_s)
    return vehicle.aero.kd_per_speed * dist / tf


def _free_time_v(
    x0: FloatArray, xf: FloatArray, vehicle: Vehicle, dist: FloatArray
) -> tuple[FloatArray, NDArrayBool]:
    if vehicle.aero is not None:
        from mavtraj.solver._solve import solve

        tf = np.empty(x0.shape[0])
        ok = np.ones(x0.shape[0], dtype=bool)
        for i in range(x0.shape[0]):
            sol = solve(
                BoundaryState.from_array(x0[i]),
                BoundaryState.from_array(xf[i]),
                vehicle,
                method="exact",
            )
            tf[i] = sol.duration_s
            ok[i] = sol.status != "infeasible"
        return tf, ok
    m, kd = vehicle.mass_kg, vehicle.drag_kg_s
    ge = np.asarray(vehicle.effective_gravity(kd))
    c = 0.5 * m * m * float(ge @ ge) + vehicle.time_weight
    if c <= 0.0:
        raise InvalidInputError(
            "solve_many: no finite optimal duration with time_weight = 0 and no gravity; "
            "give duration_s"
        )
    n = x0.shape[0]
    tf = np.full(n, np.nan)
    ok = np.zeros(n, dtype=bool)
    # Rows with start == goal at rest have nothing to fly (the optimum is tf -> 0): they are
    # reported as not converged, with NaN duration and cost, like solve()'s "infeasible".
    live = np.flatnonzero(~((dist == 0.0) & ~x0[:, 3:].any(axis=1) & ~xf[:, 3:].any(axis=1)))
    for s in range(0, live.shape[0], _CHUNK):
        rows = live[s : s + _CHUNK]
        # Floating-point warnings from rows that fail to bracket are not lost: those rows
        # come back with converged = False.
        with np.errstate(all="ignore"):
            tf[rows], ok[rows] = _free_time_chunk(x0[rows], xf[rows], m, kd, c)
    tf[~ok] = np.nan
    return tf, ok


def _free_time_chunk(
    x0: FloatArray, xf: FloatArray, m: float, kd: float, c: float
) -> tuple[FloatArray, NDArrayBool]:
    """Free-time optimum per row, the vectorised twin of the scalar search
    (``_solve._best_exact_root`` from ``_solve._quartic_minima``'s seeds): Newton from the
    kd = 0 quartic's largest local minimum, and also from its smaller one where J has two;
    the cheaper root wins. Same seeds, same steps, same stopping rules as the scalar, so
    both land on the same local minimum of J*(tf)."""
    dp = xf[:, :3] - x0[:, :3]
    a, b = x0[:, 3:], xf[:, 3:]
    s0 = np.einsum("ij,ij->i", dp, dp)
    s1 = np.einsum("ij,ij->i", dp, a + b)
    s2 = np.einsum("ij,ij->i", a, a) + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, b)
    m2c = m * m / c
    qa, qb, qd = 2.0 * m2c * s2, 12.0 * m2c * s1, 18.0 * m2c * s0
    r3, r1, has_two = _quartic_minima_v(qa, qb, qd)
    tf = _newton_v(x0, xf, m, kd, c, r3)
    ok = ~np.isnan(tf)
    two = np.flatnonzero(has_two)
    if two.shape[0]:
        t1 = _newton_v(x0[two], xf[two], m, kd, c, r1[two])
        t3 = tf[two]
        ok1 = ~np.isnan(t1)
        # as _best_exact_root: a distinct second root replaces the first if it is cheaper
        # (or if the first search found none)
        kdv = np.full(two.shape[0], kd)
        j_a = _exact_v(x0[two], xf[two], m, kdv, np.where(np.isnan(t3), 1.0, t3))[0] + c * t3
        j_b = _exact_v(x0[two], xf[two], m, kdv, np.where(ok1, t1, 1.0))[0] + c * t1
        distinct = np.abs(t1 - t3) > 1e-9 * t1
        better = ok1 & (np.isnan(t3) | (distinct & (j_b < j_a)))
        tf[two[better]] = t1[better]
        ok[two[better]] = True
    return tf, ok


def _quartic_bracketed_v(
    a: FloatArray, b: FloatArray, d: FloatArray, lo: FloatArray, hi: FloatArray
) -> FloatArray:
    """``_solve._quartic_bracketed`` per row (same steps and stopping rule)."""
    lo, hi = lo.copy(), hi.copy()
    t = hi.copy()
    out = t.copy()
    act = np.arange(a.shape[0])
    for _ in range(100):
        if act.shape[0] == 0:
            break
        ta, la, ha, aa, ba, da = t[act], lo[act], hi[act], a[act], b[act], d[act]
        t2 = ta * ta
        f = (t2 - aa) * t2 + ba * ta - da
        pos = f > 0.0
        ha = np.where(pos, ta, ha)
        la = np.where(pos, la, ta)
        df = (4.0 * t2 - 2.0 * aa) * ta + ba
        mid = 0.5 * (la + ha)
        t_new = np.where(df != 0.0, ta - f / np.where(df != 0.0, df, 1.0), mid)
        t_new = np.where((la < t_new) & (t_new < ha), t_new, mid)
        done = (np.abs(t_new - ta) <= 1e-10 * t_new) | (ha - la <= 1e-12 * ha)
        t[act], lo[act], hi[act] = t_new, la, ha
        out[act] = t_new
        act = act[~done]
    return out


def _quartic_minima_v(
    a: FloatArray, b: FloatArray, d: FloatArray
) -> tuple[FloatArray, FloatArray, NDArrayBool]:
    """``_solve._quartic_minima`` per row: (largest minimum r3, smaller one r1 (NaN where
    none), rows with two)."""
    n = a.shape[0]
    hi = 2.0 * np.maximum(
        np.maximum(np.sqrt(a), np.abs(b) ** (1.0 / 3.0)), np.sqrt(np.sqrt(d / 2.0))
    )
    hi = hi + 1e-300
    big = ~(hi**2 < 1e150)  # f would overflow (a vanishing C_I and g): any large seed will do
    r3 = np.where(np.isfinite(hi), hi, 1e75)
    fine = np.flatnonzero(~big)
    r3[fine] = _quartic_bracketed_v(a[fine], b[fine], d[fine], np.zeros(fine.shape[0]), hi[fine])
    r1 = np.full(n, np.nan)
    two = np.zeros(n, dtype=bool)
    cand = np.flatnonzero(~big & (b > 0.0) & (a > 0.0))
    if cand.shape[0] == 0:
        return r3, r1, two
    ac, bc, dc = a[cand], b[cand], d[cand]
    p, q = -0.5 * ac, 0.25 * bc
    disc = -(4.0 * p * p * p + 27.0 * q * q)
    keep = disc > 0.0
    cand, ac, bc, dc, p, q = cand[keep], ac[keep], bc[keep], dc[keep], p[keep], q[keep]
    r = 2.0 * np.sqrt(-p / 3.0)
    phi = np.arccos(np.clip((3.0 * q / (2.0 * p)) * np.sqrt(-3.0 / p), -1.0, 1.0))
    crit = np.sort(
        np.stack([r * np.cos(phi / 3.0 - 2.0 * np.pi * k / 3.0) for k in range(3)]), axis=0
    )
    t_max, t_min = crit[1], crit[2]
    f_max = (t_max * t_max - ac) * t_max * t_max + bc * t_max - dc
    f_min = (t_min * t_min - ac) * t_min * t_min + bc * t_min - dc
    sel = (t_max > 0.0) & (f_max > 0.0) & (f_min < 0.0)
    rows = cand[sel]
    if rows.shape[0]:
        r1[rows] = _quartic_bracketed_v(
            ac[sel], bc[sel], dc[sel], np.zeros(rows.shape[0]), t_max[sel]
        )
        two[rows] = True
    return r3, r1, two


def _newton_v(
    x0: FloatArray, xf: FloatArray, m: float, kd: float, c: float, guess: FloatArray
) -> FloatArray:
    """``_solve._newton_root`` on H + c per row (NaN: no root): Newton's method from
    ``guess`` with the analytic dH/dtf, safeguarded by a bracket (the geometric middle when
    a step leaves it), doubling/halving while there is none. Only unconverged rows are
    evaluated."""
    n = x0.shape[0]
    kdv = np.full(n, kd)
    t = guess.copy()
    lo = np.full(n, np.nan)
    hi = np.full(n, np.nan)
    out = np.full(n, np.nan)
    act = np.flatnonzero(np.isfinite(guess) & (guess > 0.0))
    for _ in range(200):
        if act.shape[0] == 0:
            break
        ta, ga = t[act], guess[act]
        _, hv, dhv = _exact_v(x0[act], xf[act], m, kdv[act], ta, derivative=True)
        assert dhv is not None
        hv = hv + c
        zero = hv == 0.0
        neg = hv < 0.0
        la, ha = lo[act], hi[act]
        la = np.where(neg, np.where(np.isnan(la), ta, np.maximum(la, ta)), la)
        ha = np.where(neg, ha, np.where(np.isnan(ha), ta, np.minimum(ha, ta)))
        have = ~np.isnan(la) & ~np.isnan(ha)
        narrow = have & (ha - la <= _TF_RTOL * la)
        t_new = np.where(dhv > 0.0, ta - hv / np.where(dhv > 0.0, dhv, 1.0), np.nan)
        t_new = np.where(have & ~((la < t_new) & (t_new < ha)), np.sqrt(la * ha), t_new)
        jump = ~have & ~((0.25 * ta < t_new) & (t_new < 4.0 * ta))
        t_step = np.where(neg, 2.0 * ta, 0.5 * ta)
        t_new = np.where(jump, t_step, t_new)
        give_up = jump & ((t_step > ga * _MAX_STRETCH) | (t_step < ga / _MAX_STRETCH))
        conv = np.abs(t_new - ta) <= _TF_RTOL * ta
        res = np.where(zero, ta, np.where(narrow, 0.5 * (la + ha), t_new))
        fin = zero | narrow | give_up | conv
        out[act[fin]] = np.where(give_up & ~zero & ~narrow, np.nan, res)[fin]
        t[act], lo[act], hi[act] = t_new, la, ha
        act = act[~fin]
    return out

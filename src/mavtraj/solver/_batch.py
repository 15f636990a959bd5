"""solve_many(): the exact solution vectorised over many boundary-value problems (numpy)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mavtraj.errors import InvalidInputError
from mavtraj.solver._kernel import C11, C12, G_SERIES_MAX_X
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
            (the root of dJ/dtf = 0, found by a vectorised safeguarded secant iteration).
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
    """Free-time optimum per row: Newton from the kd = 0 quartic's largest local minimum,
    and also from its smaller one where J has two (see ``_solve._quartic_minima``); the
    cheaper root wins."""
    dp = xf[:, :3] - x0[:, :3]
    a, b = x0[:, 3:], xf[:, 3:]
    s0 = np.einsum("ij,ij->i", dp, dp)
    s1 = np.einsum("ij,ij->i", dp, a + b)
    s2 = np.einsum("ij,ij->i", a, a) + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, b)
    m2c = m * m / c
    qa, qb, qd = 2.0 * m2c * s2, 12.0 * m2c * s1, 18.0 * m2c * s0
    g = np.maximum(np.maximum(np.sqrt(np.sqrt(qd)), np.sqrt(qa)), 1e-6)
    tf, ok = _root_chunk(x0, xf, m, kd, c, g)
    two = np.flatnonzero(_two_minima(qa, qb, qd) & ok)
    if two.shape[0]:
        r1 = _small_quartic_root(qa[two], qb[two], qd[two])
        t1, ok1 = _root_chunk(x0[two], xf[two], m, kd, c, r1)
        kdv = np.full(two.shape[0], kd)
        j_a = _exact_v(x0[two], xf[two], m, kdv, tf[two])[0] + c * tf[two]
        j_b = _exact_v(x0[two], xf[two], m, kdv, t1)[0] + c * t1
        better = ok1 & (j_b < j_a)
        tf[two[better]] = t1[better]
    return tf, ok


def _two_minima(a: FloatArray, b: FloatArray, d: FloatArray) -> NDArrayBool:
    """Rows where t^4 - a t^2 + b t - d has three positive roots (J has two minima)."""
    p = -0.5 * a
    q = 0.25 * b
    disc = -(4.0 * p**3 + 27.0 * q * q)
    cand = (b > 0.0) & (a > 0.0) & (disc > 0.0)
    out = np.zeros(a.shape, dtype=bool)
    if not cand.any():
        return out
    pc, qc, ac, bc, dc = p[cand], q[cand], a[cand], b[cand], d[cand]
    r = 2.0 * np.sqrt(-pc / 3.0)
    phi = np.arccos(np.clip((3.0 * qc / (2.0 * pc)) * np.sqrt(-3.0 / pc), -1.0, 1.0))
    t_max = r * np.cos(phi / 3.0 - 2.0 * np.pi / 3.0)  # middle critical point
    t_min = r * np.cos(phi / 3.0)  # largest critical point
    f_max = (t_max**2 - ac) * t_max**2 + bc * t_max - dc
    f_min = (t_min**2 - ac) * t_min**2 + bc * t_min - dc
    out[np.flatnonzero(cand)] = (t_max > 0.0) & (f_max > 0.0) & (f_min < 0.0)
    return out


def _small_quartic_root(a: FloatArray, b: FloatArray, d: FloatArray) -> FloatArray:
    """The smallest positive root of t^4 - a t^2 + b t - d where there are three (bisection
    below the local maximum of the quartic)."""
    p, q = -0.5 * a, 0.25 * b
    r = 2.0 * np.sqrt(-p / 3.0)
    phi = np.arccos(np.clip((3.0 * q / (2.0 * p)) * np.sqrt(-3.0 / p), -1.0, 1.0))
    hi = r * np.cos(phi / 3.0 - 2.0 * np.pi / 3.0)
    lo = np.zeros_like(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f = (mid**2 - a) * mid**2 + b * mid - d
        pos = f > 0.0
        hi = np.where(pos, mid, hi)
        lo = np.where(pos, lo, mid)
    out: FloatArray = 0.5 * (lo + hi)
    return out


def _root_chunk(
    x0: FloatArray, xf: FloatArray, m: float, kd: float, c: float, g: FloatArray
) -> tuple[FloatArray, NDArrayBool]:
    """A root of dJ/dtf = 0 per row, from the guesses ``g``: bracket by doubling/halving,
    then safeguarded Newton."""
    n = x0.shape[0]
    kdv = np.full(n, kd)

    def h(t: FloatArray, rows: Any = slice(None)) -> FloatArray:
        return _exact_v(x0[rows], xf[rows], m, kdv[rows], t)[1] + c

    lo = g.copy()
    hi = g.copy()
    hg = h(g)
    hlo = hg.copy()
    hhi = hg.copy()
    for _ in range(80):
        up = hhi < 0.0
        dn = hlo >= 0.0
        if not (up.any() or dn.any()):
            break
        if up.any():
            lo[up], hlo[up] = hi[up], hhi[up]
            hi[up] *= 2.0
            hhi[up] = h(hi[up], up)
        if dn.any():
            hi[dn], hhi[dn] = lo[dn], hlo[dn]
            lo[dn] *= 0.5
            hlo[dn] = h(lo[dn], dn)
    ok = (hlo < 0.0) & (hhi >= 0.0)
    # Newton's method with the analytic dH/dtf, safeguarded by the bracket: a step that
    # leaves it (or meets a non-positive slope) becomes a false-position step on the bracket
    # (a bisection in log t if that fails too). Only unconverged rows are evaluated.
    t = np.where(hg < 0.0, lo, hi)
    act = np.flatnonzero(ok)
    for _ in range(100):
        if act.shape[0] == 0:
            break
        ta, la, ha = t[act], lo[act], hi[act]
        _, hv, dhv = _exact_v(x0[act], xf[act], m, kdv[act], ta, derivative=True)
        assert dhv is not None
        hv = hv + c
        neg = hv < 0.0
        la = np.where(neg, ta, la)
        ha = np.where(neg, ha, ta)
        hla = np.where(neg, hv, hlo[act])
        hha = np.where(neg, hhi[act], hv)
        t_new = ta - hv / dhv
        bad = ~((t_new > la) & (t_new < ha) & (dhv > 0.0))
        fp = (la * hha - ha * hla) / (hha - hla)
        fp = np.where((fp > la) & (fp < ha), fp, np.sqrt(la * ha))
        t_new = np.where(bad, fp, t_new)
        # an exact root (H = 0) is kept as it is: the bracket's end t, not a step off it
        # (_solve._newton_root returns t there too)
        t_new = np.where(hv == 0.0, ta, t_new)
        done = (np.abs(t_new - ta) <= 1e-13 * ta) | (ha - la <= 1e-13 * ha) | (hv == 0.0)
        t[act], lo[act], hi[act], hlo[act], hhi[act] = t_new, la, ha, hla, hha
        act = act[~done]
    return t, ok

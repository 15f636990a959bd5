"""High-precision (mpmath) closed form of the drag/gravity/wind minimum-effort problem.

Derived independently of the solver and of the paper's printed formulas:

    m dv/dt = T - kd (v - w) + m g,        J = ∫0^tf ½|T|² + C_I dt.

Substituting u = T + c with the constant c = m g + kd w gives m dv/dt = u - kd v, and
along any admissible path ∫ u dt = m Δv + kd Δp, so

    ∫ ½|T|² dt = ∫ ½|u|² dt - c·(m Δv + kd Δp) + ½|c|² tf.

The last two terms are fixed by the boundary conditions, so the optimal u is the
minimum-energy control of the linear system x' = A x + B u, x = (p, v) per axis,
A = [[0, 1], [0, -α]], B = [0, 1/m], α = kd/m: u(s) = Bᵀ Φ(tf-s)ᵀ λ with λ = W⁻¹ d,
d = x_f - Φ(tf) x_0 and W the controllability Gramian. Everything below is evaluated
in mpmath at ``dps`` significant digits, where the e^{±Q} cancellations that make the
printed formulas fail in float64 are harmless (Q = 1e-12 loses ~36 of 80 digits).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mpmath as mp

DEFAULT_DPS = 80


def _mpf_vec(x: Sequence[float]) -> list[mp.mpf]:
    return [mp.mpf(float(v)) for v in x]


@dataclass(frozen=True)
class MpAxis:
    """Optimal 1-D solution on one axis, all quantities mpmath numbers."""

    p0: mp.mpf
    v0: mp.mpf
    alpha: mp.mpf
    m: mp.mpf
    tf: mp.mpf
    lam1: mp.mpf
    lam2: mp.mpf
    energy: mp.mpf  # ∫ ½ u² dt


def _gramian(alpha: mp.mpf, m: mp.mpf, tf: mp.mpf) -> tuple[mp.mpf, mp.mpf, mp.mpf]:
    if alpha == 0:
        return tf**3 / (3 * m**2), tf**2 / (2 * m**2), tf / m**2
    e1 = -mp.expm1(-alpha * tf)  # 1 - e^{-α tf}
    e2 = -mp.expm1(-2 * alpha * tf)  # 1 - e^{-2 α tf}
    w22 = e2 / (2 * alpha) / m**2
    w12 = (e1 / alpha - e2 / (2 * alpha)) / alpha / m**2
    w11 = (tf - 2 * e1 / alpha + e2 / (2 * alpha)) / alpha**2 / m**2
    return w11, w12, w22


def _phi(alpha: mp.mpf, t: mp.mpf) -> tuple[mp.mpf, mp.mpf]:
    """Φ(t) = [[1, phi12], [0, phi22]]."""
    if alpha == 0:
        return t, mp.mpf(1)
    return -mp.expm1(-alpha * t) / alpha, mp.exp(-alpha * t)


def solve_axis(
    p0: float, v0: float, pf: float, vf: float, m: float, kd: float, tf: float
) -> MpAxis:
    m_, kd_, tf_ = mp.mpf(m), mp.mpf(kd), mp.mpf(tf)
    alpha = kd_ / m_
    p0_, v0_, pf_, vf_ = (mp.mpf(float(x)) for x in (p0, v0, pf, vf))
    phi12, phi22 = _phi(alpha, tf_)
    d1 = pf_ - (p0_ + phi12 * v0_)
    d2 = vf_ - phi22 * v0_
    w11, w12, w22 = _gramian(alpha, m_, tf_)
    det = w11 * w22 - w12**2
    lam1 = (w22 * d1 - w12 * d2) / det
    lam2 = (-w12 * d1 + w11 * d2) / det
    energy = (d1 * lam1 + d2 * lam2) / 2
    return MpAxis(p0_, v0_, alpha, m_, tf_, lam1, lam2, energy)


def _control(ax: MpAxis, s: mp.mpf) -> mp.mpf:
    """u(s) = Bᵀ Φ(tf-s)ᵀ λ."""
    phi12, phi22 = _phi(ax.alpha, ax.tf - s)
    return (phi12 * ax.lam1 + phi22 * ax.lam2) / ax.m


def _state(ax: MpAxis, t: mp.mpf) -> tuple[mp.mpf, mp.mpf]:
    """x(t) = Φ(t) x0 + ∫0^t Φ(t-s) B u(s) ds, integrated in closed form."""
    a, m, tf = ax.alpha, ax.m, ax.tf
    if a == 0:
        # u(s) = (λ1 (tf - s) + λ2)/m = c0 + c1 s: the classic cubic.
        c0 = (ax.lam1 * tf + ax.lam2) / m
        c1 = -ax.lam1 / m
        v = ax.v0 + (c0 * t + c1 * t**2 / 2) / m
        p = ax.p0 + ax.v0 * t + (c0 * t**2 / 2 + c1 * t**3 / 6) / m
        return p, v
    # u(s) = a0 + a1 e^{-α (tf - s)} with a0 = λ1/(m α), a1 = (λ2 - λ1/α)/m
    a0 = ax.lam1 / (m * a)
    a1 = (ax.lam2 - ax.lam1 / a) / m
    em_t = mp.exp(-a * t)
    em_tf_t = mp.exp(-a * (tf - t))
    em_tf = mp.exp(-a * tf)
    em_tf_pt = mp.exp(-a * (tf + t))
    one_m = -mp.expm1(-a * t)  # 1 - e^{-α t}
    v = ax.v0 * em_t + (a0 * one_m / a + a1 * (em_tf_t - em_tf_pt) / (2 * a)) / m
    p = (
        ax.p0
        + ax.v0 * one_m / a
        + (a0 / m) * (t / a - one_m / a**2)
        + (a1 / (2 * a * m)) * (em_tf_t - 2 * em_tf + em_tf_pt) / a
    )
    return p, v


@dataclass(frozen=True)
class MpSolution:
    axes: tuple[MpAxis, MpAxis, MpAxis]
    m: mp.mpf
    kd: mp.mpf
    c: tuple[mp.mpf, mp.mpf, mp.mpf]  # m g + kd w
    cost: mp.mpf
    dps: int

    def sample(self, t: float) -> dict[str, list[mp.mpf]]:
        """p, v, a (= dv/dt), T at one time t (mpmath numbers)."""
        out: dict[str, list[mp.mpf]] = {"p": [], "v": [], "a": [], "T": []}
        with mp.workdps(self.dps):
            t_ = mp.mpf(float(t))
            for ax, ci in zip(self.axes, self.c, strict=True):
                p, v = _state(ax, t_)
                u = _control(ax, t_)
                out["p"].append(p)
                out["v"].append(v)
                out["a"].append((u - self.kd * v) / self.m)
                out["T"].append(u - ci)
        return out

    def sample_float(self, t: float) -> dict[str, list[float]]:
        return {k: [float(x) for x in v] for k, v in self.sample(t).items()}


def solve_mp(
    x0: Sequence[float],
    xf: Sequence[float],
    m: float,
    kd: float,
    time_weight: float,
    gravity: Sequence[float],
    tf: float,
    wind: Sequence[float] = (0.0, 0.0, 0.0),
    dps: int = DEFAULT_DPS,
) -> MpSolution:
    """Optimal fixed-time solution in ``dps``-digit arithmetic; x = (p, v) as 6 floats.

    For Q = kd·tf/m < 1 the Gramian and state formulas cancel ~3·log10(1/Q) digits
    (W11 ∝ Q³ out of O(1) terms), so that many digits are added to ``dps``.
    """
    q = float(kd) * float(tf) / float(m)
    if 0.0 < q < 1.0:
        dps += math.ceil(-3.0 * math.log10(q)) + 5
    with mp.workdps(dps):
        m_, kd_, tf_ = mp.mpf(float(m)), mp.mpf(float(kd)), mp.mpf(float(tf))
        g = _mpf_vec(gravity)
        w = _mpf_vec(wind)
        c = tuple(m_ * gi + kd_ * wi for gi, wi in zip(g, w, strict=True))
        axes = tuple(solve_axis(x0[i], x0[i + 3], xf[i], xf[i + 3], m, kd, tf) for i in range(3))
        cost = mp.mpf(float(time_weight)) * tf_
        for i, ax in enumerate(axes):
            dp = mp.mpf(float(xf[i])) - mp.mpf(float(x0[i]))
            dv = mp.mpf(float(xf[i + 3])) - mp.mpf(float(x0[i + 3]))
            cost += ax.energy - c[i] * (m_ * dv + kd_ * dp) + c[i] ** 2 * tf_ / 2
        return MpSolution(axes, m_, kd_, c, cost, dps)  # type: ignore[arg-type]


def cost_mp(*args: object, **kwargs: object) -> mp.mpf:
    return solve_mp(*args, **kwargs).cost  # type: ignore[arg-type]


def max_speed_mp(sol: MpSolution, n_grid: int = 400) -> tuple[float, float]:
    """Peak |v| by a coarse grid then golden refinement in mp (independent of Theorem 4)."""
    with mp.workdps(sol.dps):
        return _max_speed_mp(sol, n_grid)


def speed_mp(sol: MpSolution, t: float) -> float:
    """|v(t)| of the reference solution."""
    with mp.workdps(sol.dps):
        return float(mp.sqrt(sum(_state(ax, mp.mpf(float(t)))[1] ** 2 for ax in sol.axes)))


def _max_speed_mp(sol: MpSolution, n_grid: int) -> tuple[float, float]:
    tf = sol.axes[0].tf

    def speed2(t: mp.mpf) -> mp.mpf:
        return sum(_state(ax, t)[1] ** 2 for ax in sol.axes)

    ts = [tf * k / n_grid for k in range(n_grid + 1)]
    vals = [speed2(t) for t in ts]
    k = max(range(len(vals)), key=lambda i: vals[i])
    if k in (0, n_grid):
        return float(mp.sqrt(vals[k])), float(ts[k])
    lo, hi = ts[k - 1], ts[k + 1]
    gr = (mp.sqrt(5) - 1) / 2
    for _ in range(200):
        a = hi - gr * (hi - lo)
        b = lo + gr * (hi - lo)
        if speed2(a) > speed2(b):
            hi = b
        else:
            lo = a
        if hi - lo < tf * mp.mpf(10) ** (-30):
            break
    tm = (lo + hi) / 2
    return float(mp.sqrt(speed2(tm))), float(tm)

"""Scalar kernel of the exact solution, in plain floats (the hot path of a single solve).

Per axis the path is a 1-D minimum-energy problem for the net force ``u = T + m g_eff``:
``p' = v, m v' = u - kd v``. With ``alpha = kd/m`` and the state-transition matrix
``Phi(t) = [[1, t f1(alpha t)], [0, exp(-alpha t)]]`` the controllability Gramian is
``W(t) = (1/m^2) [[t^3 g11, t^2 g12], [t^2 g12, t g22]]`` with the functions below of
``x = alpha t``. They are built from ``exp(-x)`` and ``expm1`` only, with series where the
direct formulas cancel, so every drag level from kd = 0 (the classic cubic) to Q = kd tf / m
in the hundreds and beyond is accurate to about machine precision.

The optimal force is ``u(t) = mu2(t) / m`` with ``mu(t) = Phi(tf - t)^T lam``,
``lam = W(tf)^{-1} (x_f - Phi(tf) x_0)``.
"""

from __future__ import annotations

import math

__all__ = ["G_SERIES_MAX_X", "ExactAxes", "exact_axes", "gram"]

# Below this x the series are used for g11 and g12; above, the direct formulas lose less
# than ~1e-15 relative (checked against 50-digit arithmetic).
G_SERIES_MAX_X = 0.5


def _series_coefficients(n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    # g11(x) = sum_{k>=2} (-1)^k (2^k - 2) x^(k-2) / (k+1)!
    # g12(x) = sum_{k>=1} (-1)^(k+1) (2^k - 1) x^(k-1) / (k+1)!
    c11 = tuple((-1) ** k * (2**k - 2) / math.factorial(k + 1) for k in range(2, 2 + n))
    c12 = tuple((-1) ** (k + 1) * (2**k - 1) / math.factorial(k + 1) for k in range(1, 1 + n))
    return c11, c12


# Horner order by the size of x: the first dropped term is below 1e-17 relative.
_C11_LONG, _C12_LONG = _series_coefficients(17)
_C11_SHORT, _C12_SHORT = _series_coefficients(9)
_C11_LONG_R = tuple(reversed(_C11_LONG))
_C12_LONG_R = tuple(reversed(_C12_LONG))
_C11_SHORT_R = tuple(reversed(_C11_SHORT))
_C12_SHORT_R = tuple(reversed(_C12_SHORT))


def f1(x: float) -> float:
    """(1 - exp(-x)) / x, 1 at x = 0."""
    return -math.expm1(-x) / x if x != 0.0 else 1.0


def gram(x: float) -> tuple[float, float, float, float, float]:
    """``(f1(x), g11(x), g12(x), g22(x), exp(-x))`` for ``x >= 0``.

    g11 = (1 - 2 f1(x) + f1(2x)) / x^2, g12 = (f1(x) - f1(2x)) / x, g22 = f1(2x).
    At x = 0: (1, 1/3, 1/2, 1, 1).
    """
    if x == 0.0:
        return 1.0, 1.0 / 3.0, 0.5, 1.0, 1.0
    em = math.expm1(-x)
    e = 1.0 + em
    f1x = -em / x
    f2x = -em * (2.0 + em) / (2.0 * x)  # f1(2x) = -expm1(-2x)/(2x), expm1(-2x) = em (2 + em)
    if x < G_SERIES_MAX_X:
        if x < 0.05:
            c11, c12 = _C11_SHORT_R, _C12_SHORT_R
        else:
            c11, c12 = _C11_LONG_R, _C12_LONG_R
        g11 = 0.0
        for c in c11:
            g11 = g11 * x + c
        g12 = 0.0
        for c in c12:
            g12 = g12 * x + c
    else:
        g11 = (1.0 - 2.0 * f1x + f2x) / (x * x)
        g12 = (f1x - f2x) / x
    return f1x, g11, g12, f2x, e


class ExactAxes:
    """Per-axis multipliers of the exact solution at one duration, plus J_u and H_u."""

    __slots__ = ("alpha", "f1q", "hamiltonian_u", "j_u", "lam1", "lam2", "q")

    def __init__(
        self,
        alpha: float,
        q: float,
        f1q: float,
        lam1: tuple[float, float, float],
        lam2: tuple[float, float, float],
        j_u: float,
        hamiltonian_u: float,
    ) -> None:
        self.alpha = alpha
        self.q = q
        self.f1q = f1q
        self.lam1 = lam1
        self.lam2 = lam2
        self.j_u = j_u  # integral of 1/2 |u|^2 [N^2 s]
        self.hamiltonian_u = hamiltonian_u  # dJ_u/dtf at fixed kd [N^2]


def exact_axes(
    p0: tuple[float, float, float],
    v0: tuple[float, float, float],
    pf: tuple[float, float, float],
    vf: tuple[float, float, float],
    mass_kg: float,
    drag_kg_s: float,
    tf: float,
) -> ExactAxes:
    """Solve the three 2x2 Gramian systems at duration ``tf`` (> 0)."""
    alpha = drag_kg_s / mass_kg
    q = alpha * tf
    f1q, g11, g12, g22, e = gram(q)
    a11 = tf * tf * tf * g11
    a12 = tf * tf * g12
    a22 = tf * g22
    m2 = mass_kg * mass_kg
    inv = m2 / (a11 * a22 - a12 * a12)
    tf1 = tf * f1q
    j2 = 0.0
    h = 0.0
    lam1 = [0.0, 0.0, 0.0]
    lam2 = [0.0, 0.0, 0.0]
    for i in range(3):
        d1 = pf[i] - p0[i] - v0[i] * tf1
        d2 = vf[i] - v0[i] * e
        l1 = (a22 * d1 - a12 * d2) * inv
        l2 = (a11 * d2 - a12 * d1) * inv
        lam1[i] = l1
        lam2[i] = l2
        j2 += d1 * l1 + d2 * l2
        h -= 0.5 * l2 * l2 / m2 + vf[i] * (l1 - alpha * l2)
    return ExactAxes(
        alpha, q, f1q, (lam1[0], lam1[1], lam1[2]), (lam2[0], lam2[1], lam2[2]), 0.5 * j2, h
    )

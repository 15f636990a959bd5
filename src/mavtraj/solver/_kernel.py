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

import importlib
import math
import os
from typing import Any

__all__ = [
    "C11",
    "C12",
    "G_SERIES_MAX_X",
    "ExactAxes",
    "exact_axes",
    "gram",
]

# Below this x the series are used for g11 and g12: the direct formulas lose about
# 5e-16 / x^2 relative in g11 (1e-12 at x = 0.02), so they are used only from 0.5 on, where
# both are good to ~2e-16 (checked against 40-digit arithmetic over x in [1e-9, 60]).
G_SERIES_MAX_X = 0.5


def _ieee_div(num: float, den: float) -> float:
    """num / den as C computes it (the C kernel's twin): a Gramian that underflows to zero
    (a duration like 1e-300 s) gives +-inf, not ZeroDivisionError; the caller then reports
    the non-finite solution as infeasible."""
    if den != 0.0:
        return num / den
    if num == 0.0 or math.isnan(num):
        return math.nan
    return math.copysign(math.inf, num) * math.copysign(1.0, den)


def _series_coefficients(n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    # g11(x) = sum_{k>=2} (-1)^k (2^k - 2) x^(k-2) / (k+1)!
    # g12(x) = sum_{k>=1} (-1)^(k+1) (2^k - 1) x^(k-1) / (k+1)!
    c11 = tuple((-1) ** k * (2**k - 2) / math.factorial(k + 1) for k in range(2, 2 + n))
    c12 = tuple((-1) ** (k + 1) * (2**k - 1) / math.factorial(k + 1) for k in range(1, 1 + n))
    return c11, c12


# Below G_SERIES_MAX_X the first dropped term is below 1e-17 relative with 17 terms.
SERIES_TERMS = 17
C11, C12 = _series_coefficients(SERIES_TERMS)


def _horner_source(coefs: tuple[float, ...]) -> str:
    expr = repr(coefs[-1])
    for c in reversed(coefs[:-1]):
        expr = f"{c!r} + x * ({expr})"
    return expr


# The series as straight-line code with literal coefficients: a single solve evaluates them
# once, and an unrolled expression is about twice as fast as a loop in CPython. Fewer terms
# are needed for smaller x (the first dropped term stays below 1e-17 relative).
_SERIES_SRC = f"""
def series_short(x):
    return ({_horner_source(C11[:11])}), ({_horner_source(C12[:11])})
def series_long(x):
    return ({_horner_source(C11)}), ({_horner_source(C12)})
"""
_ns: dict[str, object] = {}
exec(compile(_SERIES_SRC, "<mavtraj.solver._kernel series>", "exec"), _ns)
_series_short = _ns["series_short"]
_series_long = _ns["series_long"]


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
    if x < 0.1:
        g11, g12 = _series_short(x)  # type: ignore[operator]
    elif x < G_SERIES_MAX_X:
        g11, g12 = _series_long(x)  # type: ignore[operator]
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


def exact_axes_py(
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
    inv = _ieee_div(m2, a11 * a22 - a12 * a12)
    tf1 = tf * f1q
    # The three axes, unrolled (this is the hot path of a single solve).
    d1x = pf[0] - p0[0] - v0[0] * tf1
    d1y = pf[1] - p0[1] - v0[1] * tf1
    d1z = pf[2] - p0[2] - v0[2] * tf1
    d2x = vf[0] - v0[0] * e
    d2y = vf[1] - v0[1] * e
    d2z = vf[2] - v0[2] * e
    l1x = (a22 * d1x - a12 * d2x) * inv
    l1y = (a22 * d1y - a12 * d2y) * inv
    l1z = (a22 * d1z - a12 * d2z) * inv
    l2x = (a11 * d2x - a12 * d1x) * inv
    l2y = (a11 * d2y - a12 * d1y) * inv
    l2z = (a11 * d2z - a12 * d1z) * inv
    j_u = 0.5 * (d1x * l1x + d1y * l1y + d1z * l1z + d2x * l2x + d2y * l2y + d2z * l2z)
    h = -0.5 * (l2x * l2x + l2y * l2y + l2z * l2z) / m2 - (
        vf[0] * (l1x - alpha * l2x) + vf[1] * (l1y - alpha * l2y) + vf[2] * (l1z - alpha * l2z)
    )
    return ExactAxes(alpha, q, f1q, (l1x, l1y, l1z), (l2x, l2y, l2z), j_u, h)


def exact_hamiltonian_dt_py(
    p0: tuple[float, float, float],
    v0: tuple[float, float, float],
    pf: tuple[float, float, float],
    vf: tuple[float, float, float],
    mass_kg: float,
    drag_kg_s: float,
    tf: float,
) -> tuple[float, float]:
    """(H_u, dH_u/dtf) at fixed kd, for Newton's method on dJ/dtf = 0.

    With A = m^2 W: dA/dtf = phi phi^T, phi = (tf f1(Q), exp(-Q)) (the Gramian's integrand at
    s = tf), and d(d)/dtf = (-v0 exp(-Q), alpha v0 exp(-Q)); so per axis
    d(lam)/dtf = A^{-1} (m^2 d' - (phi . lam) phi).
    """
    alpha = drag_kg_s / mass_kg
    f1q, g11, g12, g22, e = gram(alpha * tf)
    a11 = tf * tf * tf * g11
    a12 = tf * tf * g12
    a22 = tf * g22
    m2 = mass_kg * mass_kg
    inv = _ieee_div(1.0, a11 * a22 - a12 * a12)
    tf1 = tf * f1q
    h = 0.0
    dh = 0.0
    for i in range(3):
        d1 = pf[i] - p0[i] - v0[i] * tf1
        d2 = vf[i] - v0[i] * e
        l1 = (a22 * d1 - a12 * d2) * inv * m2
        l2 = (a11 * d2 - a12 * d1) * inv * m2
        s = tf1 * l1 + e * l2
        r1 = -m2 * v0[i] * e - s * tf1
        r2 = m2 * alpha * v0[i] * e - s * e
        dl1 = (a22 * r1 - a12 * r2) * inv
        dl2 = (a11 * r2 - a12 * r1) * inv
        h -= 0.5 * l2 * l2 / m2 + vf[i] * (l1 - alpha * l2)
        dh -= l2 * dl2 / m2 + vf[i] * (dl1 - alpha * dl2)
    return h, dh


# The optional C twin (src/mavtraj/solver/_ckernel.c, built at install time where a compiler
# is available): same formulas and operation order, bit-identical results, ~10x less
# interpreter overhead on the single-solve hot path. The pure-Python kernel above is the
# reference and the fallback.
# MAVTRAJ_PURE_PYTHON=1 skips it (to compare, or to debug in Python).
def _load_c_kernel() -> Any:
    if os.environ.get("MAVTRAJ_PURE_PYTHON", "") not in ("", "0"):
        return None
    try:
        return importlib.import_module("mavtraj.solver._ckernel")
    except ImportError:  # pragma: no cover - exercised where the extension is not built
        return None


_ckernel: Any = _load_c_kernel()

KERNEL = "python" if _ckernel is None else "c"
#: The C kernel's whole free-time search (seeds, Newton, cheapest root), or None.
free_time_c: Any = None if _ckernel is None else _ckernel.free_time
#: The C kernel's exact_axes plus the total cost at a fixed duration, or None.
exact_fixed_c: Any = None if _ckernel is None else _ckernel.exact_fixed

if _ckernel is not None:
    _c_axes = _ckernel.exact_axes

    def exact_axes(
        p0: tuple[float, float, float],
        v0: tuple[float, float, float],
        pf: tuple[float, float, float],
        vf: tuple[float, float, float],
        mass_kg: float,
        drag_kg_s: float,
        tf: float,
    ) -> ExactAxes:
        """:func:`exact_axes_py`, computed by the C kernel."""
        return ExactAxes(*_c_axes(p0, v0, pf, vf, mass_kg, drag_kg_s, tf))

    exact_hamiltonian_dt = _ckernel.exact_hamiltonian_dt
else:
    exact_axes = exact_axes_py
    exact_hamiltonian_dt = exact_hamiltonian_dt_py

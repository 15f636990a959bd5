"""Small independent numerical references: cubic, quadrature, ODE, paper drag rule, long haul."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import scipy.integrate

REFERENCE_CASES_PATH = Path(__file__).with_name("reference_cases.json")
# The file above is a verbatim copy of ../shared/paper/reference_cases.json (checked by a test
# when the shared copy is present), so the tests run in any checkout.
SHARED_REFERENCE_CASES = Path(__file__).resolve().parents[3] / "shared/paper/reference_cases.json"


def load_reference_cases() -> dict:
    with REFERENCE_CASES_PATH.open() as f:
        return json.load(f)


def paper_kd_coef(drag_coefficient: float, length_m: float, air_density: float) -> float:
    """kd·tf/dist of the paper's rule kd = ½ C_D ρ (π l²/4) · dist/tf."""
    return 0.5 * drag_coefficient * air_density * math.pi * length_m**2 / 4.0


def cubic_min_energy(
    x0: Sequence[float], xf: Sequence[float], tf: float, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Classic drag-free minimum-energy (minimum ∫|a|²) cubic p(t) = p0 + v0 t + c2 t² + c3 t³.

    Returns position, velocity, acceleration (len(t), 3).
    """
    p0, v0 = np.asarray(x0[:3], float), np.asarray(x0[3:], float)
    pf, vf = np.asarray(xf[:3], float), np.asarray(xf[3:], float)
    dp = pf - p0 - v0 * tf
    dv = vf - v0
    c2 = (3.0 * dp - dv * tf) / tf**2
    c3 = (dv * tf - 2.0 * dp) / tf**3
    tt = np.asarray(t, float)[:, None]
    p = p0 + v0 * tt + c2 * tt**2 + c3 * tt**3
    v = v0 + 2.0 * c2 * tt + 3.0 * c3 * tt**2
    a = 2.0 * c2 + 6.0 * c3 * tt
    return p, v, a


def quad_cost(thrust_at: Callable[[float], np.ndarray], tf: float, time_weight: float) -> float:
    """∫0^tf ½|T|² + C_I dt by adaptive Gauss-Kronrod (scipy.integrate.quad)."""

    def integrand(t: float) -> float:
        th = thrust_at(t)
        return 0.5 * float(th @ th)

    val, _err = scipy.integrate.quad(integrand, 0.0, tf, epsabs=0.0, epsrel=1e-13, limit=500)
    return val + time_weight * tf


def simpson_cost(thrust: np.ndarray, t: np.ndarray, time_weight: float) -> float:
    """Composite Simpson of ½|T|² over samples on a uniform grid (odd count)."""
    f = 0.5 * np.sum(thrust**2, axis=1)
    return float(scipy.integrate.simpson(f, x=t)) + time_weight * float(t[-1] - t[0])


def integrate_dynamics(
    thrust_at: Callable[[float], np.ndarray],
    x0: Sequence[float],
    m: float,
    kd: float,
    gravity: Sequence[float],
    tf: float,
    wind: Sequence[float] = (0.0, 0.0, 0.0),
    rtol: float = 1e-10,
    atol_scale: float = 1.0,
) -> np.ndarray:
    """State at tf of m dv/dt = T(t) - kd (v - w) + m g from x0 (DOP853)."""
    g = np.asarray(gravity, float)
    w = np.asarray(wind, float)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        v = x[3:]
        return np.r_[v, (thrust_at(t) - kd * (v - w)) / m + g]

    sol = scipy.integrate.solve_ivp(
        rhs,
        (0.0, tf),
        np.asarray(x0, float),
        method="DOP853",
        rtol=rtol,
        atol=1e-12 * atol_scale,
    )
    assert sol.success, sol.message
    return sol.y[:, -1]


def long_haul_reference(
    x0: Sequence[float], xf: Sequence[float], m: float, kd: float, tf: float, t: np.ndarray
) -> dict[str, np.ndarray | float]:
    """Paper's Approximation 1 (eqs. 24, 25, 31), written out here in float64.

    Also its closed-form defects: p(0)-p0, v(0)-v0, p(tf)-pf, v(tf)-vf.
    """
    p0, v0 = np.asarray(x0[:3], float), np.asarray(x0[3:], float)
    pf, vf = np.asarray(xf[:3], float), np.asarray(xf[3:], float)
    a = kd / m
    z = a * tf
    lf = ((pf - p0) + (vf - v0) / a - vf * tf) / (z - 2.0)
    tt = np.asarray(t, float)[:, None]
    e_back = np.exp(a * (tt - tf))  # E(t - tf) ≤ 1
    e_fwd = np.exp(-a * tt)  # E(-t) ≤ 1
    cruise = vf + a * lf
    k = (vf - v0) / a + lf
    p = p0 + cruise * tt - lf * e_back + k * (e_fwd - 1.0)
    v = cruise - a * lf * e_back - (vf - v0 + a * lf) * e_fwd
    eq = math.exp(-z)
    return {
        "p": p,
        "v": v,
        "lf": lf,
        "defect_p0": -lf * eq,
        "defect_v0": -a * lf * eq,
        "defect_pf": k * eq,
        "defect_vf": -(vf - v0 + a * lf) * eq,
    }


def theorem3_tf(
    x0: Sequence[float], xf: Sequence[float], m: float, kd: float, g: float, time_weight: float
) -> float:
    """Paper's Theorem 3 closed-form optimal duration (long-haul, kd independent of tf)."""
    p0, v0 = np.asarray(x0[:3], float), np.asarray(x0[3:], float)
    pf, vf = np.asarray(xf[:3], float), np.asarray(xf[3:], float)
    b = (pf - p0) - (m / kd) * (vf + v0)
    return (m / kd) * (2.0 + kd**2 / m * math.sqrt(float(b @ b) / (m**2 * g**2 + 2 * time_weight)))

"""How well float64 determines the free-time optimum: the root of dJ/dtf = H(tf) + c.

A root finder stops where the *computed* H changes sign. Near the root the computed H is the
true H plus rounding noise of some amplitude dH (its terms ½|λ2|²/m² and v_f·(λ1 - α λ2)
are large and cancel at high drag, Q = kd tf / m ~ 1e4 and beyond), so every duration with
|H_true| ≲ dH is an equally valid stopping point: the root is known only to
dtf = dH / |dH/dtf| (dH/dtf = J''), and J there only to ½ J'' dtf² = ½ dH² / J''.

``root_uncertainty`` measures dH directly: the scatter of the computed H about a straight
line over tf·(1 ± 1e-6) (41 points; H is smooth, so over that span the true H is linear to
far below the noise), and J'' from the kernel's analytic dH/dtf. Two correct solvers may
then disagree by up to ~2 dtf in the duration and ½ J'' (2 dtf)² in J, nothing more.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def root_uncertainty(
    x0: Sequence[float],
    xf: Sequence[float],
    m: float,
    kd: float,
    c: float,
    tf: float,
) -> tuple[float, float]:
    """(dtf / tf, dJ): relative uncertainty of the float64 root of H + c at ``tf``, and the
    matching uncertainty of J (absolute), with a factor-4 margin on the measured noise."""
    from mavtraj.solver._kernel import exact_hamiltonian_dt

    p0, v0 = tuple(map(float, x0[:3])), tuple(map(float, x0[3:]))
    pf, vf = tuple(map(float, xf[:3])), tuple(map(float, xf[3:]))
    s = np.linspace(-1e-6, 1e-6, 41)
    h = np.array([exact_hamiltonian_dt(p0, v0, pf, vf, m, kd, tf * (1.0 + x))[0] for x in s])
    h = h + c
    d2j = abs(exact_hamiltonian_dt(p0, v0, pf, vf, m, kd, tf)[1])
    if not (np.all(np.isfinite(h)) and d2j > 0.0):
        return 0.0, 0.0
    resid = h - np.polyval(np.polyfit(s, h, 1), s)
    dh = 4.0 * float(np.max(np.abs(resid)))
    dtf = dh / d2j
    return dtf / tf, 0.5 * d2j * (2.0 * dtf) ** 2

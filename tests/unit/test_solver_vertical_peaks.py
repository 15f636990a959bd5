"""The exact plans' climb / descent peaks in closed form (Trajectory._vertical_speed_peak_closed,
used by the envelope search) against the coefficient path and dense samples."""

from __future__ import annotations

import numpy as np
import pytest

from mavtraj.solver import BoundaryState, Vehicle, solve


@pytest.mark.parametrize("q", [0.0, 1e-9, 1e-4, 0.3, 0.99, 1.5, 5.0, 19.0])
def test_closed_form_vertical_peaks_match_coefficients_and_samples(q: float) -> None:
    rng = np.random.default_rng(int(q * 1000) + 7)
    for _ in range(25):
        m = float(10 ** rng.uniform(-1, 3))
        tf = float(10 ** rng.uniform(-2, 3))
        g = (0.0, 0.0, -9.81) if rng.random() < 0.5 else tuple(rng.uniform(-12, 12, 3))
        veh = Vehicle(mass_kg=m, drag_kg_s=q * m / tf, time_weight=1.0, gravity_m_s2=g)
        x0, xf = rng.uniform(-100, 100, 6), rng.uniform(-100, 100, 6)
        sol = solve(
            BoundaryState(tuple(x0[:3]), tuple(x0[3:])),
            BoundaryState(tuple(xf[:3]), tuple(xf[3:])),
            veh,
            duration_s=tf,
            method="exact",
        )
        tr = sol.trajectory
        climb, t_climb = tr.max_climb_speed()
        descent, _ = tr.max_descent_speed()
        up = tr._up("test")
        # the general path: candidate times from the coefficients, evaluated on them
        tc = np.array(tr._vertical_speed_candidates(up))
        w = tr._eval(tc, tr.coefficients)[:, 3:6] @ up
        dense = tr.sample(np.linspace(0.0, tf, 2001)).velocity @ up
        scale = float(np.abs(dense).max())
        assert climb == pytest.approx(float(w.max()), rel=1e-12, abs=1e-12 * scale)
        assert descent == pytest.approx(float((-w).max()), rel=1e-12, abs=1e-12 * scale)
        assert climb >= dense.max() - 1e-12 * scale
        assert descent >= (-dense).max() - 1e-12 * scale
        assert 0.0 <= t_climb <= tf

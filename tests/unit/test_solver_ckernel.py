"""The optional C kernel is a bit-identical twin of the pure-Python kernel (the reference)."""

from __future__ import annotations

import os
import random

import pytest

from mavtraj.solver import BoundaryState, Vehicle, _kernel, solve
from mavtraj.solver import _solve as solve_mod
from mavtraj.solver._kernel import KERNEL, exact_axes_py, exact_hamiltonian_dt_py


def test_c_kernel_is_built_in_ci() -> None:
    # CI machines have a compiler: the fast kernel must be there (elsewhere it is optional).
    pure = os.environ.get("MAVTRAJ_PURE_PYTHON", "") not in ("", "0")
    if os.environ.get("CI") and not pure:
        assert KERNEL == "c"
    if pure:
        assert KERNEL == "python"
    assert KERNEL in ("c", "python")


def _random_problems(n: int, seed: int) -> list[tuple]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        p0 = tuple(rng.uniform(-50, 50) for _ in range(3))
        v0 = tuple(rng.uniform(-8, 8) for _ in range(3))
        pf = tuple(rng.uniform(-50, 50) for _ in range(3))
        vf = tuple(rng.uniform(-8, 8) for _ in range(3))
        m = 10 ** rng.uniform(-1, 3)
        kd = rng.choice([0.0, m * 10 ** rng.uniform(-9, -1), m * 10 ** rng.uniform(-1, 2)])
        tf = 10 ** rng.uniform(-2, 3)
        out.append((p0, v0, pf, vf, m, kd, tf))
    return out


@pytest.mark.skipif(KERNEL != "c", reason="the C kernel is not built here")
def test_c_kernel_matches_python_bit_for_bit() -> None:
    assert _kernel._ckernel is not None
    for p0, v0, pf, vf, m, kd, tf in _random_problems(3000, 11):
        py = exact_axes_py(p0, v0, pf, vf, m, kd, tf)
        c = _kernel._ckernel.exact_axes(p0, v0, pf, vf, m, kd, tf)
        assert c == (py.alpha, py.q, py.f1q, py.lam1, py.lam2, py.j_u, py.hamiltonian_u)
        assert _kernel._ckernel.exact_hamiltonian_dt(
            p0, v0, pf, vf, m, kd, tf
        ) == exact_hamiltonian_dt_py(p0, v0, pf, vf, m, kd, tf)


@pytest.mark.skipif(KERNEL != "c", reason="the C kernel is not built here")
def test_c_kernel_rejects_wrong_argument_types() -> None:
    assert _kernel._ckernel is not None
    with pytest.raises(TypeError, match="tuple of 3 floats"):
        _kernel._ckernel.exact_axes([0.0, 0.0, 0.0], (0.0,) * 3, (1.0,) * 3, (0.0,) * 3, 1.0,
                                    0.1, 1.0)  # fmt: skip
    with pytest.raises(TypeError, match="takes 7 arguments"):
        _kernel._ckernel.exact_axes((0.0,) * 3)


def test_free_time_same_with_and_without_the_c_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    cases = _random_problems(200, 5)
    with_c = []
    for p0, v0, pf, vf, m, kd, _ in cases:
        veh = Vehicle(m, kd, 3.0, (0.0, 0.0, 9.81))
        with_c.append(solve(BoundaryState(p0, v0), BoundaryState(pf, vf), veh, method="exact"))
    monkeypatch.setattr(_kernel, "free_time_c", None)
    monkeypatch.setattr(solve_mod, "exact_axes", exact_axes_py)
    monkeypatch.setattr(solve_mod, "exact_hamiltonian_dt", exact_hamiltonian_dt_py)
    for (p0, v0, pf, vf, m, kd, _), a in zip(cases, with_c, strict=True):
        veh = Vehicle(m, kd, 3.0, (0.0, 0.0, 9.81))
        b = solve(BoundaryState(p0, v0), BoundaryState(pf, vf), veh, method="exact")
        assert b.status == a.status
        assert b.duration_s == pytest.approx(a.duration_s, rel=1e-12)
        assert b.cost == pytest.approx(a.cost, rel=1e-13)


def test_fixed_duration_same_with_and_without_the_c_kernel(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    cases = _random_problems(500, 9)
    vehicles = [Vehicle(m, kd, 2.0, (0.0, 0.5, 9.81), wind_m_s=(1.0, -2.0, 0.0))
                for (_, _, _, _, m, kd, _) in cases]  # fmt: skip
    with_c = [
        solve(BoundaryState(p0, v0), BoundaryState(pf, vf), veh, tf, method="exact")
        for (p0, v0, pf, vf, _, _, tf), veh in zip(cases, vehicles, strict=True)
    ]
    monkeypatch.setattr(_kernel, "exact_fixed_c", None)
    monkeypatch.setattr(solve_mod, "exact_axes", exact_axes_py)
    for (p0, v0, pf, vf, _, _, tf), veh, a in zip(cases, vehicles, with_c, strict=True):
        b = solve(BoundaryState(p0, v0), BoundaryState(pf, vf), veh, tf, method="exact")
        assert b.cost == a.cost  # same operations in the same order: bit for bit
        assert b.trajectory is not None and a.trajectory is not None
        assert b.trajectory.max_thrust() == a.trajectory.max_thrust()

"""Thin helpers that build mavtraj.solver inputs from the reference-case layout (z-up, x = p, v).

Only plumbing: no numbers of the solver are computed here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def states(x0: Sequence[float], xf: Sequence[float]) -> tuple[Any, Any]:
    from mavtraj.solver import BoundaryState

    return (
        BoundaryState(position_m=tuple(x0[:3]), velocity_m_s=tuple(x0[3:])),
        BoundaryState(position_m=tuple(xf[:3]), velocity_m_s=tuple(xf[3:])),
    )


def vehicle(
    m: float,
    kd: float,
    time_weight: float,
    g: float | Sequence[float],
    wind: Sequence[float] = (0.0, 0.0, 0.0),
    aero: tuple[float, float, float] | None = None,
) -> Any:
    """g: magnitude (z-up, gravity (0, 0, -g)) or a full vector; aero: (C_D, l, rho)."""
    from mavtraj.solver import AeroDrag, Vehicle

    gvec = (0.0, 0.0, -float(g)) if np.isscalar(g) else tuple(float(x) for x in g)  # type: ignore[arg-type]
    aero_obj = None
    if aero is not None:
        cd, length, rho = aero
        aero_obj = AeroDrag(drag_coefficient=cd, length_m=length, air_density_kg_m3=rho)
        kd = 0.0
    return Vehicle(
        mass_kg=m,
        drag_kg_s=kd,
        time_weight=time_weight,
        gravity_m_s2=gvec,
        wind_m_s=tuple(float(x) for x in wind),
        aero=aero_obj,
    )


def case_problem(case: dict, aero: tuple[float, float, float] | None = None) -> tuple:
    i = case["inputs"]
    start, goal = states(i["x0"], i["xf"])
    veh = vehicle(i["m"], i["kd"], i["C_I"], i["g"], aero=aero)
    return start, goal, veh


def sample(sol: Any, t: Sequence[float] | np.ndarray) -> Any:
    return sol.trajectory.sample(np.asarray(t, dtype=float))


def thrust_fn(sol: Any):
    traj = sol.trajectory

    def thrust_at(t: float) -> np.ndarray:
        return traj.sample(np.array([t], dtype=float)).thrust[0]

    return thrust_at

"""Direct-transcription QP of the fixed-time problem (independent of any closed form).

Decision variables per axis: the states x_1..x_N (position, velocity) at the nodes
t_k = k h, h = tf/N, and a piecewise-constant thrust T_0..T_{N-1}. The dynamics
m dv/dt = T - kd (v - w) + m g are linear with a constant input over each interval, so
they are discretised *exactly* (matrix exponential of the augmented system, no Euler
error): x_{k+1} = Ad x_k + Bd (T_k + m g + kd w). The problem

    min Σ ½ T_k² h + C_I tf   s.t. dynamics, x_0 = start, x_N = goal

is an equality-constrained QP, solved as one sparse KKT linear system. Because a
piecewise-constant thrust is an admissible control of the continuous problem, the
transcription's optimum is an upper bound of the true J*, approached as O(h²).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla


@dataclass(frozen=True)
class TranscriptionResult:
    cost: float
    t_nodes: np.ndarray  # (N+1,)
    position: np.ndarray  # (N+1, 3)
    velocity: np.ndarray  # (N+1, 3)
    thrust: np.ndarray  # (N, 3), constant on [t_k, t_{k+1})


def exact_discretisation(m: float, kd: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) for x = (p, v), x' = A x + b·(force), by expm of the augmented matrix."""
    a = np.array(
        [
            [0.0, 1.0, 0.0],
            [0.0, -kd / m, 1.0 / m],
            [0.0, 0.0, 0.0],
        ]
    )
    e = scipy.linalg.expm(a * h)
    return e[:2, :2], e[:2, 2]


def _axis_qp(
    p0: float,
    v0: float,
    pf: float,
    vf: float,
    ad: np.ndarray,
    bd: np.ndarray,
    const_force: float,
    n: int,
    h: float,
) -> tuple[np.ndarray, np.ndarray]:
    # variable order: z = [x_1 (2), ..., x_N (2), T_0, ..., T_{N-1}]
    nx = 2 * n
    nz = nx + n
    rows, cols, vals = [], [], []
    rhs = np.zeros(2 * n + 2)
    for k in range(n):
        # x_{k+1} - Ad x_k - Bd T_k = Bd c
        for i in range(2):
            r = 2 * k + i
            rows.append(r)
            cols.append(2 * k + i)
            vals.append(1.0)
            if k > 0:
                for j in range(2):
                    rows.append(r)
                    cols.append(2 * (k - 1) + j)
                    vals.append(-ad[i, j])
            rows.append(r)
            cols.append(nx + k)
            vals.append(-bd[i])
            rhs[r] = bd[i] * const_force
            if k == 0:
                rhs[r] += ad[i, 0] * p0 + ad[i, 1] * v0
    # terminal constraint x_N = (pf, vf)
    for i in range(2):
        rows.append(2 * n + i)
        cols.append(2 * (n - 1) + i)
        vals.append(1.0)
    rhs[2 * n] = pf
    rhs[2 * n + 1] = vf
    aeq = sp.csr_matrix((vals, (rows, cols)), shape=(2 * n + 2, nz))
    hess = sp.diags(np.r_[np.zeros(nx), np.full(n, h)])
    kkt = sp.bmat([[hess, aeq.T], [aeq, None]], format="csc")
    sol = spla.spsolve(kkt, np.r_[np.zeros(nz), rhs])
    x = sol[:nx].reshape(n, 2)
    thrust = sol[nx:nz]
    return np.vstack([[p0, v0], x]), thrust


def solve_transcription(
    x0: Sequence[float],
    xf: Sequence[float],
    m: float,
    kd: float,
    time_weight: float,
    gravity: Sequence[float],
    tf: float,
    n: int,
    wind: Sequence[float] = (0.0, 0.0, 0.0),
) -> TranscriptionResult:
    h = tf / n
    ad, bd = exact_discretisation(m, kd, h)
    pos = np.empty((n + 1, 3))
    vel = np.empty((n + 1, 3))
    thr = np.empty((n, 3))
    for i in range(3):
        xs, t_i = _axis_qp(
            x0[i], x0[i + 3], xf[i], xf[i + 3], ad, bd, m * gravity[i] + kd * wind[i], n, h
        )
        pos[:, i], vel[:, i], thr[:, i] = xs[:, 0], xs[:, 1], t_i
    cost = 0.5 * float(np.sum(thr**2)) * h + time_weight * tf
    return TranscriptionResult(cost, np.linspace(0.0, tf, n + 1), pos, vel, thr)

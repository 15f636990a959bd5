"""solve(): fixed or optimal free final time, exact or long-haul, within a flight envelope.

The envelope (:class:`~mavtraj.solver.Limits`): speed, thrust and tilt, and the autopilots'
horizontal / climb / descent speeds and horizontal / up / down accelerations.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from mavtraj.errors import InvalidInputError
from mavtraj.solver import _kernel
from mavtraj.solver._kernel import ExactAxes, exact_axes, exact_hamiltonian_dt
from mavtraj.solver._limits import (
    LIMIT_UNITS,
    SPEED_LIMITS,
    Limits,
    dominant_limit,
    limit_excess,
    search_excess,
)
from mavtraj.solver._trajectory import FloatArray, Trajectory
from mavtraj.solver._types import AeroDrag, BoundaryState, Vec3, Vehicle, finite_float

__all__ = [
    "LONG_HAUL_MIN_Q",
    "Method",
    "Problem",
    "Solution",
    "Status",
    "solve",
]

Method = Literal["auto", "exact", "long_haul"]
Status = Literal["ok", "limit_binding", "infeasible"]

#: ``method="auto"`` considers the long-haul approximation only from this Q = kd tf / m on
#: (the paper's Remark 2); it is then used only if its closed-form boundary defect is small.
LONG_HAUL_MIN_Q = 3.0
#: Default bound on the long-haul boundary defect for ``method="auto"`` [m] (and [m/s]).
LONG_HAUL_TOL_M = 1e-6
#: ``method="auto"`` also wants the defect within this fraction of the flight's size.
LONG_HAUL_REL_TOL = 1e-9
#: Poly-basis order: terms until q^k/k! falls below this (relative to the leading terms).
_POLY_TRUNC = 1e-18
#: Relative tolerance of the free-time and limit searches on the duration.
_TF_RTOL = 1e-13
#: How far (factor over the unconstrained optimum) a limit search may extend the duration.
_MAX_STRETCH = 2.0**40


@dataclass(frozen=True, slots=True)
class Problem:
    """Everything that determines a solve; ``repr`` is a pasteable call that reproduces it."""

    start: BoundaryState
    goal: BoundaryState
    vehicle: Vehicle
    duration_s: float | None = None
    max_speed_m_s: float | None = None
    max_thrust_n: float | None = None
    method: Method = "auto"
    long_haul_tol_m: float = LONG_HAUL_TOL_M
    max_tilt_deg: float | None = None
    # The autopilots' envelope (see mavtraj.solver.Limits; vertical = along gravity).
    max_horizontal_speed_m_s: float | None = None
    max_climb_speed_m_s: float | None = None
    max_descent_speed_m_s: float | None = None
    max_horizontal_acceleration_m_s2: float | None = None
    max_up_acceleration_m_s2: float | None = None
    max_down_acceleration_m_s2: float | None = None

    @property
    def limits(self) -> Limits:
        """Every limit of this problem as one :class:`Limits`."""
        return Limits(**{name: getattr(self, name) for name in _LIMIT_FIELDS})

    def __repr__(self) -> str:
        args = [repr(self.start), repr(self.goal), repr(self.vehicle)]
        for name in ("duration_s", "max_speed_m_s", "max_thrust_n", "max_tilt_deg"):
            v = getattr(self, name)
            if v is not None:
                args.append(f"{name}={v!r}")
        env = {n: getattr(self, n) for n in _ENVELOPE_FIELDS if getattr(self, n) is not None}
        if env:
            args.append("limits=Limits(" + ", ".join(f"{k}={v!r}" for k, v in env.items()) + ")")
        if self.method != "auto":
            args.append(f"method={self.method!r}")
        if self.long_haul_tol_m != LONG_HAUL_TOL_M:
            args.append(f"long_haul_tol_m={self.long_haul_tol_m!r}")
        return f"solve({', '.join(args)})"

    def to_dict(self) -> dict[str, Any]:
        v = self.vehicle
        return {
            "start": {
                "position_m": list(self.start.position_m),
                "velocity_m_s": list(self.start.velocity_m_s),
            },
            "goal": {
                "position_m": list(self.goal.position_m),
                "velocity_m_s": list(self.goal.velocity_m_s),
            },
            "vehicle": {
                "mass_kg": v.mass_kg,
                "drag_kg_s": v.drag_kg_s,
                "time_weight": v.time_weight,
                "gravity_m_s2": list(v.gravity_m_s2),
                "wind_m_s": list(v.wind_m_s),
                "aero": None
                if v.aero is None
                else {
                    "drag_coefficient": v.aero.drag_coefficient,
                    "length_m": v.aero.length_m,
                    "air_density_kg_m3": v.aero.air_density_kg_m3,
                },
            },
            "duration_s": self.duration_s,
            "max_speed_m_s": self.max_speed_m_s,
            "max_thrust_n": self.max_thrust_n,
            "max_tilt_deg": self.max_tilt_deg,
            **{name: getattr(self, name) for name in _ENVELOPE_FIELDS},
            "method": self.method,
            "long_haul_tol_m": self.long_haul_tol_m,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Problem:
        try:
            veh = dict(d["vehicle"])
            aero = veh.pop("aero", None)
            return cls(
                start=BoundaryState(**d["start"]),
                goal=BoundaryState(**d["goal"]),
                vehicle=Vehicle(**veh, aero=None if aero is None else AeroDrag(**aero)),
                duration_s=d.get("duration_s"),
                max_speed_m_s=d.get("max_speed_m_s"),
                max_thrust_n=d.get("max_thrust_n"),
                max_tilt_deg=d.get("max_tilt_deg"),
                method=d.get("method", "auto"),
                long_haul_tol_m=d.get("long_haul_tol_m", LONG_HAUL_TOL_M),
                **{name: d.get(name) for name in _ENVELOPE_FIELDS},
            )
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"malformed problem description: {exc}") from None

    def solve(self) -> Solution:
        env = {n: getattr(self, n) for n in _ENVELOPE_FIELDS if getattr(self, n) is not None}
        return solve(
            self.start,
            self.goal,
            self.vehicle,
            self.duration_s,
            max_speed_m_s=self.max_speed_m_s,
            max_thrust_n=self.max_thrust_n,
            max_tilt_deg=self.max_tilt_deg,
            limits=Limits(**env) if env else None,
            method=self.method,
            long_haul_tol_m=self.long_haul_tol_m,
        )


#: The limits a Problem carries: the original three, then the envelope's six.
_ENVELOPE_FIELDS: tuple[str, ...] = (
    "max_horizontal_speed_m_s",
    "max_climb_speed_m_s",
    "max_descent_speed_m_s",
    "max_horizontal_acceleration_m_s2",
    "max_up_acceleration_m_s2",
    "max_down_acceleration_m_s2",
)
_LIMIT_FIELDS: tuple[str, ...] = (
    "max_speed_m_s",
    "max_thrust_n",
    "max_tilt_deg",
    *_ENVELOPE_FIELDS,
)


class Solution:
    """What a solve found. ``status`` says what happened; ``trajectory`` is None if infeasible.

    status: ``"ok"`` (optimal, or the fixed duration asked for, limits respected),
    ``"limit_binding"`` (the optimum broke a limit: this is the cheapest duration that
    respects them all; ``binding_limits`` names the limits at their bound),
    ``"infeasible"`` (no plan: ``message`` names the limit and its value).

    Attributes: duration_s [s]; cost J (including C_I * duration); method ("exact" or
    "long_haul"); drag_kg_s (the kd used); characteristic_q (Q = kd tf / m);
    boundary_defect_m / boundary_defect_m_s (the long-haul approximation's closed-form
    boundary error; 0 for exact); solve_time_s; iterations (cost or root evaluations).
    """

    __slots__ = (
        "_args",
        "_problem",
        "binding_limits",
        "boundary_defect_m",
        "boundary_defect_m_s",
        "characteristic_q",
        "cost",
        "drag_kg_s",
        "duration_s",
        "extra",
        "iterations",
        "message",
        "method",
        "solve_time_s",
        "status",
        "trajectory",
    )

    def __init__(
        self,
        status: Status,
        problem: Problem | tuple[Any, ...],
        trajectory: Trajectory | None,
        duration_s: float,
        cost: float,
        method: Literal["exact", "long_haul"],
        drag_kg_s: float,
        characteristic_q: float,
        boundary_defect_m: float = 0.0,
        boundary_defect_m_s: float = 0.0,
        message: str = "",
        solve_time_s: float = 0.0,
        iterations: int = 0,
        extra: dict[str, float] | None = None,
        binding_limits: tuple[str, ...] = (),
    ) -> None:
        self.status = status
        self.binding_limits = binding_limits
        # The problem is built on first access: a single solve is cheaper without it.
        if isinstance(problem, Problem):
            self._problem: Problem | None = problem
            self._args: tuple[Any, ...] = ()
        else:
            self._problem = None
            self._args = problem
        self.trajectory = trajectory
        self.duration_s = duration_s
        self.cost = cost
        self.method = method
        self.drag_kg_s = drag_kg_s
        self.characteristic_q = characteristic_q
        self.boundary_defect_m = boundary_defect_m
        self.boundary_defect_m_s = boundary_defect_m_s
        self.message = message
        self.solve_time_s = solve_time_s
        self.iterations = iterations
        self.extra = {} if extra is None else extra
        if status != "infeasible" and not (math.isfinite(duration_s) and math.isfinite(cost)):
            self._not_finite()

    def _not_finite(self) -> None:
        """Never "ok" with a non-finite duration or cost (inputs at the edge of float range)."""
        self.message = (
            f"the solution is not finite (duration {self.duration_s!r} s, cost {self.cost!r}): "
            "the inputs are outside what double precision can represent"
        )
        self.status = "infeasible"
        self.trajectory = None

    # Optional fields a fast solve leaves unset (slots raise AttributeError until set).
    _DEFAULTS: ClassVar[dict[str, Any]] = {
        "boundary_defect_m": 0.0,
        "boundary_defect_m_s": 0.0,
        "message": "",
        "iterations": 0,
        "_problem": None,
        "binding_limits": (),
    }

    def __getattr__(self, name: str) -> Any:
        try:
            return Solution._DEFAULTS[name]
        except KeyError:
            if name == "extra":
                return {}
            raise AttributeError(name) from None

    @classmethod
    def _fast(
        cls,
        args: tuple[Any, ...],
        trajectory: Trajectory,
        duration_s: float,
        cost: float,
        drag_kg_s: float,
        characteristic_q: float,
        solve_time_s: float,
    ) -> Solution:
        """An exact "ok" solution with only the essential fields set (the hot path)."""
        self = object.__new__(cls)
        self.status = "ok"
        self._args = args
        self.trajectory = trajectory
        self.duration_s = duration_s
        self.cost = cost
        self.method = "exact"
        self.drag_kg_s = drag_kg_s
        self.characteristic_q = characteristic_q
        self.solve_time_s = solve_time_s
        if not (math.isfinite(cost) and math.isfinite(duration_s)):
            self._not_finite()
        return self

    @property
    def problem(self) -> Problem:
        if self._problem is None:
            self._problem = Problem(*self._args)
        return self._problem

    @property
    def ok(self) -> bool:
        return self.status != "infeasible"

    def __repr__(self) -> str:
        return (
            f"Solution(status={self.status!r}, duration_s={self.duration_s!r}, "
            f"cost={self.cost!r}, method={self.method!r}, message={self.message!r})"
            f"  # {self.problem!r}"
        )

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary (the CLI's ``--json`` output)."""
        out: dict[str, Any] = {
            "status": self.status,
            "message": self.message,
            "duration_s": self.duration_s,
            "cost": self.cost,
            "method": self.method,
            "drag_kg_s": self.drag_kg_s,
            "characteristic_q": self.characteristic_q,
            "boundary_defect_m": self.boundary_defect_m,
            "boundary_defect_m_s": self.boundary_defect_m_s,
            "solve_time_s": self.solve_time_s,
        }
        out["binding_limits"] = list(self.binding_limits)
        if self.trajectory is not None:
            tr = self.trajectory
            vmax, tv = tr.max_speed()
            tmax, tt = tr.max_thrust()
            amax, ta = tr.max_acceleration()
            if any(tr.vehicle.gravity_m_s2):
                tilt, ttilt = tr.max_tilt()
                out.update(max_tilt_deg=tilt, t_max_tilt_s=ttilt)
                for key, fn in (
                    ("max_horizontal_speed_m_s", tr.max_horizontal_speed),
                    ("max_climb_speed_m_s", tr.max_climb_speed),
                    ("max_descent_speed_m_s", tr.max_descent_speed),
                    ("max_horizontal_acceleration_m_s2", tr.max_horizontal_acceleration),
                    ("max_up_acceleration_m_s2", tr.max_up_acceleration),
                    ("max_down_acceleration_m_s2", tr.max_down_acceleration),
                ):
                    val, when = fn()
                    out[key] = val
                    out["t_" + key.rsplit("_m_s", 1)[0] + "_s"] = when
            out.update(
                max_speed_m_s=vmax,
                t_max_speed_s=tv,
                max_thrust_n=tmax,
                t_max_thrust_s=tt,
                max_acceleration_m_s2=amax,
                t_max_acceleration_s=ta,
            )
        out.update(self.extra)
        out["problem"] = self.problem.to_dict()
        # strict JSON: an unknown number (an infeasible plan's duration, cost) is null
        for k, v in out.items():
            if isinstance(v, float) and not math.isfinite(v):
                out[k] = None
        return out

    def to_json(self) -> str:
        """Summary and problem as JSON; ``Problem.from_dict(d["problem"]).solve()`` redoes it."""
        return json.dumps(self.summary(), indent=2)


# --------------------------------------------------------------------------------------------
class _ExactBuilder:
    """Builds the exact trajectory's coefficient matrix on first use (see _trajectory)."""

    __slots__ = ("ax", "g", "kd", "m", "p0", "tf", "v0", "vf")

    def __init__(
        self,
        ax: ExactAxes,
        p0: Vec3,
        v0: Vec3,
        m: float,
        kd: float,
        tf: float,
        g: Vec3,
        vf: Vec3 = (0.0, 0.0, 0.0),
    ) -> None:
        self.ax, self.p0, self.v0, self.m, self.kd, self.tf, self.g = ax, p0, v0, m, kd, tf, g
        self.vf = vf

    def thrust_ends(self) -> tuple[Vec3, Vec3]:
        """T(0) and T(tf) straight from the multipliers: u(0) = mu2(0)/m, u(tf) = lam2/m."""
        ax, m, g = self.ax, self.m, self.g
        a = ax.f1q * self.tf
        e = math.exp(-ax.q)
        l1, l2 = ax.lam1, ax.lam2
        t0 = tuple((a * l1[i] + e * l2[i]) / m - m * g[i] for i in range(3))
        t1 = tuple(l2[i] / m - m * g[i] for i in range(3))
        return (t0[0], t0[1], t0[2]), (t1[0], t1[1], t1[2])

    def accel_ends(self) -> tuple[Vec3, Vec3]:
        """dv/dt at 0 and tf: (u - kd v)/m with u(0), u(tf) as in :meth:`thrust_ends` and
        v the boundary velocities (which the exact solution meets)."""
        ax, m = self.ax, self.m
        a = ax.f1q * self.tf
        e = math.exp(-ax.q)
        l1, l2 = ax.lam1, ax.lam2
        alpha = ax.alpha
        v0, vf = self.v0, self.vf
        m2 = m * m
        a0 = tuple((a * l1[i] + e * l2[i]) / m2 - alpha * v0[i] for i in range(3))
        a1 = tuple(l2[i] / m2 - alpha * vf[i] for i in range(3))
        return (a0[0], a0[1], a0[2]), (a1[0], a1[1], a1[2])

    def __call__(self) -> FloatArray:
        ax, m, kd, tf = self.ax, self.m, self.kd, self.tf
        alpha, q = ax.alpha, ax.q
        lam1 = np.array(ax.lam1)
        lam2 = np.array(ax.lam2)
        p0a, v0a, gea = np.array(self.p0), np.array(self.v0), np.array(self.g)
        if q >= 1.0:
            # Exponential basis [1, t, exp(-alpha t), exp(-alpha (tf - t))]:
            # u = U0 + U1 y, v = Vc + Vz z + Vy y, p = integral of v, T = u - m g.
            u0 = lam1 / kd
            u1 = (lam2 - lam1 / alpha) / m
            vc = u0 / kd
            vy = u1 / (2.0 * kd)
            e = math.exp(-q)
            vz = v0a - vc - vy * e
            c = np.zeros((4, 12))
            c[0, 0:3] = p0a + vz / alpha - vy * e / alpha
            c[1, 0:3] = vc
            c[2, 0:3] = -vz / alpha
            c[3, 0:3] = vy / alpha
            c[0, 3:6] = vc
            c[2, 3:6] = vz
            c[3, 3:6] = vy
            c[2, 6:9] = -alpha * vz
            c[3, 6:9] = alpha * vy
            c[0, 9:12] = u0 - m * gea
            c[3, 9:12] = u1
            return c
        # Taylor expansion in s = t/tf of u' = alpha u - lam1/m, m v' = u - kd v, p' = v.
        n = 4
        term = 1.0
        while n < 40:
            term *= q / n
            if term < _POLY_TRUNC:
                break
            n += 1
        n += 2
        # In plain floats (3-vectors: the interpreter beats numpy's per-call overhead); the
        # same operations in the same order as elementwise numpy, so the same bits.
        tfq = tf * ax.f1q
        e = math.exp(-q)
        l1, l2 = ax.lam1, ax.lam2
        u = [(tfq * l1[i] + e * l2[i]) / m for i in range(3)]
        v = list(self.v0)
        p = list(self.p0)
        kick = [tf * l1[i] / m for i in range(3)]
        rows = []
        for k in range(n):
            rows.append([*p, *v, 0.0, 0.0, 0.0, *u])
            k1 = k + 1
            kk = kick if k == 0 else (0.0, 0.0, 0.0)
            p, v, u = (
                [tf * v[i] / k1 for i in range(3)],
                [(tf * u[i] / m - q * v[i]) / k1 for i in range(3)],
                [(q * u[i] - kk[i]) / k1 for i in range(3)],
            )
        c = np.array(rows)
        # acceleration dv/dt = (1/tf) dV/ds; thrust T = u - m g
        kk_col = np.arange(1, n, dtype=np.float64)[:, None]
        c[:-1, 6:9] = kk_col * c[1:, 3:6] / tf
        c[0, 9:12] -= m * gea
        return c


class _Case:
    """One problem with its constants precomputed, shared by every candidate duration."""

    __slots__ = ("ci", "dist", "dp", "dv", "g", "m", "p0", "pf", "v0", "veh", "vf")

    def __init__(self, start: BoundaryState, goal: BoundaryState, veh: Vehicle) -> None:
        self.veh = veh
        self.p0, self.v0 = start.position_m, start.velocity_m_s
        self.pf, self.vf = goal.position_m, goal.velocity_m_s
        self.m = veh.mass_kg
        self.ci = veh.time_weight
        self.g = veh.gravity_m_s2
        self.dp = tuple(b - a for a, b in zip(self.p0, self.pf, strict=True))
        self.dv = tuple(b - a for a, b in zip(self.v0, self.vf, strict=True))
        self.dist = math.sqrt(sum(x * x for x in self.dp))

    def kd(self, tf: float) -> float:
        return self.veh.drag_for(self.dist, tf)

    def geff(self, kd: float) -> Vec3:
        if kd == 0.0 or self.veh.wind_m_s == (0.0, 0.0, 0.0):
            return self.g
        return self.veh.effective_gravity(kd)

    def boundary_cost(self, kd: float, ge: Vec3) -> float:
        """Cost terms that do not depend on the path: -m g.(m dv + kd dp) + 1/2 m^2 |g|^2 per s."""
        m = self.m
        s = 0.0
        for i in range(3):
            s += ge[i] * (m * self.dv[i] + kd * self.dp[i])
        return -m * s

    def hover_rate(self, ge: Vec3) -> float:
        return 0.5 * self.m * self.m * (ge[0] ** 2 + ge[1] ** 2 + ge[2] ** 2) + self.ci

    # -- exact ----------------------------------------------------------------------------
    def exact(self, tf: float) -> tuple[ExactAxes, float, float, Vec3]:
        kd = self.kd(tf)
        ax = exact_axes(self.p0, self.v0, self.pf, self.vf, self.m, kd, tf)
        ge = self.geff(kd)
        cost = ax.j_u + self.boundary_cost(kd, ge) + self.hover_rate(ge) * tf
        return ax, cost, kd, ge

    def exact_cost(self, tf: float) -> float:
        return self.exact(tf)[1]

    def exact_trajectory(self, tf: float, problem: Problem) -> tuple[Trajectory, float, float]:
        ax, cost, kd, ge = self.exact(tf)
        traj = Trajectory(
            "exp" if ax.q >= 1.0 else "poly",
            _ExactBuilder(ax, self.p0, self.v0, self.m, kd, tf, ge, self.vf),
            ax.alpha,
            tf,
            kd,
            cost,
            "exact",
            problem.start,
            problem.goal,
            problem.vehicle,
        )
        return traj, cost, kd

    # -- long haul --------------------------------------------------------------------------
    def long_haul(
        self, tf: float
    ) -> tuple[float, float, float, float, Vec3, FloatArray, FloatArray]:
        """(cost, kd, defect_m, defect_m_s, g_eff, lf, K1) of Approximation 1 at ``tf``."""
        kd = self.kd(tf)
        m = self.m
        if kd <= 0.0:
            raise InvalidInputError("method='long_haul' needs drag: Vehicle.drag_kg_s is 0")
        alpha = kd / m
        q = alpha * tf
        if q <= 2.0:
            raise InvalidInputError(
                f"method='long_haul' needs Q = kd*tf/m > 2 (the paper uses it from 3), got "
                f"Q={q!r} at duration_s={tf!r}"
            )
        p0, v0, pf, vf = (np.array(x) for x in (self.p0, self.v0, self.pf, self.vf))
        lf = ((pf - p0) + (vf - v0) / alpha - vf * tf) / (q - 2.0)
        k1 = vf + alpha * lf
        k2 = (vf - v0) / alpha + lf
        ge = self.geff(kd)
        gea = np.array(ge)
        e = math.exp(-q)
        # Boundary defects (closed form, all proportional to exp(-Q)):
        # p(0)-p0 = -lf E, v(0)-v0 = -alpha lf E, p(tf)-pf = k2 E, v(tf)-vf = -alpha k2 E.
        nlf, nk2 = float(np.linalg.norm(lf)), float(np.linalg.norm(k2))
        defect_m = max(nlf, nk2) * e
        defect_m_s = alpha * max(nlf, nk2) * e
        # The paper's eq. (26), written for any gravity vector (paper: g = (0, 0, -g), z up).
        # It is the integral of 1/2|T|^2 + C_I of the approximate thrust
        # T = (kd k1 - m g) - 2 kd alpha lf exp(-alpha (tf - t)) with exp(-Q) terms dropped,
        # so it differs from quadrature of the long-haul thrust by O(exp(-Q)).
        cost = (
            (self.hover_rate(ge) - m * kd * (gea @ vf) - kd * kd * (gea @ lf)) * tf
            + 2.0 * m * kd * (gea @ lf)
            + 0.5 * kd * kd * tf * (k1 @ k1)
            + kd**3 / m * (lf @ lf)
            - 2.0 * kd * kd * (lf @ k1)
        )
        return float(cost), kd, defect_m, defect_m_s, ge, lf, k1

    def long_haul_cost(self, tf: float) -> float:
        return self.long_haul(tf)[0]

    def long_haul_trajectory(
        self, tf: float, problem: Problem
    ) -> tuple[Trajectory, float, float, float, float]:
        cost, kd, dm, dms, ge, lf, k1 = self.long_haul(tf)
        m = self.m
        alpha = kd / m
        p0, v0, vf = np.array(self.p0), np.array(self.v0), np.array(self.vf)
        k2 = (vf - v0) / alpha + lf
        gea = np.array(ge)

        def build() -> FloatArray:
            c = np.zeros((4, 12))
            c[0, 0:3] = p0 - k2
            c[1, 0:3] = k1
            c[2, 0:3] = k2
            c[3, 0:3] = -lf
            c[0, 3:6] = k1
            c[2, 3:6] = -alpha * k2
            c[3, 3:6] = -alpha * lf
            c[2, 6:9] = alpha * alpha * k2
            c[3, 6:9] = -alpha * alpha * lf
            c[0, 9:12] = kd * k1 - m * gea
            c[3, 9:12] = -2.0 * kd * alpha * lf
            return c

        traj = Trajectory(
            "exp",
            build,
            alpha,
            tf,
            kd,
            cost,
            "long_haul",
            problem.start,
            problem.goal,
            problem.vehicle,
        )
        return traj, cost, kd, dm, dms

    def theorem3(self, kd: float) -> float | None:
        """Theorem 3's optimal duration of the long-haul approximation at a fixed kd."""
        m = self.m
        alpha = kd / m
        ge = self.geff(kd)
        den = m * m * (ge[0] ** 2 + ge[1] ** 2 + ge[2] ** 2) + 2.0 * self.ci
        if den <= 0.0 or alpha == 0.0:  # (a subnormal kd underflows to alpha = 0)
            return None
        b2 = 0.0
        for i in range(3):
            b = self.dp[i] - (self.vf[i] + self.v0[i]) / alpha
            b2 += b * b
        t3 = 2.0 / alpha + kd * math.sqrt(b2 / den)
        # a vanishing kd (1e-300) makes 2/alpha overflow: no long-haul duration then
        return t3 if math.isfinite(t3) else None

    def is_trivial(self) -> bool:
        return self.dist == 0.0 and self.v0 == (0.0, 0.0, 0.0) and self.vf == (0.0, 0.0, 0.0)

    # -- free time --------------------------------------------------------------------------
    def drag_free_seeds(self) -> list[float]:
        """Local minima of J at kd = 0: roots of c T^4 - 2m^2 S2 T^2 + 12 m^2 S1 T - 18 m^2 S0
        where dJ/dT turns from - to + (one or two; see :func:`_quartic_minima`)."""
        m2 = self.m * self.m
        c = self.hover_rate(self.geff(self.veh.drag_kg_s))
        s0, s1, s2 = _moment_sums(self.p0, self.v0, self.pf, self.vf)
        if c <= 0.0:  # no gravity, no time weight: any positive start will do
            return [max(math.sqrt(s0) / max(math.sqrt(s2), 1.0), 1.0)]
        return _quartic_minima(2.0 * m2 * s2 / c, 12.0 * m2 * s1 / c, 18.0 * m2 * s0 / c)

    def free_time_exact_fixed_kd(self) -> tuple[float | None, int, str]:
        """Root of dJ/dtf = H_u(tf) + hover_rate = 0 (kd fixed); (tf, evaluations, why-not)."""
        kd = self.veh.drag_kg_s
        c = self.hover_rate(self.geff(kd))
        if c <= 0.0:
            return (
                None,
                0,
                (
                    "no finite optimal duration: time_weight and gravity are both zero "
                    "(every longer flight is cheaper); give duration_s"
                ),
            )
        seeds = self.drag_free_seeds()
        if kd > 0.0:
            t3 = self.theorem3(kd)
            if t3 is not None and t3 * kd / self.m > LONG_HAUL_MIN_Q:
                seeds.append(t3)
        tf, n = _best_exact_root(self.p0, self.v0, self.pf, self.vf, self.m, kd, c, seeds)
        if tf is None:
            return None, n, "no finite optimal duration found (dJ/dtf does not change sign)"
        return tf, n, ""

    def exact_local_minima(self) -> list[float]:
        """Every local minimum of the exact J(tf) the free-time search starts from (one, or
        two where J*(tf) has two): a limit search must look around each."""
        seeds = self.drag_free_seeds()
        if self.veh.aero is not None:
            return [self.minimize_cost(self.exact_cost, seed)[0] for seed in seeds]
        kd = self.veh.drag_kg_s
        c = self.hover_rate(self.geff(kd))
        if c <= 0.0 or len(seeds) < 2:
            return []
        out: list[float] = []
        for seed in seeds:
            tf, _ = _best_exact_root(self.p0, self.v0, self.pf, self.vf, self.m, kd, c, [seed])
            if tf is not None:
                out.append(tf)
        return out

    def minimize_cost(self, cost_fn: Any, guess: float) -> tuple[float, int]:
        """Bounded Brent minimisation of J(tf) around ``guess`` (used when kd depends on tf)."""
        lo, hi = guess / 4.0, guess * 4.0
        n = 0
        for _ in range(40):
            res = minimize_scalar(
                cost_fn,
                bounds=(lo, hi),
                method="bounded",
                options={"xatol": 1e-11 * guess, "maxiter": 500},
            )
            n += int(res.nfev)
            x = float(res.x)
            if x < lo + 1e-6 * (hi - lo):
                lo, hi = lo / 8.0, lo * 1.5
            elif x > hi - 1e-6 * (hi - lo):
                lo, hi = hi / 1.5, hi * 8.0
            else:
                return x, n
        return x, n


def _moment_sums(p0: Vec3, v0: Vec3, pf: Vec3, vf: Vec3) -> tuple[float, float, float]:
    """S0 = |dp|^2, S1 = dp.(v0 + vf), S2 = |v0|^2 + v0.vf + |vf|^2 (the kd = 0 cost terms)."""
    s0 = s1 = s2 = 0.0
    for i in range(3):
        d, a, b = pf[i] - p0[i], v0[i], vf[i]
        s0 += d * d
        s1 += d * (a + b)
        s2 += a * a + a * b + b * b
    return s0, s1, s2


def _quartic_bracketed(a: float, b: float, d: float, lo: float, hi: float) -> float:
    """Root of f = t^4 - a t^2 + b t - d in [lo, hi] with f(lo) <= 0 <= f(hi): Newton steps
    kept inside the bracket (bisection otherwise), to ~1e-10 relative."""
    t = hi
    for _ in range(100):
        t2 = t * t
        f = (t2 - a) * t2 + b * t - d
        if f > 0.0:
            hi = t
        else:
            lo = t
        df = (4.0 * t2 - 2.0 * a) * t + b
        t_new = t - f / df if df != 0.0 else 0.5 * (lo + hi)
        if not lo < t_new < hi:
            t_new = 0.5 * (lo + hi)
        if abs(t_new - t) <= 1e-10 * t_new or hi - lo <= 1e-12 * hi:
            return t_new
        t = t_new
    return t


def _quartic_minima(a: float, b: float, d: float) -> list[float]:
    """Positive t where f = t^4 - a t^2 + b t - d (a, d >= 0) turns from - to +.

    These are the local minima of J(T) = m^2 (6 S0/T^3 - 6 S1/T^2 + 2 S2/T) + c T, whose
    derivative is c f(T) / T^4. By Descartes' rule f has one positive root, or three when
    b > 0: then J has two local minima (r1 and r3) with a maximum between, which happens
    (e.g. a fast start towards the goal: coast a little, or brake and go slower).
    """
    # Fujiwara's bound on the roots' magnitude: f(hi) > 0 beyond the largest root.
    hi = 2.0 * max(math.sqrt(a), abs(b) ** (1.0 / 3.0), math.sqrt(math.sqrt(d / 2.0))) + 1e-300
    if not hi**2 < 1e150:  # f would overflow (a vanishing C_I and g): any large seed will do
        return [hi if math.isfinite(hi) else 1e75]
    r3 = _quartic_bracketed(a, b, d, 0.0, hi)
    if b <= 0.0 or a <= 0.0:
        return [r3]
    # Critical points of f: 4t^3 - 2a t + b = 0, i.e. t^3 + p t + q = 0, p = -a/2, q = b/4.
    p, q = -0.5 * a, 0.25 * b
    disc = -(4.0 * p * p * p + 27.0 * q * q)
    if disc <= 0.0:
        return [r3]
    r = 2.0 * math.sqrt(-p / 3.0)
    phi = math.acos(max(-1.0, min(1.0, (3.0 * q / (2.0 * p)) * math.sqrt(-3.0 / p))))
    crit = sorted(r * math.cos(phi / 3.0 - 2.0 * math.pi * k / 3.0) for k in range(3))
    t_max, t_min = crit[1], crit[2]  # f's local maximum, then its local minimum
    if t_max <= 0.0:
        return [r3]

    def f(t: float) -> float:
        return (t * t - a) * t * t + b * t - d

    if f(t_max) > 0.0 and f(t_min) < 0.0:
        return [_quartic_bracketed(a, b, d, 0.0, t_max), r3]
    return [r3]


def _best_exact_root(
    p0: Vec3, v0: Vec3, pf: Vec3, vf: Vec3, m: float, kd: float, c: float, seeds: list[float]
) -> tuple[float | None, int]:
    """The free-time optimum at fixed kd: the cheapest root of dJ/dtf = H_u(tf) + c among
    Newton runs from ``seeds`` (J*(tf) can have two local minima); (tf, evaluations)."""
    n = 0

    def hd(tf: float) -> tuple[float, float]:
        nonlocal n
        n += 1
        h, dh = exact_hamiltonian_dt(p0, v0, pf, vf, m, kd, tf)
        return h + c, dh

    roots: list[float] = []
    for seed in seeds:
        tf = _newton_root(hd, seed)
        if tf is not None and all(abs(tf - r) > 1e-9 * tf for r in roots):
            roots.append(tf)
    if len(roots) <= 1:
        return (roots[0] if roots else None), n
    # J = J_u(tf) + c tf + terms that do not depend on tf (at fixed kd)
    best = min(roots, key=lambda t: exact_axes(p0, v0, pf, vf, m, kd, t).j_u + c * t)
    return best, n


def _newton_root(hd: Any, guess: float) -> float | None:
    """Root of an increasing h(t) on t > 0, ``hd(t) -> (h, dh/dt)``: Newton's method from
    ``guess``, safeguarded by a bracket (bisection in log t when a step leaves it or the slope
    is not positive; doubling/halving until a bracket exists)."""
    lo = hi = math.nan  # h(lo) < 0 <= h(hi) once found
    t = guess
    for _ in range(200):
        h, dh = hd(t)
        if h == 0.0:
            return t
        if h < 0.0:
            lo = t if lo != lo else max(lo, t)
        else:
            hi = t if hi != hi else min(hi, t)
        have = lo == lo and hi == hi
        if have and hi - lo <= _TF_RTOL * lo:
            return 0.5 * (lo + hi)
        t_new = t - h / dh if dh > 0.0 else math.nan
        if have:
            if not (lo < t_new < hi):
                t_new = math.sqrt(lo * hi)
        elif not (0.25 * t < t_new < 4.0 * t):
            t_new = 2.0 * t if h < 0.0 else 0.5 * t
            if t_new > guess * _MAX_STRETCH or t_new < guess / _MAX_STRETCH:
                return None
        if abs(t_new - t) <= _TF_RTOL * t:
            return t_new
        t = t_new
    return None


def _opt_float(name: str, value: Any, *, positive: bool = True) -> float | None:
    if value is None:
        return None
    x = finite_float("solve", name, value)
    if positive and x <= 0.0:
        raise InvalidInputError(f"solve.{name} must be > 0, got {x!r}")
    return x


def solve(
    start: BoundaryState,
    goal: BoundaryState,
    vehicle: Vehicle,
    duration_s: float | None = None,
    *,
    max_speed_m_s: float | None = None,
    max_thrust_n: float | None = None,
    max_tilt_deg: float | None = None,
    limits: Limits | None = None,
    method: Method = "auto",
    long_haul_tol_m: float = LONG_HAUL_TOL_M,
) -> Solution:
    """The trajectory from ``start`` to ``goal`` that minimises J = integral(1/2|T|^2 + C_I) dt.

    Args:
        start, goal: boundary states in the caller's frame (the frame of ``vehicle.gravity_m_s2``).
        vehicle: mass, drag, time weight C_I, gravity and wind.
        duration_s: fixed final time [s]; ``None`` for the optimal free final time.
        max_speed_m_s: peak-speed limit (Remark 3): if the optimum breaks it, the shortest
            duration that respects it is returned with status ``"limit_binding"``.
        max_thrust_n: thrust-magnitude limit, handled like the speed limit.
        max_tilt_deg: limit on the thrust's angle from "up" (against gravity) [deg], in
            (0, 90): the attitude a multirotor needs; handled like the speed limit.
        limits: a :class:`~mavtraj.solver.Limits` with any of the above and the autopilots'
            envelope: horizontal / climb / descent speed, horizontal / up / down kinematic
            acceleration (vertical = along gravity), each handled like the speed limit
            (the optimum if it respects them all, else the cheapest duration that does,
            status ``"limit_binding"``, ``Solution.binding_limits`` naming the ones at their
            bound). A limit given both here and as a keyword is an input error.
        method: ``"exact"`` (Theorems 1-2), ``"long_haul"`` (Approximation 1, Theorem 3) or
            ``"auto"``: long-haul where its boundary defect is below ``long_haul_tol_m``.

    Bad input raises :class:`~mavtraj.errors.InvalidInputError`; an impossible request returns
    a :class:`Solution` with status ``"infeasible"`` and a message.
    """
    t_start = time.perf_counter()
    # The fast paths (no limits, exact, plain types): validate by comparisons only.
    if (
        max_speed_m_s is None
        and max_thrust_n is None
        and max_tilt_deg is None
        and limits is None
        and (method == "auto" or method == "exact")
        and type(start) is BoundaryState
        and type(goal) is BoundaryState
        and type(vehicle) is Vehicle
        and vehicle.aero is None
        and long_haul_tol_m == LONG_HAUL_TOL_M
    ):
        if duration_s is None:
            fast = _fast_free(start, goal, vehicle, method, t_start)
            if fast is not None:
                return fast
        elif type(duration_s) in (float, int) and 0.0 < duration_s < math.inf:
            tf = float(duration_s)
            m = vehicle.mass_kg
            kd = vehicle.drag_kg_s
            if method == "exact" or kd * tf < LONG_HAUL_MIN_Q * m:
                return _fast_exact(start, goal, vehicle, tf, m, kd, method, t_start)
    if (
        duration_s is None
        and type(limits) is Limits
        and max_speed_m_s is None
        and max_thrust_n is None
        and max_tilt_deg is None
        and (method == "auto" or method == "exact")
        and type(start) is BoundaryState
        and type(goal) is BoundaryState
        and type(vehicle) is Vehicle
        and vehicle.aero is None
        and long_haul_tol_m == LONG_HAUL_TOL_M
    ):
        # Free time within an envelope: the optimum, if it respects every limit (checked on
        # cheap bounds and end-point peaks first), is the answer.
        limits.check_vehicle(vehicle.gravity_m_s2, "solve.limits")
        items = limits.items()
        fast = _fast_free(start, goal, vehicle, method, t_start)
        if (
            fast is not None
            and fast.trajectory is not None
            and (not items or search_excess(items, fast.trajectory) <= 0.0)
        ):
            fast._args = (
                start,
                goal,
                vehicle,
                None,
                limits.max_speed_m_s,
                limits.max_thrust_n,
                method,
                LONG_HAUL_TOL_M,
                limits.max_tilt_deg,
                *(getattr(limits, n) for n in _ENVELOPE_FIELDS),
            )
            fast.solve_time_s = time.perf_counter() - t_start
            return fast
    if not isinstance(start, BoundaryState):
        raise InvalidInputError(f"solve.start must be a BoundaryState, got {start!r}")
    if not isinstance(goal, BoundaryState):
        raise InvalidInputError(f"solve.goal must be a BoundaryState, got {goal!r}")
    if not isinstance(vehicle, Vehicle):
        raise InvalidInputError(f"solve.vehicle must be a Vehicle, got {vehicle!r}")
    tf_fixed = _opt_float("duration_s", duration_s)
    vmax = _opt_float("max_speed_m_s", max_speed_m_s)
    tmax = _opt_float("max_thrust_n", max_thrust_n)
    tilt = _opt_float("max_tilt_deg", max_tilt_deg)
    if tilt is not None:
        if tilt >= 90.0:
            raise InvalidInputError(f"solve.max_tilt_deg must be in (0, 90) deg, got {tilt!r}")
        if not any(vehicle.gravity_m_s2):
            raise InvalidInputError(
                "solve.max_tilt_deg needs gravity to define 'up': Vehicle.gravity_m_s2 is zero"
            )
    env: dict[str, float | None] = dict.fromkeys(_ENVELOPE_FIELDS)
    if limits is not None:
        if not isinstance(limits, Limits):
            raise InvalidInputError(f"solve.limits must be a Limits or None, got {limits!r}")
        limits.check_vehicle(vehicle.gravity_m_s2, "solve.limits")
        for name, kw in (("max_speed_m_s", vmax), ("max_thrust_n", tmax), ("max_tilt_deg", tilt)):
            lv = getattr(limits, name)
            if lv is not None and kw is not None:
                raise InvalidInputError(
                    f"solve.{name}={kw!r} and solve.limits.{name}={lv!r} both given: give one"
                )
        vmax = vmax if limits.max_speed_m_s is None else limits.max_speed_m_s
        tmax = tmax if limits.max_thrust_n is None else limits.max_thrust_n
        tilt = tilt if limits.max_tilt_deg is None else limits.max_tilt_deg
        for name in _ENVELOPE_FIELDS:
            env[name] = getattr(limits, name)
    tol = _opt_float("long_haul_tol_m", long_haul_tol_m)
    if method not in ("auto", "exact", "long_haul"):
        raise InvalidInputError(
            f"solve.method must be 'auto', 'exact' or 'long_haul', got {method!r}"
        )
    problem = Problem(
        start,
        goal,
        vehicle,
        tf_fixed,
        vmax,
        tmax,
        method,
        LONG_HAUL_TOL_M if tol is None else tol,
        tilt,
        **env,
    )
    case = _Case(start, goal, vehicle)
    return _solve_general(case, problem, t_start)


def _fast_exact(
    start: BoundaryState,
    goal: BoundaryState,
    vehicle: Vehicle,
    tf: float,
    m: float,
    kd: float,
    method: Method,
    t_start: float,
) -> Solution:
    p0, v0 = start.position_m, start.velocity_m_s
    pf, vf = goal.position_m, goal.velocity_m_s
    g = vehicle.gravity_m_s2 if kd == 0.0 else vehicle.effective_gravity(kd)
    if _kernel.exact_fixed_c is not None:
        r = _kernel.exact_fixed_c(p0, v0, pf, vf, m, kd, tf, g, vehicle.time_weight)
        ax = ExactAxes(r[0], r[1], r[2], r[3], r[4], r[5], r[6])
        return _fast_exact_solution(start, goal, vehicle, tf, kd, method, t_start, ax, r[7], g)
    ax = exact_axes(p0, v0, pf, vf, m, kd, tf)
    cost = (
        ax.j_u
        - m
        * (
            g[0] * (m * (vf[0] - v0[0]) + kd * (pf[0] - p0[0]))
            + g[1] * (m * (vf[1] - v0[1]) + kd * (pf[1] - p0[1]))
            + g[2] * (m * (vf[2] - v0[2]) + kd * (pf[2] - p0[2]))
        )
        + (0.5 * m * m * (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) + vehicle.time_weight) * tf
    )
    return _fast_exact_solution(start, goal, vehicle, tf, kd, method, t_start, ax, cost, g)


def _fast_exact_solution(
    start: BoundaryState,
    goal: BoundaryState,
    vehicle: Vehicle,
    tf: float,
    kd: float,
    method: Method,
    t_start: float,
    ax: ExactAxes,
    cost: float,
    g: Vec3,
) -> Solution:
    traj = Trajectory(
        "exp" if ax.q >= 1.0 else "poly",
        _ExactBuilder(
            ax, start.position_m, start.velocity_m_s, vehicle.mass_kg, kd, tf, g, goal.velocity_m_s
        ),
        ax.alpha,
        tf,
        kd,
        cost,
        "exact",
        start,
        goal,
        vehicle,
    )
    args = (start, goal, vehicle, tf, None, None, method, LONG_HAUL_TOL_M)
    return Solution._fast(args, traj, tf, cost, kd, ax.q, time.perf_counter() - t_start)


def _fast_free(
    start: BoundaryState, goal: BoundaryState, vehicle: Vehicle, method: Method, t_start: float
) -> Solution | None:
    """Free time, fixed kd, no limits: the H(tf) = 0 root with no intermediate objects.

    Returns None where the general path must decide (long-haul candidates, degenerate cases).
    """
    p0, v0 = start.position_m, start.velocity_m_s
    pf, vf = goal.position_m, goal.velocity_m_s
    m, kd = vehicle.mass_kg, vehicle.drag_kg_s
    g = vehicle.gravity_m_s2 if kd == 0.0 else vehicle.effective_gravity(kd)
    c = 0.5 * m * m * (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) + vehicle.time_weight
    if c <= 0.0 or (p0 == pf and v0 == (0.0, 0.0, 0.0) and vf == (0.0, 0.0, 0.0)):
        return None
    # Drag-free optimality quartic for the starting guesses (see _Case.drag_free_seeds).
    s0, s1, s2 = _moment_sums(p0, v0, pf, vf)
    m2c = m * m / c
    qa, qb, qd = 2.0 * m2c * s2, 12.0 * m2c * s1, 18.0 * m2c * s0
    if kd / m > 0.0 and method == "auto":  # (kd = 5e-324 underflows to alpha = 0)
        # Theorem 3's duration: a long flight may qualify for the long-haul approximation.
        alpha = kd / m
        b2 = 0.0
        for i in range(3):
            bb = pf[i] - p0[i] - (vf[i] + v0[i]) / alpha
            b2 += bb * bb
        t3 = 2.0 / alpha + kd * math.sqrt(b2 / (2.0 * c))
        if t3 * alpha > LONG_HAUL_MIN_Q:
            return None
    if _kernel.free_time_c is not None:
        tf, n = _kernel.free_time_c(p0, v0, pf, vf, m, kd, c, qa, qb, qd)
    else:
        tf, n = _best_exact_root(p0, v0, pf, vf, m, kd, c, _quartic_minima(qa, qb, qd))
    if tf is None:
        return None
    sol = _fast_exact(start, goal, vehicle, tf, m, kd, method, t_start)
    sol._args = (start, goal, vehicle, None, None, None, method, LONG_HAUL_TOL_M)
    sol.iterations = n
    return sol


def _infeasible(
    problem: Problem,
    msg: str,
    t_start: float,
    tf: float = math.nan,
    method: Literal["exact", "long_haul"] = "exact",
) -> Solution:
    return Solution(
        "infeasible",
        problem,
        None,
        tf,
        math.nan,
        method,
        math.nan,
        math.nan,
        message=msg,
        solve_time_s=time.perf_counter() - t_start,
    )


def _boundary_speed_checks(case: _Case, problem: Problem) -> str:
    """Why a speed limit is infeasible outright (below a boundary velocity's part), or ''."""
    g = case.g
    up: tuple[float, ...] | None = None
    if any(g):
        gm = max(abs(x) for x in g)  # scaled first: a tiny (even subnormal) g has a norm
        gs = tuple(x / gm for x in g)
        n = math.sqrt(gs[0] ** 2 + gs[1] ** 2 + gs[2] ** 2)
        up = tuple(-x / n for x in gs)
    for end, v in (("start", case.v0), ("goal", case.vf)):
        speed = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        parts: list[tuple[str, str, float]] = [("max_speed_m_s", "speed", speed)]
        if up is not None:
            w = v[0] * up[0] + v[1] * up[1] + v[2] * up[2]
            h = math.sqrt(max(0.0, sum((v[i] - w * up[i]) ** 2 for i in range(3))))
            parts += [
                ("max_horizontal_speed_m_s", "horizontal speed", h),
                ("max_climb_speed_m_s", "climb speed", w),
                ("max_descent_speed_m_s", "descent speed", -w),
            ]
        for name, what, val in parts:
            lim = getattr(problem, name)
            if lim is not None and val > lim:
                return (
                    f"{name}={lim!r} is below the {end} {what} "
                    f"{val!r} m/s: no trajectory can respect it"
                )
    return ""


def _solve_general(case: _Case, problem: Problem, t_start: float) -> Solution:
    limits = problem.limits
    items = limits.items()
    why = _boundary_speed_checks(case, problem) if items else ""
    if why:
        return _infeasible(problem, why, t_start)

    # 1. Which method, and the unconstrained duration.
    iterations = 0
    if problem.duration_s is not None:
        tf = problem.duration_s
        method = _choose_method(case, problem, tf)
    else:
        if case.is_trivial():
            return _infeasible(
                problem,
                "start and goal are the same hover state: there is "
                "nothing to fly (the optimal duration is 0)",
                t_start,
            )
        method, tf_opt, iterations, why = _free_time(case, problem)
        if tf_opt is None:
            return _infeasible(problem, why, t_start)
        tf = tf_opt

    def plan(t: float) -> tuple[Trajectory, float, float, float, float]:
        # A limit search may leave the range where the approximation applies: under "auto"
        # the exact solution takes over there (the trajectory says which was used).
        # (and where its defect is not negligible: the same test as at the optimum)
        if method == "exact" or (
            problem.method == "auto" and (t != tf and not _long_haul_ok(case, problem, t))
        ):
            tr, c, kd = case.exact_trajectory(t, problem)
            return tr, c, kd, 0.0, 0.0
        return case.long_haul_trajectory(t, problem)

    traj, cost, kd, dm, dms = plan(tf)
    status: Status = "ok"
    message = ""
    binding: tuple[str, ...] = ()
    if items and search_excess(items, traj) > 0.0:  # (the sign of max_excess, cheaper)
        broken = limits.violations(traj)
        if problem.duration_s is not None:
            return _infeasible(
                problem,
                f"the fixed duration_s={tf!r} breaks the limit {', '.join(broken)} "
                f"({limits.describe(traj, broken)}); leave duration_s free to stretch it",
                t_start,
                tf,
                method,
            )
        # Remark 3: a longer flight is slower, so a speed limit alone only stretches; the
        # others (thrust, tilt, accelerations, and the horizontal / vertical parts of the
        # velocity, e.g. a climb that a short dive avoids) may be met by a shorter flight.
        downward = any(name != "max_speed_m_s" for name, _ in items)

        # cheap first: the end-point limits (accelerations, thrust, tilt), then speeds, whose
        # exact peaks are needed only where their cheap bounds do not clear them
        order = sorted(items, key=lambda it: it[0] in SPEED_LIMITS)

        def excess(tr: Trajectory) -> float:
            return search_excess(order, tr)

        lower_bound, floor = _kinematic_bounds(case, items, problem.long_haul_tol_m)

        def dominant(tr: Trajectory) -> str:
            return dominant_limit(items, tr)

        minima = case.exact_local_minima() if method == "exact" else []
        lowest = min([tf, *minima])

        found = _cheapest_feasible(
            tf,
            plan,
            excess,
            downward=downward,
            lower_bound=lower_bound,
            floor=floor,
            dominant=dominant if len(items) > 1 else None,
            lowest_minimum=lowest,
            items=items,
        )
        iterations += found[1]
        # J*(tf) can have a second local minimum: the cheapest feasible duration may lie
        # near that one instead (found by the verification: a dive that avoids a climb)
        if method == "exact" and problem.method != "long_haul":
            for t_m in minima:
                if abs(t_m - tf) <= 1e-9 * tf:
                    continue
                iterations += 1
                if lower_bound(t_m) <= 0.0 and excess(plan(t_m)[0]) <= 0.0:
                    other: tuple[float | None, int] = (t_m, 0)  # feasible as it is
                else:
                    other = _cheapest_feasible(
                        t_m,
                        plan,
                        excess,
                        downward=True,
                        lower_bound=lower_bound,
                        floor=floor,
                        dominant=dominant if len(items) > 1 else None,
                        lowest_minimum=lowest,
                        items=items,
                    )
                iterations += other[1]
                if other[0] is not None and (
                    found[0] is None or plan(other[0])[1] < plan(found[0])[1]
                ):
                    found = other
        if found[0] is None:
            why = _infeasible_why(case, problem, tf, plan, items, traj, limits)
            return _infeasible(problem, why, t_start, tf, method)
        tf_b = found[0]
        traj, cost, kd, dm, dms = plan(tf_b)
        status = "limit_binding"
        binding = tuple(limits.active(traj))
        how = "stretched" if tf_b > tf else "shortened"
        message = (
            f"the optimal duration {tf!r} s breaks the limit {', '.join(broken)}; "
            f"{how} to {tf_b!r} s"
            + (
                f", where {', '.join(binding)} bind"
                if binding
                else ", a local minimum of J among the durations that respect the limits"
            )
        )
        tf = tf_b
    return Solution(
        status,
        problem,
        traj,
        tf,
        cost,
        "long_haul" if traj.method == "long_haul" else "exact",
        kd,
        kd * tf / case.m,
        dm,
        dms,
        message=message,
        solve_time_s=time.perf_counter() - t_start,
        iterations=iterations,
        binding_limits=binding,
    )


def _infeasible_why(
    case: _Case,
    problem: Problem,
    tf: float,
    plan: Any,
    items: list[tuple[str, float]],
    traj: Trajectory,
    limits: Limits,
) -> str:
    """Which limit (alone) no duration meets, or that only their combination fails."""
    broken = limits.violations(traj)
    alone = []
    for name in broken:
        one = [(n, v) for n, v in items if n == name]
        lb, floor = _kinematic_bounds(case, one, problem.long_haul_tol_m)
        found, _ = _cheapest_feasible(
            tf,
            plan,
            lambda tr, one=one: search_excess(one, tr),
            downward=name != "max_speed_m_s",
            lower_bound=lb,
            floor=floor,
        )
        if found is None:
            alone.append(name)
    span = f"no duration from {tf / _MAX_SHRINK!r} to {tf * _MAX_STRETCH!r} s"
    if alone:
        which = ", ".join(f"{n}={getattr(limits, n)!r} {LIMIT_UNITS[n]}" for n in alone)
        return f"{span} respects {which} (at the optimum: {limits.describe(traj, alone)})"
    which = ", ".join(f"{n}={v!r} {LIMIT_UNITS[n]}" for n, v in items)
    return (
        f"{span} respects the limits together ({which}); each alone can be met "
        f"(at the optimum: {limits.describe(traj)})"
    )


#: Grid ratio of the feasibility scan around the unconstrained optimum, and how far down it
#: looks (only for thrust and tilt limits: a shorter flight is never slower at the peak
#: in practice, but a short, partly ballistic one can need less thrust).
_SCAN_RATIO = 2.0**0.125
_MAX_SHRINK = 2.0**20
_LOG_HALF = math.log(0.5)


def _kinematic_bounds(
    case: _Case, items: list[tuple[str, float]], tol_m: float
) -> tuple[Any, float]:
    """Necessary conditions any path meeting the boundary states in a duration t must meet.

    Returns (lower_bound(t), floor): ``lower_bound(t)`` is a lower bound on the limit excess
    of *every* path of duration t (so > 0 means no plan of that duration can respect the
    limits; the solver's own plans included), and no duration below ``floor`` can. From the
    mean-value theorem and Taylor's formula with integral remainder, per direction d:
    ``d.dp / t`` is a mean velocity (speed limits); ``d.dv / t`` a mean acceleration,
    ``d.(dp - v0 t) = int (t - s) d.a ds`` and ``d.(vf t - dp) = int s d.a ds`` bound
    the acceleration limits (``|.| <= A t^2 / 2``). The thrust and tilt limits have none.
    ``tol_m`` widens them for the long-haul approximation's boundary defect.
    """
    g = case.g
    dp, dv, v0, vf = case.dp, case.dv, case.v0, case.vf
    up: tuple[float, float, float] = (0.0, 0.0, 0.0)
    if any(g):
        gm = max(abs(x) for x in g)
        gs = (g[0] / gm, g[1] / gm, g[2] / gm)
        n = math.sqrt(gs[0] ** 2 + gs[1] ** 2 + gs[2] ** 2)
        up = (-gs[0] / n, -gs[1] / n, -gs[2] / n)

    def split(x: tuple[float, ...]) -> tuple[float, float, float]:
        """(|x|, |x_horizontal|, x.up)"""
        w = x[0] * up[0] + x[1] * up[1] + x[2] * up[2]
        h2 = sum((x[i] - w * up[i]) ** 2 for i in range(3))
        return math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2), math.sqrt(h2), w

    dpn, dph, dpu = split(dp)
    dvn, dvh, dvu = split(dv)
    v0n, v0h, v0u = split(v0)
    vfn, vfh, vfu = split(vf)
    # slack for rounding and for the long-haul approximation's boundary defect (m, m/s)
    rel = 1e-9
    slack_p = 2.0 * tol_m + rel * dpn
    slack_v = 2.0 * tol_m + rel * (dvn + v0n + vfn)
    floor = 0.0
    vel_terms: list[tuple[float, float]] = []  # (numerator, limit): num / t <= limit
    acc_terms: list[tuple[float, float]] = []  # (dv part, limit): |dv| / t <= limit
    pos_terms: list[tuple[float, float, float]] = []  # (c0, c1, limit): c0 - c1 t <= L t^2/2
    for name, lim in items:
        if name == "max_speed_m_s":
            vel_terms.append((dpn, lim))
        elif name == "max_horizontal_speed_m_s":
            vel_terms.append((dph, lim))
        elif name == "max_climb_speed_m_s":
            vel_terms.append((dpu, lim))
        elif name == "max_descent_speed_m_s":
            vel_terms.append((-dpu, lim))
        elif name == "max_horizontal_acceleration_m_s2":
            acc_terms.append((dvh, lim))
            # |dp_h - v t| >= |dp_h| - |v_h| t (for the start and the goal velocity)
            pos_terms.append((dph, v0h, lim))
            pos_terms.append((dph, vfh, lim))
        elif name == "max_up_acceleration_m_s2":
            acc_terms.append((dvu, lim))
            pos_terms.append((dpu, v0u, lim))  # dp_u - v0_u t <= A t^2/2
            pos_terms.append((-dpu, -vfu, lim))  # vf_u t - dp_u <= A t^2/2
        elif name == "max_down_acceleration_m_s2":
            acc_terms.append((-dvu, lim))
            pos_terms.append((-dpu, -v0u, lim))
            pos_terms.append((dpu, vfu, lim))
    for num, lim in vel_terms:
        if num > slack_p:
            floor = max(floor, (num - slack_p) / lim)
    for num, lim in acc_terms:
        if num > slack_v:
            floor = max(floor, (num - slack_v) / lim)
    floor *= 1.0 - 1e-6

    def lower_bound(t: float) -> float:
        e = -math.inf
        for num, lim in vel_terms:
            e = max(e, (num - slack_p) / (lim * t) - 1.0)
        for num, lim in acc_terms:
            e = max(e, (num - slack_v) / (lim * t) - 1.0)
        for c0, c1, lim in pos_terms:
            e = max(e, (c0 - c1 * t - slack_p - slack_v * t) / (0.5 * lim * t * t) - 1.0)
        return e

    return lower_bound, floor


def _cheapest_feasible(
    tf_opt: float,
    plan: Any,
    excess: Any,
    *,
    downward: bool,
    lower_bound: Any = None,
    floor: float = 0.0,
    dominant: Any = None,
    lowest_minimum: float = 0.0,
    items: list[tuple[str, float]] | None = None,
) -> tuple[float | None, int]:
    """The cheapest duration whose plan respects the limits, near the infeasible optimum.

    Scans durations tf_opt * r^k outward (up, and down if ``downward``); in each direction
    the first feasible grid point gives the boundary (Brent's method on the limit excess,
    kept on the feasible side) and, if J keeps falling inside the feasible run, its interior
    minimum (bounded Brent on J). With a speed limit alone this is Remark 3's shortest
    feasible duration; the feasible set of a thrust limit can be a window below tf_opt.
    """
    n = 0
    plans: dict[float, tuple[Trajectory, float]] = {}
    excesses: dict[float, float] = {}

    def planned(t: float) -> tuple[Trajectory, float]:
        nonlocal n
        got = plans.get(t)
        if got is None:
            n += 1
            tr, c = plan(t)[:2]
            got = plans[t] = (tr, c)
        return got

    def ex(t: float) -> float:
        got = excesses.get(t)
        if got is not None:
            return got
        if lower_bound is not None:
            lb = float(lower_bound(t))
            if lb > 0.0:  # no path of this duration can respect the limits
                excesses[t] = lb
                return lb
        try:
            e = float(excess(planned(t)[0]))
        except InvalidInputError:  # a forced long-haul plan where it does not apply
            e = math.inf
        excesses[t] = e
        return e

    def flat_ex(t: float) -> float:
        # The excess through a monotone map with the same zero: peak / limit - 1 = e ->
        # log(1 + e). Peaks scale like powers of the duration (speed ~ 1/t, acceleration
        # ~ 1/t^2), so this is nearly linear in t and Brent's interpolation steps land in
        # fewer evaluations; the root (and every sign) is that of the excess itself.
        e = ex(t)
        return math.log1p(e) if e > -0.5 else _LOG_HALF + 2.0 * (e + 0.5)

    def cost(t: float) -> float:
        return float(planned(t)[1])

    limit_of = dict(items) if items is not None else {}
    cands: list[float] = []
    for step, limit in ((_SCAN_RATIO, _MAX_STRETCH), (1.0 / _SCAN_RATIO, 1.0 / _MAX_SHRINK)):
        if step < 1.0 and not downward:
            continue
        # Downward, once the upward scan has a candidate, a duration whose J is already no
        # cheaper cannot win: its limits are not evaluated (J is cheap, peaks are not).
        j_best = min(cost(c) for c in cands) if cands else math.inf
        prev, t = tf_opt, tf_opt * step
        while (t <= tf_opt * limit) if step > 1.0 else (t >= max(tf_opt * limit, floor)):
            if step < 1.0 and cost(t) >= j_best:
                if t < lowest_minimum:
                    # below J's lowest local minimum J only rises as t falls (J' < 0
                    # there; J -> inf as t -> 0): nothing shorter can be cheaper
                    break
                prev, t = t, t * step
                continue
            if (
                dominant is not None
                and ex(t) > 0.0
                and prev in excesses
                and ex(prev) > 0.0
                and dominant(planned(t)[0]) != dominant(planned(prev)[0])
            ):
                # Another limit takes over between two infeasible grid points: a window
                # where neither binds may lie between (narrower than the grid step), around
                # where their excesses cross (the lowest point of their maximum).
                lo3, hi3 = sorted((prev, t))
                na, nb = dominant(planned(lo3)[0]), dominant(planned(hi3)[0])
                la, lb_ = limit_of[na], limit_of[nb]

                def gap(
                    u: float, na: str = na, nb: str = nb, la: float = la, lb_: float = lb_
                ) -> float:
                    tr = planned(u)[0]
                    return limit_excess(na, la, tr) - limit_excess(nb, lb_, tr)

                g_lo, g_hi = gap(lo3), gap(hi3)
                tm = lo3
                if g_lo > 0.0 > g_hi or g_lo < 0.0 < g_hi:
                    tm = float(brentq(gap, lo3, hi3, xtol=1e-12 * lo3, rtol=1e-12))
                if ex(tm) <= 0.0:
                    for a_, b_ in ((lo3, tm), (tm, hi3)):
                        r = brentq(
                            flat_ex, a_, b_, xtol=_TF_RTOL * a_, rtol=4 * np.finfo(float).eps
                        )
                        k = 0
                        while ex(r) > 0.0 and k < 8:  # onto the feasible side, towards tm
                            r = r + (tm - r) * 4.0**k * 4.0 * _TF_RTOL
                            k += 1
                        cands.append(r if ex(r) <= 0.0 else tm)
                    break
            if ex(t) <= 0.0:
                if ex(prev) > 0.0:
                    lo, hi = (prev, t) if prev < t else (t, prev)
                    b = brentq(flat_ex, lo, hi, xtol=_TF_RTOL * lo, rtol=4 * np.finfo(float).eps)
                    # keep the feasible side of the boundary: the excess can be noisy at
                    # the 1e-12 level there, so step into the feasible run until it holds
                    # (t itself, a grid point, is known to be feasible)
                    k = 0
                    while ex(b) > 0.0 and k < 8:
                        f = 4.0**k * 4.0 * _TF_RTOL
                        b = b * (1.0 + f) if step > 1.0 else b * (1.0 - f)
                        k += 1
                    if (b - t) * (b - prev) > 0.0 or ex(b) > 0.0:
                        b = t
                    cands.append(b)
                else:  # (prev was skipped as too costly, and is feasible too)
                    cands.append(t)
                # Inside the feasible run: does J keep falling away from the optimum?
                j_prev, t_prev = cost(t), t
                t_next = t * step
                while ex(t_next) <= 0.0 and cost(t_next) < j_prev:
                    j_prev, t_prev = cost(t_next), t_next
                    t_next *= step
                if t_prev != t:
                    lo2, hi2 = sorted((t_prev / step, t_prev * step))
                    res = minimize_scalar(cost, bounds=(lo2, hi2), method="bounded",
                                          options={"xatol": 1e-10 * t_prev})  # fmt: skip
                    for c in (float(res.x), t_prev):
                        if ex(c) <= 0.0:
                            cands.append(c)
                            break
                break
            prev, t = t, t * step
    if not cands:
        return None, n
    return min(cands, key=cost), n


def _long_haul_ok(case: _Case, problem: Problem, tf: float) -> bool:
    kd = case.kd(tf)
    if kd <= 0.0 or kd * tf / case.m < LONG_HAUL_MIN_Q:
        return False
    cost, kd, dm, dms, ge, lf, k1 = case.long_haul(tf)
    if dm > problem.long_haul_tol_m or dms > problem.long_haul_tol_m:
        return False
    # Relative checks too, so that a tiny hop at high drag is not flown on the approximation:
    # the defect within LONG_HAUL_REL_TOL of the flight's size, and eq. (26)'s dropped
    # exp(-Q) terms (its gap to the exact integral of its own thrust) within
    # LONG_HAUL_REL_TOL**(4/3) ~ 1e-12 of the cost.
    v_scale = max(math.hypot(*case.v0), math.hypot(*case.vf))
    size = max(case.dist, v_scale * tf)
    if dm > LONG_HAUL_REL_TOL * size or dms * tf > LONG_HAUL_REL_TOL * size:
        return False
    m = case.m
    alpha = kd / m
    q = alpha * tf
    gea = np.array(ge)
    t0 = kd * k1 - m * gea
    t1 = -2.0 * kd * alpha * lf
    e = math.exp(-q)
    # integral(1/2|T|^2) minus its eq.-(26) form: f1(Q) = (1 - E)/Q, f1(2Q) = (1 - E^2)/(2Q)
    gap = 0.5 * tf * abs(2.0 * float(t0 @ t1) * e / q + float(t1 @ t1) * e * e / (2.0 * q))
    return bool(gap <= LONG_HAUL_REL_TOL ** (4.0 / 3.0) * abs(cost))


def _choose_method(case: _Case, problem: Problem, tf: float) -> Literal["exact", "long_haul"]:
    if problem.method == "exact":
        return "exact"
    if problem.method == "long_haul":
        case.long_haul(tf)  # raises a clear error where it does not apply
        return "long_haul"
    return "long_haul" if _long_haul_ok(case, problem, tf) else "exact"


def _free_time(
    case: _Case, problem: Problem
) -> tuple[Literal["exact", "long_haul"], float | None, int, str]:
    veh = case.veh
    want = problem.method
    if veh.aero is None:
        kd = veh.drag_kg_s
        if want != "exact" and kd > 0.0:
            t3 = case.theorem3(kd)
            if want == "long_haul":
                if t3 is None:
                    return "long_haul", None, 0, "no finite optimal duration (no gravity, C_I=0)"
                case.long_haul(t3)  # raises if Q <= 2 there
                return "long_haul", t3, 1, ""
            if t3 is not None and _long_haul_ok(case, problem, t3):
                return "long_haul", t3, 1, ""
        tf, n, why = case.free_time_exact_fixed_kd()
        return "exact", tf, n, why
    # The paper's rule: kd = k dist / tf, so Q = CV for every tf; minimise J(tf) directly.
    cv = veh.aero.characteristic_value(case.m, case.dist)
    if case.dist == 0.0:
        return "exact", None, 0, "the paper's drag rule needs a non-zero distance (v_avg = dist/tf)"
    guess_case = _Case(
        problem.start,
        problem.goal,
        Vehicle(veh.mass_kg, 0.0, veh.time_weight, veh.gravity_m_s2, veh.wind_m_s),
    )
    if veh.time_weight == 0.0 and not any(veh.gravity_m_s2):
        # kd ~ 1/tf: with no gravity and no time weight every longer flight is cheaper
        # (wind's extra force kd w fades with kd too).
        return (
            "exact",
            None,
            0,
            (
                "no finite optimal duration: time_weight and gravity are both zero "
                "(every longer flight is cheaper); give duration_s"
            ),
        )
    seeds = guess_case.drag_free_seeds()
    guess = seeds[-1]
    use_lh = want == "long_haul" or (want == "auto" and cv >= LONG_HAUL_MIN_Q)
    if use_lh:
        kd_g = veh.aero.drag_kg_s(case.dist, guess)
        t3 = case.theorem3(kd_g)
        if t3 is not None:
            # fixed point of tf = theorem3(kd(tf)) as the starting guess
            for _ in range(50):
                t_new = case.theorem3(veh.aero.drag_kg_s(case.dist, t3))
                if t_new is None or abs(t_new - t3) <= 1e-12 * t3:
                    break
                t3 = t_new
            guess = t3
        tf, n = case.minimize_cost(case.long_haul_cost, guess)
        if want == "long_haul" or _long_haul_ok(case, problem, tf):
            return "long_haul", tf, n, ""
    best: tuple[float, float] | None = None
    n = 0
    for seed in seeds:  # J(tf) may have two local minima (see _quartic_minima)
        tf, k = case.minimize_cost(case.exact_cost, seed)
        n += k
        j = case.exact_cost(tf)
        if best is None or j < best[1]:
            best = (tf, j)
    assert best is not None
    return "exact", best[0], n, ""

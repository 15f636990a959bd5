"""solve_route(): multi-waypoint flights with optimised pass-through velocities and durations.

A route is a chain of legs, leg i from waypoint i to waypoint i+1, each the paper's
closed-form minimum of ``J_i = integral(1/2 |T|^2 + C_I) dt`` for its boundary states and
duration ``T_i``. The free pass-through velocities and the durations are chosen jointly to
minimise ``J = sum J_i``.

The math (per axis; the three axes share each leg's Gramian, see ``_kernel``):

- Leg cost. With ``u = T + m g_eff`` the leg's effort is ``J_u = 1/2 d^T M d`` with
  ``M = m^2 A^{-1}`` (``A = m^2 W``, the scaled Gramian), ``d = r + E v_i + F v_{i+1}``,
  ``r = (dp, 0)``, ``E = (-T f1(Q), -exp(-Q))``, ``F = (0, 1)``; the rest of ``J_i`` is
  ``B_i + c T_i`` with ``B_i = -m g_eff . (m (v_{i+1} - v_i) + kd dp)`` and
  ``c = 1/2 m^2 |g_eff|^2 + C_I``.
- Gradient in a boundary velocity (the costate): ``dJ_u/dd = l = M d = (lam1, lam2)``, so
  ``dJ_i/dv_{i+1} = lam2 - m^2 g_eff = m T_i(T_i)`` (the thrust at the leg's end) and
  ``dJ_i/dv_i = -(T f1 lam1 + e lam2) + m^2 g_eff = -m T_i(0)``. At a free interior waypoint
  ``dJ/dv_k = m (T_{k-1}(end) - T_k(0))``: the optimum has **continuous thrust**, hence
  continuous acceleration (``m a = T - kd v + m g_eff`` with v continuous).
- Gradient in a duration: ``dJ_i/dT_i = H_u + c``, the Hamiltonian, as in the free-time
  solve (``_kernel.exact_axes(...).hamiltonian_u``).
- For fixed durations J is quadratic in the velocities (``B`` telescopes to the route's end
  velocities), so the optimal free velocities solve one symmetric positive-definite
  tridiagonal system (the same matrix for the three axes):
  ``b_{k-1} v_{k-1} + (c_{k-1} + a_k) v_k + b_k v_{k+1} = -(w_{k-1} + s_k)``
  with ``a = E^T M E``, ``b = E^T M F``, ``c = F^T M F``, ``s = r^T M E``, ``w = r^T M F``.
  The joint problem is therefore solved as the *reduced* problem over the durations alone
  (variable projection): ``J(T) = min_v J(v, T)``, whose gradient is exactly
  ``dJ/dT_i = H_u,i + c`` at the optimal v (envelope theorem). That is minimised by scipy's
  L-BFGS-B on log-durations (softmax within blocks whose arrival times are fixed), from a
  closed-form initial guess; the velocities are exact for every candidate duration, so the
  thrust is continuous at the free waypoints to rounding, not just to the optimiser's
  tolerance.

Limits (peak speed, thrust, tilt, or any per-trajectory peak function, see
:class:`RouteLimit`): if the optimum breaks one, the durations of the free (not time-fixed)
legs are first stretched by one common factor, velocities re-optimised for each factor, to
the smallest factor that respects every limit on every leg (scan, then Brent's method):
feasible by construction, the cheapest *among uniform stretches*. For routes of up to
``REFINE_MAX_LEGS`` free legs that plan is then refined leg by leg (SLSQP on the durations
with the leg peaks as constraints, bounded work, the answer re-checked on every leg and kept
only if cheaper): a local optimum of the constrained problem at best, not a certified one.
See docs/routes.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgtsv as _dgtsv
from scipy.optimize import brentq, minimize

from mavtraj.errors import InvalidInputError
from mavtraj.solver._batch import _exact_v
from mavtraj.solver._kernel import C11, C12, G_SERIES_MAX_X, exact_axes
from mavtraj.solver._solve import Solution, Status, _ExactBuilder, solve
from mavtraj.solver._trajectory import FloatArray, Trajectory, TrajectorySample
from mavtraj.solver._types import BoundaryState, Vec3, Vehicle, finite_float, vec3

__all__ = [
    "REFINE_MAX_LEGS",
    "RouteCost",
    "RouteLimit",
    "RouteProblem",
    "RouteSolution",
    "RouteTrajectory",
    "route_cost",
    "solve_route",
    "stop_at_each",
]

_P, _V, _A, _T = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
#: Stretch-scan ratio and range for binding limits (as in solve's limit search).
_SCAN_RATIO = 2.0**0.125
_MAX_STRETCH = 2.0**30
#: L-BFGS-B tolerances on the reduced problem (gradient in log-duration, relative to J).
_GTOL_REL = 1e-7
_MAXITER = 2000
#: Routes with up to this many free legs get the per-leg refinement under binding limits
#: (its constraint Jacobian costs one evaluation of every leg's peaks per leg).
REFINE_MAX_LEGS = 12
#: The refinement changes each free leg's duration by at most this factor (log) either way,
#: and constrains during its search the legs whose margin at the uniform stretch is below
#: _REFINE_NEAR (relative to the limit).
_REFINE_RANGE = math.log(4.0)
_REFINE_NEAR = 0.25
#: Leg-peak evaluations the refinement may spend (~0.1-0.5 ms each): bounds it to ~1-2 s.
_REFINE_BUDGET = 6000
#: Newton steps at most after L-BFGS-B (quadratic convergence: 2-4 are typical).
_NEWTON_MAX = 12


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class RouteLimit:
    """A route-wide limit: ``peak(leg_trajectory)[0] <= value`` on every leg.

    ``peak`` is any per-trajectory peak function returning ``(value, time_s)``, e.g.
    ``Trajectory.max_speed``; new envelope limits (horizontal/vertical speed, acceleration)
    plug in here without changes to the route solver. ``name`` is the field named in
    messages (e.g. ``"max_speed_m_s"``).
    """

    name: str
    value: float
    peak: Callable[[Trajectory], tuple[float, float]]
    unit: str = ""

    def __post_init__(self) -> None:
        x = finite_float("RouteLimit", self.name, self.value)
        if x <= 0.0:
            raise InvalidInputError(f"solve_route.{self.name} must be > 0, got {x!r}")
        object.__setattr__(self, "value", x)

    def excess(self, tr: Trajectory) -> float:
        """peak / value - 1 (> 0: broken)."""
        return self.peak(tr)[0] / self.value - 1.0


def _speed_peak(tr: Trajectory) -> tuple[float, float]:
    return tr.max_speed()


def _thrust_peak(tr: Trajectory) -> tuple[float, float]:
    return tr.max_thrust()


def _tilt_peak(tr: Trajectory) -> tuple[float, float]:
    return tr.max_tilt()


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class RouteCost:
    """The route's cost at given velocities and durations, and its analytic gradient.

    cost: J = sum of leg costs; leg_costs (N,); d_velocity (K, 3): dJ/dv_k at each waypoint
    (``m (T_{k-1}(end) - T_k(0))``); d_duration (N,): dJ/dT_i (the Hamiltonian + c).
    """

    cost: float
    leg_costs: FloatArray
    d_velocity: FloatArray
    d_duration: FloatArray


class _Legs:
    """Per-leg constants of a route (N legs) and the vectorised leg algebra."""

    __slots__ = ("alpha", "c", "dp", "ge", "kd", "m", "n", "wp")

    def __init__(self, wp: FloatArray, vehicle: Vehicle) -> None:
        self.wp = wp
        self.dp = wp[1:] - wp[:-1]
        self.n = self.dp.shape[0]
        self.m = vehicle.mass_kg
        self.kd = vehicle.drag_kg_s
        self.alpha = self.kd / self.m
        self.ge = np.asarray(vehicle.effective_gravity(self.kd))
        self.c = 0.5 * self.m * self.m * float(self.ge @ self.ge) + vehicle.time_weight

    def gram(self, tf: FloatArray) -> tuple[FloatArray, ...]:
        """(T f1, e, M11, M12, M22) per leg."""
        f1, g11, g12, g22, e = _gram_fast(self.alpha * tf)
        a11 = tf**3 * g11
        a12 = tf * tf * g12
        a22 = tf * g22
        k = self.m * self.m / (a11 * a22 - a12 * a12)
        return tf * f1, e, a22 * k, -a12 * k, a11 * k

    def costs(
        self, tf: FloatArray, vel: FloatArray, gr: tuple[FloatArray, ...] | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """(leg costs, H_u + c, lam1, lam2, T f1) at durations tf (N,) and velocities (N+1, 3)."""
        tf1, e, m11, m12, m22 = self.gram(tf) if gr is None else gr
        v0, vf = vel[:-1], vel[1:]
        d1 = self.dp - v0 * tf1[:, None]
        d2 = vf - v0 * e[:, None]
        l1 = m11[:, None] * d1 + m12[:, None] * d2
        l2 = m12[:, None] * d1 + m22[:, None] * d2
        ju = 0.5 * (np.einsum("ij,ij->i", d1, l1) + np.einsum("ij,ij->i", d2, l2))
        m = self.m
        hu = -0.5 * np.einsum("ij,ij->i", l2, l2) / (m * m) - np.einsum(
            "ij,ij->i", vf, l1 - self.alpha * l2
        )
        bnd = -m * ((m * (vf - v0) + self.kd * self.dp) @ self.ge)
        return ju + bnd + self.c * tf, hu + self.c, l1, l2, tf1

    def velocity_gradient(
        self, l1: FloatArray, l2: FloatArray, tf1: FloatArray, e: FloatArray
    ) -> FloatArray:
        """dJ/dv_k (N+1, 3) from the multipliers: m T_{k-1}(end) - m T_k(0)."""
        m2g = self.m * self.m * self.ge
        g = np.zeros((self.n + 1, 3))
        g[1:] += l2 - m2g
        g[:-1] -= tf1[:, None] * l1 + e[:, None] * l2 - m2g
        return g

    def optimal_velocities(
        self,
        tf: FloatArray,
        fixed: FloatArray,
        fixed_mask: Any,
        periodic: bool,
        gr: tuple[FloatArray, ...] | None = None,
    ) -> FloatArray:
        """The velocities (N+1, 3) minimising J at durations tf; fixed rows kept."""
        tf1, e, m11, m12, m22 = self.gram(tf) if gr is None else gr
        n = self.n
        a = tf1 * tf1 * m11 + 2.0 * tf1 * e * m12 + e * e * m22
        b = -(tf1 * m12 + e * m22)
        cc = m22
        s = -(tf1 * m11 + e * m12)[:, None] * self.dp  # (N, 3)
        w = m12[:, None] * self.dp
        diag = np.zeros(n + 1)
        diag[1:] += cc
        diag[:-1] += a
        rhs = np.zeros((n + 1, 3))
        rhs[1:] -= w
        rhs[:-1] -= s
        vel = fixed.copy()
        if periodic:
            # v_N is v_0: unknowns 0..N-1, cyclic coupling; a small dense solve.
            mat = np.zeros((n, n))
            idx = np.arange(n)
            d = diag[:n].copy()
            d[0] += diag[n]
            mat[idx, idx] = d
            r = rhs[:n].copy()
            r[0] += rhs[n]
            for i in range(n):
                j = (i + 1) % n
                mat[i, j] += b[i]
                mat[j, i] += b[i]
            free = ~fixed_mask[:n]
            if not free.any():
                return vel
            r = r - mat[:, ~free] @ fixed[:n][~free]
            sol = np.linalg.solve(mat[np.ix_(free, free)], r[free])
            vel[:n][free] = sol
            vel[n] = vel[0]
            return vel
        free = np.flatnonzero(~fixed_mask)
        if free.shape[0] == 0:
            return vel
        # A free start or end velocity also feels the boundary term B's gradient
        # (-/+ m^2 g_eff; B telescopes over the route and cancels at interior waypoints).
        m2g = self.m * self.m * self.ge
        rhs[0] -= m2g
        rhs[n] += m2g
        # The fixed velocities' couplings go to the right-hand side (fixed is 0 where free).
        rhs[:-1] -= b[:, None] * fixed[1:]
        rhs[1:] -= b[:, None] * fixed[:-1]
        d = diag[free]
        r = rhs[free]
        if free.shape[0] == 1:
            vel[free] = r / d[0]
            return vel
        # Couplings between consecutive free rows only where they are neighbours.
        off = np.where(np.diff(free) == 1, b[free[:-1]], 0.0)
        _, _, _, x, info = _dgtsv(off, d, off.copy(), r)
        if info != 0:
            raise FloatingPointError(f"tridiagonal velocity system is singular (info={info})")
        vel[free] = x
        return vel


def _gram_fast(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``_kernel.gram`` on an array (x >= 0), with the same series below G_SERIES_MAX_X
    (evaluated as one matrix product of the powers of x and the coefficients)."""
    if not x.any():  # no drag: the classic cubic
        one = np.ones_like(x)
        return one, one / 3.0, one * 0.5, one, one
    em = np.expm1(-x)
    e = 1.0 + em
    f1 = -em / x
    f2 = -em * (2.0 + em) / (2.0 * x)
    small = x < G_SERIES_MAX_X
    if small.all():
        ser = np.power.outer(x, _POWERS) @ _SERIES
        return f1, ser[:, 0], ser[:, 1], f2, e
    g11 = (1.0 - 2.0 * f1 + f2) / (x * x)
    g12 = (f1 - f2) / x
    if small.any():
        ser = np.power.outer(x[small], _POWERS) @ _SERIES
        g11[small] = ser[:, 0]
        g12[small] = ser[:, 1]
    return f1, g11, g12, f2, e


_POWERS = np.arange(len(C11), dtype=np.float64)
_SERIES = np.array([C11, C12]).T.copy()


def _as_waypoints(waypoints_m: ArrayLike, closed: bool) -> FloatArray:
    try:
        wp = np.array(waypoints_m, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"solve_route.waypoints_m must be a (K, 3) array of numbers, got {waypoints_m!r}"
        ) from None
    if wp.ndim != 2 or wp.shape[1] != 3:
        raise InvalidInputError(
            f"solve_route.waypoints_m must have shape (K, 3) (x, y, z per row), got {wp.shape}"
        )
    if wp.shape[0] < 2:
        raise InvalidInputError(
            f"solve_route.waypoints_m needs at least 2 waypoints (start and goal), got "
            f"{wp.shape[0]}"
        )
    bad = ~np.isfinite(wp)
    if bad.any():
        r, c = (int(x) for x in np.argwhere(bad)[0])
        raise InvalidInputError(
            f"solve_route.waypoints_m[{r}] axis {c} must be finite, got {float(wp[r, c])!r}"
        )
    if closed:
        if np.array_equal(wp[0], wp[-1]):
            raise InvalidInputError(
                "solve_route(closed=True) returns to waypoints_m[0] itself: do not repeat it "
                "as the last waypoint"
            )
        wp = np.vstack([wp, wp[:1]])
    same = np.flatnonzero(np.all(wp[1:] == wp[:-1], axis=1))
    if same.shape[0]:
        i = int(same[0])
        raise InvalidInputError(
            f"solve_route.waypoints_m[{i}] and [{i + 1}] are the same point "
            f"{wp[i].tolist()!r}: consecutive waypoints must differ"
        )
    return wp


def _index(name: str, k: Any, n_wp: int) -> int:
    if isinstance(k, bool) or not isinstance(k, int | np.integer):
        raise InvalidInputError(f"solve_route.{name}: waypoint index must be an int, got {k!r}")
    i = int(k)
    if i < 0:
        i += n_wp
    if not 0 <= i < n_wp:
        raise InvalidInputError(
            f"solve_route.{name}: waypoint index {k!r} is out of range (0..{n_wp - 1})"
        )
    return i


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RouteProblem:
    """Everything that determines a route solve; ``repr`` is a pasteable call."""

    waypoints_m: tuple[Vec3, ...]
    vehicle: Vehicle
    start_velocity_m_s: Vec3 | None = (0.0, 0.0, 0.0)
    end_velocity_m_s: Vec3 | None = (0.0, 0.0, 0.0)
    max_speed_m_s: float | None = None
    max_thrust_n: float | None = None
    max_tilt_deg: float | None = None
    stop_at: tuple[int, ...] = ()
    velocities_m_s: tuple[tuple[int, Vec3], ...] = ()
    arrival_times_s: tuple[tuple[int, float], ...] = ()
    closed: bool = False
    periodic: bool = False

    def __repr__(self) -> str:
        args = [repr([list(w) for w in self.waypoints_m]), repr(self.vehicle)]
        defaults = RouteProblem((), self.vehicle)
        for name in (
            "start_velocity_m_s",
            "end_velocity_m_s",
            "max_speed_m_s",
            "max_thrust_n",
            "max_tilt_deg",
            "stop_at",
            "closed",
            "periodic",
        ):
            v = getattr(self, name)
            if v != getattr(defaults, name):
                args.append(f"{name}={v!r}")
        if self.velocities_m_s:
            args.append(f"velocities_m_s={dict(self.velocities_m_s)!r}")
        if self.arrival_times_s:
            args.append(f"arrival_times_s={dict(self.arrival_times_s)!r}")
        return f"solve_route({', '.join(args)})"

    def to_dict(self) -> dict[str, Any]:
        v = self.vehicle
        return {
            "waypoints_m": [list(w) for w in self.waypoints_m],
            "vehicle": {
                "mass_kg": v.mass_kg,
                "drag_kg_s": v.drag_kg_s,
                "time_weight": v.time_weight,
                "gravity_m_s2": list(v.gravity_m_s2),
                "wind_m_s": list(v.wind_m_s),
            },
            "start_velocity_m_s": None
            if self.start_velocity_m_s is None
            else list(self.start_velocity_m_s),
            "end_velocity_m_s": None
            if self.end_velocity_m_s is None
            else list(self.end_velocity_m_s),
            "max_speed_m_s": self.max_speed_m_s,
            "max_thrust_n": self.max_thrust_n,
            "max_tilt_deg": self.max_tilt_deg,
            "stop_at": list(self.stop_at),
            "velocities_m_s": {str(k): list(x) for k, x in self.velocities_m_s},
            "arrival_times_s": {str(k): x for k, x in self.arrival_times_s},
            "closed": self.closed,
            "periodic": self.periodic,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RouteProblem:
        """The inverse of :meth:`to_dict` (a route's ``--json`` ``problem`` entry)."""
        try:
            return cls(
                waypoints_m=tuple(vec3("RouteProblem", "waypoints_m", w) for w in d["waypoints_m"]),
                vehicle=Vehicle(**d["vehicle"]),
                start_velocity_m_s=d.get("start_velocity_m_s", (0.0, 0.0, 0.0)),
                end_velocity_m_s=d.get("end_velocity_m_s", (0.0, 0.0, 0.0)),
                max_speed_m_s=d.get("max_speed_m_s"),
                max_thrust_n=d.get("max_thrust_n"),
                max_tilt_deg=d.get("max_tilt_deg"),
                stop_at=tuple(d.get("stop_at", ())),
                velocities_m_s=tuple(
                    (int(k), vec3("RouteProblem", f"velocities_m_s[{k}]", v))
                    for k, v in d.get("velocities_m_s", {}).items()
                ),
                arrival_times_s=tuple(
                    (int(k), float(v)) for k, v in d.get("arrival_times_s", {}).items()
                ),
                closed=bool(d.get("closed", False)),
                periodic=bool(d.get("periodic", False)),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, InvalidInputError):
                raise
            raise InvalidInputError(f"malformed route problem description: {exc!r}") from None

    def solve(self, **kwargs: Any) -> RouteSolution:
        """Solve it again (``kwargs``: ``limits``, ``refine_limits``, which are not stored)."""
        ends: dict[str, Any] = {}
        if not self.periodic:
            ends = {
                "start_velocity_m_s": self.start_velocity_m_s,
                "end_velocity_m_s": self.end_velocity_m_s,
            }
        return solve_route(
            np.array(self.waypoints_m),
            self.vehicle,
            max_speed_m_s=self.max_speed_m_s,
            max_thrust_n=self.max_thrust_n,
            max_tilt_deg=self.max_tilt_deg,
            stop_at=self.stop_at,
            velocities_m_s=dict(self.velocities_m_s),
            arrival_times_s=dict(self.arrival_times_s),
            closed=self.closed,
            periodic=self.periodic,
            **ends,
            **kwargs,
        )


# --------------------------------------------------------------------------------------------
class RouteTrajectory(Trajectory):
    """A piecewise trajectory over the legs of a route, with a single leg's interface.

    ``sample(t)`` (t in seconds since the route's start, clamped to ``[0, duration_s]``),
    ``state_at``, ``max_speed``, ``max_thrust``, ``max_tilt``, ``max_acceleration``. At a
    waypoint's own time the later leg is sampled (position and velocity agree to rounding;
    acceleration too at free pass-through waypoints). ``legs`` are the single-leg
    trajectories and ``leg_start_s`` (N + 1,) their start times, the last entry the end.
    """

    __slots__ = ("leg_start_s", "legs")

    def __init__(self, legs: Sequence[Trajectory], vehicle: Vehicle, cost: float) -> None:
        self.legs = tuple(legs)
        d = np.array([leg.duration_s for leg in self.legs])
        self.leg_start_s = np.concatenate([[0.0], np.cumsum(d)])
        self._basis = "exp"
        self._coef_builder = self._no_coefficients
        self._coef = None
        self._dcoef = None
        self._alpha = legs[0]._alpha
        self.duration_s = float(self.leg_start_s[-1])
        self.drag_kg_s = legs[0].drag_kg_s
        self.cost = cost
        self.method = "exact"
        self.start = legs[0].start
        self.goal = legs[-1].goal
        self.vehicle = vehicle

    @staticmethod
    def _no_coefficients() -> FloatArray:
        raise InvalidInputError(
            "a route trajectory is piecewise: use .legs[i].coefficients for one leg"
        )

    def __repr__(self) -> str:
        return (
            f"<RouteTrajectory legs={len(self.legs)} duration_s={self.duration_s!r} "
            f"cost={self.cost!r}>"
        )

    def leg_index(self, t: ArrayLike) -> NDArray[np.intp]:
        """The leg sampled at each time (N,) -> int indices."""
        tt = self._times(t)
        idx: NDArray[np.intp] = np.clip(
            np.searchsorted(self.leg_start_s, tt, side="right") - 1, 0, len(self.legs) - 1
        )
        return idx

    def sample(self, t: ArrayLike) -> TrajectorySample:
        tt = self._times(t)
        out = np.empty((tt.shape[0], 12))
        idx = np.clip(
            np.searchsorted(self.leg_start_s, tt, side="right") - 1, 0, len(self.legs) - 1
        )
        for i in np.unique(idx):
            sel = idx == i
            leg = self.legs[int(i)]
            local = np.clip(tt[sel] - self.leg_start_s[i], 0.0, leg.duration_s)
            out[sel] = leg._eval(local, leg.coefficients)
        return TrajectorySample(tt, out[:, _P], out[:, _V], out[:, _A], out[:, _T])

    def _peak_of(self, fn: Callable[[Trajectory], tuple[float, float]]) -> tuple[float, float]:
        best, when = -math.inf, 0.0
        for t0, leg in zip(self.leg_start_s, self.legs, strict=False):
            v, t = fn(leg)
            if v > best:
                best, when = v, float(t0) + t
        return best, when

    def max_speed(self) -> tuple[float, float]:
        return self._peak_of(Trajectory.max_speed)

    def max_thrust(self) -> tuple[float, float]:
        return self._peak_of(Trajectory.max_thrust)

    def max_tilt(self) -> tuple[float, float]:
        return self._peak_of(Trajectory.max_tilt)

    def max_acceleration(self) -> tuple[float, float]:
        return self._peak_of(Trajectory.max_acceleration)

    def peak(self, fn: Callable[[Trajectory], tuple[float, float]]) -> tuple[float, float]:
        """Any per-leg peak function's maximum over the route, and when [s]."""
        return self._peak_of(fn)


# --------------------------------------------------------------------------------------------
class RouteSolution(Solution):
    """A route's :class:`~mavtraj.solver.Solution` with per-leg results.

    Also: waypoints_m (K, 3); leg_durations_s (N,); leg_costs (N,); velocities_m_s (K, 3)
    (the pass-through velocity at every waypoint, start and end included); arrival_times_s
    (K,); limit_factor (the common stretch of the free legs' durations when a limit binds,
    else 1.0); nfev (reduced-cost evaluations).
    """

    __slots__ = (
        "_route_problem",
        "arrival_times_s",
        "leg_costs",
        "leg_durations_s",
        "limit_factor",
        "nfev",
        "velocities_m_s",
        "waypoints_m",
    )

    _route_problem: RouteProblem
    arrival_times_s: FloatArray
    leg_costs: FloatArray
    leg_durations_s: FloatArray
    limit_factor: float
    nfev: int
    velocities_m_s: FloatArray
    waypoints_m: FloatArray

    @property
    def problem(self) -> RouteProblem:  # type: ignore[override]
        return self._route_problem

    def __repr__(self) -> str:
        return (
            f"RouteSolution(status={self.status!r}, duration_s={self.duration_s!r}, "
            f"cost={self.cost!r}, legs={len(self.leg_durations_s)}, message={self.message!r})"
            f"  # {self.problem!r}"
        )

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary: totals, peaks and one entry per leg (strict JSON: null)."""
        tr = self.trajectory

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        out: dict[str, Any] = {
            "status": self.status,
            "message": self.message,
            "duration_s": num(self.duration_s),
            "cost": num(self.cost),
            "effort": num(self.cost - self.problem.vehicle.time_weight * self.duration_s),
            "method": self.method,
            "drag_kg_s": self.drag_kg_s,
            "limit_factor": self.limit_factor,
            "solve_time_s": self.solve_time_s,
            "iterations": self.iterations,
        }
        if tr is not None:
            vmax, tv = tr.max_speed()
            tmax, tt = tr.max_thrust()
            amax, ta = tr.max_acceleration()
            out.update(
                max_speed_m_s=vmax,
                t_max_speed_s=tv,
                max_thrust_n=tmax,
                t_max_thrust_s=tt,
                max_acceleration_m_s2=amax,
                t_max_acceleration_s=ta,
            )
            if any(tr.vehicle.gravity_m_s2):
                tilt, ttilt = tr.max_tilt()
                out.update(max_tilt_deg=tilt, t_max_tilt_s=ttilt)
        legs = []
        for i in range(len(self.leg_durations_s)):
            legs.append(
                {
                    "leg": i,
                    "from_waypoint": i,
                    "to_waypoint": i + 1,
                    "duration_s": num(float(self.leg_durations_s[i])),
                    "cost": num(float(self.leg_costs[i])),
                    "arrival_time_s": num(float(self.arrival_times_s[i + 1])),
                    "velocity_in_m_s": [num(float(x)) for x in self.velocities_m_s[i]],
                    "velocity_out_m_s": [num(float(x)) for x in self.velocities_m_s[i + 1]],
                }
            )
        out["legs"] = legs
        out.update(self.extra)
        out["problem"] = self.problem.to_dict()
        return out


# --------------------------------------------------------------------------------------------
def route_cost(
    waypoints_m: ArrayLike,
    velocities_m_s: ArrayLike,
    durations_s: ArrayLike,
    vehicle: Vehicle,
) -> RouteCost:
    """J = sum of the exact leg costs for given waypoint velocities (K, 3) and durations (K-1,),
    with the analytic gradient in every velocity (the costate) and duration (the Hamiltonian).

    No optimisation: this is the function :func:`solve_route` minimises (over the free
    velocities and the durations); exposed for checking optimality and gradients.
    """
    wp = np.asarray(waypoints_m, dtype=np.float64)
    vel = np.asarray(velocities_m_s, dtype=np.float64)
    tf = np.asarray(durations_s, dtype=np.float64)
    if vel.shape != wp.shape or tf.shape != (wp.shape[0] - 1,):
        raise InvalidInputError(
            f"route_cost: velocities must be {wp.shape} and durations ({wp.shape[0] - 1},), "
            f"got {vel.shape} and {tf.shape}"
        )
    legs = _Legs(wp, vehicle)
    gr = legs.gram(tf)
    costs, dt, l1, l2, _ = legs.costs(tf, vel, gr)
    dv = legs.velocity_gradient(l1, l2, gr[0], gr[1])
    return RouteCost(float(costs.sum()), costs, dv, dt)


class _Params:
    """Durations from unconstrained parameters: log-durations for free legs, a softmax
    within each block of legs between fixed arrival times."""

    def __init__(self, n: int, fixed_times: Mapping[int, float]) -> None:
        self.n = n
        self.blocks: list[tuple[int, int, float]] = []  # (first leg, end leg, total time)
        prev_k, prev_t = 0, 0.0
        for k in sorted(fixed_times):
            self.blocks.append((prev_k, k, fixed_times[k] - prev_t))
            prev_k, prev_t = k, fixed_times[k]
        self.free_from = prev_k  # legs from here on have free durations

    def to_z(self, tf: FloatArray) -> FloatArray:
        z = np.log(tf)
        for a, b, _ in self.blocks:
            z[a:b] -= z[a:b].max()
        return z

    def to_tf(self, z: FloatArray) -> FloatArray:
        tf = np.exp(z)
        for a, b, total in self.blocks:
            ez = np.exp(z[a:b] - z[a:b].max())
            tf[a:b] = total * ez / ez.sum()
        return tf

    def grad_z(self, tf: FloatArray, g: FloatArray) -> FloatArray:
        gz = tf * g
        for a, b, total in self.blocks:
            gz[a:b] = tf[a:b] * (g[a:b] - float(tf[a:b] @ g[a:b]) / total)
        return gz

    def fit(self, tf: FloatArray) -> FloatArray:
        """Rescale a guess so that each fixed block sums to its total."""
        out = tf.copy()
        for a, b, total in self.blocks:
            out[a:b] *= total / out[a:b].sum()
        return out


def _opt_limit(name: str, value: Any) -> float | None:
    if value is None:
        return None
    x = finite_float("solve_route", name, value)
    if x <= 0.0:
        raise InvalidInputError(f"solve_route.{name} must be > 0, got {x!r}")
    return x


def solve_route(
    waypoints_m: ArrayLike,
    vehicle: Vehicle,
    *,
    start_velocity_m_s: ArrayLike | None = (0.0, 0.0, 0.0),
    end_velocity_m_s: ArrayLike | None = (0.0, 0.0, 0.0),
    max_speed_m_s: float | None = None,
    max_thrust_n: float | None = None,
    max_tilt_deg: float | None = None,
    stop_at: Iterable[int] = (),
    velocities_m_s: Mapping[int, ArrayLike] | None = None,
    arrival_times_s: Mapping[int, float] | None = None,
    closed: bool = False,
    periodic: bool = False,
    limits: Sequence[RouteLimit] = (),
    refine_limits: bool = True,
) -> RouteSolution:
    """The cheapest flight through ``waypoints_m`` in order: J = sum of the leg costs.

    Args:
        waypoints_m: (K, 3) positions [m] in the vehicle's frame; row 0 is the start.
        vehicle: as for :func:`~mavtraj.solver.solve` (fixed ``drag_kg_s``; the paper's
            ``aero`` rule is not supported for routes).
        start_velocity_m_s, end_velocity_m_s: velocity at the first / last waypoint [m/s];
            ``None``: free (optimised; the optimum then has zero thrust at that end, the
            transversality condition ``dJ/dv = m T = 0``: rarely what a vehicle should fly).
        max_speed_m_s, max_thrust_n, max_tilt_deg: route-wide limits (every leg), handled by
            stretching the free durations (see the module docstring); status
            ``"limit_binding"`` when they bind.
        stop_at: indices of waypoints where the vehicle stops (velocity zero).
        velocities_m_s: {waypoint index: fixed velocity (3,)}.
        arrival_times_s: {waypoint index: fixed arrival time [s] since the start}.
        closed: fly back to waypoint 0 at the end (a loop); do not repeat it in waypoints_m.
        periodic: with ``closed``, the velocity at waypoint 0 is free and the same at the
            start and at the end (a lap that can be flown repeatedly); start/end velocities
            must then be left at their defaults.
        limits: extra :class:`RouteLimit` entries (any per-trajectory peak function).
        refine_limits: when a limit binds, improve the uniform stretch leg by leg (SLSQP on
            the leg durations with the leg peaks as constraints, for routes of up to
            ``REFINE_MAX_LEGS`` free legs; kept only if feasible and cheaper).

    Returns a :class:`RouteSolution` (status ``"ok"``, ``"limit_binding"`` or
    ``"infeasible"`` with a message naming the leg or waypoint). Bad input raises
    :class:`~mavtraj.errors.InvalidInputError`.
    """
    t_start = time.perf_counter()
    if not isinstance(vehicle, Vehicle):
        raise InvalidInputError(f"solve_route.vehicle must be a Vehicle, got {vehicle!r}")
    if vehicle.aero is not None:
        raise InvalidInputError(
            "solve_route does not support Vehicle.aero (the paper's drag rule makes kd a "
            "function of each leg's length and duration); give a fixed Vehicle.drag_kg_s"
        )
    if periodic and not closed:
        raise InvalidInputError("solve_route(periodic=True) needs closed=True (a loop)")
    wp = _as_waypoints(waypoints_m, closed)
    k_wp = wp.shape[0]
    n = k_wp - 1
    n_user = k_wp - 1 if closed else k_wp  # indices the caller can name

    fixed = np.zeros((k_wp, 3))
    mask = np.zeros(k_wp, dtype=bool)
    if periodic:
        if (
            start_velocity_m_s is None
            or end_velocity_m_s is None
            or (
                tuple(np.asarray(start_velocity_m_s, dtype=float)) != (0.0, 0.0, 0.0)
                or tuple(np.asarray(end_velocity_m_s, dtype=float)) != (0.0, 0.0, 0.0)
            )
        ):
            raise InvalidInputError(
                "solve_route(periodic=True) optimises the start/end velocity: leave "
                "start_velocity_m_s and end_velocity_m_s at their defaults"
            )
    else:
        for k, name, val in ((0, "start_velocity_m_s", start_velocity_m_s),
                             (n, "end_velocity_m_s", end_velocity_m_s)):  # fmt: skip
            if val is not None:
                fixed[k] = vec3("solve_route", name, val)
                mask[k] = True

    def not_an_end(name: str, k: int) -> int:
        # The ends' velocities are start/end_velocity_m_s (a periodic loop's waypoint 0 is free)
        if (k == 0 and not periodic) or (k == n and not closed):
            which = "start_velocity_m_s" if k == 0 else "end_velocity_m_s"
            raise InvalidInputError(
                f"solve_route.{name}: waypoint {k} is the route's "
                f"{'start' if k == 0 else 'end'}: set {which} instead"
            )
        return k

    stops = tuple(sorted({not_an_end("stop_at", _index("stop_at", k, n_user)) for k in stop_at}))
    for k in stops:
        fixed[k] = 0.0
        mask[k] = True
        if closed and k == 0:
            fixed[n], mask[n] = 0.0, True
    fixed_vel: dict[int, Vec3] = {}
    for k_raw, val in (velocities_m_s or {}).items():
        k = not_an_end("velocities_m_s", _index("velocities_m_s", k_raw, n_user))
        if k in stops:
            raise InvalidInputError(
                f"solve_route: waypoint {k} is in stop_at and has a fixed velocity"
            )
        v = vec3("solve_route", f"velocities_m_s[{k}]", val)
        fixed_vel[k] = v
        fixed[k], mask[k] = v, True
        if closed and k == 0:
            fixed[n], mask[n] = v, True
    times: dict[int, float] = {}
    for k_raw, val in (arrival_times_s or {}).items():
        k = _index("arrival_times_s", k_raw, k_wp)
        if k == 0:
            raise InvalidInputError("solve_route.arrival_times_s: waypoint 0 is the start (t=0)")
        times[k] = finite_float("solve_route", f"arrival_times_s[{k}]", val)
    prev_t = 0.0
    for k in sorted(times):
        if times[k] <= prev_t:
            raise InvalidInputError(
                f"solve_route.arrival_times_s[{k}] = {times[k]!r} must be later than the "
                f"previous fixed time {prev_t!r} s"
            )
        prev_t = times[k]
    vmax = _opt_limit("max_speed_m_s", max_speed_m_s)
    tmax = _opt_limit("max_thrust_n", max_thrust_n)
    tilt = _opt_limit("max_tilt_deg", max_tilt_deg)
    if tilt is not None:
        if tilt >= 90.0:
            raise InvalidInputError(f"solve_route.max_tilt_deg must be in (0, 90), got {tilt!r}")
        if not any(vehicle.gravity_m_s2):
            raise InvalidInputError(
                "solve_route.max_tilt_deg needs gravity to define 'up': gravity_m_s2 is zero"
            )
    all_limits: list[RouteLimit] = []
    if vmax is not None:
        all_limits.append(RouteLimit("max_speed_m_s", vmax, _speed_peak, "m/s"))
    if tmax is not None:
        all_limits.append(RouteLimit("max_thrust_n", tmax, _thrust_peak, "N"))
    if tilt is not None:
        all_limits.append(RouteLimit("max_tilt_deg", tilt, _tilt_peak, "deg"))
    for lim in limits:
        if not isinstance(lim, RouteLimit):
            raise InvalidInputError(f"solve_route.limits entries must be RouteLimit, got {lim!r}")
        all_limits.append(lim)

    legs = _Legs(wp, vehicle)
    problem = RouteProblem(
        tuple((float(a), float(b), float(c)) for a, b, c in wp[:n_user]),
        vehicle,
        None if start_velocity_m_s is None else vec3("solve_route", "start", start_velocity_m_s),
        None if end_velocity_m_s is None else vec3("solve_route", "end", end_velocity_m_s),
        vmax,
        tmax,
        tilt,
        stops,
        tuple(sorted(fixed_vel.items())),
        tuple(sorted(times.items())),
        closed,
        periodic,
    )

    def infeasible(msg: str) -> RouteSolution:
        return _make_solution(
            "infeasible", problem, legs, None, None, t_start, msg, 0, 1.0, wp, vehicle
        )

    if legs.c <= 0.0:
        return infeasible(
            "no finite optimal duration: time_weight and gravity are both zero; "
            "fix the arrival time at the last waypoint"
        )
    # A speed limit below a fixed speed can never be met.
    if vmax is not None:
        for k in np.flatnonzero(mask):
            sp = float(np.linalg.norm(fixed[k]))
            if sp > vmax:
                return infeasible(
                    f"max_speed_m_s={vmax!r} is below the fixed speed {sp!r} m/s at waypoint "
                    f"{int(k)}: no route can respect it"
                )

    # Extreme trial durations (a line search far out) overflow harmlessly: the results are
    # checked for finiteness where they are used.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        params = _Params(n, times)
        nfev = 0

        def reduced(tf: FloatArray) -> tuple[float, FloatArray, FloatArray]:
            nonlocal nfev
            nfev += 1
            gr = legs.gram(tf)
            vel = legs.optimal_velocities(tf, fixed, mask, periodic, gr)
            costs, dt, _, _, _ = legs.costs(tf, vel, gr)
            return float(costs.sum()), dt, vel

        tf0 = params.fit(_initial_durations(legs, fixed, mask, reduced))

        def fun(z: FloatArray) -> tuple[float, FloatArray]:
            tf = params.to_tf(z)
            j, g, _ = reduced(tf)
            if not math.isfinite(j):
                return math.inf, np.zeros_like(z)
            return j, params.grad_z(tf, g)

        j0 = reduced(tf0)[0]
        res = minimize(
            fun,
            params.to_z(tf0),
            jac=True,
            method="L-BFGS-B",
            options={
                "maxiter": _MAXITER,
                "ftol": 1e-16,
                "gtol": _GTOL_REL * max(abs(j0), 1e-300),
                "maxcor": 20,
            },
        )
        tf = params.to_tf(np.asarray(res.x))
        iterations = int(res.nit)
        if not reduced(tf)[0] <= j0:  # never worse than the start (L-BFGS-B descends)
            tf = tf0
        tf, newton_steps = _polish(tf, params, legs, fixed, mask, periodic)
        iterations += newton_steps

        status: Status = "ok"
        message = ""
        factor = 1.0
        if all_limits:
            free = np.zeros(n, dtype=bool)
            free[params.free_from :] = True

            def stretched(s: float) -> FloatArray:
                return np.where(free, tf * s, tf)

            def excess(s: float) -> tuple[float, int, RouteLimit]:
                t = stretched(s)
                vel = legs.optimal_velocities(t, fixed, mask, periodic)
                trs = _leg_trajectories(legs, t, vel, vehicle)
                worst, leg, lim_w = -math.inf, 0, all_limits[0]
                for i, tr in enumerate(trs):
                    for lim in all_limits:
                        e = lim.excess(tr)
                        if e > worst:
                            worst, leg, lim_w = e, i, lim
                return worst, leg, lim_w

            e0, leg0, lim0 = excess(1.0)
            if e0 > 0.0:
                if not free.any():
                    return infeasible(
                        f"leg {leg0} (waypoint {leg0} to {leg0 + 1}) breaks {lim0.name}="
                        f"{lim0.value!r} and every arrival time is fixed"
                    )
                prev, s = 1.0, _SCAN_RATIO
                found = None
                while s <= _MAX_STRETCH:
                    if excess(s)[0] <= 0.0:
                        found = (prev, s)
                        break
                    prev, s = s, s * _SCAN_RATIO
                if found is None:
                    _, leg1, lim1 = excess(_MAX_STRETCH)
                    peak = lim1.peak(
                        _leg_trajectories(
                            legs,
                            stretched(_MAX_STRETCH),
                            legs.optimal_velocities(stretched(_MAX_STRETCH), fixed, mask, periodic),
                            vehicle,
                        )[leg1]
                    )[0]
                    return infeasible(
                        f"leg {leg1} (waypoint {leg1} to {leg1 + 1}) breaks {lim1.name}="
                        f"{lim1.value!r} (peak {peak:.6g} {lim1.unit}) for every stretch of the "
                        f"free durations up to {_MAX_STRETCH:g}x"
                        + (" (leg in a block of fixed arrival times)" if not free[leg1] else "")
                    )
                lo, hi = found
                b = brentq(lambda s: excess(s)[0], lo, hi, xtol=1e-12 * lo, rtol=1e-13)
                while excess(b)[0] > 0.0:  # keep the feasible side
                    b *= 1.0 + 1e-12
                factor = float(b)
                tf = stretched(factor)
                status = "limit_binding"
                message = (
                    f"the optimum breaks {lim0.name}={lim0.value!r} on leg {leg0} (waypoint "
                    f"{leg0} to {leg0 + 1}); free leg durations stretched by {factor:.9g}"
                )
                n_free = int(free.sum())
                if refine_limits and 1 < n_free <= REFINE_MAX_LEGS:
                    t_ref, gain = _refine_under_limits(
                        tf, free, legs, fixed, mask, periodic, all_limits, vehicle, reduced
                    )
                    if gain > 0.0:
                        tf = t_ref
                        message += (
                            f", then per leg (SLSQP on the leg limits): J {100 * gain:.3g} % "
                            "below the uniform stretch"
                        )
        vel = legs.optimal_velocities(tf, fixed, mask, periodic)
        sol = _make_solution(
            status, problem, legs, tf, vel, t_start, message, iterations, factor, wp, vehicle
        )
        sol.nfev = nfev
        return sol


def _refine_under_limits(
    tf: FloatArray,
    free: Any,
    legs: _Legs,
    fixed: FloatArray,
    mask: Any,
    periodic: bool,
    limits: Sequence[RouteLimit],
    vehicle: Vehicle,
    reduced: Callable[[FloatArray], tuple[float, FloatArray, FloatArray]],
) -> tuple[FloatArray, float]:
    """From the feasible uniform stretch ``tf``: min J(T) over the free legs' durations with
    ``peak_leg <= limit`` for every leg and limit (SLSQP, analytic dJ/dT, finite-difference
    constraint Jacobian). The answer is made feasible by the smallest further uniform
    stretch (SLSQP may end a hair outside) and checked; (durations, relative gain in J),
    gain 0 if nothing better was found."""
    idx = np.flatnonzero(free)
    j0 = reduced(tf)[0]
    scale = max(abs(j0), 1e-300)

    def t_of(z: FloatArray) -> FloatArray:
        t = tf.copy()
        t[idx] = np.exp(z)
        return t

    last = [np.log(tf[idx])]  # the latest point SLSQP asked about

    def obj(z: FloatArray) -> tuple[float, FloatArray]:
        last[0] = z.copy()
        t = t_of(z)
        j, g, _ = reduced(t)
        return j / scale, (g * t)[idx] / scale

    def margins(t: FloatArray) -> FloatArray:
        vel = legs.optimal_velocities(t, fixed, mask, periodic)
        trs = _leg_trajectories(legs, t, vel, vehicle)
        return np.array([-lim.excess(tr) for tr in trs for lim in limits])

    # Only the legs near a limit are constrained during the search (each constrained leg
    # costs one peak evaluation per free leg in the Jacobian): those within _REFINE_NEAR of
    # it at the uniform stretch, plus any the search then pushes over (then searched again).
    # The work is bounded by a count of leg-peak evaluations (_REFINE_BUDGET, deterministic);
    # when it runs out the cheapest nearly feasible point seen is taken. The answer is
    # checked on every leg below.
    m0 = margins(tf).reshape(len(tf), len(limits))
    near = set(np.flatnonzero((m0 < _REFINE_NEAR).any(axis=1)).tolist())
    z0 = np.log(tf[idx])
    bounds = list(zip(z0 - _REFINE_RANGE, z0 + _REFINE_RANGE, strict=True))
    spent = 0
    best: list[Any] = [math.inf, z0]

    class _Budget(Exception):
        pass

    z_end = z0
    for _ in range(3):
        only = np.array(sorted(near), dtype=int)

        def near_margins(z: FloatArray, only: Any = only) -> FloatArray:
            nonlocal spent
            if spent >= _REFINE_BUDGET:
                raise _Budget
            spent += only.shape[0]
            t = t_of(z)
            vel = legs.optimal_velocities(t, fixed, mask, periodic)
            trs = _leg_trajectories(legs, t, vel, vehicle, only=only)
            out = np.array([-lim.excess(tr) for tr in trs for lim in limits])
            out = np.where(np.isfinite(out), out, -1.0)
            if out.min() >= -1e-9:
                j = reduced(t)[0]
                if j < best[0]:
                    best[0], best[1] = j, z.copy()
            return out

        try:
            res = minimize(
                obj,
                z0,
                jac=True,
                method="SLSQP",
                bounds=bounds,
                constraints=[{"type": "ineq", "fun": near_margins}],
                options={"maxiter": 60, "ftol": 1e-12},
            )
            z_end = np.asarray(res.x)
        except _Budget:
            z_end = np.asarray(best[1])
            break
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):  # pragma: no cover
            return tf, 0.0
        m1 = margins(t_of(z_end)).reshape(len(tf), len(limits))
        broken = set(np.flatnonzero((m1 < -1e-6).any(axis=1)).tolist()) - near
        if not broken:
            break
        near |= broken

    def repaired(z: FloatArray) -> tuple[FloatArray, float] | None:
        """``t_of(z)`` made feasible on every leg by the smallest uniform stretch, and J."""
        cand = t_of(z)
        if not np.all(np.isfinite(cand)):
            return None

        def feasible(s: float) -> bool:
            return bool(margins(np.where(free, cand * s, cand)).min() >= 0.0)

        if not feasible(1.0):  # SLSQP may stop outside: stretch to the boundary
            lo, d = 1.0, 1e-9
            while not feasible(1.0 + d):
                lo, d = 1.0 + d, d * 8.0
                if d > 1.0:
                    return None
            hi = 1.0 + d
            for _ in range(40):
                if hi - lo <= 1e-12 * hi:
                    break
                mid = 0.5 * (lo + hi)
                if feasible(mid):
                    hi = mid
                else:
                    lo = mid
            cand = np.where(free, cand * hi, cand)
        return cand, reduced(cand)[0]

    found = [r for r in (repaired(z) for z in (z_end, last[0], best[1])) if r is not None]
    if not found:
        return tf, 0.0
    cand, j = min(found, key=lambda r: r[1])
    if not j < j0:
        return tf, 0.0
    return cand, (j0 - j) / abs(j0)


def _initial_durations(
    legs: _Legs,
    fixed: FloatArray,
    mask: Any,
    reduced: Callable[[FloatArray], tuple[float, FloatArray, FloatArray]],
) -> FloatArray:
    """A closed-form start: the cheaper of (a) each leg's drag-free stop-to-stop optimum
    T = (18 m^2 L^2 / c)^(1/4) and (b) one straight flight of the route's whole length,
    T = (18 m^2 L_tot^2 / c)^(1/4) shared in proportion to leg length, and their geometric
    mean (the reduced cost, with optimal velocities, decides)."""
    lens = np.linalg.norm(legs.dp, axis=1)
    k = (18.0 * legs.m * legs.m / legs.c) ** 0.25
    stop = k * np.sqrt(lens)
    total = float(lens.sum())
    cruise = k * math.sqrt(total) * lens / total
    cands: list[FloatArray] = [stop, cruise, np.sqrt(stop * cruise)]
    best: FloatArray = stop
    best_j = math.inf
    for c in cands:
        j = reduced(c)[0]
        if j < best_j:
            best, best_j = c, j
    return best


def _polish(
    tf: FloatArray,
    params: _Params,
    legs: _Legs,
    fixed: FloatArray,
    mask: Any,
    periodic: bool,
) -> tuple[FloatArray, int]:
    """Newton's method on the reduced problem with its analytic Hessian, from L-BFGS-B's
    answer (which stops where J's rounding hides further decrease, ~1e-7 relative in the
    gradient): ``d2J/dT2 = J_TT - J_Tv J_vv^{-1} J_vT`` with J_TT = dH_i/dT_i at fixed
    boundary states, J_vT = dH_i/dv (closed form) and J_vv the tridiagonal velocity
    matrix. Arrival-time blocks are equality constraints (a KKT solve). A step is kept only
    if it shrinks the (projected) gradient without raising J; (durations, steps taken)."""
    n = legs.n
    k_wp = n + 1
    rows = np.arange(k_wp) % n if periodic else np.arange(k_wp)
    n_rows = n if periodic else k_wp
    free_rows = np.ones(n_rows, dtype=bool)
    free_rows[rows[mask]] = False
    blocks = params.blocks
    n_b = len(blocks)

    def state(t: FloatArray) -> tuple[float, FloatArray, FloatArray, tuple[FloatArray, ...]]:
        gr = legs.gram(t)
        vel = legs.optimal_velocities(t, fixed, mask, periodic, gr)
        costs, g, _, _, _ = legs.costs(t, vel, gr)
        return float(costs.sum()), g, vel, gr

    def projected(g: FloatArray, t: FloatArray) -> float:
        r = g.copy()
        for a, b, _ in blocks:
            r[a:b] -= r[a:b].mean()
        return float(np.abs(r * t).max())

    j, g, vel, gr = state(tf)
    res = projected(g, tf)
    steps = 0
    for _ in range(_NEWTON_MAX):
        if res <= 1e-15 * max(abs(j), 1e-300):
            break
        hess = _reduced_hessian(legs, tf, vel, gr, rows, n_rows, free_rows)
        kkt = np.zeros((n + n_b, n + n_b))
        kkt[:n, :n] = hess
        rhs = np.zeros(n + n_b)
        rhs[:n] = -g
        for i, (a, b, _) in enumerate(blocks):
            kkt[n + i, a:b] = 1.0
            kkt[a:b, n + i] = 1.0
        try:
            step = np.linalg.solve(kkt, rhs)[:n]
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)):
            break
        shrink = float(np.max(-step / tf))
        if shrink > 0.5:  # keep every duration above half its value
            step *= 0.5 / shrink
        for _ in range(8):  # backtracking: the step must not raise J nor the gradient
            t_new = tf + step
            j_new, g_new, vel_new, gr_new = state(t_new)
            res_new = projected(g_new, t_new)
            if res_new < res and j_new <= j + 1e-13 * abs(j):
                break
            step *= 0.5
        else:
            break
        tf, j, g, vel, gr, res = t_new, j_new, g_new, vel_new, gr_new, res_new
        steps += 1
    return tf, steps


def _reduced_hessian(
    legs: _Legs,
    tf: FloatArray,
    vel: FloatArray,
    gr: tuple[FloatArray, ...],
    rows: Any,
    n_rows: int,
    free_rows: Any,
) -> FloatArray:
    """d2/dT2 of J(T) = min_v J(v, T) (N, N), see :func:`_polish`."""
    n = legs.n
    m = legs.m
    tf1, e, m11, m12, m22 = gr
    x0 = np.hstack([legs.wp[:-1], vel[:-1]])
    xf = np.hstack([legs.wp[1:], vel[1:]])
    _, _, dh = _exact_v(x0, xf, m, np.full(n, legs.kd), tf, derivative=True)
    assert dh is not None
    v0, vf = vel[:-1], vel[1:]
    d1 = legs.dp - v0 * tf1[:, None]
    d2 = vf - v0 * e[:, None]
    l1 = m11[:, None] * d1 + m12[:, None] * d2
    l2 = m12[:, None] * d1 + m22[:, None] * d2
    al = legs.alpha
    # dl/dv0 = M E, E = (-T f1, -e); dl/dvf = M F, F = (0, 1)
    p1 = -(m11 * tf1 + m12 * e)
    p2 = -(m12 * tf1 + m22 * e)
    q1, q2 = m12, m22
    m2 = m * m
    # H = -|l2|^2 / (2 m^2) - vf . (l1 - alpha l2)
    dh_v0 = -l2 * (p2 / m2)[:, None] - vf * (p1 - al * p2)[:, None]
    dh_vf = -l2 * (q2 / m2)[:, None] - (l1 - al * l2) - vf * (q1 - al * q2)[:, None]
    hess = np.diag(dh)
    if not free_rows.any():
        return hess
    # J_vv: the velocity system's matrix, dense, on the free rows.
    a = tf1 * tf1 * m11 + 2.0 * tf1 * e * m12 + e * e * m22
    b = -(tf1 * m12 + e * m22)
    s_mat = np.zeros((n_rows, n_rows))
    r0, r1 = rows[:-1], rows[1:]
    np.add.at(s_mat, (r0, r0), a)
    np.add.at(s_mat, (r1, r1), m22)
    np.add.at(s_mat, (r0, r1), b)
    np.add.at(s_mat, (r1, r0), b)
    s_free = s_mat[np.ix_(free_rows, free_rows)]
    legs_idx = np.arange(n)
    for ax in range(3):
        gm = np.zeros((n_rows, n))
        np.add.at(gm, (r0, legs_idx), dh_v0[:, ax])
        np.add.at(gm, (r1, legs_idx), dh_vf[:, ax])
        gf = gm[free_rows]
        hess -= gf.T @ np.linalg.solve(s_free, gf)
    out: FloatArray = hess
    return out


def _leg_trajectories(
    legs: _Legs, tf: FloatArray, vel: FloatArray, vehicle: Vehicle, only: Any = None
) -> list[Trajectory]:
    out = []
    ge = (float(legs.ge[0]), float(legs.ge[1]), float(legs.ge[2]))
    for i in range(legs.n) if only is None else (int(k) for k in only):
        p0 = (float(legs.wp[i, 0]), float(legs.wp[i, 1]), float(legs.wp[i, 2]))
        pf = (float(legs.wp[i + 1, 0]), float(legs.wp[i + 1, 1]), float(legs.wp[i + 1, 2]))
        v0 = (float(vel[i, 0]), float(vel[i, 1]), float(vel[i, 2]))
        vf = (float(vel[i + 1, 0]), float(vel[i + 1, 1]), float(vel[i + 1, 2]))
        t = float(tf[i])
        ax = exact_axes(p0, v0, pf, vf, legs.m, legs.kd, t)
        cost = (
            ax.j_u
            - legs.m
            * sum(ge[j] * (legs.m * (vf[j] - v0[j]) + legs.kd * (pf[j] - p0[j])) for j in range(3))
            + legs.c * t
        )
        out.append(
            Trajectory(
                "exp" if ax.q >= 1.0 else "poly",
                _ExactBuilder(ax, p0, v0, legs.m, legs.kd, t, ge),
                ax.alpha,
                t,
                legs.kd,
                cost,
                "exact",
                BoundaryState(p0, v0),
                BoundaryState(pf, vf),
                vehicle,
            )
        )
    return out


def _make_solution(
    status: Status,
    problem: RouteProblem,
    legs: _Legs,
    tf: FloatArray | None,
    vel: FloatArray | None,
    t_start: float,
    message: str,
    iterations: int,
    factor: float,
    wp: FloatArray,
    vehicle: Vehicle,
) -> RouteSolution:
    n = legs.n
    if tf is None or vel is None:
        sol = RouteSolution(
            "infeasible", (), None, math.nan, math.nan, "exact", legs.kd, math.nan,
            message=message, solve_time_s=time.perf_counter() - t_start,
        )  # fmt: skip
        sol.leg_durations_s = np.full(n, math.nan)
        sol.leg_costs = np.full(n, math.nan)
        sol.velocities_m_s = np.full((n + 1, 3), math.nan)
        sol.arrival_times_s = np.full(n + 1, math.nan)
    else:
        trs = _leg_trajectories(legs, tf, vel, vehicle)
        costs = np.array([t.cost for t in trs])
        total = float(costs.sum())
        traj = RouteTrajectory(trs, vehicle, total)
        dur = float(traj.duration_s)
        sol = RouteSolution(
            status, (), traj, dur, total, "exact", legs.kd, legs.kd * dur / legs.m,
            message=message, solve_time_s=time.perf_counter() - t_start, iterations=iterations,
        )  # fmt: skip
        sol.leg_durations_s = tf.copy()
        sol.leg_costs = costs
        sol.velocities_m_s = vel.copy()
        sol.arrival_times_s = traj.leg_start_s.copy()
    sol._route_problem = problem
    sol.waypoints_m = wp.copy()
    sol.limit_factor = factor
    sol.nfev = 0
    return sol


def stop_at_each(
    waypoints_m: ArrayLike,
    vehicle: Vehicle,
    *,
    start_velocity_m_s: ArrayLike = (0.0, 0.0, 0.0),
    end_velocity_m_s: ArrayLike = (0.0, 0.0, 0.0),
    **limits: Any,
) -> list[Solution]:
    """The baseline: each leg a separate free-time :func:`solve`, stopping at every waypoint."""
    wp = _as_waypoints(waypoints_m, False)
    v_start = vec3("stop_at_each", "start_velocity_m_s", start_velocity_m_s)
    v_end = vec3("stop_at_each", "end_velocity_m_s", end_velocity_m_s)
    rest = (0.0, 0.0, 0.0)
    out = []
    for i in range(wp.shape[0] - 1):
        p0 = vec3("stop_at_each", f"waypoints_m[{i}]", wp[i])
        pf = vec3("stop_at_each", f"waypoints_m[{i + 1}]", wp[i + 1])
        out.append(
            solve(
                BoundaryState(p0, v_start if i == 0 else rest),
                BoundaryState(pf, v_end if i == wp.shape[0] - 2 else rest),
                vehicle,
                **limits,
            )
        )
    return out

"""Trajectories: closed-form, vectorised sampling of position, velocity, acceleration, thrust.

A trajectory is stored as one coefficient matrix ``C`` (K x 12: position, velocity,
acceleration and thrust, three axes each) on a basis chosen for accuracy:

- ``"exp"``: ``[1, t, exp(-alpha t), exp(-alpha (tf - t))]``, used for Q = alpha tf >= 1 and for
  the long-haul approximation; only decaying exponentials, so no overflow at any Q.
- ``"poly"``: ``[1, s, s^2, ...]`` with ``s = t / tf``, the Taylor expansion of the exact
  solution, used for Q < 1 (down to exactly 0, where it is the classic cubic). The exponential
  basis would cancel catastrophically there (the paper's formulas lose ~eps/Q^3).

Sampling is one small matrix product, so 1000 samples cost a few microseconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from mavtraj.errors import InvalidInputError

if TYPE_CHECKING:
    from mavtraj.solver._types import BoundaryState, Vec3, Vehicle

__all__ = ["Trajectory", "TrajectorySample"]


def _cached(
    fn: Callable[[Trajectory], tuple[float, float]],
) -> Callable[[Trajectory], tuple[float, float]]:
    """Memoise a peak on the (immutable) trajectory: limit checks, messages and summaries
    ask for the same peaks several times."""
    name = fn.__name__

    def wrapper(self: Trajectory) -> tuple[float, float]:
        memo = self._memo()
        got = memo.peaks.get(name)
        if got is None:
            got = memo.peaks[name] = fn(self)
        return got

    wrapper.__name__ = name
    wrapper.__qualname__ = fn.__qualname__
    wrapper.__doc__ = fn.__doc__
    return wrapper


FloatArray = NDArray[np.float64]
Basis = Literal["exp", "poly"]

_P, _V, _A, _T = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
_PEAK_GRID = 64


@dataclass(frozen=True, slots=True)
class TrajectorySample:
    """Samples at times ``t`` (N,): each field is an (N, 3) array in the trajectory's frame.

    position [m], velocity [m/s], acceleration = dv/dt [m/s^2], thrust T [N].
    """

    t: FloatArray
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    thrust: FloatArray


class _Memo:
    """What a trajectory memoises (it is immutable): peaks, "up", end accelerations, bounds."""

    __slots__ = ("aends", "bounds", "peaks", "upf", "upv")

    def __init__(self) -> None:
        self.peaks: dict[str, tuple[float, float]] = {}
        self.upv: FloatArray | None = None
        self.upf: Vec3 | None = None
        self.aends: tuple[Vec3, Vec3] | None = None
        self.bounds: dict[bool, dict[str, float] | None] = {}


class Trajectory:
    """An optimal (or long-haul approximate) trajectory over ``[0, duration_s]``.

    Build it with :func:`mavtraj.solver.solve`. Times passed to :meth:`sample` are seconds
    since the start; times outside ``[0, duration_s]`` are clamped to the ends.
    """

    __slots__ = (
        "_alpha",
        "_basis",
        "_coef",
        "_coef_builder",
        "_dcoef",
        "_memo_obj",
        "cost",
        "drag_kg_s",
        "duration_s",
        "goal",
        "method",
        "start",
        "vehicle",
    )

    def __init__(
        self,
        basis: Basis,
        coef_builder: Callable[[], FloatArray],
        alpha: float,
        duration_s: float,
        drag_kg_s: float,
        cost: float,
        method: str,
        start: BoundaryState,
        goal: BoundaryState,
        vehicle: Vehicle,
    ) -> None:
        self._basis = basis
        self._coef_builder = coef_builder  # callable -> (K, 12) array; built on first use
        self._coef: FloatArray | None = None
        self._dcoef: FloatArray | None = None
        self._memo_obj: _Memo | None = None  # peaks and the like, made on first use
        self._alpha = alpha
        self.duration_s = duration_s
        self.drag_kg_s = drag_kg_s
        self.cost = cost
        self.method = method
        self.start = start
        self.goal = goal
        self.vehicle = vehicle

    def __repr__(self) -> str:
        return (
            f"<Trajectory {self.method} duration_s={self.duration_s!r} cost={self.cost!r} "
            f"drag_kg_s={self.drag_kg_s!r}>"
        )

    def _memo(self) -> _Memo:
        m = self._memo_obj
        if m is None:
            m = self._memo_obj = _Memo()
        return m

    # -- coefficients ---------------------------------------------------------------------
    @property
    def coefficients(self) -> FloatArray:
        if self._coef is None:
            coef = self._coef_builder()
            self._coef = coef
            return coef
        return self._coef

    @property
    def _derivative_coefficients(self) -> FloatArray:
        if self._dcoef is None:
            c = self.coefficients
            d = np.zeros_like(c)
            if self._basis == "exp":
                a = self._alpha
                d[0] = c[1]
                d[2] = -a * c[2]
                d[3] = a * c[3]
            else:
                k = np.arange(1, c.shape[0], dtype=np.float64)[:, None]
                d[:-1] = k * c[1:] / self.duration_s if self.duration_s > 0 else 0.0
            self._dcoef = d
        return self._dcoef

    def _basis_rows(self, t: FloatArray) -> FloatArray:
        """The basis functions at times ``t``, as contiguous rows (K, N)."""
        tf = self.duration_s
        n = t.shape[0]
        if self._basis == "exp":
            a = self._alpha
            b = np.empty((4, n))
            b[0] = 1.0
            b[1] = t
            np.multiply(t, -a, out=b[2])
            np.exp(b[2], out=b[2])
            np.subtract(t, tf, out=b[3])
            np.multiply(b[3], a, out=b[3])
            np.exp(b[3], out=b[3])
            return b
        k = self.coefficients.shape[0]
        b = np.empty((k, n))
        b[0] = 1.0
        if k > 1:
            if tf > 0:
                np.multiply(t, 1.0 / tf, out=b[1])
            else:
                b[1] = 0.0
            s = b[1]
            for j in range(2, k):
                np.multiply(b[j - 1], s, out=b[j])
        return b

    def _basis_matrix(self, t: FloatArray) -> FloatArray:
        return self._basis_rows(t).T

    def _times(self, t: ArrayLike) -> FloatArray:
        arr = np.asarray(t, dtype=np.float64)
        if arr.ndim == 0:
            arr = arr.reshape(1)
        if arr.ndim != 1:
            raise InvalidInputError(f"sample times must be a 1-D array, got shape {arr.shape}")
        if arr.shape[0] == 0:
            return arr
        lo = float(arr.min())
        hi = float(arr.max())
        if not (math.isfinite(lo) and math.isfinite(hi)):
            bad = float(arr[~np.isfinite(arr)][0])
            raise InvalidInputError(f"sample times must be finite, got {bad!r}")
        if lo < 0.0 or hi > self.duration_s:
            return np.clip(arr, 0.0, self.duration_s)
        return arr

    def _eval(self, t: FloatArray, coef: FloatArray) -> FloatArray:
        out: FloatArray = self._basis_rows(t).T @ coef
        return out

    # -- public sampling ------------------------------------------------------------------
    def sample(self, t: ArrayLike) -> TrajectorySample:
        """Position, velocity, acceleration and thrust at times ``t`` [s] (clamped)."""
        tt = self._times(t)
        out = self._eval(tt, self.coefficients)
        return TrajectorySample(tt, out[:, _P], out[:, _V], out[:, _A], out[:, _T])

    def state_at(self, t: float) -> tuple[FloatArray, FloatArray]:
        """(position, velocity) at one time, as (3,) arrays."""
        s = self.sample(np.array([t]))
        return s.position[0], s.velocity[0]

    # -- peaks ----------------------------------------------------------------------------
    def _peak(
        self, cols: slice, extra: FloatArray | None = None, proj: FloatArray | None = None
    ) -> tuple[float, float]:
        """Max over [0, tf] of |X(t)| for the columns ``cols``; returns (value, time).

        ``proj`` (3 x 3, symmetric) projects X first (e.g. onto the horizontal plane).
        Interior candidates: roots of d|X|^2/dt = 2 X . X' found by bracketing on a grid and
        polishing with Brent's method, plus any ``extra`` candidate times (e.g. the roots of
        Theorem 4's quartic).
        """
        tf = self.duration_s
        c = self.coefficients[:, cols]
        if proj is not None:
            c = c @ proj
        if tf <= 0.0:
            return float(np.linalg.norm(self._eval(np.array([0.0]), c)[0])), 0.0
        dc = self._derivative_coefficients[:, cols]
        if proj is not None:
            dc = dc @ proj

        f = self._scalar_dot(c, dc)
        grid = np.linspace(0.0, tf, _PEAK_GRID + 1)
        b = self._basis_matrix(grid)
        x = b @ c
        fx = np.einsum("ij,ij->i", x, b @ dc)
        # The grid's own maximum is always a candidate: on a plateau (a cruise at huge Q)
        # d|X|^2/dt is zero to rounding and shows no clean sign change to bracket.
        cand = [0.0, tf, float(grid[int(np.argmax(np.einsum("ij,ij->i", x, x)))])]
        idx = np.nonzero((fx[:-1] > 0.0) & (fx[1:] <= 0.0))[0]
        for i in idx:
            lo, hi = float(grid[i]), float(grid[i + 1])
            if fx[i + 1] == 0.0:
                cand.append(hi)
            elif (f(lo) > 0.0) == (f(hi) > 0.0):
                # one-point evaluation rounds differently from the grid's (|X| ~ 0 there):
                # no clean bracket, the grid points are the candidates
                cand.extend((lo, hi))
            else:
                cand.append(brentq(f, lo, hi, xtol=1e-14 * max(tf, 1.0), rtol=8.9e-16))
        if extra is not None:
            cand.extend(float(v) for v in extra if 0.0 < v < tf)
        tc = np.array(cand)
        vals = np.linalg.norm(self._basis_matrix(tc) @ c, axis=1)
        k = int(np.argmax(vals))
        return float(vals[k]), float(tc[k])

    def _scalar_dot(self, c: FloatArray, dc: FloatArray) -> Callable[[float], float]:
        """t -> X(t) . Y(t) for coefficient columns c, dc (K x n), in plain floats (a root
        finder calls it a few dozen times: no per-call arrays)."""
        tf = self.duration_s
        if self._basis == "exp":
            a = self._alpha
            cr = [tuple(float(x) for x in row) for row in c]
            dr = [tuple(float(x) for x in row) for row in dc]
            n = c.shape[1]
            exp = math.exp

            def f_exp(t: float) -> float:
                z = exp(-a * t)
                y = exp(a * (t - tf))
                acc = 0.0
                for i in range(n):
                    x = cr[0][i] + cr[1][i] * t + cr[2][i] * z + cr[3][i] * y
                    d = dr[0][i] + dr[1][i] * t + dr[2][i] * z + dr[3][i] * y
                    acc += x * d
                return acc

            return f_exp
        # poly basis in s = t / tf: the product is one polynomial (ascending coefficients)
        prod = np.zeros(2 * c.shape[0] - 1)
        for i in range(c.shape[1]):
            prod += np.convolve(c[:, i], dc[:, i])
        coefs = [float(x) for x in prod[::-1]]
        inv = 1.0 / tf if tf > 0.0 else 0.0

        def f_poly(t: float) -> float:
            x = t * inv
            acc = 0.0
            for k in coefs:
                acc = acc * x + k
            return acc

        return f_poly

    def _quartic_candidates(self, proj: FloatArray | None = None) -> FloatArray | None:
        """Theorem 4: interior stationary points of |v|^2 from a quartic in y = exp(-alpha(tf-t)).

        With v = Vc + Vz z + Vy y and y z = E = exp(-Q), d|v|^2/dt = 0 becomes
        |Vy|^2 y^4 + (Vc.Vy) y^3 - (Vc.Vz) E y - |Vz|^2 E^2 = 0 on y in [E, 1].
        A linear projection of v (``proj``: the horizontal part) has the same form.
        Only meaningful on the exponential basis and while E^2 does not underflow.
        """
        if self._basis != "exp":
            return None
        a, tf = self._alpha, self.duration_s
        q = a * tf
        if q > 300.0:
            return None  # E^2 underflows relative to the other coefficients
        c = self.coefficients[:, _V]
        if proj is not None:
            c = c @ proj
        vc, vz, vy = c[0], c[2], c[3]
        e = math.exp(-q)
        poly = np.array([vy @ vy, vc @ vy, 0.0, -(vc @ vz) * e, -(vz @ vz) * e * e])
        if not np.all(np.isfinite(poly)) or poly[0] == 0.0:
            return None
        roots = np.roots(poly)
        real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots.real))].real
        real = real[(real > e) & (real < 1.0)]
        out: FloatArray = tf + np.log(real) / a
        return out

    @_cached
    def max_speed(self) -> tuple[float, float]:
        """Peak speed [m/s] on [0, duration] and when [s] (Theorem 4, with a robust fallback)."""
        return self._peak(_V, self._quartic_candidates())

    @_cached
    def max_thrust(self) -> tuple[float, float]:
        """Peak thrust magnitude [N] on [0, duration] and when [s].

        Exact and long-haul thrust are affine in y = exp(-alpha (tf - t)) (in t at kd = 0):
        |T|^2 is convex along the segment, so the peak is at an end point.
        """
        t0, t1 = self._thrust_ends()
        m0, m1 = math.hypot(*t0), math.hypot(*t1)
        return (m0, 0.0) if m0 >= m1 else (m1, self.duration_s)

    def _thrust_ends(self) -> tuple[FloatArray, FloatArray]:
        """Thrust at t = 0 and t = duration (cheap where the builder knows them)."""
        ends_fn = getattr(self._coef_builder, "thrust_ends", None)
        if ends_fn is not None and self._coef is None:
            a, b = ends_fn()
            return np.asarray(a), np.asarray(b)
        ends = self._eval(np.array([0.0, self.duration_s]), self.coefficients)[:, _T]
        return ends[0], ends[1]

    @_cached
    def max_tilt(self) -> tuple[float, float]:
        """Peak angle [deg] between the thrust and "up" (-gravity), and when [s].

        Exact and long-haul thrust are both affine in y = exp(-alpha (tf - t)) (in t at
        kd = 0), so T runs along a straight segment A + s D, s in [0, 1]. Along a line the
        angle to a fixed axis has at most one stationary point, where
        (D.u)|P|^2 = (P.u)(P.D), which is linear in s; the peak is at an end or there.
        """
        up = self._up("tilt")
        tf = self.duration_s
        a_vec, b_vec = self._thrust_ends()
        d_vec = b_vec - a_vec
        au, du = float(a_vec @ up), float(d_vec @ up)
        ad, aa, dd = float(a_vec @ d_vec), float(a_vec @ a_vec), float(d_vec @ d_vec)
        cands = [(0.0, a_vec), (tf, b_vec)]
        den = du * ad - au * dd
        if den != 0.0:
            s_star = (au * ad - du * aa) / den
            if 0.0 < s_star < 1.0:
                cands.append((self._time_at_thrust_fraction(s_star), a_vec + s_star * d_vec))
        best_deg, best_t = -1.0, 0.0
        for t, vec in cands:
            along = float(vec @ up)
            across = float(np.linalg.norm(vec - along * up))
            deg = math.degrees(math.atan2(across, along))
            if deg > best_deg:
                best_deg, best_t = deg, t
        return best_deg, best_t

    def _time_at_thrust_fraction(self, s: float) -> float:
        """The time at which T(t) = T(0) + s (T(tf) - T(0)): T is affine in y (in t at kd = 0)."""
        a, tf = self._alpha, self.duration_s
        if a * tf < 1e-12:
            return s * tf
        y0 = math.exp(-a * tf)
        y = y0 + s * (1.0 - y0)
        return min(max(tf + math.log(y) / a, 0.0), tf)

    @_cached
    def max_acceleration(self) -> tuple[float, float]:
        """Peak |dv/dt| [m/s^2] on [0, duration] and when [s]."""
        return self._peak(_A)

    # -- the autopilots' envelope: horizontal / vertical (along gravity) -------------------
    def _up(self, what: str) -> FloatArray:
        """The unit vector against gravity; an input error naming ``what`` if g is zero."""
        memo = self._memo()
        if memo.upv is not None:
            return memo.upv
        g = np.asarray(self.vehicle.gravity_m_s2, dtype=np.float64)
        gmax = float(np.abs(g).max())
        if gmax == 0.0:
            raise InvalidInputError(f"{what} needs gravity to define 'up': gravity_m_s2 is zero")
        g = g / gmax  # scaled first, so that a tiny (even subnormal) gravity still has a norm
        up: FloatArray = -g / float(np.linalg.norm(g))
        memo.upv = up
        return up

    def _accel_ends(self) -> tuple[FloatArray, FloatArray]:
        """dv/dt at t = 0 and t = duration (cheap where the builder knows them)."""
        got = self._builder_accel_ends() if self._coef is None else None
        if got is not None:
            return np.asarray(got[0]), np.asarray(got[1])
        ends = self._eval(np.array([0.0, self.duration_s]), self.coefficients)[:, _A]
        return ends[0], ends[1]

    def _builder_accel_ends(self) -> tuple[Vec3, Vec3] | None:
        """The exact plan's end accelerations from its multipliers (None for long-haul)."""
        memo = self._memo()
        if memo.aends is None:
            ends_fn = getattr(self._coef_builder, "accel_ends", None)
            if ends_fn is None:
                return None
            memo.aends = ends_fn()
        return memo.aends

    def speed_upper_bounds(self, fine: bool = True) -> dict[str, float] | None:
        """:meth:`_speed_upper_bounds`, memoised; ``fine=False``: the cheaper, looser bound
        of the tangent triangle alone."""
        bounds = self._memo().bounds
        if fine not in bounds:
            bounds[fine] = self._speed_upper_bounds(fine)
        return bounds[fine]

    def _speed_upper_bounds(self, fine: bool) -> dict[str, float] | None:
        """Cheap upper bounds on the peak speed, horizontal, climb and descent speed (keyed by
        the limit names), or None where they are not available (long-haul plans).

        With a'' = alpha^2 a, a(t) = a0 s(tf - t) + a1 s(t), s(x) = sinh(alpha x)/sinh(Q)
        (x/tf at kd = 0), so v(t) = v0 + a0 I1(t) + a1 I2(t) with I1, I2 the integrals of
        s(tf - t) and s(t). The curve (I1, I2)(t) rises monotonically in both coordinates
        and is convex (its tangent turns one way), so it lies inside the polygon of its
        tangents at a few times (each vertex within the box between neighbouring points).
        |v|, |P v| and v.up are convex in (I1, I2): at most their largest value at the
        polygon's vertices. Only the end accelerations are needed, no coefficients: a limit
        search uses these to skip the exact peak of a limit that is clearly met.
        """
        ends = self._builder_accel_ends()
        tf = self.duration_s
        if ends is None or tf <= 0.0:
            return None
        a0, a1 = ends
        v0 = self.start.velocity_m_s
        if fine:
            pts = _tangent_polygon(self._alpha, tf)
        else:  # the tangents at the ends: I2 = 0 and I1 = T meet at (T, 0)
            q = self._alpha * tf
            big_t = 0.5 * tf if q < 1e-8 else math.tanh(0.5 * q) / self._alpha
            pts = [(0.0, 0.0), (big_t, 0.0), (big_t, big_t)]
        corners = [
            (
                v0[0] + a0[0] * i1 + a1[0] * i2,
                v0[1] + a0[1] * i1 + a1[1] * i2,
                v0[2] + a0[2] * i1 + a1[2] * i2,
            )
            for i1, i2 in pts
        ]
        speed = max(math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2) for c in corners)
        # rounding: the polygon's vertices carry relative errors of a few ulps
        slack = 1e-12 * (speed + 1e-300)
        out = {"max_speed_m_s": speed * (1.0 + 1e-12) + slack}
        if any(self.vehicle.gravity_m_s2):
            ux, uy, uz = self._up_floats("speed bounds")
            ws = [c[0] * ux + c[1] * uy + c[2] * uz for c in corners]
            hs = [
                math.sqrt((c[0] - w * ux) ** 2 + (c[1] - w * uy) ** 2 + (c[2] - w * uz) ** 2)
                for c, w in zip(corners, ws, strict=True)
            ]
            out["max_horizontal_speed_m_s"] = max(hs) * (1.0 + 1e-12) + slack
            out["max_climb_speed_m_s"] = max(ws) + slack
            out["max_descent_speed_m_s"] = -min(ws) + slack
        return out

    @_cached
    def max_horizontal_acceleration(self) -> tuple[float, float]:
        """Peak |dv/dt| across gravity [m/s^2] and when [s]: exact, at an end point.

        Every plan's acceleration obeys a'' = alpha^2 a (alpha = kd/m; exact and long-haul:
        a = A exp(-alpha t) + B exp(-alpha (tf - t)); at kd = 0, a is affine in t), so for
        any projection P, d^2/dt^2 (1/2 |P a|^2) = |P a'|^2 + alpha^2 |P a|^2 >= 0: |P a| is
        convex-squared and peaks at t = 0 or t = duration.
        """
        ux, uy, uz = self._up_floats("max_horizontal_acceleration")
        h = []
        for a in self._accel_ends_floats():
            w = a[0] * ux + a[1] * uy + a[2] * uz
            h.append(math.sqrt((a[0] - w * ux) ** 2 + (a[1] - w * uy) ** 2 + (a[2] - w * uz) ** 2))
        return (h[0], 0.0) if h[0] >= h[1] else (h[1], self.duration_s)

    def _up_floats(self, what: str) -> tuple[float, float, float]:
        """:meth:`_up` in plain floats (the end-point peaks are scalar code)."""
        memo = self._memo()
        if memo.upf is None:
            memo.upf = _up_of(self.vehicle.gravity_m_s2, what)
        return memo.upf

    def _accel_ends_floats(self) -> tuple[Vec3, Vec3]:
        got = self._builder_accel_ends() if self._coef is None else None
        if got is not None:
            return got
        a0, a1 = self._accel_ends()
        return (
            (float(a0[0]), float(a0[1]), float(a0[2])),
            (float(a1[0]), float(a1[1]), float(a1[2])),
        )

    @_cached
    def max_up_acceleration(self) -> tuple[float, float]:
        """Peak dv/dt against gravity [m/s^2] (negative: never accelerating up) and when [s].

        s(t) = a(t).up obeys s'' = alpha^2 s, so s is convex wherever it is positive: a
        positive peak is at an end point. If s <= 0 at both ends, s is concave throughout
        and its peak is the single root of s' (bracketed, Brent's method) or an end.
        """
        return self._vertical_accel_peak(self._up_floats("max_up_acceleration"))

    @_cached
    def max_down_acceleration(self) -> tuple[float, float]:
        """Peak dv/dt along gravity [m/s^2] (kinematic: free fall would be |g|) and when [s];
        exact as :meth:`max_up_acceleration`."""
        ux, uy, uz = self._up_floats("max_down_acceleration")
        return self._vertical_accel_peak((-ux, -uy, -uz))

    def _vertical_accel_peak(self, axis_f: Vec3) -> tuple[float, float]:
        tf = self.duration_s
        a0, a1 = self._accel_ends_floats()
        ax, ay, az = axis_f
        axis = np.array(axis_f)
        s0 = a0[0] * ax + a0[1] * ay + a0[2] * az
        s1 = a1[0] * ax + a1[1] * ay + a1[2] * az
        best = (s0, 0.0) if s0 >= s1 else (s1, tf)
        if best[0] > 0.0 or tf <= 0.0:
            return best
        # s <= 0 everywhere, concave: its maximum is where the jerk's component vanishes.
        one = np.ones((self.coefficients.shape[0], 1))
        dca = (self._derivative_coefficients[:, _A] @ axis)[:, None]
        ds = self._scalar_dot(dca, one)
        d0, d1 = ds(0.0), ds(tf)
        if d0 > 0.0 > d1:
            t = float(brentq(ds, 0.0, tf, xtol=1e-14 * max(tf, 1.0), rtol=8.9e-16))
            v = float(self._eval(np.array([t]), self.coefficients)[0, _A] @ axis)
            if v > best[0]:
                return v, t
        return best

    def _vertical_speed_candidates(self, up: FloatArray) -> list[float]:
        """Times where v.up can peak: the ends and the one root of a.up, if any.

        a.up = A z + B y (z = exp(-alpha t), y = exp(-alpha (tf - t)), y z = exp(-Q)) has at
        most one zero, where A and B differ in sign: there exp(alpha (tf - 2t)) = -B/A
        (closed form on the exponential basis; at small Q, where a.up is nearly affine, a
        bracketed Brent root).
        """
        tf = self.duration_s
        cands = [0.0, tf]
        if tf <= 0.0:
            return cands
        ca = self.coefficients[:, _A] @ up
        if self._basis == "exp":
            a, b = float(ca[2]), float(ca[3])
            alpha = self._alpha
            if a != 0.0 and b != 0.0 and (a > 0.0) != (b > 0.0) and alpha > 0.0:
                t = 0.5 * (tf - math.log(-b / a) / alpha)
                if 0.0 < t < tf:
                    cands.append(t)
            return cands

        s = self._scalar_dot(ca[:, None], np.ones((ca.shape[0], 1)))
        s0, s1 = s(0.0), s(tf)
        if (s0 > 0.0 > s1) or (s0 < 0.0 < s1):
            cands.append(float(brentq(s, 0.0, tf, xtol=1e-14 * max(tf, 1.0), rtol=8.9e-16)))
        return cands

    def _vertical_speed_peak(self, axis: FloatArray, up: FloatArray) -> tuple[float, float]:
        if self._alpha * self.duration_s < 20.0:
            got = self._vertical_speed_peak_closed(float(axis @ up))
            if got is not None:
                return got
        tc = np.array(self._vertical_speed_candidates(up))
        w = self._eval(tc, self.coefficients)[:, _V] @ axis
        k = int(np.argmax(w))
        return float(w[k]), float(tc[k])

    def _vertical_speed_peak_closed(self, sign: float) -> tuple[float, float] | None:
        """The exact plan's peak of sign * v.up in plain floats, without its coefficients.

        As in :meth:`_speed_upper_bounds`: a(t) = a0 s(tf - t) + a1 s(t), s(x) =
        sinh(alpha x)/sinh(Q), so v(t) = v0 + a0 I1(t) + a1 I2(t) (I1, I2 in closed form,
        see :func:`_tangent_polygon`), and a.up = A s(tf - t) + B s(t) vanishes at most once,
        where tanh(alpha t) = A sinh(Q) / (A cosh(Q) - B) (t = A tf / (A - B) at kd = 0),
        which needs A and B of opposite signs. Used for Q < 20 (no overflow); None for
        plans without end accelerations from their multipliers (long-haul).
        """
        ends = self._builder_accel_ends()
        if ends is None:
            return None
        a0, a1 = ends
        ux, uy, uz = self._up_floats("vertical speed")
        av = a0[0] * ux + a0[1] * uy + a0[2] * uz
        bv = a1[0] * ux + a1[1] * uy + a1[2] * uz
        v0 = self.start.velocity_m_s
        w0 = v0[0] * ux + v0[1] * uy + v0[2] * uz
        tf, alpha = self.duration_s, self._alpha
        q = alpha * tf
        f2q = _f1(2.0 * q)

        def w_at(t: float) -> float:
            i1 = (2.0 * tf - t) * t / (2.0 * tf) * _f1(alpha * (2.0 * tf - t)) * _f1(alpha * t)
            i2 = math.exp(alpha * t - q) * t * t / (2.0 * tf) * _f1(alpha * t) ** 2
            return sign * (w0 + (av * i1 + bv * i2) / f2q)

        best = (sign * w0, 0.0)
        w1 = w_at(tf)
        if w1 > best[0]:
            best = (w1, tf)
        if (av > 0.0 > bv) or (av < 0.0 < bv):
            if q == 0.0:
                t = av * tf / (av - bv)
            else:
                t = math.atanh(av * math.sinh(q) / (av * math.cosh(q) - bv)) / alpha
            if 0.0 < t < tf:
                w = w_at(t)
                if w > best[0]:
                    best = (w, t)
        return best

    @_cached
    def max_climb_speed(self) -> tuple[float, float]:
        """Peak velocity against gravity [m/s] (negative: always descending) and when [s].

        Exact: v.up is stationary only where a.up = 0, which happens at most once
        (see :meth:`_vertical_speed_candidates`).
        """
        up = self._up("max_climb_speed")
        return self._vertical_speed_peak(up, up)

    @_cached
    def max_descent_speed(self) -> tuple[float, float]:
        """Peak velocity along gravity [m/s] (negative: always climbing) and when [s]."""
        up = self._up("max_descent_speed")
        return self._vertical_speed_peak(-up, up)

    @_cached
    def max_horizontal_speed(self) -> tuple[float, float]:
        """Peak speed across gravity [m/s] and when [s]: Theorem 4's quartic for the
        horizontal projection of v (same form), plus bracketed roots polished by Brent."""
        up = self._up("max_horizontal_speed")
        proj = np.eye(3) - np.outer(up, up)
        return self._peak(_V, self._quartic_candidates(proj), proj)


#: Tangent points of the speed-bound polygon (see Trajectory.speed_upper_bounds).
_BOUND_POINTS = 4


def _f1(x: float) -> float:
    """(1 - exp(-x)) / x, 1 at x = 0."""
    return -math.expm1(-x) / x if x != 0.0 else 1.0


def _tangent_polygon(alpha: float, tf: float) -> list[tuple[float, float]]:
    """Vertices (I1, I2) of a polygon around the curve t -> (I1(t), I2(t)) on [0, tf].

    s(x) = sinh(alpha x)/sinh(Q) = exp(alpha x - Q) E(2 alpha x)/E(2Q) with E(x) = -expm1(-x)
    (no overflow, no cancellation for any Q > 0); with u = alpha t/2, w = Q - u:
    I1(t) = E(2w) E(2u) / (alpha E(2Q)), I2(t) = exp(2u - Q) E(2u)^2 / (alpha E(2Q)).
    At alpha = 0: s(x) = x/tf, I1 = t - t^2/(2 tf), I2 = t^2/(2 tf).
    """

    def _f1(x: float) -> float:
        return -math.expm1(-x) / x if x != 0.0 else 1.0

    q = alpha * tf
    n = _BOUND_POINTS
    ts = [tf * k / n for k in range(n + 1)]
    p: list[tuple[float, float]] = []
    d: list[tuple[float, float]] = []
    # the same in terms of f1(x) = E(x)/x (1 at 0): no division by alpha, so no overflow
    # or underflow for a vanishing kd (1e-300), and exactly the kd = 0 forms at alpha = 0
    f2q = _f1(2.0 * q)
    for t in ts:
        r = tf - t
        p.append(
            (
                (2.0 * tf - t)
                * t
                / (2.0 * tf)
                * _f1(alpha * (2.0 * tf - t))
                * _f1(alpha * t)
                / f2q,
                math.exp(alpha * t - q) * t * t / (2.0 * tf) * _f1(alpha * t) ** 2 / f2q,
            )
        )
        d.append(
            (
                math.exp(alpha * r - q) * (r / tf) * _f1(2.0 * alpha * r) / f2q,
                math.exp(alpha * t - q) * (t / tf) * _f1(2.0 * alpha * t) / f2q,
            )
        )
    out = [p[0]]
    for k in range(n):
        (x0, y0), (x1, y1) = p[k], p[k + 1]
        (dx0, dy0), (dx1, dy1) = d[k], d[k + 1]
        det = dx0 * dy1 - dy0 * dx1
        vertex = None
        if det > 0.0:
            sk = ((x1 - x0) * dy1 - (y1 - y0) * dx1) / det
            vx, vy = x0 + sk * dx0, y0 + sk * dy0
            # the tangents meet inside the box between the points (monotone convex arc)
            if min(x0, x1) <= vx <= max(x0, x1) and min(y0, y1) <= vy <= max(y0, y1):
                vertex = (vx, vy)
        if vertex is not None:
            out.append(vertex)
        else:  # the box's two other corners bound the arc too
            out.extend(((x1, y0), (x0, y1)))
        out.append(p[k + 1])
    return out


_UP_CACHE: dict[tuple[float, float, float], tuple[float, float, float]] = {}


def _up_of(g: tuple[float, float, float], what: str) -> tuple[float, float, float]:
    """-g / |g| in plain floats (memoised: a vehicle's gravity rarely changes)."""
    got = _UP_CACHE.get(g)
    if got is not None:
        return got
    gm = max(abs(g[0]), abs(g[1]), abs(g[2]))
    if gm == 0.0:
        raise InvalidInputError(f"{what} needs gravity to define 'up': gravity_m_s2 is zero")
    gs = (g[0] / gm, g[1] / gm, g[2] / gm)  # scaled first: a subnormal g still has a norm
    n = math.sqrt(gs[0] * gs[0] + gs[1] * gs[1] + gs[2] * gs[2])
    up = (-gs[0] / n, -gs[1] / n, -gs[2] / n)
    if len(_UP_CACHE) < 64:
        _UP_CACHE[g] = up
    return up

"""The flight envelope a plan must respect: speed, thrust, tilt, and the autopilots' limits.

``Limits`` is a frozen value object holding every limit :func:`mavtraj.solver.solve` knows,
and the functions that evaluate them on a :class:`~mavtraj.solver.Trajectory` (reusable by
any planner: each peak is the trajectory's own exact peak, see ``_trajectory``).

"Vertical" is along gravity (the solver is frame-agnostic: ``Vehicle.gravity_m_s2`` defines
"down"); "horizontal" is the plane normal to it. Climb is motion against gravity, descent
with it. A vehicle with zero gravity has no vertical: the limits that need one are an input
error naming the field (as for ``max_tilt_deg``).

The autopilot parameters they correspond to (defaults in ``shared/data/conformance``):

=================================  ==================  ==========================
limit                              PX4                 ArduCopter
=================================  ==================  ==========================
max_horizontal_speed_m_s           MPC_XY_VEL_MAX      WPNAV_SPEED (cm/s)
max_climb_speed_m_s                MPC_Z_VEL_MAX_UP    WPNAV_SPEED_UP (cm/s)
max_descent_speed_m_s              MPC_Z_VEL_MAX_DN    WPNAV_SPEED_DN (cm/s)
max_horizontal_acceleration_m_s2   MPC_ACC_HOR_MAX     WPNAV_ACCEL (cm/s^2)
max_up_acceleration_m_s2           MPC_ACC_UP_MAX      WPNAV_ACCEL_Z (cm/s^2)
max_down_acceleration_m_s2         MPC_ACC_DOWN_MAX    WPNAV_ACCEL_Z (cm/s^2)
max_tilt_deg                       MPC_TILTMAX_AIR     ANGLE_MAX (cdeg)
=================================  ==================  ==========================

The accelerations are the path's kinematic acceleration dv/dt (what the autopilots limit),
not the thrust.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from mavtraj.errors import InvalidInputError
from mavtraj.solver._types import finite_float

if TYPE_CHECKING:
    from mavtraj.solver._trajectory import Trajectory

__all__ = [
    "LIMIT_NAMES",
    "LIMIT_UNITS",
    "NEEDS_GRAVITY",
    "PEAK_METHODS",
    "Limits",
    "dominant_limit",
    "limit_excess",
    "max_excess",
    "search_excess",
    "search_excess_argmax",
]

#: A peak respects its limit if peak <= limit * (1 + RESPECT_RTOL): 0, strictly (a plan
#: never exceeds a limit, not even by rounding; a limit equal to a boundary speed is then
#: met or not by the last ulp).
RESPECT_RTOL = 0.0

#: Each limit's field name -> the Trajectory method returning its peak as (value, time_s).
PEAK_METHODS: dict[str, str] = {
    "max_speed_m_s": "max_speed",
    "max_thrust_n": "max_thrust",
    "max_tilt_deg": "max_tilt",
    "max_horizontal_speed_m_s": "max_horizontal_speed",
    "max_climb_speed_m_s": "max_climb_speed",
    "max_descent_speed_m_s": "max_descent_speed",
    "max_horizontal_acceleration_m_s2": "max_horizontal_acceleration",
    "max_up_acceleration_m_s2": "max_up_acceleration",
    "max_down_acceleration_m_s2": "max_down_acceleration",
}
LIMIT_NAMES: tuple[str, ...] = tuple(PEAK_METHODS)
LIMIT_UNITS: dict[str, str] = {
    "max_speed_m_s": "m/s",
    "max_thrust_n": "N",
    "max_tilt_deg": "deg",
    "max_horizontal_speed_m_s": "m/s",
    "max_climb_speed_m_s": "m/s",
    "max_descent_speed_m_s": "m/s",
    "max_horizontal_acceleration_m_s2": "m/s^2",
    "max_up_acceleration_m_s2": "m/s^2",
    "max_down_acceleration_m_s2": "m/s^2",
}
#: The limits that need gravity to define "up" (and so "horizontal").
NEEDS_GRAVITY: frozenset[str] = frozenset(LIMIT_NAMES) - {"max_speed_m_s", "max_thrust_n"}
#: Limits on the path's velocity: met by flying slower (Remark 3: a scan to longer
#: durations suffices). The others (thrust, tilt, accelerations) can also be met by a
#: shorter flight (a coast, a partly ballistic arc), so their search looks both ways.
SPEED_LIMITS: frozenset[str] = frozenset(
    {"max_speed_m_s", "max_horizontal_speed_m_s", "max_climb_speed_m_s", "max_descent_speed_m_s"}
)


@dataclass(frozen=True, slots=True)
class Limits:
    """Limits on a plan; ``None`` leaves one free. All must be finite and > 0.

    Attributes (SI; vertical is along ``Vehicle.gravity_m_s2``):
        max_speed_m_s: peak |v| [m/s].
        max_thrust_n: peak |T| [N].
        max_tilt_deg: peak angle of T from "up" (-gravity) [deg], in (0, 90).
        max_horizontal_speed_m_s: peak speed across gravity [m/s].
        max_climb_speed_m_s: peak speed against gravity [m/s].
        max_descent_speed_m_s: peak speed along gravity [m/s].
        max_horizontal_acceleration_m_s2: peak |dv/dt| across gravity [m/s^2].
        max_up_acceleration_m_s2: peak dv/dt against gravity [m/s^2].
        max_down_acceleration_m_s2: peak dv/dt along gravity [m/s^2] (kinematic: 9.81
            would be free fall).
    """

    max_speed_m_s: float | None = None
    max_thrust_n: float | None = None
    max_tilt_deg: float | None = None
    max_horizontal_speed_m_s: float | None = None
    max_climb_speed_m_s: float | None = None
    max_descent_speed_m_s: float | None = None
    max_horizontal_acceleration_m_s2: float | None = None
    max_up_acceleration_m_s2: float | None = None
    max_down_acceleration_m_s2: float | None = None

    def __post_init__(self) -> None:
        for name in LIMIT_NAMES:
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool):
                raise InvalidInputError(f"Limits.{name} must be a number, got {v!r}")
            x = finite_float("Limits", name, v)
            if x <= 0.0:
                raise InvalidInputError(f"Limits.{name} must be > 0, got {x!r}")
            if name == "max_tilt_deg" and x >= 90.0:
                raise InvalidInputError(f"Limits.max_tilt_deg must be in (0, 90) deg, got {x!r}")
            object.__setattr__(self, name, x)

    def __repr__(self) -> str:
        set_ = ", ".join(f"{k}={v!r}" for k, v in self.items())
        return f"Limits({set_})"

    def items(self) -> list[tuple[str, float]]:
        """The limits that are set, as (name, value), in :data:`LIMIT_NAMES` order."""
        out = []
        for name in LIMIT_NAMES:
            v = getattr(self, name)
            if v is not None:
                out.append((name, float(v)))
        return out

    def to_dict(self) -> dict[str, float | None]:
        return {name: getattr(self, name) for name in LIMIT_NAMES}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Limits:
        """From a mapping of limit names (unknown names are an error naming them)."""
        unknown = sorted(set(d) - set(LIMIT_NAMES))
        if unknown:
            raise InvalidInputError(
                f"unknown limit(s) {', '.join(map(repr, unknown))}; known: {', '.join(LIMIT_NAMES)}"
            )
        return cls(**d)

    def merged(self, **over: float | None) -> Limits:
        """A copy with the given limits replaced (``None`` clears one)."""
        d = self.to_dict()
        d.update(over)
        return Limits(**d)

    def is_empty(self) -> bool:
        return all(getattr(self, name) is None for name in LIMIT_NAMES)

    def check_vehicle(self, gravity_m_s2: tuple[float, float, float], owner: str = "solve") -> None:
        """Input error if a limit that needs "up" is set and gravity is zero."""
        if any(gravity_m_s2):
            return
        for name, _ in self.items():
            if name in NEEDS_GRAVITY:
                raise InvalidInputError(
                    f"{owner}.{name} needs gravity to define 'up': Vehicle.gravity_m_s2 is zero"
                )

    # -- evaluation on a trajectory --------------------------------------------------------
    def peaks(self, trajectory: Trajectory) -> dict[str, tuple[float, float]]:
        """The trajectory's exact peak (value, time_s) of every limit that is set."""
        return {name: getattr(trajectory, PEAK_METHODS[name])() for name, _ in self.items()}

    def excess(self, trajectory: Trajectory) -> float:
        """max over the set limits of peak / limit - 1 - RESPECT_RTOL: <= 0 where every limit
        holds (-inf with no limits)."""
        return max_excess(self.items(), trajectory)

    def violations(self, trajectory: Trajectory, rtol: float = 0.0) -> list[str]:
        """Names of the limits the trajectory breaks by more than ``rtol`` (relative)."""
        level = 1.0 + rtol + RESPECT_RTOL
        return [n for n, lim in self.items() if _above(trajectory, n, lim * level)]

    def active(self, trajectory: Trajectory, rtol: float = 1e-7) -> list[str]:
        """Names of the limits the trajectory meets within ``rtol`` of the bound (binding)."""
        return [n for n, lim in self.items() if _above(trajectory, n, lim * (1.0 - rtol), True)]

    def describe(self, trajectory: Trajectory, names: list[str] | None = None) -> str:
        """'peak climb speed 4.2 m/s vs max_climb_speed_m_s=3.0; ...' for ``names`` (all set)."""
        parts = []
        for name, lim in self.items():
            if names is not None and name not in names:
                continue
            peak, when = getattr(trajectory, PEAK_METHODS[name])()
            what = PEAK_METHODS[name].removeprefix("max_").replace("_", " ")
            parts.append(
                f"peak {what} {peak:.6g} {LIMIT_UNITS[name]} at t={when:.4g} s vs {name}={lim!r}"
            )
        return "; ".join(parts)


def max_excess(items: list[tuple[str, float]], trajectory: Trajectory) -> float:
    """max over ``items`` (name, limit) of peak / limit - 1 - RESPECT_RTOL (-inf for none)."""
    e = -math.inf
    for name, lim in items:
        e = max(e, getattr(trajectory, PEAK_METHODS[name])()[0] / lim - 1.0 - RESPECT_RTOL)
    return e


def dominant_limit(items: list[tuple[str, float]], trajectory: Trajectory) -> str:
    """The limit that sets :func:`search_excess` (the largest exact excess where it is
    positive); memoised peaks and bounds make it free after a search_excess."""
    return search_excess_argmax(items, trajectory)[1]


def limit_excess(name: str, lim: float, trajectory: Trajectory) -> float:
    """One limit's exact excess, peak / lim - 1 - RESPECT_RTOL."""
    return float(getattr(trajectory, PEAK_METHODS[name])()[0] / lim - 1.0 - RESPECT_RTOL)


def search_excess(items: list[tuple[str, float]], trajectory: Trajectory) -> float:
    """See :func:`search_excess_argmax`."""
    return search_excess_argmax(items, trajectory)[0]


def search_excess_argmax(
    items: list[tuple[str, float]], trajectory: Trajectory
) -> tuple[float, str]:
    """A stand-in for :func:`max_excess` with the same sign everywhere, for root finding.

    A speed-type limit whose cheap upper bound (``Trajectory.speed_upper_bounds``) is
    already below the limit contributes that (negative) bound instead of its exact peak;
    every positive contribution is exact. So the result is <= 0 exactly where every limit
    holds, and it equals the exact excess wherever it is positive or where no bound helps:
    its zero crossings are those of :func:`max_excess`.
    """
    e, which = -math.inf, ""
    for name, lim in items:
        if name in SPEED_LIMITS:
            b = _bound_excess(trajectory, name, lim)
            if b < 0.0:
                if b > e:
                    e, which = b, name
                continue
            if e > 0.0 and _bound_excess(trajectory, name, lim * (1.0 + e)) < 0.0:
                # already infeasible by an exact excess e, and this limit's upper bound is
                # below lim (1 + e): its exact excess cannot exceed e (the max, and so
                # every value and sign, is unchanged; its exact peak is not needed)
                continue
        x = getattr(trajectory, PEAK_METHODS[name])()[0] / lim - 1.0 - RESPECT_RTOL
        if x > e:
            e, which = x, name
    return e, which


def _bound_excess(trajectory: Trajectory, name: str, lim: float) -> float:
    """bound / lim - 1 for the cheapest bound that clears the limit (inf if none does)."""
    for fine in (False, True):
        bounds = trajectory.speed_upper_bounds(fine)
        if bounds is None:
            return math.inf
        b = bounds[name] / lim - 1.0 - RESPECT_RTOL
        if b < 0.0:
            return b
    return math.inf


def _above(trajectory: Trajectory, name: str, level: float, inclusive: bool = False) -> bool:
    """Whether the exact peak of ``name`` exceeds ``level`` (reaches it, if ``inclusive``);
    a cheap upper bound below the level answers without the exact peak."""
    if name in SPEED_LIMITS and _bound_excess(trajectory, name, level) < 0.0:
        return False
    peak = getattr(trajectory, PEAK_METHODS[name])()[0]
    return bool(peak >= level) if inclusive else bool(peak > level)

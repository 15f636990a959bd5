"""Value types of the solver: vehicle parameters and boundary states, validated once, here."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from mavtraj.errors import InvalidInputError

__all__ = ["AeroDrag", "BoundaryState", "Vec3", "Vehicle"]

Vec3 = tuple[float, float, float]

_AXES = ("axis 0 (x)", "axis 1 (y)", "axis 2 (z)")


def finite_float(owner: str, name: str, value: Any) -> float:
    """``value`` as a float, or :class:`InvalidInputError` naming ``owner.name`` and the value."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{owner}.{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InvalidInputError(f"{owner}.{name} must be finite, got {x!r}")
    return x


def vec3(owner: str, name: str, value: Any) -> Vec3:
    """A finite 3-vector as a tuple of floats; errors name the field, the axis and the value."""
    if isinstance(value, str | bytes):
        raise InvalidInputError(f"{owner}.{name} must be 3 numbers, got {value!r}")
    try:
        items = list(value)
    except TypeError:
        raise InvalidInputError(f"{owner}.{name} must be 3 numbers, got {value!r}") from None
    if len(items) != 3:
        raise InvalidInputError(
            f"{owner}.{name} must have 3 components (x, y, z), got {len(items)}: {value!r}"
        )
    out = []
    for axis, item in zip(_AXES, items, strict=True):
        try:
            x = float(item)
        except (TypeError, ValueError):
            raise InvalidInputError(
                f"{owner}.{name} {axis} must be a number, got {item!r}"
            ) from None
        if not math.isfinite(x):
            raise InvalidInputError(f"{owner}.{name} {axis} must be finite, got {x!r}")
        out.append(x)
    return (out[0], out[1], out[2])


@dataclass(frozen=True, slots=True)
class BoundaryState:
    """Position [m] and velocity [m/s] at one end of a trajectory, in the caller's frame."""

    position_m: Vec3
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", vec3("BoundaryState", "position_m", self.position_m))
        object.__setattr__(
            self, "velocity_m_s", vec3("BoundaryState", "velocity_m_s", self.velocity_m_s)
        )

    @classmethod
    def from_array(cls, x: Sequence[float]) -> BoundaryState:
        """From ``[p1, p2, p3, v1, v2, v3]``."""
        if len(x) != 6:
            raise InvalidInputError(
                f"a boundary state needs 6 numbers (position then velocity), got {len(x)}: {x!r}"
            )
        return cls((x[0], x[1], x[2]), (x[3], x[4], x[5]))

    def as_tuple(self) -> tuple[float, float, float, float, float, float]:
        p, v = self.position_m, self.velocity_m_s
        return (p[0], p[1], p[2], v[0], v[1], v[2])


@dataclass(frozen=True, slots=True)
class AeroDrag:
    """The paper's aerodynamic drag rule (Section 3): a linear kd from a drag coefficient.

    ``kd = 1/2 C_D rho (pi l^2 / 4) v_avg`` with ``v_avg = dist / tf``, ``dist`` the straight-line
    distance between start and goal. The solver re-evaluates kd for every candidate duration,
    which makes ``Q = kd tf / m`` equal to the characteristic value CV for every duration.
    """

    drag_coefficient: float
    length_m: float
    air_density_kg_m3: float

    def __post_init__(self) -> None:
        for name in ("drag_coefficient", "length_m", "air_density_kg_m3"):
            x = finite_float("AeroDrag", name, getattr(self, name))
            if x <= 0.0:
                raise InvalidInputError(f"AeroDrag.{name} must be > 0, got {x!r}")
            object.__setattr__(self, name, x)

    @property
    def area_m2(self) -> float:
        """Reference area of the enclosing sphere, pi l^2 / 4 [m^2]."""
        return math.pi * self.length_m**2 / 4.0

    @property
    def kd_per_speed(self) -> float:
        """kd / v_avg = 1/2 C_D rho A [kg/m]."""
        return 0.5 * self.drag_coefficient * self.air_density_kg_m3 * self.area_m2

    def drag_kg_s(self, distance_m: float, duration_s: float) -> float:
        """kd [kg/s] for a flight of ``distance_m`` in ``duration_s``."""
        return self.kd_per_speed * distance_m / duration_s

    def characteristic_value(self, mass_kg: float, distance_m: float) -> float:
        """The paper's CV = (3 C_D / 4)(rho_air / rho_craft)(dist / l) = kd tf / m."""
        return self.kd_per_speed * distance_m / mass_kg


@dataclass(frozen=True, slots=True)
class Vehicle:
    """A hovering vehicle as the paper models it: a point mass with linear drag.

    ``m dv/dt = T - kd (v - wind) + m g``; the cost is ``J = integral(1/2 |T|^2 + C_I) dt``.

    Attributes:
        mass_kg: mass m [kg], > 0.
        drag_kg_s: linear drag coefficient kd [kg/s], >= 0 (0: no drag, the classic cubic).
        time_weight: C_I [N^2]: the cost of one second of flight, >= 0.
        gravity_m_s2: gravity vector in the caller's frame: (0, 0, -9.81) for z-up (ENU, the
            paper), (0, 0, 9.81) for NED.
        wind_m_s: constant wind in the same frame; drag acts on the air-relative velocity.
        aero: the paper's drag rule instead of a fixed kd (then ``drag_kg_s`` must be 0).
    """

    mass_kg: float
    drag_kg_s: float = 0.0
    time_weight: float = 1.0
    gravity_m_s2: Vec3 = (0.0, 0.0, -9.81)
    wind_m_s: Vec3 = (0.0, 0.0, 0.0)
    aero: AeroDrag | None = field(default=None)

    def __post_init__(self) -> None:
        m = finite_float("Vehicle", "mass_kg", self.mass_kg)
        if m <= 0.0:
            raise InvalidInputError(f"Vehicle.mass_kg must be > 0, got {m!r}")
        kd = finite_float("Vehicle", "drag_kg_s", self.drag_kg_s)
        if kd < 0.0:
            raise InvalidInputError(f"Vehicle.drag_kg_s must be >= 0, got {kd!r}")
        ci = finite_float("Vehicle", "time_weight", self.time_weight)
        if ci < 0.0:
            raise InvalidInputError(f"Vehicle.time_weight must be >= 0, got {ci!r}")
        if self.aero is not None and not isinstance(self.aero, AeroDrag):
            raise InvalidInputError(f"Vehicle.aero must be an AeroDrag or None, got {self.aero!r}")
        if self.aero is not None and kd != 0.0:
            raise InvalidInputError(
                f"Vehicle.drag_kg_s must be 0 when Vehicle.aero sets the drag rule, got {kd!r}"
            )
        object.__setattr__(self, "mass_kg", m)
        object.__setattr__(self, "drag_kg_s", kd)
        object.__setattr__(self, "time_weight", ci)
        object.__setattr__(self, "gravity_m_s2", vec3("Vehicle", "gravity_m_s2", self.gravity_m_s2))
        object.__setattr__(self, "wind_m_s", vec3("Vehicle", "wind_m_s", self.wind_m_s))

    def drag_for(self, distance_m: float, duration_s: float) -> float:
        """kd [kg/s] used for a flight of this distance and duration."""
        if self.aero is None:
            return self.drag_kg_s
        return self.aero.drag_kg_s(distance_m, duration_s)

    def effective_gravity(self, drag_kg_s: float) -> Vec3:
        """g + (kd/m) wind: wind enters the dynamics like a constant extra acceleration."""
        a = drag_kg_s / self.mass_kg
        g, w = self.gravity_m_s2, self.wind_m_s
        return (g[0] + a * w[0], g[1] + a * w[1], g[2] + a * w[2])

"""A geofence about the local origin: pure functions, local NED metres, no clock, no I/O.

Shapes: ``box`` (north/east bounds) or ``cylinder`` (a horizontal radius about the origin),
each with an altitude floor and ceiling given as heights above the origin [m, positive up]:
a point is inside when ``-ceiling_m <= D <= -floor_m``. Bounds are inclusive.

Three uses (issue 9): a goal outside is refused (:meth:`Geofence.check_point`); a plan that
leaves it is refused (:meth:`Geofence.check_plan`, dense samples of any object with
``sample(t)`` and ``duration_s``, e.g. ``mavtraj.solver.Trajectory``); a vehicle outside it in
flight is a breach (:meth:`Geofence.breach`) and the engine holds. Each refusal carries a
named reason (:class:`FenceReason`), the offending value and the limit.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mavtraj.errors import InvalidInputError

__all__ = ["FenceReason", "FenceViolation", "Geofence", "SampledPlan"]

Vec3 = tuple[float, float, float]

DEFAULT_PLAN_STEP_S = 0.02  # plan samples: at 20 m/s this is 0.4 m between samples
MAX_PLAN_SAMPLES = 200_000


class FenceReason(enum.Enum):
    NOT_FINITE = "not_finite"
    OUTSIDE_RADIUS = "outside_radius"
    NORTH_BELOW_MIN = "north_below_min"
    NORTH_ABOVE_MAX = "north_above_max"
    EAST_BELOW_MIN = "east_below_min"
    EAST_ABOVE_MAX = "east_above_max"
    BELOW_FLOOR = "below_floor"
    ABOVE_CEILING = "above_ceiling"


@dataclass(frozen=True, slots=True)
class FenceViolation:
    reason: FenceReason
    value: float  # the offending quantity (radius, N, E or height [m])
    limit: float
    position_ned_m: Vec3
    t_s: float | None = None  # plan time of the first sample outside (plan checks)

    @property
    def message(self) -> str:
        where = ", ".join(f"{x:.2f}" for x in self.position_ned_m)
        at = f" at plan time {self.t_s:.2f} s" if self.t_s is not None else ""
        what = {
            FenceReason.NOT_FINITE: "position is not finite",
            FenceReason.OUTSIDE_RADIUS: f"horizontal distance {self.value:.2f} m > radius",
            FenceReason.NORTH_BELOW_MIN: f"north {self.value:.2f} m < north_min",
            FenceReason.NORTH_ABOVE_MAX: f"north {self.value:.2f} m > north_max",
            FenceReason.EAST_BELOW_MIN: f"east {self.value:.2f} m < east_min",
            FenceReason.EAST_ABOVE_MAX: f"east {self.value:.2f} m > east_max",
            FenceReason.BELOW_FLOOR: f"height {self.value:.2f} m < floor",
            FenceReason.ABOVE_CEILING: f"height {self.value:.2f} m > ceiling",
        }[self.reason]
        return f"geofence {self.reason.value}: {what} {self.limit:g} m (NED {where}){at}"


class SampledPlan(Protocol):
    """Anything with a duration and positions at times (NED [m]): ``sample(t)`` returns an
    (N, 3) array or an object whose ``position`` is one."""

    @property
    def duration_s(self) -> float: ...

    def sample(self, t: Any) -> Any: ...


def _finite(name: str, v: float) -> float:
    if not math.isfinite(v):
        raise InvalidInputError(f"geofence.{name} must be finite, got {v!r}")
    return float(v)


@dataclass(frozen=True, slots=True)
class Geofence:
    """``shape`` is "box", "cylinder" or "none" (altitude limits only)."""

    shape: str = "cylinder"
    radius_m: float = 100.0
    north_min_m: float = -100.0
    north_max_m: float = 100.0
    east_min_m: float = -100.0
    east_max_m: float = 100.0
    floor_m: float = 0.0  # lowest height above the origin [m, up]
    ceiling_m: float = 50.0  # highest height above the origin [m, up]

    def __post_init__(self) -> None:
        if self.shape not in ("box", "cylinder", "none"):
            raise InvalidInputError(
                f"geofence.shape must be 'box', 'cylinder' or 'none', got {self.shape!r}"
            )
        for name in (
            "radius_m",
            "north_min_m",
            "north_max_m",
            "east_min_m",
            "east_max_m",
            "floor_m",
            "ceiling_m",
        ):
            _finite(name, getattr(self, name))
        if self.radius_m <= 0:
            raise InvalidInputError(f"geofence.radius_m must be > 0, got {self.radius_m!r}")
        if self.north_min_m >= self.north_max_m:
            raise InvalidInputError(
                f"geofence.north_min_m must be < north_max_m, got {self.north_min_m!r} >= "
                f"{self.north_max_m!r}"
            )
        if self.east_min_m >= self.east_max_m:
            raise InvalidInputError(
                f"geofence.east_min_m must be < east_max_m, got {self.east_min_m!r} >= "
                f"{self.east_max_m!r}"
            )
        if self.floor_m >= self.ceiling_m:
            raise InvalidInputError(
                f"geofence.floor_m must be < ceiling_m, got {self.floor_m!r} >= {self.ceiling_m!r}"
            )

    # ------------------------------------------------------------------ points
    def check_point(self, p: Vec3) -> FenceViolation | None:
        """None when ``p`` (NED [m]) is inside, else the first violated bound."""
        pos = (float(p[0]), float(p[1]), float(p[2]))
        if not all(math.isfinite(x) for x in pos):
            return FenceViolation(FenceReason.NOT_FINITE, math.nan, math.nan, pos)
        n, e, d = pos
        if self.shape == "cylinder":
            r = float(np.hypot(n, e))  # the same function as the plan check's (bit-identical)
            if r > self.radius_m:
                return FenceViolation(FenceReason.OUTSIDE_RADIUS, r, self.radius_m, pos)
        elif self.shape == "box":
            for value, lo, hi, r_lo, r_hi in (
                (
                    n,
                    self.north_min_m,
                    self.north_max_m,
                    FenceReason.NORTH_BELOW_MIN,
                    FenceReason.NORTH_ABOVE_MAX,
                ),
                (
                    e,
                    self.east_min_m,
                    self.east_max_m,
                    FenceReason.EAST_BELOW_MIN,
                    FenceReason.EAST_ABOVE_MAX,
                ),
            ):
                if value < lo:
                    return FenceViolation(r_lo, value, lo, pos)
                if value > hi:
                    return FenceViolation(r_hi, value, hi, pos)
        height = -d
        if height < self.floor_m:
            return FenceViolation(FenceReason.BELOW_FLOOR, height, self.floor_m, pos)
        if height > self.ceiling_m:
            return FenceViolation(FenceReason.ABOVE_CEILING, height, self.ceiling_m, pos)
        return None

    def breach(self, position_ned_m: Vec3 | None) -> FenceViolation | None:
        """In flight: the vehicle's measured position outside the fence (None: unknown or in)."""
        if position_ned_m is None:
            return None
        return self.check_point(position_ned_m)

    # ------------------------------------------------------------------ plans
    def check_plan(
        self, plan: SampledPlan, step_s: float = DEFAULT_PLAN_STEP_S
    ) -> FenceViolation | None:
        """The first sample of ``plan`` outside the fence (samples every ``step_s`` and both
        ends), or None when the whole plan stays inside."""
        if not (math.isfinite(step_s) and step_s > 0):
            raise InvalidInputError(f"step_s must be > 0, got {step_s!r}")
        duration = float(plan.duration_s)
        if not (math.isfinite(duration) and duration >= 0):
            return FenceViolation(FenceReason.NOT_FINITE, duration, math.nan, (0.0, 0.0, 0.0))
        n = min(MAX_PLAN_SAMPLES, max(2, math.ceil(duration / step_s) + 1))
        t = np.linspace(0.0, duration, n)
        out = plan.sample(t)
        pos = np.asarray(getattr(out, "position", out), dtype=np.float64)
        if pos.shape != (n, 3):
            raise InvalidInputError(f"plan.sample returned shape {pos.shape}, expected ({n}, 3)")
        inside = self._inside_mask(pos)
        bad = np.nonzero(~inside)[0]
        if bad.size == 0:
            return None
        i = int(bad[0])
        v = self.check_point((float(pos[i, 0]), float(pos[i, 1]), float(pos[i, 2])))
        assert v is not None
        return FenceViolation(v.reason, v.value, v.limit, v.position_ned_m, float(t[i]))

    def _inside_mask(self, pos: np.ndarray[Any, np.dtype[np.float64]]) -> Any:
        ok = np.all(np.isfinite(pos), axis=1)
        n, e, h = pos[:, 0], pos[:, 1], -pos[:, 2]
        with np.errstate(invalid="ignore"):
            if self.shape == "cylinder":
                ok &= np.hypot(n, e) <= self.radius_m
            elif self.shape == "box":
                ok &= (n >= self.north_min_m) & (n <= self.north_max_m)
                ok &= (e >= self.east_min_m) & (e <= self.east_max_m)
            ok &= (h >= self.floor_m) & (h <= self.ceiling_m)
        return ok

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"shape": self.shape}
        if self.shape == "cylinder":
            d["radius_m"] = self.radius_m
        elif self.shape == "box":
            d.update(
                north_min_m=self.north_min_m,
                north_max_m=self.north_max_m,
                east_min_m=self.east_min_m,
                east_max_m=self.east_max_m,
            )
        d.update(floor_m=self.floor_m, ceiling_m=self.ceiling_m)
        return d

"""The honest end of a flight: arrived only when the vehicle is at the goal and has settled.

A flight is ``ok`` only after **arrival**: within ``radius_m`` of the goal position and with a
velocity error below ``speed_m_s``, continuously for ``settle_s``, before ``timeout_s`` after the
planned arrival time. Otherwise it is ``not_arrived`` (proposed exit code
:data:`EXIT_NOT_ARRIVED` = 7, next to fly's 0 ok, 2 bad input, 3 refused, 4 link lost,
5 pilot takeover, 6 aborted). Defaults that GPS-positioned vehicles meet: 0.5 m, 0.5 m/s, 0.5 s,
10 s (PX4 SIH wanders +-0.5 m at 0.2-0.7 m/s in hover, ``../shared/data/conformance/README.md``;
ArduCopter SITL settles within 0.1 m in 2-3 s).

:class:`ArrivalDetector` is pure and time-injected: feed it (t, position, velocity) samples in
time order (NED, or any frame the goal is given in; [s], [m], [m/s]) and read its state. Rules:

* A sample is *inside* when |p - goal_p| <= radius and |v - goal_v| <= speed.
* A run of inside samples is broken by an outside sample or by a telemetry gap longer than
  ``max_gap_s`` (no evidence of settling across a gap).
* Arrival is declared at the first sample with ``t >= planned_arrival_s`` whose run has lasted
  ``settle_s`` (a vehicle that settles early arrives when the plan ends). For a goal *velocity*
  faster than ``speed_m_s`` (a fly-through goal) the vehicle cannot stay inside a fixed radius,
  so the first inside sample at or after ``planned_arrival_s`` arrives (no settle; its error is
  the error at the planned arrival, not the first brush of the radius on the way in).
* ``not_arrived`` once a sample is later than ``planned_arrival_s + timeout_s`` without arrival.

Results: ``arrival_position_error_m`` is |p - goal_p| at the sample that declared arrival (for
``not_arrived``, at the last sample seen); ``settle_time_s`` is the time from the planned arrival
to the start of the run that arrived (0 if it began earlier), None when not arrived. Unknown
values are None (strict JSON null).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from mavtraj.errors import InvalidInputError

__all__ = [
    "EXIT_NOT_ARRIVED",
    "ArrivalConfig",
    "ArrivalDetector",
    "ArrivalResult",
]

EXIT_NOT_ARRIVED = 7  # proposed `mavtraj fly` exit code for status "not_arrived"

ArrivalState = Literal["pending", "arrived", "not_arrived"]
Vec3 = tuple[float, float, float]


def _vec3(name: str, v: Sequence[float]) -> Vec3:
    try:
        x, y, z = (float(c) for c in v)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be 3 numbers, got {v!r}") from None
    if not all(math.isfinite(c) for c in (x, y, z)):
        raise InvalidInputError(f"{name} must be finite, got {v!r}")
    return (x, y, z)


@dataclass(frozen=True, slots=True)
class ArrivalConfig:
    """Arrival criteria: radius [m], speed [m/s], settle time [s], settle timeout [s].

    ``max_gap_s`` [s]: a telemetry gap longer than this restarts the settle window.
    """

    radius_m: float = 0.5
    speed_m_s: float = 0.5
    settle_s: float = 0.5
    timeout_s: float = 10.0
    max_gap_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("radius_m", "speed_m_s", "timeout_s", "max_gap_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise InvalidInputError(f"arrival {name} must be a number, got {v!r}")
            if not (math.isfinite(v) and v > 0):
                raise InvalidInputError(f"arrival {name} must be finite and > 0, got {v!r}")
        s = self.settle_s
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) or s < 0:
            raise InvalidInputError(f"arrival settle_s must be finite and >= 0, got {s!r}")
        if s > self.timeout_s:
            raise InvalidInputError(
                f"arrival settle_s ({s:g} s) must not exceed timeout_s ({self.timeout_s:g} s)"
            )


@dataclass(frozen=True, slots=True)
class ArrivalResult:
    """Where the end of a flight stands. Times [s] on the samples' clock."""

    state: ArrivalState
    arrival_position_error_m: float | None
    settle_time_s: float | None
    arrived_at_s: float | None
    samples: int

    @property
    def arrived(self) -> bool:
        return self.state == "arrived"

    def as_json(self) -> dict[str, Any]:
        """The summary fields (strict JSON: None for unknown)."""
        return {
            "arrival": self.state,
            "arrival_position_error_m": self.arrival_position_error_m,
            "settle_time_s": self.settle_time_s,
        }


class ArrivalDetector:
    """Decides arrival from samples (see the module doc for the rules)."""

    def __init__(
        self,
        goal_position_m: Sequence[float],
        planned_arrival_s: float,
        goal_velocity_m_s: Sequence[float] = (0.0, 0.0, 0.0),
        config: ArrivalConfig | None = None,
    ) -> None:
        self.goal_position_m = _vec3("goal_position_m", goal_position_m)
        self.goal_velocity_m_s = _vec3("goal_velocity_m_s", goal_velocity_m_s)
        if not math.isfinite(planned_arrival_s):
            raise InvalidInputError(f"planned_arrival_s must be finite, got {planned_arrival_s!r}")
        self.planned_arrival_s = float(planned_arrival_s)
        self.config = config or ArrivalConfig()
        self.fly_through = math.hypot(*self.goal_velocity_m_s) > self.config.speed_m_s
        self._state: ArrivalState = "pending"
        self._run_start: float | None = None
        self._last_t: float | None = None
        self._last_err: float | None = None
        self._arrived_at: float | None = None
        self._arrival_err: float | None = None
        self._settle_time: float | None = None
        self._n = 0

    @property
    def state(self) -> ArrivalState:
        return self._state

    @property
    def done(self) -> bool:
        return self._state != "pending"

    def deadline_s(self) -> float:
        """After this time [s] without arrival the flight is not_arrived."""
        return self.planned_arrival_s + self.config.timeout_s

    def update(
        self, t_s: float, position_m: Sequence[float], velocity_m_s: Sequence[float]
    ) -> ArrivalState:
        """Take one sample (times non-decreasing); returns the state after it.

        Once arrived or not_arrived the state is final; later samples are counted only.
        """
        if not math.isfinite(t_s):
            raise InvalidInputError(f"sample time must be finite, got {t_s!r}")
        p = _vec3("position_m", position_m)
        v = _vec3("velocity_m_s", velocity_m_s)
        if self._last_t is not None and t_s < self._last_t:
            raise InvalidInputError(
                f"sample time {t_s!r} s is before the last one ({self._last_t!r} s)"
            )
        self._n += 1
        if self._state != "pending":
            return self._state
        cfg = self.config
        err = math.dist(p, self.goal_position_m)
        verr = math.dist(v, self.goal_velocity_m_s)
        gap = self._last_t is not None and t_s - self._last_t > cfg.max_gap_s
        self._last_t, self._last_err = t_s, err
        inside = err <= cfg.radius_m and verr <= cfg.speed_m_s
        if not inside or gap:
            self._run_start = t_s if inside else None
        elif self._run_start is None:
            self._run_start = t_s
        if self._run_start is not None:
            if self.fly_through:
                ready = t_s >= self.planned_arrival_s
            else:
                ready = t_s >= self.planned_arrival_s and t_s - self._run_start >= cfg.settle_s
            if ready:
                self._state = "arrived"
                self._arrived_at = t_s
                self._arrival_err = err
                self._settle_time = max(0.0, self._run_start - self.planned_arrival_s)
                return self._state
        if t_s > self.deadline_s():
            self._state = "not_arrived"
            self._arrival_err = err
        return self._state

    def expire(self, now_s: float) -> ArrivalState:
        """No more samples: past the deadline without arrival is not_arrived (e.g. telemetry
        stopped). Returns the state."""
        if self._state == "pending" and now_s > self.deadline_s():
            self._state = "not_arrived"
            self._arrival_err = self._last_err
        return self._state

    def result(self) -> ArrivalResult:
        return ArrivalResult(
            state=self._state,
            arrival_position_error_m=self._arrival_err if self._state != "pending" else None,
            settle_time_s=self._settle_time,
            arrived_at_s=self._arrived_at,
            samples=self._n,
        )

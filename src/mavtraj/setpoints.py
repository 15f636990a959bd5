"""Trajectory -> timed setpoints in MAVLink's local NED frame, and the type_mask that says which
fields are present.

A :class:`Setpoint` carries only the fields that are controlled; the MAVLink type_mask is
*derived* from which fields are present (:func:`type_mask`), bit by named bit, so no literal
mask numbers appear anywhere.
"""

from __future__ import annotations

import enum
import math
import threading
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mavlink

from mavtraj.errors import InvalidInputError
from mavtraj.frames import enu_to_ned, wrap_pi

__all__ = [
    "HoldSource",
    "Setpoint",
    "SetpointSource",
    "TrajectoryLike",
    "TrajectorySource",
    "YawMode",
    "YawPolicy",
    "type_mask",
]

Vec3 = tuple[float, float, float]

_TRAVEL_YAW_MIN_SPEED_M_S = 0.5  # below this horizontal speed the travel direction is noise


def _vec3(value: object, name: str) -> Vec3:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be 3 numbers, got {value!r}") from exc
    if a.shape != (3,):
        raise InvalidInputError(f"{name} must have 3 components (N, E, D), got {a.size}")
    for axis, v in zip("NED", a, strict=True):
        if not math.isfinite(v):
            raise InvalidInputError(f"{name} axis {axis} must be finite, got {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One local-NED target. ``None`` means "not controlled" (its type_mask bits are set).

    position_ned_m [m], velocity_ned_m_s [m/s], acceleration_ned_m_s2 [m/s^2] (kinematic
    acceleration, gravity not included), yaw_rad (from north, clockwise) [rad],
    yaw_rate_rad_s [rad/s]. ``time_s`` is the trajectory time this setpoint was sampled at.
    """

    time_s: float
    position_ned_m: Vec3 | None = None
    velocity_ned_m_s: Vec3 | None = None
    acceleration_ned_m_s2: Vec3 | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.time_s):
            raise InvalidInputError(f"Setpoint.time_s must be finite, got {self.time_s!r}")
        for name in ("position_ned_m", "velocity_ned_m_s", "acceleration_ned_m_s2"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _vec3(v, f"Setpoint.{name}"))
        for name in ("yaw_rad", "yaw_rate_rad_s"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise InvalidInputError(f"Setpoint.{name} must be finite, got {v!r}")
        if (
            self.position_ned_m is None
            and self.velocity_ned_m_s is None
            and self.acceleration_ned_m_s2 is None
        ):
            raise InvalidInputError(
                "Setpoint needs at least one of position, velocity, acceleration"
            )


def type_mask(sp: Setpoint) -> int:
    """SET_POSITION_TARGET_LOCAL_NED type_mask for the fields present in ``sp``.

    pos+vel+acc+yaw gives YAW_RATE_IGNORE only; pos+vel+acc without yaw gives
    YAW_IGNORE | YAW_RATE_IGNORE. The FORCE_SET bit is never set.
    """
    m = 0
    if sp.position_ned_m is None:
        m |= (
            mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
        )
    if sp.velocity_ned_m_s is None:
        m |= (
            mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
        )
    if sp.acceleration_ned_m_s2 is None:
        m |= (
            mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
        )
    if sp.yaw_rad is None:
        m |= mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    if sp.yaw_rate_rad_s is None:
        m |= mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    return m


class YawMode(enum.Enum):
    """How the yaw target is chosen."""

    HOLD = "hold"  # keep the yaw the vehicle had when the flight started
    TRAVEL = "travel"  # face the horizontal direction of travel
    FIXED = "fixed"  # a given yaw
    FREE = "free"  # send no yaw (the autopilot keeps its own)


@dataclass(frozen=True, slots=True)
class YawPolicy:
    """Yaw policy; ``yaw_rad`` (NED, from north, clockwise) is the fixed yaw or the held yaw."""

    mode: YawMode = YawMode.HOLD
    yaw_rad: float | None = None

    def __post_init__(self) -> None:
        if self.mode is YawMode.FIXED and self.yaw_rad is None:
            raise InvalidInputError("YawPolicy FIXED needs yaw_rad")
        if self.yaw_rad is not None:
            if not math.isfinite(self.yaw_rad):
                raise InvalidInputError(f"YawPolicy.yaw_rad must be finite, got {self.yaw_rad!r}")
            object.__setattr__(self, "yaw_rad", wrap_pi(self.yaw_rad))

    def with_current(self, yaw_rad: float) -> YawPolicy:
        """For HOLD without a yaw: hold ``yaw_rad`` (the vehicle's yaw now)."""
        if self.mode is YawMode.HOLD and self.yaw_rad is None:
            return YawPolicy(YawMode.HOLD, yaw_rad)
        return self


class TrajectorySample(Protocol):
    @property
    def position(self) -> NDArray[np.float64]: ...
    @property
    def velocity(self) -> NDArray[np.float64]: ...
    @property
    def acceleration(self) -> NDArray[np.float64]: ...


class TrajectoryLike(Protocol):
    """What the streamer needs from ``mavtraj.solver``'s trajectory."""

    @property
    def duration_s(self) -> float: ...

    def sample(self, t: NDArray[np.float64]) -> TrajectorySample: ...


class SetpointSource(Protocol):
    """Gives the setpoint for stream-clock time ``t_s``."""

    def at(self, t_s: float) -> Setpoint: ...


class HoldSource:
    """Hold one position (velocity and acceleration zero) at a yaw (None: not controlled)."""

    def __init__(self, position_ned_m: Vec3, yaw_rad: float | None = None) -> None:
        self._sp = Setpoint(
            time_s=0.0,
            position_ned_m=position_ned_m,
            velocity_ned_m_s=(0.0, 0.0, 0.0),
            acceleration_ned_m_s2=(0.0, 0.0, 0.0),
            yaw_rad=yaw_rad,
        )

    @property
    def position_ned_m(self) -> Vec3:
        assert self._sp.position_ned_m is not None
        return self._sp.position_ned_m

    def at(self, t_s: float) -> Setpoint:
        return self._sp


class TrajectorySource:
    """Samples a planned trajectory; trajectory time 0 is stream-clock time ``t_start_s``.

    ``frame`` is the frame the trajectory was planned in ("ned", or "enu" converted here).
    Before the start it gives the first point; after the end it holds the goal position
    with zero velocity and acceleration.

    ``lead_s`` [s] feeds the plan ahead: the setpoint at stream time t is the plan at
    t - t_start + lead (the autopilot follows its setpoints late; ``mavtraj.lead``). The
    plan itself (:meth:`sample_ned`, the tracking reference) is not shifted.
    """

    def __init__(
        self,
        trajectory: TrajectoryLike,
        t_start_s: float,
        yaw: YawPolicy,
        frame: str = "ned",
    ) -> None:
        if frame not in ("ned", "enu"):
            raise InvalidInputError(f"frame must be 'ned' or 'enu', got {frame!r}")
        self.trajectory = trajectory
        self.t_start_s = float(t_start_s)
        self.duration_s = float(trajectory.duration_s)
        self._enu = frame == "enu"
        self._yaw = yaw
        self._last_yaw = yaw.yaw_rad
        self._lock = threading.Lock()
        self.lead_s = 0.0
        end = self.sample_ned(np.array([self.duration_s]))
        self.goal_position_ned_m: Vec3 = _vec3(end[0][0], "goal position")
        self.goal_velocity_ned_m_s: Vec3 = _vec3(end[1][0], "goal velocity")

    def sample_ned(
        self, t_traj: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Position, velocity, acceleration (N, 3) in NED at trajectory times ``t_traj`` [s]."""
        tt = np.clip(np.asarray(t_traj, dtype=np.float64), 0.0, self.duration_s)
        s = self.trajectory.sample(tt)
        p, v, a = (
            np.asarray(x, dtype=np.float64) for x in (s.position, s.velocity, s.acceleration)
        )
        if self._enu:
            p, v, a = enu_to_ned(p), enu_to_ned(v), enu_to_ned(a)
        return p, v, a

    def _yaw_for(self, vel: Vec3) -> float | None:
        mode = self._yaw.mode
        if mode is YawMode.FREE:
            return None
        if mode is YawMode.TRAVEL:
            if math.hypot(vel[0], vel[1]) >= _TRAVEL_YAW_MIN_SPEED_M_S:
                self._last_yaw = math.atan2(vel[1], vel[0])
            return self._last_yaw
        return self._yaw.yaw_rad

    def at(self, t_s: float) -> Setpoint:
        lead = self.lead_s
        tau = t_s - self.t_start_s + lead
        with self._lock:
            over = tau - self.duration_s
            if lead > 0 and 0 < over <= lead and any(self.goal_velocity_ned_m_s):
                # led past the end of a fly-through plan: the goal state continues at the goal
                # velocity (the plan has not ended yet; stopping early would brake the vehicle)
                g, vg = self.goal_position_ned_m, self.goal_velocity_ned_m_s
                return Setpoint(
                    time_s=tau,
                    position_ned_m=_vec3([g[i] + vg[i] * over for i in range(3)], "position"),
                    velocity_ned_m_s=vg,
                    acceleration_ned_m_s2=(0.0, 0.0, 0.0),
                    yaw_rad=self._yaw_for(vg),
                )
            if tau >= self.duration_s:
                yaw = self._yaw_for(self.goal_velocity_ned_m_s)
                return Setpoint(
                    time_s=tau,
                    position_ned_m=self.goal_position_ned_m,
                    velocity_ned_m_s=(0.0, 0.0, 0.0),
                    acceleration_ned_m_s2=(0.0, 0.0, 0.0),
                    yaw_rad=yaw,
                )
            p, v, a = self.sample_ned(np.array([tau]))
            vel = _vec3(v[0], "velocity")
            return Setpoint(
                time_s=tau,
                position_ned_m=_vec3(p[0], "position"),
                velocity_ned_m_s=vel,
                acceleration_ned_m_s2=_vec3(a[0], "acceleration"),
                yaw_rad=self._yaw_for(vel),
            )

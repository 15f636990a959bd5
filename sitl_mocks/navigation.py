"""Simplified navigation for the modes a vehicle flies on its own (missions, RTL, goto).

A :class:`Leg` flies a straight line from where it starts to a goal (local NED [m]) with a
trapezoidal speed profile along the line: it accelerates at ``accel_m_s2`` up to
``speed_m_s`` (horizontal cruise, scaled down so the vertical component stays within the
climb/descent speed limits) and decelerates to stop at the goal. Each step gives the
position controller a :class:`~sitl_mocks.physics.Target` moving along the line with its
velocity as feed-forward, as the autopilots' waypoint navigators (ArduPilot AC_WPNav, PX4
FlightTaskAuto) hand a moving target to their position controllers. The limits come from the
autopilot's parameters (WPNAV_SPEED / WPNAV_ACCEL / WPNAV_SPEED_UP / _DN, PX4
MPC_XY_CRUISE / MPC_ACC_HOR / MPC_Z_V_AUTO_UP / _DN), read by the caller at each step, so a
PARAM_SET or DO_CHANGE_SPEED applies at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_mocks.physics import NAN, Target

__all__ = ["Leg", "LegLimits"]


@dataclass(frozen=True, slots=True)
class LegLimits:
    """Speed [m/s] and acceleration [m/s^2] limits of a leg (all > 0): horizontal speed and
    acceleration, climb and descent speed, vertical acceleration (inf: as horizontal)."""

    speed_m_s: float
    accel_m_s2: float
    up_m_s: float
    down_m_s: float
    accel_z_m_s2: float = math.inf


class Leg:
    """A straight leg start -> goal, flown by a moving target; ``yaw_rad`` NaN keeps yaw."""

    def __init__(
        self,
        start_ned_m: tuple[float, float, float],
        goal_ned_m: tuple[float, float, float],
        yaw_rad: float = NAN,
    ) -> None:
        self.start = start_ned_m
        self.goal = goal_ned_m
        d = [goal_ned_m[i] - start_ned_m[i] for i in range(3)]
        self.length_m = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        self.unit = [c / self.length_m for c in d] if self.length_m > 1e-9 else [0.0, 0.0, 0.0]
        self.s_m = 0.0  # distance of the target along the leg
        self.v_m_s = 0.0  # speed of the target along the leg
        self.a_m_s2 = 0.0  # its rate of change
        self.yaw_rad = yaw_rad

    @property
    def done(self) -> bool:
        """The moving target has reached the goal (the vehicle may still be converging)."""
        return self.s_m >= self.length_m - 1e-9

    def _speed_limit(self, lim: LegLimits) -> float:
        uz = self.unit[2]
        horiz = math.hypot(self.unit[0], self.unit[1])
        v = max(lim.speed_m_s, 0.05) if horiz > 1e-9 else math.inf
        if uz < -1e-9:
            v = min(v, lim.up_m_s / -uz)
        elif uz > 1e-9:
            v = min(v, lim.down_m_s / uz)
        if horiz > 1e-9:
            v = min(v, max(lim.speed_m_s, 0.05) / horiz)
        return v

    def _accel_limit(self, lim: LegLimits) -> float:
        horiz = math.hypot(self.unit[0], self.unit[1])
        uz = abs(self.unit[2])
        a = max(lim.accel_m_s2, 0.05) / horiz if horiz > 1e-9 else math.inf
        if uz > 1e-9:
            a = min(
                a,
                max(lim.accel_z_m_s2, 0.05) / uz
                if math.isfinite(lim.accel_z_m_s2)
                else (max(lim.accel_m_s2, 0.05) / uz),
            )
        return a if math.isfinite(a) else max(lim.accel_m_s2, 0.05)

    def step(self, dt_s: float, lim: LegLimits) -> Target:
        vmax = self._speed_limit(lim)
        a = self._accel_limit(lim)
        remaining = max(self.length_m - self.s_m, 0.0)
        # the largest speed from which a stop at ``a`` still ends at the goal, for steps of
        # dt (v dt / 2 + v^2 / 2a <= remaining); the continuous sqrt(2 a d) overshoots a
        h = 0.5 * a * dt_s
        v_stop = -h + math.sqrt(h * h + 2.0 * a * remaining)
        v = min(self.v_m_s + a * dt_s, vmax, v_stop) if remaining > 0 else 0.0
        self.s_m = min(self.s_m + v * dt_s, self.length_m)
        self.a_m_s2 = (v - self.v_m_s) / dt_s if dt_s > 0 else 0.0
        self.v_m_s = v if not self.done else 0.0
        if self.done:
            self.a_m_s2 = 0.0
        return self.target()

    def target(self) -> Target:
        """Position on the line, velocity and acceleration along it as feed-forward."""
        u, s = self.unit, self.s_m
        p = (self.start[0] + u[0] * s, self.start[1] + u[1] * s, self.start[2] + u[2] * s)
        v, a = self.v_m_s, self.a_m_s2
        return Target(p, (u[0] * v, u[1] * v, u[2] * v), (u[0] * a, u[1] * a, u[2] * a),
                      self.yaw_rad)  # fmt: skip

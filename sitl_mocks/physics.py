"""Point-mass multirotor with a cascaded position -> velocity -> acceleration controller.

Frame: local NED (x north, y east, z down), SI units; gravity is (0, 0, +g).

Dynamics: ``m a = T + m g - kd (v - wind)``, thrust T with a first-order lag
(``thrust_time_constant_s``), magnitude limit ``max_thrust_n`` and tilt limit
``max_tilt_deg``; ground contact at ``ground_down_m`` (landed: no sinking, no sliding).

Controller (what an autopilot's multicopter position controller does, simplified):
``v_cmd = v_ff + Kp (p_sp - p_est)``, ``a_cmd = a_ff + Kv (v_cmd - v) + integral``,
``T_cmd = m (a_cmd - g) + kd v`` (the drag of the vehicle's own velocity is a known
model term; wind is not known and is removed by the integral). Setpoint fields that
are NaN are not controlled, as in PX4's trajectory_setpoint.

An autopilot's own position controller can replace that generic cascade: set
``VehicleSim.controller`` to an :class:`AccelController` (``sitl_mocks.posctl_ardupilot``,
``sitl_mocks.posctl_px4``). It returns the specific thrust (thrust / mass, NED, gravity
included) and does its own tilt limiting; the physics then only bounds the thrust by
what the rotors can give and applies the thrust lag and the drag (linear ``drag_kg_s``
plus quadratic ``drag_quadratic_kg_m``, both on the air-relative velocity).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Protocol

from sitl_mocks.options import VehicleParams

__all__ = [
    "AccelController",
    "ControllerGains",
    "Target",
    "VehicleSim",
    "gains_for",
    "hold_target",
]

NAN = math.nan


@dataclass(frozen=True, slots=True)
class Target:
    """A setpoint in local NED; NaN components are not controlled.

    position_ned_m [m], velocity_ned_m_s [m/s] (feed-forward when a position is given),
    acceleration_ned_m_s2 [m/s^2] (feed-forward), yaw_rad (NaN: keep), yaw_rate_rad_s.
    """

    position_ned_m: tuple[float, float, float] = (NAN, NAN, NAN)
    velocity_ned_m_s: tuple[float, float, float] = (NAN, NAN, NAN)
    acceleration_ned_m_s2: tuple[float, float, float] = (NAN, NAN, NAN)
    yaw_rad: float = NAN
    yaw_rate_rad_s: float = NAN


class AccelController(Protocol):
    """An autopilot's position controller as the physics sees it (NED, SI units)."""

    def reset(self) -> None:
        """Motors off / disarmed: forget the controller state."""

    def update(
        self,
        dt: float,
        target: Target,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        """Specific thrust (thrust / mass) [m/s^2] in NED, gravity included, for the
        estimated position ``pos`` [m] and velocity ``vel`` [m/s]."""
        ...


def hold_target(position_ned_m: tuple[float, float, float], yaw_rad: float = NAN) -> Target:
    """A position-hold target at ``position_ned_m`` (zero velocity feed-forward)."""
    return Target(position_ned_m=position_ned_m, velocity_ned_m_s=(0.0, 0.0, 0.0), yaw_rad=yaw_rad)


@dataclass(frozen=True, slots=True)
class ControllerGains:
    """Cascade gains and limits (defaults give ~0.85 damping on the position loop)."""

    position_p_1_s: float = 1.2
    velocity_p_1_s: float = 3.5
    velocity_i_1_s2: float = 1.0
    integral_limit_m_s2: float = 3.0
    max_speed_xy_m_s: float = 20.0
    max_speed_up_m_s: float = 6.0
    max_speed_down_m_s: float = 4.0
    max_yaw_rate_rad_s: float = math.radians(90.0)
    yaw_p_1_s: float = 2.5
    min_thrust_fraction: float = 0.12  # of weight: rotors cannot pull down


def gains_for(params: VehicleParams) -> ControllerGains:
    """Default gains scaled to the vehicle's thrust lag (a slow rotor gets a slower loop,
    as an autopilot tuned for it would): same damping, bandwidth <= ~0.3 / lag."""
    base = ControllerGains()
    k = min(1.0, 0.3 / params.thrust_time_constant_s / base.velocity_p_1_s)
    return ControllerGains(
        position_p_1_s=base.position_p_1_s * k,
        velocity_p_1_s=base.velocity_p_1_s * k,
        velocity_i_1_s2=base.velocity_i_1_s2 * k * k,
    )


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class VehicleSim:
    """The simulated vehicle. Not thread-safe: the owning mock serialises access."""

    def __init__(
        self,
        params: VehicleParams,
        position_ned_m: tuple[float, float, float],
        airborne: bool,
        rng: random.Random,
        gains: ControllerGains | None = None,
        ground_down_m: float | None = None,
    ) -> None:
        self.params = params
        self.gains = gains or gains_for(params)
        self.max_tilt_deg = params.max_tilt_deg  # the owning mock sets it from its parameters
        self.controller: AccelController | None = None
        #: the autopilot controller runs at this period (its output held in between) [s]
        self.controller_period_s = 0.01
        self._ctl_elapsed_s = 0.0
        self._ctl_out: tuple[float, float, float] | None = None
        self.rng = rng
        self.ground_down_m = (
            ground_down_m if ground_down_m is not None else (0.0 if airborne else position_ned_m[2])
        )
        self.position_ned_m = list(position_ned_m)
        self.velocity_ned_m_s = [0.0, 0.0, 0.0]
        self.acceleration_ned_m_s2 = [0.0, 0.0, 0.0]
        weight_n = params.mass_kg * params.gravity_m_s2
        self.thrust_ned_n = [0.0, 0.0, -weight_n if airborne else 0.0]
        self.yaw_rad = 0.0
        self.yaw_rate_rad_s = 0.0
        self.roll_rad = 0.0
        self.pitch_rad = 0.0
        self.roll_rate_rad_s = 0.0
        self.pitch_rate_rad_s = 0.0
        self.integral_m_s2 = [0.0, 0.0, 0.0]
        self.estimate_offset_ned_m = [0.0, 0.0, 0.0]
        self.landed = not airborne and position_ned_m[2] >= self.ground_down_m - 1e-6
        # wind: constant + seeded gust process (first-order Gauss-Markov) + transient gust
        self.wind_base_ned_m_s = (0.0, 0.0, 0.0)
        self.gust_sigma_m_s = 0.0
        self.gust_tau_s = 2.0
        self.gust_ned_m_s = [0.0, 0.0, 0.0]
        self.transient_gust_ned_m_s = (0.0, 0.0, 0.0)
        # estimator wander: a seeded first-order bias on the estimated velocity (0: off)
        self.velocity_bias_sigma_m_s = 0.0
        self.velocity_bias_tau_s = 5.0
        self.velocity_bias_ned_m_s = [0.0, 0.0, 0.0]
        self.wander_rng: random.Random | None = None

    # --- estimator view (what the autopilot reports and controls on) ---
    def estimated_position_ned_m(self) -> tuple[float, float, float]:
        p, o = self.position_ned_m, self.estimate_offset_ned_m
        return (p[0] + o[0], p[1] + o[1], p[2] + o[2])

    def estimated_velocity_ned_m_s(self) -> tuple[float, float, float]:
        """Velocity as the autopilot's estimator reports it (true + wander bias) [m/s]."""
        v, b = self.velocity_ned_m_s, self.velocity_bias_ned_m_s
        return (v[0] + b[0], v[1] + b[1], v[2] + b[2])

    def wind_ned_m_s(self) -> tuple[float, float, float]:
        b, g, t = self.wind_base_ned_m_s, self.gust_ned_m_s, self.transient_gust_ned_m_s
        return (b[0] + g[0] + t[0], b[1] + g[1] + t[1], b[2] + g[2] + t[2])

    def thrust_n(self) -> float:
        t = self.thrust_ned_n
        return math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])

    # --- controller ---
    def _thrust_command(self, target: Target, dt_s: float) -> list[float]:
        g = self.gains
        prm = self.params
        p = self.estimated_position_ned_m()
        v = self.velocity_ned_m_s
        acc_cmd = [0.0, 0.0, 0.0]
        v_cmd: list[float | None] = [None, None, None]
        for i in range(3):
            ps = target.position_ned_m[i]
            vs = target.velocity_ned_m_s[i]
            if math.isfinite(ps):
                v_cmd[i] = g.position_p_1_s * (ps - p[i]) + (vs if math.isfinite(vs) else 0.0)
            elif math.isfinite(vs):
                v_cmd[i] = vs
        # speed limits on the commanded velocity
        vx, vy = v_cmd[0], v_cmd[1]
        if vx is not None and vy is not None:
            sp = math.hypot(vx, vy)
            if sp > g.max_speed_xy_m_s:
                k = g.max_speed_xy_m_s / sp
                v_cmd[0], v_cmd[1] = vx * k, vy * k
        vz = v_cmd[2]
        if vz is not None:
            v_cmd[2] = min(max(vz, -g.max_speed_up_m_s), g.max_speed_down_m_s)
        for i in range(3):
            af = target.acceleration_ned_m_s2[i]
            ff = af if math.isfinite(af) else 0.0
            vc = v_cmd[i]
            if vc is not None:
                err = vc - v[i]
                if not self.landed:
                    lim = g.integral_limit_m_s2
                    self.integral_m_s2[i] = min(
                        max(self.integral_m_s2[i] + g.velocity_i_1_s2 * err * dt_s, -lim), lim
                    )
                acc_cmd[i] = ff + g.velocity_p_1_s * err + self.integral_m_s2[i]
            else:
                acc_cmd[i] = ff + self.integral_m_s2[i]
        m = prm.mass_kg
        kd = prm.drag_kg_s
        t_cmd = [
            m * acc_cmd[0] + kd * v[0],
            m * acc_cmd[1] + kd * v[1],
            m * (acc_cmd[2] - prm.gravity_m_s2) + kd * v[2],
        ]
        return self._limit_thrust(t_cmd)

    def _limit_thrust(self, t_cmd: list[float]) -> list[float]:
        prm = self.params
        weight_n = prm.mass_kg * prm.gravity_m_s2
        t_up = min(max(-t_cmd[2], self.gains.min_thrust_fraction * weight_n), prm.max_thrust_n)
        max_xy = min(
            t_up * math.tan(math.radians(self.max_tilt_deg)),
            math.sqrt(max(prm.max_thrust_n**2 - t_up**2, 0.0)),
        )
        txy = math.hypot(t_cmd[0], t_cmd[1])
        k = max_xy / txy if txy > max_xy else 1.0
        return [t_cmd[0] * k, t_cmd[1] * k, -t_up]

    def _limit_thrust_magnitude(self, t_cmd: list[float]) -> list[float]:
        """What the rotors can give: upward, at least min_thrust_fraction of the weight
        and at most max_thrust_n in magnitude (tilt is the autopilot controller's job)."""
        prm = self.params
        weight_n = prm.mass_kg * prm.gravity_m_s2
        t_up = max(-t_cmd[2], self.gains.min_thrust_fraction * weight_n)
        t_up = min(t_up, prm.max_thrust_n)
        txy = math.hypot(t_cmd[0], t_cmd[1])
        max_xy = math.sqrt(max(prm.max_thrust_n**2 - t_up**2, 0.0))
        k = max_xy / txy if txy > max_xy else 1.0
        return [t_cmd[0] * k, t_cmd[1] * k, -t_up]

    def _update_yaw(self, target: Target, dt_s: float) -> None:
        g = self.gains
        if math.isfinite(target.yaw_rad):
            rate = g.yaw_p_1_s * _wrap_pi(target.yaw_rad - self.yaw_rad)
        elif math.isfinite(target.yaw_rate_rad_s):
            rate = target.yaw_rate_rad_s
        else:
            rate = 0.0
        rate = min(max(rate, -g.max_yaw_rate_rad_s), g.max_yaw_rate_rad_s)
        self.yaw_rate_rad_s = rate
        self.yaw_rad = _wrap_pi(self.yaw_rad + rate * dt_s)

    def _update_wind(self, dt_s: float) -> None:
        if self.gust_sigma_m_s <= 0.0:
            return
        a = math.exp(-dt_s / self.gust_tau_s)
        s = self.gust_sigma_m_s * math.sqrt(1.0 - a * a)
        for i in range(3):
            scale = 0.3 if i == 2 else 1.0  # vertical gusts are weaker
            self.gust_ned_m_s[i] = a * self.gust_ned_m_s[i] + scale * s * self.rng.gauss(0.0, 1.0)

    def _update_wander(self, dt_s: float) -> None:
        """First-order Gauss-Markov bias: decays with velocity_bias_tau_s, driven by seeded
        noise of std velocity_bias_sigma_m_s (none when 0: a set bias just decays)."""
        b = self.velocity_bias_ned_m_s
        noisy = self.velocity_bias_sigma_m_s > 0.0 and self.wander_rng is not None
        if not noisy and b[0] == 0.0 and b[1] == 0.0 and b[2] == 0.0:
            return
        a = math.exp(-dt_s / self.velocity_bias_tau_s)
        if not noisy:
            for i in range(3):
                b[i] *= a
            return
        rng = self.wander_rng
        assert rng is not None
        s = self.velocity_bias_sigma_m_s * math.sqrt(1.0 - a * a)
        for i in range(3):
            scale = 0.3 if i == 2 else 1.0
            b[i] = a * b[i] + scale * s * rng.gauss(0.0, 1.0)

    def step(self, dt_s: float, target: Target | None, motor_authority: float) -> None:
        """Advance by ``dt_s`` [s]. ``target`` None or ``motor_authority`` 0: motors off.

        motor_authority in [0, 1] scales the available thrust (spool-up after arming).
        """
        prm = self.params
        self._update_wind(dt_s)
        self._update_wander(dt_s)
        ctl = self.controller
        if target is None or motor_authority <= 0.0:
            t_cmd = [0.0, 0.0, 0.0]
            self.integral_m_s2 = [0.0, 0.0, 0.0]
            if ctl is not None:
                ctl.reset()
                self._ctl_out = None
        else:
            self._update_yaw(target, dt_s)
            if ctl is None:
                t_cmd = self._thrust_command(target, dt_s)
            else:
                if self.landed:
                    ctl.reset()  # on the ground the autopilot keeps its controllers relaxed
                    self._ctl_out = None
                self._ctl_elapsed_s += dt_s
                f = self._ctl_out
                if f is None or self._ctl_elapsed_s >= self.controller_period_s - 1e-9:
                    f = ctl.update(
                        self._ctl_elapsed_s,
                        target,
                        self.estimated_position_ned_m(),
                        self.estimated_velocity_ned_m_s(),
                    )
                    self._ctl_out = f
                    self._ctl_elapsed_s = 0.0
                t_cmd = self._limit_thrust_magnitude([prm.mass_kg * c for c in f])
            if motor_authority < 1.0:
                mag = math.sqrt(sum(c * c for c in t_cmd))
                cap = motor_authority * prm.max_thrust_n
                if mag > cap:
                    t_cmd = [c * cap / mag for c in t_cmd]
        alpha = 1.0 - math.exp(-dt_s / prm.thrust_time_constant_s)
        th = self.thrust_ned_n
        for i in range(3):
            th[i] += (t_cmd[i] - th[i]) * alpha
        wind = self.wind_ned_m_s()
        v = self.velocity_ned_m_s
        p = self.position_ned_m
        m = prm.mass_kg
        rx, ry, rz = v[0] - wind[0], v[1] - wind[1], v[2] - wind[2]
        kd = prm.drag_kg_s
        kq = prm.drag_quadratic_kg_m
        if kq > 0.0:
            kd = kd + kq * math.sqrt(rx * rx + ry * ry + rz * rz)
        acc = [
            (th[0] - kd * rx) / m,
            (th[1] - kd * ry) / m,
            prm.gravity_m_s2 + (th[2] - kd * rz) / m,
        ]
        weight_n = m * prm.gravity_m_s2
        on_ground = p[2] >= self.ground_down_m - 1e-6
        if on_ground and -th[2] <= weight_n:
            # resting on the ground: the ground carries the rest of the weight, friction holds
            self.landed = True
            p[2] = self.ground_down_m
            v[0] = v[1] = v[2] = 0.0
            self.acceleration_ned_m_s2 = [0.0, 0.0, 0.0]
            self.integral_m_s2 = [0.0, 0.0, 0.0]
        else:
            self.landed = False
            for i in range(3):
                v[i] += acc[i] * dt_s
                p[i] += v[i] * dt_s
            if p[2] > self.ground_down_m:  # touchdown
                p[2] = self.ground_down_m
                v[0] = v[1] = v[2] = 0.0
                self.landed = True
            self.acceleration_ned_m_s2 = acc
        self._update_attitude(dt_s)

    def _update_attitude(self, dt_s: float) -> None:
        th = self.thrust_ned_n
        mag = math.sqrt(th[0] * th[0] + th[1] * th[1] + th[2] * th[2])
        if mag < 1e-6:
            roll, pitch = 0.0, 0.0
        else:
            ax, ay, az = th[0] / mag, th[1] / mag, th[2] / mag
            c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
            fx = c * ax + s * ay  # thrust direction in the heading frame
            fy = -s * ax + c * ay
            pitch = math.atan2(-fx, -az)
            roll = math.atan2(fy, math.sqrt(fx * fx + az * az))
        self.roll_rate_rad_s = (roll - self.roll_rad) / dt_s
        self.pitch_rate_rad_s = (pitch - self.pitch_rad) / dt_s
        self.roll_rad, self.pitch_rad = roll, pitch

    def quaternion(self) -> tuple[float, float, float, float]:
        """Attitude quaternion (w, x, y, z), body FRD to NED, from roll/pitch/yaw (ZYX)."""
        cr, sr = math.cos(self.roll_rad / 2), math.sin(self.roll_rad / 2)
        cp, sp = math.cos(self.pitch_rad / 2), math.sin(self.pitch_rad / 2)
        cy, sy = math.cos(self.yaw_rad / 2), math.sin(self.yaw_rad / 2)
        return (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        )

    def ned_to_body(
        self, vec: tuple[float, float, float] | list[float]
    ) -> tuple[float, float, float]:
        """Rotate a NED vector into body FRD (ZYX Euler roll, pitch, yaw)."""
        cr, sr = math.cos(self.roll_rad), math.sin(self.roll_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        x, y, z = vec
        # R^T with R = Rz(yaw) Ry(pitch) Rx(roll)
        x1 = cy * x + sy * y
        y1 = -sy * x + cy * y
        z1 = z
        x2 = cp * x1 - sp * z1
        z2 = sp * x1 + cp * z1
        y3 = cr * y1 + sr * z2
        z3 = -sr * y1 + cr * z2
        return (x2, y3, z3)

    def body_to_ned(self, vec: tuple[float, float, float]) -> tuple[float, float, float]:
        """Rotate a body FRD vector into NED (full attitude)."""
        cr, sr = math.cos(self.roll_rad), math.sin(self.roll_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        x, y, z = vec
        y1 = cr * y - sr * z
        z1 = sr * y + cr * z
        x2 = cp * x + sp * z1
        z2 = -sp * x + cp * z1
        return (cy * x2 - sy * y1, sy * x2 + cy * y1, z2)

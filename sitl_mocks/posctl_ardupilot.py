"""ArduCopter's position controller (AC_PosControl) for the ArduPilot mock.

A port of what ArduCopter (master, Oct 2025) does with a GUIDED target, reading its
parameters by their real names from a ``Mapping[str, float]`` each step. The shaping
functions follow ``control.cpp`` as of ArduPilot commit 7ae56a38 (``KPv = 0.5 jerk /
accel``, ``accel_tc_max = 0.5 accel`` feeding ``shape_vel_accel_xy``); the later rewrite
(``k_v = jerk / accel`` with ``sqrt_controller_accel``) replays the recorded 10 m step
3.4 times worse (0.32 m RMS, 4.5 m/s peak against the recorded 3.74), so the recorded
SITL build had this one.

* Kinematic input shaping (``libraries/AP_Math/control.cpp``: ``sqrt_controller``,
  ``shape_accel(_xy)``, ``shape_vel_accel(_xy)``, ``shape_pos_vel_accel(_xy)``,
  ``update_pos_vel_accel(_xy)``, ``limit_accel_xy``, ``limit_accel_corner_xy``): a desired
  position/velocity/acceleration state moves toward the input target with the jerk limit
  PSC_JERK_XY / PSC_JERK_Z, the acceleration WPNAV_ACCEL / WPNAV_ACCEL_Z and the speeds
  WPNAV_SPEED / WPNAV_SPEED_UP / WPNAV_SPEED_DN, as
  ``libraries/AC_AttitudeControl/AC_PosControl.cpp`` ``input_pos_vel_accel_NE_cm``,
  ``input_vel_accel_NE_cm``, ``input_pos_NEU_cm`` and the U-axis versions do. GUIDED passes
  ``limit_output = false`` (``ArduCopter/mode_guided.cpp`` ``posvelaccel_control_run``),
  so the target's own acceleration is added on top of the shaped correction, jerk-limited.
  While the lean-angle limit saturates, the desired state stops running away (the
  ``_limit_vector`` logic of ``update_pos_vel_accel_xy``).
* ``update_NE_controller``: position P (PSC_POSXY_P, sqrt-limited by WPNAV_ACCEL),
  velocity PID (PSC_VELXY_P/_I/_D/_IMAX with the PSC_VELXY_FLTE / _FLTD input filters),
  plus the desired acceleration, limited to the lean angle ANGLE_MAX (PSC_ANGLE_MAX when
  set) with ``limit_accel_xy``.
* ``update_U_controller``: position P (PSC_POSZ_P), velocity P (PSC_VELZ_P, _I), plus the
  desired acceleration; the throttle loop (PSC_ACCZ_*) is taken as ideal.
* Attitude: the lean-angle target is shaped with the time constant ATC_INPUT_TC
  (``AC_AttitudeControl::input_shaping_angle``: sqrt controller of gain 1/ATC_INPUT_TC with
  ATC_ACCEL_R_MAX / ATC_ACCEL_P_MAX); the rate loop is taken as ideal. Angle boost
  (ATC_ANGLE_BOOST) keeps the vertical acceleration while tilted.

Frames: the mock works in local NED [m, m/s, m/s^2]; ArduPilot's NEU "up" is -down here.
The output is the specific thrust (thrust / mass) in NED [m/s^2], gravity included.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from sitl_mocks.physics import Target

__all__ = [
    "ARDUCOPTER_PARAM_NAMES",
    "ArduCopterPosControl",
    "inv_sqrt_controller",
    "shape_pos_vel_accel_xy",
    "shape_vel_accel_xy",
    "sqrt_controller",
    "stopping_point",
    "update_pos_vel_accel_xy",
]

#: the parameters this controller reads, by ArduCopter's names and in its units (cdeg,
#: cm/s, cm/s^2; jerk in m/s^3). Values and types come from the mock's parameter store
#: (``sitl_mocks/data/arducopter.tsv``, the dump of ArduCopter SITL 4.7.0-dev)
ARDUCOPTER_PARAM_NAMES: tuple[str, ...] = (
    "ANGLE_MAX",
    "PSC_ANGLE_MAX",
    "WPNAV_SPEED",
    "WPNAV_SPEED_UP",
    "WPNAV_SPEED_DN",
    "WPNAV_ACCEL",
    "WPNAV_ACCEL_Z",
    "PSC_JERK_XY",
    "PSC_JERK_Z",
    "PSC_POSXY_P",
    "PSC_VELXY_P",
    "PSC_VELXY_I",
    "PSC_VELXY_D",
    "PSC_VELXY_IMAX",
    "PSC_VELXY_FLTE",
    "PSC_VELXY_FLTD",
    "PSC_POSZ_P",
    "PSC_VELZ_P",
    "PSC_VELZ_I",
    "PSC_VELZ_IMAX",
    "PSC_VELZ_FLTE",
    "ATC_INPUT_TC",
    "ATC_ACCEL_R_MAX",
    "ATC_ACCEL_P_MAX",
)

G = 9.80665  # GRAVITY_MSS
CORNER_ACCELERATION_RATIO = 1.0 / math.sqrt(2.0)


# --------------------------------------------------------------------------- control.cpp
def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """``sqrt_controller`` (control.cpp): linear near zero, sqrt(2 a e) beyond."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error)
    else:
        linear_dist = second_ord_lim / (p * p)
        if error > linear_dist:
            rate = math.sqrt(2.0 * second_ord_lim * (error - linear_dist / 2.0))
        elif error < -linear_dist:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - linear_dist / 2.0))
        else:
            rate = error * p
    if dt > 0.0:
        lim = abs(error) / dt
        return min(max(rate, -lim), lim)
    return rate


def sqrt_controller_2d(
    ex: float, ey: float, p: float, second_ord_lim: float, dt: float
) -> tuple[float, float]:
    """Vector ``sqrt_controller``: shaped along the error's direction."""
    n = math.hypot(ex, ey)
    if n <= 0.0:
        return 0.0, 0.0
    k = sqrt_controller(n, p, second_ord_lim, dt) / n
    return ex * k, ey * k


def _limit_length(x: float, y: float, lim: float) -> tuple[float, float, bool]:
    n = math.hypot(x, y)
    if lim > 0.0 and n > lim:
        return x * lim / n, y * lim / n, True
    return x, y, False


def limit_accel_xy(
    vx: float, vy: float, ax: float, ay: float, accel_max: float
) -> tuple[float, float, bool]:
    """``limit_accel_xy``: limit |a| to accel_max, cross-track (to v) first."""
    if accel_max <= 0.0 or ax * ax + ay * ay <= accel_max * accel_max:
        return ax, ay, False
    vn = math.hypot(vx, vy)
    if vn == 0.0:
        ax, ay, _ = _limit_length(ax, ay, accel_max)
        return ax, ay, True
    ux, uy = vx / vn, vy / vn
    a_dir = ux * ax + uy * ay
    cx, cy = ax - ux * a_dir, ay - uy * a_dir
    cx, cy, limited = _limit_length(cx, cy, accel_max)
    if limited:
        a_dir = 0.0
    else:
        m = math.sqrt(max(accel_max * accel_max - (cx * cx + cy * cy), 0.0))
        a_dir = min(max(a_dir, -m), m)
    return cx + ux * a_dir, cy + uy * a_dir, True


def limit_accel_corner_xy(
    vx: float, vy: float, ax: float, ay: float, accel_max: float
) -> tuple[float, float]:
    """``limit_accel_corner_xy``: keep 1/sqrt(2) of accel_max for cross-track."""
    if accel_max <= 0.0:
        return ax, ay
    vn = math.hypot(vx, vy)
    if vn == 0.0:
        ax, ay, _ = _limit_length(ax, ay, accel_max)
        return ax, ay
    ux, uy = vx / vn, vy / vn
    a_dir = ux * ax + uy * ay
    cx, cy = ax - ux * a_dir, ay - uy * a_dir
    if a_dir * a_dir <= cx * cx + cy * cy:
        ax, ay, _ = _limit_length(ax, ay, accel_max)
        return ax, ay
    cx, cy, _ = _limit_length(cx, cy, CORNER_ACCELERATION_RATIO * accel_max)
    m = math.sqrt(max(accel_max * accel_max - (cx * cx + cy * cy), 0.0))
    a_dir = min(max(a_dir, -m), m)
    return cx + ux * a_dir, cy + uy * a_dir


def shape_accel(accel_desired: float, accel: float, jerk_max: float, dt: float) -> float:
    """``shape_accel``: move ``accel`` toward ``accel_desired`` at most jerk_max dt."""
    d = accel_desired - accel
    lim = jerk_max * dt
    return accel + min(max(d, -lim), lim)


def shape_vel_accel(
    vel_desired: float,
    accel_desired: float,
    vel: float,
    accel: float,
    accel_min: float,
    accel_max: float,
    jerk_max: float,
    dt: float,
    limit_total: bool,
) -> float:
    """``shape_vel_accel`` (1-D); returns the new ``accel``."""
    vel_error = vel_desired - vel
    kpa = jerk_max / accel_max if vel_error > 0.0 else jerk_max / -accel_min
    accel_target = sqrt_controller(vel_error, kpa, jerk_max, dt)
    accel_target = min(max(accel_target, accel_min), accel_max)
    accel_target += accel_desired
    if limit_total:
        accel_target = min(max(accel_target, accel_min), accel_max)
    return shape_accel(accel_target, accel, jerk_max, dt)


def shape_vel_accel_xy(
    vel_desired: tuple[float, float],
    accel_desired: tuple[float, float],
    vel: tuple[float, float],
    accel: tuple[float, float],
    accel_max: float,
    jerk_max: float,
    dt: float,
    limit_total: bool,
) -> tuple[float, float]:
    """``shape_vel_accel_xy``; returns the new ``accel``."""
    kpa = jerk_max / accel_max
    ex, ey = vel_desired[0] - vel[0], vel_desired[1] - vel[1]
    tx, ty = sqrt_controller_2d(ex, ey, kpa, jerk_max, dt)
    tx, ty = limit_accel_corner_xy(vel_desired[0], vel_desired[1], tx, ty, accel_max)
    tx += accel_desired[0]
    ty += accel_desired[1]
    if limit_total:
        tx, ty, _ = _limit_length(tx, ty, accel_max)
    dx, dy, _ = _limit_length(tx - accel[0], ty - accel[1], jerk_max * dt)
    return accel[0] + dx, accel[1] + dy


def shape_pos_vel_accel(
    pos_desired: float,
    vel_desired: float,
    accel_desired: float,
    pos: float,
    vel: float,
    accel: float,
    vel_min: float,
    vel_max: float,
    accel_min: float,
    accel_max: float,
    jerk_max: float,
    dt: float,
    limit_total: bool,
) -> float:
    """``shape_pos_vel_accel`` (1-D); returns the new ``accel``."""
    pos_error = pos_desired - pos
    if pos_error > 0.0:
        accel_tc_max = -0.5 * accel_min
        kpv = 0.5 * jerk_max / -accel_min
    else:
        accel_tc_max = 0.5 * accel_max
        kpv = 0.5 * jerk_max / accel_max
    vel_target = sqrt_controller(pos_error, kpv, accel_tc_max, dt)
    if vel_min < 0.0 or vel_max > 0.0:
        vel_target = min(max(vel_target, vel_min), vel_max)
    vel_target += vel_desired
    if limit_total and vel_max > vel_min:
        vel_target = min(max(vel_target, vel_min), vel_max)
    return shape_vel_accel(
        vel_target, accel_desired, vel, accel, accel_min, accel_max, jerk_max, dt, limit_total
    )


def shape_pos_vel_accel_xy(
    pos_desired: tuple[float, float],
    vel_desired: tuple[float, float],
    accel_desired: tuple[float, float],
    pos: tuple[float, float],
    vel: tuple[float, float],
    accel: tuple[float, float],
    vel_max: float,
    accel_max: float,
    jerk_max: float,
    dt: float,
    limit_total: bool,
) -> tuple[float, float]:
    """``shape_pos_vel_accel_xy``; returns the new ``accel``."""
    kpv = 0.5 * jerk_max / accel_max
    accel_tc_max = 0.5 * accel_max
    vx, vy = sqrt_controller_2d(
        pos_desired[0] - pos[0], pos_desired[1] - pos[1], kpv, accel_tc_max, dt
    )
    if vel_max > 0.0:
        vx, vy, _ = _limit_length(vx, vy, vel_max)
    vx += vel_desired[0]
    vy += vel_desired[1]
    if limit_total and vel_max > 0.0:
        vx, vy, _ = _limit_length(vx, vy, vel_max)
    return shape_vel_accel_xy(
        (vx, vy), accel_desired, vel, accel, accel_max, jerk_max, dt, limit_total
    )


def inv_sqrt_controller(output: float, p: float, d_max: float) -> float:
    """``inv_sqrt_controller`` (control.cpp): the error that gives ``output``."""
    if d_max > 0.0 and p == 0.0:
        return output * output / (2.0 * d_max)
    if d_max <= 0.0:
        return output / p if p != 0.0 else 0.0
    if abs(output) < d_max / p:
        return output / p
    stop = d_max / (p * p) * 0.5 + output * output / (2.0 * d_max)
    return stop if output > 0.0 else -stop


def stopping_point(
    pos: tuple[float, float, float], vel: tuple[float, float, float], params: Mapping[str, float]
) -> tuple[float, float, float]:
    """Where ArduCopter brakes to from ``pos`` [m] at ``vel`` [m/s] (NED)
    (``AC_PosControl::get_stopping_point_NE_cm`` / ``_U_cm``, ``stopping_distance``)."""
    speed = math.hypot(vel[0], vel[1])
    out = [pos[0], pos[1], pos[2]]
    if speed > 0.0:
        v = min(speed, params["WPNAV_SPEED"] * 0.01)
        d = inv_sqrt_controller(v, params["PSC_POSXY_P"], params["WPNAV_ACCEL"] * 0.01)
        out[0] += vel[0] / speed * d
        out[1] += vel[1] / speed * d
    up = -vel[2]
    dz = inv_sqrt_controller(up, params["PSC_POSZ_P"], params["WPNAV_ACCEL_Z"] * 0.01)
    out[2] -= dz
    return (out[0], out[1], out[2])


def update_pos_vel_accel_xy(
    pos: tuple[float, float],
    vel: tuple[float, float],
    accel: tuple[float, float],
    dt: float,
    limit: tuple[float, float],
    pos_error: tuple[float, float],
    vel_error: tuple[float, float],
) -> tuple[tuple[float, float], tuple[float, float]]:
    """``update_pos_vel_accel_xy`` (control.cpp): move (pos, vel) on by dt with accel,
    except along a non-zero ``limit`` where that would grow the error; returns (pos, vel)."""
    lx, ly = limit
    limited = not (lx == 0.0 and ly == 0.0)
    dpx = vel[0] * dt + accel[0] * 0.5 * dt * dt
    dpy = vel[1] * dt + accel[1] * 0.5 * dt * dt
    if limited and dpx * lx + dpy * ly > 0.0 and pos_error[0] * lx + pos_error[1] * ly > 0.0:
        dpx = dpy = 0.0
    # update_vel_accel_xy
    dvx, dvy = accel[0] * dt, accel[1] * dt
    if (
        limited
        and not (dvx == 0.0 and dvy == 0.0)
        and dvx * lx + dvy * ly > 0.0
        and vel_error[0] * lx + vel_error[1] * ly > 0.0
        and not vel[0] * lx + vel[1] * ly < 0.0
    ):
        dvx = dvy = 0.0
    return (pos[0] + dpx, pos[1] + dpy), (vel[0] + dvx, vel[1] + dvy)


def _alpha(hz: float, dt: float) -> float:
    """AC_PID's first-order filter coefficient for a cut-off of ``hz`` (0: no filter)."""
    if hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * hz)
    return dt / (dt + rc)


# --------------------------------------------------------------------------- controller
class ArduCopterPosControl:
    """AC_PosControl + a first-order attitude response; parameters read every step.

    ``update`` takes the GUIDED (or other mode's) target as a :class:`Target` whose NaN
    components are not controlled, the estimated position/velocity (NED) and returns the
    specific thrust (NED, m/s^2, gravity included) the motors should produce.
    """

    def __init__(self, params: Mapping[str, float]) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Forget all state; the next ``update`` initialises from the vehicle state
        (``init_NE_controller`` / ``init_U_controller``)."""
        self._init = False
        self.pos_des = [0.0, 0.0, 0.0]  # desired (shaped) state, NED
        self.vel_des = [0.0, 0.0, 0.0]
        self.acc_des = [0.0, 0.0, 0.0]
        self.limit_xy = (0.0, 0.0)  # _limit_vector.xy
        self.limit_z = 0.0
        self.pos_err_xy = (0.0, 0.0)  # _p_pos_ne.get_error()
        self.pos_err_z = 0.0
        self.vel_err_f = [0.0, 0.0, 0.0]  # filtered velocity errors (PID _error)
        self.deriv = [0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0]
        self.lean = [0.0, 0.0]  # attitude target as horizontal accel g tan(lean) [m/s^2]
        self.lean_rate = [0.0, 0.0]
        self.mode_xy = ""  # "pos", "vel" or "" (not controlled)
        self.mode_z = ""
        self.last_accel_target = (0.0, 0.0, 0.0)

    def _init_from(self, pos: tuple[float, float, float], vel: tuple[float, float, float]) -> None:
        self.pos_des = list(pos)
        self.vel_des = list(vel)
        self.acc_des = [0.0, 0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0]
        self.vel_err_f = [0.0, 0.0, 0.0]
        self.deriv = [0.0, 0.0]
        self._init = True

    def update(
        self,
        dt: float,
        target: Target,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        prm = self.params
        if not self._init:
            self._init_from(pos, vel)
        # limits as ModeGuided::init sets them (set_max_speed_accel_NE/U, correction ones)
        speed_xy = prm["WPNAV_SPEED"] * 0.01
        accel_xy = prm["WPNAV_ACCEL"] * 0.01
        jerk_xy = prm["PSC_JERK_XY"]
        speed_up = prm["WPNAV_SPEED_UP"] * 0.01
        speed_dn = abs(prm["WPNAV_SPEED_DN"]) * 0.01
        accel_z = prm["WPNAV_ACCEL_Z"] * 0.01
        jerk_z = prm["PSC_JERK_Z"]
        tp, tv, ta = target.position_ned_m, target.velocity_ned_m_s, target.acceleration_ned_m_s2
        has_p_xy = math.isfinite(tp[0]) and math.isfinite(tp[1])
        has_v_xy = math.isfinite(tv[0]) and math.isfinite(tv[1])
        has_p_z = math.isfinite(tp[2])
        has_v_z = math.isfinite(tv[2])
        vxy_in = (tv[0], tv[1]) if has_v_xy else (0.0, 0.0)
        axy_in = (ta[0], ta[1]) if math.isfinite(ta[0]) and math.isfinite(ta[1]) else (0.0, 0.0)
        vz_in = tv[2] if has_v_z else 0.0
        az_in = ta[2] if math.isfinite(ta[2]) else 0.0

        # ---- NE input shaping (input_pos_vel_accel_NE_cm / input_vel_accel_NE_cm)
        mode_xy = "pos" if has_p_xy else ("vel" if has_v_xy else "")
        if mode_xy != self.mode_xy:
            if mode_xy == "":
                self.pos_des[0], self.pos_des[1] = pos[0], pos[1]
            self.mode_xy = mode_xy
        pd, vd, ad = self.pos_des, self.vel_des, self.acc_des
        if mode_xy:
            self._update_pos_vel_accel_xy(dt)
            if mode_xy == "pos":
                ax, ay = shape_pos_vel_accel_xy(
                    (tp[0], tp[1]), vxy_in, axy_in, (pd[0], pd[1]), (vd[0], vd[1]),
                    (ad[0], ad[1]), speed_xy, accel_xy, jerk_xy, dt, False,
                )  # fmt: skip
            else:
                ax, ay = shape_vel_accel_xy(
                    vxy_in, axy_in, (vd[0], vd[1]), (ad[0], ad[1]), accel_xy, jerk_xy, dt, False
                )
            ad[0], ad[1] = ax, ay
        # ---- U input shaping (input_pos_vel_accel_U_cm / input_vel_accel_U_cm), up = -z
        mode_z = "pos" if has_p_z else ("vel" if has_v_z else "")
        if mode_z != self.mode_z:
            if mode_z == "":
                self.pos_des[2] = pos[2]
            self.mode_z = mode_z
        if mode_z:
            self._update_pos_vel_accel_z(dt)
            vel_min, vel_max = -speed_dn, speed_up  # up positive
            if mode_z == "pos":
                a_up = shape_pos_vel_accel(
                    -tp[2], -vz_in, -az_in, -pd[2], -vd[2], -ad[2], vel_min, vel_max,
                    -min(max(accel_z, 0.0), 7.5), accel_z, jerk_z, dt, False,
                )  # fmt: skip
            else:
                a_up = shape_vel_accel(
                    -vz_in, -az_in, -vd[2], -ad[2], -min(max(accel_z, 0.0), 7.5), accel_z,
                    jerk_z, dt, False,
                )  # fmt: skip
            ad[2] = -a_up

        # ---- update_NE_controller
        if mode_xy:
            kp = prm["PSC_POSXY_P"]
            ex, ey = pd[0] - pos[0], pd[1] - pos[1]
            self.pos_err_xy = (ex, ey)
            cx, cy = sqrt_controller_2d(ex, ey, kp, accel_xy, dt)
            vtx, vty = cx + vd[0], cy + vd[1]
            a_e = _alpha(prm["PSC_VELXY_FLTE"], dt)
            a_d = _alpha(prm["PSC_VELXY_FLTD"], dt)
            err_last = (self.vel_err_f[0], self.vel_err_f[1])
            ef = self.vel_err_f
            ef[0] += ((vtx - vel[0]) - ef[0]) * a_e
            ef[1] += ((vty - vel[1]) - ef[1]) * a_e
            for i in range(2):
                d = (ef[i] - err_last[i]) / dt
                self.deriv[i] += (d - self.deriv[i]) * a_d
            # AC_PID_2D::update_i: no integration toward a saturated limit
            dix, diy = ef[0] * prm["PSC_VELXY_I"] * dt, ef[1] * prm["PSC_VELXY_I"] * dt
            lx, ly = self.limit_xy
            if not (lx == 0.0 and ly == 0.0) and dix * lx + diy * ly > 0.0:
                dix = diy = 0.0
            ix, iy, _ = _limit_length(
                self.integ[0] + dix, self.integ[1] + diy, prm["PSC_VELXY_IMAX"] * 0.01
            )
            self.integ[0], self.integ[1] = ix, iy
            kpv, kdv = prm["PSC_VELXY_P"], prm["PSC_VELXY_D"]
            atx = ef[0] * kpv + ix + self.deriv[0] * kdv + ad[0]
            aty = ef[1] * kpv + iy + self.deriv[1] * kdv + ad[1]
            angle_cd = prm["PSC_ANGLE_MAX"] * 100.0
            if angle_cd <= 0.0:
                angle_cd = prm["ANGLE_MAX"]
            angle_cd = min(max(angle_cd, 1000.0), 8000.0)
            accel_max = G * math.tan(math.radians(angle_cd * 0.01))
            lim_vec = (atx, aty)
            atx, aty, limited = limit_accel_xy(vd[0], vd[1], atx, aty, accel_max)
            self.limit_xy = lim_vec if limited else (0.0, 0.0)
        else:
            # no horizontal position or velocity: an acceleration alone is a lean-angle
            # command (the mock's GUIDED angle sub-mode of SET_ATTITUDE_TARGET, which real
            # ArduCopter hands to attitude_control->input_quaternion, no NE controller),
            # within the lean angle limit; none: level
            angle_cd = prm["PSC_ANGLE_MAX"] * 100.0
            if angle_cd <= 0.0:
                angle_cd = prm["ANGLE_MAX"]
            angle_cd = min(max(angle_cd, 1000.0), 8000.0)
            accel_max = G * math.tan(math.radians(angle_cd * 0.01))
            atx, aty, _ = _limit_length(axy_in[0], axy_in[1], accel_max)
            self.limit_xy = (0.0, 0.0)
            self.integ[0] = self.integ[1] = 0.0
        # ---- update_U_controller (throttle loop ideal)
        if mode_z:
            ez_up = -(pd[2] - pos[2])
            self.pos_err_z = -ez_up
            c_up = sqrt_controller(ez_up, prm["PSC_POSZ_P"], accel_z, dt)
            c_up = min(max(c_up, -speed_dn), speed_up)
            vt_up = c_up - vd[2]
            a_e = _alpha(prm["PSC_VELZ_FLTE"], dt)
            self.vel_err_f[2] += ((vt_up - (-vel[2])) - self.vel_err_f[2]) * a_e
            self.integ[2] += self.vel_err_f[2] * prm["PSC_VELZ_I"] * dt
            imax = prm["PSC_VELZ_IMAX"] * 0.01
            self.integ[2] = min(max(self.integ[2], -imax), imax)
            at_up = self.vel_err_f[2] * prm["PSC_VELZ_P"] + self.integ[2] - ad[2]
        else:
            at_up = 0.0
        self.last_accel_target = (atx, aty, -at_up)

        # ---- attitude: input_shaping_angle toward the lean target, time constant ATC_INPUT_TC
        tc = max(prm["ATC_INPUT_TC"], 0.01)
        ang_acc_max = math.radians(min(prm["ATC_ACCEL_R_MAX"], prm["ATC_ACCEL_P_MAX"]) * 0.01)
        for i, a_cmd in enumerate((atx, aty)):
            ang_t = math.atan(a_cmd / G)
            ang = math.atan(self.lean[i] / G)
            rate_des = sqrt_controller(ang_t - ang, 1.0 / tc, ang_acc_max, dt)
            if ang_acc_max > 0.0:
                step = ang_acc_max * dt
                rate_des = min(max(rate_des, self.lean_rate[i] - step), self.lean_rate[i] + step)
            self.lean_rate[i] = rate_des
            self.lean[i] = G * math.tan(ang + rate_des * dt)
        # thrust along the lean angle, its magnitude from the U controller (angle boost:
        # the vertical part is what the throttle loop asks for)
        up = max(G + at_up, 0.0)
        k = up / G
        return (self.lean[0] * k, self.lean[1] * k, -up)

    def _update_pos_vel_accel_xy(self, dt: float) -> None:
        pd, vd, ad = self.pos_des, self.vel_des, self.acc_des
        (pd[0], pd[1]), (vd[0], vd[1]) = update_pos_vel_accel_xy(
            (pd[0], pd[1]), (vd[0], vd[1]), (ad[0], ad[1]), dt, self.limit_xy,
            self.pos_err_xy, (self.vel_err_f[0], self.vel_err_f[1]),
        )  # fmt: skip

    def _update_pos_vel_accel_z(self, dt: float) -> None:
        pd, vd, ad = self.pos_des, self.vel_des, self.acc_des
        pd[2] += vd[2] * dt + ad[2] * 0.5 * dt * dt
        vd[2] += ad[2] * dt

"""PX4's multicopter position controller (mc_pos_control) for the PX4 mock.

A port of ``src/modules/mc_pos_control/PositionControl/PositionControl.cpp`` (PX4 main,
Feb 2025) as ``MulticopterPositionControl.cpp`` runs it for an offboard
trajectory_setpoint, reading its parameters by their real names from a
``Mapping[str, float]`` each step. Offboard setpoints reach it **unsmoothed** (no flight
task, so MPC_ACC_* and MPC_JERK_* do not apply; the recorded step saturates at the tilt
limit):

* ``_positionControl``: ``vel_sp = MPC_XY_P / MPC_Z_P * (pos_sp - pos) + vel_ff``; the
  horizontal part limited to MPC_XY_VEL_MAX with ``ControlMath::constrainXY`` (the
  position correction has priority over the feed-forward), the vertical one to
  MPC_Z_VEL_MAX_UP / MPC_Z_VEL_MAX_DN.
* ``_velocityControl``: PID with MPC_XY_VEL_P_ACC/_I_ACC/_D_ACC and MPC_Z_VEL_*_ACC, the
  D term on the velocity derivative (low-passed at MPC_VELD_LP), plus the acceleration
  feed-forward; vertical integral bounded to +-g; thrust saturation with vertical priority
  and MPC_THR_XY_MARG; tracking anti-windup horizontally (gain 2 / MPC_XY_VEL_P_ACC).
* ``_accelerationControl``: body z from the acceleration (decoupled vertical when
  MPC_ACC_DECOUPLE = 1), tilt limited to MPC_TILTMAX_AIR (``ControlMath::limitTilt``),
  collective thrust from the hover thrust (the estimator's MPC_USE_HTE value: taken as the
  true hover thrust of the simulated airframe), at least MPC_THR_MIN, at most MPC_THR_MAX.

Below the position controller (attitude loop, estimator) the mock does not port PX4 but
models what the recordings show: the attitude controller's rate setpoint is MC_ROLL_P
(MC_PITCH_P) times the thrust-direction error, limited to MC_ROLLRATE_MAX; the rate loop
follows it first-order with :data:`RATE_LOOP_TAU_S`, and the whole response can be made
late by :data:`RESPONSE_DELAY_S` (estimator and sensor pipeline). Both constants are
identified from the conformance recordings (see ``sitl_mocks/README.md``).

Frames: local NED [m, m/s, m/s^2]. The output is the specific thrust (thrust / mass) in
NED [m/s^2], gravity included.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Mapping

from sitl_mocks.physics import Target

__all__ = ["PX4_PARAM_NAMES", "RESPONSE_DELAY_S", "Px4PosControl", "constrain_xy"]

#: the parameters this controller reads (and MPC_ACC_*, MPC_JERK_*, which only PX4's flight
#: tasks read, for planners), by PX4's names and in its units. Values and types come from
#: the mock's parameter store (``sitl_mocks/data/px4.tsv``, the dump of PX4 SIH quadx)
PX4_PARAM_NAMES: tuple[str, ...] = (
    "MPC_XY_P",
    "MPC_Z_P",
    "MPC_XY_VEL_P_ACC",
    "MPC_XY_VEL_I_ACC",
    "MPC_XY_VEL_D_ACC",
    "MPC_Z_VEL_P_ACC",
    "MPC_Z_VEL_I_ACC",
    "MPC_Z_VEL_D_ACC",
    "MPC_XY_VEL_MAX",
    "MPC_Z_VEL_MAX_UP",
    "MPC_Z_VEL_MAX_DN",
    "MPC_TILTMAX_AIR",
    "MPC_THR_MIN",
    "MPC_THR_MAX",
    "MPC_THR_HOVER",
    "MPC_THR_XY_MARG",
    "MPC_ACC_DECOUPLE",
    "MPC_VELD_LP",
    "MPC_ACC_HOR",
    "MPC_ACC_HOR_MAX",
    "MPC_ACC_UP_MAX",
    "MPC_ACC_DOWN_MAX",
    "MPC_JERK_AUTO",
    "MPC_JERK_MAX",
    "MC_ROLL_P",
    "MC_PITCH_P",
    "MC_ROLLRATE_MAX",
    "MC_PITCHRATE_MAX",
)

G = 9.80665  # CONSTANTS_ONE_G
#: pure delay of the vehicle's answer to the position controller [s] (see module doc)
RESPONSE_DELAY_S = 0.0
#: time constant of the rate loop's answer to the rate setpoint [s] (see module doc):
#: identified from the recordings (peak tilt 47.1 / 46.5 deg on the step / aggressive
#: quintic against the real 48.1 / 46.4; 0 gives 44.2 / 44.8)
RATE_LOOP_TAU_S = 0.09


def constrain_xy(
    v0: tuple[float, float], v1: tuple[float, float], vmax: float
) -> tuple[float, float]:
    """``ControlMath::constrainXY``: v0 + v1 limited to vmax, v0 with priority."""
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    if math.hypot(sx, sy) <= vmax:
        return sx, sy
    n0 = math.hypot(v0[0], v0[1])
    if n0 >= vmax:
        return v0[0] / n0 * vmax, v0[1] / n0 * vmax
    if math.hypot(v1[0] - v0[0], v1[1] - v0[1]) < 0.001:
        return v0[0] / n0 * vmax, v0[1] / n0 * vmax
    n1 = math.hypot(v1[0], v1[1])
    if n0 < 0.001:
        return v1[0] / n1 * vmax, v1[1] / n1 * vmax
    ux, uy = v1[0] / n1, v1[1] / n1
    m = ux * v0[0] + uy * v0[1]
    c = v0[0] ** 2 + v0[1] ** 2 - vmax * vmax
    s = -m + math.sqrt(max(m * m - c, 0.0))
    return v0[0] + ux * s, v0[1] + uy * s


def _limit_tilt(bx: float, by: float, bz: float, max_tilt: float) -> tuple[float, float, float]:
    """``ControlMath::limitTilt``: the unit body z axis (NED, pointing down through the
    belly when level) at most ``max_tilt`` [rad] from (0, 0, 1)."""
    dot = min(max(bz, -1.0), 1.0)
    angle = math.acos(dot)
    if angle <= max_tilt:
        return bx, by, bz
    h = math.hypot(bx, by)
    if h < 1e-9:
        return 0.0, 0.0, 1.0
    s = math.sin(max_tilt)
    return bx / h * s, by / h * s, math.cos(max_tilt)


class Px4PosControl:
    """PX4 PositionControl + first-order attitude response and a pure delay."""

    def __init__(self, params: Mapping[str, float], hover_thrust: float) -> None:
        self.params = params
        self.hover_true = hover_thrust  # fraction of full thrust that holds the weight
        self.reset()

    def reset(self) -> None:
        self.vel_int = [0.0, 0.0, 0.0]
        self.vel_dot = [0.0, 0.0, 0.0]
        self._vel_prev: tuple[float, float, float] | None = None
        # attitude: the achieved thrust direction (unit, NED; level: (0, 0, -1))
        self.body = [0.0, 0.0, -1.0]
        self.body_rate = [0.0, 0.0, 0.0]
        self._queue: collections.deque[tuple[float, float, float, float]] = collections.deque()
        self.last_thr_sp = (0.0, 0.0, -0.5)

    def update(
        self,
        dt: float,
        target: Target,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        prm = self.params
        # velocity derivative (MulticopterPositionControl: low-passed at MPC_VELD_LP)
        if self._vel_prev is not None:
            fc = prm["MPC_VELD_LP"]
            a = dt / (dt + 1.0 / (2.0 * math.pi * fc)) if fc > 0.0 else 1.0
            for i in range(3):
                d = (vel[i] - self._vel_prev[i]) / dt
                self.vel_dot[i] += (d - self.vel_dot[i]) * a
        self._vel_prev = vel
        thr = self._position_velocity_control(dt, target, pos, vel)
        return self._vehicle_response(dt, thr)

    # --------------------------------------------------------------- PositionControl
    def _position_velocity_control(
        self,
        dt: float,
        target: Target,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        prm = self.params
        tp, tv, ta = target.position_ned_m, target.velocity_ned_m_s, target.acceleration_ned_m_s2
        gains_p = (prm["MPC_XY_P"], prm["MPC_XY_P"], prm["MPC_Z_P"])
        # _positionControl
        vel_sp = [tv[0], tv[1], tv[2]]
        vel_sp_pos = [0.0, 0.0, 0.0]
        for i in range(3):
            if math.isfinite(tp[i]):
                vel_sp_pos[i] = (tp[i] - pos[i]) * gains_p[i]
                vel_sp[i] = vel_sp_pos[i] + (vel_sp[i] if math.isfinite(vel_sp[i]) else 0.0)
        ctl = [math.isfinite(v) for v in vel_sp]
        if ctl[0] and ctl[1]:
            ff = (vel_sp[0] - vel_sp_pos[0], vel_sp[1] - vel_sp_pos[1])
            vel_sp[0], vel_sp[1] = constrain_xy(
                (vel_sp_pos[0], vel_sp_pos[1]), ff, prm["MPC_XY_VEL_MAX"]
            )
        if ctl[2]:
            vel_sp[2] = min(max(vel_sp[2], -prm["MPC_Z_VEL_MAX_UP"]), prm["MPC_Z_VEL_MAX_DN"])
        # _velocityControl
        self.vel_int[2] = min(max(self.vel_int[2], -G), G)
        kp = (prm["MPC_XY_VEL_P_ACC"], prm["MPC_XY_VEL_P_ACC"], prm["MPC_Z_VEL_P_ACC"])
        ki = (prm["MPC_XY_VEL_I_ACC"], prm["MPC_XY_VEL_I_ACC"], prm["MPC_Z_VEL_I_ACC"])
        kd = (prm["MPC_XY_VEL_D_ACC"], prm["MPC_XY_VEL_D_ACC"], prm["MPC_Z_VEL_D_ACC"])
        vel_err = [0.0, 0.0, 0.0]
        acc_sp = [ta[i] if math.isfinite(ta[i]) else 0.0 for i in range(3)]
        for i in range(3):
            if ctl[i]:
                vel_err[i] = vel_sp[i] - vel[i]
                acc_sp[i] += vel_err[i] * kp[i] + self.vel_int[i] - self.vel_dot[i] * kd[i]
        hover = min(max(self.hover_true, 0.05), 0.95)
        lim_thr_min = prm["MPC_THR_MIN"]
        lim_thr_max = prm["MPC_THR_MAX"]
        # _accelerationControl (body_z: the body z axis in NED; thrust is along -body_z)
        z_specific_force = -G
        if prm["MPC_ACC_DECOUPLE"] < 0.5:
            z_specific_force += acc_sp[2]
        bx, by, bz = -acc_sp[0], -acc_sp[1], -z_specific_force
        n = math.sqrt(bx * bx + by * by + bz * bz)
        bx, by, bz = bx / n, by / n, bz / n
        bx, by, bz = _limit_tilt(bx, by, bz, math.radians(prm["MPC_TILTMAX_AIR"]))
        thrust_ned_z = acc_sp[2] * (hover / G) - hover
        collective = min(thrust_ned_z / bz, -lim_thr_min)  # negative: upward
        thr = [bx * collective, by * collective, bz * collective]  # normalised, NED
        # anti-windup vertical
        if (thr[2] >= -lim_thr_min and vel_err[2] >= 0.0) or (
            thr[2] <= -lim_thr_max and vel_err[2] <= 0.0
        ):
            vel_err[2] = 0.0
        # vertical priority with a horizontal margin
        txy = math.hypot(thr[0], thr[1])
        alloc_h = min(txy, prm["MPC_THR_XY_MARG"])
        tz_max_sq = lim_thr_max * lim_thr_max - alloc_h * alloc_h
        thr[2] = max(thr[2], -math.sqrt(max(tz_max_sq, 0.0)))
        txy_max_sq = lim_thr_max * lim_thr_max - thr[2] * thr[2]
        txy_max = math.sqrt(txy_max_sq) if txy_max_sq > 0.0 else 0.0
        if txy > txy_max:
            thr[0], thr[1] = thr[0] / txy * txy_max, thr[1] / txy * txy_max
        # tracking anti-windup horizontally
        pxy = (thr[0] * G / hover, thr[1] * G / hover)
        arw = 2.0 / kp[0] if kp[0] > 0.0 else 0.0
        if acc_sp[0] ** 2 + acc_sp[1] ** 2 > pxy[0] ** 2 + pxy[1] ** 2:
            lim_xy = pxy
        else:
            lim_xy = (acc_sp[0], acc_sp[1])
        vel_err[0] -= arw * (acc_sp[0] - lim_xy[0])
        vel_err[1] -= arw * (acc_sp[1] - lim_xy[1])
        for i in range(3):
            if ctl[i]:
                self.vel_int[i] += vel_err[i] * ki[i] * dt
        self.last_thr_sp = (thr[0], thr[1], thr[2])
        return self.last_thr_sp

    # --------------------------------------------------------------- below it (modelled)
    def _vehicle_response(
        self, dt: float, thr: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        prm = self.params
        mag = math.sqrt(thr[0] ** 2 + thr[1] ** 2 + thr[2] ** 2)
        # pure delay
        self._queue.append((thr[0], thr[1], thr[2], mag))
        n_delay = max(0, round(RESPONSE_DELAY_S / dt))
        while len(self._queue) > n_delay + 1:
            self._queue.popleft()
        tx, ty, tz, mag = self._queue[0]
        if mag <= 1e-9:
            return (0.0, 0.0, 0.0)
        # attitude: the thrust direction toward the setpoint's, first order 1 / MC_ROLL_P
        want = (tx / mag, ty / mag, tz / mag)
        k_att = max(min(prm["MC_ROLL_P"], prm["MC_PITCH_P"]), 0.1)
        rate_max = math.radians(max(min(prm["MC_ROLLRATE_MAX"], prm["MC_PITCHRATE_MAX"]), 1.0))
        b = self.body
        err = [want[i] - b[i] for i in range(3)]
        # rate setpoint P * error (small angles: |d body / dt| ~ angular rate), rate-limited
        w_cmd = [k_att * e for e in err]
        wn = math.sqrt(sum(c * c for c in w_cmd))
        if wn > rate_max:
            w_cmd = [c * rate_max / wn for c in w_cmd]
        # the rate loop follows first-order (RATE_LOOP_TAU_S)
        a = 1.0 if RATE_LOOP_TAU_S <= 0.0 else min(1.0, dt / RATE_LOOP_TAU_S)
        w = self.body_rate
        for i in range(3):
            w[i] += (w_cmd[i] - w[i]) * a
            b[i] += w[i] * dt
        nb = math.sqrt(sum(c * c for c in b))
        for i in range(3):
            b[i] /= nb
        f = mag * G / max(self.hover_true, 1e-3)  # normalised thrust -> specific force
        return (b[0] * f, b[1] * f, b[2] * f)

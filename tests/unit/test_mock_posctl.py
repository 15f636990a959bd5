"""The ported position controllers of the mocks (sitl_mocks.posctl_ardupilot, posctl_px4).

The first cases are ArduPilot's and PX4's own unit-test vectors
(``libraries/AP_Math/tests/test_sqrt_controller.cpp``, ``test_control.cpp``); the rest check
the limits the controllers promise at every step. Frames: NED, SI units.
"""

from __future__ import annotations

import math

import pytest

from sitl_mocks.params import ParamStore, ParamView, cached_table
from sitl_mocks.physics import NAN, Target
from sitl_mocks.posctl_ardupilot import (
    ArduCopterPosControl,
    inv_sqrt_controller,
    shape_pos_vel_accel_xy,
    sqrt_controller,
    stopping_point,
    update_pos_vel_accel_xy,
)
from sitl_mocks.posctl_px4 import Px4PosControl, constrain_xy

DT = 0.01


def _params(table: str, **values: float) -> ParamView:
    """The mock's own parameter store (real names, defaults and types), with ``values`` set."""
    store = ParamStore(cached_table(table))
    store.update(values)
    return store.view()


def _copter(**values: float) -> ParamView:
    return _params("arducopter.tsv", **values)


def _px4(**values: float) -> ParamView:
    return _params("px4.tsv", **values)


@pytest.mark.parametrize(
    ("error", "p", "second_ord_lim", "dt", "expected"),
    [(5, 0.1, 1, 0.2, 0.5), (-5, 0.1, 1, 0.2, -0.5), (5, 0.2, 1, 0.2, 1), (0, 0.1, 1, 0.2, 0)],
)
def test_sqrt_controller_vectors_of_ardupilot(
    error: float, p: float, second_ord_lim: float, dt: float, expected: float
) -> None:
    out = sqrt_controller(error, p, second_ord_lim, dt)
    assert out == pytest.approx(expected)
    assert inv_sqrt_controller(out, p, second_ord_lim) == pytest.approx(error)


def test_sqrt_controller_is_sqrt_beyond_the_linear_region() -> None:
    # p = 1, limit 2.5: linear up to 2.5 m, then sqrt(2 a (e - linear / 2))
    assert sqrt_controller(1.0, 1.0, 2.5, 0.0) == pytest.approx(1.0)
    assert sqrt_controller(10.0, 1.0, 2.5, 0.0) == pytest.approx(math.sqrt(5.0 * (10.0 - 1.25)))
    assert sqrt_controller(0.001, 1.0, 2.5, 0.01) == pytest.approx(0.001)  # <= error / dt


START_P, START_V, START_A = (17.0, 0.0), (20.0, 0.0), 1.0


@pytest.mark.parametrize(
    ("vel0", "accel", "limit", "err", "moves_pos", "moves_vel"),
    [
        (20.0, 1.0, (0.0, 0.0), (0.0, 0.0), True, True),  # 1: unlimited
        (20.0, 1.0, (1.0, 0.0), (-1.0, 0.0), True, True),  # 9: error opposite the limit
        (20.0, 1.0, (1.0, 0.0), (1.0, 0.0), False, False),  # 13: limited both
        (20.0, -1.0, (1.0, 0.0), (1.0, 0.0), False, True),  # 14: vel decreases, pos held
        (20.0, -1.0, (-1.0, 0.0), (-1.0, 0.0), True, True),  # 16: vel reducing
        (-20.0, 1.0, (1.0, 0.0), (1.0, 0.0), True, True),  # 17: vel reducing toward zero
    ],
)
def test_update_pos_vel_accel_xy_vectors_of_ardupilot(
    vel0: float,
    accel: float,
    limit: tuple[float, float],
    err: tuple[float, float],
    moves_pos: bool,
    moves_vel: bool,
) -> None:
    (px, py), (vx, vy) = update_pos_vel_accel_xy(
        START_P, (vel0, 0.0), (accel, 0.0), DT, limit, err, err
    )
    want_p = START_P[0] + (vel0 * DT + 0.5 * accel * DT * DT if moves_pos else 0.0)
    want_v = vel0 + (accel * DT if moves_vel else 0.0)
    assert (px, py, vx, vy) == pytest.approx((want_p, 0.0, want_v, 0.0))


def test_shaped_step_respects_wpnav_accel_and_psc_jerk_at_every_step() -> None:
    """The desired path of a 10 m position step (GUIDED, limit_output false, no
    feed-forward): |a| <= WPNAV_ACCEL and |da/dt| <= PSC_JERK_XY at every 2.5 ms step
    (ArduCopter's loop), ending at the target at rest."""
    prm = _copter()
    a_max, j_max = prm["WPNAV_ACCEL"] * 0.01, prm["PSC_JERK_XY"]
    dt = 0.0025
    p, v, a = (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)
    peak_a = peak_v = 0.0
    for _ in range(round(12.0 / dt)):
        p, v = update_pos_vel_accel_xy(p, v, a, dt, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        a_new = shape_pos_vel_accel_xy(
            (10.0, 0.0), (0.0, 0.0), (0.0, 0.0), p, v, a, 10.0, a_max, j_max, dt, False
        )
        assert math.hypot(a_new[0] - a[0], a_new[1] - a[1]) <= j_max * dt * (1 + 1e-9)
        a = a_new
        assert math.hypot(*a) <= a_max * (1 + 1e-9)
        peak_a = max(peak_a, math.hypot(*a))
        peak_v = max(peak_v, math.hypot(*v))
    assert peak_a == pytest.approx(a_max, rel=0.02)  # it does use the limit
    assert p[0] == pytest.approx(10.0, abs=0.01) and abs(v[0]) < 0.01
    assert 2.5 < peak_v < 4.5  # far below WPNAV_SPEED (10 m/s): the recorded step peaks 3.7


def _fly_accel(ctl: object, target: Target, seconds: float) -> list[tuple[float, float, float]]:
    """Run a controller against an ideal point mass (specific thrust + gravity)."""
    pos, vel = [0.0, 0.0, -5.0], [0.0, 0.0, 0.0]
    out = []
    for _ in range(round(seconds / DT)):
        f = ctl.update(DT, target, (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]))  # type: ignore[attr-defined]
        out.append(f)
        acc = (f[0], f[1], f[2] + 9.80665)
        for i in range(3):
            vel[i] += acc[i] * DT
            pos[i] += vel[i] * DT
    return out


@pytest.mark.parametrize("angle_max_cdeg", [3000.0, 1500.0])
def test_arducopter_lean_never_exceeds_angle_max(angle_max_cdeg: float) -> None:
    prm = _copter(ANGLE_MAX=angle_max_cdeg)
    ctl = ArduCopterPosControl(prm)
    # a position + huge acceleration feed-forward: the lean limit must hold
    target = Target((30.0, 0.0, -5.0), (8.0, 0.0, 0.0), (20.0, 0.0, 0.0))
    tilts = [
        math.degrees(math.atan2(math.hypot(f[0], f[1]), -f[2]))
        for f in _fly_accel(ctl, target, 4.0)
    ]
    assert max(tilts) <= angle_max_cdeg / 100.0 + 1e-6
    assert max(tilts) >= angle_max_cdeg / 100.0 - 0.5  # and reaches it


def test_arducopter_reads_its_parameters_every_step() -> None:
    store = ParamStore(cached_table("arducopter.tsv"))
    ctl = ArduCopterPosControl(store.view())
    target = Target((50.0, 0.0, -5.0), (8.0, 0.0, 0.0), (20.0, 0.0, 0.0))  # beyond the limit
    _fly_accel(ctl, target, 1.0)
    assert math.hypot(*ctl.last_accel_target[:2]) > 5.0  # leaning ~30 deg
    store.set("ANGLE_MAX", 1000.0)  # as PARAM_SET does, mid-flight
    _fly_accel(ctl, target, DT)
    # the position controller's acceleration target obeys at once ...
    assert math.hypot(*ctl.last_accel_target[:2]) <= 9.80665 * math.tan(math.radians(10.0)) + 1e-9
    # ... and the attitude follows within its input shaping (ATC_INPUT_TC 0.15 s)
    fs = _fly_accel(ctl, target, 3.0)
    tilts = [math.degrees(math.atan2(math.hypot(f[0], f[1]), -f[2])) for f in fs]
    assert max(tilts[200:]) <= 10.0 + 1e-3


def test_stopping_point_is_arducopters() -> None:
    prm = _copter()
    # 2 m/s north with PSC_POSXY_P 1, WPNAV_ACCEL 2.5: inside the linear region, v / p = 2 m
    assert stopping_point((0.0, 0.0, -5.0), (2.0, 0.0, 0.0), prm) == pytest.approx((2.0, 0.0, -5.0))
    # 5 m/s: sqrt region, linear_dist / 2 + v^2 / (2 a) = 1.25 + 5
    assert stopping_point((0.0, 0.0, -5.0), (0.0, 5.0, 0.0), prm)[1] == pytest.approx(6.25)


def test_px4_constrain_xy() -> None:
    assert constrain_xy((1.0, 0.0), (1.0, 0.0), 5.0) == pytest.approx((2.0, 0.0))
    assert constrain_xy((6.0, 0.0), (0.0, 3.0), 5.0) == pytest.approx((5.0, 0.0))  # v0 first
    out = constrain_xy((3.0, 0.0), (0.0, 10.0), 5.0)
    assert out == pytest.approx((3.0, 4.0))  # v0 kept, v1 cut so |out| = max
    assert constrain_xy((0.0, 0.0), (0.0, 10.0), 5.0) == pytest.approx((0.0, 5.0))


@pytest.mark.parametrize("tilt_max_deg", [45.0, 25.0])
def test_px4_attitude_setpoint_never_exceeds_mpc_tiltmax_air(tilt_max_deg: float) -> None:
    prm = _px4(MPC_TILTMAX_AIR=tilt_max_deg)
    ctl = Px4PosControl(prm, hover_thrust=0.5)
    target = Target((20.0, 0.0, -5.0), (NAN, NAN, NAN), (NAN, NAN, NAN))  # unsmoothed step
    pos, vel = (0.0, 0.0, -5.0), (0.0, 0.0, 0.0)
    tilts = []
    for _ in range(100):
        ctl.update(DT, target, pos, vel)
        t = ctl.last_thr_sp
        tilts.append(math.degrees(math.atan2(math.hypot(t[0], t[1]), -t[2])))
    assert max(tilts) <= tilt_max_deg + 1e-6
    assert max(tilts) >= tilt_max_deg - 1e-6  # a 20 m step saturates at once


def test_px4_speed_limits_hold() -> None:
    prm = _px4(MPC_XY_VEL_MAX=4.0)
    ctl = Px4PosControl(prm, hover_thrust=0.5)
    pos, vel = [0.0, 0.0, -5.0], [0.0, 0.0, 0.0]
    target = Target((100.0, 0.0, -30.0), (NAN, NAN, NAN), (NAN, NAN, NAN))
    peak_h = peak_up = 0.0
    for _ in range(round(15.0 / DT)):
        f = ctl.update(DT, target, (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]))
        for i in range(3):
            vel[i] += (f[i] + (9.80665 if i == 2 else 0.0)) * DT
            pos[i] += vel[i] * DT
        peak_h, peak_up = max(peak_h, math.hypot(vel[0], vel[1])), max(peak_up, -vel[2])
    assert 3.5 < peak_h <= 4.0 * 1.1  # MPC_XY_VEL_MAX (a little overshoot of the PID)
    assert 2.5 < peak_up <= 3.0 * 1.1  # MPC_Z_VEL_MAX_UP

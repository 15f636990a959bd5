"""Point-mass vehicle and controller of sitl_mocks (pure, no sockets)."""

from __future__ import annotations

import math
import random

import pytest

from sitl_mocks.options import VehicleParams, load_vehicle
from sitl_mocks.physics import ControllerGains, Target, VehicleSim, hold_target

DT_S = 0.005
PHANTOM = "configs/vehicles/dji_phantom4pro.toml"


def _run(sim: VehicleSim, target: Target | None, seconds: float, authority: float = 1.0) -> None:
    for _ in range(round(seconds / DT_S)):
        sim.step(DT_S, target, authority)


def _hovering(params: VehicleParams | None = None, **kw: object) -> VehicleSim:
    return VehicleSim(params or VehicleParams(), (0.0, 0.0, -10.0), True, random.Random(0), **kw)  # type: ignore[arg-type]


def test_hover_holds_altitude() -> None:
    sim = _hovering()
    worst = 0.0
    for _ in range(round(20.0 / DT_S)):
        sim.step(DT_S, hold_target((0.0, 0.0, -10.0)), 1.0)
        worst = max(worst, abs(sim.position_ned_m[2] + 10.0))
    assert worst < 0.01
    assert sim.thrust_n() == pytest.approx(1.388 * 9.81, rel=1e-3)


@pytest.mark.parametrize("profile", [None, PHANTOM, "configs/vehicles/sikorsky_firefly.toml"])
def test_step_settles_with_bounded_overshoot_and_limits(profile: str | None) -> None:
    params = load_vehicle(profile)
    sim = _hovering(params)
    target = hold_target((5.0, 0.0, -10.0))
    peak = 0.0
    for _ in range(round(15.0 / DT_S)):
        sim.step(DT_S, target, 1.0)
        peak = max(peak, sim.position_ned_m[0])
        assert abs(sim.pitch_rad) <= math.radians(params.max_tilt_deg) + 1e-6
        assert sim.thrust_n() <= params.max_thrust_n + 1e-6
    assert peak - 5.0 < 0.5  # overshoot below 10 % of the step
    assert abs(sim.position_ned_m[0] - 5.0) < 0.05


def test_wind_drift_is_removed_by_the_integrator() -> None:
    sim = _hovering()
    sim.wind_base_ned_m_s = (0.0, 8.0, 0.0)
    peak = 0.0
    for _ in range(round(30.0 / DT_S)):
        sim.step(DT_S, hold_target((0.0, 0.0, -10.0)), 1.0)
        peak = max(peak, abs(sim.position_ned_m[1]))
    assert peak > 0.05  # the wind does push the vehicle
    assert abs(sim.position_ned_m[1]) < 0.005  # and the drift is removed

    no_integral = _hovering(gains=ControllerGains(velocity_i_1_s2=0.0))
    no_integral.wind_base_ned_m_s = (0.0, 8.0, 0.0)
    _run(no_integral, hold_target((0.0, 0.0, -10.0)), 30.0)
    assert no_integral.position_ned_m[1] > 0.05  # a P-only loop keeps a steady offset


def test_smooth_pos_vel_acc_trajectory_tracked_closely() -> None:
    sim = _hovering(load_vehicle(PHANTOM))
    leg_m, leg_s = 20.0, 6.0
    sq_err, n, t = 0.0, 0, 0.0
    while t < leg_s + 1.0:
        s = min(t / leg_s, 1.0)
        p = leg_m * (10 * s**3 - 15 * s**4 + 6 * s**5)
        v = leg_m / leg_s * (30 * s**2 - 60 * s**3 + 30 * s**4)
        a = leg_m / leg_s**2 * (60 * s - 180 * s**2 + 120 * s**3)
        sim.step(DT_S, Target((p, 0.0, -10.0), (v, 0.0, 0.0), (a, 0.0, 0.0)), 1.0)
        t += DT_S
        sq_err += math.dist(sim.position_ned_m, (p, 0.0, -10.0)) ** 2
        n += 1
    assert math.sqrt(sq_err / n) < 0.1
    assert math.dist(sim.position_ned_m, (leg_m, 0.0, -10.0)) < 0.05


def test_ground_contact_no_sinking_and_landed() -> None:
    sim = VehicleSim(VehicleParams(), (0.0, 0.0, 0.0), False, random.Random(0))
    assert sim.landed
    _run(sim, None, 2.0)  # motors off
    assert sim.position_ned_m == [0.0, 0.0, 0.0] and sim.landed
    _run(sim, hold_target((0.0, 0.0, 0.5)), 2.0)  # target below ground
    assert sim.position_ned_m[2] == 0.0 and sim.landed

    falling = _hovering()
    _run(falling, None, 3.0)  # motors off at 10 m: falls and stops on the ground
    assert falling.landed and falling.position_ned_m[2] == 0.0
    assert falling.velocity_ned_m_s == [0.0, 0.0, 0.0]


def test_motor_authority_limits_thrust_during_spool_up() -> None:
    sim = VehicleSim(VehicleParams(), (0.0, 0.0, 0.0), False, random.Random(0))
    _run(sim, hold_target((0.0, 0.0, -5.0)), 1.0, authority=0.3)  # 9 N < weight
    assert sim.landed
    _run(sim, hold_target((0.0, 0.0, -5.0)), 1.0, authority=1.0)
    assert not sim.landed and sim.position_ned_m[2] < -0.5


def test_gusts_are_seeded_and_reproducible() -> None:
    def run(seed: int) -> tuple[float, float, float]:
        sim = VehicleSim(VehicleParams(), (0.0, 0.0, -10.0), True, random.Random(seed))
        sim.gust_sigma_m_s = 3.0
        _run(sim, hold_target((0.0, 0.0, -10.0)), 5.0)
        return tuple(sim.position_ned_m)  # type: ignore[return-value]

    assert run(1) == run(1)
    assert run(1) != run(2)
    assert math.dist(run(1), (0.0, 0.0, -10.0)) > 1e-3


def test_body_rotations_are_inverse() -> None:
    sim = _hovering()
    sim.roll_rad, sim.pitch_rad, sim.yaw_rad = 0.2, -0.3, 1.1
    v = (1.0, -2.0, 0.5)
    back = sim.body_to_ned(sim.ned_to_body(v))
    assert back == pytest.approx(v, abs=1e-12)
    w, x, y, z = sim.quaternion()
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0)

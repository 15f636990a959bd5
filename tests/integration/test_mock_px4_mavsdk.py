"""MAVSDK (a real C++ MAVLink implementation) as an independent peer of the PX4 mock.

Real time: MAVSDK's own timeouts and its 20 Hz setpoint resend run on the wall clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest

from sitl_mocks import MockOptions, Px4Mock

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import (  # noqa: E402
    AccelerationNed,
    Offboard,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

pytestmark = [pytest.mark.mavsdk, pytest.mark.realtime]

ALT_DOWN_M = -3.0
LEG_N_M = 8.0
LEG_S = 4.0


def _quintic(t_s: float) -> tuple[float, float, float]:
    """Rest-to-rest quintic from 0 to LEG_N_M in LEG_S: (pos, vel, acc) along north."""
    s = min(max(t_s / LEG_S, 0.0), 1.0)
    pos = LEG_N_M * (10 * s**3 - 15 * s**4 + 6 * s**5)
    vel = LEG_N_M / LEG_S * (30 * s**2 - 60 * s**3 + 30 * s**4)
    acc = LEG_N_M / LEG_S**2 * (60 * s - 180 * s**2 + 120 * s**3)
    return pos, vel, acc


def _wait(cond, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def px4() -> Iterator[Px4Mock]:
    with Px4Mock(link="udpin:127.0.0.1:0", options=MockOptions(seed=1)) as mock:
        yield mock


def test_mavsdk_flies_pos_vel_acc_offboard_and_client_loss_leaves_offboard(px4: Px4Mock) -> None:
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    plugins: list = []  # type: ignore[type-arg]
    try:
        assert int(sdk.add_any_connection(f"udpout://127.0.0.1:{px4.port}")) == 0  # SUCCESS
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the mock autopilot"
        telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)
        plugins += [offboard, action, telemetry, system]
        _wait(telemetry.health_all_ok, 10.0, "health_all_ok")
        health = telemetry.health()
        assert health.is_armable and health.is_home_position_ok and health.is_local_position_ok

        action.arm()
        _wait(telemetry.armed, 3.0, "MAVSDK to see the vehicle armed")
        offboard.set_position_ned(PositionNedYaw(0.0, 0.0, ALT_DOWN_M, 0.0))
        offboard.start()
        _wait(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 3.0, "OFFBOARD in MAVSDK")
        assert px4.truth().mode == "OFFBOARD"
        px4.wait_until(lambda t: abs(t.position_ned_m[2] - ALT_DOWN_M) < 0.1, timeout_s=8.0)
        time.sleep(1.0)

        # fly a smooth pos+vel+acc leg, setpoints timed by the mock's clock
        t0 = px4.sim_time_s()
        errors: list[float] = []
        while True:
            t = px4.sim_time_s() - t0
            if t > LEG_S + 1.0:
                break
            p, v, a = _quintic(t)
            offboard.set_position_velocity_acceleration_ned(
                PositionNedYaw(p, 0.0, ALT_DOWN_M, 0.0),
                VelocityNedYaw(v, 0.0, 0.0, 0.0),
                AccelerationNed(a, 0.0, 0.0),
            )
            tr = px4.truth()
            ref, _, _ = _quintic(tr.sim_time_s - t0)
            errors.append(
                math.hypot(tr.position_ned_m[0] - ref, tr.position_ned_m[1])
                + abs(tr.position_ned_m[2] - ALT_DOWN_M)
            )
            time.sleep(0.02)
        rms = math.sqrt(sum(e * e for e in errors) / len(errors))
        final = px4.truth().position_ned_m
        assert rms < 0.3, f"tracking RMS {rms:.3f} m"
        assert max(errors) < 0.6
        assert math.dist(final, (LEG_N_M, 0.0, ALT_DOWN_M)) < 0.3
        mavsdk_pos = telemetry.position_velocity_ned().position
        assert mavsdk_pos.north_m == pytest.approx(final[0], abs=0.3)
        assert mavsdk_pos.down_m == pytest.approx(final[2], abs=0.3)
    finally:
        for plugin in plugins:
            plugin.destroy()
        t_destroy = time.monotonic()
        sdk.destroy()
    # no more setpoints: PX4 leaves OFFBOARD after COM_OF_LOSS_T (1 s) into Position
    px4.wait_until(lambda t: t.mode != "OFFBOARD", timeout_s=3.0)
    assert time.monotonic() - t_destroy < 1.0 + 0.5
    assert px4.truth().mode == "POSCTL"


def test_mavsdk_action_takeoff_and_land_at_2x() -> None:
    with Px4Mock(options=MockOptions(speedup=2.0)) as mock:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        plugins: list = []  # type: ignore[type-arg]
        try:
            sdk.add_any_connection(f"udpout://127.0.0.1:{mock.port}")
            system = sdk.first_autopilot(10.0)
            assert system is not None
            telemetry, action = Telemetry(system), Action(system)
            plugins += [action, telemetry, system]
            _wait(telemetry.health_all_ok, 10.0, "health_all_ok")
            action.set_takeoff_altitude(4.0)  # PARAM_SET MIS_TAKEOFF_ALT
            assert mock.param("MIS_TAKEOFF_ALT") == pytest.approx(4.0)
            action.arm()
            action.takeoff()
            tr = mock.wait_until(lambda t: t.mode == "HOLD" and not t.landed, timeout_s=10.0)
            time.sleep(1.0)
            assert mock.truth().position_ned_m[2] == pytest.approx(-4.0, abs=0.15)
            _wait(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3.0, "HOLD in MAVSDK")
            action.land()
            tr = mock.wait_until(lambda t: not t.armed, timeout_s=15.0)
            assert tr.landed and tr.position_ned_m[2] == pytest.approx(0.0, abs=1e-6)
            _wait(lambda: not telemetry.armed(), 3.0, "MAVSDK to see the vehicle disarmed")
        finally:
            for plugin in plugins:
                plugin.destroy()
            sdk.destroy()

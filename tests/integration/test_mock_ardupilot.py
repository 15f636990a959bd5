"""ArduPilot mock over real loopback TCP, driven by pymavlink, manual clock."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from pymavlink import mavutil

from sitl_mocks import ArduPilotMock, MockOptions

M = mavutil.mavlink
GUIDED = 4
IGNORE_YAW = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
IGNORE_POS = (
    M.POSITION_TARGET_TYPEMASK_X_IGNORE
    | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | M.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
IGNORE_VEL = (
    M.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
IGNORE_ACC = (
    M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
PVA = IGNORE_YAW  # pos + vel + acc (3072 = yaw and yaw rate ignored)
VEL_ONLY = IGNORE_POS | IGNORE_ACC | IGNORE_YAW


@pytest.fixture
def ap() -> Iterator[ArduPilotMock]:
    mock = ArduPilotMock(link="tcpin:127.0.0.1:0", manual_clock=True).start()
    yield mock
    mock.stop()


def _guided_takeoff(client, mock: ArduPilotMock, alt_m: float = 5.0, wait: bool = True) -> None:  # type: ignore[no-untyped-def]
    client.pump(2.1)  # EKF ready (default ready_delay_s = 2 s)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    if not wait:
        return
    # reached and settled (the shaped climb approaches its target slowly, as ArduCopter's)
    mock.wait_until(
        lambda t: abs(t.position_ned_m[2] + alt_m) < 0.05 and abs(t.velocity_ned_m_s[2]) < 0.05,
        timeout_s=15.0,
    )


def test_heartbeat_is_ardupilot_copter_in_stabilize(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    hb = client.wait_msg("HEARTBEAT")
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == 0  # STABILIZE
    assert ap.stats()["tcp_accepts"] == 1


def test_arm_refused_until_position_estimate(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    client.pump(0.2)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_FAILED
    assert any("PreArm: Need Position Estimate" in t for t in client.texts())
    assert not any(m.get_type() == "LOCAL_POSITION_NED" for m in client.received)
    ekf = client.wait_msg("EKF_STATUS_REPORT", lambda m: m.flags & M.EKF_POS_HORIZ_ABS, 3.0)
    assert ekf is not None
    client.wait_msg("LOCAL_POSITION_NED", timeout_s=0.5)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED


def test_takeoff_needs_guided_and_armed(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    client.pump(2.1)
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0)
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_FAILED
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    client.wait_ack(M.MAV_CMD_DO_SET_MODE)
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0)
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_FAILED  # disarmed
    assert ap.truth().landed


def test_position_targets_do_not_lift_without_takeoff(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    client.pump(2.1)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM)
    for _ in range(40):
        client.setpoint((0.0, 0.0, -5.0), type_mask=IGNORE_VEL | IGNORE_ACC | IGNORE_YAW)
        client.pump(0.05)
    assert ap.truth().landed


def test_guided_takeoff_and_pos_vel_acc_tracking(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    _guided_takeoff(client, ap, 5.0)
    leg_m, leg_s = 20.0, 8.0
    errors = []
    t = 0.0
    while t <= leg_s:  # 20 Hz stream of a smooth rest-to-rest profile
        s = t / leg_s
        p = leg_m * (10 * s**3 - 15 * s**4 + 6 * s**5)
        v = leg_m / leg_s * (30 * s**2 - 60 * s**3 + 30 * s**4)
        a = leg_m / leg_s**2 * (60 * s - 180 * s**2 + 120 * s**3)
        client.setpoint((p, 0.0, -5.0), (v, 0.0, 0.0), (a, 0.0, 0.0), type_mask=PVA)
        client.pump(0.05)
        t += 0.05
        tr = ap.truth()
        errors.append(math.dist(tr.position_ned_m, (p, 0.0, -5.0)))
    client.pump(1.0)
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert rms < 0.3
    assert math.dist(ap.truth().position_ned_m, (leg_m, 0.0, -5.0)) < 0.1


def test_guid_timeout_velocity_target_stops(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    _guided_takeoff(client, ap, 5.0)
    for _ in range(20):
        client.setpoint(vel=(2.0, 0.0, 0.0), type_mask=VEL_ONLY)
        client.pump(0.05)
    x_stop = ap.truth().position_ned_m[0]
    client.pump(2.5)  # < GUID_TIMEOUT (3 s): keeps going at the last velocity
    assert ap.truth().velocity_ned_m_s[0] == pytest.approx(2.0, abs=0.15)
    # after the timeout the velocity target is zeroed and shaped down (shape_vel_accel_xy:
    # jerk-limited, then an exponential tail of time constant WPNAV_ACCEL / PSC_JERK_XY)
    client.pump(4.5)
    tr = ap.truth()
    assert abs(tr.velocity_ned_m_s[0]) < 0.1  # stopped
    travelled = tr.position_ned_m[0] - x_stop
    assert 5.0 < travelled < 7.5  # ~3 s at 2 m/s, then stop at the propagated target
    x1 = tr.position_ned_m[0]
    client.pump(3.0)
    assert abs(ap.truth().position_ned_m[0] - x1) < 0.05  # holds indefinitely


def test_guid_timeout_param_changes_the_timeout(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    client.conn.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 1.0, M.MAV_PARAM_TYPE_REAL32)
    pv = client.wait_msg("PARAM_VALUE", lambda m: m.param_id == "GUID_TIMEOUT")
    assert pv.param_value == pytest.approx(1.0)
    _guided_takeoff(client, ap, 5.0)
    for _ in range(20):
        client.setpoint(vel=(2.0, 0.0, 0.0), type_mask=VEL_ONLY)
        client.pump(0.05)
    x_stop = ap.truth().position_ned_m[0]
    client.pump(4.5)  # 1 s timeout, then the shaped stop (see the test above)
    tr = ap.truth()
    assert abs(tr.velocity_ned_m_s[0]) < 0.1
    # ~1 s at 2 m/s plus the shaped stop (~1.5 m), not 3 s (~7.5 m)
    assert 2.0 < tr.position_ned_m[0] - x_stop < 4.5


def test_unusable_mask_stops_and_holds_without_ack(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    _guided_takeoff(client, ap, 5.0)
    for _ in range(20):
        client.setpoint(vel=(2.0, 0.0, 0.0), type_mask=VEL_ONLY)
        client.pump(0.05)
    client.drain()
    client.received.clear()
    # position + acceleration without velocity: ArduCopter stops and holds
    client.setpoint((30.0, 0.0, -5.0), acc=(1.0, 0.0, 0.0), type_mask=IGNORE_VEL | IGNORE_YAW)
    client.pump(3.0)
    tr = ap.truth()
    assert abs(tr.velocity_ned_m_s[0]) < 0.1
    assert tr.position_ned_m[0] < 6.0
    assert not any(m.get_type() == "COMMAND_ACK" for m in client.received)
    # a partial position (x only) counts as no position: with nothing else, also a stop
    client.setpoint(
        (30.0, 0.0, -5.0),
        type_mask=M.POSITION_TARGET_TYPEMASK_Y_IGNORE | IGNORE_VEL | IGNORE_ACC | IGNORE_YAW,
    )
    client.pump(2.0)
    assert ap.truth().position_ned_m[0] < 6.0


def test_force_bit_stops_and_holds(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    _guided_takeoff(client, ap, 5.0)
    client.setpoint(
        acc=(2.0, 0.0, 0.0),
        type_mask=IGNORE_POS | IGNORE_VEL | IGNORE_YAW | M.POSITION_TARGET_TYPEMASK_FORCE_SET,
    )
    client.pump(2.0)
    assert math.dist(ap.truth().position_ned_m, (0.0, 0.0, -5.0)) < 0.1


def test_targets_outside_guided_are_ignored(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    _guided_takeoff(client, ap, 5.0)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5)  # LOITER
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    for _ in range(40):
        client.setpoint((10.0, 0.0, -5.0), type_mask=IGNORE_VEL | IGNORE_ACC | IGNORE_YAW)
        client.pump(0.05)
    assert math.dist(ap.truth().position_ned_m, (0.0, 0.0, -5.0)) < 0.1
    assert ap.stats()["setpoint_ignored_not_guided"] == 40


def test_local_offset_and_body_frames(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    _guided_takeoff(client, ap, 5.0)
    pos_only = IGNORE_VEL | IGNORE_ACC | IGNORE_YAW
    client.setpoint((3.0, 0.0, 0.0), type_mask=pos_only, frame=M.MAV_FRAME_LOCAL_OFFSET_NED)
    client.pump(6.0)
    assert math.dist(ap.truth().position_ned_m, (3.0, 0.0, -5.0)) < 0.1
    # yaw to east, then a body-frame offset of 2 m forward = 2 m east
    client.setpoint(
        (3.0, 0.0, -5.0),
        type_mask=IGNORE_VEL | IGNORE_ACC | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        yaw=math.pi / 2,
    )
    client.pump(3.0)
    assert ap.truth().yaw_rad == pytest.approx(math.pi / 2, abs=0.02)
    client.setpoint((2.0, 0.0, 0.0), type_mask=pos_only, frame=M.MAV_FRAME_BODY_OFFSET_NED)
    client.pump(6.0)
    assert math.dist(ap.truth().position_ned_m, (3.0, 2.0, -5.0)) < 0.1


def test_auto_disarm_on_ground_without_takeoff(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    client.pump(2.1)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    client.pump(9.5)
    assert ap.truth().armed
    client.pump(1.0)
    assert not ap.truth().armed
    hb = client.wait_msg("HEARTBEAT", timeout_s=1.1)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_land_mode_lands_and_disarms(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    _guided_takeoff(client, ap, 2.0)
    client.command(M.MAV_CMD_NAV_LAND)
    assert client.wait_ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    tr = ap.wait_until(lambda t: not t.armed, timeout_s=10.0)
    assert tr.landed and tr.mode == "LAND"


def test_gcs_failsafe_when_enabled(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    client.heartbeat()
    client.conn.mav.param_set_send(1, 1, b"FS_GCS_ENABLE", 1.0, M.MAV_PARAM_TYPE_INT8)
    client.wait_msg("PARAM_VALUE", lambda m: m.param_id == "FS_GCS_ENABLE")
    _guided_takeoff(client, ap, 5.0, wait=False)  # no further heartbeats from the client
    client.wait_text("GCS Failsafe", 5.0)
    assert ap.truth().mode == "RTL"


def test_early_guided_request_overridden_by_rc(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = ArduPilotMock(options=MockOptions(early_mode_override_s=3.0), manual_clock=True).start()
    try:
        client = mav_client(mock)
        client.pump(0.5)
        client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
        assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
        assert mock.truth().mode == "GUIDED"
        client.pump(3.0)
        assert mock.truth().mode == "STABILIZE"
        client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
        client.wait_ack(M.MAV_CMD_DO_SET_MODE)
        client.pump(1.0)
        assert mock.truth().mode == "GUIDED"
    finally:
        mock.stop()


def test_set_mode_message_and_request_data_stream(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(ap)
    client.pump(2.1)
    client.conn.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    client.pump(0.05)
    assert ap.truth().mode == "GUIDED"
    client.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 25, 1)
    client.pump(0.05)
    client.received.clear()
    client.pump(1.0)
    n = sum(1 for m in client.received if m.get_type() == "LOCAL_POSITION_NED")
    assert 23 <= n <= 27


def test_threaded_speedup_flight_over_tcp(mav_client) -> None:  # type: ignore[no-untyped-def]
    with ArduPilotMock(options=MockOptions(speedup=5.0)) as mock:
        client = mav_client(mock)
        client.wait_msg("EKF_STATUS_REPORT", lambda m: m.flags & M.EKF_POS_HORIZ_ABS, 5.0)
        client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
        assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
        client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
        client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
        assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
        lpos = client.wait_msg("LOCAL_POSITION_NED", lambda m: m.z < -2.9, timeout_s=3.0)
        assert lpos.time_boot_ms / 1000.0 == pytest.approx(mock.now(), abs=0.5)


def test_clock_starts_when_the_client_connects(mav_client) -> None:  # type: ignore[no-untyped-def]
    import time

    with ArduPilotMock(options=MockOptions(speedup=5.0, clock_starts_on_connect=True)) as mock:
        time.sleep(0.3)  # 1.5 s of sim time, if the clock ran
        assert mock.sim_time_s() == 0.0
        client = mav_client(mock)
        mock.wait_until(lambda t: t.sim_time_s > 0.5, timeout_s=5.0)
        hb = client.wait_msg("HEARTBEAT", timeout_s=2.0)
        assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA


def test_tcp_client_can_reconnect(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    first = mav_client(ap)
    assert first.wait_msg("HEARTBEAT") is not None
    first.close()
    ap.advance(0.1)  # the mock sees EOF and listens again
    second = mav_client(ap)
    assert second.wait_msg("HEARTBEAT", timeout_s=2.0) is not None
    assert ap.stats()["tcp_accepts"] == 2


def test_second_tcp_client_waits_while_first_connected(ap: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    first = mav_client(ap)
    first.pump(0.2)
    second = mav_client(ap)
    got = second.pump(1.0)
    assert not got  # SITL's port serves one client
    assert first.wait_msg("HEARTBEAT") is not None

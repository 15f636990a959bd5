"""PX4 mock over real loopback UDP, driven by pymavlink, manual clock (deterministic)."""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil

from sitl_mocks import MockOptions, Px4Mock

M = mavutil.mavlink
OFFBOARD = 6 << 16
POSCTL = 3 << 16
HOLD = (4 << 16) | (3 << 24)


@pytest.fixture
def px4() -> Iterator[Px4Mock]:
    mock = Px4Mock(link="udpin:127.0.0.1:0", manual_clock=True).start()
    yield mock
    mock.stop()


def _connect(mock: Px4Mock, mav_client):  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(1.2)  # past the default ready delay (1 s)
    return client


def _stream(client, seconds: float, pos=(0.0, 0.0, -5.0), rate_hz: float = 50.0) -> None:  # type: ignore[no-untyped-def]
    for _ in range(round(seconds * rate_hz)):
        client.setpoint(pos)
        client.pump(1.0 / rate_hz)


def _airborne_offboard(client, alt_down_m: float = -5.0) -> None:  # type: ignore[no-untyped-def]
    _stream(client, 1.2, (0.0, 0.0, alt_down_m))
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    _stream(client, 5.0, (0.0, 0.0, alt_down_m))


def test_heartbeat_identifies_px4_quad_in_hold(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    hb = client.wait_msg("HEARTBEAT")
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == HOLD
    types = {m.get_type() for m in client.received}
    for needed in ("SYS_STATUS", "LOCAL_POSITION_NED", "ODOMETRY", "EXTENDED_SYS_STATE",
                   "GLOBAL_POSITION_INT", "GPS_RAW_INT", "SYSTEM_TIME", "ATTITUDE"):  # fmt: skip
        assert needed in types, needed


def test_telemetry_rate_and_time_follow_sim_time(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.drain()
    client.received.clear()
    client.pump(2.0)
    lpos = [m for m in client.received if m.get_type() == "LOCAL_POSITION_NED"]
    assert 95 <= len(lpos) <= 105  # 50 Hz for 2 s of sim time
    assert abs(lpos[-1].time_boot_ms / 1000.0 - px4.now()) < 0.05
    st = [m for m in client.received if m.get_type() == "SYSTEM_TIME"][-1]
    assert abs(st.time_boot_ms / 1000.0 - px4.now()) < 1.05


def test_offboard_disarmed_accepted_but_arming_needs_stream(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    assert px4.truth().mode == "OFFBOARD"
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack = client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("Arming denied" in t for t in client.texts())
    _stream(client, 0.5)  # not long enough yet
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert (
        client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    )
    _stream(client, 0.7)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    hb = client.wait_msg("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.custom_mode == OFFBOARD


def test_offboard_while_armed_without_stream_rejected(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # in Hold: allowed
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("Offboard is currently not available" in t for t in client.texts())
    assert px4.truth().mode == "HOLD"


def test_offboard_takeoff_and_hover(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    _airborne_offboard(client, -5.0)
    tr = px4.truth()
    assert tr.armed and tr.mode == "OFFBOARD" and not tr.landed
    assert abs(tr.position_ned_m[2] + 5.0) < 0.1
    echo = client.wait_msg("POSITION_TARGET_LOCAL_NED")
    assert echo.z == pytest.approx(-5.0)
    ess = client.wait_msg("EXTENDED_SYS_STATE")
    assert ess.landed_state == M.MAV_LANDED_STATE_IN_AIR


def test_setpoint_loss_failsafe_posctl_sinks_then_resumes(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    _airborne_offboard(client, -8.0)
    client.drain()
    t_last = px4.now()
    client.wait_msg("STATUSTEXT", lambda m: "Failsafe activated" in m.text, timeout_s=1.5)
    dt = px4.now() - t_last
    assert 0.9 <= dt <= 1.1  # COM_OF_LOSS_T = 1.0 s
    assert px4.truth().mode == "POSCTL"
    hb = client.wait_msg("HEARTBEAT", timeout_s=1.1)
    assert hb.custom_mode == POSCTL
    z0 = px4.truth().position_ned_m[2]
    client.pump(2.0)
    sink_m_s = (px4.truth().position_ned_m[2] - z0) / 2.0
    assert 0.7 < sink_m_s < 1.2  # no RC: sinks at about 1 m/s
    client.setpoint((0.0, 0.0, -8.0))
    client.pump(0.03)
    assert px4.truth().mode == "OFFBOARD"  # intention kept, back within ~30 ms


def test_param_protocol_and_effect_of_com_of_loss_t(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.conn.mav.param_request_list_send(1, 1)
    client.pump(1.5)  # the full table (906 parameters of PX4 SIH) comes paced, ~1000/s
    values = [m for m in client.received if m.get_type() == "PARAM_VALUE"]
    names = {m.param_id for m in values}
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_OBC_LOSS_T", "MIS_TAKEOFF_ALT"} <= names
    assert values[0].param_id == "_HASH_CHECK"  # PX4 sends its hash first (index -1)
    assert len(names - {"_HASH_CHECK"}) == values[1].param_count == len(px4.params)
    client.conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 3.0, M.MAV_PARAM_TYPE_REAL32)
    pv = client.wait_msg("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T")
    assert pv.param_value == pytest.approx(3.0)
    _airborne_offboard(client, -5.0)
    client.pump(2.0)
    assert px4.truth().mode == "OFFBOARD"  # 2 s without setpoints < 3 s
    client.pump(1.2)
    assert px4.truth().mode == "POSCTL"


def test_com_obl_rc_act_land_is_bytewise_int(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    import struct

    client = _connect(px4, mav_client)
    raw = struct.unpack("<f", struct.pack("<i", 4))[0]  # PX4 encodes INT32 bytewise
    client.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", raw, M.MAV_PARAM_TYPE_INT32)
    client.wait_msg("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert px4.param("COM_OBL_RC_ACT") == 4
    _airborne_offboard(client, -5.0)
    client.pump(1.2)
    assert px4.truth().mode == "LAND"


def test_mission_computer_heartbeat_loss_reported(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.pump(3.0)  # last companion heartbeat at t = 0
    assert not any("mission computer lost" in t for t in client.texts())
    client.wait_text("Connection to mission computer lost", 2.0)
    assert px4.now() >= 5.0
    client.heartbeat()
    client.wait_text("mission computer regained", 0.5)


def test_unsupported_frame_refused_and_body_ned_velocity(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    _airborne_offboard(client, -5.0)
    client.setpoint((10.0, 0.0, -5.0), frame=M.MAV_FRAME_LOCAL_ENU)
    client.wait_text("coordinate frame 4 unsupported")
    vel_only = (
        M.POSITION_TARGET_TYPEMASK_X_IGNORE
        | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
        | M.POSITION_TARGET_TYPEMASK_Z_IGNORE
        | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
        | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
        | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    )
    for _ in range(100):  # yaw 0: body forward = north
        client.setpoint(vel=(2.0, 0.0, 0.0), type_mask=vel_only, frame=M.MAV_FRAME_BODY_NED)
        client.pump(0.02)
    v = px4.truth().velocity_ned_m_s
    assert v[0] == pytest.approx(2.0, abs=0.15)
    assert abs(v[1]) < 0.1


def test_px4_arming_refusals_and_disarm_rules(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(px4)
    client.heartbeat()
    client.pump(0.3)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # pre-arm checks not yet passed
    assert (
        client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    )
    client.pump(1.0)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 6)  # AUTO.LAND
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert (
        client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    )
    assert any("not possible in this mode" in t for t in client.texts())
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1)  # MANUAL
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_UNSUPPORTED
    _airborne_offboard(client, -5.0)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # in the air: as PX4's Commander
    ack = client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert px4.truth().armed
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # forced: motors stop
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    client.pump(0.5)
    assert not px4.truth().armed and px4.truth().velocity_ned_m_s[2] > 3.0  # falling


def test_px4_force_and_empty_masks_refused(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    _airborne_offboard(client, -5.0)
    n0 = px4.stats()["setpoints"]
    force = M.POSITION_TARGET_TYPEMASK_FORCE_SET | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    client.setpoint((20.0, 0.0, -5.0), acc=(5.0, 0.0, 0.0), type_mask=force)
    client.wait_text("force not supported")
    all_ignored = (
        M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
        | M.POSITION_TARGET_TYPEMASK_Z_IGNORE | M.POSITION_TARGET_TYPEMASK_VX_IGNORE
        | M.POSITION_TARGET_TYPEMASK_VY_IGNORE | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
        | M.POSITION_TARGET_TYPEMASK_AX_IGNORE | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
        | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    )  # fmt: skip
    client.setpoint((20.0, 0.0, -5.0), type_mask=all_ignored)
    client.wait_text("SET_POSITION_TARGET_LOCAL_NED invalid")
    assert px4.stats()["setpoints"] == n0  # neither counts as a setpoint (no proof of life)
    assert px4.truth().position_ned_m[0] == pytest.approx(0.0, abs=0.05)


def test_set_message_interval_and_request_message(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100_000)
    assert client.wait_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
    client.received.clear()
    client.pump(1.0)
    n = sum(1 for m in client.received if m.get_type() == "LOCAL_POSITION_NED")
    assert 9 <= n <= 11
    client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    av = client.wait_msg("AUTOPILOT_VERSION")
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert client.wait_msg("HOME_POSITION").latitude != 0
    client.command(M.MAV_CMD_DO_FLIGHTTERMINATION, 1)
    assert client.wait_ack(M.MAV_CMD_DO_FLIGHTTERMINATION).result == M.MAV_RESULT_UNSUPPORTED


def test_sys_status_matches_px4_sih_and_prearm_bit(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(px4)
    client.heartbeat()
    early = client.wait_msg("SYS_STATUS")
    assert not early.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    client.pump(1.2)
    ss = client.wait_msg("SYS_STATUS")
    assert ss.onboard_control_sensors_present == 50348077  # what PX4 SIH reported
    assert ss.onboard_control_sensors_enabled == 50413613
    assert ss.onboard_control_sensors_health == 857786431
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    client.wait_ack(M.MAV_CMD_DO_SET_MODE)
    client.pump(0.6)
    ss = client.wait_msg("SYS_STATUS")  # OFFBOARD without a stream: not armable
    assert not ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert client.wait_msg("GPS_RAW_INT").fix_type >= M.GPS_FIX_TYPE_3D_FIX
    assert client.wait_msg("HOME_POSITION", timeout_s=2.5) is not None


def test_nan_and_inf_setpoints_do_not_crash(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    _airborne_offboard(client, -5.0)
    nan, inf = math.nan, math.inf
    for _ in range(50):
        client.setpoint((nan, 0.0, -5.0), (inf, 0.0, 0.0), (nan, nan, nan))
        client.pump(0.02)
    tr = px4.truth()
    assert px4.stats().get("handler_errors", 0) == 0
    assert all(math.isfinite(x) for x in tr.position_ned_m)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, nan, nan)
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM) is not None


def test_command_int_is_handled_like_command_long(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.conn.mav.command_int_send(
        1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_SET_MODE, 0, 0,
        M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3, 0, 0, 0, 0, 0.0,
    )  # fmt: skip
    assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    assert px4.truth().mode == "POSCTL"
    client.conn.mav.command_long_send(2, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    got = client.pump(0.1)  # addressed to system 2: ignored, no ACK
    assert not any(m.get_type() == "COMMAND_ACK" for m in got)
    assert px4.truth().mode == "POSCTL"


def test_timesync_reply_uses_sim_clock(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.conn.mav.timesync_send(0, 123456789)
    ts = client.wait_msg("TIMESYNC", lambda m: m.ts1 == 123456789)
    assert ts.tc1 == pytest.approx(px4.now() * 1e9, abs=0.05e9)


def test_garbage_bytes_counted_and_ignored(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        raw.sendto(b"\xfd\x09\x00\x00\x00garbage-not-mavlink" * 5, ("127.0.0.1", px4.port))
        raw.sendto(bytes(range(256)), ("127.0.0.1", px4.port))
    finally:
        raw.close()
    client.pump(0.1)
    assert px4.stats()["rx_bad"] >= 1
    client.heartbeat()  # still alive and answering the real peer
    client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert client.wait_msg("AUTOPILOT_VERSION") is not None


def test_pixhawk_style_land_and_auto_disarm(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    _airborne_offboard(client, -3.0)
    client.command(M.MAV_CMD_NAV_LAND)
    assert client.wait_ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    tr = px4.wait_until(lambda t: not t.armed, timeout_s=15.0)
    assert tr.landed and abs(tr.position_ned_m[2]) < 1e-6


def test_takeoff_command_climbs_to_mis_takeoff_alt(px4: Px4Mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = _connect(px4, mav_client)
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    tr = px4.wait_until(lambda t: t.mode == "HOLD", timeout_s=10.0)
    assert tr.position_ned_m[2] == pytest.approx(-2.5, abs=0.25)


def test_recording_is_a_replayable_tlog(tmp_path: Path, mav_client) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "px4.tlog"
    mock = Px4Mock(options=MockOptions(record_path=path), manual_clock=True).start()
    try:
        client = _connect(mock, mav_client)
        client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        client.pump(0.5)
    finally:
        mock.stop()
    log = mavutil.mavlink_connection(str(path))
    try:
        types = _count_types(log)
    finally:
        log.close()
    assert types.get("COMMAND_LONG") == 1  # received traffic
    assert types.get("COMMAND_ACK") == 1  # sent traffic
    assert types.get("LOCAL_POSITION_NED", 0) > 50


def _count_types(log) -> dict[str, int]:  # type: ignore[no-untyped-def]
    types: dict[str, int] = {}
    while True:
        msg = log.recv_match()
        if msg is None:
            return types
        types[msg.get_type()] = types.get(msg.get_type(), 0) + 1


def test_udpout_link_sends_to_a_listening_client() -> None:
    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0")
    port = listener.port.getsockname()[1]
    mock = Px4Mock(link=f"udpout:127.0.0.1:{port}", manual_clock=True).start()
    try:
        mock.advance(0.1)
        hb = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
        assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_PX4
    finally:
        mock.stop()
        listener.close()


def test_speedup_threaded_clock_runs_faster_than_wall() -> None:
    import time

    with Px4Mock(options=MockOptions(speedup=10.0)) as mock:
        t0_wall = time.monotonic()
        mock.wait_until(lambda t: t.sim_time_s >= 2.0, timeout_s=10.0)
        wall = time.monotonic() - t0_wall
        assert 2.0 / wall > 2.0  # requested 10x; any loaded machine still beats 2x


@pytest.mark.realtime
def test_realtime_clock_tracks_wall_time() -> None:
    import time

    with Px4Mock() as mock:
        t0_sim, t0_wall = mock.now(), time.monotonic()
        time.sleep(1.0)
        ratio = (mock.now() - t0_sim) / (time.monotonic() - t0_wall)
        assert 0.8 < ratio <= 1.05

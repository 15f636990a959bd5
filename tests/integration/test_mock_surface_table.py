"""One regression test per row of the mock-surface issue's table (pymavlink, manual clock,
real loopback sockets), each asserting what the vehicle does, not only the ACK."""

from __future__ import annotations

import math

import pytest

from tests.integration._surface import (
    HOME_ALT,
    M,
    arm,
    copter_airborne,
    cruise_speed,
    horizontal_speed,
    make_mock,
    offset_deg,
    pump_until,
    px4_airborne,
    set_mode,
)

REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE


def _of(client, mtype):  # type: ignore[no-untyped-def]
    return [m for m in client.received if m.get_type() == mtype]


@pytest.fixture
def px4():  # type: ignore[no-untyped-def]
    m = make_mock("px4")
    yield m
    m.stop()


@pytest.fixture
def copter():  # type: ignore[no-untyped-def]
    m = make_mock("ardupilot")
    yield m
    m.stop()


def _reposition(client, north_m, east_m, alt_rel_m, frame=M.MAV_FRAME_GLOBAL_INT):  # type: ignore[no-untyped-def]
    lat, lon = offset_deg(north_m, east_m)
    z = HOME_ALT + alt_rel_m if frame == M.MAV_FRAME_GLOBAL_INT else alt_rel_m
    client.conn.mav.command_int_send(
        1, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, REPOSITION_CHANGE_MODE, 0, math.nan,
        round(lat * 1e7), round(lon * 1e7), z,
    )  # fmt: skip
    return client.wait_ack(M.MAV_CMD_DO_REPOSITION).result


# --- row: MAVSDK goto_location / MAVProxy guided (MAV_CMD_DO_REPOSITION) -----------------
def test_px4_reposition_switches_to_hold_and_flies_there(px4, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(px4)
    px4_airborne(client, px4, 5.0)
    assert set_mode(client, px4, 3) == M.MAV_RESULT_ACCEPTED  # POSCTL, so the switch shows
    assert _reposition(client, 15.0, -6.0, 8.0) == M.MAV_RESULT_ACCEPTED
    assert px4.truth().mode == "HOLD"
    speeds = []
    for _ in range(200):
        client.pump(0.1)
        speeds.append(horizontal_speed(px4))
    t = px4.truth()
    assert math.dist(t.position_ned_m, (15.0, -6.0, -8.0)) < 0.3
    cruise = px4.params.get("MPC_XY_CRUISE")  # 5 m/s
    assert cruise_speed(speeds) == pytest.approx(cruise, abs=0.5)
    assert max(speeds) <= 1.25 * cruise  # the controller's overshoot stays small


def test_copter_reposition_goes_guided_and_flies_there(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    assert set_mode(client, copter, 5) == M.MAV_RESULT_ACCEPTED  # LOITER
    # without the change-mode flag, outside GUIDED: DENIED (handle_command_int_do_reposition)
    lat, lon = offset_deg(20.0, 0.0)
    client.conn.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                     M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0,
                                     round(lat * 1e7), round(lon * 1e7), 5.0)  # fmt: skip
    assert client.wait_ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_DENIED
    result = _reposition(client, 20.0, 10.0, 7.0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    assert result == M.MAV_RESULT_ACCEPTED
    assert copter.truth().mode == "GUIDED"
    pump_until(client, copter, lambda t: math.dist(t.position_ned_m, (20.0, 10.0, -7.0)) < 0.2,
               30.0)  # fmt: skip


# --- row: SET_POSITION_TARGET_GLOBAL_INT, MISSION_ITEM_INT current=2 ---------------------
def test_copter_global_position_target_flies_there(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    lat, lon = offset_deg(-12.0, 9.0)
    mask = 0b110111111000  # position only (3576)
    client.conn.mav.set_position_target_global_int_send(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask, round(lat * 1e7), round(lon * 1e7),
        6.0, 0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip
    goal = (-12.0, 9.0, -6.0)
    t = pump_until(client, copter, lambda t: math.dist(t.position_ned_m, goal) < 0.2, 30.0)
    assert t.mode == "GUIDED"
    # velocity in a global message works too (DroneKit's send_ned_velocity pattern)
    client.conn.mav.set_position_target_global_int_send(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111000111, 0, 0, 0, 0.0, 2.0, 0.0,
        0, 0, 0, 0, 0,
    )  # fmt: skip
    client.pump(2.0)
    assert copter.truth().velocity_ned_m_s[1] == pytest.approx(2.0, abs=0.2)


def test_copter_mission_item_current_2_is_a_guided_goto(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    lat, lon = offset_deg(8.0, 8.0)
    client.conn.mav.mission_item_int_send(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0,
        round(lat * 1e7), round(lon * 1e7), 9.0,
    )  # fmt: skip
    assert client.wait_msg("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    pump_until(client, copter, lambda t: math.dist(t.position_ned_m, (8.0, 8.0, -9.0)) < 0.2,
               30.0)  # fmt: skip
    # current = 3: change only the altitude
    client.conn.mav.mission_item_int_send(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 3, 0, 0, 0, 0, 0,
        0, 0, 4.0,
    )  # fmt: skip
    assert client.wait_msg("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    pump_until(client, copter, lambda t: math.dist(t.position_ned_m, (8.0, 8.0, -4.0)) < 0.2,
               30.0)  # fmt: skip
    # not in GUIDED: an error, no motion
    assert set_mode(client, copter, 5) == M.MAV_RESULT_ACCEPTED
    client.conn.mav.mission_item_int_send(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0,
        round(lat * 1e7), round(lon * 1e7) + 1000, 4.0,
    )  # fmt: skip
    assert client.wait_msg("MISSION_ACK").type == M.MAV_MISSION_ERROR


def test_copter_dronekit_simple_goto_with_float_mission_item(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    """DroneKit's simple_goto: MISSION_ITEM (float32 lat/lon), GLOBAL_RELATIVE_ALT, current 2."""
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    lat, lon = offset_deg(-6.0, -6.0)
    client.conn.mav.mission_item_send(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0, lat,
        lon, 6.0,
    )  # fmt: skip
    assert client.wait_msg("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    # float32 degrees resolve ~0.4 m here: the goal is the float32-rounded point
    pump_until(client, copter, lambda t: t.position_ned_m[2] < -5.9 and
                   math.dist(t.position_ned_m, (-6.0, -6.0, -6.0)) < 0.6, 30.0)  # fmt: skip
    client.pump(3.0)
    assert math.hypot(*copter.truth().velocity_ned_m_s) < 0.05


def test_copter_brake_and_loiter_hold_where_set(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    for _ in range(20):  # 2 s at 4 m/s north
        client.setpoint((0.0, 0.0, 0.0), (4.0, 0.0, 0.0), type_mask=3527)
        client.pump(0.1)
    assert copter.truth().velocity_ned_m_s[0] > 3.5
    assert set_mode(client, copter, 17) == M.MAV_RESULT_ACCEPTED  # BRAKE
    braked_at = copter.truth().position_ned_m
    client.pump(5.0)
    t = copter.truth()
    assert t.mode == "BRAKE" and math.hypot(*t.velocity_ned_m_s) < 0.1
    assert math.dist(t.position_ned_m, braked_at) < 0.3
    assert set_mode(client, copter, 5) == M.MAV_RESULT_ACCEPTED  # LOITER
    client.pump(3.0)
    assert math.dist(copter.truth().position_ned_m, t.position_ned_m) < 0.1


# --- row: DO_CHANGE_SPEED, CONDITION_YAW, SET_ATTITUDE_TARGET ----------------------------
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_change_speed_sets_the_goto_speed(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        client = mav_client(mock)
        if kind == "px4":
            px4_airborne(client, mock, 5.0)
        else:
            copter_airborne(client, mock, 5.0)
        client.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1)
        assert client.wait_ack(M.MAV_CMD_DO_CHANGE_SPEED).result == M.MAV_RESULT_ACCEPTED
        if kind == "px4":
            assert _reposition(client, 30.0, 0.0, 5.0) == M.MAV_RESULT_ACCEPTED
        else:
            lat, lon = offset_deg(30.0, 0.0)
            client.conn.mav.set_position_target_global_int_send(
                0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 3576, round(lat * 1e7),
                round(lon * 1e7), 5.0, 0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
        speeds = []
        for _ in range(100):
            client.pump(0.1)
            speeds.append(horizontal_speed(mock))
        # not the 5 / 10 m/s cruise default
        assert cruise_speed(speeds) == pytest.approx(2.0, abs=0.25)
        assert max(speeds) <= 1.25 * 2.0
        client.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 0.0, -1)  # speed must be > 0
        assert client.wait_ack(M.MAV_CMD_DO_CHANGE_SPEED).result == M.MAV_RESULT_DENIED
    finally:
        mock.stop()


def test_copter_condition_yaw_turns_the_vehicle(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    client.command(M.MAV_CMD_CONDITION_YAW, 90, 30, 1, 0)  # absolute 90 deg (east)
    assert client.wait_ack(M.MAV_CMD_CONDITION_YAW).result == M.MAV_RESULT_ACCEPTED
    client.pump(3.0)
    assert math.degrees(copter.truth().yaw_rad) == pytest.approx(90.0, abs=1.0)
    client.command(M.MAV_CMD_CONDITION_YAW, 45, 30, -1, 1)  # relative 45 deg counter-clockwise
    assert client.wait_ack(M.MAV_CMD_CONDITION_YAW).result == M.MAV_RESULT_ACCEPTED
    client.pump(3.0)
    assert math.degrees(copter.truth().yaw_rad) == pytest.approx(45.0, abs=1.0)
    client.command(M.MAV_CMD_CONDITION_YAW, 400, 30, 1, 0)  # out of range
    assert client.wait_ack(M.MAV_CMD_CONDITION_YAW).result == M.MAV_RESULT_FAILED


def test_copter_set_attitude_target_tilts_and_accelerates(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    pitch = math.radians(-10.0)  # nose down: accelerate north
    q = (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0)
    for _ in range(20):  # 2 s at 10 Hz, thrust 0.5 = hold altitude
        client.conn.mav.set_attitude_target_send(0, 1, 1, 0b00000111, q, 0, 0, 0, 0.5)
        client.pump(0.1)
    t = copter.truth()
    assert t.velocity_ned_m_s[0] > 2.0  # ~g tan(10 deg) = 1.7 m/s^2 for 2 s
    assert abs(t.position_ned_m[2] + 5.0) < 0.3
    assert copter.stats()["attitude_targets"] == 20


# --- row: PARAM_REQUEST_READ of an unknown name; parameter set ---------------------------
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_unknown_param_read_gets_no_answer_known_ones_do(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.conn.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
        client.pump(1.0)
        assert not [m for m in client.received if m.get_type() == "PARAM_VALUE"]
        name = b"MPC_XY_VEL_MAX" if kind == "px4" else b"WPNAV_SPEED"
        client.conn.mav.param_request_read_send(1, 1, name, -1)
        pv = client.wait_msg("PARAM_VALUE")
        assert pv.param_value == (12.0 if kind == "px4" else 1000.0)
    finally:
        mock.stop()


# --- row: PING ----------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_ping_is_answered(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.conn.mav.ping_send(123456789, 42, 0, 0)
        pong = client.wait_msg("PING")
        assert (pong.time_usec, pong.seq) == (123456789, 42)
        assert (pong.target_system, pong.target_component) == (245, 191)
    finally:
        mock.stop()


# --- row: PX4 NAV_TAKEOFF with param7 below home (MAVProxy "takeoff 5") ------------------
def test_px4_takeoff_below_home_then_preflight_disarm_then_default_altitude(
    px4, mav_client
) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(px4)
    client.heartbeat()
    client.pump(1.2)
    assert arm(client) == M.MAV_RESULT_ACCEPTED
    armed_at = px4.sim_time_s()
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 5.0)  # AMSL
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    assert px4.truth().mode == "TAKEOFF"
    client.wait_text("Already higher than takeoff altitude")
    t = pump_until(client, px4, lambda t: not t.armed, 15.0)
    assert t.landed and t.position_ned_m[2] == 0.0  # never climbed
    assert px4.sim_time_s() - armed_at == pytest.approx(px4.params.get("COM_DISARM_PRFLT"),
                                                        abs=0.3)  # fmt: skip
    assert t.mode == "TAKEOFF"
    assert arm(client) == M.MAV_RESULT_ACCEPTED  # arming in TAKEOFF: the default altitude
    client.wait_text("Using default takeoff altitude: 2.5 m")
    t = pump_until(client, px4, lambda t: t.mode == "HOLD", 15.0)
    assert t.position_ned_m[2] == pytest.approx(-2.5, abs=0.15)


# --- row: VFR_HUD, GPS_GLOBAL_ORIGIN, MISSION_CURRENT, GET_MESSAGE_INTERVAL ---------------
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_vfr_hud_origin_mission_current_and_get_message_interval(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(3.0)
        types = {m.get_type() for m in client.received}
        assert {"VFR_HUD", "MISSION_CURRENT"} <= types
        if kind == "ardupilot":
            assert "GPS_GLOBAL_ORIGIN" in types  # announced once the EKF has its origin
        client.received.clear()
        client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        assert client.wait_ack(M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_ACCEPTED
        client.pump(0.05)
        (origin,) = _of(client, "GPS_GLOBAL_ORIGIN")
        assert origin.latitude == round(47.397742 * 1e7)
        hud = _of(client, "VFR_HUD") or [client.wait_msg("VFR_HUD")]
        assert hud[-1].alt == pytest.approx(HOME_ALT, abs=0.01)
        intervals = []
        for msg_id, interval in ((M.MAVLINK_MSG_ID_VFR_HUD, None), (M.MAVLINK_MSG_ID_VFR_HUD, -1),
                                 (9999, None)):  # fmt: skip
            if interval is not None:
                client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval)
                client.wait_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL)
            client.received.clear()
            client.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id)
            assert client.wait_ack(M.MAV_CMD_GET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
            client.pump(0.05)
            (mi,) = _of(client, "MESSAGE_INTERVAL")
            assert mi.message_id == msg_id
            intervals.append(mi.interval_us)
        assert intervals == [250_000, -1, 0]  # 4 Hz; off; no such message
    finally:
        mock.stop()


# --- row: SYS_STATUS geofence health bit ---------------------------------------------------
def test_copter_sys_status_geofence_healthy(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    client.heartbeat()
    st = client.wait_msg("SYS_STATUS", timeout_s=2.0)
    assert st.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    assert not st.onboard_control_sensors_present & M.MAV_SYS_STATUS_GEOFENCE  # FENCE_ENABLE 0
    client.conn.mav.param_set_send(1, 1, b"FENCE_ENABLE", 1.0, M.MAV_PARAM_TYPE_INT8)
    client.wait_msg("PARAM_VALUE", lambda m: m.param_id == "FENCE_ENABLE")
    st = client.wait_msg("SYS_STATUS", timeout_s=2.0)
    assert st.onboard_control_sensors_present & M.MAV_SYS_STATUS_GEOFENCE
    assert st.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE  # no breach


# --- row: ArduPilot arming in STABILIZE / ALT_HOLD before a position estimate -------------
@pytest.mark.parametrize(("mode", "allowed"), [(0, True), (2, True), (4, False), (5, False)])
def test_copter_arming_needs_position_only_in_gps_modes(mode, allowed, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock("ardupilot", ready_delay_s=30.0)
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(0.5)
        set_mode(client, mock, mode)
        result = arm(client)
        if allowed:
            assert result == M.MAV_RESULT_ACCEPTED and mock.truth().armed
        else:
            assert result == M.MAV_RESULT_FAILED and not mock.truth().armed
            assert any("Need Position Estimate" in t for t in client.texts())
    finally:
        mock.stop()


# --- row: ArduPilot system_status while landed; POSITION_TARGET_LOCAL_NED type_mask -------
def test_copter_system_status_and_target_mask(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    client.heartbeat()
    client.pump(2.2)
    set_mode(client, copter, 4)
    assert arm(client) == M.MAV_RESULT_ACCEPTED
    hb = client.wait_msg("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == M.MAV_STATE_STANDBY  # armed, on the ground
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0)
    client.wait_ack(M.MAV_CMD_NAV_TAKEOFF)
    pt = client.wait_msg("POSITION_TARGET_LOCAL_NED")
    assert pt.type_mask == 3576  # TakeOff sub-mode: position only
    pump_until(client, copter, lambda t: t.position_ned_m[2] < -4.9, 10.0)
    hb = client.wait_msg("HEARTBEAT")
    assert hb.system_status == M.MAV_STATE_ACTIVE
    masks = {}
    for name, mask in (("posvelaccel", 3072), ("velaccel", 3527), ("accel", 3135)):
        for _ in range(5):
            client.setpoint((0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), type_mask=mask)
            client.pump(0.1)
        client.received.clear()
        masks[name] = client.wait_msg("POSITION_TARGET_LOCAL_NED").type_mask
    assert masks == {"posvelaccel": 3072, "velaccel": 3079, "accel": 3135}


# --- row: PX4 OFFBOARD base_mode ---------------------------------------------------------------
def test_px4_offboard_base_mode_has_auto_enabled(px4, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(px4)
    client.heartbeat()
    client.pump(1.2)
    assert set_mode(client, px4, 6) == M.MAV_RESULT_ACCEPTED
    client.received.clear()
    hb = client.wait_msg("HEARTBEAT", timeout_s=2.0)
    assert hb.custom_mode == 6 << 16
    assert hb.base_mode & M.MAV_MODE_FLAG_AUTO_ENABLED
    assert hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED


# --- row: PX4 in-air disarm -----------------------------------------------------------------
def test_px4_in_air_disarm_is_temporarily_rejected(px4, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(px4)
    px4_airborne(client, px4, 4.0)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    ack = client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    client.pump(1.0)
    t = px4.truth()
    assert t.armed and t.position_ned_m[2] == pytest.approx(-4.0, abs=0.15)  # still flying


# --- self-disarm on the ground (COM_DISARM_PRFLT / COM_DISARM_LAND / DISARM_DELAY) ----------
@pytest.mark.parametrize(("kind", "param", "value"), [
    ("px4", "COM_DISARM_PRFLT", 4.0), ("ardupilot", "DISARM_DELAY", 4.0),
])  # fmt: skip
def test_self_disarm_on_the_ground_follows_its_parameter(kind, param, value, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind, params={param: value})
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(2.2)
        if kind == "ardupilot":
            set_mode(client, mock, 4)
        assert arm(client) == M.MAV_RESULT_ACCEPTED
        t0 = mock.sim_time_s()
        pump_until(client, mock, lambda t: not t.armed, 15.0)
        assert mock.sim_time_s() - t0 == pytest.approx(value, abs=0.3)
    finally:
        mock.stop()


def test_px4_disarms_com_disarm_land_after_landing(px4, mav_client) -> None:  # type: ignore[no-untyped-def]
    px4.params.set("COM_DISARM_LAND", 3.0)
    client = mav_client(px4)
    px4_airborne(client, px4, 2.0)
    client.command(M.MAV_CMD_NAV_LAND)
    assert client.wait_ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    pump_until(client, px4, lambda t: t.landed, 20.0)
    landed_at = px4.sim_time_s()
    pump_until(client, px4, lambda t: not t.armed, 10.0)
    assert px4.sim_time_s() - landed_at == pytest.approx(3.0, abs=0.3)


# --- autonomous modes: RTL flies home ----------------------------------------------------------
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_rtl_climbs_returns_and_lands_at_home(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        client = mav_client(mock)
        if kind == "px4":
            px4_airborne(client, mock, 5.0)
            assert _reposition(client, 25.0, 10.0, 5.0) == M.MAV_RESULT_ACCEPTED
            return_alt = mock.params.get("RTL_RETURN_ALT")
        else:
            copter_airborne(client, mock, 5.0)
            assert _reposition(client, 25.0, 10.0, 5.0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == 0
            return_alt = mock.params.get("RTL_ALT") / 100.0
        pump_until(client, mock, lambda t: math.dist(t.position_ned_m, (25, 10, -5)) < 0.3, 30)
        client.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert client.wait_ack(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED
        top = 0.0
        far = True
        for _ in range(1500):
            client.pump(0.1)
            t = mock.truth()
            top = max(top, -t.position_ned_m[2])
            if far and math.hypot(*t.position_ned_m[:2]) < 20.0:
                far = False
                assert -t.position_ned_m[2] > return_alt - 0.5  # returned at the RTL altitude
            if not t.armed:
                break
        t = mock.truth()
        assert not t.armed and t.landed
        assert math.hypot(*t.position_ned_m[:2]) < 0.3
        assert top == pytest.approx(return_alt, abs=0.5)
    finally:
        mock.stop()


# --- bad input: refused with a reason, never flown -------------------------------------------
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_bad_mission_items_are_refused_naming_the_field(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        client = mav_client(mock)
        client.heartbeat()
        for x, z, result, word in (
            (2**31 - 1, 5.0, M.MAV_MISSION_INVALID_PARAM5_X, "latitude"),
            (473_977_420, math.nan, M.MAV_MISSION_INVALID_PARAM7, "altitude"),
        ):
            client.conn.mav.mission_count_send(1, 1, 1, 0)
            client.wait_msg("MISSION_REQUEST_INT")
            client.conn.mav.mission_item_int_send(
                1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0,
                0, 0, x, 85_455_940, z,
            )  # fmt: skip
            assert client.wait_msg("MISSION_ACK").type == result
            assert any(word in t for t in client.texts())
        assert mock.mission.count() == (1 if kind == "ardupilot" else 0)
    finally:
        mock.stop()


def test_copter_nan_attitude_target_stops_instead_of_flying_nan(copter, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(copter)
    copter_airborne(client, copter, 5.0)
    for q, thrust in (((math.nan, 0.0, 0.0, 0.0), 0.5), ((1.0, 0.0, 0.0, 0.0), math.nan)):
        client.conn.mav.set_attitude_target_send(0, 1, 1, 0b00000111, q, 0, 0, 0, thrust)
        client.pump(1.0)
        t = copter.truth()
        assert all(math.isfinite(v) for v in (*t.position_ned_m, *t.velocity_ned_m_s))
        assert math.dist(t.position_ned_m, (0.0, 0.0, -5.0)) < 0.2  # stopped and held


def test_px4_reposition_with_unused_int32_max_keeps_the_position(px4, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(px4)
    px4_airborne(client, px4, 5.0)
    client.conn.mav.command_int_send(
        1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0,
        math.nan, 2**31 - 1, 2**31 - 1, 9.0,
    )  # fmt: skip
    assert client.wait_ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_ACCEPTED
    pump_until(client, px4, lambda t: abs(t.position_ned_m[2] + 9.0) < 0.1, 15.0)
    assert math.hypot(*px4.truth().position_ned_m[:2]) < 0.1  # only the altitude changed

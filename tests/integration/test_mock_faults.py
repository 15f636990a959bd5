"""Each injected fault of sitl_mocks shows its effect; every one is seeded and reproducible."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from sitl_mocks import ArduPilotMock, Faults, MockOptions, Px4Mock, ScheduledFault

M = mavutil.mavlink
AIRBORNE = MockOptions(start_airborne=True, start_position_ned_m=(0.0, 0.0, -10.0))


def _px4(faults: Faults | None = None, options: MockOptions | None = None) -> Px4Mock:
    return Px4Mock(options=options, faults=faults, manual_clock=True).start()


def _count(client, mtype: str) -> int:  # type: ignore[no-untyped-def]
    return sum(1 for m in client.received if m.get_type() == mtype)


def test_uplink_loss_is_seeded_and_reproducible(mav_client) -> None:  # type: ignore[no-untyped-def]
    def dropped(seed: int) -> int:
        mock = _px4(Faults(loss_up=0.3), MockOptions(seed=seed))
        try:
            client = mav_client(mock)
            for _ in range(200):
                client.heartbeat()
                client.pump(0.01)
            stats = mock.stats()
            assert stats["rx_msgs"] + stats["rx_dropped"] == 200
            return stats["rx_dropped"]
        finally:
            mock.stop()

    first = dropped(7)
    assert 35 < first < 85  # about 30 % of 200
    assert dropped(7) == first
    assert dropped(8) != first


def test_downlink_loss_drops_telemetry(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4(Faults(loss_down=0.5))
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(2.0)
        n = _count(client, "LOCAL_POSITION_NED")
        assert 30 < n < 70  # of 100 sent at 50 Hz
        assert mock.stats()["tx_dropped"] > 0
    finally:
        mock.stop()


def test_latency_delays_both_directions(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4(Faults(latency_s=0.2, jitter_s=0.05))
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(0.5)
        t0 = mock.now()
        client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        client.wait_ack(M.MAV_CMD_REQUEST_MESSAGE)
        rtt = mock.now() - t0
        assert 0.39 <= rtt <= 0.52  # 2 x 0.2 s + up to 2 x 0.05 s jitter
    finally:
        mock.stop()


def test_gusts_push_the_vehicle_and_are_seeded() -> None:
    def excursion(seed: int, gust_m_s: float) -> float:
        opts = MockOptions(seed=seed, start_airborne=True, start_position_ned_m=(0, 0, -10))
        mock = _px4(Faults(gust_m_s=gust_m_s), opts)
        try:
            worst = 0.0
            for _ in range(500):
                mock.advance(0.02)
                worst = max(worst, math.dist(mock.truth().position_ned_m, (0.0, 0.0, -10.0)))
            return worst
        finally:
            mock.stop()

    assert excursion(3, 0.0) < 1e-3
    gusty = excursion(3, 6.0)
    assert 0.01 < gusty < 2.0  # pushed, but held
    assert excursion(3, 6.0) == gusty


def test_position_jump_resets_estimate_and_counter(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4(options=AIRBORNE)
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(1.0)
        odo0 = client.wait_msg("ODOMETRY")
        mock.inject("position_jump", offset_ned_m=(3.0, 0.0, 0.0))
        odo1 = client.wait_msg("ODOMETRY", lambda m: m.reset_counter != odo0.reset_counter)
        assert odo1.reset_counter == (odo0.reset_counter + 1) % 256
        assert odo1.x == pytest.approx(odo0.x + 3.0, abs=0.05)
        lpos = client.wait_msg("LOCAL_POSITION_NED")
        assert lpos.x == pytest.approx(3.0, abs=0.05)
        client.pump(3.0)
        assert mock.truth().position_ned_m[0] == pytest.approx(0.0, abs=0.05)  # Hold shifted too
    finally:
        mock.stop()


def test_position_jump_in_offboard_moves_the_real_vehicle(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4(options=AIRBORNE)
    try:
        client = mav_client(mock)
        for _ in range(60):
            client.setpoint((0.0, 0.0, -10.0))
            client.pump(0.02)
        client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
        mock.inject("position_jump", offset_ned_m=(2.0, 0.0, 0.0))
        for _ in range(300):
            client.setpoint((0.0, 0.0, -10.0))
            client.pump(0.02)
        assert mock.truth().mode == "OFFBOARD"
        assert mock.truth().position_ned_m[0] == pytest.approx(-2.0, abs=0.1)
    finally:
        mock.stop()


def test_pilot_takeover_px4_leaves_offboard_for_good(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4(Faults(schedule=(ScheduledFault(2.0, "pilot_takeover"),)), AIRBORNE)
    try:
        client = mav_client(mock)
        for _ in range(60):
            client.setpoint((0.0, 0.0, -10.0))
            client.pump(0.02)
        client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
        client.pump(0.02)
        assert mock.truth().mode == "OFFBOARD"
        for _ in range(100):  # the stream continues; t passes 2 s
            client.setpoint((5.0, 0.0, -10.0))
            client.pump(0.02)
        tr = mock.truth()
        assert tr.mode == "POSCTL"  # the pilot's choice sticks despite the stream
        hb = client.wait_msg("HEARTBEAT", timeout_s=1.1)
        assert hb.custom_mode == 3 << 16
        x = tr.position_ned_m[0]
        client.pump(2.0)
        assert abs(mock.truth().position_ned_m[2] + 10.0) < 0.6  # RC present: holds altitude
        assert mock.truth().position_ned_m[0] < x + 1.5
    finally:
        mock.stop()


def test_pilot_takeover_ardupilot_switches_to_loiter(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = ArduPilotMock(options=AIRBORNE, manual_clock=True).start()
    try:
        client = mav_client(mock)
        client.conn.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        client.pump(0.1)
        assert mock.truth().mode == "GUIDED"
        mock.inject("pilot_takeover")
        client.pump(1.1)
        assert mock.truth().mode == "LOITER"
        assert client.wait_msg("HEARTBEAT", timeout_s=1.1).custom_mode == 5
    finally:
        mock.stop()


def test_link_cut_and_restore(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4(options=AIRBORNE)
    try:
        client = mav_client(mock)
        for _ in range(60):
            client.setpoint((0.0, 0.0, -10.0))
            client.pump(0.02)
        client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
        client.pump(0.05)
        mock.inject("link_cut")
        client.drain()
        client.received.clear()
        for _ in range(75):  # 1.5 s of setpoints into the void
            client.setpoint((0.0, 0.0, -10.0))
            client.pump(0.02)
        assert not client.received  # nothing comes down
        assert mock.truth().mode == "POSCTL"  # nothing went up: offboard loss failsafe
        mock.inject("link_restore")
        client.setpoint((0.0, 0.0, -10.0))
        client.pump(0.05)
        assert mock.truth().mode == "OFFBOARD"
        assert client.wait_msg("HEARTBEAT", timeout_s=1.1) is not None
    finally:
        mock.stop()


def test_scheduled_link_cut_with_duration(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4(Faults(schedule=(ScheduledFault(1.0, "link_cut", duration_s=2.0),)))
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(1.05)
        client.received.clear()
        client.pump(1.9)
        assert not client.received
        client.pump(0.2)
        assert client.received
    finally:
        mock.stop()


def test_reboot_goes_silent_and_restarts_boot_time(mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = _px4()
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(3.0)
        client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM)
        client.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
        assert client.wait_ack(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN).result == M.MAV_RESULT_DENIED
        client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM)
        client.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
        assert client.wait_ack(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN).result == M.MAV_RESULT_ACCEPTED
        client.drain()
        client.received.clear()
        client.pump(1.4)
        assert not client.received and mock.truth().rebooting
        st = client.wait_msg("SYSTEM_TIME", timeout_s=1.5)
        assert st.time_boot_ms < 1500  # boot clock restarted
        assert mock.now() < 1.5 < mock.sim_time_s()
        assert not mock.truth().armed
    finally:
        mock.stop()


def test_injected_reboot_in_flight_drops_the_vehicle() -> None:
    mock = _px4(options=AIRBORNE)
    try:
        mock.advance(0.5)
        mock.inject("reboot")
        mock.advance(1.0)
        assert mock.truth().velocity_ned_m_s[2] > 5.0  # motors off: falling
        tr = mock.wait_until(lambda t: t.landed, timeout_s=5.0)
        assert not tr.armed and tr.mode == "HOLD"
    finally:
        mock.stop()


@pytest.mark.parametrize("cls", [Px4Mock, ArduPilotMock])
def test_refuse_mode_and_refuse_arm(cls, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = cls(faults=Faults(refuse_mode=True, refuse_arm=True), manual_clock=True).start()
    try:
        client = mav_client(mock)
        client.heartbeat()
        client.pump(2.5)
        mode_before = mock.truth().mode
        client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        assert client.wait_ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_DENIED
        assert mock.truth().mode == mode_before
        client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        result = client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result
        assert result in (M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED)
        assert not mock.truth().armed
        assert any("injected fault" in t for t in client.texts())
    finally:
        mock.stop()


def _hover_samples(mav_client, wander: float, seed: int) -> list[tuple[float, float]]:  # type: ignore[no-untyped-def]
    """(horizontal offset from the hold point [m], reported horizontal speed [m/s]) of
    LOCAL_POSITION_NED over 30 s of PX4-mock hover, after 5 s."""
    opts = MockOptions(start_airborne=True, start_position_ned_m=(0.0, 0.0, -10.0), seed=seed)
    mock = _px4(Faults(wander_m_s=wander), opts)
    try:
        client = mav_client(mock)
        client.heartbeat()  # the udpin mock learns where to send
        client.pump(5.0)
        out = []
        for _ in range(300):
            for m in client.pump(0.1):
                if m.get_type() == "LOCAL_POSITION_NED":
                    out.append((math.hypot(m.x, m.y), math.hypot(m.vx, m.vy)))
        return out
    finally:
        mock.stop()


def test_hover_is_still_without_wander(mav_client) -> None:  # type: ignore[no-untyped-def]
    samples = _hover_samples(mav_client, 0.0, 0)
    assert len(samples) > 1000
    assert max(o for o, _ in samples) < 0.01
    assert max(s for _, s in samples) < 0.01


def test_wander_is_like_px4_sih_hover_and_seeded(mav_client) -> None:  # type: ignore[no-untyped-def]
    """PX4 SIH in hover: about +-0.5 m off the setpoint at a reported 0.2-0.7 m/s (its
    estimate's velocity is biased; shared/data/conformance/README.md)."""
    samples = _hover_samples(mav_client, 0.3, 3)
    offsets = sorted(o for o, _ in samples)
    speeds = sorted(s for _, s in samples)
    assert 0.2 <= offsets[int(0.95 * len(offsets))] <= 1.0
    assert 0.1 <= speeds[len(speeds) // 2] <= 0.6
    assert _hover_samples(mav_client, 0.3, 3) == samples  # same seed, same wander
    assert _hover_samples(mav_client, 0.3, 4) != samples

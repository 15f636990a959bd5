"""MAVSDK (C++ MAVLink, python binding) as a real third-party client of both mocks: action,
mission_raw, param and telemetry health, each checked by what the vehicle does; missions
uploaded by MAVSDK download identically with pymavlink and vice versa.

Wall clock (MAVSDK's own timeouts), mocks sped up; waits are bounded in wall time but the
assertions are about positions and protocol contents, not about timing. ArduPilot is driven
by MAVSDK's action, mission_raw and param plugins too (DESIGN.md: against real ArduPilot SITL
MAVSDK's action/telemetry failed over tcpout; the classic flows are in the pymavlink tests).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock
from tests.integration._surface import (
    FIELDS,
    HOME_ALT,
    as_reported,
    download,
    home_item,
    item,
    offset_deg,
)
from tests.integration._surface import upload as pymavlink_upload

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

pytestmark = [pytest.mark.mavsdk, pytest.mark.realtime]

SPEEDUP = 4.0
WP = 16


def _wait(cond: Callable[[], Any], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


class Sdk:
    """One MAVSDK instance connected to a mock; plugins destroyed on close."""

    def __init__(self, mock: Any) -> None:
        self.sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        kind = mock.link_description.split(":", 1)[0]
        url = (
            f"udpout://127.0.0.1:{mock.port}"
            if kind == "udpin"
            else (f"tcpout://127.0.0.1:{mock.port}")
        )
        assert int(self.sdk.add_any_connection(url)) == 0, url
        self.system = self.sdk.first_autopilot(10.0)
        assert self.system is not None, "MAVSDK did not discover the mock"
        self._plugins: list[Any] = []

    def plugin(self, cls: Any) -> Any:
        p = cls(self.system)
        self._plugins.append(p)
        return p

    def close(self) -> None:
        for p in reversed(self._plugins):
            p.destroy()
        self.system.destroy() if hasattr(self.system, "destroy") else None
        self.sdk.destroy()


@pytest.fixture
def px4() -> Iterator[Px4Mock]:
    with Px4Mock(options=MockOptions(speedup=SPEEDUP, seed=3)) as mock:
        yield mock


@pytest.fixture
def copter() -> Iterator[ArduPilotMock]:
    with ArduPilotMock(options=MockOptions(speedup=SPEEDUP, seed=3)) as mock:
        yield mock


def _raw(d: dict[str, Any]) -> MissionItem:
    return MissionItem(**{f: d[f] for f in FIELDS})


def _dict(it: Any) -> dict[str, Any]:
    return {f: getattr(it, f) for f in FIELDS}


def test_px4_action_flow_moves_the_vehicle(px4: Px4Mock) -> None:
    s = Sdk(px4)
    try:
        telemetry, action = s.plugin(Telemetry), s.plugin(Action)
        _wait(telemetry.health_all_ok, 10.0, "health_all_ok")
        action.set_takeoff_altitude(5.0)
        action.set_return_to_launch_altitude(8.0)  # RTL_RETURN_ALT
        assert px4.params.get("RTL_RETURN_ALT") == pytest.approx(8.0)
        action.arm()
        action.takeoff()
        px4.wait_until(lambda t: t.mode == "HOLD" and abs(t.position_ned_m[2] + 5.0) < 0.15, 15.0)
        lat, lon = offset_deg(40.0, 0.0)
        action.goto_location(lat, lon, HOME_ALT + 6.0, 0.0)
        _wait(lambda: px4.truth().position_ned_m[0] > 10.0, 10.0, "the goto leg")
        v_before = px4.truth().velocity_ned_m_s[0]
        action.set_current_speed(2.0)  # MAV_CMD_DO_CHANGE_SPEED
        time.sleep(2.0 / SPEEDUP * 2)
        v_after = px4.truth().velocity_ned_m_s[0]
        assert v_before > 4.0 and v_after == pytest.approx(2.0, abs=0.3)
        px4.wait_until(lambda t: math.dist(t.position_ned_m, (40.0, 0.0, -6.0)) < 0.3, 40.0)
        action.return_to_launch()
        _wait(lambda: telemetry.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 3.0, "RTL")
        t = px4.wait_until(lambda t: not t.armed, 60.0)
        assert t.landed and math.hypot(*t.position_ned_m[:2]) < 0.3
    finally:
        s.close()


def test_copter_action_flow_moves_the_vehicle(copter: ArduPilotMock) -> None:
    """MAVSDK's action plugin on the ArduPilot mock: arm, takeoff (GUIDED + NAV_TAKEOFF),
    goto_location (DO_REPOSITION), set_current_speed (DO_CHANGE_SPEED), RTL to the ground.
    (DESIGN.md: against real ArduCopter SITL MAVSDK-Python 4.1's telemetry stayed NaN and its
    takeoff FAILED over tcpout; the mock serves what MAVSDK needs, so the flow is checked here.)"""
    s = Sdk(copter)
    try:
        telemetry, action = s.plugin(Telemetry), s.plugin(Action)
        _wait(lambda: copter.ready, 10.0, "EKF")
        _wait(lambda: telemetry.health().is_local_position_ok, 10.0, "MAVSDK local position")
        action.set_takeoff_altitude(5.0)
        action.arm()
        action.takeoff()
        copter.wait_until(
            lambda t: (
                abs(t.position_ned_m[2] + 5.0) < 0.2 and math.hypot(*t.velocity_ned_m_s) < 0.2
            ),
            30.0,
        )
        assert copter.truth().mode == "GUIDED"
        lat, lon = offset_deg(30.0, 0.0)
        action.goto_location(lat, lon, HOME_ALT + 6.0, 0.0)
        _wait(lambda: copter.truth().position_ned_m[0] > 8.0, 20.0, "the goto leg")
        action.set_current_speed(2.0)
        # WPNAV_ACCEL 2.5 m/s²: from ~6.5 m/s down to 2 takes ~8 m; at 22 m it cruises at 2 m/s
        copter.wait_until(lambda t: t.position_ned_m[0] > 22.0, 30.0)
        assert copter.truth().velocity_ned_m_s[0] == pytest.approx(2.0, abs=0.3)
        t = copter.wait_until(lambda t: math.dist(t.position_ned_m, (30.0, 0.0, -6.0)) < 0.3, 60.0)
        assert t.mode == "GUIDED"
        action.return_to_launch()
        _wait(lambda: telemetry.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5.0, "RTL")
        t = copter.wait_until(lambda t: not t.armed, 120.0)
        assert t.landed and math.hypot(*t.position_ned_m[:2]) < 0.5
    finally:
        s.close()


def test_px4_land_and_health(px4: Px4Mock) -> None:
    s = Sdk(px4)
    try:
        telemetry, action = s.plugin(Telemetry), s.plugin(Action)
        _wait(telemetry.health_all_ok, 10.0, "health_all_ok")
        h = telemetry.health()
        assert h.is_global_position_ok and h.is_home_position_ok and h.is_armable
        action.arm()
        action.takeoff()
        px4.wait_until(lambda t: t.mode == "HOLD" and not t.landed, 15.0)
        action.land()
        t = px4.wait_until(lambda t: not t.armed, 30.0)
        assert t.landed
    finally:
        s.close()


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_param_get_set_through_mavsdk(kind: str) -> None:
    cls = Px4Mock if kind == "px4" else ArduPilotMock
    with cls(options=MockOptions(speedup=SPEEDUP)) as mock:
        s = Sdk(mock)
        try:
            param = s.plugin(Param)
            if kind == "px4":
                assert param.get_param_float("MPC_XY_VEL_MAX") == pytest.approx(12.0)
                assert param.get_param_int("COM_OBL_RC_ACT") == 0
                param.set_param_int("COM_OBL_RC_ACT", 4)
                param.set_param_float("MPC_XY_CRUISE", 3.5)
                assert mock.params.get("COM_OBL_RC_ACT") == 4
                assert mock.params.get("MPC_XY_CRUISE") == pytest.approx(3.5)
            else:
                assert param.get_param_float("WPNAV_SPEED") == pytest.approx(1000.0)
                assert param.get_param_int("DISARM_DELAY") == 10
                param.set_param_float("WPNAV_SPEED", 500.0)
                param.set_param_int("DISARM_DELAY", 3)
                assert mock.params.get("WPNAV_SPEED") == 500.0
                assert mock.params.get("DISARM_DELAY") == 3
        finally:
            s.close()


def _mission(kind: str) -> list[dict[str, Any]]:
    body = [
        item(0, 22, alt_m=4.0),
        item(1, WP, 12.0, 0.0, 4.0),
        item(2, WP, 12.0, 6.0, 5.0, params=(0.5, 0.0, 0.0, 0.0)),
    ]
    if kind == "ardupilot":
        return [home_item(current=1)] + [dict(it, seq=it["seq"] + 1) for it in body]
    body[0]["current"] = 1  # MAVSDK insists on exactly one current item
    return body


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_mission_roundtrip_mavsdk_and_pymavlink(kind: str, mav_client) -> None:  # type: ignore[no-untyped-def]
    cls = Px4Mock if kind == "px4" else ArduPilotMock
    items = _mission(kind)
    # every field comes back; only the altitude frame is spelled the autopilot's way
    # (PX4 SIH: 3 -> 6, DESIGN.md; ArduPilot: _INT frames -> plain)
    with cls(options=MockOptions(speedup=SPEEDUP)) as mock:
        # MAVSDK uploads, pymavlink downloads
        s = Sdk(mock)
        try:
            s.plugin(MissionRaw).upload_mission([_raw(d) for d in items])
        finally:
            s.close()
        client = mav_client(mock)
        client.heartbeat()
        by_pymavlink = download(client)
        assert by_pymavlink == as_reported(kind, items)
        # pymavlink uploads another, MAVSDK downloads it
        other = [dict(d) for d in items]
        other[-1]["x"] += 1234
        other[-1]["z"] = 7.5
        client.conn.mav.mission_clear_all_send(1, 1, 0)
        client.wait_msg("MISSION_ACK")
        assert pymavlink_upload(client, other) == 0
        client.close()
        s = Sdk(mock)
        try:
            mission_raw = s.plugin(MissionRaw)
            got = [_dict(it) for it in mission_raw.download_mission()]
            assert got == as_reported(kind, other)
            mission_raw.clear_mission()
            assert mock.mission.count() == (1 if kind == "ardupilot" else 0)
        finally:
            s.close()


def test_px4_mission_raw_flown_in_auto(px4: Px4Mock) -> None:
    s = Sdk(px4)
    try:
        telemetry, action = s.plugin(Telemetry), s.plugin(Action)
        mission_raw = s.plugin(MissionRaw)
        _wait(telemetry.health_all_ok, 10.0, "health_all_ok")
        mission_raw.upload_mission([_raw(d) for d in _mission("px4")])
        action.arm()
        mission_raw.start_mission()
        _wait(lambda: telemetry.flight_mode() == FlightMode.MISSION, 3.0, "MISSION mode")
        track = []
        deadline = time.monotonic() + 30.0
        while not px4.mission.finished and time.monotonic() < deadline:
            track.append(px4.truth().position_ned_m)
            time.sleep(0.01)
        assert px4.mission.finished
        _wait(lambda: mission_raw.is_mission_finished(), 3.0, "MAVSDK: mission finished")
        assert min(math.dist(p, (12.0, 0.0, -4.0)) for p in track) < 2.05
        assert min(math.dist(p, (12.0, 6.0, -5.0)) for p in track) < 0.55
    finally:
        s.close()


def test_copter_mission_flown_after_pymavlink_takeoff(copter: ArduPilotMock, mav_client) -> None:  # type: ignore[no-untyped-def]
    """MAVSDK's mission_raw.start_mission (MAV_CMD_MISSION_START) on a copter in the air."""
    from tests.integration._surface import M, arm, pump_until, set_mode

    client = mav_client(copter)
    client.heartbeat()
    _wait(lambda: copter.ready, 5.0, "EKF")
    assert set_mode(client, copter, 4) == M.MAV_RESULT_ACCEPTED
    assert arm(client) == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0)
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    pump_until(client, copter, lambda t: t.position_ned_m[2] < -3.9, 20.0)
    client.close()
    s = Sdk(copter)
    try:
        mission_raw = s.plugin(MissionRaw)
        mission_raw.upload_mission([_raw(d) for d in _mission("ardupilot")])
        mission_raw.start_mission()
        assert copter.truth().mode == "AUTO"
        copter.wait_until(lambda t: copter.mission.finished, 30.0)
        t = copter.truth()
        assert math.dist(t.position_ned_m, (12.0, 6.0, -5.0)) < 0.3
    finally:
        s.close()

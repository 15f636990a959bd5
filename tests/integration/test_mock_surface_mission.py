"""Mission protocol of both mocks with pymavlink (manual clock, real loopback sockets):
upload, download, clear, set current, MISSION_CURRENT, MISSION_ITEM_REACHED, and a mission
flown in AUTO (PX4 AUTO.MISSION, Copter AUTO), asserting the vehicle's motion."""

from __future__ import annotations

import itertools
import math
import struct

import pytest

from tests.integration._surface import (
    FIELDS,
    M,
    arm,
    as_reported,
    copter_airborne,
    download,
    home_item,
    item,
    make_mock,
    pump_until,
    px4_airborne,
    set_mode,
    upload,
)

WP = M.MAV_CMD_NAV_WAYPOINT


@pytest.fixture(params=["px4", "ardupilot"])
def mock(request):  # type: ignore[no-untyped-def]
    m = make_mock(request.param)
    yield m
    m.stop()


def _items(kind: str) -> list[dict]:
    body = [
        item(0, M.MAV_CMD_NAV_TAKEOFF, alt_m=5.0),
        item(1, WP, 10.0, 0.0, 5.0),
        item(2, WP, 10.0, 8.0, 6.0, params=(1.0, 0.5, 0.0, 0.0)),
        item(3, WP, 0.0, 8.0, 6.0),
    ]
    if kind == "ardupilot":
        return [home_item()] + [dict(it, seq=it["seq"] + 1) for it in body]
    return body


def test_upload_download_roundtrip_and_clear(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(2.2)
    kind = mock.AUTOPILOT_NAME
    items = _items(kind)
    items[0]["current"] = 1  # the current item (0 after an upload; ArduPilot: home)
    assert upload(client, items) == M.MAV_MISSION_ACCEPTED
    assert ("Flight plan received" in client.texts()) == (kind == "ardupilot")
    got = download(client)
    assert got == as_reported(kind, items)  # every field, ArduPilot's home as item 0 too
    assert [g["frame"] for g in got[-3:]] == [6 if kind == "px4" else 3] * 3
    # the other altitude-frame spelling comes back the same way
    client.conn.mav.mission_clear_all_send(1, 1, 0)
    client.wait_msg("MISSION_ACK")
    int_items = [dict(it, frame={3: 6}.get(it["frame"], it["frame"])) for it in items]
    assert upload(client, int_items) == M.MAV_MISSION_ACCEPTED
    assert download(client) == got
    # MISSION_CURRENT: total follows the mission
    cur = client.wait_msg("MISSION_CURRENT", timeout_s=1.5)
    assert cur.total == len(items)
    # clear
    client.conn.mav.mission_clear_all_send(1, 1, 0)
    assert client.wait_msg("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    after = download(client)
    if kind == "ardupilot":
        assert [it["seq"] for it in after] == [0]  # home stays as item 0
        assert after[0]["x"] == items[0]["x"] and after[0]["frame"] == M.MAV_FRAME_GLOBAL
    else:
        assert after == []


def test_fence_and_rally_lists_are_separate(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.5)
    rally = [dict(item(0, M.MAV_CMD_NAV_RALLY_POINT, 20.0, 5.0, 10.0), mission_type=2)]
    assert upload(client, rally, mission_type=2) == M.MAV_MISSION_ACCEPTED
    assert download(client, mission_type=2) == as_reported(mock.AUTOPILOT_NAME, rally)
    assert download(client, mission_type=1) == []  # fence: empty, answered (MAVProxy fence list)
    mission = download(client, mission_type=0)
    assert len(mission) == (1 if mock.AUTOPILOT_NAME == "ardupilot" else 0)


def test_download_bad_seq_and_upload_out_of_order(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.2)
    client.conn.mav.mission_request_int_send(1, 1, 7, 0)
    assert client.wait_msg("MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE
    # an upload answered with the wrong seq gets the expected one requested again
    client.conn.mav.mission_count_send(1, 1, 2, 0)
    assert client.wait_msg("MISSION_REQUEST_INT").seq == 0
    it = item(1, WP, 5.0, 0.0)
    client.conn.mav.mission_item_int_send(1, 1, 1, it["frame"], WP, 0, 1, 0, 0, 0, 0,
                                          it["x"], it["y"], 5.0, 0)  # fmt: skip
    assert client.wait_msg("MISSION_REQUEST_INT").seq == 0
    assert mock.stats()["mission_item_out_of_sequence"] == 1


def test_upload_retries_then_cancels_when_the_client_goes_quiet(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.2)
    client.conn.mav.mission_count_send(1, 1, 3, 0)
    client.pump(4.0)
    requests = [m for m in client.received if m.get_type() == "MISSION_REQUEST_INT"]
    assert [r.seq for r in requests] == [0] * 6  # first request + 5 retries
    acks = [m for m in client.received if m.get_type() == "MISSION_ACK"]
    assert acks and acks[-1].type == M.MAV_MISSION_OPERATION_CANCELLED


def _fly_auto(mock, client) -> list:  # type: ignore[no-untyped-def]
    kind = mock.AUTOPILOT_NAME
    assert upload(client, _items(kind)) == M.MAV_MISSION_ACCEPTED
    if kind == "px4":
        client.heartbeat()
        client.pump(1.2)
        assert set_mode(client, mock, 4, 4) == M.MAV_RESULT_ACCEPTED  # AUTO.MISSION
        assert arm(client) == M.MAV_RESULT_ACCEPTED  # arming in Mission takes off
    else:
        copter_airborne(client, mock, 3.0)
        assert set_mode(client, mock, 3) == M.MAV_RESULT_ACCEPTED  # AUTO
    track = []
    for _ in range(600):
        client.pump(0.1)
        track.append(mock.truth().position_ned_m)
        if mock.mission.finished:
            break
    client.pump(1.0)
    return track


def test_auto_flies_the_mission_and_reports_progress(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.2)
    track = _fly_auto(mock, client)
    kind = mock.AUTOPILOT_NAME
    first = 1 if kind == "ardupilot" else 0
    reached = [m.seq for m in client.received if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [first, first + 1, first + 2, first + 3]
    currents = {m.seq for m in client.received if m.get_type() == "MISSION_CURRENT"}
    assert {first + 1, first + 2, first + 3} <= currents
    # the vehicle passed each waypoint within the acceptance radius (NAV_ACC_RAD 2 m /
    # WPNAV_RADIUS 2 m; item 2 asks for 0.5 m) and ends holding at the last one
    goals = [(10.0, 0.0, -5.0), (10.0, 8.0, -6.0), (0.0, 8.0, -6.0)]
    radii = [2.0, 0.5, 2.0]
    for goal, radius in zip(goals, radii, strict=True):
        best = min(math.dist(p, goal) for p in track)
        assert best <= radius + 0.05, (goal, best)
    t = mock.truth()
    assert math.dist(t.position_ned_m, goals[-1]) < 0.3
    assert t.mode == ("MISSION" if kind == "px4" else "AUTO")
    assert t.armed and not t.landed
    assert mock.mission.msg_mission_current().mission_state == M.MISSION_STATE_COMPLETE
    # straight legs at the cruise speed: peak speed is the parameter, not the physics limit
    cruise = (
        mock.params.get("MPC_XY_CRUISE")
        if kind == "px4"
        else (mock.params.get("WPNAV_SPEED") / 100.0)
    )
    steps = [math.dist(a[:2], b[:2]) / 0.1 for a, b in itertools.pairwise(track)]
    assert max(steps) <= cruise * 1.15


def test_set_current_jumps_during_auto(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.2)
    kind = mock.AUTOPILOT_NAME
    first = 1 if kind == "ardupilot" else 0
    assert upload(client, _items(kind)) == M.MAV_MISSION_ACCEPTED
    if kind == "px4":
        client.pump(1.2)
        assert set_mode(client, mock, 4, 4) == M.MAV_RESULT_ACCEPTED
        assert arm(client) == M.MAV_RESULT_ACCEPTED
    else:
        copter_airborne(client, mock, 5.0)
        assert set_mode(client, mock, 3) == M.MAV_RESULT_ACCEPTED
    pump_until(client, mock, lambda t: mock.mission.current_seq == first + 1, 20.0)
    client.pump(0.5)  # on the way to item first + 1
    client.conn.mav.mission_set_current_send(1, 1, first + 3)  # straight to the last item
    cur = client.wait_msg("MISSION_CURRENT", lambda m: m.seq == first + 3)
    assert cur.seq == first + 3
    pump_until(client, mock, lambda t: math.dist(t.position_ned_m, (0.0, 8.0, -6.0)) < 0.5, 40.0)
    client.pump(1.0)
    reached = [m.seq for m in client.received if m.get_type() == "MISSION_ITEM_REACHED"]
    assert first + 1 not in reached and first + 2 not in reached  # skipped
    assert first + 3 in reached


def test_auto_refusals(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(2.2)
    if mock.AUTOPILOT_NAME == "px4":
        # no mission: AUTO.MISSION is not available
        assert set_mode(client, mock, 4, 4) == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert mock.truth().mode == "HOLD"
        return
    assert set_mode(client, mock, 3) == M.MAV_RESULT_FAILED
    assert any("Mode change to AUTO failed: init failed" in t for t in client.texts())
    # armed on the ground with a mission that does not start with a takeoff
    items = [home_item(), item(1, WP, 5.0, 0.0, 5.0)]
    assert upload(client, items) == M.MAV_MISSION_ACCEPTED
    assert set_mode(client, mock, 0) == M.MAV_RESULT_ACCEPTED  # STABILIZE
    assert arm(client) == M.MAV_RESULT_ACCEPTED
    assert set_mode(client, mock, 3) == M.MAV_RESULT_FAILED
    assert any("Missing Takeoff Cmd" in t for t in client.texts())


def test_mission_land_item_lands_and_disarms(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.2)
    kind = mock.AUTOPILOT_NAME
    body = [item(0, WP, 6.0, 0.0, 4.0), item(1, M.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0)]
    if kind == "ardupilot":
        items = [home_item()] + [dict(it, seq=it["seq"] + 1) for it in body]
        copter_airborne(client, mock, 4.0)
        assert upload(client, items) == M.MAV_MISSION_ACCEPTED
        assert set_mode(client, mock, 3) == M.MAV_RESULT_ACCEPTED
    else:
        px4_airborne(client, mock, 4.0)
        assert upload(client, body) == M.MAV_MISSION_ACCEPTED
        assert set_mode(client, mock, 4, 4) == M.MAV_RESULT_ACCEPTED
    t = pump_until(client, mock, lambda t: not t.armed, timeout_s=60.0)
    assert t.landed
    assert math.dist(t.position_ned_m[:2], (6.0, 0.0)) < 0.3  # landed at the last waypoint


def test_mission_persists_across_reboot(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.5)
    items = _items(mock.AUTOPILOT_NAME)
    assert upload(client, items) == M.MAV_MISSION_ACCEPTED
    mock.inject("reboot")
    client.pump(2.5)
    got = download(client)
    assert [(g["command"], g["x"], g["y"]) for g in got] == [
        (i["command"], i["x"], i["y"]) for i in items
    ]
    assert set(FIELDS) == set(got[0])


def test_float_mission_item_and_request_for_old_clients(mock, mav_client) -> None:  # type: ignore[no-untyped-def]
    """MISSION_ITEM (float32 lat/lon) answers and MISSION_REQUEST downloads still work."""
    client = mav_client(mock)
    client.heartbeat()
    client.pump(0.2)
    items = _items(mock.AUTOPILOT_NAME)
    conn = client.conn
    conn.mav.mission_count_send(1, 1, len(items), 0)
    for _ in items:
        req = client.wait_msg("MISSION_REQUEST_INT")
        it = items[req.seq]
        conn.mav.mission_item_send(
            1, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
            it["param1"], it["param2"], it["param3"], it["param4"], it["x"] / 1e7, it["y"] / 1e7,
            it["z"], 0,
        )  # fmt: skip
    assert client.wait_msg("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    stored = mock.mission.item(2)

    def f32_e7(v: int) -> int:  # what survives a float32 lat/lon, as degE7
        return round(struct.unpack("<f", struct.pack("<f", v / 1e7))[0] * 1e7)

    assert (stored.x, stored.y) == (f32_e7(items[2]["x"]), f32_e7(items[2]["y"]))
    conn.mav.mission_request_send(1, 1, 2, 0)
    got = client.wait_msg("MISSION_ITEM", lambda m: m.seq == 2)
    assert got.x == pytest.approx(items[2]["x"] / 1e7, abs=1e-5)  # float32 resolution
    assert got.command == items[2]["command"]

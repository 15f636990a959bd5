"""Helpers for the mock-surface tests: pymavlink mission transfers and flight steps.

Everything runs against manual-clock mocks over real loopback sockets (see conftest.py);
waits are in sim time.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink import mavutil

from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock

M = mavutil.mavlink
FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")  # fmt: skip
HOME_LAT, HOME_LON, HOME_ALT = 47.397742, 8.545594, 488.0  # MockOptions defaults


def make_mock(kind: str, **options: Any) -> Px4Mock | ArduPilotMock:
    cls = Px4Mock if kind == "px4" else ArduPilotMock
    return cls(options=MockOptions(**options), manual_clock=True).start()


def offset_deg(north_m: float, east_m: float) -> tuple[float, float]:
    """(lat, lon) of a point north/east of the mocks' default home (flat earth, as the mock)."""
    r = 6_378_137.0
    lat = HOME_LAT + math.degrees(north_m / r)
    lon = HOME_LON + math.degrees(east_m / (r * math.cos(math.radians(HOME_LAT))))
    return lat, lon


def item(seq: int, command: int, north_m: float = 0.0, east_m: float = 0.0, alt_m: float = 5.0,
         frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT, params: tuple[float, ...] = (0, 0, 0, 0),
         current: int = 0) -> dict[str, Any]:  # fmt: skip
    """A MISSION_ITEM_INT's fields (lat/lon from north/east metres off home; 0/0 if both 0)."""
    if north_m == 0.0 and east_m == 0.0 and command != M.MAV_CMD_NAV_WAYPOINT:
        x = y = 0
    else:
        lat, lon = offset_deg(north_m, east_m)
        x, y = round(lat * 1e7), round(lon * 1e7)
    p = [float(v) for v in params]
    return {"seq": seq, "frame": frame, "command": command, "current": current,
            "autocontinue": 1, "param1": p[0], "param2": p[1], "param3": p[2], "param4": p[3],
            "x": x, "y": y, "z": float(alt_m), "mission_type": 0}  # fmt: skip


def home_item(current: int = 0) -> dict[str, Any]:
    return {"seq": 0, "frame": M.MAV_FRAME_GLOBAL, "command": M.MAV_CMD_NAV_WAYPOINT,
            "current": current, "autocontinue": 1, "param1": 0.0, "param2": 0.0, "param3": 0.0,
            "param4": 0.0, "x": round(HOME_LAT * 1e7), "y": round(HOME_LON * 1e7),
            "z": HOME_ALT, "mission_type": 0}  # fmt: skip


def upload(client: Any, items: list[dict[str, Any]], mission_type: int = 0) -> int:
    """MISSION_COUNT -> answer each MISSION_REQUEST_INT -> MISSION_ACK type (returned)."""
    conn = client.conn
    conn.mav.mission_count_send(1, 1, len(items), mission_type)
    while True:
        msg = client.wait_msg(
            "MISSION_REQUEST_INT", timeout_s=3.0
        ) if items else None  # fmt: skip
        if msg is None:
            break
        it = dict(items[msg.seq])
        conn.mav.mission_item_int_send(
            1, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
            it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"],
            mission_type,
        )  # fmt: skip
        if msg.seq == len(items) - 1:
            break
    return client.wait_msg("MISSION_ACK", timeout_s=3.0).type


def download(client: Any, mission_type: int = 0) -> list[dict[str, Any]]:
    conn = client.conn
    conn.mav.mission_request_list_send(1, 1, mission_type)
    count = client.wait_msg("MISSION_COUNT", timeout_s=3.0).count
    out = []
    for seq in range(count):
        conn.mav.mission_request_int_send(1, 1, seq, mission_type)
        msg = client.wait_msg("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s, timeout_s=3.0)
        out.append({f: getattr(msg, f) for f in FIELDS})
    conn.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    client.pump(0.05)
    return out


def set_mode(client: Any, mock: Any, custom_main: int, custom_sub: int = 0) -> int:
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_main,
                   custom_sub)  # fmt: skip
    return client.wait_ack(M.MAV_CMD_DO_SET_MODE).result


def arm(client: Any) -> int:
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    return client.wait_ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result


def copter_airborne(client: Any, mock: Any, alt_m: float = 5.0) -> None:
    """ArduPilot mock: GUIDED, arm, takeoff to alt_m and wait until it is there."""
    client.heartbeat()
    client.pump(2.2)  # the default EKF delay
    assert set_mode(client, mock, 4) == M.MAV_RESULT_ACCEPTED
    assert arm(client) == M.MAV_RESULT_ACCEPTED
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    pump_until(client, mock, lambda t: abs(t.position_ned_m[2] + alt_m) < 0.15, timeout_s=20.0)
    client.pump(1.0)


def px4_airborne(client: Any, mock: Any, alt_m: float = 5.0) -> None:
    """PX4 mock: takeoff command to alt_m above home (AMSL param7), arm, wait in Hold."""
    client.heartbeat()
    client.pump(1.2)
    client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME_ALT + alt_m)
    assert client.wait_ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    assert arm(client) == M.MAV_RESULT_ACCEPTED
    pump_until(client, mock, lambda t: t.mode == "HOLD" and abs(t.position_ned_m[2] + alt_m) < 0.15,
                    timeout_s=20.0)  # fmt: skip
    client.pump(1.0)


def horizontal_speed(mock: Any) -> float:
    v = mock.truth().velocity_ned_m_s
    return math.hypot(v[0], v[1])


def cruise_speed(samples: list[float]) -> float:
    """The speed a leg cruises at: the median of the samples above half the peak (the
    ported position controllers overshoot the cruise speed briefly at the end of the
    acceleration, as the real ones lag a moving setpoint) [m/s]."""
    peak = max(samples)
    fast = sorted(x for x in samples if x > 0.5 * peak)
    return fast[len(fast) // 2]


def pump_until(client: Any, mock: Any, predicate: Any, timeout_s: float) -> Any:
    """Advance the mock (draining the client every 0.1 s) until predicate(truth()) holds."""
    waited = 0.0
    while waited <= timeout_s:
        t = mock.truth()
        if predicate(t):
            return t
        client.pump(0.1)
        waited += 0.1
    raise AssertionError(f"condition not met within {timeout_s} s sim; last truth {mock.truth()}")


_TO_INT = {0: 5, 3: 6, 10: 11}
_TO_FLOAT = {v: k for k, v in _TO_INT.items()}


def as_reported(kind: str, items: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """What a MISSION_ITEM_INT download gives back for uploaded ``items``: PX4 reports the
    altitude frames as their _INT variants (SIH: 3 comes back as 6), ArduPilot without, and
    ArduPilot's own current/autocontinue (MissionItemProtocol_Waypoints::get_item)."""
    if kind == "px4":
        return [dict(it, frame=_TO_INT.get(it["frame"], it["frame"])) for it in items]
    # ArduPilot before AUTO starts: current 0 everywhere, autocontinue 1 (get_item)
    return [dict(it, frame=_TO_FLOAT.get(it["frame"], it["frame"]), current=0, autocontinue=1)
            for it in items]  # fmt: skip

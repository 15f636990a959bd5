"""The control API's wire format: request parsing names the bad field; output is strict JSON."""

from __future__ import annotations

import json
import math

import pytest

from mavtraj.daemon.engine_api import (
    EngineState,
    FlightEnded,
    Goal,
    Progress,
    StateChanged,
    Waypoint,
    resolve_waypoints,
)
from mavtraj.daemon.protocol import (
    ProtocolError,
    dumps,
    event_dict,
    json_safe,
    parse_request,
)
from mavtraj.errors import InvalidInputError
from mavtraj.frames import Geodetic, ned_to_geodetic


def req(**kw):
    return json.dumps(kw).encode()


def test_goto_with_every_option():
    r = parse_request(
        b'{"id": 7, "cmd": "goto", "arm": true, "goals": ['
        b'{"ned": [1, 2, -3]},'
        b'{"ned": [4, 5, -6], "velocity_ned": [1, 0, 0], "max_speed_m_s": 3,'
        b' "duration_s": 4.5, "time_weight": 2, "hold_s": 0}]}',
        default_hold_s=1.5,
    )
    assert r.id == 7 and r.cmd == "goto"
    assert r.goto is not None and r.goto.arm is True
    a, b = r.goto.waypoints
    assert a.position_ned_m == (1.0, 2.0, -3.0) and a.hold_s == 1.5
    assert b.velocity_ned_m_s == (1.0, 0.0, 0.0)
    assert (b.max_speed_m_s, b.duration_s, b.time_weight, b.hold_s) == (3.0, 4.5, 2.0, 0.0)


@pytest.mark.parametrize("cmd", ["hold", "land", "cancel", "status", "subscribe"])
def test_simple_commands(cmd):
    r = parse_request(req(id="abc", cmd=cmd))
    assert (r.id, r.cmd, r.goto) == ("abc", cmd, None)


@pytest.mark.parametrize(
    ("line", "code", "field", "fragment"),
    [
        (b"{not json", "bad_json", None, "not valid JSON"),
        (b"\xff\xfe", "bad_json", None, "not valid JSON"),
        (b"[1, 2]", "bad_request", None, "must be a JSON object"),
        (b'{"cmd": "hold"}', "bad_request", "id", "id must be an integer or a string"),
        (b'{"id": true, "cmd": "hold"}', "bad_request", "id", "id must be"),
        (b'{"id": 1, "cmd": "fly"}', "unknown_command", "cmd", "got 'fly'"),
        (b'{"id": 1}', "unknown_command", "cmd", "got None"),
        (b'{"id": 1, "cmd": "hold", "force": 1}', "bad_request", "force", "unknown field"),
        (b'{"id": 1, "cmd": "goto"}', "bad_request", "goals", "goals must be a list"),
        (b'{"id": 1, "cmd": "goto", "goals": []}', "bad_request", "goals", "1 to 100"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [1, NaN, 3]}]}',
         "bad_request", "goals[0].ned[1]", "must be finite, got nan"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [1, 2, Infinity]}]}',
         "bad_request", "goals[0].ned[2]", "must be finite, got inf"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [1e999, 2, 3]}]}',
         "bad_request", "goals[0].ned[0]", "must be finite"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [1, 2]}]}',
         "bad_request", "goals[0].ned", "must have 3 components [N, E, D], got 2"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [1, 2, 3, 4]}]}',
         "bad_request", "goals[0].ned", "got 4"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [1, "2", 3]}]}',
         "bad_request", "goals[0].ned[1]", "must be a number, got '2'"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [1, 2, 3]}, {"ned": "x"}]}',
         "bad_request", "goals[1].ned", "must be a list"),
        (b'{"id": 1, "cmd": "goto", "goals": [{}]}', "bad_request", "goals[0]", "exactly one"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [0,0,0], "speed": 1}]}',
         "bad_request", "goals[0].speed", "unknown field"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [0,0,0], "max_speed_m_s": 0}]}',
         "bad_request", "goals[0].max_speed_m_s", "must be > 0"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [0,0,0], "hold_s": -1}]}',
         "bad_request", "goals[0].hold_s", "[0, 3600]"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"ned": [0,0,0], "time_weight": -1}]}',
         "bad_request", "goals[0].time_weight", ">= 0"),
        (b'{"id": 1, "cmd": "goto", "arm": "yes", "goals": [{"ned": [0,0,0]}]}',
         "bad_request", "arm", "true or false"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"geodetic": {"lat_deg": 1, "lon_deg": 2}}]}',
         "bad_request", "goals[0].geodetic.alt_m", "required"),
        (b'{"id": 1, "cmd": "goto", "goals": [{"geodetic": '
         b'{"lat_deg": 91, "lon_deg": 2, "alt_m": 0}}]}',
         "bad_request", "goals[0].geodetic", "lat_deg must be in [-90, 90]"),
    ],
)  # fmt: skip
def test_bad_requests_name_the_field(line, code, field, fragment):
    with pytest.raises(ProtocolError) as ei:
        parse_request(line)
    e = ei.value
    assert e.code == code
    assert e.field == field
    assert fragment in e.message
    if code not in ("bad_json",) and field != "id" and b'"id": 1' in line:
        assert e.request_id == 1  # the error reply can carry the request's id


def test_huge_integer_is_bad_json_not_a_crash():
    with pytest.raises(ProtocolError) as ei:
        parse_request(b'{"id": ' + b"9" * 5000 + b', "cmd": "hold"}')
    assert ei.value.code == "bad_json"


def test_geodetic_goal_resolves_about_the_origin():
    origin = Geodetic(47.397742, 8.545594, 488.0)
    target = ned_to_geodetic((30.0, -20.0, -10.0), origin)
    r = parse_request(
        req(
            id=1,
            cmd="goto",
            goals=[
                {
                    "geodetic": {
                        "lat_deg": target.lat_deg,
                        "lon_deg": target.lon_deg,
                        "alt_m": target.alt_m,
                    }
                }
            ],
        )
    )
    assert r.goto is not None
    (g,) = resolve_waypoints(r.goto.waypoints, origin)
    assert g.position_ned_m == pytest.approx((30.0, -20.0, -10.0), abs=1e-6)
    with pytest.raises(InvalidInputError, match=r"goals\[0\].geodetic: no local origin"):
        resolve_waypoints(r.goto.waypoints, None)


def test_waypoint_value_object_validates():
    with pytest.raises(InvalidInputError, match="exactly one"):
        Waypoint()
    with pytest.raises(InvalidInputError, match=r"position_ned_m\[2\] must be finite"):
        Waypoint(position_ned_m=(0.0, 0.0, math.nan))
    with pytest.raises(InvalidInputError, match="hold_s"):
        Waypoint(position_ned_m=(0.0, 0.0, 0.0), hold_s=-1.0)


def test_output_is_strict_json_with_null_for_nan():
    ev = FlightEnded(3, 1, 2, "ok", 0, "done", {"cost": math.nan, "x": math.inf, "n": 1})
    line = dumps(event_dict(ev, seq=9))
    assert line.endswith(b"\n") and b"NaN" not in line and b"Infinity" not in line
    d = json.loads(line, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    assert d["event"] == "flight_ended" and d["seq"] == 9
    assert d["summary"] == {"cost": None, "x": None, "n": 1}
    s = json.loads(dumps(event_dict(StateChanged(EngineState.FLYING, 1, 0, "goal"), 1)))
    assert s["state"] == "flying"
    p = json.loads(dumps(event_dict(Progress(1, 0, None, None), 2)))
    assert p["position_ned_m"] is None and p["event"] == "progress"
    assert json_safe((Goal((1.0, 2.0, 3.0)),))[0]["position_ned_m"] == [1.0, 2.0, 3.0]

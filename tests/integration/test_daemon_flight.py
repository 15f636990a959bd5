"""The daemon's flight requests on the mocks (real `mavtraj daemon` processes, real loopback
MAVLink): a waypoint list on ArduPilot, unaffected by bad clients meanwhile; on PX4 a hold
request mid-flight, then SIGTERM mid-flight, each leaving the vehicle holding. Timing on the
mocks' clock; waits are generous upper bounds, never assertions. The shipped profile with
default settings, as in the flight tests (the envelope is read at engage).
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import socket
import tempfile
import threading
from pathlib import Path

import pytest

from mavtraj.daemon.client import ControlClient
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock
from tests.integration.daemon_support import PROFILE, daemon, request, write_config
from tests.integration.test_fly_support import FINAL_POSITION_M, SPEEDUP

FLIGHT = f'vehicle = "{PROFILE}"\nallow_arm = true\n'


@pytest.fixture
def d():
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as tmp:
        yield Path(tmp)


def _until(client: ControlClient, pred):
    for ev in client.events():
        if pred(ev):
            return ev
    raise AssertionError("event stream ended")  # pragma: no cover


def _abuse(sock: Path) -> None:
    """Malformed JSON, an unknown command, NaN, a short vector, a 10 MB line, and a
    subscriber that never reads."""
    mute = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    mute.connect(str(sock))
    mute.sendall(b'{"id": 1, "cmd": "subscribe"}\n')  # and never reads
    for line in (
        b"{oops",
        b'{"id": 2, "cmd": "selfdestruct"}',
        b'{"id": 3, "cmd": "goto", "goals": [{"ned": [1, NaN, -2]}]}',
        b'{"id": 4, "cmd": "goto", "goals": [{"ned": [1, 2]}]}',
    ):
        reply = _raw(sock, line)
        assert reply["ok"] is False, reply
    big = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    big.connect(str(sock))
    with contextlib.suppress(OSError):
        big.sendall(b'{"id": 5, "cmd": "status", "x": "' + b"x" * 10_000_000 + b'"}\n')
    big.close()
    mute.close()


def _raw(sock: Path, line: bytes) -> dict:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(30)
    s.connect(str(sock))
    s.sendall(line + b"\n")
    with s.makefile("rb") as f:
        out = json.loads(f.readline())
    s.close()
    return out


def test_waypoints_in_order_on_the_ardupilot_mock(d):
    sock = d / "ctl.sock"
    wps = [[3.0, 0.0, -3.0], [3.0, 3.0, -4.0], [0.0, 2.0, -3.0]]
    with ArduPilotMock(options=MockOptions(vehicle_toml=str(PROFILE), speedup=SPEEDUP)) as mock:
        cfg = write_config(
            d / "daemon.toml", sock, f"tcp:127.0.0.1:{mock.port}", "ardupilot", flight=FLIGHT
        )
        with daemon(cfg, sock) as proc:
            proc.wait_state(sock, "idle")
            with ControlClient(sock, timeout_s=None) as c:
                c.request("subscribe")
                r = c.request("goto", arm=True, goals=[{"ned": w, "hold_s": 0.5} for w in wps])
                plan = r["plan_id"]
                abuse = threading.Thread(target=_abuse, args=(sock,), daemon=True)
                abuse.start()  # bad clients while the plan flies
                reached = []

                def watch(ev):
                    if ev.get("plan_id") != plan:
                        return False
                    if ev["event"] == "state" and ev["state"] == "handing_over":
                        reached.append(mock.truth().position_ned_m)
                    return ev["event"] == "flight_ended"

                end = _until(c, watch)
            abuse.join(60)
            st = request(sock, "status")["result"]["control"]
            assert st["dropped_oversize"] == 1
            assert st["errors"] >= 4
            assert end["status"] == "ok", end  # the flight was unaffected
            assert end["exit_code"] == 0
            assert (end["goals_done"], end["goals_total"]) == (3, 3)
            assert end["summary"]["final_position_error_m"] <= FINAL_POSITION_M
            # each goal was flown in order: at each hand-over the vehicle was at that goal
            assert len(reached) == 3
            for p, w in zip(reached, wps, strict=True):
                assert math.dist(p, w) < 0.5, (p, w)
            truth = mock.truth()
            assert truth.armed and truth.mode == "GUIDED"  # ArduPilot holds the last target

            with ControlClient(sock, timeout_s=None) as c:  # then land
                c.request("subscribe")
                assert c.request("land") == {"accepted": "land"}
                _until(c, lambda e: e.get("state") == "landing")
                _until(c, lambda e: e.get("state") == "idle" and e.get("reason") == "landed")
            truth = mock.truth()
            assert truth.mode == "LAND"
            assert truth.position_ned_m[2] > -0.3  # on the ground
            rc, err = proc.terminate()
        assert rc == 0 and "Traceback" not in err


def test_hold_request_then_sigterm_mid_flight_leave_px4_holding(d):
    sock = d / "ctl.sock"
    with Px4Mock(options=MockOptions(vehicle_toml=str(PROFILE), speedup=SPEEDUP)) as mock:
        cfg = write_config(d / "daemon.toml", sock, f"udpout:127.0.0.1:{mock.port}", flight=FLIGHT)
        with daemon(cfg, sock) as proc:
            proc.wait_state(sock, "idle")
            with ControlClient(sock, timeout_s=None) as c:
                c.request("subscribe")
                plan = c.request("goto", arm=True, goals=[{"ned": [30.0, 0.0, -3.0]}])["plan_id"]
                _until(c, lambda e: e.get("plan_id") == plan and e.get("state") == "flying")
                with ControlClient(sock) as other:  # a second client asks for the hold
                    assert other.request("hold") == {"accepted": "hold"}
                end = _until(c, lambda e: e["event"] == "flight_ended")
                assert end["plan_id"] == plan
                assert end["status"] == "held" and end["exit_code"] == 130
                truth = mock.truth()
                assert truth.mode == "HOLD" and truth.armed
                assert truth.position_ned_m[0] < 25.0  # stopped well short of the goal

                # a new goal from the air (no take-off), then SIGTERM while it flies
                plan2 = c.request("goto", goals=[{"ned": [0.0, 0.0, -3.0]}])["plan_id"]
                _until(c, lambda e: e.get("plan_id") == plan2 and e.get("state") == "flying")
                rc, err = proc.terminate(signal.SIGTERM)
                # the waiting client still got the flight's end before the daemon closed
                end = _until(c, lambda e: e["event"] == "flight_ended")
                assert (end["plan_id"], end["status"]) == (plan2, "shutdown")
        assert rc == 0, err
        assert "Traceback" not in err
        truth = mock.truth()
        assert truth.mode == "HOLD" and truth.armed  # handed over, holding in the air
        assert truth.position_ned_m[2] < -1.0


def test_a_geofence_breach_in_flight_stops_the_flight_and_px4_holds(d):
    """The estimate jumps 9 m north as the plan starts (an estimator reset), outside a 6 m
    fence. 9 m is below fly()'s own hold threshold (10 m deviation): fly() replans, and it is
    the breach that ends the flight (3 m back inside take ~1 s of sim time; the daemon checks
    every 0.1 s)."""
    sock = d / "ctl.sock"
    with Px4Mock(options=MockOptions(vehicle_toml=str(PROFILE), speedup=SPEEDUP)) as mock:
        cfg = write_config(
            d / "daemon.toml",
            sock,
            f"udpout:127.0.0.1:{mock.port}",
            flight=FLIGHT,
            geofence="radius_m = 6.0\nceiling_m = 20.0\n",
        )
        with daemon(cfg, sock) as proc:
            proc.wait_state(sock, "idle")
            with ControlClient(sock, timeout_s=None) as c:
                c.request("subscribe")
                plan = c.request("goto", arm=True, goals=[{"ned": [4.0, 0.0, -3.0]}])["plan_id"]
                _until(c, lambda e: e.get("plan_id") == plan and e.get("state") == "flying")
                mock.inject("position_jump", offset_ned_m=(9.0, 0.0, 0.0))
                end = _until(c, lambda e: e["event"] == "flight_ended")
            assert end["plan_id"] == plan
            assert end["status"] == "geofence_breach", end
            assert end["exit_code"] == 6
            assert end["summary"]["status"] == "geofence_breach"
            truth = mock.truth()
            assert truth.mode == "HOLD" and truth.armed
            rc, err = proc.terminate()
        assert rc == 0 and "geofence outside_radius" in err


def test_a_silent_autopilot_between_flights_is_waited_for(d):
    """Link cut while idle (10 s of sim time: 5 s of wall time at 2x, beyond the 3 s heartbeat
    timeout): goals are refused while it lasts; the daemon is idle again once it ends."""
    sock = d / "ctl.sock"
    with Px4Mock(options=MockOptions(vehicle_toml=str(PROFILE), speedup=SPEEDUP)) as mock:
        cfg = write_config(d / "daemon.toml", sock, f"udpout:127.0.0.1:{mock.port}", flight=FLIGHT)
        with daemon(cfg, sock) as proc:
            proc.wait_state(sock, "idle")
            mock.inject("link_cut", duration_s=10.0)
            st = proc.wait_state(sock, "waiting_for_autopilot")
            assert st["link"]["heartbeat_age_s"] > 3.0
            r = request(sock, "goto", arm=True, goals=[{"ned": [1.0, 0.0, -2.0]}])
            assert r["error"]["code"] == "not_ready"
            st = proc.wait_state(sock, "idle")
            assert st["link"]["heartbeat_age_s"] < 3.0
            rc, err = proc.terminate()
        assert rc == 0 and "autopilot heartbeat lost" in err and "autopilot heard again" in err

"""Unit tests of the control server against a TEST-DOUBLE engine (``FakeEngine`` below, not
the flight engine): request/reply, events, bad requests, slow and oversized clients, TCP token.

The sockets are real (Unix domain, loopback TCP); the engine is a recording fake. The daemon
with the real engine is tested end to end in tests/integration/test_daemon_e2e.py.
"""

from __future__ import annotations

import contextlib
import json
import socket
import tempfile
import threading
from pathlib import Path

import pytest

from mavtraj.daemon.engine_api import (
    EngineState,
    EngineStatus,
    FlightEnded,
    Progress,
    RequestRefused,
    StateChanged,
    SubmitReceipt,
    resolve_waypoints,
)
from mavtraj.daemon.geofence import Geofence
from mavtraj.daemon.server import ControlServer, ServerLimits


class FakeEngine:
    """Test double of mavtraj.daemon.engine_api.Engine: records calls, emits on demand."""

    def __init__(self) -> None:
        self.submitted = []
        self.calls = []
        self.subs = {}
        self.refuse: Exception | None = None
        self.plan = 0

    def start(self):
        self.calls.append("start")

    def submit(self, request):
        if self.refuse is not None:
            raise self.refuse
        self.submitted.append(request)
        self.plan += 1
        return SubmitReceipt(self.plan, resolve_waypoints(request.waypoints, None))

    def hold(self):
        self.calls.append("hold")

    def land(self):
        self.calls.append("land")

    def cancel(self):
        self.calls.append("cancel")

    def status(self):
        return EngineStatus(
            EngineState.IDLE,
            "px4",
            None,
            None,
            (),
            (0.0, 0.0, -1.0),
            "HOLD",
            True,
            {"heartbeat_age_s": float("inf")},
            None,
            None,
        )

    def subscribe(self, cb):
        key = object()
        self.subs[key] = cb
        return lambda: self.subs.pop(key, None)

    def set_policy(self, policy):
        self.calls.append(("policy", policy))

    def shutdown(self, timeout_s):
        self.calls.append("shutdown")

    def emit(self, ev):
        for cb in list(self.subs.values()):
            cb(ev)


@pytest.fixture
def sockdir():
    # short: a Unix socket path is limited to 107 bytes
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as d:
        yield Path(d)


@pytest.fixture
def engine():
    return FakeEngine()


@pytest.fixture
def server(engine, sockdir):
    srv = ControlServer(
        engine,
        sockdir / "ctl.sock",
        limits=ServerLimits(max_clients=4, client_queue=8, max_line_bytes=4096),
        fence=Geofence(shape="cylinder", radius_m=50.0, floor_m=0.0, ceiling_m=30.0),
    )
    srv.start()
    yield srv
    srv.stop()


class Conn:
    def __init__(self, path: Path | None = None, tcp: tuple[str, int] | None = None):
        if tcp is not None:
            self.s = socket.create_connection(tcp, timeout=10)
        else:
            self.s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.s.settimeout(10)
            self.s.connect(str(path))
        self.f = self.s.makefile("rb")

    def send(self, obj) -> None:
        line = obj if isinstance(obj, bytes) else json.dumps(obj).encode()
        self.s.sendall(line + b"\n")

    def line(self):
        raw = self.f.readline()
        assert raw, "connection closed"
        return json.loads(raw, parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))

    def ask(self, obj):
        self.send(obj)
        while True:
            msg = self.line()
            if "event" not in msg:
                return msg

    def close(self):
        self.f.close()
        self.s.close()


@pytest.fixture
def conn(server):
    conns = []

    def make(**kw):
        c = Conn(server.path, **kw) if "tcp" not in kw else Conn(**kw)
        conns.append(c)
        return c

    yield make
    for c in conns:
        with contextlib.suppress(OSError):
            c.close()


def test_goto_reply_carries_the_id_and_the_engine_gets_the_goals(conn, engine):
    c = conn()
    r = c.ask(
        {
            "id": "a1",
            "cmd": "goto",
            "arm": True,
            "goals": [{"ned": [1, 2, -3]}, {"ned": [4, 5, -6], "max_speed_m_s": 2}],
        }
    )
    assert r["id"] == "a1" and r["ok"] is True
    assert r["result"]["plan_id"] == 1
    assert [g["position_ned_m"] for g in r["result"]["goals"]] == [[1, 2, -3], [4, 5, -6]]
    (req,) = engine.submitted
    assert req.arm is True
    assert req.waypoints[1].max_speed_m_s == 2.0


def test_hold_land_cancel_status(conn, engine):
    c = conn()
    for i, cmd in enumerate(("hold", "land", "cancel")):
        r = c.ask({"id": i, "cmd": cmd})
        assert r == {"id": i, "ok": True, "result": {"accepted": cmd}}
    assert engine.calls[-3:] == ["hold", "land", "cancel"]
    s = c.ask({"id": 9, "cmd": "status"})["result"]
    assert s["state"] == "idle" and s["position_ned_m"] == [0.0, 0.0, -1.0]
    assert s["link"]["heartbeat_age_s"] is None  # inf -> null: strict JSON
    assert s["control"]["requests"] == 4 and s["control"]["clients"] == 1
    assert s["geofence"]["radius_m"] == 50.0


@pytest.mark.parametrize(
    ("line", "code", "field"),
    [
        (b"{oops", "bad_json", None),
        (b'{"id": 5, "cmd": "takeoff"}', "unknown_command", "cmd"),
        (b'{"id": 5, "cmd": "goto", "goals": [{"ned": [1, NaN, -2]}]}', "bad_request",
         "goals[0].ned[1]"),
        (b'{"id": 5, "cmd": "goto", "goals": [{"ned": [1, 2, -Infinity]}]}', "bad_request",
         "goals[0].ned[2]"),
        (b'{"id": 5, "cmd": "goto", "goals": [{"ned": [1, 2]}]}', "bad_request", "goals[0].ned"),
        (b'{"id": 5, "cmd": "goto", "goals": [{"ned": [1, 2, -3]}, {"ned": [80, 0, -3]}]}',
         "geofence", "goals[1]"),
        (b'{"id": 5, "cmd": "goto", "goals": [{"ned": [1, 2, -31]}]}', "geofence", "goals[0]"),
    ],
)  # fmt: skip
def test_bad_requests_get_an_error_reply_and_the_server_keeps_serving(
    conn, engine, line, code, field
):
    c = conn()
    r = c.ask(line)
    assert r["ok"] is False
    assert r["error"]["code"] == code
    assert r["error"]["field"] == field
    assert r["id"] == (None if code == "bad_json" else 5)
    assert engine.submitted == []  # nothing reached the engine
    ok = c.ask({"id": 6, "cmd": "status"})  # same connection still served
    assert ok["ok"] is True and ok["result"]["control"]["errors"] == 1


def test_geofence_refusal_message_names_the_value(conn):
    r = conn().ask({"id": 1, "cmd": "goto", "goals": [{"ned": [0, 0, -40]}]})
    assert "height 40.00 m > ceiling 30 m" in r["error"]["message"]


def test_engine_refusal_and_engine_bug_become_error_replies(conn, engine):
    c = conn()
    engine.refuse = RequestRefused("arming_not_allowed", "allow_arm is false", "arm")
    r = c.ask({"id": 1, "cmd": "goto", "arm": True, "goals": [{"ned": [0, 0, -2]}]})
    assert r["error"] == {
        "code": "arming_not_allowed",
        "message": "allow_arm is false",
        "field": "arm",
    }
    engine.refuse = ZeroDivisionError("a bug")
    r = c.ask({"id": 2, "cmd": "goto", "goals": [{"ned": [0, 0, -2]}]})
    assert r["error"]["code"] == "internal" and "ZeroDivisionError" in r["error"]["message"]
    assert c.ask({"id": 3, "cmd": "status"})["ok"] is True


def test_events_reach_every_subscriber_in_order(conn, engine, server):
    a, b, quiet = conn(), conn(), conn()
    for c in (a, b):
        assert c.ask({"id": 1, "cmd": "subscribe"})["result"] == {"subscribed": True}
    assert quiet.ask({"id": 1, "cmd": "status"})["ok"]
    engine.emit(StateChanged(EngineState.FLYING, 1, 0, "goal"))
    engine.emit(Progress(1, 0, (1.0, 2.0, -3.0), 4.5))
    engine.emit(FlightEnded(1, 1, 1, "ok", 0, "done", {"status": "ok", "cost": float("nan")}))
    for c in (a, b):
        evs = [c.line() for _ in range(3)]
        assert [e["event"] for e in evs] == ["state", "progress", "flight_ended"]
        assert evs[0]["seq"] < evs[1]["seq"] < evs[2]["seq"]
        assert evs[2]["summary"] == {"status": "ok", "cost": None}
    # the non-subscriber got nothing: its next line is the reply to its next request
    assert quiet.ask({"id": 2, "cmd": "status"})["id"] == 2


def test_a_client_that_never_reads_is_dropped_and_never_blocks_the_engine(conn, engine, server):
    stuck = conn()
    assert stuck.ask({"id": 1, "cmd": "subscribe"})["ok"]
    reader = conn()
    assert reader.ask({"id": 1, "cmd": "subscribe"})["ok"]
    big = {"blob": "x" * 20_000}
    # 400 events x 20 kB = 8 MB: far beyond the socket buffers plus an 8-line queue. Paced as
    # a real engine's events are (the reader keeps up); every emit returns at once: one that
    # blocked on the stuck client would hang here until the test times out.
    got = []
    for i in range(400):
        engine.emit(FlightEnded(i, 0, 1, "ok", 0, "", big))
        m = reader.line()
        got.append(m["plan_id"])
    assert got == list(range(400))
    st = conn().ask({"id": 2, "cmd": "status"})["result"]["control"]
    assert st["dropped_slow"] == 1
    assert server.client_count == 2  # the reader and the status client remain


def test_a_10_mb_line_drops_that_client_only(conn, server):
    bad = conn()
    err: list[BaseException] = []

    def flood():
        try:
            bad.s.sendall(b'{"id": 1, "cmd": "status", "pad": "' + b"x" * 10_000_000)
        except OSError as exc:  # the server closed the connection: expected
            err.append(exc)

    th = threading.Thread(target=flood, daemon=True)
    th.start()
    th.join(60)
    assert not th.is_alive()
    good = conn()
    st = good.ask({"id": 2, "cmd": "status"})["result"]["control"]
    assert st["dropped_oversize"] == 1
    # the oversize client saw its error reply or a reset, never a hang
    with contextlib.suppress(OSError):
        raw = bad.f.readline()
        if raw:
            assert json.loads(raw)["error"]["code"] == "line_too_long"


def test_more_clients_than_allowed_are_told_so(conn, server):
    keep = [conn() for _ in range(4)]
    for c in keep:
        assert c.ask({"id": 1, "cmd": "status"})["ok"]
    extra = conn()
    msg = extra.line()
    assert msg["error"]["code"] == "too_many_clients"
    assert extra.f.readline() == b""  # and closed


def test_tcp_listener_needs_the_token(engine, sockdir):
    token = b"0123456789abcdef-secret"
    srv = ControlServer(engine, sockdir / "t.sock", tcp=("127.0.0.1", 0), token=token)
    srv.start()
    try:
        assert srv.tcp_port is not None
        c = Conn(tcp=("127.0.0.1", srv.tcp_port))
        r = c.ask({"id": 1, "cmd": "hold"})
        assert r["error"]["code"] == "unauthorized" and r["error"]["field"] == "token"
        r = c.ask({"id": 2, "cmd": "hold", "token": "wrong-token-value"})
        assert r["error"]["code"] == "unauthorized"
        assert engine.calls == []
        r = c.ask({"id": 3, "cmd": "hold", "token": token.decode()})
        assert r["ok"] is True and engine.calls == ["hold"]
        c.close()
        u = Conn(sockdir / "t.sock")  # the local socket needs no token (mode 0600 guards it)
        assert u.ask({"id": 4, "cmd": "hold"})["ok"] is True
        u.close()
    finally:
        srv.stop()


def test_stop_closes_clients_and_unsubscribes(engine, sockdir):
    srv = ControlServer(engine, sockdir / "s.sock")
    srv.start()
    c = Conn(srv.path)
    assert c.ask({"id": 1, "cmd": "subscribe"})["ok"]
    assert len(engine.subs) == 1
    srv.stop()
    assert engine.subs == {}
    assert c.f.readline() == b""
    assert not srv.path.exists()
    c.close()


def test_connections_leave_no_threads_or_records_behind(conn, server):
    """Bounded resources: 200 clients come and go; the server's threads and client set return
    to where they were."""
    first = conn()
    assert first.ask({"id": 0, "cmd": "status"})["ok"]
    baseline = threading.active_count()
    for i in range(200):
        c = Conn(server.path)
        assert c.ask({"id": i, "cmd": "subscribe"})["ok"]
        c.close()
    for _ in range(500):  # the writers notice the EOF within a poll period
        if server.client_count == 1 and threading.active_count() <= baseline:
            break
        threading.Event().wait(0.02)
    assert server.client_count == 1
    assert threading.active_count() <= baseline
    assert first.ask({"id": 1, "cmd": "status"})["result"]["control"]["connections"] == 201

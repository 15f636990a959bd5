"""sd_notify datagrams, JSON logs, and the service loop (with the TEST-DOUBLE engine of
test_daemon_server): READY/STOPPING, SIGHUP-style reload keeps the old config on an error."""

from __future__ import annotations

import json
import logging
import os
import socket
import tempfile
import threading
from pathlib import Path

import pytest

from mavtraj.daemon.config import LoggingConfig
from mavtraj.daemon.sdnotify import Notifier
from mavtraj.daemon.service import JsonFormatter, Service
from tests.unit.test_daemon_server import Conn, FakeEngine


@pytest.fixture
def tmpdir_short():
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as d:
        yield Path(d)


def _listen(path: Path) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(str(path))
    s.settimeout(10)
    return s


def test_notifier_sends_datagrams(tmpdir_short):
    sock = _listen(tmpdir_short / "notify")
    n = Notifier(
        {
            "NOTIFY_SOCKET": str(tmpdir_short / "notify"),
            "WATCHDOG_USEC": "4000000",
            "WATCHDOG_PID": str(os.getpid()),
        }
    )
    assert n.enabled and n.watchdog_s == 4.0
    assert n.ready("serving")
    assert sock.recv(4096) == b"READY=1\nSTATUS=serving"
    assert n.watchdog() and sock.recv(4096) == b"WATCHDOG=1"
    assert n.stopping() and sock.recv(4096) == b"STOPPING=1"
    n.close()
    sock.close()


def test_notifier_abstract_socket_and_no_systemd():
    name = f"mavtraj-test-{os.getpid()}"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind("\0" + name)
    s.settimeout(10)
    n = Notifier({"NOTIFY_SOCKET": "@" + name})
    assert n.ready() and s.recv(100) == b"READY=1"
    n.close()
    s.close()
    off = Notifier({})
    assert not off.enabled and off.ready() is False and off.watchdog_s is None
    other = Notifier({"WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"})  # not for us
    assert other.watchdog_s is None


def test_json_log_lines_are_strict_json():
    rec = logging.LogRecord(
        "mavtraj.x", logging.WARNING, __file__, 1, "value %s", (float("nan"),), None
    )
    d = json.loads(JsonFormatter().format(rec))
    assert d["level"] == "warning" and d["logger"] == "mavtraj.x" and d["msg"] == "value nan"
    assert d["ts"].endswith("+00:00")


def _write(p: Path, text: str) -> None:
    p.write_text(text)


def test_service_runs_notifies_reloads_and_stops(tmpdir_short):
    sock_path = tmpdir_short / "c.sock"
    cfg = tmpdir_short / "d.toml"
    _write(cfg, f'[control]\nsocket = "{sock_path}"\n[flight]\nallow_arm = false\n')
    notify = _listen(tmpdir_short / "n")
    engines: list[FakeEngine] = []

    def factory(c):
        engines.append(FakeEngine())
        return engines[-1]

    svc = Service(
        cfg,
        {},
        factory,
        Notifier({"NOTIFY_SOCKET": str(tmpdir_short / "n"), "WATCHDOG_USEC": "200000"}),
        configure_logging=False,
    )
    rc: list[int] = []
    th = threading.Thread(target=lambda: rc.append(svc.run()), daemon=True)
    th.start()
    assert notify.recv(4096).startswith(b"READY=1")
    seen = {notify.recv(4096) for _ in range(3)}
    assert b"WATCHDOG=1" in seen  # pinged at WatchdogSec / 2 while healthy
    assert b"STATUS=idle; control socket " + str(sock_path).encode() in seen
    (eng,) = engines
    assert "start" in eng.calls
    c = Conn(sock_path)
    assert c.ask({"id": 1, "cmd": "status"})["ok"]

    # a broken config on reload: refused, the old one stays
    _write(cfg, f'[control]\nsocket = "{sock_path}"\n[flight]\nallow_arm = "yes"\n')
    assert svc.reload() is False
    assert svc.cfg.flight.allow_arm is False
    assert not any(isinstance(x, tuple) for x in eng.calls)
    # a good one: the arming policy and the fence are applied live
    _write(
        cfg,
        f'[control]\nsocket = "{sock_path}"\n[flight]\nallow_arm = true\n'
        "[geofence]\nradius_m = 5.0\n",
    )
    assert svc.reload() is True
    policy = next(x[1] for x in eng.calls if isinstance(x, tuple))
    assert policy.allow_arm is True and policy.fence.radius_m == 5.0
    r = c.ask({"id": 2, "cmd": "goto", "goals": [{"ned": [10, 0, -2]}]})
    assert r["error"]["code"] == "geofence"  # the server's fence was replaced too

    svc.request_stop()
    th.join(30)
    assert rc == [0]
    assert eng.calls[-1] == "shutdown"
    msgs = []
    notify.settimeout(0.5)
    try:
        while True:
            msgs.append(notify.recv(4096))
    except TimeoutError:
        pass
    assert b"STOPPING=1" in msgs
    assert not sock_path.exists()
    c.close()
    notify.close()


def test_service_refuses_to_start_on_bad_config(tmpdir_short):
    from mavtraj.errors import ConfigError

    cfg = tmpdir_short / "d.toml"
    _write(cfg, "[link]\nautopilot = 'betaflight'\n")
    with pytest.raises(ConfigError, match=r"link\.autopilot = 'betaflight'"):
        Service(cfg, {}, lambda c: FakeEngine())


def test_setup_logging_json(capsys):
    from mavtraj.daemon.service import setup_logging

    root = logging.getLogger()
    saved = (list(root.handlers), root.level)
    try:
        import io

        buf = io.StringIO()
        setup_logging(LoggingConfig(level="info", format="json"), stream=buf)
        logging.getLogger("mavtraj.test").info("hello %d", 3)
        assert json.loads(buf.getvalue().splitlines()[-1])["msg"] == "hello 3"
    finally:
        for h in list(root.handlers):
            root.removeHandler(h)
        for h in saved[0]:
            root.addHandler(h)
        root.setLevel(saved[1])

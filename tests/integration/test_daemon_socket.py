"""The control socket on the real filesystem: mode 0600 created atomically, a stale socket
removed, a live daemon (in-process or a real `mavtraj daemon` process) never displaced."""

from __future__ import annotations

import os
import signal
import socket
import stat
import tempfile
from pathlib import Path

import pytest

from mavtraj.daemon.server import ControlServer, DaemonAlreadyRunning, SocketPathError
from tests.integration.daemon_support import DaemonProcess, daemon, request, write_config
from tests.unit.test_daemon_server import Conn, FakeEngine


@pytest.fixture
def d():
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as tmp:
        yield Path(tmp)


def test_socket_is_born_0600_even_under_a_permissive_umask(d):
    old = os.umask(0)
    try:
        srv = ControlServer(FakeEngine(), d / "ctl.sock")
        srv.start()
    finally:
        os.umask(old)
    try:
        st = os.lstat(d / "ctl.sock")
        assert stat.S_ISSOCK(st.st_mode)
        assert stat.S_IMODE(st.st_mode) == 0o600
        assert stat.S_IMODE(os.lstat(d / "ctl.sock.lock").st_mode) == 0o600
        # nothing left behind from the bind-then-rename
        assert sorted(p.name for p in d.iterdir()) == ["ctl.sock", "ctl.sock.lock"]
        c = Conn(d / "ctl.sock")
        assert c.ask({"id": 1, "cmd": "status"})["ok"]
        c.close()
    finally:
        srv.stop()
    assert not (d / "ctl.sock").exists()


def test_a_stale_socket_is_removed(d, caplog):
    path = d / "ctl.sock"
    dead = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    dead.bind(str(path))
    dead.close()  # the file stays, nobody listens: a crashed daemon's leftover
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    with pytest.raises(ConnectionRefusedError):
        probe.connect(str(path))
    probe.close()
    with ControlServer(FakeEngine(), path):
        assert "removing stale control socket" in caplog.text
        c = Conn(path)  # a live socket now answers
        assert c.ask({"id": 1, "cmd": "status"})["ok"]
        c.close()


def test_a_second_server_on_a_live_socket_refuses(d):
    path = d / "ctl.sock"
    with ControlServer(FakeEngine(), path):
        ino = os.lstat(path).st_ino
        with pytest.raises(DaemonAlreadyRunning, match="not starting"):
            ControlServer(FakeEngine(), path).start()
        assert os.lstat(path).st_ino == ino  # the live one was not displaced
        c = Conn(path)
        assert c.ask({"id": 1, "cmd": "status"})["ok"]
        c.close()


def test_a_foreign_listener_is_not_displaced(d):
    path = d / "ctl.sock"
    other = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    other.bind(str(path))
    other.listen(1)
    try:
        with pytest.raises(DaemonAlreadyRunning, match="a daemon is listening"):
            ControlServer(FakeEngine(), path).start()
        assert stat.S_ISSOCK(os.lstat(path).st_mode)
    finally:
        other.close()


def test_other_files_are_never_deleted(d):
    path = d / "ctl.sock"
    path.write_text("precious")
    with pytest.raises(SocketPathError, match="is not a socket"):
        ControlServer(FakeEngine(), path).start()
    assert path.read_text() == "precious"
    with pytest.raises(SocketPathError, match="does not exist"):
        ControlServer(FakeEngine(), d / "missing" / "ctl.sock").start()
    with pytest.raises(SocketPathError, match="too long"):
        ControlServer(FakeEngine(), d / ("x" * 120)).start()


def test_daemon_process_refuses_a_second_instance_and_stops_on_sigterm(d):
    """Real `mavtraj daemon` processes (no autopilot needed: the engine waits for one)."""
    sock = d / "ctl.sock"
    cfg = write_config(d / "daemon.toml", sock, "udpin:127.0.0.1:0")
    with daemon(cfg, sock) as first:
        st = request(sock, "status")["result"]
        assert st["state"] == "waiting_for_autopilot"
        assert stat.S_IMODE(os.lstat(sock).st_mode) == 0o600

        second = DaemonProcess(cfg)
        rc, err = second.wait_exit()
        assert rc != 0
        assert "not starting" in err and "Traceback" not in err
        assert request(sock, "status")["ok"]  # the first one is unaffected

        # SIGHUP with a broken file: the daemon keeps running on the old config
        cfg.write_text(cfg.read_text() + "[flight]\nrate_hz = 1e9\n")
        first.proc.send_signal(signal.SIGHUP)
        st = first.wait_status(sock, lambda s: s["daemon"]["last_reload_error"] is not None)
        assert "flight.rate_hz = 1000000000.0" in st["daemon"]["last_reload_error"]
        assert st["daemon"]["reloads"] == 0
        assert request(sock, "goto", goals=[{"ned": [0, 0, -1]}])["error"]["code"] == "not_ready"

        rc, err = first.terminate(signal.SIGTERM)
        assert rc == 0, err
        assert "keeping the running configuration" in err  # the reload error was logged
        assert "Traceback" not in err
    assert not sock.exists()


def test_bad_config_stops_the_daemon_with_a_named_error(d):
    cfg = d / "bad.toml"
    cfg.write_text('[link]\nconect = "udpin:127.0.0.1:0"\n')
    rc, err = DaemonProcess(cfg).wait_exit()
    assert rc == 2
    assert "unknown key link.conect = 'udpin:127.0.0.1:0'" in err
    assert "Traceback" not in err

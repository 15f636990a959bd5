"""Helpers for the daemon's integration tests: a real `mavtraj daemon` process, short paths."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
PROFILE = REPO / "configs" / "vehicles" / "dji_phantom4pro.toml"
START_TIMEOUT_S = 60.0  # a generous upper bound for a loaded machine (not a timing assertion)


def write_config(
    path: Path, socket_path: Path, connect: str, autopilot: str = "px4", **extra: str
) -> Path:
    """A daemon config: the shipped defaults, a test socket and link, plus ``extra`` tables
    given as TOML text by table name."""
    tables: dict[str, str] = {
        "link": f'connect = "{connect}"\nautopilot = "{autopilot}"\n',
        "control": f'socket = "{socket_path}"\n',
        "reconnect": "initial_s = 0.2\nmax_s = 1.0\n",
    }
    for name, body in extra.items():
        tables[name] = tables.get(name, "") + body
    path.write_text("".join(f"[{k}]\n{v}" for k, v in tables.items()))
    return path


def request(socket_path: Path, cmd: str, **fields: Any) -> dict[str, Any]:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(30)
    try:
        s.connect(str(socket_path))
        s.sendall(json.dumps({"id": 1, "cmd": cmd, **fields}).encode() + b"\n")
        with s.makefile("rb") as f:
            reply: dict[str, Any] = json.loads(f.readline())
        return reply
    finally:
        s.close()


class DaemonProcess:
    def __init__(self, config: Path, *extra_args: str) -> None:
        self.config = config
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.pop("NOTIFY_SOCKET", None)
        # stderr to a file, not a pipe: an unread pipe would fill and block the daemon's logging
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - closed in _finish()
        self._text: str | None = None
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mavtraj", "daemon", "--config", str(config), *extra_args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._log,
            env=env,
            cwd=REPO,
        )

    def stderr(self) -> str:
        if self._text is not None:
            return self._text
        self._log.seek(0)
        return self._log.read().decode(errors="replace")

    def _finish(self) -> tuple[int, str]:
        if self._text is None:
            self._text = self.stderr()
            self._log.close()
        return self.proc.returncode, self._text

    def wait_serving(self, socket_path: Path) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"daemon exited {self.proc.returncode}: {self.stderr()}")
            with contextlib.suppress(OSError, ValueError):
                if request(socket_path, "status").get("ok"):
                    return
            time.sleep(0.1)
        raise AssertionError("daemon did not serve its socket")

    def wait_status(
        self, socket_path: Path, pred: Callable[[dict[str, Any]], bool]
    ) -> dict[str, Any]:
        deadline = time.monotonic() + START_TIMEOUT_S
        st: dict[str, Any] = {}
        while time.monotonic() < deadline:
            st = request(socket_path, "status")["result"]
            if pred(st):
                return st
            time.sleep(0.1)
        raise AssertionError(f"the daemon's status never matched; last status {st}")

    def wait_state(self, socket_path: Path, state: str) -> dict[str, Any]:
        return self.wait_status(socket_path, lambda s: s["state"] == state)

    def wait_exit(self) -> tuple[int, str]:
        """For a daemon expected to refuse to start: its exit code and stderr."""
        try:
            self.proc.wait(timeout=START_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"daemon did not exit: {self._finish()[1]}") from None
        return self._finish()

    def terminate(self, sig: int = signal.SIGTERM) -> tuple[int, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        return self._finish()


@contextlib.contextmanager
def daemon(config: Path, socket_path: Path, *extra_args: str) -> Iterator[DaemonProcess]:
    d = DaemonProcess(config, *extra_args)
    try:
        d.wait_serving(socket_path)
        yield d
    finally:
        d.terminate()

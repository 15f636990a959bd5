"""A blocking client of the daemon's control socket (used by ``mavtraj goto/hold/status``)."""

from __future__ import annotations

import collections
import itertools
import json
import os
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mavtraj.daemon.config import DEFAULT_SOCKET
from mavtraj.errors import MavtrajError

__all__ = ["ClientError", "ControlClient", "DaemonUnreachable", "default_socket"]

MAX_LINE_BYTES = 16 << 20  # a status or event line is far smaller; this bounds a broken daemon


class ClientError(MavtrajError):
    """The daemon answered with an error: ``code``, ``message``, ``field``."""

    def __init__(self, code: str, message: str, field: str | None = None) -> None:
        super().__init__(f"{message} [{code}]")
        self.code = code
        self.message = message
        self.field = field


class DaemonUnreachable(MavtrajError, OSError):
    """No daemon answers on the socket, or it closed the connection."""


def default_socket() -> Path:
    return Path(os.environ.get("MAVTRAJ_SOCKET", DEFAULT_SOCKET))


class ControlClient:
    def __init__(self, path: Path | None = None, timeout_s: float | None = 10.0) -> None:
        self.path = Path(path) if path is not None else default_socket()
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.settimeout(timeout_s)
        try:
            self._sock.connect(str(self.path))
        except OSError as exc:
            self._sock.close()
            raise DaemonUnreachable(
                f"no mavtraj daemon on {str(self.path)!r}: {exc.strerror or exc}"
            ) from None
        self._buf = bytearray()
        self._ids = itertools.count(1)
        self._events: collections.deque[dict[str, Any]] = collections.deque(maxlen=10000)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> ControlClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def settimeout(self, timeout_s: float | None) -> None:
        self._sock.settimeout(timeout_s)

    def _line(self) -> dict[str, Any]:
        while (nl := self._buf.find(b"\n")) < 0:
            if len(self._buf) > MAX_LINE_BYTES:
                raise DaemonUnreachable("the daemon sent an over-long line")
            try:
                chunk = self._sock.recv(65536)
            except TimeoutError:
                raise DaemonUnreachable("the daemon did not answer in time") from None
            except OSError as exc:
                raise DaemonUnreachable(f"connection to the daemon failed: {exc}") from None
            if not chunk:
                raise DaemonUnreachable("the daemon closed the connection")
            self._buf += chunk
        line = bytes(self._buf[:nl])
        del self._buf[: nl + 1]
        try:
            msg = json.loads(line)
        except ValueError as exc:
            raise DaemonUnreachable(f"the daemon sent invalid JSON: {exc}") from None
        if not isinstance(msg, dict):
            raise DaemonUnreachable(f"the daemon sent {msg!r:.80}")
        return msg

    def request(self, cmd: str, **fields: Any) -> dict[str, Any]:
        """Send one request; return its ``result`` (events read meanwhile are kept)."""
        rid = next(self._ids)
        line = json.dumps({"id": rid, "cmd": cmd, **fields}, allow_nan=False) + "\n"
        try:
            self._sock.sendall(line.encode())
        except OSError as exc:
            raise DaemonUnreachable(f"cannot send to the daemon: {exc}") from None
        while True:
            msg = self._line()
            if "event" in msg:
                self._events.append(msg)
                continue
            if msg.get("id") != rid:
                err = msg.get("error") or {}
                if msg.get("id") is None and err:
                    raise ClientError(str(err.get("code")), str(err.get("message")))
                continue
            if msg.get("ok"):
                result = msg.get("result")
                return result if isinstance(result, dict) else {}
            err = msg.get("error") or {}
            raise ClientError(
                str(err.get("code", "error")), str(err.get("message", msg)), err.get("field")
            )

    def events(self) -> Iterator[dict[str, Any]]:
        """Events (after ``subscribe``), the ones read during requests first."""
        while True:
            while self._events:
                yield self._events.popleft()
            msg = self._line()
            if "event" in msg:
                yield msg

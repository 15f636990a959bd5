"""The local control API: a Unix domain socket (and optionally TCP) speaking JSON lines.

Threads, not asyncio, deliberately: the engine, the link and the setpoint stream are threads
with blocking calls, and the engine publishes events from its own threads. A thread per client
(a reader and a writer around a bounded queue) keeps every client isolated with plain blocking
code, the client count is small and bounded (``max_clients``), and the only thing the engine
ever does for a client is a non-blocking ``put_nowait``: a slow or never-reading client fills
its own queue and is dropped (counted), it cannot block the engine or the other clients.
asyncio would need every engine callback bridged into a loop and gains nothing at this scale.

The socket file is created atomically with mode 0600: bound under a 0177 umask to a temporary
name in the same directory, then renamed into place. A lock file beside it (flock, held for the
daemon's life) and a connect test make a second daemon on the same path refuse to start; a
stale socket file (nobody listening) is removed. Nothing else at the path is ever deleted.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hmac
import itertools
import logging
import os
import queue
import socket
import stat
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavtraj.daemon import protocol
from mavtraj.daemon.engine_api import (
    Engine,
    EngineEvent,
    RequestRefused,
    resolve_waypoints,
)
from mavtraj.daemon.geofence import Geofence
from mavtraj.errors import MavtrajError

__all__ = ["ControlServer", "DaemonAlreadyRunning", "ServerLimits", "SocketPathError"]

log = logging.getLogger(__name__)

_SUN_PATH_MAX = 107  # sockaddr_un.sun_path is 108 bytes with the terminating NUL (Linux)
_POLL_S = 0.25  # how often blocked threads look at the stop flag
SEND_TIMEOUT_S = 5.0  # a client that accepts no bytes for this long is dropped
FLUSH_TIMEOUT_S = 1.0  # on stop, each client's queued lines get this long to go out
_CLOSE = object()  # writer sentinel: flush what is queued, then close


class SocketPathError(MavtrajError, OSError):
    """The control socket cannot be created at the configured path."""


class DaemonAlreadyRunning(SocketPathError):
    """A live daemon answers on the control socket."""


@dataclass(frozen=True, slots=True)
class ServerLimits:
    max_clients: int = 16
    client_queue: int = 256
    max_line_bytes: int = 65536
    default_hold_s: float = 1.0


class _Client:
    _ids = itertools.count(1)

    def __init__(self, server: ControlServer, sock: socket.socket, kind: str) -> None:
        self.id = next(self._ids)
        self.server = server
        self.sock = sock
        self.kind = kind  # "unix" | "tcp"
        self.queue: queue.Queue[Any] = queue.Queue(maxsize=server.limits.client_queue)
        self.subscribed = False
        self.closed = threading.Event()
        self._close_lock = threading.Lock()
        self.reader = threading.Thread(target=self._read_loop, name=f"mavtraj-ctl-r{self.id}")
        self.writer = threading.Thread(target=self._write_loop, name=f"mavtraj-ctl-w{self.id}")
        self.reader.daemon = self.writer.daemon = True

    def start(self) -> None:
        self.reader.start()
        self.writer.start()

    def send(self, payload: bytes) -> bool:
        """Queue a line without blocking; a full queue drops the client (False)."""
        if self.closed.is_set():
            return False
        try:
            self.queue.put_nowait(payload)
        except queue.Full:
            self.close("dropped_slow", "is not reading (its queue is full)")
            return False
        return True

    def close(self, counter: str | None = None, why: str = "") -> None:
        """Close once; the first close of a dropped client counts it under ``counter``."""
        with self._close_lock:
            if self.closed.is_set():
                return
            self.closed.set()
        if counter is not None:
            self.server._count(counter)
            log.warning("control client %d %s: dropped", self.id, why)
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)
        self.server._forget(self)

    def _write_loop(self) -> None:
        try:
            while not self.closed.is_set():
                try:
                    item = self.queue.get(timeout=_POLL_S)
                except queue.Empty:
                    continue
                if item is _CLOSE:
                    break
                try:
                    self.sock.sendall(item)
                except TimeoutError:
                    self.close("dropped_slow", f"accepted no data for {SEND_TIMEOUT_S:g} s")
                    break
                except OSError:
                    break
        finally:
            self.close()
            with contextlib.suppress(OSError):
                self.sock.close()

    def _read_loop(self) -> None:
        buf = bytearray()
        limit = self.server.limits.max_line_bytes
        try:
            while not self.closed.is_set():
                try:
                    chunk = self.sock.recv(65536)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not chunk:
                    break
                buf += chunk
                while (nl := buf.find(b"\n")) >= 0:
                    line = bytes(buf[:nl])
                    del buf[: nl + 1]
                    if len(line) > limit:
                        self._oversize(len(line))
                        return
                    if line.strip():
                        self.server._handle(self, line)
                if len(buf) > limit:
                    self._oversize(len(buf))
                    return
        finally:
            if not self.closed.is_set():
                # EOF: let the writer flush the replies already queued, then it closes
                with contextlib.suppress(queue.Full):
                    self.queue.put_nowait(_CLOSE)

    def _oversize(self, n: int) -> None:
        with self._close_lock:
            if self.closed.is_set():
                return
        self.server._count("dropped_oversize")
        log.warning("control client %d sent a line over %d bytes: dropped", self.id, n)
        msg = protocol.error_reply(
            None,
            "line_too_long",
            f"request line exceeds max_line_bytes = {self.server.limits.max_line_bytes} "
            f"(at least {n} bytes); closing the connection",
        )
        with contextlib.suppress(queue.Full):
            self.queue.put_nowait(protocol.dumps(msg))
            self.queue.put_nowait(_CLOSE)


class ControlServer:
    """Serve ``engine`` on ``socket_path`` (and on ``tcp`` = (host, port) when given, where
    every request needs ``token``). :meth:`start` returns once listening."""

    def __init__(
        self,
        engine: Engine,
        socket_path: Path,
        *,
        limits: ServerLimits = ServerLimits(),
        fence: Geofence | None = None,
        tcp: tuple[str, int] | None = None,
        token: bytes | None = None,
        extra_status: Callable[[], dict[str, Any]] | None = None,
    ) -> None:
        self.engine = engine
        self.path = Path(socket_path)
        self.limits = limits
        self.fence = fence
        self._tcp_addr = tcp
        self._token = token
        self._extra_status = extra_status
        self._clients: set[_Client] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._listeners: list[socket.socket] = []
        self._lockfile: int | None = None
        self._inode: int | None = None
        self._unsubscribe: Callable[[], None] | None = None
        self._seq = itertools.count(1)
        self.counters = dict.fromkeys(
            (
                "connections",
                "requests",
                "errors",
                "refused_connections",
                "dropped_slow",
                "dropped_oversize",
                "events",
            ),
            0,
        )
        self.tcp_port: int | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self._listeners.append(self._bind_unix())
        if self._tcp_addr is not None:
            host, port = self._tcp_addr
            if self._token is None and not _is_loopback(host):
                raise SocketPathError(f"TCP control on {host} needs a token")
            try:
                t = socket.create_server((host, port), family=_family(host))
            except OSError as exc:
                raise SocketPathError(
                    f"cannot listen on tcp {host}:{port}: {exc.strerror or exc}"
                ) from None
            self.tcp_port = t.getsockname()[1]
            self._listeners.append(t)
            log.info("control API on tcp %s:%d", host, self.tcp_port)
        self._unsubscribe = self.engine.subscribe(self._on_event)
        for lst in self._listeners:
            lst.settimeout(_POLL_S)
            kind = "unix" if lst.family == socket.AF_UNIX else "tcp"
            th = threading.Thread(
                target=self._accept_loop, args=(lst, kind), name=f"mavtraj-ctl-{kind}", daemon=True
            )
            th.start()
            self._threads.append(th)

    def stop(self) -> None:
        self._stop.set()
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        for th in self._threads:
            th.join(2.0)
        self._threads.clear()
        for lst in self._listeners:
            with contextlib.suppress(OSError):
                lst.close()
        self._listeners.clear()
        with self._lock:
            clients = list(self._clients)
        for c in clients:  # flush what is queued (e.g. the final flight_ended), then close
            try:
                c.queue.put_nowait(_CLOSE)
            except queue.Full:
                c.close()
        for c in clients:
            c.writer.join(FLUSH_TIMEOUT_S)
            c.close()
            c.reader.join(1.0)
        self._remove_socket_file()
        if self._lockfile is not None:
            os.close(self._lockfile)  # releases the flock; the lock file stays (no races)
            self._lockfile = None

    def __enter__(self) -> ControlServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def healthy(self) -> bool:
        """Every accept loop is running (for the service's systemd watchdog)."""
        return bool(self._threads) and all(th.is_alive() for th in self._threads)

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    # ------------------------------------------------------------------ socket file
    def _bind_unix(self) -> socket.socket:
        path = self.path
        if len(os.fsencode(path)) > _SUN_PATH_MAX - 12:  # room for the temporary suffix
            raise SocketPathError(
                f"control socket path {str(path)!r} is too long for a Unix socket "
                f"(at most {_SUN_PATH_MAX - 12} bytes)"
            )
        if not path.parent.is_dir():
            raise SocketPathError(
                f"control socket directory {str(path.parent)!r} does not exist "
                "(systemd: RuntimeDirectory=mavtraj creates /run/mavtraj)"
            )
        lock_path = path.with_name(path.name + ".lock")
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        except OSError as exc:
            raise SocketPathError(f"cannot open lock file {str(lock_path)!r}: {exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EACCES):
                raise DaemonAlreadyRunning(
                    f"another mavtraj daemon holds {str(lock_path)!r}: not starting"
                ) from None
            raise SocketPathError(f"cannot lock {str(lock_path)!r}: {exc}") from None
        self._lockfile = fd
        try:
            self._clear_stale(path)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                old = os.umask(0o177)  # the socket is born 0600: no window with wider access
                try:
                    sock.bind(str(tmp))
                finally:
                    os.umask(old)
                os.chmod(tmp, 0o600)
                sock.listen(16)
                os.rename(tmp, path)  # atomic: clients see no socket or the finished one
                self._inode = os.stat(path).st_ino
            except OSError as exc:
                sock.close()
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                raise SocketPathError(
                    f"cannot create the control socket {str(path)!r}: {exc.strerror or exc}"
                ) from None
        except BaseException:
            os.close(fd)
            self._lockfile = None
            raise
        log.info("control API on %s (mode 0600)", path)
        return sock

    @staticmethod
    def _clear_stale(path: Path) -> None:
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            return
        if not stat.S_ISSOCK(st.st_mode):
            raise SocketPathError(f"{str(path)!r} exists and is not a socket: not touching it")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        probe.settimeout(1.0)
        try:
            probe.connect(str(path))
        except (ConnectionRefusedError, FileNotFoundError):
            log.warning("removing stale control socket %s", path)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
            return
        except OSError as exc:
            raise SocketPathError(f"cannot probe {str(path)!r}: {exc}") from None
        finally:
            probe.close()
        raise DaemonAlreadyRunning(f"a daemon is listening on {str(path)!r}: not starting")

    def _remove_socket_file(self) -> None:
        if self._inode is None:
            return
        with contextlib.suppress(OSError):
            if os.lstat(self.path).st_ino == self._inode:  # still ours
                os.unlink(self.path)
        self._inode = None

    # ------------------------------------------------------------------ clients
    def _accept_loop(self, lst: socket.socket, kind: str) -> None:
        while not self._stop.is_set():
            try:
                sock, _ = lst.accept()
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            sock.settimeout(SEND_TIMEOUT_S)
            with self._lock:
                full = len(self._clients) >= self.limits.max_clients
            if full:
                self._count("refused_connections")
                with contextlib.suppress(OSError):
                    sock.sendall(
                        protocol.dumps(
                            protocol.error_reply(
                                None,
                                "too_many_clients",
                                f"at most {self.limits.max_clients} clients (control.max_clients)",
                            )
                        )
                    )
                sock.close()
                continue
            client = _Client(self, sock, kind)
            with self._lock:
                self._clients.add(client)
            self._count("connections")
            client.start()

    def _forget(self, client: _Client) -> None:
        with self._lock:
            self._clients.discard(client)

    def _count(self, name: str) -> None:
        with self._lock:
            self.counters[name] += 1

    def _on_event(self, ev: EngineEvent) -> None:
        """Called from the engine's threads: never blocks."""
        with self._lock:
            subs = [c for c in self._clients if c.subscribed]
            self.counters["events"] += 1
        if not subs:
            return
        payload = protocol.dumps(protocol.event_dict(ev, next(self._seq)))
        for c in subs:
            c.send(payload)

    # ------------------------------------------------------------------ requests
    def _reply(self, client: _Client, msg: dict[str, Any]) -> None:
        client.send(protocol.dumps(msg))

    def _error(self, client: _Client, rid: Any, code: str, message: str, fld: Any) -> None:
        self._count("errors")
        log.info("control request %r refused: %s (%s)", rid, message, code)
        self._reply(client, protocol.error_reply(rid, code, message, fld))

    def _handle(self, client: _Client, line: bytes) -> None:
        self._count("requests")
        try:
            req = protocol.parse_request(line, self.limits.default_hold_s)
        except protocol.ProtocolError as exc:
            self._error(client, exc.request_id, exc.code, exc.message, exc.field)
            return
        if (
            client.kind == "tcp"
            and self._token is not None
            and not (req.token is not None and hmac.compare_digest(req.token.encode(), self._token))
        ):
            self._error(client, req.id, "unauthorized", "missing or wrong token", "token")
            return
        try:
            result = self._dispatch(client, req)
        except RequestRefused as exc:
            self._error(client, req.id, exc.code, exc.message, exc.field_name)
            return
        except protocol.ProtocolError as exc:
            self._error(client, req.id, exc.code, exc.message, exc.field)
            return
        except MavtrajError as exc:
            self._error(client, req.id, "refused", str(exc), None)
            return
        except Exception as exc:  # the daemon keeps serving whatever one request does
            log.exception("control request %r failed", req.id)
            self._error(client, req.id, "internal", f"{type(exc).__name__}: {exc}", None)
            return
        self._reply(client, protocol.ok_reply(req.id, result))

    def _dispatch(self, client: _Client, req: protocol.Request) -> dict[str, Any]:
        eng = self.engine
        if req.cmd == "goto":
            assert req.goto is not None
            goals = resolve_waypoints(req.goto.waypoints, eng.status().origin)
            if self.fence is not None:
                for i, g in enumerate(goals):
                    v = self.fence.check_point(g.position_ned_m)
                    if v is not None:
                        raise RequestRefused("geofence", f"goals[{i}]: {v.message}", f"goals[{i}]")
            receipt = eng.submit(req.goto)
            return {"plan_id": receipt.plan_id, "goals": protocol.json_safe(receipt.goals)}
        if req.cmd == "hold":
            eng.hold()
            return {"accepted": "hold"}
        if req.cmd == "land":
            eng.land()
            return {"accepted": "land"}
        if req.cmd == "cancel":
            eng.cancel()
            return {"accepted": "cancel"}
        if req.cmd == "subscribe":
            client.subscribed = True
            return {"subscribed": True}
        assert req.cmd == "status"
        out = protocol.status_dict(eng.status())
        with self._lock:
            out["control"] = {**self.counters, "clients": len(self._clients)}
        if self.fence is not None:
            out["geofence"] = self.fence.as_dict()
        if self._extra_status is not None:
            out.update(self._extra_status())
        return out


def _is_loopback(host: str) -> bool:
    import ipaddress

    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _family(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET

"""The mock's end of a MAVLink link: UDP or TCP socket, MAVLink 2 framing by pymavlink,
seeded loss / latency / jitter, link cut, a .tlog recorder and traffic counters.

Connection strings follow pymavlink: ``udpin:HOST:PORT`` (listen; reply to the address
last heard from), ``udpout:HOST:PORT`` (send to HOST:PORT from an ephemeral port),
``tcpin:HOST:PORT`` (serve one client at a time, like ArduPilot SITL), ``tcp:HOST:PORT``
(connect to a server, retrying). PORT 0 asks the OS for a free port (``.port``).
"""

from __future__ import annotations

import collections
import contextlib
import ipaddress
import logging
import random
import socket
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from sitl_mocks.options import Faults, MockConfigError

__all__ = ["LinkEndpoint", "parse_link"]

log = logging.getLogger(__name__)

_TLOG_HEADER = struct.Struct(">Q")


@dataclass(frozen=True, slots=True)
class LinkSpec:
    """A parsed connection string."""

    kind: str  # "udpin" | "udpout" | "tcpin" | "tcp"
    host: str
    port: int


def parse_link(link: str, allow_remote: bool) -> LinkSpec:
    """Parse ``kind:host:port``; refuse a non-loopback host unless ``allow_remote``."""
    parts = link.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout", "tcpin", "tcp", "udp"):
        raise MockConfigError(
            f"link {link!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT "
            "or tcp:HOST:PORT"
        )
    kind, host, port_s = parts
    if kind == "udp":
        kind = "udpin"
    try:
        port = int(port_s)
    except ValueError:
        raise MockConfigError(f"link {link!r}: port {port_s!r} is not an integer") from None
    if not 0 <= port <= 65535:
        raise MockConfigError(f"link {link!r}: port {port} is out of range 0..65535")
    if kind in ("udpout", "tcp") and port == 0:
        raise MockConfigError(f"link {link!r}: an outgoing link needs a port")
    if not allow_remote and not _is_loopback(host):
        raise MockConfigError(
            f"link {link!r}: {host!r} is not a loopback address; the mock is loopback-only "
            "unless allow_remote=True (--allow-remote)"
        )
    return LinkSpec(kind, host, port)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class LinkEndpoint:
    """One MAVLink peer over one socket; all timing in sim seconds given by the caller."""

    def __init__(
        self,
        link: str,
        dialect: ModuleType,
        system_id: int,
        component_id: int,
        faults: Faults,
        rng: random.Random,
        allow_remote: bool = False,
        record_path: str | Path | None = None,
        epoch_offset_s: float | None = None,
    ) -> None:
        self.spec = parse_link(link, allow_remote)
        self.dialect = dialect
        self.system_id = system_id
        self.component_id = component_id
        self.faults = faults
        self.rng = rng
        self.cut = False
        self._epoch_offset_s = time.time() if epoch_offset_s is None else epoch_offset_s
        self._mav = self._new_mav()
        self._parser = self._new_mav()
        self._sock: socket.socket | None = None  # data socket (UDP, or connected TCP client)
        self._listen: socket.socket | None = None  # TCP server socket
        self._peer: tuple[str, int] | None = None
        self._tcp_retry_at_s = 0.0
        self._rx_queue: collections.deque[tuple[float, Any]] = collections.deque()
        self._tx_queue: collections.deque[tuple[float, bytes]] = collections.deque()
        self._tx_last_due_s = 0.0
        self._rx_last_due_s = 0.0
        self._record = open(record_path, "wb") if record_path is not None else None  # noqa: SIM115
        self.port = 0
        self.counters: dict[str, int] = collections.Counter()
        try:
            self._open()
        except OSError:
            self.close()
            raise

    # --- setup ---
    def _new_mav(self) -> Any:
        mav = self.dialect.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        mav.robust_parsing = True
        return mav

    def _open(self) -> None:
        spec = self.spec
        family = socket.AF_INET6 if ":" in spec.host else socket.AF_INET
        if spec.kind == "udpin":
            s = socket.socket(family, socket.SOCK_DGRAM)
            s.bind((spec.host, spec.port))
            s.setblocking(False)
            self._sock = s
            self.port = s.getsockname()[1]
        elif spec.kind == "udpout":
            s = socket.socket(family, socket.SOCK_DGRAM)
            s.bind(("::1" if family == socket.AF_INET6 else "127.0.0.1", 0))
            s.setblocking(False)
            self._sock = s
            self._peer = (spec.host, spec.port)
            self.port = spec.port
        elif spec.kind == "tcpin":
            s = socket.socket(family, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((spec.host, spec.port))
            s.listen(1)
            s.setblocking(False)
            self._listen = s
            self.port = s.getsockname()[1]
        else:  # tcp client
            self.port = spec.port

    def description(self) -> str:
        spec = self.spec
        return f"{spec.kind}:{spec.host}:{self.port}"

    def fileno_list(self) -> list[socket.socket]:
        """Sockets worth waiting on with select()."""
        out = []
        if self._sock is not None:
            out.append(self._sock)
        if self._listen is not None and self._sock is None:
            out.append(self._listen)
        return out

    @property
    def connected(self) -> bool:
        """True once there is a peer to send to (UDP: heard from / configured; TCP: client)."""
        if self.spec.kind.startswith("udp"):
            return self._peer is not None
        return self._sock is not None

    def close(self) -> None:
        for s in (self._sock, self._listen):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()
        self._sock = None
        self._listen = None
        if self._record is not None:
            self._record.close()
            self._record = None

    def reset_peer(self) -> None:
        """Forget the TCP client (used when the autopilot reboots); UDP keeps its peer."""
        if self.spec.kind in ("tcpin", "tcp") and self._sock is not None:
            self._drop_tcp()

    def _drop_tcp(self) -> None:
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.close()
        self._sock = None
        self._parser = self._new_mav()
        self.counters["tcp_disconnects"] += 1

    # --- receive ---
    def _read_raw(self, now_s: float) -> list[tuple[bytes, tuple[str, int] | None]]:
        chunks: list[tuple[bytes, tuple[str, int] | None]] = []
        kind = self.spec.kind
        if kind == "tcpin" and self._sock is None and self._listen is not None:
            try:
                conn, addr = self._listen.accept()
            except (BlockingIOError, InterruptedError):
                conn = None
            except OSError as exc:  # pragma: no cover
                log.warning("accept failed: %s", exc)
                conn = None
            if conn is not None:
                conn.setblocking(False)
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._sock = conn
                self._parser = self._new_mav()
                self.counters["tcp_accepts"] += 1
                log.info("TCP client connected from %s", addr)
        if kind == "tcp" and self._sock is None and now_s >= self._tcp_retry_at_s:
            self._tcp_retry_at_s = now_s + 1.0
            try:
                s = socket.create_connection((self.spec.host, self.spec.port), timeout=0.2)
                s.setblocking(False)
                self._sock = s
                self._parser = self._new_mav()
            except OSError:
                pass
        if self._sock is None:
            return chunks
        for _ in range(1000):
            try:
                addr = None
                if kind.startswith("udp"):
                    data, addr = self._sock.recvfrom(65535)
                else:
                    data = self._sock.recv(65536)
                    if not data:
                        log.info("TCP client disconnected")
                        self._drop_tcp()
                        break
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionError:
                # UDP: ICMP port unreachable from a peer that went away; TCP: reset
                self.counters["socket_errors"] += 1
                if not kind.startswith("udp"):
                    self._drop_tcp()
                break
            except OSError:
                self.counters["socket_errors"] += 1
                break
            self.counters["rx_bytes"] += len(data)
            chunks.append((data, addr))
        return chunks

    def poll(self, now_s: float) -> list[Any]:
        """Read the socket and return the received messages that are due at ``now_s``."""
        for data, addr in self._read_raw(now_s):
            if self.cut:
                self.counters["rx_cut"] += 1
                continue
            if addr is not None:
                # UDP: a datagram holds whole messages; never let garbage swallow the next one
                self._parser = self._new_mav()
            try:
                msgs = self._parser.parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed input even when robust
                self.counters["rx_bad"] += 1
                self._parser = self._new_mav()
                continue
            for msg in msgs:
                mtype = msg.get_type()
                if mtype == "BAD_DATA":
                    self.counters["rx_bad"] += 1
                    continue
                if mtype.startswith("UNKNOWN"):  # unknown id: no CRC check possible
                    self.counters["rx_unknown"] += 1
                    continue
                if addr is not None and self.spec.kind == "udpin":
                    self._peer = addr  # reply to whoever last sent valid MAVLink
                if self.faults.loss_up > 0.0 and self.rng.random() < self.faults.loss_up:
                    self.counters["rx_dropped"] += 1
                    continue
                self.counters["rx_msgs"] += 1
                self._write_record(now_s, msg.get_msgbuf())
                due = now_s + self._delay_s()
                due = max(due, self._rx_last_due_s)  # keep order
                self._rx_last_due_s = due
                self._rx_queue.append((due, msg))
        out = []
        while self._rx_queue and self._rx_queue[0][0] <= now_s + 1e-9:
            out.append(self._rx_queue.popleft()[1])
        return out

    def _delay_s(self) -> float:
        f = self.faults
        if f.latency_s <= 0.0 and f.jitter_s <= 0.0:
            return 0.0
        return f.latency_s + (self.rng.uniform(0.0, f.jitter_s) if f.jitter_s > 0.0 else 0.0)

    # --- send ---
    def send(self, msg: Any, now_s: float) -> None:
        """Encode and queue ``msg`` (a pymavlink message object) for sending."""
        buf = msg.pack(self._mav)
        self.counters["tx_msgs"] += 1
        if self.cut:
            self.counters["tx_cut"] += 1
            return
        if self.faults.loss_down > 0.0 and self.rng.random() < self.faults.loss_down:
            self.counters["tx_dropped"] += 1
            return
        self._write_record(now_s, buf)
        due = max(now_s + self._delay_s(), self._tx_last_due_s)
        self._tx_last_due_s = due
        if due <= now_s:
            self._send_raw(buf)
        else:
            self._tx_queue.append((due, buf))

    def flush(self, now_s: float) -> None:
        """Send the queued (delayed) messages that are due."""
        while self._tx_queue and self._tx_queue[0][0] <= now_s + 1e-9:
            self._send_raw(self._tx_queue.popleft()[1])

    def _send_raw(self, buf: bytes) -> None:
        if self._sock is None:
            self.counters["tx_no_peer"] += 1
            return
        try:
            if self.spec.kind.startswith("udp"):
                if self._peer is None:
                    self.counters["tx_no_peer"] += 1
                    return
                self._sock.sendto(buf, self._peer)
            else:
                self._sock.send(buf)
        except (BlockingIOError, InterruptedError):
            self.counters["tx_would_block"] += 1
        except ConnectionError:
            self.counters["socket_errors"] += 1
            if not self.spec.kind.startswith("udp"):
                self._drop_tcp()
        except OSError:
            self.counters["socket_errors"] += 1
        else:
            self.counters["tx_bytes"] += len(buf)

    # --- recording ---
    def _write_record(self, now_s: float, buf: bytes) -> None:
        if self._record is None:
            return
        t_us = int((self._epoch_offset_s + now_s) * 1e6)
        self._record.write(_TLOG_HEADER.pack(t_us) + bytes(buf))

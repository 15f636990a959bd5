"""A MAVLink telemetry log (.tlog) writer: for each message, an 8-byte big-endian
microsecond UNIX timestamp followed by the raw message bytes (pymavlink's and QGC's format).
Both directions are recorded.

Recording must never take a flight down: :meth:`TlogWriter.write` only puts the message on a
bounded queue (never blocks, never raises); a writer thread does the file I/O. A full queue
drops the message and counts it; a write error (disk full, I/O error) is logged once, kept in
:attr:`TlogWriter.error`, and every later message is dropped and counted.
"""

from __future__ import annotations

import logging
import queue
import struct
import threading
import time
from pathlib import Path
from typing import BinaryIO

from mavtraj.errors import LinkError

__all__ = ["QUEUE_SIZE", "TlogWriter"]

log = logging.getLogger(__name__)

QUEUE_SIZE = 4096  # messages (~20 s of a 50 Hz flight's traffic both ways)
_STOP = b""


class TlogWriter:
    def __init__(self, path: str | Path, queue_size: int = QUEUE_SIZE) -> None:
        self.path = str(path)
        try:
            self._f: BinaryIO | None = open(path, "wb")  # noqa: SIM115 - closed by the writer
        except OSError as exc:
            raise LinkError(f"cannot open tlog {str(path)!r} for writing: {exc}") from exc
        self._q: queue.Queue[bytes] = queue.Queue(maxsize=queue_size)
        self._lock = threading.Lock()
        self.count = 0  # messages written
        self.dropped = 0  # messages not written (queue full or after an error)
        self.error: str | None = None  # the first write error
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mavtraj-tlog", daemon=True)
        self._thread.start()

    def write(self, raw: bytes, unix_time_s: float | None = None) -> None:
        """Queue one message (never blocks, never raises)."""
        t = time.time() if unix_time_s is None else unix_time_s
        with self._lock:
            if self._closed or self.error is not None:
                self.dropped += 1
                return
        try:
            self._q.put_nowait(struct.pack(">Q", int(t * 1e6)) + bytes(raw))
        except queue.Full:
            with self._lock:
                self.dropped += 1

    def _run(self) -> None:
        f = self._f
        assert f is not None
        while True:
            item = self._q.get()
            if not item:  # _STOP
                break
            if self.error is not None:
                with self._lock:
                    self.dropped += 1
                continue
            try:
                f.write(item)
                if self._q.empty():
                    f.flush()
                with self._lock:
                    self.count += 1
            except (OSError, ValueError) as exc:
                with self._lock:
                    self.error = f"{self.path}: {exc}"
                    self.dropped += 1
                log.error("recording stopped (the flight goes on): %s", self.error)
        try:
            f.close()
        except OSError as exc:
            if self.error is None:
                with self._lock:
                    self.error = f"{self.path}: {exc}"
                log.error("recording could not be completed: %s", self.error)

    def stats(self) -> dict[str, object]:
        with self._lock:
            return {
                "path": self.path,
                "messages": self.count,
                "dropped": self.dropped,
                "error": self.error,
            }

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued, close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        while True:
            try:
                self._q.put(_STOP, timeout=0.1)
                break
            except queue.Full:
                if not self._thread.is_alive():
                    break
        self._thread.join(timeout_s)
        self._f = None

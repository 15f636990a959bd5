"""A MAVLink telemetry log (.tlog) writer: for each message, an 8-byte big-endian
microsecond UNIX timestamp followed by the raw message bytes (pymavlink's and QGC's format).
Both directions are recorded."""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path
from typing import BinaryIO

from mavtraj.errors import LinkError

__all__ = ["TlogWriter"]


class TlogWriter:
    def __init__(self, path: str | Path) -> None:
        try:
            self._f: BinaryIO | None = open(path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise LinkError(f"cannot open tlog {str(path)!r} for writing: {exc}") from exc
        self._lock = threading.Lock()
        self.count = 0

    def write(self, raw: bytes, unix_time_s: float | None = None) -> None:
        t = time.time() if unix_time_s is None else unix_time_s
        with self._lock:
            if self._f is None:
                return
            self._f.write(struct.pack(">Q", int(t * 1e6)) + bytes(raw))
            self.count += 1

    def close(self) -> None:
        with self._lock:
            if self._f is not None:
                self._f.close()
                self._f = None

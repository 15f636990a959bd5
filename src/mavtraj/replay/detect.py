"""Content-based log format detection: magic bytes first, then structure; the name is a hint.

* PX4 ULog: ``ULog`` 0x01 0x12 0x35 (PX4 ULog file format, "File Header").
* ArduPilot DataFlash binary: a message header 0xA3 0x95 then the FMT type 0x80 (AP_Logger
  ``HEAD_BYTE1/2`` and ``LOG_FORMAT_MSG``).
* MAVLink telemetry log (.tlog): an 8-byte big-endian UNIX time [us] then a MAVLink frame
  (0xFE v1 or 0xFD v2 start byte), and the next frame lined up after it.
* mavtraj's CSV (docs/replay.md): text whose first non-comment line is a header with ``t_s``.
"""

from __future__ import annotations

import struct
from pathlib import Path

from mavtraj.replay.types import LogFormatError

__all__ = ["FORMATS", "detect_format", "first_bytes_text"]

FORMATS = ("ulog", "dataflash", "tlog", "csv")
ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_MAGIC = b"\xa3\x95\x80"
# Plausible tlog stamps: 2001-09 .. 2096 in microseconds.
_TLOG_MIN_US, _TLOG_MAX_US = 1_000_000_000_000_000, 4_000_000_000_000_000
_KNOWN_OTHER = {
    b"\x89PNG": "a PNG image",
    b"\xff\xd8\xff": "a JPEG image",
    b"PK\x03\x04": "a ZIP archive",
    b"%PDF": "a PDF document",
    b"\x1f\x8b": "a gzip archive",
}


def first_bytes_text(head: bytes, n: int = 16) -> str:
    h = head[:n]
    return f"{h.hex(' ')} ({h!r})"


def _tlog_frame_len(buf: bytes, off: int) -> int | None:
    """Length of the tlog record (stamp + MAVLink frame) at ``off``, or None if not one."""
    if off + 10 > len(buf):
        return None
    (stamp,) = struct.unpack_from(">Q", buf, off)
    if not _TLOG_MIN_US <= stamp <= _TLOG_MAX_US:
        return None
    magic = buf[off + 8]
    plen = buf[off + 9]
    if magic == 0xFE:
        return 8 + 8 + plen
    if magic == 0xFD:
        if off + 11 > len(buf):
            return None
        signed = buf[off + 10] & 0x01
        return 8 + 12 + plen + (13 if signed else 0)
    return None


def looks_like_tlog(head: bytes) -> bool:
    n = _tlog_frame_len(head, 0)
    if n is None:
        return False
    if n + 10 > len(head):  # a single short frame: accept on the first record alone
        return True
    return _tlog_frame_len(head, n) is not None


def _looks_like_csv(head: bytes) -> bool:
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        # the head may end inside a multi-byte character
        try:
            text = head[:-4].decode("utf-8")
        except UnicodeDecodeError:
            return False
    for line in text.splitlines():
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cols = [c.strip() for c in s.split(",")]
        return "t_s" in cols
    return False


def detect_format(path: str | Path) -> str:
    """One of :data:`FORMATS`, or :class:`LogFormatError` naming what was seen."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(4096)
    except IsADirectoryError:
        raise LogFormatError(f"{p}: is a directory, not a log file") from None
    except OSError as exc:
        raise LogFormatError(f"cannot read {str(p)!r}: {exc.strerror}") from None
    if not head:
        raise LogFormatError(f"{p}: empty file (0 bytes): no log to replay")
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DATAFLASH_MAGIC):
        return "dataflash"
    if looks_like_tlog(head):
        return "tlog"
    if _looks_like_csv(head):
        return "csv"
    what = next((name for magic, name in _KNOWN_OTHER.items() if head.startswith(magic)), None)
    seen = f"; it looks like {what}" if what else ""
    raise LogFormatError(
        f"{p}: unknown log format{seen}: first bytes {first_bytes_text(head)}; expected a "
        "PX4 ULog, an ArduPilot DataFlash .BIN, a MAVLink .tlog or a mavtraj replay CSV"
    )

"""Tiny writers for synthetic logs of other firmware generations (tests only)."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

from pymavlink.DFReader import FORMAT_TO_STRUCT


class DataflashWriter:
    """Writes FMT messages and data messages of an ArduPilot DataFlash binary log."""

    def __init__(self) -> None:
        self.out = bytearray()
        self.fmts: dict[str, tuple[int, str, list[str]]] = {}
        self._next = 0x81

    def fmt(self, name: str, form: str, columns: str) -> None:
        typ = self._next
        self._next += 1
        size = 3 + struct.calcsize("<" + "".join(FORMAT_TO_STRUCT[c][0] for c in form))
        self.out += b"\xa3\x95\x80" + struct.pack(
            "<BB4s16s64s", typ, size, name.encode(), form.encode(), columns.encode()
        )
        self.fmts[name] = (typ, form, columns.split(","))

    def msg(self, name: str, *values: object) -> None:
        typ, form, cols = self.fmts[name]
        assert len(values) == len(cols), (name, values)
        packed = []
        for c, v in zip(form, values, strict=True):
            _, mul, _ = FORMAT_TO_STRUCT[c]
            if isinstance(v, str):
                packed.append(v.encode())
            elif mul is not None:
                packed.append(round(float(v) / mul))  # type: ignore[arg-type]
            else:
                packed.append(v)
        self.out += (
            b"\xa3\x95"
            + bytes([typ])
            + struct.pack("<" + "".join(FORMAT_TO_STRUCT[c][0] for c in form), *packed)
        )

    def save(self, path: Path) -> Path:
        path.write_bytes(bytes(self.out))
        return path


def write_tlog(path: Path, frames: Sequence[tuple[float, bytes]]) -> Path:
    """(unix time [s], raw MAVLink frame) records."""
    with open(path, "wb") as f:
        for t, raw in frames:
            f.write(struct.pack(">Q", int(t * 1e6)) + raw)
    return path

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


_ULOG_TYPES = {
    "uint64_t": "Q",
    "float": "f",
    "uint8_t": "B",
    "bool": "?",
    "int32_t": "i",
    "uint16_t": "H",
}


class UlogWriter:
    """A minimal PX4 ULog: header, formats, subscriptions and data messages."""

    def __init__(self, start_us: int = 0) -> None:
        self.out = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", start_us))
        self.topics: dict[str, tuple[int, str, list[str]]] = {}
        self.defs_done = False

    def _msg(self, typ: str, payload: bytes) -> None:
        self.out += struct.pack("<HB", len(payload), ord(typ)) + payload

    def topic(self, name: str, fields: Sequence[tuple[str, str]]) -> None:
        assert not self.defs_done, "formats come before the data section"
        fmt = name + ":" + "".join(f"{t} {n};" for t, n in fields)
        self._msg("F", fmt.encode())
        packing = "<" + "".join(_ULOG_TYPES[t] for t, _ in fields)
        self.topics[name] = (len(self.topics), packing, [n for _, n in fields])

    def data(self, name: str, *values: object) -> None:
        if not self.defs_done:
            self.defs_done = True
            for tname, (mid, _, _) in self.topics.items():
                self._msg("A", struct.pack("<BH", 0, mid) + tname.encode())
        mid, packing, _ = self.topics[name]
        self._msg("D", struct.pack("<H", mid) + struct.pack(packing, *values))

    def save(self, path: Path) -> Path:
        path.write_bytes(bytes(self.out))
        return path

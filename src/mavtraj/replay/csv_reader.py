"""mavtraj's replay CSV (docs/replay.md): one state sample per row, SI units, local NED.

Lines starting with ``#`` are comments. The first other line is the header. Required columns:
``t_s, n_m, e_m, d_m, vn_m_s, ve_m_s, vd_m_s``. Optional: ``yaw_rad, roll_rad, pitch_rad``
(ZYX, body FRD to NED), ``mode`` (the autopilot's name), ``armed`` (0/1), ``landed``
(``on_ground``/``in_air``/...), and a setpoint ``sp_n_m, sp_e_m, sp_d_m`` (and
``sp_vn_m_s, sp_ve_m_s, sp_vd_m_s``) that held from that row's time. Empty cells are "unknown".
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from pathlib import Path

from mavtraj.replay.modes import is_guided
from mavtraj.replay.types import LogFormatError, Setpoint, StateSample, Warnings

__all__ = ["REQUIRED_COLUMNS", "CsvReader"]

REQUIRED_COLUMNS = ("t_s", "n_m", "e_m", "d_m", "vn_m_s", "ve_m_s", "vd_m_s")
OPTIONAL_COLUMNS = (
    "yaw_rad",
    "roll_rad",
    "pitch_rad",
    "mode",
    "armed",
    "landed",
    "sp_n_m",
    "sp_e_m",
    "sp_d_m",
    "sp_vn_m_s",
    "sp_ve_m_s",
    "sp_vd_m_s",
)


class _CountingFile:
    def __init__(self, path: Path) -> None:
        self.f = open(path, encoding="utf-8", errors="replace", newline="")  # noqa: SIM115
        self.done = 0
        self.lineno = 0

    def __iter__(self) -> Iterator[str]:
        for line in self.f:
            self.done += len(line)
            self.lineno += 1
            if line.lstrip().startswith("#"):
                continue
            yield line


class CsvReader:
    format = "csv"
    time_base = "the CSV's t_s column, s"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.warnings = Warnings()
        self.bytes_total = self.path.stat().st_size
        self._file: _CountingFile | None = None

    @property
    def bytes_done(self) -> int:
        return self.bytes_total if self._file is None else min(self._file.done, self.bytes_total)

    def events(self) -> Iterator[StateSample | Setpoint]:
        self._file = cf = _CountingFile(self.path)
        try:
            rows = csv.reader(cf)
            header = next(rows, None)
            if header is None:
                raise LogFormatError(f"{self.path}: CSV has no header line")
            cols = [c.strip() for c in header]
            missing = [c for c in REQUIRED_COLUMNS if c not in cols]
            if missing:
                raise LogFormatError(
                    f"{self.path}: CSV header lacks required column(s) {', '.join(missing)} "
                    f"(has {', '.join(cols)})"
                )
            unknown = [c for c in cols if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
            if unknown:
                self.warnings.add("csv-unknown-cols", f"unknown CSV columns ignored: {unknown}")
            idx = {c: i for i, c in enumerate(cols)}
            for row in rows:
                line = cf.lineno
                if not row or all(not c.strip() for c in row):
                    continue
                try:
                    yield from self._row(row, idx)
                except (ValueError, IndexError) as exc:
                    self.warnings.add(
                        "csv-bad-row", f"CSV line {line}: unreadable row skipped ({exc})"
                    )
        finally:
            cf.f.close()

    def _row(self, row: list[str], idx: dict[str, int]) -> Iterator[StateSample | Setpoint]:
        def num(name: str) -> float | None:
            i = idx.get(name)
            if i is None or i >= len(row) or not row[i].strip():
                return None
            try:
                return float(row[i])
            except ValueError:
                raise ValueError(f"{name} = {row[i]!r} is not a number") from None

        def req(name: str) -> float:
            v = num(name)
            if v is None or not math.isfinite(v):
                raise ValueError(f"{name} = {row[idx[name]] if idx[name] < len(row) else ''!r}")
            return v

        t = req("t_s")
        p = (req("n_m"), req("e_m"), req("d_m"))
        v = (req("vn_m_s"), req("ve_m_s"), req("vd_m_s"))
        sp = (num("sp_n_m"), num("sp_e_m"), num("sp_d_m"))
        spv = (num("sp_vn_m_s"), num("sp_ve_m_s"), num("sp_vd_m_s"))
        if all(x is not None for x in sp) or all(x is not None for x in spv):
            yield Setpoint(
                t,
                (sp[0], sp[1], sp[2]) if all(x is not None for x in sp) else None,  # type: ignore[arg-type]
                (spv[0], spv[1], spv[2]) if all(x is not None for x in spv) else None,  # type: ignore[arg-type]
                None,
                "csv",
            )
        mode_i = idx.get("mode")
        mode = row[mode_i].strip() if mode_i is not None and mode_i < len(row) else ""
        armed_v = num("armed")
        landed_i = idx.get("landed")
        landed = row[landed_i].strip() if landed_i is not None and landed_i < len(row) else ""
        yield StateSample(
            t,
            p,
            v,
            num("yaw_rad"),
            num("roll_rad"),
            num("pitch_rad"),
            mode or "UNKNOWN",
            is_guided(mode),
            None if armed_v is None else armed_v != 0,
            landed or None,
            None,
            t,
        )

"""Value types of the replay: one state sample, one setpoint, the warnings collector.

Frames and units: positions [m] and velocities [m/s] in local NED (x north, y east, z down)
about the log's origin (the EKF origin where the log names one, else the first GPS fix);
angles [rad], yaw from north clockwise; times [s] on the log's own clock (see ``time_base``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Protocol

from mavtraj.errors import MavtrajError

__all__ = [
    "LogFormatError",
    "LogReader",
    "Setpoint",
    "StateSample",
    "Warnings",
]

Vec3 = tuple[float, float, float]


class LogFormatError(MavtrajError, ValueError):
    """The file is not a log mavtraj can read (unknown format, empty, unreadable header)."""


@dataclass(frozen=True, slots=True)
class StateSample:
    """One position/velocity estimate with the vehicle status that held at its time.

    ``armed`` / ``landed`` are None where the log does not say; ``heartbeat_t_s`` is the host
    time of the last autopilot HEARTBEAT (tlogs only; None where the format has no heartbeat).
    """

    t_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    yaw_rad: float | None
    roll_rad: float | None
    pitch_rad: float | None
    mode: str
    guided: bool  # the companion-controlled mode: PX4 OFFBOARD, ArduPilot GUIDED
    armed: bool | None
    landed: str | None  # a mavtraj.link.base.LandedState value, or None
    heartbeat_t_s: float | None = None  # on the recording host's clock, like host_t_s
    autopilot_t_s: float | None = None  # the autopilot's own stamp, for derivatives (jitter-free)
    host_t_s: float | None = None  # tlogs: the recording host's stamp [s since the first frame]
    # was the current mode entered on a GCS/companion command (True), by the pilot or a
    # failsafe (False), or does the log not say (None)?
    mode_commanded: bool | None = None


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One autopilot (or companion) setpoint in local NED; None for fields not set."""

    t_s: float
    position_ned_m: Vec3 | None
    velocity_ned_m_s: Vec3 | None
    acceleration_ned_m_s2: Vec3 | None
    source: str  # e.g. "trajectory_setpoint", "PSCx", "SET_POSITION_TARGET_LOCAL_NED"


@dataclass
class Warnings:
    """Warnings deduplicated by key, each with its first message and a count (bounded)."""

    limit: int = 50
    _items: dict[str, list[object]] = field(default_factory=dict)

    def add(self, key: str, message: str) -> None:
        item = self._items.get(key)
        if item is not None:
            item[1] = int(str(item[1])) + 1
            return
        if len(self._items) >= self.limit:
            key, message = "more", "more warnings were left out"
            if key in self._items:
                return
        self._items[key] = [message, 1]

    def as_list(self) -> list[str]:
        out = []
        for message, count in self._items.values():
            n = int(str(count))
            out.append(str(message) if n == 1 else f"{message} ({n} times)")
        return out

    def __len__(self) -> int:
        return len(self._items)


class LogReader(Protocol):
    """What every reader offers. ``events`` streams samples in log order (memory flat)."""

    format: str
    time_base: str
    warnings: Warnings
    bytes_total: int

    @property
    def bytes_done(self) -> int: ...

    def events(self) -> Iterator[StateSample | Setpoint]: ...

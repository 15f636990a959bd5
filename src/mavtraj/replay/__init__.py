"""Replay recorded telemetry (tlog, ULog, DataFlash, CSV) through mavtraj's own solver and
watchdog, offline and deterministically: segments, what-if optima, watchdog decisions, tracking
statistics, drag identification; one log or a fleet's archive. See docs/replay.md."""

from mavtraj.replay.detect import FORMATS, detect_format
from mavtraj.replay.engine import DEFAULT_PROFILE, ReplayOptions, open_reader, replay_file
from mavtraj.replay.types import LogFormatError, Setpoint, StateSample

__all__ = [
    "DEFAULT_PROFILE",
    "FORMATS",
    "LogFormatError",
    "ReplayOptions",
    "Setpoint",
    "StateSample",
    "detect_format",
    "open_reader",
    "replay_file",
]

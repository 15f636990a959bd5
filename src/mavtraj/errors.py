"""The exception tree. Every error mavtraj raises is a :class:`MavtrajError`.

Leaves also subclass the built-in that fits, so callers may catch ``ValueError``,
``OSError`` or ``TimeoutError`` without importing mavtraj.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "EngagementError",
    "InvalidInputError",
    "LinkError",
    "LinkTimeoutError",
    "MavtrajError",
]


class MavtrajError(Exception):
    """Root of every error raised by mavtraj."""


class InvalidInputError(MavtrajError, ValueError):
    """A value given to mavtraj is not acceptable (NaN, out of range, wrong shape).

    The message names the field, the axis where it applies, the value and the bound.
    """


class ConfigError(InvalidInputError):
    """A configuration file is malformed or has unknown or invalid keys."""


class LinkError(MavtrajError, OSError):
    """The link to the autopilot failed (cannot open, lost, malformed traffic)."""


class LinkTimeoutError(LinkError, TimeoutError):
    """The autopilot did not answer in time (no heartbeat, no COMMAND_ACK)."""


class EngagementError(MavtrajError, RuntimeError):
    """The autopilot refused to engage (mode change or arming refused or overridden)."""


class AutopilotMismatchError(EngagementError):
    """The autopilot is not the kind the user said (``--autopilot``); mavtraj will not engage."""


class FlightAbortedError(MavtrajError, RuntimeError):
    """A flight that had started was ended early (pilot took over, link lost, watchdog)."""

"""Autopilot links behind one narrow interface (:class:`~mavtraj.link.base.AutopilotLink`)."""

from mavtraj.link.base import (
    AutopilotIdentity,
    AutopilotKind,
    AutopilotLink,
    FlightMode,
    LandedState,
    LinkHealth,
    VehicleState,
)

__all__ = [
    "AutopilotIdentity",
    "AutopilotKind",
    "AutopilotLink",
    "FlightMode",
    "LandedState",
    "LinkHealth",
    "VehicleState",
]

"""The flight watchdog: a pure decision from (plan, latest state, link health) to an action.

No sockets, no clock: the caller passes the planned position at the telemetry sample's time,
and the watchdog answers continue / replan / hold / abort with a reason.

Every comparison is written so that NaN fails safe: non-finite telemetry (a position or
velocity with NaN/inf, NaN ages) is telemetry lost, never CONTINUE.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from mavtraj.errors import InvalidInputError
from mavtraj.link.base import LinkHealth, VehicleState

__all__ = ["Action", "Decision", "Reason", "WatchdogLimits", "decide", "finite3"]

Vec3 = tuple[float, float, float]


class Action(enum.Enum):
    CONTINUE = "continue"
    REPLAN = "replan"  # plan again from the measured state to the same goal
    HOLD = "hold"  # stop the plan, hold where the vehicle is, keep control
    ABORT = "abort"  # stop streaming now, hand control back


class Reason(enum.Enum):
    NOMINAL = "nominal"
    LINK_LOST = "link_lost"  # no autopilot HEARTBEAT
    TELEMETRY_LOST = "telemetry_lost"  # no position telemetry
    PILOT_TAKEOVER = "pilot_takeover"  # the mode left OFFBOARD/GUIDED without us
    DISARMED = "disarmed"
    DEVIATION = "deviation"  # tracking error above the replan threshold
    LARGE_DEVIATION = "large_deviation"  # tracking error beyond what a replan should fix
    INVALID_PLAN = "invalid_plan"  # the planned position is not finite (never fly it)
    BELOW_FLOOR = "below_floor"  # a replan would dip below the altitude floor
    STREAM_FAILED = "stream_failed"  # the setpoint/heartbeat thread died (an internal error)


def finite3(v: Vec3 | None) -> bool:
    """True for three finite numbers (NaN/inf and None are not)."""
    return v is not None and len(v) == 3 and all(math.isfinite(x) for x in v)


@dataclass(frozen=True, slots=True)
class WatchdogLimits:
    """Thresholds. Ages [s] on the wall clock; deviations [m]."""

    heartbeat_timeout_s: float = 3.0  # ~3 missed 1 Hz heartbeats
    telemetry_timeout_s: float = 1.0
    silent_heartbeat_s: float = 1.5  # with telemetry stale too, a heartbeat this old = link lost
    replan_deviation_m: float = 1.5
    hold_deviation_m: float = 10.0
    max_replans: int = 3

    def __post_init__(self) -> None:
        for name in (
            "heartbeat_timeout_s",
            "telemetry_timeout_s",
            "silent_heartbeat_s",
            "replan_deviation_m",
            "hold_deviation_m",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidInputError(f"WatchdogLimits.{name} must be > 0, got {v!r}")
        if self.hold_deviation_m <= self.replan_deviation_m:
            raise InvalidInputError(
                "WatchdogLimits.hold_deviation_m must exceed replan_deviation_m, got "
                f"{self.hold_deviation_m!r} <= {self.replan_deviation_m!r}"
            )
        if self.max_replans < 0:
            raise InvalidInputError(
                f"WatchdogLimits.max_replans must be >= 0, got {self.max_replans}"
            )


@dataclass(frozen=True, slots=True)
class Decision:
    action: Action
    reason: Reason
    deviation_m: float | None = None


def decide(
    expected_position_ned_m: Vec3 | None,
    state: VehicleState,
    health: LinkHealth,
    replans_done: int,
    limits: WatchdogLimits = WatchdogLimits(),
) -> Decision:
    """What to do now. ``expected_position_ned_m`` is the plan at the state's sample time
    (None when no plan is being flown, e.g. while holding)."""
    telemetry_stale = not health.telemetry_age_s <= limits.telemetry_timeout_s
    if not health.heartbeat_age_s <= limits.heartbeat_timeout_s or (
        telemetry_stale and not health.heartbeat_age_s <= limits.silent_heartbeat_s
    ):
        return Decision(Action.ABORT, Reason.LINK_LOST)
    if not state.in_guided_mode:
        return Decision(Action.ABORT, Reason.PILOT_TAKEOVER)
    if not state.armed:
        return Decision(Action.ABORT, Reason.DISARMED)
    if (
        telemetry_stale
        or not finite3(state.position_ned_m)
        or (state.velocity_ned_m_s is not None and not finite3(state.velocity_ned_m_s))
    ):
        return Decision(Action.HOLD, Reason.TELEMETRY_LOST)
    if expected_position_ned_m is None:
        return Decision(Action.CONTINUE, Reason.NOMINAL)
    if not finite3(expected_position_ned_m):
        return Decision(Action.HOLD, Reason.INVALID_PLAN)
    assert state.position_ned_m is not None
    dev = math.dist(state.position_ned_m, expected_position_ned_m)
    if not dev <= limits.hold_deviation_m:  # NaN included
        return Decision(Action.HOLD, Reason.LARGE_DEVIATION, dev)
    if not dev <= limits.replan_deviation_m:
        if replans_done < limits.max_replans:
            return Decision(Action.REPLAN, Reason.DEVIATION, dev)
        return Decision(Action.HOLD, Reason.DEVIATION, dev)
    return Decision(Action.CONTINUE, Reason.NOMINAL, dev)

"""The one place that calls :func:`mavtraj.watchdog.decide` for the replay.

The live watchdog is a pure function of (expected position, latest VehicleState, LinkHealth,
replans done, limits). The replay rebuilds those from the log: ages are measured on the log's
clock at the live monitor's cadence (:data:`mavtraj.fly.MONITOR_PERIOD_S`). If ``decide``'s
signature changes (the daemon and safety work grow it), only this module must follow.
"""

from __future__ import annotations

from dataclasses import dataclass

from mavtraj.link.base import LandedState, LinkHealth, VehicleState
from mavtraj.replay.types import StateSample
from mavtraj.watchdog import Decision, WatchdogLimits, decide

__all__ = ["WatchdogInput", "replay_decide"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class WatchdogInput:
    t_s: float  # the tick [s, log clock]
    state: StateSample  # the latest state sample at the tick
    expected_position_ned_m: Vec3 | None  # the plan / setpoint at the tick
    replans_done: int
    as_if_guided: bool  # evaluate as if the companion were in control (a what-if segment)


def _landed(value: str | None) -> LandedState:
    try:
        return LandedState(value) if value is not None else LandedState.UNDEFINED
    except ValueError:
        return LandedState.UNDEFINED


def replay_decide(inp: WatchdogInput, limits: WatchdogLimits) -> Decision:
    """The live watchdog's decision for a recorded state.

    Heartbeat age: since the log's last autopilot HEARTBEAT, on the host clock (tlogs); formats
    without a link heartbeat (ULog, DataFlash, CSV) are written by the autopilot itself, so the
    link is taken as alive (age 0). Telemetry age: since the state sample. Unknown arming is
    taken as armed.
    """
    s = inp.state
    hb_age = 0.0
    if s.heartbeat_t_s is not None:
        # live, heartbeat ages are on the companion's wall clock: the tlog's host stamps
        host_now = (s.host_t_s if s.host_t_s is not None else s.t_s) + (inp.t_s - s.t_s)
        hb_age = max(0.0, host_now - s.heartbeat_t_s)
    tel_age = max(0.0, inp.t_s - s.t_s)
    vs = VehicleState(
        position_ned_m=s.position_ned_m,
        velocity_ned_m_s=s.velocity_ned_m_s,
        position_local_s=s.t_s,
        position_autopilot_s=s.autopilot_t_s,
        yaw_rad=s.yaw_rad,
        mode_name=s.mode,
        custom_mode=0,
        in_guided_mode=s.guided or inp.as_if_guided,
        armed=True if s.armed is None else s.armed,
        landed=_landed(s.landed),
        heartbeat_local_s=s.heartbeat_t_s,
    )
    health = LinkHealth(
        heartbeat_age_s=hb_age,
        telemetry_age_s=tel_age,
        heartbeat_rate_hz=0.0,
        telemetry_rate_hz=0.0,
        setpoints_sent=0,
    )
    return decide(inp.expected_position_ned_m, vs, health, inp.replans_done, limits)

"""The narrow autopilot-link interface the streamer, watchdog and ``fly`` talk to.

Implementations: :mod:`mavtraj.link.mavlink_link` (pymavlink, PX4 and ArduPilot dialects)
and :mod:`mavtraj.link.mavsdk_link` (MAVSDK, PX4). Tests may use any object that fits.
"""

from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mavtraj.clock import Clock
from mavtraj.setpoints import Setpoint

if TYPE_CHECKING:
    from mavtraj.link.mission import MissionItem
    from mavtraj.link.params import ParamReadResult

__all__ = [
    "AutopilotIdentity",
    "AutopilotKind",
    "AutopilotLink",
    "FlightMode",
    "LandedState",
    "LinkHealth",
    "PositionSample",
    "VehicleState",
]

Vec3 = tuple[float, float, float]


class AutopilotKind(enum.Enum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"
    OTHER = "other"


class LandedState(enum.Enum):
    UNDEFINED = "undefined"
    ON_GROUND = "on_ground"
    IN_AIR = "in_air"
    TAKEOFF = "takeoff"
    LANDING = "landing"


class FlightMode(enum.Enum):
    """The modes mavtraj commands, mapped to each autopilot's own numbers by the link."""

    GUIDED = "guided"  # PX4 OFFBOARD, ArduPilot GUIDED: the companion flies
    HOLD = "hold"  # PX4 AUTO.LOITER (Hold), ArduPilot LOITER (BRAKE if configured)
    LAND = "land"


@dataclass(frozen=True, slots=True)
class AutopilotIdentity:
    kind: AutopilotKind
    system_id: int
    component_id: int
    autopilot_code: int  # HEARTBEAT.autopilot (MAV_AUTOPILOT_*)
    vehicle_type: int  # HEARTBEAT.type (MAV_TYPE_*)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """The latest telemetry. Times: ``*_local_s`` are :func:`time.monotonic` at arrival;
    ``position_autopilot_s`` is the autopilot's own stamp (time_boot_ms / 1000) or None.
    """

    position_ned_m: Vec3 | None
    velocity_ned_m_s: Vec3 | None
    position_local_s: float | None
    position_autopilot_s: float | None
    yaw_rad: float | None
    mode_name: str  # e.g. "OFFBOARD", "AUTO.LOITER", "GUIDED", "STABILIZE"
    custom_mode: int
    in_guided_mode: bool  # OFFBOARD on PX4, GUIDED on ArduPilot
    armed: bool
    landed: LandedState
    heartbeat_local_s: float | None

    @property
    def has_position(self) -> bool:
        return self.position_ned_m is not None and self.velocity_ned_m_s is not None


@dataclass(frozen=True, slots=True)
class PositionSample:
    """One LOCAL_POSITION_NED-like sample: autopilot stamp [s] (or None), arrival [s, monotonic]."""

    autopilot_s: float | None
    local_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3


@dataclass(frozen=True, slots=True)
class LinkHealth:
    """Ages [s] since the last autopilot HEARTBEAT and position telemetry (inf if never) and
    measured rates [Hz] over the last few seconds."""

    heartbeat_age_s: float
    telemetry_age_s: float
    heartbeat_rate_hz: float
    telemetry_rate_hz: float
    setpoints_sent: int

    @property
    def ever_heard(self) -> bool:
        return math.isfinite(self.heartbeat_age_s)


class AutopilotLink(ABC):
    """A connection to one autopilot.

    Commands block until the autopilot confirms (from HEARTBEAT, not the ACK alone) or raise
    :class:`~mavtraj.errors.EngagementError` (refused/overridden) or
    :class:`~mavtraj.errors.LinkTimeoutError` (no answer). Commands must be safe to call
    while another thread streams setpoints with :meth:`send_setpoint`.
    """

    @abstractmethod
    def connect(self) -> None:
        """Open the transport and start identifying as an onboard computer."""

    @abstractmethod
    def identify(self, timeout_s: float) -> AutopilotIdentity:
        """Wait for the autopilot's HEARTBEAT and say what it is."""

    @abstractmethod
    def wait_ready(self, timeout_s: float) -> VehicleState:
        """Request telemetry and wait until a local position estimate is available."""

    @abstractmethod
    def state(self) -> VehicleState: ...

    @abstractmethod
    def health(self) -> LinkHealth: ...

    @abstractmethod
    def clock(self) -> Clock:
        """The clock setpoints should be timed on (the wall clock, or the autopilot's)."""

    @abstractmethod
    def send_setpoint(self, sp: Setpoint) -> None:
        """Send one local-NED target (non-blocking)."""

    @abstractmethod
    def set_mode(self, mode: FlightMode, timeout_s: float) -> None: ...

    @abstractmethod
    def arm(self, timeout_s: float) -> None: ...

    def disarm(self, timeout_s: float) -> None:
        """Disarm (not forced: autopilots refuse it in the air) and wait for confirmation."""
        raise NotImplementedError(f"{type(self).__name__} cannot disarm")

    @abstractmethod
    def takeoff(self, altitude_m: float, timeout_s: float) -> None:
        """ArduPilot: MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home (returns once accepted)."""

    @abstractmethod
    def close(self) -> None:
        """Stop heartbeats and receiving; close the transport. Idempotent."""

    @property
    @abstractmethod
    def kind(self) -> AutopilotKind: ...

    def drain_positions(self) -> list[PositionSample]:
        """Position samples received since the last call (oldest first).

        The default polls :meth:`state` and so sees at most one sample per call.
        """
        st = self.state()
        if st.position_ned_m is None or st.velocity_ned_m_s is None or st.position_local_s is None:
            return []
        if st.position_local_s == getattr(self, "_drain_last", None):
            return []
        self._drain_last = st.position_local_s
        return [
            PositionSample(
                st.position_autopilot_s, st.position_local_s, st.position_ned_m, st.velocity_ned_m_s
            )
        ]

    def read_params(self, names: Iterable[str], timeout_s: float | None = None) -> ParamReadResult:
        """Read named autopilot parameters; names it lacks are reported in ``missing``.

        The default (a backend without a PARAM client) reports every name missing.
        """
        from mavtraj.link.params import ParamReadResult

        return ParamReadResult(values={}, missing=tuple(dict.fromkeys(names)))

    def download_mission(self, timeout_s: float | None = None) -> list[MissionItem]:
        """Download the autopilot's stored mission (MAVLink mission protocol, type MISSION).

        The default (a backend without a mission client) raises :class:`LinkError`.
        """
        from mavtraj.errors import LinkError

        raise LinkError(f"{type(self).__name__} cannot download missions")

    def stop_setpoints(self) -> None:  # noqa: B027 - optional hook
        """Tell the backend that the stream ended on purpose (MAVSDK: stop its own resend)."""

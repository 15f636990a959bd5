"""The narrow interface the daemon's service drives: one flight engine, goals in, events out.

The service (control socket, signals, systemd) never touches a link, a stream or a plan: it
submits :class:`GotoRequest` s, asks for ``hold`` / ``land`` / ``cancel``, reads a
:class:`EngineStatus` snapshot and subscribes to :class:`EngineEvent` s. Everything here is a
frozen value object; frames and units are explicit (local NED, metres, seconds, SI).

The engine behind it will be the flight state machine extracted from ``mavtraj.fly`` (issue 9,
item 1): idle -> engaging -> taking off -> flying -> holding -> handing over. Until then
:mod:`mavtraj.daemon.engine_adapter` implements this Protocol over the public ``fly()`` API.

Contract of an implementation:

- :meth:`Engine.submit` validates (arming policy, geofence on the goals and on the plans it
  will fly) and either refuses with :class:`RequestRefused` (a reason code and a message
  naming the field and value) or queues the goals, replacing any plan in progress, and
  returns a :class:`SubmitReceipt`. It never blocks on the flight.
- It arms only when the request asks (``GotoRequest.arm``) AND the configuration allows.
- ``hold`` / ``land`` / ``cancel`` return once the command is issued (not when it completes).
- Event callbacks are called from the engine's threads and must return promptly (never block);
  the server only enqueues into bounded per-client queues.
- A measured position outside the geofence in flight ends the flight with a hold
  (``FlightEnded.status`` "geofence_breach").
- Every accepted request ends with exactly one :class:`FlightEnded` event carrying the
  ``mavtraj fly`` summary dict (strict JSON after :func:`mavtraj.daemon.protocol.json_safe`)
  and its exit code; a plan replaced by a newer request, held, cancelled or landed ends with
  status "superseded", "held", "cancelled" or "landing" (exit code 130).
- :meth:`Engine.set_policy` replaces the arming policy and the fence at run time (SIGHUP).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from mavtraj.daemon.geofence import Geofence
from mavtraj.errors import InvalidInputError, MavtrajError
from mavtraj.frames import Geodetic, geodetic_to_ned

__all__ = [
    "Engine",
    "EngineEvent",
    "EnginePolicy",
    "EngineState",
    "EngineStatus",
    "FlightEnded",
    "Goal",
    "GotoRequest",
    "Progress",
    "RequestRefused",
    "StateChanged",
    "SubmitReceipt",
    "Waypoint",
    "resolve_waypoints",
]

Vec3 = tuple[float, float, float]

MAX_WAYPOINTS = 100  # one request; a longer route is several requests (bounded memory)


class EngineState(enum.Enum):
    """The flight state machine's states (issue 9, item 1)."""

    WAITING_FOR_AUTOPILOT = "waiting_for_autopilot"  # no autopilot heard yet (or link lost)
    IDLE = "idle"  # not flying a plan; the autopilot owns the vehicle
    ENGAGING = "engaging"  # pre-stream, mode change, arming
    TAKING_OFF = "taking_off"
    FLYING = "flying"  # streaming a plan
    HOLDING = "holding"  # at a goal (its hold time) or holding after a hold request
    HANDING_OVER = "handing_over"  # PX4 Hold / ArduPilot GUIDED position hold, stream stops
    LANDING = "landing"  # a land request was handed to the autopilot


def _finite(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InvalidInputError(f"{name} must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise InvalidInputError(f"{name} must be finite, got {x!r}")
    return x


def _vec3(name: str, v: Any) -> Vec3:
    if not isinstance(v, list | tuple):
        raise InvalidInputError(f"{name} must be a list of 3 numbers, got {v!r}")
    if len(v) != 3:
        raise InvalidInputError(f"{name} must have 3 components (N, E, D), got {len(v)}")
    a = [_finite(f"{name}[{i}]", x) for i, x in enumerate(v)]
    return (a[0], a[1], a[2])


def _positive(name: str, v: float | None) -> None:
    if v is not None and not (math.isfinite(v) and v > 0):
        raise InvalidInputError(f"{name} must be > 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One goal as a client gives it: local NED [m] about the autopilot's local origin, or
    geodetic (WGS-84 lat/lon [deg], height [m] on the same datum as the origin)."""

    position_ned_m: Vec3 | None = None
    geodetic: Geodetic | None = None
    velocity_ned_m_s: Vec3 = (0.0, 0.0, 0.0)  # velocity to arrive with [m/s, NED]
    max_speed_m_s: float | None = None
    duration_s: float | None = None  # fixed flight time; None: the optimal (free) time
    time_weight: float | None = None  # C_I [N^2]; None: the vehicle profile's
    hold_s: float = 1.0  # hold this long at the goal before the next one / hand-over

    def __post_init__(self) -> None:
        if (self.position_ned_m is None) == (self.geodetic is None):
            raise InvalidInputError("a waypoint needs exactly one of position_ned_m or geodetic")
        if self.position_ned_m is not None:
            object.__setattr__(self, "position_ned_m", _vec3("position_ned_m", self.position_ned_m))
        object.__setattr__(
            self, "velocity_ned_m_s", _vec3("velocity_ned_m_s", self.velocity_ned_m_s)
        )
        _positive("max_speed_m_s", self.max_speed_m_s)
        _positive("duration_s", self.duration_s)
        if self.time_weight is not None and not (
            math.isfinite(self.time_weight) and self.time_weight >= 0
        ):
            raise InvalidInputError(f"time_weight must be >= 0, got {self.time_weight!r}")
        if not (math.isfinite(self.hold_s) and 0.0 <= self.hold_s <= 3600.0):
            raise InvalidInputError(f"hold_s must be in [0, 3600] s, got {self.hold_s!r}")


@dataclass(frozen=True, slots=True)
class Goal:
    """A waypoint resolved to local NED [m] (what the engine flies and the geofence checks)."""

    position_ned_m: Vec3
    velocity_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    max_speed_m_s: float | None = None
    duration_s: float | None = None
    time_weight: float | None = None
    hold_s: float = 1.0


def resolve_waypoints(waypoints: tuple[Waypoint, ...], origin: Geodetic | None) -> tuple[Goal, ...]:
    """Local NED goals; geodetic waypoints are converted about ``origin`` (WGS-84, exact)."""
    out = []
    for i, w in enumerate(waypoints):
        if w.position_ned_m is not None:
            p = w.position_ned_m
        else:
            assert w.geodetic is not None
            if origin is None:
                raise InvalidInputError(
                    f"goals[{i}].geodetic: no local origin is known (configure [origin] or "
                    "wait for the autopilot's GPS_GLOBAL_ORIGIN); give the goal in NED"
                )
            v = geodetic_to_ned(w.geodetic, origin)
            p = (float(v[0]), float(v[1]), float(v[2]))
        out.append(
            Goal(p, w.velocity_ned_m_s, w.max_speed_m_s, w.duration_s, w.time_weight, w.hold_s)
        )
    return tuple(out)


@dataclass(frozen=True, slots=True)
class GotoRequest:
    """Fly ``waypoints`` in order (each one a separate plan today; routes come later)."""

    waypoints: tuple[Waypoint, ...]
    arm: bool = False  # the client allows arming; the config must allow it too

    def __post_init__(self) -> None:
        if not 1 <= len(self.waypoints) <= MAX_WAYPOINTS:
            raise InvalidInputError(
                f"goals must hold 1 to {MAX_WAYPOINTS} waypoints, got {len(self.waypoints)}"
            )


@dataclass(frozen=True, slots=True)
class SubmitReceipt:
    plan_id: int  # events of this request's flight carry it
    goals: tuple[Goal, ...]  # as resolved to NED


class RequestRefused(MavtrajError):
    """The engine will not fly this request. ``code`` is stable (clients may switch on it)."""

    def __init__(self, code: str, message: str, field_name: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.field_name = field_name


@dataclass(frozen=True, slots=True)
class StateChanged:
    state: EngineState
    plan_id: int | None
    goal_index: int | None
    reason: str  # why (e.g. "goal", "hold request", "pilot_takeover", "geofence: ceiling")
    kind: str = "state"


@dataclass(frozen=True, slots=True)
class Progress:
    plan_id: int
    goal_index: int
    position_ned_m: Vec3 | None
    distance_to_goal_m: float | None
    kind: str = "progress"


@dataclass(frozen=True, slots=True)
class FlightEnded:
    """The end of a request's flight (all goals reached, or the first one that ended not ok).

    ``summary`` is the ``mavtraj fly`` summary dict of the last goal flown, ``exit_code`` its
    exit code (0 ok; see ``mavtraj.fly``)."""

    plan_id: int
    goals_done: int
    goals_total: int
    status: str
    exit_code: int
    message: str
    summary: Mapping[str, Any] = field(default_factory=dict)
    kind: str = "flight_ended"


EngineEvent = StateChanged | Progress | FlightEnded


@dataclass(frozen=True, slots=True)
class EngineStatus:
    """A snapshot for ``mavtraj status``. ``link`` holds ages [s] and rates [Hz]."""

    state: EngineState
    autopilot: str  # "px4" | "ardupilot" | "other"
    plan_id: int | None
    goal_index: int | None
    goals: tuple[Goal, ...]
    position_ned_m: Vec3 | None
    mode: str
    armed: bool | None
    link: Mapping[str, float]
    origin: Geodetic | None
    last_result: Mapping[str, Any] | None  # the last FlightEnded, as a dict
    notes: tuple[str, ...] = ()  # limits of this engine the operator should know


@runtime_checkable
class Engine(Protocol):
    """What the daemon's service drives. See the module docstring for the contract."""

    def start(self) -> None:
        """Connect and wait for the autopilot in the background; returns at once."""

    def submit(self, request: GotoRequest) -> SubmitReceipt: ...

    def hold(self) -> None: ...

    def land(self) -> None: ...

    def cancel(self) -> None: ...

    def status(self) -> EngineStatus: ...

    def subscribe(self, callback: Callable[[EngineEvent], None]) -> Callable[[], None]:
        """Call ``callback`` for every event; returns the unsubscribe function."""

    def set_policy(self, policy: EnginePolicy) -> None:
        """Replace the arming policy and the geofence (for the next requests and checks)."""

    def shutdown(self, timeout_s: float) -> None:
        """Stop: a flight in progress is ended with a hold / hand-over, then the link closes."""


@dataclass(frozen=True, slots=True)
class EnginePolicy:
    """What the operator's configuration allows; replaceable at run time (SIGHUP)."""

    allow_arm: bool = False  # arm only when a request asks AND this is true
    fence: Geofence | None = None  # None: no fence

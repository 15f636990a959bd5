"""Options, faults and vehicle parameters of the mock autopilots (frozen value objects).

Frames: every position/velocity is local NED (x north, y east, z down) in metres and
metres per second, with the origin at the local (EKF) origin.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "FAULT_KINDS",
    "Faults",
    "MockConfigError",
    "MockOptions",
    "ScheduledFault",
    "VehicleParams",
    "load_vehicle",
]


class MockConfigError(ValueError):
    """An option, fault or vehicle profile given to a mock is not acceptable."""


#: Faults that can be scheduled (``ScheduledFault.kind``) or triggered with ``mock.inject``.
FAULT_KINDS = (
    "position_jump",  # estimator reset: reported position jumps by offset_ned_m
    "pilot_takeover",  # RC pilot switches mode (PX4: POSCTL, ArduPilot: LOITER)
    "link_cut",  # all traffic dropped both ways (for duration_s if > 0)
    "link_restore",  # end a link cut
    "reboot",  # autopilot reboots: silent for ~1.5 s, then boots disarmed
    "gust",  # one wind gust of offset_ned_m [m/s] lasting duration_s
)


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Vehicle parameters for the mock physics (SI units)."""

    name: str = "built-in small quad"
    mass_kg: float = 1.388
    drag_kg_s: float = 0.08  # linear drag on air-relative velocity: D = -kd (v - wind)
    gravity_m_s2: float = 9.81  # magnitude; NED gravity is (0, 0, +g)
    max_thrust_n: float = 30.0
    max_tilt_deg: float = 35.0
    thrust_time_constant_s: float = 0.05
    #: quadratic drag on the air-relative velocity: D = -kq |v - wind| (v - wind) [kg/m]
    drag_quadratic_kg_m: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "mass_kg",
            "gravity_m_s2",
            "max_thrust_n",
            "max_tilt_deg",
            "thrust_time_constant_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise MockConfigError(f"vehicle {name} must be finite and > 0, got {value!r}")
        for name in ("drag_kg_s", "drag_quadratic_kg_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise MockConfigError(f"vehicle {name} must be finite and >= 0, got {value!r}")
        if self.max_tilt_deg >= 90.0:
            raise MockConfigError(f"vehicle max_tilt_deg must be < 90, got {self.max_tilt_deg!r}")
        weight_n = self.mass_kg * self.gravity_m_s2
        if self.max_thrust_n <= weight_n:
            raise MockConfigError(
                f"vehicle max_thrust_n={self.max_thrust_n!r} N cannot lift "
                f"its weight {weight_n:.1f} N"
            )


_VEHICLE_KEYS = {"mass_kg", "drag_kg_s", "gravity_m_s2", "max_thrust_n"}
_MOCK_KEYS = {"max_tilt_deg", "thrust_time_constant_s", "drag_quadratic_kg_m"}


def load_vehicle(path: str | Path | None) -> VehicleParams:
    """Read a vehicle profile (``configs/vehicles/*.toml``); ``None`` gives the built-in quad.

    Table ``[vehicle]`` supplies mass_kg, drag_kg_s, gravity_m_s2, max_thrust_n (other
    planner keys are ignored); table ``[mock]`` supplies max_tilt_deg,
    thrust_time_constant_s and drag_quadratic_kg_m. An unknown key in ``[mock]`` is an
    error naming the key.
    """
    if path is None:
        return VehicleParams()
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise MockConfigError(f"cannot read vehicle profile {str(p)!r}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise MockConfigError(f"vehicle profile {str(p)!r} is not valid TOML: {exc}") from exc
    vehicle = data.get("vehicle")
    if not isinstance(vehicle, dict):
        raise MockConfigError(f"vehicle profile {str(p)!r} has no [vehicle] table")
    mock = data.get("mock", {})
    if not isinstance(mock, dict):
        raise MockConfigError(f"vehicle profile {str(p)!r}: [mock] must be a table")
    unknown = sorted(set(mock) - _MOCK_KEYS)
    if unknown:
        raise MockConfigError(
            f"vehicle profile {str(p)!r}: unknown key {unknown[0]!r} in [mock] "
            f"(known: {', '.join(sorted(_MOCK_KEYS))})"
        )
    kwargs: dict[str, object] = {"name": str(vehicle.get("name", p.stem))}
    for key in sorted(_VEHICLE_KEYS | _MOCK_KEYS):
        table = vehicle if key in _VEHICLE_KEYS else mock
        if key in table:
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise MockConfigError(
                    f"vehicle profile {str(p)!r}: {key} must be a number, got {value!r}"
                )
            kwargs[key] = float(value)
    return VehicleParams(**kwargs)  # type: ignore[arg-type]


def _check_vec3(name: str, value: tuple[float, float, float]) -> None:
    if len(value) != 3 or not all(math.isfinite(float(v)) for v in value):
        raise MockConfigError(f"{name} must be three finite numbers (N, E, D), got {value!r}")


@dataclass(frozen=True, slots=True)
class MockOptions:
    """How a mock autopilot is started.

    ready_delay_s: sim seconds after boot before the autopilot is armable (PX4: pre-arm
    checks pass and home is set; ArduPilot: the EKF has a position estimate).
    ``None`` picks the test-friendly default: 1.0 s for PX4, 2.0 s for ArduPilot.
    params: initial parameter values by real name, in the autopilot's units (e.g.
    ``{"WPNAV_SPEED": 500}`` cm/s, ``{"MPC_XY_CRUISE": 3.0}`` m/s); an unknown name or a
    value the parameter cannot take is a MockConfigError when the mock is made.
    """

    vehicle_toml: str | Path | None = None
    speedup: float = 1.0
    seed: int = 0
    start_position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_airborne: bool = False
    ready_delay_s: float | None = None
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    record_path: str | Path | None = None
    allow_remote: bool = False
    spool_up_s: float = 0.3  # PX4: motors ramp to full authority over this time after arming
    early_mode_override_s: float = 0.0  # ArduPilot: GUIDED set before this is reverted by RC
    clock_starts_on_connect: bool = False  # like ArduPilot SITL: sim time waits for a peer
    home_lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich)
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0  # AMSL of the local origin's ground
    params: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speedup) and self.speedup > 0.0):
            raise MockConfigError(f"speedup must be finite and > 0, got {self.speedup!r}")
        _check_vec3("start_position_ned_m", self.start_position_ned_m)
        _check_vec3("wind_ned_m_s", self.wind_ned_m_s)
        if self.ready_delay_s is not None and not (
            math.isfinite(self.ready_delay_s) and self.ready_delay_s >= 0.0
        ):
            raise MockConfigError(f"ready_delay_s must be >= 0, got {self.ready_delay_s!r}")
        for key, value in self.params.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise MockConfigError(f"params[{key!r}] must be a number, got {value!r}")
            if not math.isfinite(value):
                raise MockConfigError(f"params[{key!r}] must be finite, got {value!r}")
        for name in ("spool_up_s", "early_mode_override_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise MockConfigError(f"{name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class ScheduledFault:
    """A fault that fires at sim time ``at_s`` (seconds since the mock started).

    kind: one of :data:`FAULT_KINDS`. offset_ned_m: the jump for ``position_jump`` [m],
    the gust velocity for ``gust`` [m/s]. duration_s: how long a ``link_cut`` or ``gust``
    lasts (0 = until ``link_restore``). mode: the mode a ``pilot_takeover`` selects
    (default POSCTL for PX4, LOITER for ArduPilot).
    """

    at_s: float
    kind: str
    offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration_s: float = 0.0
    mode: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise MockConfigError(
                f"unknown fault kind {self.kind!r} (known: {', '.join(FAULT_KINDS)})"
            )
        if not (math.isfinite(self.at_s) and self.at_s >= 0.0):
            raise MockConfigError(f"fault {self.kind} at_s must be >= 0, got {self.at_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s >= 0.0):
            raise MockConfigError(
                f"fault {self.kind} duration_s must be >= 0, got {self.duration_s!r}"
            )
        _check_vec3(f"fault {self.kind} offset_ned_m", self.offset_ned_m)


@dataclass(frozen=True, slots=True)
class Faults:
    """Faults to inject, all seeded by ``MockOptions.seed``.

    loss_up: probability a message from the client (uplink, client -> mock) is dropped.
    loss_down: probability a message from the mock (downlink) is dropped.
    latency_s / jitter_s: one-way delay added in both directions; jitter is uniform in
    [0, jitter_s] per message (order is kept, like a serial link).
    gust_m_s: standard deviation of random wind gusts (first-order, 2 s correlation) [m/s].
    wander_m_s: standard deviation of a bias on the estimator's velocity (first-order, 5 s
    correlation) [m/s], like PX4 SIH's hover wander: the autopilot reports and controls on
    the biased velocity, so in hover it sits ~bias / position gain off its setpoint while
    reporting 0.2-0.7 m/s. 0 (default): deterministic.
    refuse_mode / refuse_arm: mode changes / arming are DENIED with a STATUSTEXT.
    schedule: scheduled faults (position jump, pilot takeover, link cut/restore, reboot).
    """

    loss_up: float = 0.0
    loss_down: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    gust_m_s: float = 0.0
    wander_m_s: float = 0.0
    refuse_mode: bool = False
    refuse_arm: bool = False
    schedule: tuple[ScheduledFault, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        for name in ("loss_up", "loss_down"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                raise MockConfigError(f"{name} must be a probability in [0, 1], got {value!r}")
        for name in ("latency_s", "jitter_s", "gust_m_s", "wander_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise MockConfigError(f"{name} must be finite and >= 0, got {value!r}")

"""Vehicle profiles: TOML files in ``configs/vehicles/``, validated into frozen dataclasses.

A profile has a ``[vehicle]`` table (the planner's parameters, SI units, frame-free), an
optional ``[limits]`` table (planning limits the vehicle should be flown within: tilt, speeds,
accelerations; combined with the autopilot's envelope by :mod:`mavtraj.envelope`) and an
optional ``[mock]`` table (mock-autopilot parameters, read by ``sitl_mocks``). Unknown tables
or keys are errors that name the key and the file.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from mavtraj.errors import ConfigError
from mavtraj.solver import AeroDrag, Vehicle

__all__ = [
    "DEFAULT_PROFILE",
    "Frame",
    "ProfileLimits",
    "VehicleProfile",
    "check_vehicle_value",
    "gravity_vector",
    "load_vehicle",
    "parse_vehicle",
]

Frame = Literal["enu", "ned"]

# key: (type, required, lower bound, lower bound inclusive, upper bound (inclusive))
# The upper bounds are far beyond any hovering vehicle; they keep the arithmetic finite
# (an overflowing exp() or a 1e308 drag is a typo, not a vehicle).
_VEHICLE_KEYS: dict[str, tuple[type, bool, float | None, bool, float | None]] = {
    "name": (str, False, None, True, None),
    "mass_kg": (float, True, 0.0, False, 1e6),
    "drag_kg_s": (float, False, 0.0, True, 1e6),
    "time_weight": (float, False, 0.0, True, 1e12),
    "gravity_m_s2": (float, False, 0.0, True, 100.0),
    "max_speed_m_s": (float, False, 0.0, False, 1e4),
    "max_thrust_n": (float, False, 0.0, False, 1e9),
    "max_tilt_deg": (float, False, 0.0, False, 89.9),
    "drag_model": (str, False, None, True, None),
    "drag_coefficient": (float, False, 0.0, False, 1e3),
    "length_m": (float, False, 0.0, False, 1e3),
    "air_density_kg_m3": (float, False, 0.0, False, 100.0),
}
_TABLES = ("vehicle", "limits", "mock")
# [limits] keys: (lower bound exclusive, upper bound exclusive or None); all optional, SI units.
_LIMIT_KEYS: dict[str, tuple[float, float | None]] = {
    "max_tilt_deg": (0.0, 90.0),
    "max_horizontal_speed_m_s": (0.0, None),
    "max_climb_speed_m_s": (0.0, None),
    "max_descent_speed_m_s": (0.0, None),
    "max_horizontal_accel_m_s2": (0.0, None),
    "max_up_accel_m_s2": (0.0, None),
    "max_down_accel_m_s2": (0.0, None),
}


def check_vehicle_value(key: str, raw: Any, where: str) -> float:
    """One numeric ``[vehicle]`` value checked against its bounds; ``where`` names it in the
    message (``"file.toml: vehicle.mass_kg"`` or a flag such as ``"--gravity"``)."""
    _, _, lower, inclusive, upper = _VEHICLE_KEYS[key]
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise ConfigError(f"{where} must be a number, got {raw!r}")
    try:
        x = float(raw)
    except OverflowError:
        raise ConfigError(f"{where} must be finite, got {raw!r}") from None
    if not math.isfinite(x):
        raise ConfigError(f"{where} must be finite, got {x!r}")
    if lower is not None and (x < lower or (x == lower and not inclusive)):
        op = ">=" if inclusive else ">"
        raise ConfigError(f"{where} must be {op} {lower:g}, got {x!r}")
    if upper is not None and x > upper:
        raise ConfigError(f"{where} must be <= {upper:g}, got {x!r}")
    return x


_DRAG_MODELS = ("linear", "paper")


def gravity_vector(g_m_s2: float, frame: Frame) -> tuple[float, float, float]:
    """Gravity in the frame: ENU (z up) -> (0, 0, -g); NED (z down) -> (0, 0, +g)."""
    if frame == "enu":
        return (0.0, 0.0, -g_m_s2)
    if frame == "ned":
        return (0.0, 0.0, g_m_s2)
    raise ConfigError(f"frame must be 'enu' or 'ned', got {frame!r}")


@dataclass(frozen=True, slots=True)
class ProfileLimits:
    """The profile's ``[limits]`` table; None where the profile says nothing.

    Frame-free magnitudes: "horizontal" is the plane normal to gravity, "climb"/"up" is
    against gravity (NED -z, ENU +z), "descent"/"down" along it.
    """

    max_tilt_deg: float | None = None  # [deg] thrust axis from vertical
    max_horizontal_speed_m_s: float | None = None  # [m/s]
    max_climb_speed_m_s: float | None = None  # [m/s]
    max_descent_speed_m_s: float | None = None  # [m/s]
    max_horizontal_accel_m_s2: float | None = None  # [m/s^2]
    max_up_accel_m_s2: float | None = None  # [m/s^2] upward acceleration (not counting gravity)
    max_down_accel_m_s2: float | None = None  # [m/s^2] downward acceleration


def _parse_limits(table: Any, source: str) -> ProfileLimits:
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [limits] must be a table, got {table!r}")
    values: dict[str, float] = {}
    for key, raw in table.items():
        if key not in _LIMIT_KEYS:
            raise ConfigError(
                f"{source}: unknown key limits.{key} = {raw!r} "
                f"(known: {', '.join(sorted(_LIMIT_KEYS))})"
            )
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(f"{source}: limits.{key} must be a number, got {raw!r}")
        x = float(raw)
        if not math.isfinite(x):
            raise ConfigError(f"{source}: limits.{key} must be finite, got {x!r}")
        lower, upper = _LIMIT_KEYS[key]
        if x <= lower:
            raise ConfigError(f"{source}: limits.{key} must be > {lower:g}, got {x!r}")
        if upper is not None and x >= upper:
            raise ConfigError(f"{source}: limits.{key} must be below {upper:g}, got {x!r}")
        values[key] = x
    return ProfileLimits(**values)


@dataclass(frozen=True, slots=True)
class VehicleProfile:
    """A validated vehicle profile. Frame-free: :meth:`vehicle` places gravity in a frame."""

    name: str
    mass_kg: float
    drag_kg_s: float = 0.0
    time_weight: float = 1.0
    gravity_m_s2: float = 9.81
    max_speed_m_s: float | None = None
    max_thrust_n: float | None = None
    max_tilt_deg: float | None = None
    drag_model: Literal["linear", "paper"] = "linear"
    drag_coefficient: float | None = None
    length_m: float | None = None
    air_density_kg_m3: float | None = None
    mock: dict[str, Any] = field(default_factory=dict)
    source: str = "<memory>"
    limits: ProfileLimits = field(default_factory=ProfileLimits)

    def aero(self) -> AeroDrag | None:
        if self.drag_model != "paper":
            return None
        missing = [
            k
            for k in ("drag_coefficient", "length_m", "air_density_kg_m3")
            if getattr(self, k) is None
        ]
        if missing:
            raise ConfigError(
                f"{self.source}: drag_model = 'paper' needs {', '.join(missing)} in [vehicle]"
            )
        assert self.drag_coefficient is not None
        assert self.length_m is not None
        assert self.air_density_kg_m3 is not None
        return AeroDrag(self.drag_coefficient, self.length_m, self.air_density_kg_m3)

    def vehicle(
        self, frame: Frame = "ned", wind_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ) -> Vehicle:
        """The solver's :class:`Vehicle` with gravity and wind in ``frame``."""
        aero = self.aero()
        return Vehicle(
            mass_kg=self.mass_kg,
            drag_kg_s=0.0 if aero is not None else self.drag_kg_s,
            time_weight=self.time_weight,
            gravity_m_s2=gravity_vector(self.gravity_m_s2, frame),
            wind_m_s=wind_m_s,
            aero=aero,
        )


def parse_vehicle(data: dict[str, Any], source: str = "<memory>") -> VehicleProfile:
    """Validate a parsed TOML document into a :class:`VehicleProfile`."""
    for table in data:
        if table not in _TABLES:
            known = ", ".join(f"[{t}]" for t in _TABLES)
            raise ConfigError(f"{source}: unknown table [{table}] (known: {known})")
    veh = data.get("vehicle")
    if not isinstance(veh, dict):
        raise ConfigError(f"{source}: missing [vehicle] table")
    mock = data.get("mock", {})
    if not isinstance(mock, dict):
        raise ConfigError(f"{source}: [mock] must be a table, got {mock!r}")
    values: dict[str, Any] = {}
    for key, raw in veh.items():
        if key not in _VEHICLE_KEYS:
            raise ConfigError(
                f"{source}: unknown key vehicle.{key} = {raw!r} "
                f"(known: {', '.join(sorted(_VEHICLE_KEYS))})"
            )
        typ = _VEHICLE_KEYS[key][0]
        if typ is str:
            if not isinstance(raw, str):
                raise ConfigError(f"{source}: vehicle.{key} must be a string, got {raw!r}")
            values[key] = raw
            continue
        values[key] = check_vehicle_value(key, raw, f"{source}: vehicle.{key}")
    for key, (_, required, _, _, _) in _VEHICLE_KEYS.items():
        if required and key not in values:
            raise ConfigError(f"{source}: missing required key vehicle.{key}")
    if values.get("max_tilt_deg", 0.0) >= 90.0:
        raise ConfigError(
            f"{source}: vehicle.max_tilt_deg must be below 90, got {values['max_tilt_deg']!r}"
        )
    model = values.get("drag_model", "linear")
    if model not in _DRAG_MODELS:
        raise ConfigError(
            f"{source}: vehicle.drag_model must be 'linear' or 'paper', got {model!r}"
        )
    limits = _parse_limits(data.get("limits", {}), source)
    profile = VehicleProfile(
        name=values.get("name", Path(source).stem),
        mock=dict(mock),
        source=source,
        limits=limits,
        **{k: v for k, v in values.items() if k != "name"},
    )
    profile.aero()  # checks the paper model's fields
    return profile


def load_vehicle(path: str | Path) -> VehicleProfile:
    """Read and validate a vehicle profile TOML file (the one loader of ``plan`` and ``fly``)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read vehicle profile {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"vehicle profile {str(p)!r} is not UTF-8 text (byte {exc.start}): is it a TOML file?"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_vehicle(data, str(p))


# The paper's Case-1 small rotorcraft (DJI Phantom 4 Pro), used when no profile is given.
DEFAULT_PROFILE = VehicleProfile(
    name="Case-1 quad (built-in)",
    mass_kg=1.388,
    drag_kg_s=0.08,
    time_weight=10.0,
    gravity_m_s2=9.81,
    source="built-in",
)

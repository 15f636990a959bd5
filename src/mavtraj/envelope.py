"""The autopilot's envelope: which parameters bound tracking, and the planning limits they imply.

A plan the autopilot cannot follow is flown late (ArduCopter shapes every GUIDED target with
its own kinematic limits; PX4 saturates at its tilt and speed limits), so the planner must plan
inside the tightest of three layers:

* the **profile** (``[vehicle]`` max_speed_m_s/max_thrust_n/max_tilt_deg and the ``[limits]``
  table of ``configs/vehicles/*.toml``),
* the **autopilot** (parameters read at engage with the PARAM protocol, mapped here),
* the **flags** (command-line limits),

with a **default** layer (e.g. the autopilot's stock values, :func:`stock_autopilot_limits`)
used only where none of the three says anything. :func:`combine_limits` returns the limits and
the source of each, for the JSON summary (``{"name": {"value": x, "source": "..."}}``, null for
unknown). A flag can only tighten: ``--max-tilt 60`` on an autopilot that allows 45 deg plans at
the autopilot's limit (to plan beyond the autopilot, leave the autopilot layer out).

Every value is a frame-free magnitude in SI units: "horizontal" is normal to gravity, "climb" /
"up" against gravity (NED -z), "descent" / "down" along it.

Mapping and margins (the autopilot limit times the margin is the planning limit):

ArduCopter GUIDED. ``ArduCopter/mode_guided.cpp`` ``ModeGuided::pva_control_start`` gives the
position controller WPNAV_SPEED, WPNAV_ACCEL, WPNAV_SPEED_DN/UP and WPNAV_ACCEL_Z; targets go
through ``AC_PosControl::input_pos_vel_accel_NE`` -> ``shape_pos_vel_accel_xy`` with PSC_JERK_XY;
the lean limit is PSC_ANGLE_MAX, or ANGLE_MAX when that is 0
(``AC_PosControl::get_lean_angle_max_cd``). Field <- parameter (unit) x margin:

* horizontal speed <- WPNAV_SPEED (cm/s) x 0.9: the shaper clips the target's speed; keep some
  for the position correction. Climb / descent <- WPNAV_SPEED_UP / _DN (cm/s) x 0.9, the same.
* horizontal acceleration <- WPNAV_ACCEL (cm/s^2) x 0.8: the shaper limits the *total*
  acceleration (feed-forward plus correction), so a plan at the limit leaves nothing to correct
  a lag with. In the conformance recordings the diagonal quintic at 2.31 m/s^2
  (0.92 x WPNAV_ACCEL) was tracked at 0.11 m RMS; the aggressive one (9.2 m/s^2) was flown at
  4.6 m/s^2 and overshot 3.6 m. Up and down acceleration <- WPNAV_ACCEL_Z (cm/s^2) x 0.8.
* tilt <- PSC_ANGLE_MAX (deg) or ANGLE_MAX (cdeg) x 0.8: lean authority left for disturbances
  and lag correction (the aggressive move saturated at 29.7 of 30 deg).
* jerk <- PSC_JERK_XY / PSC_JERK_Z (m/s^3) x 0.8: the shaper's jerk limit (not a solver limit
  yet; reported for the engine). It also bounds the accelerations: PSC_JERK_XY (PSC_JERK_Z) x
  JERK_RAMP_S (0.3 s) x 0.8, since the optimum starts and ends with an acceleration step that
  the shaper ramps at its jerk limit (stock: 1.2 m/s^2, below 0.8 x WPNAV_ACCEL = 2.0).

PX4 offboard. The trajectory setpoint goes to the multicopter position controller
(``src/modules/mc_pos_control``) unsmoothed: velocity is clipped to MPC_XY_VEL_MAX and
MPC_Z_VEL_MAX_UP / _DN, the tilt to MPC_TILTMAX_AIR; MPC_ACC_* and MPC_JERK_* shape only PX4's own
flight tasks (the recorded offboard step reached 6.9 m/s^2 against MPC_ACC_HOR_MAX 5).

* horizontal speed <- MPC_XY_VEL_MAX (m/s) x 0.9; climb / descent <- MPC_Z_VEL_MAX_UP / _DN x 0.9:
  clipped by the controller, keep room for the correction.
* horizontal acceleration <- the smaller of MPC_ACC_HOR and MPC_ACC_HOR_MAX (m/s^2) x 0.8; up /
  down <- MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX x 1.0: not enforced in offboard, but the vehicle's own
  tuned auto-mode acceleration, already well below saturation (6.9 m/s^2 in SIH). The 0.8 leaves
  room for the position controller's correction: on the calibrated PX4 mock the README flight
  (10 m with 2 m/s east) planned at 3.0 m/s^2 ended 0.32 m off at the planned arrival, at
  2.4 m/s^2 0.26 m, at 2.0 m/s^2 0.20 m.
* tilt <- MPC_TILTMAX_AIR (deg) x 0.8: the step and the aggressive move saturated at 46-48 deg, a
  plan at 45 has no authority left.
* horizontal jerk <- the smaller of MPC_JERK_AUTO and MPC_JERK_MAX (m/s^3) x 0.8 (reported).

A parameter that is missing, non-finite or not positive is ignored (reported in
:attr:`AutopilotEnvelope.ignored` / ``missing``); PSC_ANGLE_MAX = 0 means "use ANGLE_MAX".
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from mavtraj.config import VehicleProfile
from mavtraj.errors import InvalidInputError
from mavtraj.link.base import AutopilotKind, AutopilotLink

__all__ = [
    "LIMIT_FIELDS",
    "SOLVER_KWARGS",
    "AutopilotEnvelope",
    "ParamMapping",
    "PlanningLimits",
    "ResolvedLimits",
    "autopilot_limits",
    "combine_limits",
    "envelope_param_names",
    "profile_limits",
    "read_envelope",
    "stock_autopilot_limits",
]

log = logging.getLogger(__name__)

# PlanningLimits field -> mavtraj.solver.Limits field (the profile's [limits] keys keep their
# shorter ``accel`` names); jerk is not a solver limit.
SOLVER_KWARGS: dict[str, str] = {
    "max_horizontal_speed_m_s": "max_horizontal_speed_m_s",
    "max_climb_speed_m_s": "max_climb_speed_m_s",
    "max_descent_speed_m_s": "max_descent_speed_m_s",
    "max_horizontal_accel_m_s2": "max_horizontal_acceleration_m_s2",
    "max_up_accel_m_s2": "max_up_acceleration_m_s2",
    "max_down_accel_m_s2": "max_down_acceleration_m_s2",
    "max_tilt_deg": "max_tilt_deg",
    "max_speed_m_s": "max_speed_m_s",
    "max_thrust_n": "max_thrust_n",
}


@dataclass(frozen=True, slots=True)
class PlanningLimits:
    """Limits a plan must respect; None = no limit known. Frame-free magnitudes, SI units."""

    max_horizontal_speed_m_s: float | None = None  # [m/s] |(v_N, v_E)|
    max_climb_speed_m_s: float | None = None  # [m/s] upward speed (NED: -v_D)
    max_descent_speed_m_s: float | None = None  # [m/s] downward speed (NED: +v_D)
    max_horizontal_accel_m_s2: float | None = None  # [m/s^2] |(a_N, a_E)|
    max_up_accel_m_s2: float | None = None  # [m/s^2] upward kinematic acceleration
    max_down_accel_m_s2: float | None = None  # [m/s^2] downward kinematic acceleration
    max_tilt_deg: float | None = None  # [deg] thrust axis from vertical, in (0, 90)
    max_horizontal_jerk_m_s3: float | None = None  # [m/s^3] (reported; not a solver limit)
    max_vertical_jerk_m_s3: float | None = None  # [m/s^3] (reported; not a solver limit)
    max_speed_m_s: float | None = None  # [m/s] 3-D speed (the profile's vehicle.max_speed_m_s)
    max_thrust_n: float | None = None  # [N] thrust magnitude (the profile's vehicle.max_thrust_n)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise InvalidInputError(f"limit {f.name} must be a number or None, got {v!r}")
            if not (math.isfinite(v) and v > 0):
                raise InvalidInputError(f"limit {f.name} must be finite and > 0, got {v!r}")
            if f.name == "max_tilt_deg" and v >= 90.0:
                raise InvalidInputError(f"limit max_tilt_deg must be below 90, got {v!r}")
            object.__setattr__(self, f.name, float(v))

    def as_dict(self) -> dict[str, float | None]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def as_solver_kwargs(self) -> dict[str, float]:
        """The set limits as :class:`mavtraj.solver.Limits` field names (``max_*_accel_m_s2``
        -> ``max_*_acceleration_m_s2``). The jerk limits are not solver limits."""
        out: dict[str, float] = {}
        for name, kw in SOLVER_KWARGS.items():
            v = getattr(self, name)
            if v is not None:
                out[kw] = v
        return out

    def to_solver_limits(self) -> Any:
        """A :class:`mavtraj.solver.Limits` for ``solve(..., limits=...)``."""
        from mavtraj.solver import Limits

        return Limits(**self.as_solver_kwargs())

    def scaled_accelerations(self, factor: float) -> PlanningLimits:
        """These limits with the accelerations and tan(tilt) scaled by ``factor`` in (0, 1]
        (a replan within the envelope the vehicle actually achieved)."""
        if not (math.isfinite(factor) and 0 < factor <= 1):
            raise InvalidInputError(f"acceleration factor must be in (0, 1], got {factor!r}")
        out: dict[str, float | None] = {}
        for name in ("max_horizontal_accel_m_s2", "max_up_accel_m_s2", "max_down_accel_m_s2"):
            v = getattr(self, name)
            out[name] = None if v is None else v * factor
        if self.max_tilt_deg is not None:
            t = math.tan(math.radians(self.max_tilt_deg)) * factor
            out["max_tilt_deg"] = math.degrees(math.atan(t))
        return replace(self, **out)


LIMIT_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(PlanningLimits))


@dataclass(frozen=True, slots=True)
class ParamMapping:
    """One autopilot parameter -> one planning limit: value * scale * margin."""

    param: str
    field: str
    scale: float  # parameter unit -> SI (cm/s -> m/s: 0.01; cdeg -> deg: 0.01)
    margin: float  # planning fraction of the autopilot's limit
    overrides: str | None = None  # when positive, replaces this other parameter's value


# [s] ArduCopter: how fast the shaper must be able to ramp a plan's acceleration step. On the
# calibrated ArduCopter mock a 2 m hop planned at 0.8 x WPNAV_ACCEL (2.0 m/s^2) overshot and
# settled 0.37 m short for 0.8 s; at 1.5 m/s^2 it ended 0.04-0.10 m off (PSC_JERK_XY 5 m/s^3).
JERK_RAMP_S = 0.3

ARDUCOPTER_MAP: tuple[ParamMapping, ...] = (
    ParamMapping("WPNAV_SPEED", "max_horizontal_speed_m_s", 0.01, 0.9),
    ParamMapping("WPNAV_SPEED_UP", "max_climb_speed_m_s", 0.01, 0.9),
    ParamMapping("WPNAV_SPEED_DN", "max_descent_speed_m_s", 0.01, 0.9),
    ParamMapping("WPNAV_ACCEL", "max_horizontal_accel_m_s2", 0.01, 0.8),
    ParamMapping("WPNAV_ACCEL_Z", "max_up_accel_m_s2", 0.01, 0.8),
    ParamMapping("WPNAV_ACCEL_Z", "max_down_accel_m_s2", 0.01, 0.8),
    ParamMapping("ANGLE_MAX", "max_tilt_deg", 0.01, 0.8),
    ParamMapping("PSC_ANGLE_MAX", "max_tilt_deg", 1.0, 0.8, overrides="ANGLE_MAX"),
    ParamMapping("PSC_JERK_XY", "max_horizontal_jerk_m_s3", 1.0, 0.8),
    ParamMapping("PSC_JERK_Z", "max_vertical_jerk_m_s3", 1.0, 0.8),
    # The shaper's jerk limit as an acceleration limit (the solver has no jerk limit): the
    # optimum starts and ends with an acceleration step, which the shaper ramps at PSC_JERK_XY;
    # followed within JERK_RAMP_S only below PSC_JERK_XY x JERK_RAMP_S (see below).
    ParamMapping("PSC_JERK_XY", "max_horizontal_accel_m_s2", JERK_RAMP_S, 0.8),
    ParamMapping("PSC_JERK_Z", "max_up_accel_m_s2", JERK_RAMP_S, 0.8),
    ParamMapping("PSC_JERK_Z", "max_down_accel_m_s2", JERK_RAMP_S, 0.8),
)

PX4_MAP: tuple[ParamMapping, ...] = (
    ParamMapping("MPC_XY_VEL_MAX", "max_horizontal_speed_m_s", 1.0, 0.9),
    ParamMapping("MPC_Z_VEL_MAX_UP", "max_climb_speed_m_s", 1.0, 0.9),
    ParamMapping("MPC_Z_VEL_MAX_DN", "max_descent_speed_m_s", 1.0, 0.9),
    ParamMapping("MPC_ACC_HOR", "max_horizontal_accel_m_s2", 1.0, 0.8),
    ParamMapping("MPC_ACC_HOR_MAX", "max_horizontal_accel_m_s2", 1.0, 0.8),
    ParamMapping("MPC_ACC_UP_MAX", "max_up_accel_m_s2", 1.0, 1.0),
    ParamMapping("MPC_ACC_DOWN_MAX", "max_down_accel_m_s2", 1.0, 1.0),
    ParamMapping("MPC_TILTMAX_AIR", "max_tilt_deg", 1.0, 0.8),
    ParamMapping("MPC_JERK_AUTO", "max_horizontal_jerk_m_s3", 1.0, 0.8),
    ParamMapping("MPC_JERK_MAX", "max_horizontal_jerk_m_s3", 1.0, 0.8),
)

# Stock values (the conformance dumps: ArduCopter master Oct 2025 copter.parm defaults, PX4 main
# Feb 2025 SIH quadx; ../shared/data/conformance/*_params.txt).
STOCK_PARAMS: dict[AutopilotKind, dict[str, float]] = {
    AutopilotKind.ARDUPILOT: {
        "WPNAV_SPEED": 1000,
        "WPNAV_SPEED_UP": 250,
        "WPNAV_SPEED_DN": 150,
        "WPNAV_ACCEL": 250,
        "WPNAV_ACCEL_Z": 100,
        "ANGLE_MAX": 3000,
        "PSC_ANGLE_MAX": 0,
        "PSC_JERK_XY": 5,
        "PSC_JERK_Z": 5,
    },
    AutopilotKind.PX4: {
        "MPC_XY_VEL_MAX": 12,
        "MPC_Z_VEL_MAX_UP": 3,
        "MPC_Z_VEL_MAX_DN": 1.5,
        "MPC_ACC_HOR": 3,
        "MPC_ACC_HOR_MAX": 5,
        "MPC_ACC_UP_MAX": 4,
        "MPC_ACC_DOWN_MAX": 3,
        "MPC_TILTMAX_AIR": 45,
        "MPC_JERK_AUTO": 4,
        "MPC_JERK_MAX": 8,
    },
}


def _kind(kind: AutopilotKind | str) -> AutopilotKind:
    if isinstance(kind, AutopilotKind):
        return kind
    try:
        return AutopilotKind(kind)
    except ValueError:
        raise InvalidInputError(f"autopilot must be 'px4' or 'ardupilot', got {kind!r}") from None


def _mapping(kind: AutopilotKind) -> tuple[ParamMapping, ...]:
    if kind is AutopilotKind.PX4:
        return PX4_MAP
    if kind is AutopilotKind.ARDUPILOT:
        return ARDUCOPTER_MAP
    return ()


def envelope_param_names(kind: AutopilotKind | str) -> tuple[str, ...]:
    """The parameters to read at engage for this autopilot (in a stable order)."""
    return tuple(dict.fromkeys(m.param for m in _mapping(_kind(kind))))


@dataclass(frozen=True, slots=True)
class AutopilotEnvelope:
    """Planning limits derived from an autopilot's parameters.

    ``sources``: field -> "autopilot:PARAM" (or the ``prefix`` given); ``missing``: parameters
    the autopilot did not report; ``ignored``: parameter -> why its value was not used.
    """

    limits: PlanningLimits
    sources: Mapping[str, str]
    missing: tuple[str, ...] = ()
    ignored: Mapping[str, str] = field(default_factory=dict)


def autopilot_limits(
    kind: AutopilotKind | str,
    params: Mapping[str, float | int],
    missing: tuple[str, ...] | None = None,
    *,
    prefix: str = "autopilot",
) -> AutopilotEnvelope:
    """Map read parameter values (``params``: name -> value as stored) to planning limits.

    Where several parameters bound one field the smallest planning value wins (ties go to the
    first in the mapping table). Missing names are tolerated (that field stays None).
    """
    k = _kind(kind)
    table = _mapping(k)
    best: dict[str, tuple[float, str]] = {}
    ignored: dict[str, str] = {}
    usable: dict[str, float] = {}
    for m in table:
        if m.param not in params or m.param in usable or m.param in ignored:
            continue
        raw = params[m.param]
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
            ignored[m.param] = f"not a finite number: {raw!r}"
            continue
        if raw <= 0:
            if m.overrides is None:
                ignored[m.param] = f"not positive: {raw!r}"
            continue  # PSC_ANGLE_MAX = 0: use ANGLE_MAX
        usable[m.param] = float(raw)
    overridden = {m.overrides for m in table if m.overrides is not None and m.param in usable}
    for m in table:
        if m.param not in usable or m.param in overridden:
            continue
        value = usable[m.param] * m.scale * m.margin
        if m.field == "max_tilt_deg" and value >= 90.0:
            ignored[m.param] = f"tilt of {value:g} deg is not a limit below 90"
            continue
        cur = best.get(m.field)
        if cur is None or value < cur[0]:
            best[m.field] = (value, f"{prefix}:{m.param}")
    for name, why in ignored.items():
        log.warning("autopilot parameter %s ignored for the envelope: %s", name, why)
    if missing is None:
        missing = tuple(n for n in envelope_param_names(k) if n not in params)
    limits = PlanningLimits(**{f: v for f, (v, _) in best.items()})
    return AutopilotEnvelope(
        limits=limits,
        sources={f: s for f, (_, s) in best.items()},
        missing=tuple(missing),
        ignored=ignored,
    )


def read_envelope(link: AutopilotLink, timeout_s: float | None = None) -> AutopilotEnvelope:
    """Read the envelope parameters over ``link`` (PARAM protocol) and map them.

    Never raises for missing names: they are listed in ``missing`` (a backend without a PARAM
    client reports all of them missing, and the limits are then empty; combine with
    :func:`stock_autopilot_limits` as ``defaults``). Undecodable answers go to ``ignored``.
    """
    kind = link.kind
    res = link.read_params(envelope_param_names(kind), timeout_s)
    env = autopilot_limits(kind, res.values, res.missing)
    if res.undecodable:
        env = replace(env, ignored={**env.ignored, **res.undecodable})
    return env


def stock_autopilot_limits(kind: AutopilotKind | str) -> AutopilotEnvelope:
    """The envelope of the autopilot's stock parameters (sources "default:PARAM").

    For the default layer when the parameters cannot be read at all (e.g. a backend without a
    PARAM client): planning at the stock envelope beats planning at none.
    """
    k = _kind(kind)
    return autopilot_limits(k, STOCK_PARAMS.get(k, {}), (), prefix="default")


def profile_limits(profile: VehicleProfile) -> PlanningLimits:
    """The profile's limits: ``[vehicle]`` max_speed/max_thrust/max_tilt and ``[limits]``.

    Where both tables give a tilt, the smaller counts.
    """
    lim = profile.limits
    tilts = [t for t in (profile.max_tilt_deg, lim.max_tilt_deg) if t is not None]
    return PlanningLimits(
        max_horizontal_speed_m_s=lim.max_horizontal_speed_m_s,
        max_climb_speed_m_s=lim.max_climb_speed_m_s,
        max_descent_speed_m_s=lim.max_descent_speed_m_s,
        max_horizontal_accel_m_s2=lim.max_horizontal_accel_m_s2,
        max_up_accel_m_s2=lim.max_up_accel_m_s2,
        max_down_accel_m_s2=lim.max_down_accel_m_s2,
        max_tilt_deg=min(tilts) if tilts else None,
        max_speed_m_s=profile.max_speed_m_s,
        max_thrust_n=profile.max_thrust_n,
    )


@dataclass(frozen=True, slots=True)
class ResolvedLimits:
    """The limits a plan uses and where each came from (None where nothing is known)."""

    limits: PlanningLimits
    sources: Mapping[str, str | None]

    def to_json(self) -> dict[str, dict[str, Any]]:
        """``{"name": {"value": float | None, "source": str | None}}``: strict JSON."""
        return {
            name: {"value": getattr(self.limits, name), "source": self.sources.get(name)}
            for name in LIMIT_FIELDS
        }

    def source(self, name: str) -> str | None:
        return self.sources.get(name)


def combine_limits(
    *,
    profile: PlanningLimits | None = None,
    autopilot: AutopilotEnvelope | None = None,
    flags: PlanningLimits | None = None,
    defaults: AutopilotEnvelope | PlanningLimits | None = None,
    flag_sources: Mapping[str, str] | None = None,
    profile_source: str = "profile",
) -> ResolvedLimits:
    """The tightest of profile, autopilot and flags, each value with its source.

    Sources: "flag", "autopilot:PARAM", "profile"; where none of the three gives a field, the
    ``defaults`` layer ("default:PARAM" for :func:`stock_autopilot_limits`, else "default").
    Ties go to the first of flag, autopilot, profile. Leave ``autopilot`` out to plan without
    the autopilot's envelope (``--no-autopilot-limits``). ``flag_sources`` names the flag of a
    field (e.g. "--max-tilt"; default "flag"), ``profile_source`` the profile (e.g. its path).
    This is the one limit resolution of ``plan``, ``fly`` and the daemon.
    """
    layers: list[tuple[PlanningLimits, Mapping[str, str] | str]] = []
    if flags is not None:
        fs = flag_sources or {}
        layers.append((flags, {n: fs.get(n, "flag") for n in LIMIT_FIELDS}))
    if autopilot is not None:
        layers.append((autopilot.limits, autopilot.sources))
    if profile is not None:
        layers.append((profile, profile_source))
    values: dict[str, float] = {}
    sources: dict[str, str | None] = {name: None for name in LIMIT_FIELDS}
    for name in LIMIT_FIELDS:
        for lim, src in layers:
            v = getattr(lim, name)
            if v is None:
                continue
            if name not in values or v < values[name]:
                values[name] = v
                sources[name] = src if isinstance(src, str) else src.get(name, "autopilot")
        if name not in values and defaults is not None:
            dlim = defaults.limits if isinstance(defaults, AutopilotEnvelope) else defaults
            v = getattr(dlim, name)
            if v is not None:
                values[name] = v
                sources[name] = (
                    defaults.sources.get(name, "default")
                    if isinstance(defaults, AutopilotEnvelope)
                    else "default"
                )
    return ResolvedLimits(limits=replace(PlanningLimits(), **values), sources=sources)

"""``mavtraj plan --route FILE.toml``: plan a multi-waypoint route (text, JSON, plot).

Route files (``configs/routes/*.toml``)::

    [route]
    name = "square"          # optional
    frame = "ned"            # frame of position_m / velocity_m_s: "ned" (z down) or "enu"
    closed = false           # fly back to the first waypoint at the end
    periodic = false         # with closed: a lap whose start/end velocity is free and equal
    start_velocity_m_s = [0.0, 0.0, 0.0]
    end_velocity_m_s = [0.0, 0.0, 0.0]

    [origin]                 # needed only for geodetic waypoints (local frame around it)
    lat_deg = 47.397742
    lon_deg = 8.545594
    alt_m = 488.0            # same altitude reference as the waypoints' alt_m

    [[waypoint]]
    position_m = [0.0, 0.0, -10.0]     # local, in `frame`
    [[waypoint]]
    lat_deg = 47.3980                  # or geodetic (WGS-84, converted with pymap3d)
    lon_deg = 8.5460
    alt_m = 498.0
    stop = true                        # optional: stop here
    # velocity_m_s = [2.0, 0.0, 0.0]   # optional: fixed pass-through velocity, in `frame`
    # arrival_time_s = 12.0            # optional: fixed arrival time since the start

Unknown tables or keys are errors naming the key, the waypoint and the file.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavtraj.config import Frame, VehicleProfile
from mavtraj.errors import ConfigError, InvalidInputError
from mavtraj.plan_cli import EXIT_INFEASIBLE, _profile, parse_floats
from mavtraj.solver import RouteSolution, Vehicle, solve_route, stop_at_each

__all__ = ["Route", "load_route", "parse_route", "plot_route", "run_route"]

_ROUTE_KEYS = {
    "name",
    "frame",
    "closed",
    "periodic",
    "start_velocity_m_s",
    "end_velocity_m_s",
}
_ORIGIN_KEYS = {"lat_deg", "lon_deg", "alt_m"}
_WAYPOINT_KEYS = {
    "position_m",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "stop",
    "velocity_m_s",
    "arrival_time_s",
}


@dataclass(frozen=True)
class Route:
    """A validated route file: local waypoints [m] in ``frame`` and per-waypoint options."""

    name: str
    frame: Frame
    waypoints_m: np.ndarray
    closed: bool = False
    periodic: bool = False
    start_velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end_velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stop_at: tuple[int, ...] = ()
    velocities_m_s: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    arrival_times_s: dict[int, float] = field(default_factory=dict)
    origin: tuple[float, float, float] | None = None
    source: str = "<memory>"


def _vec(source: str, where: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{source}: {where} must be a list of 3 numbers, got {value!r}")
    out = []
    for axis, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ConfigError(f"{source}: {where} item {axis} must be a finite number, got {x!r}")
        out.append(float(x))
    return (out[0], out[1], out[2])


def _num(source: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{source}: {where} must be a finite number, got {value!r}")
    return float(value)


def _bool(source: str, where: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{source}: {where} must be true or false, got {value!r}")
    return value


def parse_route(data: dict[str, Any], source: str = "<memory>") -> Route:
    """Validate a parsed route TOML document (geodetic waypoints converted with pymap3d)."""
    for table in data:
        if table not in ("route", "origin", "waypoint"):
            raise ConfigError(
                f"{source}: unknown table [{table}] (known: [route], [origin], [[waypoint]])"
            )
    route = data.get("route", {})
    if not isinstance(route, dict):
        raise ConfigError(f"{source}: [route] must be a table")
    for key in route:
        if key not in _ROUTE_KEYS:
            raise ConfigError(
                f"{source}: unknown key route.{key} (known: {', '.join(sorted(_ROUTE_KEYS))})"
            )
    frame = route.get("frame", "ned")
    if frame not in ("ned", "enu"):
        raise ConfigError(f"{source}: route.frame must be 'ned' or 'enu', got {frame!r}")
    origin = None
    if "origin" in data:
        o = data["origin"]
        if not isinstance(o, dict):
            raise ConfigError(f"{source}: [origin] must be a table")
        for key in o:
            if key not in _ORIGIN_KEYS:
                raise ConfigError(
                    f"{source}: unknown key origin.{key} (known: lat_deg, lon_deg, alt_m)"
                )
        missing = sorted(_ORIGIN_KEYS - set(o))
        if missing:
            raise ConfigError(f"{source}: [origin] needs {', '.join(missing)}")
        origin = (
            _num(source, "origin.lat_deg", o["lat_deg"]),
            _num(source, "origin.lon_deg", o["lon_deg"]),
            _num(source, "origin.alt_m", o["alt_m"]),
        )
        if abs(origin[0]) > 90.0:
            raise ConfigError(f"{source}: origin.lat_deg must be in [-90, 90], got {origin[0]!r}")
    wps = data.get("waypoint", [])
    if not isinstance(wps, list) or len(wps) < 2:
        raise ConfigError(f"{source}: a route needs at least 2 [[waypoint]] entries")
    pts: list[tuple[float, float, float]] = []
    stops: list[int] = []
    vels: dict[int, tuple[float, float, float]] = {}
    times: dict[int, float] = {}
    for i, w in enumerate(wps):
        where = f"waypoint {i}"
        if not isinstance(w, dict):
            raise ConfigError(f"{source}: {where} must be a table")
        for key in w:
            if key not in _WAYPOINT_KEYS:
                raise ConfigError(
                    f"{source}: unknown key {key!r} in {where} "
                    f"(known: {', '.join(sorted(_WAYPOINT_KEYS))})"
                )
        geo = [k for k in ("lat_deg", "lon_deg", "alt_m") if k in w]
        if "position_m" in w:
            if geo:
                raise ConfigError(f"{source}: {where} has both position_m and {geo[0]}")
            pts.append(_vec(source, f"{where} position_m", w["position_m"]))
        elif len(geo) == 3:
            if origin is None:
                raise ConfigError(
                    f"{source}: {where} is geodetic (lat_deg/lon_deg/alt_m): give an [origin]"
                )
            lat = _num(source, f"{where} lat_deg", w["lat_deg"])
            lon = _num(source, f"{where} lon_deg", w["lon_deg"])
            alt = _num(source, f"{where} alt_m", w["alt_m"])
            if abs(lat) > 90.0:
                raise ConfigError(f"{source}: {where} lat_deg must be in [-90, 90], got {lat!r}")
            pts.append(_geodetic_to_local(lat, lon, alt, origin, frame))
        else:
            raise ConfigError(
                f"{source}: {where} needs position_m = [x, y, z] or lat_deg, lon_deg and alt_m"
            )
        if "stop" in w and _bool(source, f"{where} stop", w["stop"]):
            stops.append(i)
        if "velocity_m_s" in w:
            vels[i] = _vec(source, f"{where} velocity_m_s", w["velocity_m_s"])
        if "arrival_time_s" in w:
            times[i] = _num(source, f"{where} arrival_time_s", w["arrival_time_s"])
    return Route(
        name=str(route.get("name", Path(source).stem)),
        frame=frame,
        waypoints_m=np.array(pts),
        closed=_bool(source, "route.closed", route.get("closed", False)),
        periodic=_bool(source, "route.periodic", route.get("periodic", False)),
        start_velocity_m_s=_vec(
            source, "route.start_velocity_m_s", route.get("start_velocity_m_s", [0, 0, 0])
        ),
        end_velocity_m_s=_vec(
            source, "route.end_velocity_m_s", route.get("end_velocity_m_s", [0, 0, 0])
        ),
        stop_at=tuple(stops),
        velocities_m_s=vels,
        arrival_times_s=times,
        origin=origin,
        source=source,
    )


def _geodetic_to_local(
    lat: float, lon: float, alt: float, origin: tuple[float, float, float], frame: Frame
) -> tuple[float, float, float]:
    try:
        import pymap3d
    except ImportError:  # pragma: no cover - pymap3d is a dependency
        raise ConfigError("geodetic waypoints need pymap3d: pip install pymap3d") from None
    fn = pymap3d.geodetic2ned if frame == "ned" else pymap3d.geodetic2enu
    x, y, z = fn(lat, lon, alt, origin[0], origin[1], origin[2])
    return (float(x), float(y), float(z))


def load_route(path: str | Path) -> Route:
    """Read and validate a route TOML file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read route file {str(p)!r}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_route(data, str(p))


def _effort(cost: float, duration_s: float, veh: Vehicle) -> float:
    return cost - veh.time_weight * duration_s


def _pct(new: float, old: float) -> float | None:
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0.0:
        return None
    return 100.0 * (old - new) / old


def _plan(
    args: argparse.Namespace,
) -> tuple[Route, VehicleProfile, Vehicle, RouteSolution, dict[str, Any]]:
    route = load_route(args.route)
    prof = _profile(args)
    wind = parse_floats("--wind", args.wind, (3,)) if args.wind else (0.0, 0.0, 0.0)
    veh = prof.vehicle(route.frame, (wind[0], wind[1], wind[2]))
    if veh.aero is not None:
        raise InvalidInputError(
            "mavtraj plan --route needs a fixed drag (drag_model = 'linear' in the profile); "
            "the paper's rule makes kd depend on each leg's length and duration"
        )
    times = dict(route.arrival_times_s)
    if args.duration is not None:
        last = len(route.waypoints_m) if route.closed else len(route.waypoints_m) - 1
        times[last] = args.duration
    limits: dict[str, Any] = {
        "max_speed_m_s": prof.max_speed_m_s,
        "max_thrust_n": prof.max_thrust_n,
        "max_tilt_deg": prof.max_tilt_deg,
    }
    ends: dict[str, Any] = {}
    if not route.periodic:
        ends = {
            "start_velocity_m_s": route.start_velocity_m_s,
            "end_velocity_m_s": route.end_velocity_m_s,
        }
    sol = solve_route(
        route.waypoints_m,
        veh,
        stop_at=route.stop_at,
        velocities_m_s=route.velocities_m_s,
        arrival_times_s=times,
        closed=route.closed,
        periodic=route.periodic,
        **ends,
        **limits,
    )
    # The baseline: stop at every waypoint, each leg a free-time solve with the same limits.
    wp = (
        np.vstack([route.waypoints_m, route.waypoints_m[:1]]) if route.closed else route.waypoints_m
    )
    base = stop_at_each(
        wp,
        veh,
        start_velocity_m_s=route.start_velocity_m_s if not route.periodic else (0, 0, 0),
        end_velocity_m_s=route.end_velocity_m_s if not route.periodic else (0, 0, 0),
        **limits,
    )
    ok = all(b.status != "infeasible" for b in base)
    b_cost = sum(b.cost for b in base) if ok else math.nan
    b_dur = sum(b.duration_s for b in base) if ok else math.nan
    b_eff = _effort(b_cost, b_dur, veh)
    eff = _effort(sol.cost, sol.duration_s, veh)
    comparison = {
        "stop_at_each": {
            "note": "each leg a free-time solve from rest to rest with the same limits "
            "(fixed arrival times and velocities are not imposed on it)",
            "status": "ok" if ok else "infeasible",
            "duration_s": b_dur if ok else None,
            "cost": b_cost if ok else None,
            "effort": b_eff if ok else None,
        },
        "saving_vs_stop_at_each_pct": {
            "cost": _pct(sol.cost, b_cost),
            "effort": _pct(eff, b_eff),
            "time": _pct(sol.duration_s, b_dur),
        },
    }
    return route, prof, veh, sol, comparison


def run_route(args: argparse.Namespace) -> int:
    """The ``--route`` branch of ``mavtraj plan``."""
    route, prof, veh, sol, comparison = _plan(args)
    out = sol.summary()
    out["frame"] = route.frame
    out["vehicle"] = prof.name
    out["route"] = route.name
    out["origin"] = (
        None
        if route.origin is None
        else dict(zip(("lat_deg", "lon_deg", "alt_m"), route.origin, strict=True))
    )
    out.update(comparison)
    if args.plot and sol.trajectory is not None:
        out["plot"] = str(plot_route(sol, args.plot, frame=route.frame, title=route.name))
    if args.json:
        print(json.dumps(out, indent=2, allow_nan=False))
    else:
        _print_text(sol, out, veh)
    if sol.status == "infeasible":
        print(f"mavtraj plan: infeasible: {sol.message}", file=sys.stderr)
        return EXIT_INFEASIBLE
    return 0


def _print_text(sol: RouteSolution, out: dict[str, Any], veh: Vehicle) -> None:
    print(f"route:             {out['route']} ({len(sol.leg_durations_s)} legs, {out['frame']})")
    print(f"status:            {sol.status}" + (f" ({sol.message})" if sol.message else ""))
    if sol.trajectory is None:
        return
    print(f"duration:          {sol.duration_s:.6f} s")
    print(f"cost J:            {sol.cost:.6f} (effort {out['effort']:.6f})")
    print(f"peak speed:        {out['max_speed_m_s']:.4f} m/s at {out['t_max_speed_s']:.4f} s")
    print(f"peak thrust:       {out['max_thrust_n']:.4f} N at {out['t_max_thrust_s']:.4f} s")
    if "max_tilt_deg" in out:
        print(f"peak tilt:         {out['max_tilt_deg']:.2f} deg from vertical")
    base = out["stop_at_each"]
    save = out["saving_vs_stop_at_each_pct"]
    if base["status"] == "ok":
        print(
            f"stop at each:      {base['duration_s']:.6f} s, J {base['cost']:.6f} -> saving "
            f"{save['cost']:.1f} % cost, {save['effort']:.1f} % effort, {save['time']:.1f} % time"
        )
    print(f"{'leg':>4} {'from':>5} {'to':>4} {'duration [s]':>13} {'arrive [s]':>11} "
          f"{'cost':>12} {'pass-through velocity [m/s]':>30}")  # fmt: skip
    for leg in out["legs"]:
        v = leg["velocity_out_m_s"]
        print(
            f"{leg['leg']:4d} {leg['from_waypoint']:5d} {leg['to_waypoint']:4d} "
            f"{leg['duration_s']:13.6f} {leg['arrival_time_s']:11.6f} {leg['cost']:12.6f} "
            f"{v[0]:10.4f}{v[1]:10.4f}{v[2]:10.4f}"
        )
    if "plot" in out:
        print(f"plot:              {out['plot']}")


def plot_route(
    sol: RouteSolution, path: str | Path, *, frame: str = "ned", title: str | None = None
) -> Path:
    """3-D path with the waypoints, and the speed (and thrust) profile with arrival marks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = sol.trajectory
    if tr is None:
        raise InvalidInputError(f"no trajectory to plot: {sol.message}")
    t = np.linspace(0.0, tr.duration_s, max(801, 40 * len(sol.leg_durations_s)))
    t = np.union1d(t, sol.arrival_times_s)  # the waypoints themselves (stops show as 0)
    s = tr.sample(t)
    labels = ("E", "N", "U") if frame == "enu" else ("N", "E", "D")
    fig = plt.figure(figsize=(13, 5.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax3.plot(s.position[:, 0], s.position[:, 1], s.position[:, 2], lw=2, label="route")
    wp = sol.waypoints_m
    ax3.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color="r", s=25, label="waypoints")
    for i, p in enumerate(wp[: len(wp) - 1 if sol.problem.closed else len(wp)]):
        ax3.text(p[0], p[1], p[2], f" {i}", fontsize=8)
    ax3.set_xlabel(f"{labels[0]} [m]")
    ax3.set_ylabel(f"{labels[1]} [m]")
    ax3.set_zlabel(f"{labels[2]} [m]")
    # equal scales on the three axes (a flat survey would otherwise show mm as metres)
    lo, hi = s.position.min(axis=0), s.position.max(axis=0)
    half = 0.5 * max(float((hi - lo).max()), 1e-6)
    mid = 0.5 * (lo + hi)
    ax3.set_xlim(mid[0] - half, mid[0] + half)
    ax3.set_ylim(mid[1] - half, mid[1] + half)
    ax3.set_zlim(mid[2] - half, mid[2] + half)
    if frame == "ned":
        ax3.invert_zaxis()
    ax3.legend(loc="upper left", fontsize=8)
    ax3.set_title(f"path ({frame.upper()})")
    ax = fig.add_subplot(1, 2, 2)
    ax.plot(t, np.linalg.norm(s.velocity, axis=1), "k", lw=2, label="speed [m/s]")
    ax.plot(t, np.linalg.norm(s.acceleration, axis=1), "b", lw=1, label="|acceleration| [m/s²]")
    for ta in sol.arrival_times_s[1:-1]:
        ax.axvline(ta, color="r", lw=0.6, alpha=0.5)
    ax.set_xlabel("t [s] (red: waypoint arrivals)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("speed profile")
    fig.suptitle(
        f"{title + ': ' if title else ''}{sol.status}, {len(sol.leg_durations_s)} legs, "
        f"tf = {sol.duration_s:.3f} s, J = {sol.cost:.6g}"
    )
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out

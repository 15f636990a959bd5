"""``mavtraj plan``: one optimal trajectory (or a Pareto sweep of C_I), as text or JSON."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mavtraj.cli_paths import PLOT_EXTENSIONS, check_output_path
from mavtraj.config import Frame, VehicleProfile, check_vehicle_value, load_vehicle
from mavtraj.errors import InvalidInputError
from mavtraj.fly import strict_json_value
from mavtraj.solver import BoundaryState, Limits, Problem, Solution, Vehicle, solve

__all__ = ["add_parser", "check_problem_dict", "parse_floats"]

EXIT_INFEASIBLE = 1

# Sane bounds of the plan's inputs: far beyond any hovering vehicle's flight, small enough that
# the closed form stays finite (1e300 m or a 1e-300 s flight is a typo, not a plan).
MAX_POSITION_M = 1e7
MAX_SPEED_INPUT_M_S = 1e4
MAX_WIND_M_S = 200.0
MIN_DURATION_S = 1e-3
MAX_DURATION_S = 1e6
MAX_PARETO_POINTS = 10_000
MAX_TIME_WEIGHT = 1e12


def parse_floats(flag: str, text: str, sizes: tuple[int, ...]) -> tuple[float, ...]:
    """``"1,2,3"`` -> (1.0, 2.0, 3.0); errors name the flag, the item and the value."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in sizes:
        want = " or ".join(str(s) for s in sizes)
        raise InvalidInputError(f"{flag} needs {want} comma-separated numbers, got {text!r}")
    out = []
    for i, p in enumerate(parts):
        try:
            x = float(p)
        except ValueError:
            raise InvalidInputError(f"{flag} item {i} is not a number: {p!r}") from None
        if not math.isfinite(x):
            raise InvalidInputError(f"{flag} item {i} must be finite, got {p!r}")
        out.append(x)
    return tuple(out)


def _state(flag: str, text: str) -> BoundaryState:
    x = parse_floats(flag, text, (3, 6))
    for i, value in enumerate(x):
        bound = MAX_POSITION_M if i < 3 else MAX_SPEED_INPUT_M_S
        if abs(value) > bound:
            what = "position" if i < 3 else "velocity"
            raise InvalidInputError(
                f"{flag} item {i} ({what}) must be within ±{bound:g}, got {value!r}"
            )
    v = (x[3], x[4], x[5]) if len(x) == 6 else (0.0, 0.0, 0.0)
    return BoundaryState((x[0], x[1], x[2]), v)


def _number(where: str, x: Any, *, optional: bool = False) -> float | None:
    if x is None and optional:
        return None
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise InvalidInputError(f"{where} must be a number, got {x!r}")
    try:
        v = float(x)
    except OverflowError:
        raise InvalidInputError(f"{where} must be finite, got {x!r}") from None
    if not math.isfinite(v):
        raise InvalidInputError(f"{where} must be finite, got {x!r}")
    return v


def _vector(where: str, x: Any, bound: float) -> None:
    if not isinstance(x, list) or len(x) != 3:
        raise InvalidInputError(f"{where} must be a list of 3 numbers, got {x!r}")
    for i, v in enumerate(x):
        value = _number(f"{where}[{i}]", v)
        assert value is not None
        if abs(value) > bound:
            raise InvalidInputError(f"{where}[{i}] must be within ±{bound:g}, got {v!r}")


def check_problem_dict(data: Any, where: str = "--problem") -> dict[str, Any]:
    """Validate the shape and types of a ``--problem`` document (what ``--json`` dumps, or its
    ``problem`` member); returns the problem object. Errors name the field and value."""
    if not isinstance(data, dict):
        raise InvalidInputError(f"{where}: the top level must be a JSON object, got {data!r:.80}")
    prob = data.get("problem", data)
    if not isinstance(prob, dict):
        raise InvalidInputError(f"{where}: 'problem' must be an object, got {prob!r:.80}")
    for end in ("start", "goal"):
        st = prob.get(end)
        if not isinstance(st, dict):
            raise InvalidInputError(f"{where}: {end} must be an object, got {st!r:.80}")
        unknown = set(st) - {"position_m", "velocity_m_s"}
        if unknown:
            raise InvalidInputError(f"{where}: unknown key {end}.{sorted(unknown)[0]}")
        _vector(f"{where}: {end}.position_m", st.get("position_m"), MAX_POSITION_M)
        if "velocity_m_s" in st:
            _vector(f"{where}: {end}.velocity_m_s", st["velocity_m_s"], MAX_SPEED_INPUT_M_S)
    veh = prob.get("vehicle")
    if not isinstance(veh, dict):
        raise InvalidInputError(f"{where}: vehicle must be an object, got {veh!r:.80}")
    for key, cfg in (("mass_kg", "mass_kg"), ("drag_kg_s", "drag_kg_s"),
                     ("time_weight", "time_weight")):  # fmt: skip
        if key in veh or key == "mass_kg":
            check_vehicle_value(cfg, veh.get(key), f"{where}: vehicle.{key}")
    for key, bound in (("gravity_m_s2", 100.0), ("wind_m_s", MAX_WIND_M_S)):
        if key in veh:
            _vector(f"{where}: vehicle.{key}", veh[key], bound)
    aero = veh.get("aero")
    if aero is not None:
        if not isinstance(aero, dict):
            raise InvalidInputError(f"{where}: vehicle.aero must be an object or null")
        for key in ("drag_coefficient", "length_m", "air_density_kg_m3"):
            check_vehicle_value(key, aero.get(key), f"{where}: vehicle.aero.{key}")
    dur = _number(f"{where}: duration_s", prob.get("duration_s"), optional=True)
    if dur is not None and not MIN_DURATION_S <= dur <= MAX_DURATION_S:
        raise InvalidInputError(
            f"{where}: duration_s must be in [{MIN_DURATION_S:g}, {MAX_DURATION_S:g}] s, "
            f"got {dur!r}"
        )
    for key, cfg in (("max_speed_m_s", "max_speed_m_s"), ("max_thrust_n", "max_thrust_n"),
                     ("max_tilt_deg", "max_tilt_deg")):  # fmt: skip
        if prob.get(key) is not None:
            check_vehicle_value(cfg, prob[key], f"{where}: {key}")
    if "long_haul_tol_m" in prob:
        tol = _number(f"{where}: long_haul_tol_m", prob["long_haul_tol_m"])
        assert tol is not None
        if not 0.0 < tol <= 1e3:
            raise InvalidInputError(f"{where}: long_haul_tol_m must be in (0, 1000], got {tol!r}")
    method = prob.get("method", "auto")
    if method not in ("auto", "exact", "long_haul"):
        raise InvalidInputError(
            f"{where}: method must be 'auto', 'exact' or 'long_haul', got {method!r:.40}"
        )
    return prob


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "plan",
        help="compute an optimal trajectory",
        description="Compute the effort/time-optimal trajectory between two states. "
        "Positions [m] and velocities [m/s] are in --frame (NED: z down, the MAVLink frame; "
        "ENU: z up, the paper's frame); gravity points down in that frame.",
    )
    p.add_argument("--from", dest="start", metavar="X,Y,Z[,VX,VY,VZ]", help="start state")
    p.add_argument("--to", dest="goal", metavar="X,Y,Z[,VX,VY,VZ]", help="goal state")
    p.add_argument("--vehicle", metavar="FILE.toml", help="vehicle profile (configs/vehicles)")
    p.add_argument("--mass", type=float, help="mass [kg] (overrides the profile)")
    p.add_argument("--drag", type=float, help="linear drag kd [kg/s] (overrides the profile)")
    p.add_argument("--time-weight", type=float, help="C_I [N^2] (overrides the profile)")
    p.add_argument("--gravity", type=float, help="gravity magnitude [m/s^2] (default 9.81)")
    p.add_argument("--frame", choices=("enu", "ned"), default="ned", help="default ned")
    p.add_argument("--wind", metavar="X,Y,Z", help="constant wind [m/s] in --frame")
    p.add_argument(
        "--drag-model",
        choices=("linear", "paper"),
        help="paper: kd from C_D, length and air density with v_avg = distance/duration",
    )
    p.add_argument("--drag-coefficient", type=float, help="C_D for --drag-model paper")
    p.add_argument("--length", type=float, help="characteristic length l [m]")
    p.add_argument("--air-density", type=float, help="air density [kg/m^3]")
    p.add_argument("--duration", type=float, help="fixed final time [s] (default: optimal)")
    p.add_argument("--max-speed", type=float, help="peak-speed limit [m/s] (default: profile)")
    p.add_argument("--max-thrust", type=float, help="thrust limit [N] (default: profile)")
    p.add_argument(
        "--max-tilt",
        type=float,
        metavar="DEG",
        help="limit on the thrust's angle from vertical [deg] (default: profile)",
    )
    # The autopilots' envelope (vertical = along gravity, whatever --frame): PX4
    # MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN, MPC_ACC_HOR_MAX, MPC_ACC_UP_MAX/DOWN_MAX;
    # ArduCopter WPNAV_SPEED, WPNAV_SPEED_UP/DN, WPNAV_ACCEL, WPNAV_ACCEL_Z (in cm).
    for flag, unit, what in _ENVELOPE_FLAGS:
        p.add_argument(flag, type=float, metavar=unit.split()[0], help=f"{what} [{unit}]")
    p.add_argument("--no-limits", action="store_true", help="ignore the profile's limits")
    p.add_argument("--method", choices=("auto", "exact", "long_haul"), default="auto")
    p.add_argument("--problem", metavar="FILE.json", help="replay a problem dumped by --json")
    p.add_argument("--route", metavar="FILE.toml", help="a multi-waypoint route (configs/routes)")
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.add_argument("--plot", metavar="FILE.png", help="figure like the paper's Fig. 2")
    p.add_argument("--pareto", type=int, metavar="N", help="sweep C_I over N values (Fig. 3)")
    p.add_argument(
        "--pareto-range", default="0.01,1000", metavar="LO,HI", help="C_I range (log-spaced)"
    )
    p.add_argument("--pareto-csv", metavar="FILE.csv", help="write the sweep as CSV")
    p.add_argument("--pareto-plot", metavar="FILE.png", help="plot effort against flight time")
    p.set_defaults(func=run)


#: (flag, unit, help) of the envelope limits; the Problem field is the flag's name + unit.
_ENVELOPE_FLAGS = (
    ("--max-horizontal-speed", "m/s", "peak speed across gravity"),
    ("--max-climb-speed", "m/s", "peak speed against gravity"),
    ("--max-descent-speed", "m/s", "peak speed along gravity"),
    ("--max-horizontal-accel", "m/s^2", "peak kinematic acceleration across gravity"),
    ("--max-up-accel", "m/s^2", "peak kinematic acceleration against gravity"),
    ("--max-down-accel", "m/s^2", "peak kinematic acceleration along gravity"),
)
_ENVELOPE_KEYS = {
    "max_horizontal_speed": "max_horizontal_speed_m_s",
    "max_climb_speed": "max_climb_speed_m_s",
    "max_descent_speed": "max_descent_speed_m_s",
    "max_horizontal_accel": "max_horizontal_acceleration_m_s2",
    "max_up_accel": "max_up_acceleration_m_s2",
    "max_down_accel": "max_down_acceleration_m_s2",
}


def _envelope(args: argparse.Namespace) -> dict[str, float]:
    """The envelope limits given as flags, as Problem fields (validated by the solver)."""
    out = {}
    for attr, key in _ENVELOPE_KEYS.items():
        v = getattr(args, attr, None)
        if v is not None:
            out[key] = v
    return out


_FLAG_SOURCES = {
    "max_speed_m_s": "--max-speed",
    "max_thrust_n": "--max-thrust",
    "max_tilt_deg": "--max-tilt",
    "max_horizontal_speed_m_s": "--max-horizontal-speed",
    "max_climb_speed_m_s": "--max-climb-speed",
    "max_descent_speed_m_s": "--max-descent-speed",
    "max_horizontal_accel_m_s2": "--max-horizontal-accel",
    "max_up_accel_m_s2": "--max-up-accel",
    "max_down_accel_m_s2": "--max-down-accel",
}


def _resolved_limits(args: argparse.Namespace) -> Any:
    """The plan's limits: the profile's ``[vehicle]`` max_speed/max_thrust/max_tilt (unless
    --no-limits) and the flags, the tightest of each with its source, by the one resolution of
    ``plan`` and ``fly`` (:func:`mavtraj.envelope.combine_limits`). ``plan`` solves the
    vehicle's problem (the paper's); the profile's ``[limits]`` table and the autopilot's
    envelope are flight limits, applied by ``fly``."""
    from mavtraj.envelope import PlanningLimits, combine_limits

    base = load_vehicle(args.vehicle) if args.vehicle else None
    flags = PlanningLimits(
        max_speed_m_s=args.max_speed,
        max_thrust_n=args.max_thrust,
        max_tilt_deg=args.max_tilt,
        max_horizontal_speed_m_s=getattr(args, "max_horizontal_speed", None),
        max_climb_speed_m_s=getattr(args, "max_climb_speed", None),
        max_descent_speed_m_s=getattr(args, "max_descent_speed", None),
        max_horizontal_accel_m_s2=getattr(args, "max_horizontal_accel", None),
        max_up_accel_m_s2=getattr(args, "max_up_accel", None),
        max_down_accel_m_s2=getattr(args, "max_down_accel", None),
    )
    profile = None
    if base is not None and not args.no_limits:
        profile = PlanningLimits(
            max_speed_m_s=base.max_speed_m_s,
            max_thrust_n=base.max_thrust_n,
            max_tilt_deg=base.max_tilt_deg,
        )
    return combine_limits(
        profile=profile,
        flags=flags,
        flag_sources=_FLAG_SOURCES,
        profile_source=f"profile {base.source}" if base is not None else "profile",
    )


def _profile(args: argparse.Namespace) -> VehicleProfile:
    if args.vehicle:
        prof = load_vehicle(args.vehicle)
    else:
        if args.mass is None:
            raise InvalidInputError(
                "give --vehicle FILE.toml or --mass (and --drag, --time-weight)"
            )
        prof = VehicleProfile(name="command line", mass_kg=args.mass)
    over: dict[str, Any] = {}
    for flag, key in (
        ("mass", "mass_kg"),
        ("drag", "drag_kg_s"),
        ("time_weight", "time_weight"),
        ("gravity", "gravity_m_s2"),
        ("drag_coefficient", "drag_coefficient"),
        ("length", "length_m"),
        ("air_density", "air_density_kg_m3"),
        ("max_speed", "max_speed_m_s"),
        ("max_thrust", "max_thrust_n"),
        ("max_tilt", "max_tilt_deg"),
    ):
        v = getattr(args, flag)
        if v is not None:  # the profile's bounds, named by the flag (--gravity -9.81 is refused)
            check_vehicle_value(key, v, "--" + flag.replace("_", "-"))
    for flag, key in (
        ("mass", "mass_kg"),
        ("drag", "drag_kg_s"),
        ("time_weight", "time_weight"),
        ("gravity", "gravity_m_s2"),
        ("drag_model", "drag_model"),
        ("drag_coefficient", "drag_coefficient"),
        ("length", "length_m"),
        ("air_density", "air_density_kg_m3"),
        ("max_speed", "max_speed_m_s"),
        ("max_thrust", "max_thrust_n"),
        ("max_tilt", "max_tilt_deg"),
    ):
        v = getattr(args, flag)
        if v is not None:
            over[key] = v
    if args.no_limits:
        over.update(max_speed_m_s=None, max_thrust_n=None, max_tilt_deg=None)
    from dataclasses import replace

    return replace(prof, **over)


def _problem(args: argparse.Namespace) -> tuple[Problem, VehicleProfile | None]:
    if args.problem:
        try:
            raw = Path(args.problem).read_bytes()
        except OSError as exc:
            raise InvalidInputError(f"--problem {args.problem!r}: {exc.strerror}") from None
        try:
            data = json.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise InvalidInputError(
                f"--problem {args.problem!r}: not UTF-8 text (byte {exc.start})"
            ) from None
        except (json.JSONDecodeError, RecursionError) as exc:
            raise InvalidInputError(f"--problem {args.problem!r}: not JSON: {exc}") from None
        prob = check_problem_dict(data, f"--problem {args.problem!r}")
        try:
            return Problem.from_dict(prob), None
        except (TypeError, ValueError, AttributeError, KeyError) as exc:
            raise InvalidInputError(f"--problem {args.problem!r}: {exc}") from None
    if not args.start or not args.goal:
        raise InvalidInputError("give --from and --to (or --problem FILE.json)")
    if args.duration is not None and not (
        math.isfinite(args.duration) and MIN_DURATION_S <= args.duration <= MAX_DURATION_S
    ):
        raise InvalidInputError(
            f"--duration must be in [{MIN_DURATION_S:g}, {MAX_DURATION_S:g}] s, "
            f"got {args.duration!r}"
        )
    prof = _profile(args)
    frame: Frame = args.frame
    wind = parse_floats("--wind", args.wind, (3,)) if args.wind else (0.0, 0.0, 0.0)
    for i, w in enumerate(wind):
        if abs(w) > MAX_WIND_M_S:
            raise InvalidInputError(
                f"--wind item {i} must be within ±{MAX_WIND_M_S:g} m/s, got {w!r}"
            )
    veh = prof.vehicle(frame, (wind[0], wind[1], wind[2]))
    for key, v in _envelope(args).items():  # the solver's own checks, named by the flag
        Limits(**{key: v})
    kw = _resolved_limits(args).limits.as_solver_kwargs()
    return (
        Problem(
            _state("--from", args.start),
            _state("--to", args.goal),
            veh,
            args.duration,
            method=args.method,
            **kw,
        ),
        prof,
    )


def _pareto(args: argparse.Namespace, problem: Problem) -> list[dict[str, Any]]:
    lo, hi = parse_floats("--pareto-range", args.pareto_range, (2,))
    if not (0.0 < lo < hi <= MAX_TIME_WEIGHT):
        raise InvalidInputError(
            f"--pareto-range needs 0 < LO < HI <= {MAX_TIME_WEIGHT:g}, got {args.pareto_range!r}"
        )
    rows = []
    v = problem.vehicle
    env = problem.limits.merged(max_speed_m_s=None, max_thrust_n=None, max_tilt_deg=None)
    for ci in np.geomspace(lo, hi, args.pareto):
        veh = Vehicle(v.mass_kg, v.drag_kg_s, float(ci), v.gravity_m_s2, v.wind_m_s, v.aero)
        sol = solve(
            problem.start,
            problem.goal,
            veh,
            problem.duration_s,
            max_speed_m_s=problem.max_speed_m_s,
            max_thrust_n=problem.max_thrust_n,
            max_tilt_deg=problem.max_tilt_deg,
            limits=None if env.is_empty() else env,
            method=problem.method,
        )
        sol = _finite_or_infeasible(sol)
        rows.append(
            {
                "time_weight": float(ci),
                "status": sol.status,
                "duration_s": sol.duration_s,
                "cost": sol.cost,
                "effort": sol.cost - float(ci) * sol.duration_s,
            }
        )
    return rows


def _finite_or_infeasible(sol: Solution) -> Solution:
    """A plan with a non-finite duration or cost is no plan (defence in depth: the inputs are
    bounded up front, the solver's numbers can still overflow at the bounds' corners)."""
    if sol.status == "infeasible" or (math.isfinite(sol.duration_s) and math.isfinite(sol.cost)):
        return sol
    sol.status = "infeasible"
    sol.message = (
        f"the numbers overflow (duration {sol.duration_s!r} s, cost {sol.cost!r}): "
        "the inputs are out of the range the solver can represent"
    )
    sol.trajectory = None
    return sol


def _check_args(args: argparse.Namespace) -> None:
    """Everything that can be checked before solving: counts and output paths."""
    if args.pareto is not None and not 2 <= args.pareto <= MAX_PARETO_POINTS:
        raise InvalidInputError(
            f"--pareto must be in [2, {MAX_PARETO_POINTS}] points, got {args.pareto}"
        )
    if args.pareto is None:
        for flag, value in (("--pareto-csv", args.pareto_csv),
                            ("--pareto-plot", args.pareto_plot)):  # fmt: skip
            if value:
                raise InvalidInputError(f"{flag} needs --pareto N")
    if args.plot:
        check_output_path("--plot", args.plot, PLOT_EXTENSIONS)
    if args.pareto_csv:
        check_output_path("--pareto-csv", args.pareto_csv)
    if args.pareto_plot:
        check_output_path("--pareto-plot", args.pareto_plot, PLOT_EXTENSIONS)


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    try:
        if args.route:  # multi-waypoint routes live in route_cli
            from mavtraj.route_cli import run_route

            return run_route(args)
        return _run(args)
    except (OverflowError, FloatingPointError, ZeroDivisionError) as exc:
        raise InvalidInputError(
            f"the inputs are out of the range the solver can represent ({exc})"
        ) from None


def _run(args: argparse.Namespace) -> int:
    problem, prof = _problem(args)
    if args.pareto is not None:
        rows = _pareto(args, problem)
        if args.pareto_csv:
            with open(args.pareto_csv, "w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
        if args.pareto_plot:
            from mavtraj.plots import plot_pareto

            ok = [r for r in rows if r["status"] != "infeasible"]
            plot_pareto(
                [r["time_weight"] for r in ok],
                [r["duration_s"] for r in ok],
                [r["effort"] for r in ok],
                args.pareto_plot,
            )
        if args.json:
            print(json.dumps(strict_json_value(rows), indent=2, allow_nan=False))
        else:
            print(f"{'C_I':>12} {'status':>14} {'tf [s]':>12} {'effort':>14} {'J':>14}")
            for r in rows:
                print(
                    f"{r['time_weight']:12.5g} {r['status']:>14} {r['duration_s']:12.6g} "
                    f"{r['effort']:14.8g} {r['cost']:14.8g}"
                )
        return 0
    sol = _finite_or_infeasible(problem.solve())
    return _report(args, sol, prof)


def _report(args: argparse.Namespace, sol: Solution, prof: VehicleProfile | None) -> int:
    out = sol.summary()
    out["frame"] = args.frame if prof is not None else "caller's (see problem.vehicle.gravity_m_s2)"
    if prof is not None:
        out["vehicle"] = prof.name
        out["limits"] = _resolved_limits(args).to_json()
    plot_error = None
    if args.plot and sol.trajectory is not None:
        from mavtraj.plots import plot_solution

        try:
            out["plot"] = str(plot_solution(sol, args.plot, frame=args.frame))
        except Exception as exc:  # the summary is still printed
            plot_error = f"cannot write --plot {args.plot!r}: {exc}"
    if args.json:
        print(json.dumps(strict_json_value(out), indent=2, allow_nan=False))
    else:
        print(f"status:            {sol.status}" + (f" ({sol.message})" if sol.message else ""))
        if sol.trajectory is not None:
            print(f"method:            {sol.method}")
            print(f"duration:          {sol.duration_s:.6f} s")
            print(f"cost J:            {sol.cost:.6f}")
            print(
                f"drag kd:           {sol.drag_kg_s:.6g} kg/s (Q = kd tf / m = "
                f"{sol.characteristic_q:.6g})"
            )
            print(
                f"peak speed:        {out['max_speed_m_s']:.4f} m/s at {out['t_max_speed_s']:.4f} s"
            )
            print(
                f"peak thrust:       {out['max_thrust_n']:.4f} N at {out['t_max_thrust_s']:.4f} s"
            )
            print(f"peak acceleration: {out['max_acceleration_m_s2']:.4f} m/s^2")
            if "max_tilt_deg" in out:
                print(f"peak tilt:         {out['max_tilt_deg']:.2f} deg from vertical")
                print(
                    f"peak horizontal:   {out['max_horizontal_speed_m_s']:.4f} m/s, "
                    f"{out['max_horizontal_acceleration_m_s2']:.4f} m/s^2"
                )
                print(
                    f"peak vertical:     climb {out['max_climb_speed_m_s']:.4f} m/s, descent "
                    f"{out['max_descent_speed_m_s']:.4f} m/s; up "
                    f"{out['max_up_acceleration_m_s2']:.4f} m/s^2, down "
                    f"{out['max_down_acceleration_m_s2']:.4f} m/s^2"
                )
            if sol.binding_limits:
                print(f"binding limits:    {', '.join(sol.binding_limits)}")
            if sol.method == "long_haul":
                print(f"boundary defect:   {sol.boundary_defect_m:.3e} m")
            if "plot" in out:
                print(f"plot:              {out['plot']}")
    if plot_error is not None:
        print(f"mavtraj plan: {plot_error}", file=sys.stderr)
    if sol.status == "infeasible":
        print(f"mavtraj plan: infeasible: {sol.message}", file=sys.stderr)
        return EXIT_INFEASIBLE
    return 2 if plot_error is not None else 0

"""``mavtraj fly`` and ``mavtraj demo``: fly a planned trajectory (PX4 offboard, ArduPilot GUIDED).

Exit codes: 0 success; 2 bad input (also a goal below the altitude floor or out of reach,
refused before anything is commanded); 3 engagement refused (mode/arming refused or
overridden, wrong --autopilot, disarmed without --arm); 4 link lost or no answer;
5 pilot took over (mode changed or disarmed by someone else); 6 aborted by the watchdog
(telemetry lost, deviation) or no feasible plan; 7 not arrived (the plan was flown but the
vehicle did not settle at the goal within --settle-timeout); 130 Ctrl-C, 143 SIGTERM,
129 SIGHUP (each after a clean hand-over and the summary).

Plans stay inside the tightest of the profile's limits, the autopilot's envelope (read over
the PARAM protocol at engage; --no-autopilot-limits leaves it out) and the flags.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any

from mavtraj.arrival import ArrivalConfig
from mavtraj.cli_paths import PLOT_EXTENSIONS, check_output_path
from mavtraj.config import DEFAULT_PROFILE, check_vehicle_value, load_vehicle
from mavtraj.errors import EngagementError, InvalidInputError, LinkError
from mavtraj.fly import (
    EXIT_BAD_INPUT,
    EXIT_LINK_LOST,
    EXIT_REFUSED,
    MAX_TIMEOUT_S,
    FlightResult,
    FlyOptions,
    SignalGuard,
    fly,
    strict_json_value,
)
from mavtraj.lead import parse_lead
from mavtraj.link.base import AutopilotKind, AutopilotLink
from mavtraj.setpoints import YawMode, YawPolicy
from mavtraj.stream import DEFAULT_RATE_HZ

__all__ = ["add_parser", "make_link", "run_fly"]

log = logging.getLogger(__name__)

DEMO_PROFILE = Path(__file__).resolve().parents[2] / "configs" / "vehicles" / "dji_phantom4pro.toml"
DEMO_GOAL = (10.0, 2.0, -5.0, 0.0, 2.0, 0.0)  # N, E, D, VN, VE, VD


def _floats(text: str, name: str, counts: tuple[int, ...]) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError as exc:
        raise InvalidInputError(f"{name}: expected comma-separated numbers, got {text!r}") from exc
    if len(vals) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise InvalidInputError(f"{name}: expected {want} numbers, got {len(vals)} in {text!r}")
    for i, v in enumerate(vals):
        if not math.isfinite(v):
            raise InvalidInputError(f"{name}: value {i + 1} must be finite, got {v!r}")
    return vals


def _yaw(text: str, frame: str) -> YawPolicy:
    if text in ("hold", "travel", "free"):
        return YawPolicy(YawMode(text))
    try:
        deg = float(text)
    except ValueError as exc:
        raise InvalidInputError(
            f"--yaw: expected hold, travel, free or degrees, got {text!r}"
        ) from exc
    if not math.isfinite(deg):
        raise InvalidInputError(f"--yaw must be finite, got {text!r}")
    rad = math.radians(deg)
    if frame == "enu":  # ENU yaw from east, counter-clockwise -> NED yaw from north, clockwise
        from mavtraj.frames import yaw_enu_to_ned

        rad = yaw_enu_to_ned(rad)
    return YawPolicy(YawMode.FIXED, rad)


def _seconds(flag: str, v: float | None, *, allow_zero: bool = False) -> None:
    if v is None:
        return
    low_ok = v >= 0 if allow_zero else v > 0
    if not (math.isfinite(v) and low_ok and v <= MAX_TIMEOUT_S):
        low = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(
            f"{flag} must be finite, {low} and <= {MAX_TIMEOUT_S:g} s, got {v!r}"
        )


def make_link(args: argparse.Namespace, kind: AutopilotKind) -> AutopilotLink:
    from mavtraj.link.mavlink_link import check_connection

    try:
        check_connection(args.connect)
    except InvalidInputError as exc:
        raise InvalidInputError(f"--connect: {exc}") from None
    if args.backend == "mavsdk":
        if kind is not AutopilotKind.PX4:
            raise InvalidInputError("--backend mavsdk supports --autopilot px4 only")
        if args.record:
            raise InvalidInputError("--record needs --backend pymavlink (MAVSDK owns its socket)")
        mavsdk_link: Any = importlib.import_module("mavtraj.link.mavsdk_link")
        link: AutopilotLink = mavsdk_link.MavsdkLink(args.connect, system_id=args.system_id)
        return link
    from mavtraj.link.mavlink_link import MavlinkLink

    return MavlinkLink(
        args.connect,
        kind,
        system_id=args.system_id,
        baud=args.baud,
        record_path=args.record,
        clock_mode=args.clock,
    )


def _finite_flag(flag: str, v: float | None, low: float, high: float) -> None:
    if v is not None and not (math.isfinite(v) and low <= v <= high):
        raise InvalidInputError(f"{flag} must be in [{low:g}, {high:g}], got {v!r}")


def options_from_args(args: argparse.Namespace) -> FlyOptions:
    to = _floats(args.to, "--to", (3, 6))
    _finite_flag("--rate", args.rate, 10.0, 100.0)
    _finite_flag("--takeoff-alt", args.takeoff_alt, 0.5, 100.0)
    _finite_flag("--max-tilt", args.max_tilt, 5.0, 85.0)
    _seconds("--duration", args.duration)
    _seconds("--identify-timeout", args.identify_timeout)
    _seconds("--ready-timeout", args.ready_timeout)
    _seconds("--hold-s", args.hold_s, allow_zero=True)
    for flag, name in (("--command-timeout", "command_timeout"),
                       ("--takeoff-timeout", "takeoff_timeout")):  # fmt: skip
        _seconds(flag, getattr(args, name, None))
    min_alt = getattr(args, "min_altitude", 1.0)
    max_dist = getattr(args, "max_distance", 1000.0)
    _finite_flag("--min-altitude", min_alt, 0.0, 1e4)
    _finite_flag("--max-distance", max_dist, 1e-3, 1e6)
    profile = load_vehicle(args.vehicle) if args.vehicle else DEFAULT_PROFILE
    for flag, name, key in (("--max-speed", "max_speed", "max_speed_m_s"),
                            ("--max-thrust", "max_thrust", "max_thrust_n"),
                            ("--max-tilt", "max_tilt", "max_tilt_deg")):  # fmt: skip
        if getattr(args, name) is not None:  # the profile's bounds, named by the flag
            check_vehicle_value(key, getattr(args, name), flag)
    # The flags are one layer of the limits; the profile's and the autopilot's are combined
    # with them at engage (mavtraj.envelope.combine_limits, tightest of all).
    sources: dict[str, str] = {
        "max_speed_m_s": "--max-speed",
        "max_thrust_n": "--max-thrust",
        "max_tilt_deg": "--max-tilt",
    }
    sources["min_altitude_m"] = (
        "--allow-below"
        if getattr(args, "allow_below", False)
        else ("--min-altitude" if min_alt != 1.0 else "default")
    )
    sources["max_distance_m"] = "--max-distance" if max_dist != 1000.0 else "default"
    extra: dict[str, Any] = {}
    if getattr(args, "command_timeout", None) is not None:
        extra["command_timeout_s"] = args.command_timeout
    if getattr(args, "takeoff_timeout", None) is not None:
        extra["takeoff_timeout_s"] = args.takeoff_timeout
    arrival = ArrivalConfig(
        radius_m=getattr(args, "arrival_radius", 0.5),
        speed_m_s=getattr(args, "arrival_speed", 0.5),
        settle_s=getattr(args, "settle_s", 0.5),
        timeout_s=getattr(args, "settle_timeout", 10.0),
    )
    return FlyOptions(
        goal_position_m=(to[0], to[1], to[2]),
        goal_velocity_m_s=(to[3], to[4], to[5]) if len(to) == 6 else (0.0, 0.0, 0.0),
        frame=args.frame,
        vehicle=profile.vehicle("enu" if args.frame == "enu" else "ned"),
        profile=profile,
        autopilot_limits=not getattr(args, "no_autopilot_limits", False),
        lead=parse_lead(getattr(args, "lead", "auto")),
        arrival=arrival,
        arm=args.arm,
        takeoff_alt_m=args.takeoff_alt,
        duration_s=args.duration,
        max_speed_m_s=args.max_speed,
        max_thrust_n=args.max_thrust,
        max_tilt_deg=args.max_tilt,
        rate_hz=args.rate if args.rate is not None else DEFAULT_RATE_HZ,
        yaw=_yaw(args.yaw, args.frame),
        on_end=args.on_end,
        hold_s=args.hold_s if args.on_end == "handover" else None,
        ready_timeout_s=args.ready_timeout,
        identify_timeout_s=args.identify_timeout,
        min_altitude_m=min_alt,
        allow_below=bool(getattr(args, "allow_below", False)),
        max_distance_m=max_dist,
        limit_sources=sources,
        **extra,
    )


def check_outputs(args: argparse.Namespace) -> None:
    """Every output path is checked before connecting (a flight's summary is not lost)."""
    if getattr(args, "plot", None):
        check_output_path("--plot", args.plot, PLOT_EXTENSIONS)
    if getattr(args, "record", None):
        check_output_path("--record", args.record)


def _fmt(x: Any, spec: str, scale: float = 1.0) -> str:
    return "n/a" if x is None else format(x * scale, spec)


def _emit(args: argparse.Namespace, result: FlightResult) -> int:
    """Print the summary first, then write the plot (a failing plot loses nothing)."""
    rc = result.exit_code
    s = result.summary
    if args.json:
        print(json.dumps(strict_json_value(s), indent=2, allow_nan=False), flush=True)
    else:
        iv = s["setpoint_interval_s"]
        print(f"status                {s['status']}")
        print(
            f"planned / actual      {_fmt(s['planned_duration_s'], '.2f')} s / "
            f"{_fmt(s['actual_duration_s'], '.2f')} s"
        )
        print(f"cost J                {_fmt(s['cost'], '.1f')}")
        print(f"final position error  {_fmt(s['final_position_error_m'], '.3f')} m")
        print(
            f"arrival error         {_fmt(s['arrival_position_error_m'], '.3f')} m, "
            f"settled {_fmt(s['settle_time_s'], '.2f')} s after the planned arrival"
        )
        print(f"final velocity error  {_fmt(s['final_velocity_error_m_s'], '.3f')} m/s")
        print(
            f"tracking error        rms {_fmt(s['rms_tracking_error_m'], '.3f')} m, "
            f"max {_fmt(s['max_tracking_error_m'], '.3f')} m"
        )
        print(
            f"setpoint interval     p50 {_fmt(iv['p50'], '.2f', 1e3)} ms, "
            f"p99 {_fmt(iv['p99'], '.2f', 1e3)} ms, max {_fmt(iv['max'], '.2f', 1e3)} ms; "
            f"overruns {s['overruns']}; replans {s['replans']}"
        )
        lim = ", ".join(
            f"{k} {_fmt(v['value'], 'g')} ({v['source']})"
            for k, v in s["limits"].items()
            if v["value"] is not None
        )
        print(f"lead                  {_fmt(s['lead_s'], '.3f')} s ({s['lead_source']})")
        print(f"limits                {lim}", flush=True)
    if result.exit_code != 0:
        print(f"mavtraj fly: {result.message or s['status']}", file=sys.stderr)
    rec = s.get("record")
    if isinstance(rec, dict) and rec.get("error"):
        print(f"mavtraj fly: recording failed (the flight went on): {rec['error']}",
              file=sys.stderr)  # fmt: skip
    if getattr(args, "plot", None) and result.planned.size and result.flown.size:
        from mavtraj.flight_plot import plot_flight

        try:
            plot_flight(result, args.plot)
        except Exception as exc:  # the summary is out; say why the plot is not
            print(f"mavtraj fly: cannot write --plot {args.plot!r}: {exc}", file=sys.stderr)
            rc = rc or EXIT_BAD_INPUT
    return rc


# The setpoint thread must get the GIL promptly when other threads (telemetry, an in-process
# mock) are busy: CPython's default switch interval is 5 ms, a quarter of a 50 Hz period.
GIL_SWITCH_INTERVAL_S = 0.001


def run_fly(args: argparse.Namespace, link: AutopilotLink | None = None) -> int:
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    opts = options_from_args(args)
    check_outputs(args)
    kind = AutopilotKind(args.autopilot)
    link = link if link is not None else make_link(args, kind)
    # SIGTERM/SIGHUP like Ctrl-C; from the hand-over on, signals are deferred until the
    # summary is out (a second Ctrl-C must not lose it).
    guard = SignalGuard().install()
    try:
        try:
            result = fly(link, opts, guard=guard)
        except EngagementError as exc:
            print(f"mavtraj fly: engagement refused: {exc}", file=sys.stderr)
            return EXIT_REFUSED
        except LinkError as exc:
            print(f"mavtraj fly: link: {exc}", file=sys.stderr)
            return EXIT_LINK_LOST
        finally:
            with guard.deferred():
                link.close()
        with guard.deferred():
            rec = getattr(link, "record_stats", lambda: None)()
            if rec is not None:
                result.summary["record"] = rec
            return _emit(args, result)
    finally:
        guard.restore()


def _add_fly_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicle", metavar="FILE.toml", help="vehicle profile (default: Case-1 quad)")
    p.add_argument("--frame", choices=("ned", "enu"), default="ned", help="frame of --to")
    p.add_argument("--arm", action="store_true", help="allow mavtraj to arm (never otherwise)")
    p.add_argument("--takeoff-alt", type=float, default=2.0, metavar="M",
                   help="climb this far first if on the ground [m] (default 2)")  # fmt: skip
    p.add_argument("--duration", type=float, metavar="S", help="fixed flight time [s]")
    p.add_argument("--max-speed", type=float, metavar="V", help="speed limit [m/s]")
    p.add_argument("--max-thrust", type=float, metavar="N", help="thrust limit [N]")
    p.add_argument("--max-tilt", type=float, metavar="DEG",
                   help="limit the thrust's tilt from vertical [deg] (a flag only tightens "
                   "the profile's and the autopilot's limits)")  # fmt: skip
    p.add_argument("--no-autopilot-limits", action="store_true",
                   help="do not read the autopilot's envelope (WPNAV_*/ANGLE_MAX/PSC_JERK_*, "
                   "MPC_*) at engage: plan within the profile and flags only")  # fmt: skip
    p.add_argument("--lead", default="auto", metavar="auto|SECONDS|0",
                   help="send setpoints this far ahead of the plan [s]; auto: identify the "
                   "autopilot's lag in the first 3 s of tracking (default auto)")  # fmt: skip
    p.add_argument("--arrival-radius", type=float, default=0.5, metavar="M",
                   help="arrived: within this distance of the goal [m] (default 0.5)")  # fmt: skip
    p.add_argument("--arrival-speed", type=float, default=0.5, metavar="V",
                   help="... and this close to the goal velocity [m/s] (default 0.5)")  # fmt: skip
    p.add_argument("--settle-s", type=float, default=0.5, metavar="S",
                   help="... for this long [s] (default 0.5)")  # fmt: skip
    p.add_argument("--settle-timeout", type=float, default=10.0, metavar="S",
                   help="not arrived (exit 7) if not settled this long after the planned "
                   "arrival [s] (default 10)")  # fmt: skip
    p.add_argument("--rate", type=float, metavar="HZ", help="setpoint rate, 10-100 (default 50)")
    p.add_argument("--yaw", default="hold", metavar="hold|travel|free|DEG",
                   help="yaw policy (DEG: fixed, in --frame's convention)")  # fmt: skip
    p.add_argument("--on-end", choices=("handover", "hold"), default="handover",
                   help="handover: PX4 Hold / ArduPilot position hold after --hold-s; "
                   "hold: keep streaming the goal until Ctrl-C")  # fmt: skip
    p.add_argument("--hold-s", type=float, default=1.0, metavar="S",
                   help="hold the goal this long before handing over [s] (default 1)")  # fmt: skip
    p.add_argument("--clock", choices=("auto", "wall", "autopilot"), default="auto",
                   help="time the stream on the wall clock or the autopilot's (auto: "
                   "the autopilot's when it runs off real time, e.g. a sped-up SITL)")  # fmt: skip
    p.add_argument("--system-id", type=int, help="autopilot system id (default: first heard)")
    p.add_argument("--identify-timeout", type=float, default=10.0, metavar="S",
                   help="wait this long for the autopilot's HEARTBEAT [s]")  # fmt: skip
    p.add_argument("--ready-timeout", type=float, default=90.0, metavar="S",
                   help="wait this long for a position estimate [s]")  # fmt: skip
    p.add_argument("--command-timeout", type=float, metavar="S",
                   help="wait this long for a command's confirmation [s] (default 6)")  # fmt: skip
    p.add_argument("--takeoff-timeout", type=float, metavar="S",
                   help="wait this long for the take-off altitude [s] (default 30)")  # fmt: skip
    p.add_argument("--min-altitude", type=float, default=1.0, metavar="M",
                   help="refuse goals and plans lower than this above home/the start "
                   "[m] (default 1)")  # fmt: skip
    p.add_argument("--allow-below", action="store_true",
                   help="allow goals and plans below --min-altitude")  # fmt: skip
    p.add_argument("--max-distance", type=float, default=1000.0, metavar="M",
                   help="refuse goals farther than this from the vehicle [m] "
                   "(default 1000)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write a planned-vs-flown plot")


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "fly",
        help="fly to a goal state along the optimal trajectory (PX4 offboard, ArduPilot GUIDED)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--connect", required=True, metavar="CONN",
                   help="pymavlink connection string, e.g. udpin:127.0.0.1:14540, "
                   "tcp:127.0.0.1:5760")  # fmt: skip
    p.add_argument("--autopilot", required=True, choices=("px4", "ardupilot"))
    p.add_argument("--to", required=True, metavar="N,E,D[,VN,VE,VD]",
                   help="goal position [m] and velocity [m/s] in --frame")  # fmt: skip
    p.add_argument("--backend", choices=("pymavlink", "mavsdk"), default="pymavlink")
    p.add_argument("--record", metavar="FILE.tlog", help="record the flight's MAVLink traffic")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate")
    _add_fly_flags(p)
    p.set_defaults(func=run_fly)

    d = subparsers.add_parser(
        "demo",
        help="fly the Case-1 quad on a built-in mock autopilot and plot planned vs flown",
        description="Start a mock autopilot (sitl_mocks) on a loopback port, fly the paper's "
        "small-rotorcraft profile from the ground to N=10, E=2, D=-5 with 2 m/s east, "
        "print the summary and write a plot.",
    )
    d.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    d.add_argument("--plot", metavar="FILE.png", default="demo_flight.png")
    d.add_argument("--json", action="store_true")
    d.add_argument("--speedup", type=float, default=4.0, metavar="K",
                   help="run the mock K times faster than real time (default 4)")  # fmt: skip
    d.add_argument("--record", metavar="FILE.tlog")
    d.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    try:
        sitl_mocks: Any = importlib.import_module("sitl_mocks")  # the mocks ship with mavtraj
    except ImportError as exc:
        raise LinkError(f"mavtraj demo needs the bundled sitl_mocks package: {exc}") from exc

    if not (math.isfinite(args.speedup) and 0.1 <= args.speedup <= 20.0):
        raise InvalidInputError(f"--speedup must be in [0.1, 20], got {args.speedup:g}")
    check_outputs(args)  # before the mock starts
    profile = str(DEMO_PROFILE) if DEMO_PROFILE.exists() else None
    mock_opts = sitl_mocks.MockOptions(vehicle_toml=profile, speedup=args.speedup)
    if args.autopilot == "px4":
        mock: Any = sitl_mocks.Px4Mock(link="udpin:127.0.0.1:0", options=mock_opts)
    else:
        mock = sitl_mocks.ArduPilotMock(link="tcpin:127.0.0.1:0", options=mock_opts)
    with mock:
        conn = (
            f"udpout:127.0.0.1:{mock.port}"
            if args.autopilot == "px4"
            else f"tcp:127.0.0.1:{mock.port}"
        )
        goal = ",".join(f"{x:g}" for x in DEMO_GOAL)
        fly_args = argparse.Namespace(
            connect=conn, autopilot=args.autopilot, to=goal, backend="pymavlink",
            record=args.record, baud=57600, vehicle=profile, frame="ned", arm=True,
            takeoff_alt=3.0, duration=None, max_speed=None, max_thrust=None,
            max_tilt=None, rate=None, yaw="hold", on_end="handover", hold_s=1.0, clock="auto",
            system_id=None, ready_timeout=60.0, identify_timeout=10.0, json=args.json,
            plot=args.plot,
        )  # fmt: skip
        rc = run_fly(fly_args)
    if rc == 0 and args.plot and not args.json:
        print(f"plot                  {args.plot}")
    return rc

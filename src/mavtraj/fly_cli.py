"""``mavtraj fly`` and ``mavtraj demo``: fly a planned trajectory (PX4 offboard, ArduPilot GUIDED).

Exit codes: 0 success; 2 bad input; 3 engagement refused (mode/arming refused or
overridden, wrong --autopilot, disarmed without --arm); 4 link lost or no answer;
5 pilot took over (mode changed or disarmed by someone else); 6 aborted by the watchdog
(telemetry lost, deviation) or no feasible plan; 130 interrupted (Ctrl-C, after a clean
hand-over).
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

from mavtraj.errors import EngagementError, InvalidInputError, LinkError
from mavtraj.fly import (
    EXIT_LINK_LOST,
    EXIT_REFUSED,
    FlightResult,
    FlyOptions,
    fly,
    load_vehicle_ned_or_enu,
)
from mavtraj.link.base import AutopilotKind, AutopilotLink
from mavtraj.setpoints import YawMode, YawPolicy
from mavtraj.stream import DEFAULT_RATE_HZ

__all__ = ["add_parser", "make_link", "run_fly"]

log = logging.getLogger(__name__)

DEMO_PROFILE = Path(__file__).resolve().parents[2] / "configs" / "vehicles" / "dji_phantom4pro.toml"
DEMO_GOAL = (10.0, 2.0, -5.0, 0.0, 2.0, 0.0)  # N, E, D, VN, VE, VD
DEMO_MAX_TILT_DEG = 30.0  # the profile's mock tilts at most 35 deg; keep a margin for feedback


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


def make_link(args: argparse.Namespace, kind: AutopilotKind) -> AutopilotLink:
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


def options_from_args(args: argparse.Namespace) -> FlyOptions:
    to = _floats(args.to, "--to", (3, 6))
    if args.rate is not None and not 10.0 <= args.rate <= 100.0:
        raise InvalidInputError(f"--rate must be in [10, 100] Hz, got {args.rate:g}")
    vehicle = load_vehicle_ned_or_enu(args.vehicle, args.frame)
    return FlyOptions(
        goal_position_m=(to[0], to[1], to[2]),
        goal_velocity_m_s=(to[3], to[4], to[5]) if len(to) == 6 else (0.0, 0.0, 0.0),
        frame=args.frame,
        vehicle=vehicle,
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
    )


def _emit(args: argparse.Namespace, result: FlightResult) -> None:
    if getattr(args, "plot", None) and result.planned.size and result.flown.size:
        from mavtraj.flight_plot import plot_flight

        plot_flight(result, args.plot)
    if args.json:
        print(json.dumps(result.summary, indent=2, allow_nan=True))
    else:
        s = result.summary
        iv = s["setpoint_interval_s"]
        print(f"status                {s['status']}")
        durations = f"{s['planned_duration_s']:.2f} s / {s['actual_duration_s']:.2f} s"
        print(f"planned / actual      {durations}")
        print(f"cost J                {s['cost']:.1f}")
        print(f"final position error  {s['final_position_error_m']:.3f} m")
        print(f"final velocity error  {s['final_velocity_error_m_s']:.3f} m/s")
        print(
            f"tracking error        rms {s['rms_tracking_error_m']:.3f} m, "
            f"max {s['max_tracking_error_m']:.3f} m"
        )
        print(
            f"setpoint interval     p50 {iv['p50'] * 1e3:.2f} ms, p99 {iv['p99'] * 1e3:.2f} ms, "
            f"max {iv['max'] * 1e3:.2f} ms; overruns {s['overruns']}; replans {s['replans']}"
        )
    if result.exit_code != 0:
        print(f"mavtraj fly: {result.message or result.summary['status']}", file=sys.stderr)


# The setpoint thread must get the GIL promptly when other threads (telemetry, an in-process
# mock) are busy: CPython's default switch interval is 5 ms, a quarter of a 50 Hz period.
GIL_SWITCH_INTERVAL_S = 0.001


def run_fly(args: argparse.Namespace, link: AutopilotLink | None = None) -> int:
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    opts = options_from_args(args)
    kind = AutopilotKind(args.autopilot)
    link = link if link is not None else make_link(args, kind)
    try:
        result = fly(link, opts)
    except EngagementError as exc:
        print(f"mavtraj fly: engagement refused: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except LinkError as exc:
        print(f"mavtraj fly: link: {exc}", file=sys.stderr)
        return EXIT_LINK_LOST
    finally:
        link.close()
    _emit(args, result)
    return result.exit_code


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
                   help="stretch a free-time plan until its thrust tilts at most DEG from "
                   "vertical (e.g. PX4 MPC_TILTMAX_AIR)")  # fmt: skip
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
            max_tilt=DEMO_MAX_TILT_DEG,
            rate=None, yaw="hold", on_end="handover", hold_s=1.0, clock="auto",
            system_id=None, ready_timeout=60.0, identify_timeout=10.0, json=args.json,
            plot=args.plot,
        )  # fmt: skip
        rc = run_fly(fly_args)
    if rc == 0 and args.plot and not args.json:
        print(f"plot                  {args.plot}")
    return rc

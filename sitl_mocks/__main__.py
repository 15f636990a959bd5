"""``python -m sitl_mocks px4|ardupilot [options]``: run a mock autopilot until SIGINT/SIGTERM.

Prints the link and a one-line status on start, then a status line every 10 s of sim
time (``--quiet`` to silence). Exit 0 on a clean stop, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType

from sitl_mocks.ardupilot import ArduPilotMock
from sitl_mocks.base import MockAutopilot
from sitl_mocks.options import FAULT_KINDS, Faults, MockConfigError, MockOptions, ScheduledFault
from sitl_mocks.px4 import Px4Mock

CLI_READY_DELAY_S = {"px4": 4.6, "ardupilot": 10.0}
DEFAULT_LINKS = {"px4": "udpout:127.0.0.1:14540", "ardupilot": "tcpin:127.0.0.1:5760"}


def _vec3(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected N,E,D, got {text!r}")
    try:
        return (float(parts[0]), float(parts[1]), float(parts[2]))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers N,E,D, got {text!r}") from None


def _fault(text: str) -> ScheduledFault:
    """KIND@T[:key=value,...] with keys n, e, d (offset), duration, mode."""
    head, _, opts = text.partition(":")
    kind, at, t_s = head.partition("@")
    if not at:
        raise argparse.ArgumentTypeError(f"fault {text!r}: expected KIND@SECONDS[:k=v,...]")
    kw: dict[str, str] = {}
    for item in filter(None, opts.split(",")):
        key, eq, value = item.partition("=")
        if not eq or key not in ("n", "e", "d", "duration", "mode"):
            raise argparse.ArgumentTypeError(
                f"fault {text!r}: bad option {item!r} (n=, e=, d=, duration=, mode=)"
            )
        kw[key] = value
    try:
        return ScheduledFault(
            at_s=float(t_s),
            kind=kind,
            offset_ned_m=(float(kw.get("n", 0)), float(kw.get("e", 0)), float(kw.get("d", 0))),
            duration_s=float(kw.get("duration", 0)),
            mode=kw.get("mode"),
        )
    except (ValueError, MockConfigError) as exc:
        raise argparse.ArgumentTypeError(f"fault {text!r}: {exc}") from None


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not name or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"expected NAME=NUMBER, got {text!r}")
    return name.strip(), number


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sitl_mocks", description=__doc__)
    sub = parser.add_subparsers(dest="autopilot", required=True)
    for name in ("px4", "ardupilot"):
        p = sub.add_parser(name, help=f"{name}-like mock autopilot")
        p.add_argument("--link", default=DEFAULT_LINKS[name], help="pymavlink connection string")
        p.add_argument("--vehicle", default=None, help="vehicle profile (configs/vehicles/*.toml)")
        p.add_argument("--speedup", type=float, default=1.0, help="sim time / wall time")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--loss-up", type=float, default=0.0, help="drop probability, client->mock")
        p.add_argument(
            "--loss-down", type=float, default=0.0, help="drop probability, mock->client"
        )
        p.add_argument("--latency", type=float, default=0.0, help="one-way latency [s]")
        p.add_argument("--jitter", type=float, default=0.0, help="extra uniform delay [s]")
        p.add_argument("--wind", type=_vec3, default=(0.0, 0.0, 0.0), help="wind N,E,D [m/s]")
        p.add_argument("--gust", type=float, default=0.0, help="gust std deviation [m/s]")
        p.add_argument(
            "--wander",
            type=float,
            default=0.0,
            help="estimator velocity-bias std [m/s] (PX4 SIH-like hover wander; 0 = off)",
        )
        p.add_argument("--refuse-mode", action="store_true", help="deny every mode change")
        p.add_argument("--refuse-arm", action="store_true", help="deny arming")
        p.add_argument("--record", default=None, help="write all traffic to FILE.tlog")
        p.add_argument("--airborne", action="store_true", help="start hovering (armed, hold)")
        p.add_argument("--start", type=_vec3, default=(0.0, 0.0, 0.0), help="start N,E,D [m]")
        p.add_argument(
            "--ready-delay",
            type=float,
            default=CLI_READY_DELAY_S[name],
            help=f"sim s until armable (default {CLI_READY_DELAY_S[name]})",
        )
        p.add_argument(
            "--fault",
            type=_fault,
            action="append",
            default=[],
            help=f"scheduled fault KIND@T[:n=,e=,d=,duration=,mode=]; KIND in {FAULT_KINDS}",
        )
        p.add_argument(
            "--spool-up", type=float, default=0.3, help="s to full thrust after arming (PX4)"
        )
        p.add_argument(
            "--early-override",
            type=float,
            default=3.0 if name == "ardupilot" else 0.0,
            help="a mode set before this sim time is reverted by the RC switch (ArduPilot)",
        )
        p.add_argument(
            "--clock-on-connect",
            action=argparse.BooleanOptionalAction,
            default=name == "ardupilot",
            help="hold sim time at 0 until the first client connects (like ArduPilot SITL)",
        )
        p.add_argument(
            "--param",
            type=_param,
            action="append",
            default=[],
            metavar="NAME=VALUE",
            help="initial parameter value, real name and units (repeatable)",
        )
        p.add_argument("--system-id", type=int, default=1)
        p.add_argument("--allow-remote", action="store_true", help="allow a non-loopback host")
        p.add_argument("--quiet", action="store_true", help="no periodic status lines")
        p.add_argument("-v", "--verbose", action="store_true", help="log protocol events")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    try:
        options = MockOptions(
            vehicle_toml=args.vehicle,
            speedup=args.speedup,
            seed=args.seed,
            start_position_ned_m=args.start,
            start_airborne=args.airborne,
            ready_delay_s=args.ready_delay,
            wind_ned_m_s=args.wind,
            record_path=args.record,
            allow_remote=args.allow_remote,
            spool_up_s=args.spool_up,
            early_mode_override_s=args.early_override,
            clock_starts_on_connect=args.clock_on_connect,
            params=dict(args.param),
        )
        faults = Faults(
            loss_up=args.loss_up,
            loss_down=args.loss_down,
            latency_s=args.latency,
            jitter_s=args.jitter,
            gust_m_s=args.gust,
            wander_m_s=args.wander,
            refuse_mode=args.refuse_mode,
            refuse_arm=args.refuse_arm,
            schedule=tuple(args.fault),
        )
        cls: type[MockAutopilot] = Px4Mock if args.autopilot == "px4" else ArduPilotMock
        mock = cls(link=args.link, options=options, faults=faults, system_id=args.system_id)
        mock.start()
    except (MockConfigError, OSError) as exc:
        print(f"sitl_mocks: {exc}", file=sys.stderr)
        return 2

    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    print(f"{args.autopilot} mock: link {mock.link_description}", flush=True)
    _status(mock, args.autopilot)
    try:
        while not stop.wait(10.0 / max(options.speedup, 1e-3) if not args.quiet else 3600.0):
            if not args.quiet:
                _status(mock, args.autopilot)
    finally:
        mock.stop()
    print(f"{args.autopilot} mock: stopped", flush=True)
    return 0


def _status(mock: MockAutopilot, name: str) -> None:
    t = mock.truth()
    p = t.position_ned_m
    print(
        f"{name} mock: t={mock.now():.1f}s mode={t.mode} armed={t.armed} landed={t.landed} "
        f"pos_ned_m=({p[0]:.2f},{p[1]:.2f},{p[2]:.2f}) speedup={mock.options.speedup:g} "
        f"vehicle={mock.vehicle_params.name!r}",
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())

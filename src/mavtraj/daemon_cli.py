"""``mavtraj daemon`` (the companion service) and its clients ``goto``, ``hold``, ``land``,
``cancel``, ``status``, talking JSON lines over the daemon's control socket.

Client exit codes: as ``mavtraj fly`` for ``goto --wait`` (0 reached; 3 refused; 4 link lost;
5 pilot took over; 6 aborted, e.g. a geofence breach; 130 stopped by hold/cancel/land or a
newer goto); otherwise 0 done, 2 bad input, 3 refused by the daemon, 4 no daemon answering.
A first goal with a negative north: ``mavtraj goto --goals=-5,0,-3`` (or ``' -5,0,-3'``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from mavtraj.errors import InvalidInputError

__all__ = ["add_parser", "parse_goals"]

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_REFUSED = 3
EXIT_NO_DAEMON = 4


def parse_goals(text: str) -> list[list[float]]:
    """``"N,E,D;N,E,D"`` -> [[N, E, D], ...] (local NED [m]); every value finite."""
    goals = []
    for i, part in enumerate(p for p in text.split(";")):
        part = part.strip()
        if not part:
            raise InvalidInputError(f"goal {i + 1}: empty (in {text!r})")
        try:
            vals = [float(x) for x in part.split(",")]
        except ValueError:
            raise InvalidInputError(f"goal {i + 1}: expected N,E,D numbers, got {part!r}") from None
        if len(vals) != 3:
            raise InvalidInputError(f"goal {i + 1}: expected 3 numbers N,E,D, got {len(vals)}")
        for axis, v in zip("NED", vals, strict=True):
            if not math.isfinite(v):
                raise InvalidInputError(f"goal {i + 1} {axis} must be finite, got {v!r}")
        goals.append(vals)
    return goals


def _out_json(obj: Any) -> None:
    from mavtraj.daemon.protocol import json_safe

    print(json.dumps(json_safe(obj), indent=2, allow_nan=False))


def _fmt(v: Any, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
    if v is None:
        return "unknown"
    if isinstance(v, int | float):
        return f"{v * scale:.{digits}f}{unit}"
    return str(v)


def _print_summary(s: dict[str, Any]) -> None:
    iv = s.get("setpoint_interval_s") or {}
    print(f"status                {s.get('status')}")
    print(
        f"planned / actual      {_fmt(s.get('planned_duration_s'), ' s', digits=2)} / "
        f"{_fmt(s.get('actual_duration_s'), ' s', digits=2)}"
    )
    print(f"cost J                {_fmt(s.get('cost'), digits=1)}")
    print(f"final position error  {_fmt(s.get('final_position_error_m'), ' m')}")
    print(f"final velocity error  {_fmt(s.get('final_velocity_error_m_s'), ' m/s')}")
    print(
        f"tracking error        rms {_fmt(s.get('rms_tracking_error_m'), ' m')}, "
        f"max {_fmt(s.get('max_tracking_error_m'), ' m')}"
    )
    print(
        f"setpoint interval     p50 {_fmt(iv.get('p50'), ' ms', 1e3, 2)}, "
        f"p99 {_fmt(iv.get('p99'), ' ms', 1e3, 2)}, max {_fmt(iv.get('max'), ' ms', 1e3, 2)}; "
        f"overruns {s.get('overruns')}; replans {s.get('replans')}"
    )


def _client(args: argparse.Namespace, timeout_s: float | None = 10.0) -> Any:
    from mavtraj.daemon.client import ControlClient

    return ControlClient(Path(args.socket) if args.socket else None, timeout_s)


def _fail(cmd: str, exc: Exception) -> int:
    from mavtraj.daemon.client import ClientError, DaemonUnreachable

    if isinstance(exc, DaemonUnreachable):
        print(f"mavtraj {cmd}: {exc}", file=sys.stderr)
        return EXIT_NO_DAEMON
    if isinstance(exc, ClientError):
        where = f" ({exc.field})" if exc.field else ""
        print(f"mavtraj {cmd}: refused{where}: {exc.message} [{exc.code}]", file=sys.stderr)
        return EXIT_BAD_INPUT if exc.code in ("bad_request", "bad_json") else EXIT_REFUSED
    raise exc


def run_goto(args: argparse.Namespace) -> int:
    from mavtraj.daemon.client import ClientError, DaemonUnreachable

    if (args.goals is None) == (args.goals_flag is None):
        raise InvalidInputError("give the goals once: N,E,D[;N,E,D...] or --goals=N,E,D[;...]")
    goals: list[dict[str, Any]] = []
    for ned in parse_goals(args.goals if args.goals is not None else args.goals_flag):
        g: dict[str, Any] = {"ned": ned}
        for key, val in (
            ("max_speed_m_s", args.max_speed),
            ("duration_s", args.duration),
            ("time_weight", args.time_weight),
            ("hold_s", args.hold_s),
        ):
            if val is not None:
                if not math.isfinite(val):
                    raise InvalidInputError(f"--{key}: must be finite, got {val!r}")
                g[key] = val
        goals.append(g)
    try:
        with _client(args, None if args.wait else 10.0) as c:
            if args.wait:
                c.request("subscribe")
            r = c.request("goto", goals=goals, arm=bool(args.arm))
            plan_id = r["plan_id"]
            if not args.wait:
                if args.json:
                    _out_json(r)
                else:
                    print(f"plan {plan_id} accepted: {len(r['goals'])} goal(s)")
                return EXIT_OK
            for ev in c.events():
                if ev.get("plan_id") != plan_id:
                    continue
                if ev["event"] == "state" and not args.json:
                    print(f"mavtraj goto: {ev['state']} ({ev.get('reason')})", file=sys.stderr)
                if ev["event"] == "flight_ended":
                    summary = ev.get("summary") or {}
                    if args.json:
                        _out_json(summary)
                    else:
                        _print_summary(summary)
                    code = int(ev.get("exit_code", 6))
                    if code != 0:
                        print(
                            f"mavtraj goto: {ev.get('message') or ev.get('status')}",
                            file=sys.stderr,
                        )
                    return code
            return EXIT_NO_DAEMON  # pragma: no cover - events() ends only by raising
    except (ClientError, DaemonUnreachable) as exc:
        return _fail("goto", exc)


def _simple(cmd: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        from mavtraj.daemon.client import ClientError, DaemonUnreachable

        try:
            with _client(args) as c:
                r = c.request(cmd)
        except (ClientError, DaemonUnreachable) as exc:
            return _fail(cmd, exc)
        print(f"{cmd}: {r.get('accepted', 'ok')}")
        return EXIT_OK

    return run


def _print_status(s: dict[str, Any]) -> None:
    link = s.get("link") or {}
    pos = s.get("position_ned_m")
    print(f"state        {s.get('state')}")
    print(f"autopilot    {s.get('autopilot')}  mode {s.get('mode')}  armed {s.get('armed')}")
    where = ", ".join(f"{x:.2f}" for x in pos) if pos else "unknown"
    print(f"position     NED {where} m")
    if s.get("plan_id") is not None:
        print(
            f"plan         {s['plan_id']}, goal {s.get('goal_index')} of {len(s.get('goals', []))}"
        )
    print(
        f"link         heartbeat {_fmt(link.get('heartbeat_age_s'), ' s ago', digits=1)}, "
        f"telemetry {_fmt(link.get('telemetry_age_s'), ' s ago', digits=1)} "
        f"at {_fmt(link.get('telemetry_rate_hz'), ' Hz', digits=0)}"
    )
    if s.get("last_result"):
        lr = s["last_result"]
        print(
            f"last flight  plan {lr.get('plan_id')}: {lr.get('status')} "
            f"({lr.get('goals_done')}/{lr.get('goals_total')} goals)"
        )
    ctl = s.get("control") or {}
    if ctl:
        print(
            f"control      {ctl.get('clients')} client(s), {ctl.get('requests')} requests, "
            f"{ctl.get('errors')} errors, dropped {ctl.get('dropped_slow')} slow / "
            f"{ctl.get('dropped_oversize')} oversize"
        )
    for note in s.get("notes") or ():
        print(f"note         {note}")


def run_status(args: argparse.Namespace) -> int:
    from mavtraj.daemon.client import ClientError, DaemonUnreachable

    try:
        with _client(args, None if args.watch else 10.0) as c:
            s = c.request("status")
            if args.json:
                print(json.dumps(s, allow_nan=False) if args.watch else json.dumps(s, indent=2))
            else:
                _print_status(s)
            if not args.watch:
                return EXIT_OK
            c.request("subscribe")
            for ev in c.events():
                if args.json:
                    print(json.dumps(ev, allow_nan=False), flush=True)
                elif ev["event"] == "state":
                    print(f"state        {ev['state']} ({ev.get('reason')})", flush=True)
                elif ev["event"] == "progress":
                    d = ev.get("distance_to_goal_m")
                    print(
                        f"progress     plan {ev['plan_id']} goal {ev['goal_index']}: "
                        f"{_fmt(d, ' m', digits=2)} to go",
                        flush=True,
                    )
                elif ev["event"] == "flight_ended":
                    print(
                        f"flight ended plan {ev['plan_id']}: {ev['status']} "
                        f"({ev['goals_done']}/{ev['goals_total']})",
                        flush=True,
                    )
            return EXIT_OK  # pragma: no cover
    except (ClientError, DaemonUnreachable) as exc:
        return _fail("status", exc)


def run_daemon(args: argparse.Namespace) -> int:
    from mavtraj.daemon.engine_adapter import FlyAdapterEngine
    from mavtraj.daemon.service import Service
    from mavtraj.fly_cli import GIL_SWITCH_INTERVAL_S

    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)  # as `mavtraj fly`: a prompt setpoint thread
    try:
        svc = Service(
            Path(args.config),
            {
                "connect": args.connect,
                "autopilot": args.autopilot,
                "control_socket": args.control_socket,
                "log_format": args.log_format,
                "record_dir": args.record,
            },
            FlyAdapterEngine,
        )
        svc.install_signals()
        return svc.run()
    except OSError as exc:  # e.g. the record directory cannot be created
        if isinstance(exc, InvalidInputError):
            raise
        print(f"mavtraj daemon: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _socket_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--socket",
        metavar="PATH",
        help="the daemon's control socket (default: $MAVTRAJ_SOCKET or /run/mavtraj/control.sock)",
    )


def add_parser(subparsers: Any) -> None:
    d = subparsers.add_parser(
        "daemon",
        help="run the companion service: fly goals given over a local control socket",
        description="Connect to the autopilot, serve the control API (configs/daemon.toml "
        "documents every option; flags override the file). SIGTERM/SIGINT: hold and exit; "
        "SIGHUP: re-read the config.",
    )
    d.add_argument("--config", required=True, metavar="FILE.toml")
    d.add_argument("--connect", metavar="CONN", help="pymavlink connection string")
    d.add_argument("--autopilot", choices=("px4", "ardupilot"))
    d.add_argument("--control-socket", metavar="PATH")
    d.add_argument("--log-format", choices=("text", "json"))
    d.add_argument("--record", metavar="DIR", help="write a .tlog of the MAVLink traffic here")
    d.set_defaults(func=run_daemon)

    g = subparsers.add_parser(
        "goto",
        help="ask the daemon to fly to one goal or through waypoints (local NED)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    g.add_argument(
        "goals", metavar="N,E,D[;N,E,D...]", nargs="?", help="goals [m, local NED], in order"
    )
    g.add_argument(
        "--goals",
        dest="goals_flag",
        metavar="N,E,D[;N,E,D...]",
        help="the same, for a first goal with a negative north: --goals=-5,0,-3",
    )
    g.add_argument(
        "--arm", action="store_true", help="allow arming (the daemon's config must allow it too)"
    )
    g.add_argument(
        "--wait",
        action="store_true",
        help="wait for the flight's end; print the `mavtraj fly` summary",
    )
    g.add_argument("--json", action="store_true")
    g.add_argument("--max-speed", type=float, metavar="V", help="speed limit [m/s], every goal")
    g.add_argument("--duration", type=float, metavar="S", help="fixed flight time per goal [s]")
    g.add_argument("--time-weight", type=float, metavar="CI", help="C_I [N^2], every goal")
    g.add_argument("--hold-s", type=float, metavar="S", help="hold each goal this long [s]")
    _socket_flag(g)
    g.set_defaults(func=run_goto)

    for cmd, text in (
        ("hold", "stop the current flight; the autopilot holds position"),
        ("land", "stop the current flight and land"),
        ("cancel", "drop queued goals and stop the current flight"),
    ):
        p = subparsers.add_parser(cmd, help=text, description=text)
        _socket_flag(p)
        p.set_defaults(func=_simple(cmd))

    s = subparsers.add_parser("status", help="the daemon's state, plan, link health")
    s.add_argument("--json", action="store_true")
    s.add_argument("--watch", action="store_true", help="then stream events until Ctrl-C")
    _socket_flag(s)
    s.set_defaults(func=run_status)

"""``mavtraj mission download``: fetch the autopilot's stored mission and write it as a route.

Downloads the mission (MAVLink mission protocol, :mod:`mavtraj.link.mission`), prints its items
and converts the NAV_WAYPOINT items into a route in the autopilot's local NED frame
(:mod:`mavtraj.mission_route`); ``--route-out FILE.toml`` writes it in the format
``mavtraj plan --route`` reads. Nothing is commanded: the vehicle is not armed, no mode is
changed. Unsupported items are listed and the conversion refused (exit 3); the items are
still printed.

Exit codes (as ``mavtraj fly``): 0 done; 2 bad input; 3 the mission cannot be flown as a
route; 4 no autopilot / the download failed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from mavtraj.cli_paths import check_output_path
from mavtraj.errors import EngagementError, InvalidInputError, LinkError
from mavtraj.link.mission import MissionItem
from mavtraj.mission_route import (
    MissionRefusedError,
    MissionRoute,
    fetch_mission,
    mission_to_route,
    route_toml,
)

__all__ = ["add_parser", "run_download"]

EXIT_BAD_INPUT = 2
EXIT_REFUSED = 3
EXIT_LINK = 4
MAX_TIMEOUT_S = 3600.0


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _item_json(it: MissionItem) -> dict[str, Any]:
    return {
        "seq": it.seq,
        "command": it.command,
        "command_name": it.command_name,
        "frame": it.frame,
        "frame_name": it.frame_name,
        "current": it.current,
        "autocontinue": it.autocontinue,
        "params": [_num(p) for p in it.params],
        "x": _num(it.x),
        "y": _num(it.y),
        "z": _num(it.z),
    }


def _timeout(flag: str, v: float) -> float:
    if not (math.isfinite(v) and 0 < v <= MAX_TIMEOUT_S):
        raise InvalidInputError(f"{flag} must be finite, > 0 and <= {MAX_TIMEOUT_S:g} s, got {v!r}")
    return v


def run_download(args: argparse.Namespace) -> int:
    from mavtraj.link.base import AutopilotKind
    from mavtraj.link.mavlink_link import MavlinkLink, check_connection

    timeout = _timeout("--timeout", args.timeout)
    try:
        check_connection(args.connect)
    except InvalidInputError as exc:
        raise InvalidInputError(f"--connect: {exc}") from None
    if args.route_out is not None:
        check_output_path("--route-out", args.route_out, (".toml",))
    link = MavlinkLink(args.connect, AutopilotKind(args.autopilot), system_id=args.system_id)
    route: MissionRoute | None = None
    problems: list[dict[str, Any]] = []
    error: str | None = None
    start: tuple[float, float, float] | None = None
    try:
        link.connect()
        link.identify(timeout)
        items, origin, home = fetch_mission(
            link, timeout_s=timeout, anchors_timeout_s=min(timeout, 10.0)
        )
        try:
            route = mission_to_route(
                items, autopilot=args.autopilot, origin=origin, home=home, takeoff=args.takeoff
            )
        except MissionRefusedError as exc:
            problems = [
                {"seq": p.seq, "command": p.command, "reason": p.reason} for p in exc.problems
            ]
            error = str(exc)
        except InvalidInputError as exc:
            error = str(exc)
        if route is not None:
            if args.start == "vehicle":
                st = link.wait_ready(timeout)
                if st.position_ned_m is None:
                    raise LinkError("no local position from the autopilot (--start vehicle)")
                start = st.position_ned_m
            elif route.climb_from_start:
                raise InvalidInputError(
                    "the mission starts with a takeoff, which climbs from the vehicle's "
                    "position: use --start vehicle"
                )
            else:
                p0 = route.waypoints_ned_m[0]
                start = (float(p0[0]), float(p0[1]), float(p0[2]))
    finally:
        link.close()
    rows_json: list[dict[str, Any]] = []
    if route is not None and start is not None:
        try:
            rows, stops, holds = route.route_from(start)
        except InvalidInputError as exc:
            error, route = str(exc), None
        else:
            seqs = route.row_seqs(start)
            rows_json = [
                {
                    "mission_seq": seqs[i],
                    "position_ned_m": [float(v) for v in rows[i]],
                    "stop": i in stops,
                    "hold_s": holds.get(i),
                }
                for i in range(rows.shape[0])
            ]
            if args.route_out is not None:
                text = route_toml(route, start, name=args.name)
                Path(args.route_out).write_text(text, encoding="utf-8")
    out = {
        "autopilot": args.autopilot,
        "items": [_item_json(it) for it in items],
        "route": None
        if route is None
        else {
            "frame": "ned",
            "origin_source": route.origin_source,
            "origin": None
            if route.origin is None
            else {
                "lat_deg": route.origin.lat_deg,
                "lon_deg": route.origin.lon_deg,
                "alt_m": route.origin.alt_m,
            },
            "waypoints": rows_json,
            "notes": list(route.notes),
            "file": args.route_out,
        },
        "refused": problems,
        "error": error,
    }
    if args.json:
        print(json.dumps(out, indent=2, allow_nan=False))
    else:
        _print_text(out)
    if error is not None:
        print(f"mavtraj mission: {error}", file=sys.stderr)
        return EXIT_REFUSED
    return 0


def _fmt(v: float | None, spec: str) -> str:
    return "nan" if v is None else format(v, spec)


def _print_text(out: dict[str, Any]) -> None:
    items = out["items"]
    print(f"mission: {len(items)} items ({out['autopilot']})")
    for it in items:
        p = " ".join(_fmt(v, "g") for v in it["params"])
        print(
            f"{it['seq']:4d} {it['command_name']:<34} {it['frame_name']:<32} "
            f"{_fmt(it['x'], '.7f'):>12} {_fmt(it['y'], '.7f'):>12} {_fmt(it['z'], '.2f'):>8}"
            f"  params {p}"
        )
    route = out["route"]
    if route is None:
        return
    print(f"route (local NED [m] about {route['origin_source']}):")
    for i, w in enumerate(route["waypoints"]):
        n, e, d = w["position_ned_m"]
        tag = "start" if w["mission_seq"] is None else f"item {w['mission_seq']}"
        extra = (" stop" if w["stop"] else "") + (f" hold {w['hold_s']:g} s" if w["hold_s"] else "")
        print(f"{i:4d} {tag:<10} {n:10.3f} {e:10.3f} {d:10.3f}{extra}")
    for note in route["notes"]:
        print(f"note: {note}")
    if route["file"]:
        print(f"route file: {route['file']} (mavtraj plan --route {route['file']})")


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "mission",
        help="the autopilot's stored mission: download it, write it as a route file",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="mission_command", required=True)
    d = sub.add_parser("download", help="download the mission and convert it to a route")
    d.add_argument("--connect", required=True, metavar="CONN",
                   help="pymavlink connection string, e.g. udpout:127.0.0.1:14540, "
                   "tcp:127.0.0.1:5760")  # fmt: skip
    d.add_argument("--autopilot", required=True, choices=("px4", "ardupilot"))
    d.add_argument("--system-id", type=int, help="autopilot system id (default: first heard)")
    d.add_argument("--timeout", type=float, default=20.0,
                   help="bound on identifying, the download and the position wait [s]")  # fmt: skip
    d.add_argument("--start", choices=("vehicle", "first"), default="vehicle",
                   help="route start: the vehicle's current local position (default) or the "
                   "mission's first waypoint")  # fmt: skip
    d.add_argument("--takeoff", choices=("climb", "refuse"), default="climb",
                   help="a leading NAV_TAKEOFF: a climb above the start (default) or "
                   "refused")  # fmt: skip
    d.add_argument("--name", default="mission", help="route name in the file")
    d.add_argument("--route-out", metavar="FILE.toml",
                   help="write the route for `mavtraj plan --route`")  # fmt: skip
    d.add_argument("--json", action="store_true", help="print strict JSON")
    d.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        return run_download(args)
    except LinkError as exc:
        print(f"mavtraj mission: {exc}", file=sys.stderr)
        return EXIT_LINK
    except EngagementError as exc:  # wrong --autopilot
        print(f"mavtraj mission: {exc}", file=sys.stderr)
        return EXIT_REFUSED

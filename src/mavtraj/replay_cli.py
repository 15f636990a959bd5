"""``mavtraj replay``: what mavtraj would have done over recorded telemetry.

Exit codes: 0 done (warnings may be printed), 1 a fleet run where some logs failed or a
``--write-profile`` that could not be written, 2 unreadable input or bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from mavtraj.config import load_vehicle
from mavtraj.errors import InvalidInputError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a recorded log (tlog, ULog, DataFlash, CSV) or a folder of logs",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("log", metavar="LOG|DIR|GLOB", help="a log file, a folder of logs or a glob")
    p.add_argument(
        "--vehicle",
        metavar="FILE.toml",
        help="vehicle profile for the analyses (default: configs/vehicles/dji_phantom4pro.toml)",
    )
    p.add_argument(
        "--segment",
        metavar="MODE|START:END",
        help="analyse only segments of this mode, or only the time window START:END [s, log clock]",
    )
    p.add_argument("--list-segments", action="store_true", help="list segments, no analyses")
    p.add_argument("--json", action="store_true", help="print strict JSON instead of a summary")
    p.add_argument("--report", metavar="FILE.json", help="also write the JSON to a file")
    p.add_argument("--plot", metavar="FILE.png", help="path, speed and tracking error plot")
    p.add_argument(
        "--write-profile",
        metavar="FILE.toml",
        help="write the vehicle profile with the identified drag kd",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="fleet mode: replay logs on N processes",
    )
    p.add_argument(
        "--dask", metavar="ADDRESS", help="fleet mode on a Dask cluster (needs the 'fleet' extra)"
    )
    p.add_argument(
        "--table",
        metavar="FILE.csv",
        default="replay_fleet.csv",
        help="fleet mode: the per-log, per-segment table (default %(default)s)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _options(args: argparse.Namespace) -> Any:
    from mavtraj.replay.engine import ReplayOptions

    mode: str | None = None
    window: tuple[float, float] | None = None
    if args.segment:
        text = args.segment.strip()
        if ":" in text:
            a, _, b = text.partition(":")
            try:
                lo = float(a) if a.strip() else float("-inf")
                hi = float(b) if b.strip() else float("inf")
            except ValueError:
                raise InvalidInputError(
                    f"--segment START:END needs numbers [s], got {text!r}"
                ) from None
            if not lo < hi:
                raise InvalidInputError(f"--segment START:END needs START < END, got {text!r}")
            window = (lo, hi)
        else:
            mode = text
    profile = load_vehicle(args.vehicle) if args.vehicle else None
    return ReplayOptions(profile=profile, mode=mode, window_s=window, list_only=args.list_segments)


def _progress_bar(enabled: bool, total: int, unit: str) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, unit_scale=True, file=sys.stderr, leave=False)


def run(args: argparse.Namespace) -> int:
    from mavtraj.replay.fleet import expand_inputs

    opts = _options(args)
    spec = args.log
    fleet = (
        args.workers is not None
        or args.dask is not None
        or Path(spec).is_dir()
        or any(c in spec for c in "*?[")
    )
    show = not args.no_progress and sys.stderr.isatty()
    if fleet:
        for flag, value in (("--plot", args.plot), ("--write-profile", args.write_profile)):
            if value:
                raise InvalidInputError(
                    f"{flag} applies to one log, not to a fleet run over {spec!r}"
                )
        return _run_fleet(args, opts, expand_inputs(spec), show)
    return _run_one(args, opts, Path(spec), show)


def _run_one(args: argparse.Namespace, opts: Any, path: Path, show: bool) -> int:
    from mavtraj.replay.engine import replay_file
    from mavtraj.replay.output import plot_replay, summary_text, to_json, write_profile

    size = path.stat().st_size if path.is_file() else 0
    bar = _progress_bar(show and size > 2_000_000, size, "B")

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.update(done - bar.n)

    try:
        res = replay_file(path, opts, progress)
    finally:
        if bar is not None:
            bar.close()
    text = to_json(res)
    if args.report:
        try:
            Path(args.report).write_text(text + "\n", encoding="utf-8")
        except OSError as exc:
            raise InvalidInputError(f"cannot write {args.report!r}: {exc.strerror}") from None
    if args.plot:
        plot_replay(res, args.plot)
    rc = 0
    if args.write_profile:
        write_profile(res, opts.vehicle_profile(), args.write_profile)
    print(text if args.json else summary_text(res))
    return rc


def _run_fleet(args: argparse.Namespace, opts: Any, files: list[Path], show: bool) -> int:
    from mavtraj.replay.fleet import aggregate, replay_fleet, write_table

    bar = _progress_bar(show, len(files), "log")

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.update(done - bar.n)

    try:
        rows = replay_fleet(
            files,
            opts,
            workers=1 if args.workers is None else args.workers,
            dask_address=args.dask,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()
    write_table(rows, args.table)
    agg = aggregate(rows)
    agg["table"] = str(args.table)
    if args.report:
        try:
            Path(args.report).write_text(json.dumps(agg, indent=2, allow_nan=False) + "\n")
        except OSError as exc:
            raise InvalidInputError(f"cannot write {args.report!r}: {exc.strerror}") from None
    if args.json:
        print(json.dumps(agg, indent=2, allow_nan=False))
    else:
        print(
            f"{agg['logs']} logs, {agg['failed']} failed, {agg['segments']} segments, "
            f"{agg['flight_time_s']:.1f} s of flight; table: {args.table}"
        )
        for f in agg["failed_files"]:
            err = next(r["error"] for r in rows if r["file"] == f and r["error"])
            print(f"  failed: {f}: {err}")
        for mode, m in agg["modes"].items():
            p95 = m["median_tracking_p95_m"]
            print(
                f"  {mode:<16} {m['segments']:>4} segments {m['duration_s']:>9.1f} s"
                f"  median tracking p95 {'-' if p95 is None else format(p95, '.3f')} m"
            )
    return 1 if agg["failed"] else 0

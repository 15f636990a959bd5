"""Replay benchmark: speed against real time, peak memory at two log lengths, fleet throughput.

    python benchmarks/bench_replay.py            # full (~1-2 min)
    python benchmarks/bench_replay.py --quick    # 3 repetitions, short synthetic logs
    python benchmarks/bench_replay.py --out benchmarks/replay_last_run.md

* Speed: ``replay_file`` on each shared log (../shared/data), whole analysis included, the
  process pinned to one CPU; median of the repetitions; "x real time" = the log's duration
  over the wall time. Target (issue 10): >= 200x on the 23-minute ArduCopter tlog and on each
  ULog.
* Memory: peak RSS (``ru_maxrss``) and the Python heap's peak (``tracemalloc``) of a fresh
  process replaying (a) the first half and the whole of a real log and (b) a synthetic
  mavtraj-like tlog (50 Hz LOCAL_POSITION_NED, ATTITUDE and SET_POSITION_TARGET_LOCAL_NED,
  1 Hz HEARTBEAT) of 10 and 40 minutes. Flat = the same peak at both lengths.
* Fleet: logs per second over a folder of 12 logs with ``--workers 1`` and ``--workers 2``.

Numbers on a shared machine are noisy: the script reports, it does not assert.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
SPEED_LOGS = [
    ("ArduCopter real flight tlog (23 min)", "logs/dronekit_arducopter_real_flight.tlog", True),
    ("PX4 SIH ULog (51 s, 11.6 MB)", "logs/px4_sih_offboard.ulg", True),
    (
        "PX4 SITL ULog (pyulog sample)",
        "logs/pyulog_px4_sitl_takeoff_rtl_sample_px4_events.ulg",
        True,
    ),
    ("ArduCopter SITL DataFlash", "logs/arducopter_sitl_guided.BIN", False),
    (
        "ArduCopter SITL tlog (conformance)",
        "conformance/arducopter_sitl_guided_experiments.tlog",
        False,
    ),
    ("PX4 SIH tlog (conformance)", "conformance/px4_sih_offboard_experiments.tlog", False),
    ("QuadPlane SITL tlog", "logs/uavlogviewer_quadplane_sitl_guided_vtol.tlog", False),
]

_CHILD = r"""
import json, resource, sys, time, tracemalloc
from mavtraj.replay import replay_file
tracemalloc.start()
t0 = time.perf_counter()
r = replay_file(sys.argv[1])
wall = time.perf_counter() - t0
_, peak = tracemalloc.get_traced_memory()
print(json.dumps({"rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "heap_peak_b": peak, "samples": r["state_samples"],
                  "duration_s": r["duration_s"], "wall_s": wall}))
"""


def _pin() -> None:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def speed(reps: int) -> list[dict[str, object]]:
    from mavtraj.replay import replay_file

    out = []
    for label, rel, target in SPEED_LOGS:
        p = SHARED / rel
        if not p.is_file():
            continue
        replay_file(p)  # warm caches and imports
        walls = []
        res = None
        for _ in range(reps):
            t0 = time.perf_counter()
            res = replay_file(p)
            walls.append(time.perf_counter() - t0)
        assert res is not None
        wall = statistics.median(walls)
        out.append(
            {
                "log": label,
                "bytes": p.stat().st_size,
                "duration_s": res["recording_span_s"],
                "state_samples": res["state_samples"],
                "wall_s": wall,
                "x_real_time": res["recording_span_s"] / wall,
                "x_state_span": res["duration_s"] / wall,
                "target": ">= 200x" if target else "-",
            }
        )
    return out


def synth_tlog(path: Path, minutes: float) -> None:
    """A mavtraj-like recording: both directions, 50 Hz telemetry and setpoints."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mavlink

    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    cc = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    t_unix = 1.7e9
    with open(path, "wb") as f:

        def put(msg: object, mav: object, t: float) -> None:
            f.write(struct.pack(">Q", int((t_unix + t) * 1e6)) + msg.pack(mav))  # type: ignore[attr-defined]

        n = int(minutes * 60 * 50)
        for k in range(n):
            t = k * 0.02
            ms = int(t * 1000) + 5000
            x, y = 20 * math.sin(0.05 * t), 15 * math.sin(0.07 * t)
            vx, vy = math.cos(0.05 * t), 1.05 * math.cos(0.07 * t)
            if k % 50 == 0:
                put(mavlink.MAVLink_heartbeat_message(2, 12, 129, 6 << 16, 4, 3), ap, t)
            put(mavlink.MAVLink_local_position_ned_message(ms, x, y, -5, vx, vy, 0), ap, t)
            put(mavlink.MAVLink_attitude_message(ms, 0.05 * vy, -0.05 * vx, 0, 0, 0, 0), ap, t)
            put(
                mavlink.MAVLink_set_position_target_local_ned_message(
                    ms, 1, 1, 1, 3072, x + 0.1, y, -5, vx, vy, 0, 0, 0, 0, 0, 0
                ),
                cc,
                t + 0.001,
            )


def memory(tmp: Path, quick: bool) -> list[dict[str, object]]:
    cases: list[tuple[str, Path]] = []
    real = SHARED / "logs/px4_sih_offboard.ulg"
    if real.is_file():
        half = tmp / "px4_half.ulg"
        data = real.read_bytes()
        half.write_bytes(data[: len(data) // 2])
        cases += [("PX4 SIH ULog, first half", half), ("PX4 SIH ULog, whole", real)]
    real = SHARED / "logs/dronekit_arducopter_real_flight.tlog"
    if real.is_file():
        half = tmp / "copter_half.tlog"
        data = real.read_bytes()
        half.write_bytes(data[: len(data) // 2])
        cases += [("ArduCopter tlog, first half", half), ("ArduCopter tlog, whole", real)]
    short, long_ = (2.0, 8.0) if quick else (10.0, 40.0)
    for minutes in (short, long_):
        p = tmp / f"synth_{minutes:g}min.tlog"
        synth_tlog(p, minutes)
        cases.append((f"synthetic 50 Hz tlog, {minutes:g} min", p))
    out = []
    env = dict(os.environ, PYTHONPATH=f"{ROOT / 'src'}:{ROOT}")
    for label, p in cases:
        r = subprocess.run(
            [sys.executable, "-c", _CHILD, str(p)], capture_output=True, text=True, env=env
        )
        if r.returncode != 0:
            out.append({"log": label, "error": r.stderr.strip().splitlines()[-1]})
            continue
        d = json.loads(r.stdout)
        out.append(
            {
                "log": label,
                "bytes": p.stat().st_size,
                "duration_s": d["duration_s"],
                "state_samples": d["samples"],
                "peak_rss_mb": d["rss_kb"] / 1024,
                "heap_peak_mb": d["heap_peak_b"] / 2**20,
            }
        )
    return out


def fleet(tmp: Path) -> list[dict[str, object]]:
    from mavtraj.replay import ReplayOptions
    from mavtraj.replay.fleet import expand_inputs, replay_fleet

    d = tmp / "fleet"
    d.mkdir()
    srcs = [SHARED / rel for _, rel, _ in SPEED_LOGS if (SHARED / rel).is_file()]
    for i in range(12):
        src = srcs[i % len(srcs)]
        os.symlink(src, d / f"{i:02d}_{src.name}")
    files = expand_inputs(str(d))
    out = []
    for workers in (1, 2):
        t0 = time.perf_counter()
        rows = replay_fleet(files, ReplayOptions(), workers=workers)
        wall = time.perf_counter() - t0
        out.append(
            {
                "workers": workers,
                "logs": len(files),
                "rows": len(rows),
                "wall_s": wall,
                "logs_per_s": len(files) / wall,
            }
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", help="also write the markdown tables here")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_replay_"))
    try:
        fl = fleet(tmp)  # before pinning: the pool needs both CPUs
        _pin()
        sp = speed(3 if args.quick else 7)
        mem = memory(tmp, args.quick)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    lines = [
        f"Python {sys.version.split()[0]}, {os.cpu_count()} CPUs visible, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        "",
        "| log | size | recording | state samples | wall (median) | x real time "
        "(recording / state span) | target |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in sp:
        lines.append(
            f"| {r['log']} | {r['bytes'] / 1e6:.1f} MB | {r['duration_s']:.1f} s | "
            f"{r['state_samples']} | {r['wall_s'] * 1e3:.0f} ms | {r['x_real_time']:.0f}x / "
            f"{r['x_state_span']:.0f}x | "
            f"{r['target']} |"
        )
    lines += [
        "",
        "| log (fresh process) | size | duration | state samples | peak RSS | Python heap peak |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in mem:
        if "error" in r:
            lines.append(f"| {r['log']} | error: {r['error']} | | | | |")
            continue
        lines.append(
            f"| {r['log']} | {r['bytes'] / 1e6:.1f} MB | {r['duration_s']:.0f} s | "
            f"{r['state_samples']} | {r['peak_rss_mb']:.1f} MB | {r['heap_peak_mb']:.2f} MB |"
        )
    lines += ["", "| workers | logs | wall | logs/s |", "|---:|---:|---:|---:|"]
    for r in fl:
        lines.append(
            f"| {r['workers']} | {r['logs']} | {r['wall_s']:.2f} s | {r['logs_per_s']:.2f} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()

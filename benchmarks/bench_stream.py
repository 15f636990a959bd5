"""Setpoint timing benchmark: the real streamer sending real SET_POSITION_TARGET_LOCAL_NED
datagrams over loopback UDP, on the wall clock, sampling a real solver trajectory.

Reports send-interval p50/p99/max, overruns and CPU per setpoint at each rate.
Goal (issue 3): p99 within 1 ms of the period; < 2 % of one core at 50 Hz.

    python benchmarks/bench_stream.py                 # 60 s at 50 Hz and 60 s at 100 Hz
    python benchmarks/bench_stream.py --seconds 5     # quick check
    python benchmarks/bench_stream.py --json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from mavtraj.clock import WallClock
from mavtraj.setpoints import Setpoint, TrajectorySource, YawMode, YawPolicy, type_mask
from mavtraj.solver import BoundaryState, Vehicle, solve
from mavtraj.stream import Streamer


class UdpSink:
    """Encodes and sends each setpoint exactly as the pymavlink link does."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.addr = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self.t0 = time.monotonic()

    def send_setpoint(self, sp: Setpoint) -> None:
        p = sp.position_ned_m or (0.0, 0.0, 0.0)
        v = sp.velocity_ned_m_s or (0.0, 0.0, 0.0)
        a = sp.acceleration_ned_m_s2 or (0.0, 0.0, 0.0)
        msg = self.mav.set_position_target_local_ned_encode(
            int((time.monotonic() - self.t0) * 1000), 1, 1, mavlink.MAV_FRAME_LOCAL_NED,
            type_mask(sp), *p, *v, *a, sp.yaw_rad or 0.0, 0.0,
        )  # fmt: skip
        self.sock.sendto(msg.pack(self.mav), self.addr)


def _drain(sock: socket.socket, stop: threading.Event) -> None:
    sock.settimeout(0.1)
    while not stop.is_set():
        with contextlib.suppress(TimeoutError):
            sock.recv(4096)


def bench(rate_hz: float, seconds: float) -> dict[str, float]:
    veh = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, 9.81))
    sol = solve(BoundaryState((0, 0, -2), (0, 0, 0)), BoundaryState((10, 2, -5), (0, 2, 0)), veh,
                duration_s=max(seconds, 1.0))  # fmt: skip
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    stop = threading.Event()
    th = threading.Thread(target=_drain, args=(rx, stop), daemon=True)
    th.start()
    clock = WallClock()
    src = TrajectorySource(sol.trajectory, clock.now(), YawPolicy(YawMode.TRAVEL, 0.0))
    st = Streamer(UdpSink(rx.getsockname()[1]), src, clock, rate_hz)
    cpu0, wall0 = time.thread_time(), time.perf_counter()
    st.run_for(seconds)  # in this thread, so thread_time() is the streamer's own CPU
    cpu, wall = time.thread_time() - cpu0, time.perf_counter() - wall0
    stop.set()
    th.join()
    rx.close()
    s = st.stats()
    period = 1.0 / rate_hz
    return {
        "rate_hz": rate_hz,
        "seconds": round(wall, 3),
        "setpoints": s.count,
        "interval_p50_ms": round(s.p50_s * 1e3, 3),
        "interval_p99_ms": round(s.p99_s * 1e3, 3),
        "interval_max_ms": round(s.max_s * 1e3, 3),
        "p99_minus_period_ms": round((s.p99_s - period) * 1e3, 3),
        "overruns": s.overruns,
        "cpu_per_setpoint_us": round(cpu / max(s.count, 1) * 1e6, 1),
        "cpu_percent_of_core": round(100.0 * cpu / wall, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="run length per rate (default 60)")
    ap.add_argument("--rates", default="50,100", help="comma-separated rates [Hz]")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    results = [bench(float(r), args.seconds) for r in args.rates.split(",")]
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for r in results:
            print(
                f"{r['rate_hz']:5.0f} Hz over {r['seconds']:.0f} s: interval p50 "
                f"{r['interval_p50_ms']:.3f} ms, p99 {r['interval_p99_ms']:.3f} ms "
                f"(period + {r['p99_minus_period_ms']:.3f} ms), max {r['interval_max_ms']:.3f} ms, "
                f"overruns {r['overruns']}, CPU {r['cpu_per_setpoint_us']:.0f} us/setpoint "
                f"= {r['cpu_percent_of_core']:.2f} % of a core"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Tracking numbers of representative flights on the mocks (not a test: prints a table).

python benchmarks/bench_stream_flights.py            # PX4, ArduPilot at 4x; MAVSDK real time
python benchmarks/bench_stream_flights.py --json
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from typing import Any

from mavtraj.fly import FlyOptions, fly
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import MavlinkLink
from mavtraj.solver import Vehicle
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock

CASE1 = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, 9.81))
GOAL = ((10.0, 2.0, -5.0), (0.0, 2.0, 0.0))


def _flights() -> list[tuple[str, str, float, bool, dict[str, Any]]]:
    # (name, autopilot/backend, speedup, airborne start, FlyOptions overrides)
    return [
        ("px4 ground, free time", "px4", 4.0, False, {}),
        ("px4 ground, tilt<=30", "px4", 4.0, False, {"max_tilt_deg": 30.0}),
        ("px4 hover, v<=4", "px4", 4.0, True, {"max_speed_m_s": 4.0}),
        ("px4 hover, 5 s fixed", "px4", 4.0, True, {"duration_s": 5.0}),
        ("px4 hover, 100 Hz, tilt<=30", "px4", 4.0, True, {"max_tilt_deg": 30.0, "rate_hz": 100.0}),
        ("px4 real time, tilt<=30", "px4", 1.0, True, {"max_tilt_deg": 30.0}),
        ("ardupilot ground, tilt<=30", "ardupilot", 4.0, False, {"max_tilt_deg": 30.0}),
        ("ardupilot hover, v<=4", "ardupilot", 4.0, True, {"max_speed_m_s": 4.0}),
        ("mavsdk px4 ground, tilt<=30", "mavsdk", 1.0, False, {"max_tilt_deg": 30.0}),
    ]


def run_one(kind: str, speedup: float, airborne: bool, over: dict[str, Any]) -> dict[str, Any]:
    start = (0.0, 0.0, -3.0) if airborne else (0.0, 0.0, 0.0)
    opts = MockOptions(speedup=speedup, start_airborne=airborne, start_position_ned_m=start)
    mock: Any = ArduPilotMock(options=opts) if kind == "ardupilot" else Px4Mock(options=opts)
    with mock:
        link: Any
        if kind == "mavsdk":
            from mavtraj.link.mavsdk_link import MavsdkLink

            link = MavsdkLink(f"udpout:127.0.0.1:{mock.port}")
        elif kind == "ardupilot":
            link = MavlinkLink(f"tcp:127.0.0.1:{mock.port}", AutopilotKind.ARDUPILOT)
        else:
            link = MavlinkLink(f"udpout:127.0.0.1:{mock.port}", AutopilotKind.PX4)
        t0 = time.perf_counter()
        try:
            r = fly(link, FlyOptions(GOAL[0], GOAL[1], vehicle=CASE1, arm=True, **over))
        finally:
            link.close()
        out = dict(r.summary)
        out["wall_s"] = round(time.perf_counter() - t0, 2)
        return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    rows = []
    for name, kind, speedup, airborne, over in _flights():
        s = run_one(kind, speedup, airborne, over)
        rows.append({"flight": name, **s})
        if not args.json:
            iv = s["setpoint_interval_s"]
            rate = over.get("rate_hz", 50.0)
            print(
                f"{name:30s} {s['status']:6s} T {s['planned_duration_s']:5.2f} s  "
                f"final {s['final_position_error_m']:.3f} m "
                f"{s['final_velocity_error_m_s']:.3f} m/s  "
                f"rms {s['rms_tracking_error_m']:.3f} max {s['max_tracking_error_m']:.3f} m  "
                f"p99 {iv['p99'] * rate:.3f}xT  overruns {s['overruns']}"
            )
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A 10-waypoint `goto` through a real `mavtraj daemon` process on each mock (real loopback
MAVLink), timed on the mock's clock: total sim time, the gap between one goal's hand-over and
the next goal's flying (the temporary fly() adapter re-engages for every goal), the position
error at each hand-over and the final error. The extracted engine (issue 9, item 1) should
bring the gap to ~0 (one engagement, goals flown back to back).

    python benchmarks/bench_daemon_waypoints.py            # both mocks, 2x speedup
    python benchmarks/bench_daemon_waypoints.py --json
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mavtraj.daemon.client import ControlClient
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock
from tests.integration.daemon_support import PROFILE, daemon, write_config

FLIGHT = f'vehicle = "{PROFILE}"\nallow_arm = true\nmax_tilt_deg = 30.0\n'
WAYPOINTS = [
    [4.0 * math.cos(k * math.pi / 5), 4.0 * math.sin(k * math.pi / 5), -3.0 - 0.2 * k]
    for k in range(10)
]


def run(kind: str, speedup: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as tmp:
        d = Path(tmp)
        sock = d / "c.sock"
        mock_cls = Px4Mock if kind == "px4" else ArduPilotMock
        with mock_cls(options=MockOptions(vehicle_toml=str(PROFILE), speedup=speedup)) as mock:
            conn = (
                f"udpout:127.0.0.1:{mock.port}" if kind == "px4" else f"tcp:127.0.0.1:{mock.port}"
            )
            cfg = write_config(d / "d.toml", sock, conn, kind, flight=FLIGHT)
            with daemon(cfg, sock) as proc, ControlClient(sock, timeout_s=None) as c:
                proc.wait_state(sock, "idle")
                c.request("subscribe")
                t0 = mock.sim_time_s()
                goals = [{"ned": w, "hold_s": 0.5} for w in WAYPOINTS]
                plan = c.request("goto", arm=True, goals=goals)["plan_id"]
                flying: list[float] = []
                handovers: list[float] = []
                errors: list[float] = []
                for ev in c.events():
                    if ev.get("plan_id") != plan:
                        continue
                    if ev["event"] == "state" and ev["state"] == "flying":
                        flying.append(mock.sim_time_s())
                    if ev["event"] == "state" and ev["state"] == "handing_over":
                        handovers.append(mock.sim_time_s())
                        errors.append(
                            math.dist(mock.truth().position_ned_m, WAYPOINTS[len(errors)])
                        )
                    if ev["event"] == "flight_ended":
                        end = ev
                        break
                total = mock.sim_time_s() - t0
    gaps = [f - h for h, f in zip(handovers[:-1], flying[1:], strict=False)]
    return {
        "autopilot": kind,
        "status": end["status"],
        "goals_done": end["goals_done"],
        "total_sim_s": total,
        "reengage_gap_sim_s": {"median": statistics.median(gaps), "max": max(gaps)},
        "max_handover_error_m": max(errors),
        "final_position_error_m": end["summary"]["final_position_error_m"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speedup", type=float, default=2.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = [run(kind, args.speedup) for kind in ("px4", "ardupilot")]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for r in rows:
        g = r["reengage_gap_sim_s"]
        print(
            f"{r['autopilot']:9s} {r['status']} {r['goals_done']}/10 goals, "
            f"{r['total_sim_s']:.1f} s sim; re-engage gap median {g['median']:.2f} s, "
            f"max {g['max']:.2f} s; hand-over error max {r['max_handover_error_m']:.3f} m; "
            f"final {r['final_position_error_m']:.3f} m"
        )


if __name__ == "__main__":
    main()

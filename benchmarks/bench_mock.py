"""Benchmarks of sitl_mocks (not a test: numbers depend on the machine).

1. CPU of the PX4 mock's sim thread at real time, default telemetry (LOCAL_POSITION_NED
   at 50 Hz, ~150 messages/s in all), with a pymavlink client streaming setpoints at
   50 Hz and draining telemetry. Measured with the thread's own CPU clock, so the
   client's cost is not counted.
2. Maximum speedup: sim seconds per wall second with nothing slowing the loop
   (threaded mock at ``speedup=1000``, same telemetry and client).
3. The same two while flying (``start_airborne``: hovering at 5 m, so the autopilot's
   position controller runs every physics step), and the CPU of one physics step of an
   airborne mock (its position controller + dynamics), timed on the caller's thread.

    PYTHONPATH=. python benchmarks/bench_mock.py [--seconds 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from typing import Any

from pymavlink import mavutil

from sitl_mocks import ArduPilotMock, MockAutopilot, MockOptions, Px4Mock

M = mavutil.mavlink
POS_VEL_ACC_MASK = (
    M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


def _thread_cpu_s(thread: threading.Thread) -> float:
    assert thread.ident is not None
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


def _client_for(mock: MockAutopilot) -> Any:
    kind = mock.link_description.split(":", 1)[0]
    url = f"udpout:127.0.0.1:{mock.port}" if kind == "udpin" else f"tcp:127.0.0.1:{mock.port}"
    return mavutil.mavlink_connection(url, source_system=245, source_component=191)


def run(
    mock_cls: type[MockAutopilot], speedup: float, seconds: float, airborne: bool = False
) -> dict[str, float]:
    opts = MockOptions(
        speedup=speedup, start_airborne=airborne, start_position_ned_m=(0.0, 0.0, -5.0)
    )
    mock = mock_cls(options=opts).start()
    client = _client_for(mock)
    try:
        assert mock._thread is not None
        client.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        time.sleep(0.5)
        received = 0
        cpu0, wall0, sim0 = _thread_cpu_s(mock._thread), time.perf_counter(), mock.sim_time_s()
        next_sp = wall0
        while (now := time.perf_counter()) - wall0 < seconds:
            if now >= next_sp:
                client.mav.set_position_target_local_ned_send(
                    0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_VEL_ACC_MASK,
                    0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0,
                )  # fmt: skip
                next_sp += 0.02
            while client.recv_match(blocking=False) is not None:
                received += 1
            time.sleep(0.002)
        cpu = _thread_cpu_s(mock._thread) - cpu0
        wall = time.perf_counter() - wall0
        sim = mock.sim_time_s() - sim0
        stats = mock.stats()
    finally:
        client.close()
        mock.stop()
    return {
        "speedup_requested": speedup,
        "wall_s": wall,
        "sim_s": sim,
        "achieved_speedup": sim / wall,
        "cpu_percent_of_one_core": 100.0 * cpu / wall,
        "cpu_ms_per_sim_s": 1000.0 * cpu / sim,
        "messages_sent_per_sim_s": stats.get("tx_msgs", 0) / mock.sim_time_s(),
        "messages_received_by_client": float(received),
    }


def physics_step_us(mock_cls: type[MockAutopilot], steps: int = 20000) -> float:
    """Median-of-5 CPU time [us] of one physics step of an airborne mock (no socket)."""
    opts = MockOptions(start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    mock = mock_cls(options=opts)
    target = mock._control_target()
    runs = []
    for _ in range(5):
        t0 = time.thread_time()
        for _ in range(steps):
            mock.sim.step(mock.PHYSICS_DT_S, target, 1.0)
        runs.append((time.thread_time() - t0) / steps * 1e6)
    return sorted(runs)[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {
        "px4_realtime": run(Px4Mock, 1.0, args.seconds),
        "px4_max_speedup": run(Px4Mock, 1000.0, args.seconds / 2),
        "ardupilot_realtime": run(ArduPilotMock, 1.0, args.seconds / 2),
        "ardupilot_max_speedup": run(ArduPilotMock, 1000.0, args.seconds / 2),
        "px4_airborne_realtime": run(Px4Mock, 1.0, args.seconds / 2, airborne=True),
        "px4_airborne_max_speedup": run(Px4Mock, 1000.0, args.seconds / 2, airborne=True),
        "ardupilot_airborne_realtime": run(ArduPilotMock, 1.0, args.seconds / 2, airborne=True),
        "ardupilot_airborne_max_speedup": run(
            ArduPilotMock, 1000.0, args.seconds / 2, airborne=True
        ),
    }
    steps = {
        "px4_physics_step_us": physics_step_us(Px4Mock),
        "ardupilot_physics_step_us": physics_step_us(ArduPilotMock),
    }
    if args.json:
        print(json.dumps({**results, **steps}, indent=2))
        return
    for name, r in results.items():
        print(
            f"{name:24s} speedup {r['achieved_speedup']:7.1f}x  "
            f"CPU {r['cpu_percent_of_one_core']:5.1f} % of one core  "
            f"({r['cpu_ms_per_sim_s']:.1f} ms CPU per sim s, "
            f"{r['messages_sent_per_sim_s']:.0f} msgs/sim s)"
        )
    for name, us in steps.items():
        print(f"{name:30s} {us:6.1f} us CPU (200 steps per sim s)")


if __name__ == "__main__":
    main()

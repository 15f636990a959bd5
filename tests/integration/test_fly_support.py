"""Shared helpers for the flight integration tests (real loopback sockets to sitl_mocks)."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

from mavtraj.config import load_vehicle
from mavtraj.fly import FlightResult, FlyOptions, fly
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import MavlinkLink
from mavtraj.solver import Vehicle

SPEEDUP = 2.0  # mock sim time runs this much faster; the stream follows the autopilot clock

# The paper's Case 1 small rotorcraft (DJI Phantom 4 Pro), NED gravity.
CASE1_NED = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, 9.81))

# The shipped profile every flight test flies with (as a user does: its [vehicle] and [limits]),
# with the default flags: the autopilot's envelope read at engage, --lead auto, arrival 0.5 m /
# 0.5 m/s / 0.5 s / 10 s.
PROFILE_PATH = Path(__file__).resolve().parents[2] / "configs" / "vehicles" / "dji_phantom4pro.toml"
PROFILE = load_vehicle(PROFILE_PATH)

# Bounds (positions; setpoint timing is measured in benchmarks/, not asserted here: a loaded
# machine must not fail a flight test). Issue 8: arrive (``ok``, settled) within 0.3 m with at
# most one replan, and 0.3 m off at the *planned* arrival time (final_position_error_m). Measured
# (README, "Tracking on the calibrated mocks"): PX4 mock 0.01-0.27 m at the planned arrival,
# ArduCopter mock 0.01-0.07 m.
ARRIVAL_POSITION_M = 0.3
FINAL_POSITION_M = 0.3
RMS_TRACKING_M = 0.5
MAX_REPLANS = 1


def px4_link(mock, expected=AutopilotKind.PX4, **kw) -> MavlinkLink:
    return MavlinkLink(f"udpout:127.0.0.1:{mock.port}", expected, **kw)


def ardupilot_link(mock, expected=AutopilotKind.ARDUPILOT, **kw) -> MavlinkLink:
    return MavlinkLink(f"tcp:127.0.0.1:{mock.port}", expected, **kw)


def run(link, on_phase=None, **opts) -> FlightResult:
    opts.setdefault("profile", PROFILE)
    opts.setdefault("arm", True)
    try:
        return fly(link, FlyOptions(**opts), on_phase=on_phase)
    finally:
        link.close()


def after_sim_s(mock, after_s: float, fn, *args, phase: str = "fly", **kwargs):
    """An ``on_phase`` callback: ``after_s`` seconds of the mock's clock after ``phase``
    begins, call ``fn(*args, **kwargs)`` (from a helper thread). Flight events are timed on
    the mock's clock, never on the wall clock, so a loaded machine changes nothing."""

    def on_phase(name: str) -> None:
        if name != phase:
            return
        t0 = mock.sim_time_s()

        def wait_then_call() -> None:
            deadline = time.monotonic() + 120.0  # only a guard against a stuck mock
            while mock.sim_time_s() < t0 + after_s and time.monotonic() < deadline:
                time.sleep(0.005)
            fn(*args, **kwargs)

        threading.Thread(target=wait_then_call, name="test-sim-timer", daemon=True).start()

    return on_phase


def log_flight(result: FlightResult, name: str = "") -> None:
    """Append the flight's numbers to $MAVTRAJ_FLIGHT_LOG (JSON lines) when it is set: the
    per-flight table in the README is made from it."""
    path = os.environ.get("MAVTRAJ_FLIGHT_LOG")
    if not path:
        return
    s = result.summary
    keys = ("status", "final_position_error_m", "arrival_position_error_m", "settle_time_s",
            "rms_tracking_error_m", "max_tracking_error_m", "replans", "planned_duration_s",
            "lead_s", "lead_source")  # fmt: skip
    test = name or os.environ.get("PYTEST_CURRENT_TEST", "?")
    row = {"test": test, "autopilot": result.autopilot}
    row.update({k: s.get(k) for k in keys})
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")


def bound_violations(result: FlightResult) -> list[str]:
    """The bounds a flight breaks (empty: within all of them)."""
    s = result.summary

    def over(key: str, bound: float) -> bool:
        return s.get(key) is None or s[key] > bound

    out = []
    if s["status"] != "ok" or result.exit_code != 0:
        out.append(f"status {s['status']} (exit {result.exit_code}): {result.message}")
    if over("arrival_position_error_m", ARRIVAL_POSITION_M):
        out.append(f"arrival error {s.get('arrival_position_error_m')} > {ARRIVAL_POSITION_M}")
    if over("final_position_error_m", FINAL_POSITION_M):
        out.append(f"final error {s.get('final_position_error_m')}")
    if over("rms_tracking_error_m", RMS_TRACKING_M):
        out.append(f"RMS tracking {s.get('rms_tracking_error_m')} > {RMS_TRACKING_M}")
    if s["replans"] > MAX_REPLANS:
        out.append(f"{s['replans']} replans")
    return out


def assert_bounds(result: FlightResult) -> None:
    s = result.summary
    log_flight(result)
    text = json.dumps(s, allow_nan=False)  # the whole summary in the failure message
    assert bound_violations(result) == [], text
    assert s["settle_time_s"] is not None and s["settle_time_s"] >= 0.0, text
    iv = s["setpoint_interval_s"]
    assert set(iv) == {"p50", "p99", "max"} and iv["p50"] > 0, text  # measured, not bounded


def no_stream_threads() -> bool:
    return not any(t.name == "mavtraj-stream" and t.is_alive() for t in threading.enumerate())


def setpoints_stopped(mock, settle_s: float = 0.3) -> bool:
    """True when the mock receives no more setpoints (wall time; the mock may be sped up)."""
    n0 = mock.stats().get("setpoints", 0)
    time.sleep(settle_s)
    return mock.stats().get("setpoints", 0) == n0

"""Shared helpers for the flight integration tests (real loopback sockets to sitl_mocks)."""

from __future__ import annotations

import json
import threading
import time

from mavtraj.fly import FlightResult, FlyOptions, fly
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import MavlinkLink
from mavtraj.solver import Vehicle

SPEEDUP = 2.0  # mock sim time runs this much faster; the stream follows the autopilot clock

# The paper's Case 1 small rotorcraft (DJI Phantom 4 Pro), NED gravity.
CASE1_NED = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, 9.81))

# Issue 3's bounds (positions; setpoint timing is measured in benchmarks/, not asserted here:
# a loaded machine must not fail a flight test).
FINAL_POSITION_M = 0.3
RMS_TRACKING_M = 0.5


def px4_link(mock, expected=AutopilotKind.PX4, **kw) -> MavlinkLink:
    return MavlinkLink(f"udpout:127.0.0.1:{mock.port}", expected, **kw)


def ardupilot_link(mock, expected=AutopilotKind.ARDUPILOT, **kw) -> MavlinkLink:
    return MavlinkLink(f"tcp:127.0.0.1:{mock.port}", expected, **kw)


def run(link, on_phase=None, **opts) -> FlightResult:
    opts.setdefault("vehicle", CASE1_NED)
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


def assert_bounds(result: FlightResult) -> None:
    s = result.summary
    text = json.dumps(s, allow_nan=False)  # the whole summary in the failure message
    assert s["status"] == "ok", f"{result.message}: {text}"
    assert result.exit_code == 0
    assert s["final_position_error_m"] <= FINAL_POSITION_M, text
    assert s["rms_tracking_error_m"] <= RMS_TRACKING_M, text
    iv = s["setpoint_interval_s"]
    assert set(iv) == {"p50", "p99", "max"} and iv["p50"] > 0, text  # measured, not bounded


def no_stream_threads() -> bool:
    return not any(t.name == "mavtraj-stream" and t.is_alive() for t in threading.enumerate())


def setpoints_stopped(mock, settle_s: float = 0.3) -> bool:
    """True when the mock receives no more setpoints (wall time; the mock may be sped up)."""
    n0 = mock.stats().get("setpoints", 0)
    time.sleep(settle_s)
    return mock.stats().get("setpoints", 0) == n0

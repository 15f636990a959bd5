"""mavtraj's own recordings (`mavtraj fly --record`, both directions) replay: on the PX4 and the
ArduPilot mock over real loopback sockets, with a profile of known drag.

Drag identification must recover the mock's kd within 5 % (the mock's attitude is its thrust
direction, so the thrust-free projection is exact up to the 0.1 s velocity differences).
This is not yet the "closing the loop" comparison of every live watchdog decision (not in
this change); it checks the replayed guided segment against the live summary.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavtraj.cli import main
from mavtraj.config import load_vehicle
from mavtraj.replay import ReplayOptions, replay_file
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock

KD = 0.5  # kg/s, on the Case-1 mass 1.388 kg
PROFILE = f"""
[vehicle]
name = "drag test quad"
mass_kg = 1.388
drag_kg_s = {KD}
time_weight = 10.0
gravity_m_s2 = 9.81
max_speed_m_s = 8.0
max_thrust_n = 30.0

[mock]
max_tilt_deg = 35.0
thrust_time_constant_s = 0.05
"""


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_own_recording_replays(
    autopilot: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    prof = tmp_path / "quad.toml"
    prof.write_text(PROFILE)
    tlog = tmp_path / "flight.tlog"
    mock_cls = Px4Mock if autopilot == "px4" else ArduPilotMock
    with mock_cls(options=MockOptions(speedup=2.0, vehicle_toml=str(prof))) as mock:
        conn = (
            f"udpout:127.0.0.1:{mock.port}" if autopilot == "px4" else f"tcp:127.0.0.1:{mock.port}"
        )
        rc = main(
            ["fly", "--connect", conn, "--autopilot", autopilot, "--to", "60,20,-5", "--arm",
             "--max-speed", "8", "--vehicle", str(prof), "--json", "--record", str(tlog)]
        )  # fmt: skip
    live = json.loads(capsys.readouterr().out)
    assert rc == 0 and live["status"] == "ok"

    res = replay_file(tlog, ReplayOptions(profile=load_vehicle(prof)))
    assert res["format"] == "tlog"
    assert res["setpoint_source"] == "SET_POSITION_TARGET_LOCAL_NED"
    guided_name = "OFFBOARD" if autopilot == "px4" else "GUIDED"
    guided = [s for s in res["segments"] if s["mode"] == guided_name]
    assert guided, [s["mode"] for s in res["segments"]]
    g = max(guided, key=lambda s: s["duration_s"])
    # the flight replays to what was decided live: no replan, no hold, no abort
    assert g["watchdog"]["replans"] == live["replans"] == 0
    assert g["watchdog"]["outcome"] == "completed"
    assert g["watchdog"]["reference"] == "recorded setpoints"
    trk = g["tracking"]["position_error_m"]
    assert trk["samples"] > 100
    assert trk["p95"] <= live["max_tracking_error_m"] + 0.3
    # drag identification recovers the mock's kd
    d = res["drag"]
    assert d["identifiable"], d["reason"]
    assert abs(d["kd_kg_s"] - KD) <= 0.05 * KD, d
    lo, hi = d["ci95_per_s"]
    assert lo < hi

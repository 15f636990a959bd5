"""mavtraj's own recordings (`mavtraj fly --record`, both directions) replay: on the PX4 and the
ArduPilot mock over real loopback sockets, with a profile of known drag.

Drag identification must recover the mock's kd within 5 % (the mock's attitude is its thrust
direction, so the thrust-free projection is exact up to the 0.1 s velocity differences).
The replayed guided segment must reach the live flight's decisions: completed without a
replan for a nominal flight (ended by mavtraj's own commanded hand-over), abort with
pilot_takeover when a pilot switches mode mid-flight. (A tick-by-tick comparison with the live
watchdog's every decision is not done: the live flight does not log its ticks.)
"""

from __future__ import annotations

import json
import threading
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
             "--max-speed", "8", "--vehicle", str(prof), "--json", "--record", str(tlog),
             # the recorded setpoints are what was streamed: with a lead they run ahead of the
             # plan by lead x speed (0.8 m at 0.1 s, 8 m/s), so the replay's setpoint-vs-state
             # tracking would not compare with the live error against the plan
             "--lead", "0"]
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
    if autopilot == "px4":  # mavtraj hands over to Hold: a commanded change, not a takeover
        assert g["watchdog"]["handover"]["to_mode"] == "AUTO.LOITER"
    trk = g["tracking"]["position_error_m"]
    assert trk["samples"] > 100
    assert trk["p95"] <= live["max_tracking_error_m"] + 0.3
    # drag identification recovers the mock's kd
    d = res["drag"]
    assert d["identifiable"], d["reason"]
    assert abs(d["kd_kg_s"] - KD) <= 0.05 * KD, d
    lo, hi = d["ci95_per_s"]
    assert lo < hi


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_pilot_takeover_replays_to_the_live_decision(autopilot: str, tmp_path: Path) -> None:
    """A pilot takes over mid-flight: live, the watchdog ends the flight (pilot_takeover); the
    replay of the recording reaches the same decision at the mode change, and tells it apart
    from mavtraj's own commanded hand-over (the recorded DO_SET_MODE)."""
    from tests.integration.test_fly_support import ardupilot_link, px4_link, run

    tlog = tmp_path / "takeover.tlog"
    opts = MockOptions(speedup=2.0, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    mock_cls = Px4Mock if autopilot == "px4" else ArduPilotMock
    with mock_cls(options=opts) as mock:
        t = threading.Timer(2.5, mock.inject, args=("pilot_takeover",))
        t.daemon = True
        t.start()
        link = (px4_link if autopilot == "px4" else ardupilot_link)(mock, record_path=str(tlog))
        r = run(link, goal_position_m=(10.0, 0.0, -5.0), duration_s=12.0)
        t.join()
    assert r.summary["status"] == "pilot_takeover"

    res = replay_file(tlog)
    guided_name = "OFFBOARD" if autopilot == "px4" else "GUIDED"
    g = max((s for s in res["segments"] if s["mode"] == guided_name), key=lambda s: s["duration_s"])
    wd = g["watchdog"]
    assert wd["outcome"] == "abort"
    assert wd["stopped"]["reason"] == "pilot_takeover"
    assert wd["stopped"]["to_mode"] == ("POSCTL" if autopilot == "px4" else "LOITER")
    assert wd["handover"] is None
    assert wd["replans"] == r.summary["replans"]


def test_position_jump_replan_replays_to_the_live_replan(tmp_path: Path) -> None:
    """An estimator reset moves the reported position by 3 m: live, the watchdog replans once
    and the flight still ends well; the replay of the recording replans as many times."""
    from tests.integration.test_fly_support import px4_link, run

    tlog = tmp_path / "jump.tlog"
    opts = MockOptions(speedup=2.0, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    with Px4Mock(options=opts) as mock:
        t = threading.Timer(2.5, mock.inject, args=("position_jump",),
                            kwargs={"offset_ned_m": (0.0, 3.0, 0.0)})  # fmt: skip
        t.daemon = True
        t.start()
        r = run(px4_link(mock, record_path=str(tlog)), goal_position_m=(8.0, 0.0, -5.0),
                duration_s=10.0)  # fmt: skip
        t.join()
    assert r.summary["status"] == "ok" and r.summary["replans"] >= 1

    res = replay_file(tlog)
    g = max((s for s in res["segments"] if s["mode"] == "OFFBOARD"), key=lambda s: s["duration_s"])
    wd = g["watchdog"]
    assert wd["outcome"] == "completed", wd
    assert wd["replans"] == r.summary["replans"], (wd, r.summary)
    replan = next(e for e in wd["events"] if e["action"] == "replan")
    assert 2.5 < replan["deviation_m"] < 3.5

"""`mavtraj fly` / `mavtraj demo` end to end: JSON summary, exit code, --record tlog."""

from __future__ import annotations

import json

from pymavlink import mavutil

from mavtraj.cli import main
from sitl_mocks import MockOptions, Px4Mock
from tests.integration.test_fly_support import (
    ARRIVAL_POSITION_M,
    FINAL_POSITION_M,
    RMS_TRACKING_M,
    SPEEDUP,
)

KEYS = [
    "status", "planned_duration_s", "actual_duration_s", "cost", "final_position_error_m",
    "final_velocity_error_m_s", "max_tracking_error_m", "rms_tracking_error_m",
    "setpoint_interval_s", "overruns", "replans", "stalls", "telemetry_rejected", "limits",
    "arrival_position_error_m", "settle_time_s", "lead_s", "lead_source", "record",
]  # fmt: skip


def test_fly_json_and_record(tmp_path, capsys):
    tlog = tmp_path / "flight.tlog"
    with Px4Mock(options=MockOptions(speedup=SPEEDUP)) as mock:
        rc = main(["fly", "--connect", f"udpout:127.0.0.1:{mock.port}", "--autopilot", "px4",
                   "--to", "4,1,-3,0,1,0", "--arm", "--max-speed", "4", "--rate", "40",
                   "--vehicle", "configs/vehicles/dji_phantom4pro.toml",
                   "--json", "--record", str(tlog)])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0
    s = json.loads(out)
    assert sorted(s) == sorted(KEYS)
    assert set(s["setpoint_interval_s"]) == {"p50", "p99", "max"}
    assert s["status"] == "ok"
    assert s["final_position_error_m"] <= FINAL_POSITION_M
    assert s["arrival_position_error_m"] <= ARRIVAL_POSITION_M
    assert s["rms_tracking_error_m"] <= RMS_TRACKING_M
    assert s["limits"]["max_horizontal_accel_m_s2"]["source"] == "autopilot:MPC_ACC_HOR"
    assert s["record"]["messages"] > 100 and s["record"]["error"] is None

    # the tlog is a standard one: pymavlink reads both directions back
    log = mavutil.mavlink_connection(str(tlog))
    seen: dict[str, int] = {}
    companion_hb = 0
    setpoints_before_offboard = None
    while (msg := log.recv_match()) is not None:
        seen[msg.get_type()] = seen.get(msg.get_type(), 0) + 1
        if (
            msg.get_type() == "COMMAND_LONG"
            and msg.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE
            and setpoints_before_offboard is None
        ):
            setpoints_before_offboard = seen.get("SET_POSITION_TARGET_LOCAL_NED", 0)
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 191:
            assert msg.type == mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER
            assert msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID
            assert msg.get_srcSystem() == 1  # the vehicle's system id
            companion_hb += 1
    log.close()
    assert companion_hb >= 1
    # PX4 wants the stream running >= 1 s before OFFBOARD: 1.2 s at 40 Hz = 48 setpoints
    assert setpoints_before_offboard is not None and setpoints_before_offboard >= 40
    assert seen.get("SET_POSITION_TARGET_LOCAL_NED", 0) > 50
    assert seen.get("LOCAL_POSITION_NED", 0) > 50
    assert seen.get("COMMAND_ACK", 0) >= 2  # OFFBOARD, arm, Hold


def test_demo(tmp_path, capsys):
    png = tmp_path / "demo.png"
    assert main(["demo", "--json", "--plot", str(png), "--speedup", "5"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == "ok"
    assert s["final_position_error_m"] <= FINAL_POSITION_M
    assert png.stat().st_size > 10_000

"""Logs from other firmware generations and other tlog shapes than the shared ones: DataFlash
with EKF2 (NKF1), EKF1, POS or only GPS positions, MODE with or without ModeNum or as a name,
GPS time of week; ArduPlane mode numbers; tlogs with only GLOBAL_POSITION_INT, MAVLink 1
frames and a GCS talking first."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavtraj.frames import Geodetic, ned_to_geodetic
from mavtraj.replay import replay_file
from tests.replay._builders import DataflashWriter, write_tlog

HOME = Geodetic(-35.363261, 149.165230, 584.0)


def _modes(res: dict[str, object]) -> list[str]:
    return [s["mode"] for s in res["segments"]]  # type: ignore[index, attr-defined]


def test_ekf2_nkf1_and_mode_without_modenum(tmp_path: Path) -> None:
    w = DataflashWriter()
    w.fmt("MSG", "QZ", "TimeUS,Message")
    w.fmt("MODE", "QMB", "TimeUS,Mode,Rsn")  # no ModeNum (ArduCopter 3.5-3.6)
    w.fmt("NKF1", "Qccccffffffccce", "TimeUS,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH")
    w.msg("MSG", 1_000_000, "APM:Copter V3.6.9 (abc)")
    w.msg("MODE", 1_000_000, 0, 1)  # STABILIZE, by RC
    for k in range(100):
        t = 1_000_000 + k * 100_000
        if k == 50:
            w.msg("MODE", t, 5, 1)  # LOITER
        w.msg("NKF1", t, 0, 0, 90, 1.0, 0, 0, 0, 0.1 * k, 0, -3, 0, 0, 0, 584)
    res = replay_file(w.save(tmp_path / "ac36.BIN"))
    assert res["format"] == "dataflash" and res["position_source"] == "NKF1"
    assert _modes(res) == ["STABILIZE", "LOITER"]
    seg = res["segments"][1]
    assert seg["start_s"] == pytest.approx(6.0) and seg["state_samples"] == 50
    assert res["state_samples"] == 100 and res["duration_s"] == pytest.approx(9.9)


def test_mode_as_a_name_and_ekf1(tmp_path: Path) -> None:
    w = DataflashWriter()
    w.fmt("MODE", "IN", "TimeMS,Mode")  # very old logs: the name, ms time stamps
    w.fmt("EKF1", "IccCffffffccc", "TimeMS,Roll,Pitch,Yaw,VN,VE,VD,PN,PE,PD,GX,GY,GZ")
    w.msg("MODE", 500, "AUTO")
    for k in range(30):
        w.msg("EKF1", 1000 + 200 * k, 0, 0, 0, 0.5, 0, 0, 0.1 * k, 0, -2, 0, 0, 0)
    res = replay_file(w.save(tmp_path / "old.BIN"))
    assert _modes(res) == ["AUTO"]
    assert res["position_source"] == "EKF1"
    assert res["duration_s"] == pytest.approx(5.8)
    assert not any("banner" in x for x in res["warnings"])  # a name needs no vehicle table


def test_gps_only_with_time_of_week(tmp_path: Path) -> None:
    w = DataflashWriter()
    w.fmt("MSG", "QZ", "TimeUS,Message")
    w.fmt("MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn")
    # ArduCopter 3.1-era GPS: TimeMS is GPS time of week, T is the boot clock [ms]
    w.fmt("GPS", "BIHBcLLeeEefI", "Status,TimeMS,Week,NSats,HDop,Lat,Lng,RelAlt,Alt,Spd,GCrs,VZ,T")
    w.msg("MSG", 0, "ArduCopter V3.1")
    w.msg("MODE", 0, 5, 5, 1)
    for k in range(50):
        ned = (2.0 * k * 0.2, 1.0, -10.0)  # 2 m/s north
        g = ned_to_geodetic(ned, HOME)
        w.msg("GPS", 3, 400_000_000 + 200 * k, 1800, 10, 1.0, g.lat_deg, g.lon_deg, 10.0,
              g.alt_m, 2.0, 0.0, 0.0, 20_000 + 200 * k)  # fmt: skip
    res = replay_file(w.save(tmp_path / "gps.BIN"))
    assert res["position_source"] == "GPS"
    assert any("converted to local NED" in x for x in res["warnings"])
    assert res["start_s"] == pytest.approx(20.0)  # the boot clock, not the time of week
    (seg,) = res["segments"]
    assert seg["mode"] == "LOITER"
    assert seg["flown"]["distance_m"] == pytest.approx(2.0 * 0.2 * 49, rel=1e-3)
    assert seg["flown"]["max_speed_m_s"] == pytest.approx(2.0, rel=1e-3)


def test_arduplane_mode_numbers_and_pos(tmp_path: Path) -> None:
    w = DataflashWriter()
    w.fmt("VER", "QBHBBBBIZ", "TimeUS,BT,BST,Maj,Min,Pat,FWT,GH,FWS")
    w.fmt("MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn")
    w.fmt("ORGN", "QBLLe", "TimeUS,Type,Lat,Lng,Alt")
    w.fmt("POS", "QLLfff", "TimeUS,Lat,Lng,Alt,RelHomeAlt,RelOriginAlt")
    w.msg("VER", 0, 1, 0, 4, 5, 0, 1, 0, "ArduPlane V4.5.0")
    w.msg("ORGN", 0, 0, HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    w.msg("MODE", 0, 19, 19, 1)  # QLOITER
    for k in range(40):
        if k == 20:
            w.msg("MODE", 1_000_000 + k * 100_000, 15, 15, 2)  # GUIDED, by the GCS
        g = ned_to_geodetic((0.0, 0.5 * k, -30.0), HOME)
        w.msg("POS", 1_000_000 + k * 100_000, g.lat_deg, g.lon_deg, g.alt_m, 30, 30)
    res = replay_file(w.save(tmp_path / "plane.BIN"))
    assert _modes(res) == ["QLOITER", "GUIDED"]
    last = res["segments"][1]["what_if"]["end"]["position_ned_m"]
    assert last == pytest.approx([0.0, 19.5, -30.0], abs=0.01)  # about ORGN, not the first fix


def _gpos(mav: mavlink.MAVLink, t_ms: int, ned: tuple[float, float, float]) -> bytes:
    g = ned_to_geodetic(ned, HOME)
    msg = mavlink.MAVLink_global_position_int_message(
        t_ms, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), round(g.alt_m * 1000), 30_000,
        150, -250, 0, 9000,
    )  # fmt: skip
    return bytes(msg.pack(mav))


def test_tlog_global_position_only_mavlink1_and_gcs_first(tmp_path: Path) -> None:
    ap = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    ap.WIRE_PROTOCOL_VERSION = "1.0"  # MAVLink 1 frames
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = []
    t0 = 1.7e9
    for k in range(60):
        t = t0 + 0.2 * k
        if k % 5 == 0:  # the GCS's heartbeat comes first: it must not be taken as the vehicle
            frames.append((t, bytes(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))))
            frames.append((t, bytes(ap.heartbeat_encode(2, 3, 129, 5, 4).pack(ap))))
        frames.append(
            (t + 0.01, _gpos(ap, 10_000 + 200 * k, (1.5 * 0.2 * k, -0.5 * 0.2 * k, -8.0)))
        )
    res = replay_file(write_tlog(tmp_path / "gpos.tlog", frames))
    assert res["position_source"] == "GLOBAL_POSITION_INT"
    assert _modes(res) == ["LOITER"]  # custom mode 5 on a quad (MAV_TYPE_QUADROTOR)
    seg = res["segments"][0]
    end = seg["what_if"]["end"]
    # deg*1e7 and mm about the first fix -> metres; cm/s -> m/s
    assert end["position_ned_m"] == pytest.approx([1.5 * 0.2 * 59, -0.5 * 0.2 * 59, 0.0], abs=0.02)
    assert end["velocity_ned_m_s"] == pytest.approx([1.5, -2.5, 0.0])
    assert res["start_s"] == pytest.approx(10.0)  # the autopilot's time_boot_ms
    assert math.isclose(res["duration_s"], 0.2 * 59, rel_tol=1e-9)


def test_ulog_older_px4_field_names(tmp_path: Path) -> None:
    """PX4 before v1.10: vehicle_local_position.yaw (no heading), no trajectory_setpoint (the
    setpoints in vehicle_local_position_setpoint with acc_x/acc_y/acc_z)."""
    from tests.replay._builders import UlogWriter

    u = UlogWriter()
    u.topic("vehicle_status", [("uint64_t", "timestamp"), ("uint8_t", "nav_state"),
                               ("uint8_t", "arming_state")])  # fmt: skip
    u.topic("vehicle_local_position", [("uint64_t", "timestamp"), ("bool", "xy_valid"),
            ("bool", "z_valid"), ("float", "x"), ("float", "y"), ("float", "z"),
            ("float", "vx"), ("float", "vy"), ("float", "vz"), ("float", "yaw")])  # fmt: skip
    u.topic("vehicle_local_position_setpoint", [("uint64_t", "timestamp"), ("float", "x"),
            ("float", "y"), ("float", "z"), ("float", "vx"), ("float", "vy"), ("float", "vz"),
            ("float", "acc_x"), ("float", "acc_y"), ("float", "acc_z")])  # fmt: skip
    u.data("vehicle_status", 1_000_000, 4, 2)  # AUTO.LOITER, armed
    for k in range(100):
        t = 1_000_000 + k * 20_000
        if k == 50:
            u.data("vehicle_status", t, 14, 2)  # OFFBOARD
        u.data("vehicle_local_position", t, True, True, 0.02 * k, 0, -3, 1.0, 0, 0, 0.5)
        u.data("vehicle_local_position_setpoint", t, 0.02 * k + 0.3, 0, -3, 1, 0, 0, 0, 0, 0)
    res = replay_file(u.save(tmp_path / "old_px4.ulg"))
    assert res["format"] == "ulog"
    assert _modes(res) == ["AUTO.LOITER", "OFFBOARD"]
    assert res["setpoint_source"] == "vehicle_local_position_setpoint"
    off = res["segments"][1]
    assert off["start_s"] == pytest.approx(2.0)
    assert off["tracking"]["position_error_m"]["p50"] == pytest.approx(0.3, rel=0.011)
    assert off["tracking"]["velocity_error_m_s"]["max"] == pytest.approx(0.0, abs=1e-6)
    assert off["watchdog"]["outcome"] == "completed"

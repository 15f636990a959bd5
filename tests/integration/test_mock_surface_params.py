"""Parameter microservice: the real tables, their types on the wire, PARAM_SET persistence,
the Python accessor and hook, and parameters the simulation uses."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest

from sitl_mocks import ArduPilotMock, MockConfigError, MockOptions, Px4Mock
from sitl_mocks.params import ParamError, load_table
from tests.integration._surface import (
    M,
    copter_airborne,
    cruise_speed,
    horizontal_speed,
    make_mock,
    offset_deg,
    pump_until,
    px4_airborne,
)

CONFORMANCE = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "conformance"

#: tracking and failsafe parameters clients and mavtraj read, with the real defaults
COPTER_DEFAULTS = {
    "ANGLE_MAX": 3000, "WPNAV_SPEED": 1000, "WPNAV_SPEED_UP": 250, "WPNAV_SPEED_DN": 150,
    "WPNAV_ACCEL": 250, "WPNAV_ACCEL_Z": 100, "PSC_JERK_XY": 5, "PSC_JERK_Z": 5,
    "PSC_POSXY_P": 1, "PSC_VELXY_P": 2, "GUID_TIMEOUT": 3, "DISARM_DELAY": 10,
    "FS_GCS_ENABLE": 0, "FS_GCS_TIMEOUT": 5, "RTL_ALT": 1500, "LAND_SPEED": 50,
    "WPNAV_RADIUS": 200, "FENCE_ENABLE": 0,
}  # fmt: skip
PX4_DEFAULTS = {
    "MPC_XY_VEL_MAX": 12, "MPC_Z_VEL_MAX_UP": 3, "MPC_Z_VEL_MAX_DN": 1.5, "MPC_ACC_HOR": 3,
    "MPC_ACC_HOR_MAX": 5, "MPC_ACC_UP_MAX": 4, "MPC_ACC_DOWN_MAX": 3, "MPC_TILTMAX_AIR": 45,
    "MPC_JERK_AUTO": 4, "MPC_JERK_MAX": 8, "MPC_XY_P": 0.95, "MPC_XY_VEL_P_ACC": 1.8,
    "MPC_Z_P": 1, "COM_OF_LOSS_T": 1, "COM_OBL_RC_ACT": 0, "COM_DISARM_PRFLT": 10,
    "COM_DISARM_LAND": 2, "MIS_TAKEOFF_ALT": 2.5, "NAV_ACC_RAD": 2, "MPC_XY_CRUISE": 5,
}  # fmt: skip


def test_tables_hold_every_parameter_of_the_real_dumps() -> None:
    for table, dump in (("arducopter.tsv", "arducopter_sitl_params.txt"),
                        ("px4.tsv", "px4_sih_params.txt")):  # fmt: skip
        defs = {d.name: d for d in load_table(table)}
        path = CONFORMANCE / dump
        if not path.exists():
            pytest.skip(f"{path} absent (shared/ not beside the repository)")
        rows = [ln.split("\t") for ln in path.read_text().splitlines() if ln.strip()]
        assert len(defs) == len(rows)
        for name, value in rows:
            assert defs[name].default == pytest.approx(float(value), rel=1e-6, abs=1e-30), name


def test_defaults_and_types_of_the_tracking_parameters() -> None:
    copter = {d.name: d for d in load_table("arducopter.tsv")}
    px4 = {d.name: d for d in load_table("px4.tsv")}
    for name, value in COPTER_DEFAULTS.items():
        assert copter[name].default == value, name
    for name, value in PX4_DEFAULTS.items():
        assert px4[name].default == pytest.approx(value), name
    assert copter["ANGLE_MAX"].type_name == "INT16"
    assert copter["DISARM_DELAY"].type_name == "INT8"
    assert copter["RTL_ALT"].type_name == "INT32"
    assert copter["WPNAV_SPEED"].type_name == "REAL32"
    assert px4["COM_OBL_RC_ACT"].type_name == "INT32"
    assert px4["MPC_XY_VEL_MAX"].type_name == "REAL32"
    assert {d.type_name for d in px4.values()} == {"INT32", "REAL32"}


def _read(client, name: bytes):  # type: ignore[no-untyped-def]
    client.received.clear()
    client.conn.mav.param_request_read_send(1, 1, name, -1)
    return client.wait_msg("PARAM_VALUE", lambda m: m.param_id == name.decode())


def test_wire_encoding_copter_casts_px4_packs_bytewise(mav_client) -> None:  # type: ignore[no-untyped-def]
    copter = make_mock("ardupilot")
    px4 = make_mock("px4")
    try:
        c = mav_client(copter)
        pv = _read(c, b"DISARM_DELAY")
        assert (pv.param_value, pv.param_type) == (10.0, M.MAV_PARAM_TYPE_INT8)
        assert pv.param_count == len(copter.params) == 1349
        p = mav_client(px4)
        pv = _read(p, b"SYS_AUTOSTART")
        assert pv.param_type == M.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 10040
        assert pv.param_count == len(px4.params) == 906
        # by index: the autopilot's own order
        p.received.clear()
        p.conn.mav.param_request_read_send(1, 1, b"", 0)
        assert p.wait_msg("PARAM_VALUE").param_index == 0
    finally:
        copter.stop()
        px4.stop()


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_param_set_persists_across_reboot_and_notifies(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        seen = []
        name = "MPC_XY_CRUISE" if kind == "px4" else "WPNAV_SPEED"
        mock.params.on_change(lambda n, v: seen.append((n, v)), names=[name])
        client = mav_client(mock)
        client.heartbeat()
        client.conn.mav.param_set_send(1, 1, name.encode(), 321.0, M.MAV_PARAM_TYPE_REAL32)
        pv = client.wait_msg("PARAM_VALUE", lambda m: m.param_id == name)
        assert pv.param_value == 321.0
        assert pv.param_index == (65535 if kind == "ardupilot" else mock.params.index(name))
        assert seen == [(name, 321.0)]
        assert mock.params.get(name) == 321.0 == mock.param(name)
        mock.inject("reboot")
        client.pump(2.0)
        assert _read(client, name.encode()).param_value == 321.0
        # NaN is ignored (GCS_Param.cpp, mavlink_parameters.cpp)
        client.conn.mav.param_set_send(1, 1, name.encode(), math.nan, M.MAV_PARAM_TYPE_REAL32)
        client.pump(0.2)
        assert mock.params.get(name) == 321.0
    finally:
        mock.stop()


def test_px4_unknown_param_set_says_so(mav_client) -> None:  # type: ignore[no-untyped-def]
    px4 = make_mock("px4")
    try:
        client = mav_client(px4)
        client.conn.mav.param_set_send(1, 1, b"NOT_A_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
        client.wait_text("[pm] unknown param: NOT_A_PARAM")
        assert not [m for m in client.received if m.get_type() == "PARAM_VALUE"]
    finally:
        px4.stop()


def test_python_accessor_checks_names_and_values() -> None:
    mock = ArduPilotMock(manual_clock=True)
    with pytest.raises(ParamError, match="NOPE"):
        mock.params.get("NOPE")
    with pytest.raises(ParamError, match=r"DISARM_DELAY \(INT8\) must be in \[-128, 127\]"):
        mock.params.set("DISARM_DELAY", 300)
    with pytest.raises(ParamError, match="finite"):
        mock.params.set("WPNAV_SPEED", math.inf)
    assert mock.params.set("DISARM_DELAY", 4.6) == 5.0
    with pytest.raises(MockConfigError, match="NOPE"):
        Px4Mock(options=MockOptions(params={"NOPE": 1.0}), manual_clock=True)
    with pytest.raises(MockConfigError, match="WPNAV_SPEED"):
        MockOptions(params={"WPNAV_SPEED": math.nan})


def test_tilt_parameters_start_at_the_real_defaults_whatever_the_profile() -> None:
    """ANGLE_MAX / MPC_TILTMAX_AIR are the real autopilots' defaults (30 deg, 45 deg), not
    the vehicle profile's max_tilt_deg: a mock is at least as hard as the real autopilot."""
    root = Path(__file__).resolve().parents[2]
    heli = root / "configs" / "vehicles"
    profiles = sorted(heli.glob("*.toml"))
    assert profiles
    for profile in profiles:
        copter = ArduPilotMock(options=MockOptions(vehicle_toml=profile), manual_clock=True)
        assert copter.params.get("ANGLE_MAX") == 3000.0, profile.name
        px4 = Px4Mock(options=MockOptions(vehicle_toml=profile), manual_clock=True)
        assert px4.params.get("MPC_TILTMAX_AIR") == pytest.approx(45.0), profile.name
    px4 = Px4Mock(manual_clock=True)
    px4.start()
    try:
        px4.params.set("MPC_TILTMAX_AIR", 20.0)
        px4.advance(0.02)
        assert px4.sim.max_tilt_deg == pytest.approx(20.0)
    finally:
        px4.stop()


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_cruise_speed_parameter_changes_the_flight(kind, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind)
    try:
        client = mav_client(mock)
        if kind == "px4":
            px4_airborne(client, mock, 5.0)
            name, value, speed = b"MPC_XY_CRUISE", 3.0, 3.0
        else:
            copter_airborne(client, mock, 5.0)
            name, value, speed = b"WPNAV_SPEED", 300.0, 3.0
        client.conn.mav.param_set_send(1, 1, name, value, M.MAV_PARAM_TYPE_REAL32)
        client.wait_msg("PARAM_VALUE", lambda m: m.param_id == name.decode())
        lat, lon = offset_deg(30.0, 0.0)
        frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        x, y = round(lat * 1e7), round(lon * 1e7)
        client.conn.mav.command_int_send(
            1, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan, x, y, 5.0
        )
        assert client.wait_ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_ACCEPTED
        speeds = []
        for _ in range(80):
            client.pump(0.1)
            speeds.append(horizontal_speed(mock))
        assert cruise_speed(speeds) == pytest.approx(speed, abs=0.3)
        assert max(speeds) <= 1.25 * speed
        pump_until(client, mock, lambda t: abs(t.position_ned_m[0] - 30.0) < 0.3, 20.0)
    finally:
        mock.stop()


def test_cli_param_option(capsys) -> None:  # type: ignore[no-untyped-def]
    from sitl_mocks.__main__ import build_parser, main
    from sitl_mocks.process import cli_args

    args = build_parser().parse_args(["ardupilot", "--param", "WPNAV_SPEED=500"])
    assert args.param == [("WPNAV_SPEED", 500.0)]
    with pytest.raises(SystemExit):
        build_parser().parse_args(["px4", "--param", "MPC_XY_CRUISE"])
    assert "expected NAME=NUMBER" in capsys.readouterr().err
    assert main(["px4", "--param", "NO_SUCH=1", "--quiet"]) == 2
    assert "unknown parameter 'NO_SUCH'" in capsys.readouterr().err
    argv = cli_args("px4", "udpin:127.0.0.1:0", MockOptions(params={"MPC_XY_CRUISE": 3.0}),
                    __import__("sitl_mocks").Faults(), 1)  # fmt: skip
    assert "--param" in argv and "MPC_XY_CRUISE=3.0" in argv


@pytest.mark.parametrize(("kind", "param", "scale"), [
    ("px4", "MPC_TKO_SPEED", 1.0), ("ardupilot", "WPNAV_SPEED_UP", 100.0),
])  # fmt: skip
def test_takeoff_climbs_at_the_takeoff_speed_parameter(kind, param, scale, mav_client) -> None:  # type: ignore[no-untyped-def]
    mock = make_mock(kind, params={param: 1.0 * scale})
    try:
        client = mav_client(mock)
        if kind == "px4":
            px4_airborne(client, mock, 6.0)
        else:
            copter_airborne(client, mock, 6.0)
        climbs = [-m.vz for m in client.received if m.get_type() == "LOCAL_POSITION_NED"]
        assert max(climbs) == pytest.approx(1.0, abs=0.1)  # not the default 1.5 / 2.5 m/s
    finally:
        mock.stop()


def test_px4_param_type_check_hash_and_unknown_index(mav_client) -> None:  # type: ignore[no-untyped-def]
    px4 = make_mock("px4")
    try:
        client = mav_client(px4)
        client.heartbeat()
        # mavlink_parameters.cpp: a PARAM_SET with the wrong type is refused
        client.conn.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 3.0, M.MAV_PARAM_TYPE_INT32)
        client.wait_text("[pm] param types mismatch param: MPC_XY_CRUISE")
        assert px4.params.get("MPC_XY_CRUISE") == 5.0
        client.conn.mav.param_request_read_send(1, 1, b"", 5000)
        client.wait_text("[pm] unknown param ID: 5000")
        h1 = _read(client, b"_HASH_CHECK")
        assert (h1.param_type, h1.param_index) == (M.MAV_PARAM_TYPE_UINT32, 65535)
        px4.params.set("MPC_XY_CRUISE", 4.0)
        assert _read(client, b"_HASH_CHECK").param_value != h1.param_value  # tracks values
    finally:
        px4.stop()

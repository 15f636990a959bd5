"""Link pieces without an autopilot: mode decoding, tlog format, MAVSDK URLs, identity."""

from __future__ import annotations

import struct
import time

import pytest
from pymavlink import mavutil

from mavtraj.errors import InvalidInputError
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import COMPANION_COMPONENT_ID, MavlinkLink, px4_mode_name
from mavtraj.link.tlog import TlogWriter

M = mavutil.mavlink


@pytest.mark.parametrize(
    ("custom_mode", "name"),
    [
        (0x60000, "OFFBOARD"),
        (0x30000, "POSCTL"),
        (0x03040000, "AUTO.LOITER"),
        (0x06040000, "AUTO.LAND"),
    ],
)
def test_px4_custom_mode_names(custom_mode, name):
    # PX4: main mode in bits 16-23, sub mode in bits 24-31 (px4_custom_mode.h)
    assert px4_mode_name(custom_mode) == name


def test_companion_identity_constants():
    assert COMPANION_COMPONENT_ID == M.MAV_COMP_ID_ONBOARD_COMPUTER == 191


def test_tlog_is_timestamp_plus_raw_message(tmp_path):
    path = tmp_path / "x.tlog"
    w = TlogWriter(path)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
    msg = mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 4)
    raw = msg.pack(mav)
    w.write(raw, unix_time_s=1700000000.25)
    w.close()
    data = path.read_bytes()
    assert struct.unpack(">Q", data[:8])[0] == 1700000000250000
    assert data[8:] == raw
    back = mavutil.mavlink_connection(str(path))
    got = back.recv_match(type="HEARTBEAT")
    assert got.type == M.MAV_TYPE_ONBOARD_CONTROLLER and got.get_srcComponent() == 191
    back.close()


def test_link_validates_its_arguments():
    with pytest.raises(InvalidInputError, match="clock_mode"):
        MavlinkLink("udpout:127.0.0.1:9", clock_mode="sundial")
    with pytest.raises(InvalidInputError, match="system_id"):
        MavlinkLink("udpout:127.0.0.1:9", system_id=0)


def test_link_heartbeats_as_onboard_computer_before_identifying():
    # a raw UDP peer sees our HEARTBEATs: 1 Hz, ONBOARD_CONTROLLER, component 191
    peer = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    port = peer.port.getsockname()[1]
    link = MavlinkLink(f"udpout:127.0.0.1:{port}", AutopilotKind.PX4)
    link.connect()
    try:
        hb = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
        assert hb is not None
        assert hb.type == M.MAV_TYPE_ONBOARD_CONTROLLER
        assert hb.autopilot == M.MAV_AUTOPILOT_INVALID
        assert hb.get_srcComponent() == 191
        t0 = time.monotonic()
        hb2 = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
        assert hb2 is not None and 0.5 < time.monotonic() - t0 < 1.6
        h = link.health()
        assert h.heartbeat_age_s == float("inf")  # never heard the autopilot
    finally:
        link.close()
        peer.close()

"""PX4-SITL-style wiring: the mock runs as its own process (`python -m sitl_mocks px4`) and
sends to a UDP port mavtraj listens on (`--connect udpin:...`), like SITL's port 14540."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

from tests.integration.test_fly_support import FINAL_POSITION_M, RMS_TRACKING_M


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def arm_commands_in_tlog(path) -> list[float]:
    """param1 of every MAV_CMD_COMPONENT_ARM_DISARM mavtraj sent in a recorded flight."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match(type="COMMAND_LONG")) is not None:
        if (
            m.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
            and m.get_srcComponent() == 191
        ):
            out.append(m.param1)
    log.close()
    return out


def test_mavtraj_fly_process_against_mock_process(tmp_path):
    tlog = tmp_path / "flight.tlog"
    port = _free_udp_port()
    env = dict(os.environ)
    mock = subprocess.Popen(
        [sys.executable, "-m", "sitl_mocks", "px4", "--link", f"udpout:127.0.0.1:{port}",
         "--speedup", "4", "--ready-delay", "1", "--quiet"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        time.sleep(0.3)
        fly = subprocess.run(
            [sys.executable, "-m", "mavtraj", "fly", "--connect", f"udpin:127.0.0.1:{port}",
             "--autopilot", "px4", "--to", "5,-2,-4", "--arm", "--max-speed", "4", "--json",
             "--record", str(tlog)],
            env=env, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        mock.terminate()
        mock.wait(timeout=10)
    assert fly.returncode == 0, fly.stderr
    s = json.loads(fly.stdout)
    assert s["status"] == "ok"
    assert s["final_position_error_m"] <= FINAL_POSITION_M
    assert s["rms_tracking_error_m"] <= RMS_TRACKING_M
    # the arm audit of a flight in another process: asked to arm (--arm), it armed once
    assert arm_commands_in_tlog(tlog) == [1.0]

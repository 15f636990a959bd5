"""``python -m sitl_mocks``: prints its link, serves MAVLink, exits 0 on SIGINT/SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

from sitl_mocks.__main__ import main

ROOT = Path(__file__).resolve().parents[2]
M = mavutil.mavlink


def _spawn(*args: str) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.Popen(
        [sys.executable, "-m", "sitl_mocks", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_px4_cli_serves_and_exits_cleanly(sig: signal.Signals) -> None:
    proc = _spawn("px4", "--link", "udpin:127.0.0.1:0", "--speedup", "4", "--ready-delay", "0.5")
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.startswith("px4 mock: link udpin:127.0.0.1:")
        port = int(first.rsplit(":", 1)[1])
        status = proc.stdout.readline()
        assert "mode=HOLD" in status and "armed=False" in status
        client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=245)
        try:
            client.mav.heartbeat_send(
                M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            hb = client.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0)
            assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_PX4
        finally:
            client.close()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10.0)
        assert proc.returncode == 0, err
        assert "stopped" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_ardupilot_cli_over_tcp_with_a_scheduled_fault() -> None:
    proc = _spawn("ardupilot", "--link", "tcpin:127.0.0.1:0", "--speedup", "4", "--quiet",
                  "--fault", "pilot_takeover@1:mode=LOITER", "--wind", "1,0,0")  # fmt: skip
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        port = int(first.rsplit(":", 1)[1])
        client = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=245)
        try:
            hb = client.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0)
            assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
            hb = client.recv_match(
                type="HEARTBEAT", blocking=True, timeout=5.0,
                condition="HEARTBEAT.custom_mode == 5",
            )  # fmt: skip
            assert hb is not None  # LOITER after the scheduled takeover
        finally:
            client.close()
        proc.terminate()
        proc.communicate(timeout=10.0)
        assert proc.returncode == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_cli_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["px4", "--link", "udpin:192.0.2.1:14540"]) == 2
    assert "loopback" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["px4", "--fault", "meteor@3"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main(["ardupilot", "--wind", "1,2"])


def test_mock_process_api_with_faults_round_trips_through_the_cli() -> None:
    from sitl_mocks import Faults, MockOptions, MockProcess, ScheduledFault

    opts = MockOptions(speedup=4.0, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    faults = Faults(schedule=(ScheduledFault(1.0, "pilot_takeover", mode="POSCTL"),))
    with MockProcess("px4", options=opts, faults=faults) as proc:
        assert proc.link_description.startswith("udpin:127.0.0.1:")
        client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{proc.port}", source_system=245)
        try:
            client.mav.heartbeat_send(
                M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            hb = client.recv_match(
                type="HEARTBEAT", blocking=True, timeout=5.0,
                condition=f"HEARTBEAT.custom_mode == {3 << 16}",
            )  # fmt: skip
            assert hb is not None  # POSCTL after the scheduled pilot takeover
            assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED  # started airborne, armed
        finally:
            client.close()
    assert proc.stop() == 0


def test_mock_process_reports_a_start_failure() -> None:
    from sitl_mocks import MockConfigError, MockOptions, MockProcess

    with pytest.raises(MockConfigError, match="loopback"):
        MockProcess("px4", link="udpin:192.0.2.1:1", options=MockOptions()).start()

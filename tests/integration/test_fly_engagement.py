"""Engagement failures and in-flight aborts on the PX4 mock: a clear error, a distinct
non-zero exit, and no setpoint stream left running."""

from __future__ import annotations

import socket

import pytest

from mavtraj.cli import main
from mavtraj.errors import AutopilotMismatchError, EngagementError, LinkTimeoutError
from mavtraj.fly import EXIT_LINK_LOST, EXIT_PILOT_TAKEOVER, EXIT_REFUSED, FlyOptions, fly
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import MavlinkLink
from sitl_mocks import Faults, MockOptions, Px4Mock
from tests.integration.test_fly_support import (
    CASE1_NED,
    SPEEDUP,
    after_sim_s,
    no_stream_threads,
    px4_link,
    run,
    setpoints_stopped,
)

HOVER = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))


def fly_cli(mock, *extra):
    return main(
        ["fly", "--connect", f"udpout:127.0.0.1:{mock.port}", "--autopilot", "px4",
         "--to", "3,0,-4", "--max-speed", "4", *extra]
    )  # fmt: skip


def test_offboard_refused(capsys):
    with Px4Mock(options=MockOptions(speedup=SPEEDUP), faults=Faults(refuse_mode=True)) as mock:
        assert fly_cli(mock, "--arm") == EXIT_REFUSED
        err = capsys.readouterr().err
        assert "engagement refused" in err and "DENIED" in err and "Mode change denied" in err
        assert setpoints_stopped(mock) and no_stream_threads()
        assert not mock.truth().armed


def test_arming_denied(capsys):
    with Px4Mock(options=MockOptions(speedup=SPEEDUP), faults=Faults(refuse_arm=True)) as mock:
        assert fly_cli(mock, "--arm") == EXIT_REFUSED
        err = capsys.readouterr().err
        assert "arming refused" in err and "Arming denied" in err
        assert setpoints_stopped(mock) and no_stream_threads()
        assert mock.truth().mode == "HOLD"  # OFFBOARD was entered; handed back


def test_disarmed_without_arm_permission_never_arms(capsys):
    with Px4Mock(options=MockOptions(speedup=SPEEDUP)) as mock:
        assert fly_cli(mock) == EXIT_REFUSED
        assert "--arm" in capsys.readouterr().err
        assert mock.stats().get("setpoints", 0) == 0
        assert not mock.truth().armed


def test_wrong_autopilot_is_refused_before_anything_is_sent():
    with Px4Mock(options=MockOptions(speedup=SPEEDUP)) as mock:
        link = MavlinkLink(f"udpout:127.0.0.1:{mock.port}", AutopilotKind.ARDUPILOT)
        with pytest.raises(AutopilotMismatchError, match="identifies as px4"):
            run(link, goal_position_m=(1.0, 0.0, -2.0))
        assert mock.stats().get("setpoints", 0) == 0
        assert not mock.truth().armed
        assert no_stream_threads()


def test_wrong_autopilot_cli_exit_code(capsys):
    with Px4Mock(options=MockOptions(speedup=SPEEDUP)) as mock:
        rc = main(["fly", "--connect", f"udpout:127.0.0.1:{mock.port}", "--autopilot",
                   "ardupilot", "--to", "1,0,-2", "--arm"])  # fmt: skip
        assert rc == EXIT_REFUSED
        assert "identifies as px4" in capsys.readouterr().err


def test_silent_autopilot_times_out(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:  # receives, never answers
        sink.bind(("127.0.0.1", 0))
        port = sink.getsockname()[1]
        link = MavlinkLink(f"udpout:127.0.0.1:{port}", AutopilotKind.PX4)
        with pytest.raises(LinkTimeoutError, match="no autopilot HEARTBEAT"):
            fly(link, FlyOptions((1.0, 0.0, -2.0), vehicle=CASE1_NED, identify_timeout_s=0.5))
        link.close()
        rc = main(["fly", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "px4",
                   "--to", "1,0,-2", "--identify-timeout", "0.5"])  # fmt: skip
        assert rc == EXIT_LINK_LOST
        assert "no autopilot HEARTBEAT" in capsys.readouterr().err
        assert no_stream_threads()


@pytest.mark.parametrize(
    "argv",
    [
        ["--to", "1,2"],
        ["--to", "1,2,nan"],
        ["--to", "1,0,-2", "--rate", "5"],
        ["--to", "1,0,-2", "--backend", "mavsdk", "--record", "x.tlog"],
        ["--to", "1,0,-2", "--vehicle", "no/such/profile.toml"],
    ],
    ids=["short-goal", "nan-goal", "rate-too-low", "mavsdk-record", "missing-profile"],
)
def test_bad_input_exit_2(argv, capsys):
    rc = main(["fly", "--connect", "udpout:127.0.0.1:9", "--autopilot", "px4", *argv])
    assert rc == 2
    assert "mavtraj fly:" in capsys.readouterr().err


def test_pilot_takeover_is_respected():
    with Px4Mock(options=HOVER) as mock:
        link = px4_link(mock)
        r = run(link, goal_position_m=(10.0, 0.0, -5.0), duration_s=12.0,
                on_phase=after_sim_s(mock, 1.0, mock.inject, "pilot_takeover"))  # fmt: skip
        assert r.summary["status"] == "pilot_takeover"
        assert r.exit_code == EXIT_PILOT_TAKEOVER
        assert setpoints_stopped(mock) and no_stream_threads()
        assert mock.truth().mode == "POSCTL"  # we commanded nothing after the pilot's switch


def test_lost_link_aborts():
    with Px4Mock(options=HOVER) as mock:
        link = px4_link(mock)
        r = run(link, goal_position_m=(10.0, 0.0, -5.0), duration_s=40.0,
                on_phase=after_sim_s(mock, 1.0, mock.inject, "link_cut"))  # fmt: skip
        assert r.summary["status"] == "link_lost"
        assert r.exit_code == EXIT_LINK_LOST
        assert no_stream_threads()


def test_engagement_error_is_an_engagement_error():
    assert issubclass(AutopilotMismatchError, EngagementError)

"""The MAVSDK backend flies the PX4 mock the same (real time: MAVSDK runs on the wall clock)."""

from __future__ import annotations

import time

import pytest

from sitl_mocks import Faults, MockOptions, Px4Mock

pytest.importorskip("mavsdk")

from mavtraj.errors import EngagementError
from mavtraj.link.mavsdk_link import MavsdkLink, mavsdk_url
from tests.integration.test_fly_support import (
    assert_bounds,
    no_stream_threads,
    run,
    setpoints_stopped,
)

pytestmark = [pytest.mark.mavsdk, pytest.mark.realtime]


def test_url_translation():
    assert mavsdk_url("udpout:127.0.0.1:14540") == "udpout://127.0.0.1:14540"
    assert mavsdk_url("udpin:0.0.0.0:14540") == "udpin://0.0.0.0:14540"
    assert mavsdk_url("tcp:127.0.0.1:5760") == "tcpout://127.0.0.1:5760"
    assert mavsdk_url("/dev/ttyACM0", 921600) == "serial:///dev/ttyACM0:921600"


def test_mavsdk_backend_from_the_ground_and_stops_its_resend():
    with Px4Mock(options=MockOptions(speedup=1.0)) as mock:
        link = MavsdkLink(f"udpout:127.0.0.1:{mock.port}")
        r = run(link, goal_position_m=(4.0, 1.0, -3.0), max_speed_m_s=4.0, takeoff_alt_m=2.0)
        assert_bounds(r)
        # no PARAM client in this backend: planned at PX4's stock envelope, and said so
        src = r.summary["limits"]["max_horizontal_accel_m_s2"]["source"]
        assert src == "stock (backend has no PARAM client):MPC_ACC_HOR"
        assert mock.truth().mode == "HOLD"  # Offboard.stop(): explicit hand-over
        # MAVSDK's own 20 Hz resend is over, too: nothing arrives any more
        assert setpoints_stopped(mock, settle_s=0.5) and no_stream_threads()
        time.sleep(1.2)
        assert mock.truth().mode == "HOLD"


def test_mavsdk_offboard_refused_leaves_no_resend_running():
    with Px4Mock(options=MockOptions(speedup=1.0), faults=Faults(refuse_mode=True)) as mock:
        link = MavsdkLink(f"udpout:127.0.0.1:{mock.port}")
        with pytest.raises(EngagementError, match="refused"):
            run(link, goal_position_m=(1.0, 0.0, -2.0))
        # MAVSDK had been resending since the first set_*; destroying Offboard ended it
        assert setpoints_stopped(mock, settle_s=0.5) and no_stream_threads()
        assert not mock.truth().armed

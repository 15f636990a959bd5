"""MAVSDK backend arming right after boot: PX4's TEMPORARILY_REJECTED reaches MAVSDK users as
COMMAND_DENIED; the backend retries it like the pymavlink backend (issue 8, item 7).

Real time (MAVSDK's own timeouts run on the wall clock); the PX4 mock's pre-arm delay is long
enough that the first attempt is refused whatever the machine's load.
"""

from __future__ import annotations

import pytest

from mavtraj.errors import EngagementError
from sitl_mocks import Faults, MockOptions, Px4Mock

pytest.importorskip("mavsdk")
from mavtraj.link.mavsdk_link import MavsdkLink

pytestmark = [pytest.mark.mavsdk, pytest.mark.realtime]

ARM_CMD = "cmd_400"  # MAV_CMD_COMPONENT_ARM_DISARM, counted by the mock


def test_arming_before_the_prearm_checks_pass_is_retried_until_armed() -> None:
    with Px4Mock(options=MockOptions(ready_delay_s=6.0)) as mock:
        link = MavsdkLink(f"udpout:127.0.0.1:{mock.port}")
        try:
            link.identify(10.0)
            assert not mock.ready  # the first attempt meets "Resolve system health failures"
            link.arm(timeout_s=15.0)
            assert mock.truth().armed
            assert link.state().armed
            assert mock.stats()[ARM_CMD] >= 2  # refused at least once, then armed
        finally:
            link.close()


def test_a_denied_arming_still_fails_with_an_engagement_error() -> None:
    with Px4Mock(faults=Faults(refuse_arm=True)) as mock:
        link = MavsdkLink(f"udpout:127.0.0.1:{mock.port}")
        try:
            link.identify(10.0)
            with pytest.raises(EngagementError, match=r"arming refused \(MAVSDK\): COMMAND_DENIED"):
                link.arm(timeout_s=1.6)
            assert not mock.truth().armed
            assert mock.stats()[ARM_CMD] >= 2  # DENIED looks like TEMPORARILY_REJECTED: retried
        finally:
            link.close()

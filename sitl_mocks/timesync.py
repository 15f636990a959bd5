# mypy: disable-error-code="no-any-return"
"""Time-sync microservice: TIMESYNC answers and SYSTEM_TIME, on the sim boot clock.

TIMESYNC with tc1 = 0 is a request: answered with tc1 = the boot clock in ns and ts1
echoed (MAVLink time-sync protocol, as PX4 ``timesync.cpp`` and ArduPilot
``GCS_Common.cpp`` handle_timesync do). SYSTEM_TIME carries the wall-clock epoch at start
plus sim time (µs) and time_boot_ms.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl_mocks.base import MockAutopilot

__all__ = ["TimeSyncService"]


class TimeSyncService:
    HANDLES = ("TIMESYNC",)

    def __init__(self, mock: MockAutopilot) -> None:
        self.mock = mock

    def on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            now_ns = round(self.mock.now() * 1e9)
            self.mock.send(self.mock.m.MAVLink_timesync_message(now_ns, msg.ts1))

    def msg_system_time(self) -> Any:
        mock = self.mock
        return mock.m.MAVLink_system_time_message(
            int((mock._epoch0_s + mock.sim_time_s()) * 1e6), mock.boot_time_ms()
        )

# mypy: disable-error-code="no-any-return"
"""Heartbeat/identity microservice: HEARTBEAT out, the client's HEARTBEAT in, PING.

HEARTBEAT: MAV_TYPE_QUADROTOR, the personality's MAV_AUTOPILOT, base_mode with
CUSTOM_MODE_ENABLED (+ SAFETY_ARMED, + the personality's flags), custom_mode and
system_status from the personality. PING with target_system 0 (a request) is answered
with the same time_usec and seq, addressed to the sender (PX4 ``mavlink_receiver.cpp``
handle_message_ping; ArduPilot answers PING in ``GCS_Common.cpp`` the same way).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl_mocks.base import MockAutopilot

__all__ = ["IdentityService"]


class IdentityService:
    HANDLES = ("HEARTBEAT", "PING")

    def __init__(self, mock: MockAutopilot) -> None:
        self.mock = mock

    def on_heartbeat(self, msg: Any) -> None:
        mock = self.mock
        mock._last_client_hb_s = mock.sim_time_s()
        mock._client_sysid = msg.get_srcSystem()
        mock._client_compid = msg.get_srcComponent()
        mock._on_client_heartbeat(msg)

    def on_ping(self, msg: Any) -> None:
        if msg.target_system != 0 or msg.target_component != 0:
            return  # a reply to someone's ping, not a request
        self.mock.count("pings")
        self.mock.send(
            self.mock.m.MAVLink_ping_message(
                msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def msg_heartbeat(self) -> Any:
        mock = self.mock
        m = mock.m
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mock._base_mode_extra()
        if mock.armed:
            base |= m.MAV_MODE_FLAG_SAFETY_ARMED
        return m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR,
            mock._mav_autopilot(),
            base,
            mock._custom_mode(),
            mock._system_status(),
            3,
        )

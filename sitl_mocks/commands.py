# mypy: disable-error-code="no-any-return"
"""Command microservice: COMMAND_LONG / COMMAND_INT -> handler -> COMMAND_ACK.

Both messages are decoded into one :class:`Command` (COMMAND_INT x/y as degE7 integers
for global frames, its frame kept; COMMAND_LONG gets ``frame = None`` and the personality
decides what its location means: PX4 treats param7 as AMSL, ArduPilot converts a
COMMAND_LONG with a location to COMMAND_INT with MAV_FRAME_GLOBAL_RELATIVE_ALT,
``GCS_Common.cpp`` convert_COMMAND_LONG_to_COMMAND_INT). Commands for another system or
component are ignored. Handlers are found in this order: one registered by a service
(``register``), the generic ones here (message intervals, REQUEST_MESSAGE, capabilities,
home, reboot), then the personality's ``_handle_command``. A handler returns a MAV_RESULT
(acked here) or None (it acked itself).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl_mocks.base import MockAutopilot

__all__ = ["Command", "CommandService", "iparam"]


@dataclass(frozen=True, slots=True)
class Command:
    """A decoded command. ``p`` is param1..param7 (COMMAND_INT x/y as deg, z as sent).

    ``frame`` is COMMAND_INT's frame, None for COMMAND_LONG; ``x_int``/``y_int`` are
    COMMAND_INT's raw x/y (degE7 for global frames).
    """

    msg: Any
    command: int
    p: tuple[float, float, float, float, float, float, float]
    frame: int | None = None
    x_int: int = 0
    y_int: int = 0

    @property
    def lat_lon_deg(self) -> tuple[float, float]:
        if self.frame is not None:
            return self.x_int / 1e7, self.y_int / 1e7
        return self.p[4], self.p[5]


Handler = Callable[[Command], int | None]


def iparam(x: float, default: int = 0) -> int:
    """A command parameter as an int; NaN/inf (MAVSDK sends NaN for unused) -> default."""
    return round(x) if math.isfinite(x) else default


class CommandService:
    HANDLES = ("COMMAND_LONG", "COMMAND_INT")

    def __init__(self, mock: MockAutopilot) -> None:
        self.mock = mock
        self.handlers: dict[int, Handler] = {}
        m = mock.m
        for cmd, h in (
            (m.MAV_CMD_SET_MESSAGE_INTERVAL, self._set_message_interval),
            (m.MAV_CMD_GET_MESSAGE_INTERVAL, self._get_message_interval),
            (m.MAV_CMD_REQUEST_MESSAGE, self._request_message),
            (m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, self._request_capabilities),
            (m.MAV_CMD_GET_HOME_POSITION, self._get_home_position),
            (m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, self._reboot),
        ):
            self.handlers[cmd] = h

    def register(self, command: int, handler: Handler) -> None:
        self.handlers[command] = handler

    # --- decoding ---
    def on_command_long(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self.dispatch(Command(msg, msg.command, p))

    def on_command_int(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        local = msg.frame in (
            self.mock.m.MAV_FRAME_LOCAL_NED,
            self.mock.m.MAV_FRAME_LOCAL_OFFSET_NED,
        )
        x = float(msg.x) if local else msg.x / 1e7
        y = float(msg.y) if local else msg.y / 1e7
        p = (msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z)
        self.dispatch(Command(msg, msg.command, p, msg.frame, msg.x, msg.y))

    def dispatch(self, cmd: Command) -> None:
        mock = self.mock
        mock.count("commands")
        mock.count(f"cmd_{cmd.command}")
        if cmd.command in (mock.m.MAV_CMD_SET_MESSAGE_INTERVAL, mock.m.MAV_CMD_REQUEST_MESSAGE):
            mock.count(f"cmd_{cmd.command}_msg_{iparam(cmd.p[0])}")
        handler = self.handlers.get(cmd.command)
        if handler is not None:
            result = handler(cmd)
        else:
            result = mock._handle_command(cmd.msg, cmd.command, cmd.p, cmd)
        if result is not None:
            mock.ack(cmd.msg, cmd.command, result)

    # --- generic commands ---
    def _set_message_interval(self, cmd: Command) -> int:
        return self.mock.telemetry.set_interval(iparam(cmd.p[0]), cmd.p[1])

    def _get_message_interval(self, cmd: Command) -> int | None:
        mock = self.mock
        msg_id = iparam(cmd.p[0])
        mock.ack(cmd.msg, cmd.command, mock.m.MAV_RESULT_ACCEPTED)
        mock.send(
            mock.m.MAVLink_message_interval_message(msg_id, mock.telemetry.interval_us(msg_id))
        )
        return None

    def _request_message(self, cmd: Command) -> int | None:
        mock = self.mock
        msg_id = iparam(cmd.p[0])
        ok = mock.telemetry.can_send(msg_id)
        mock.ack(
            cmd.msg,
            cmd.command,
            mock.m.MAV_RESULT_ACCEPTED if ok else mock.m.MAV_RESULT_UNSUPPORTED,
        )
        mock.telemetry.send_once(msg_id)
        return None

    def _request_capabilities(self, cmd: Command) -> int | None:
        mock = self.mock
        mock.ack(cmd.msg, cmd.command, mock.m.MAV_RESULT_ACCEPTED)
        mock.telemetry.send_once(mock.m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        return None

    def _get_home_position(self, cmd: Command) -> int | None:
        mock = self.mock
        mock.ack(cmd.msg, cmd.command, mock.m.MAV_RESULT_ACCEPTED)
        mock.telemetry.send_once(mock.m.MAVLINK_MSG_ID_HOME_POSITION)
        return None

    def _reboot(self, cmd: Command) -> int | None:
        mock = self.mock
        m = mock.m
        if iparam(cmd.p[0]) != 1:
            return m.MAV_RESULT_UNSUPPORTED
        if mock.armed:
            return m.MAV_RESULT_DENIED
        mock.ack(cmd.msg, cmd.command, m.MAV_RESULT_ACCEPTED)
        mock.flush()
        mock._begin_reboot()
        return None

"""Shared fixtures for integration tests against the sitl_mocks autopilots.

``mav_client(mock)`` gives a pymavlink client connected over real loopback sockets to a
started mock (UDP for udpin mocks, TCP for tcpin mocks), with helpers that pump a
manual-clock mock while waiting, so tests stay deterministic.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink import mavutil

M = mavutil.mavlink


class MavClient:
    """A pymavlink peer of a mock; every received message is kept in ``.received``."""

    def __init__(self, mock: Any, source_system: int = 245, source_component: int = 191) -> None:
        self.mock = mock
        kind = mock.link_description.split(":", 1)[0]
        url = f"udpout:127.0.0.1:{mock.port}" if kind == "udpin" else f"tcp:127.0.0.1:{mock.port}"
        dialect = "ardupilotmega" if mock.AUTOPILOT_NAME == "ardupilot" else "common"
        self.conn = mavutil.mavlink_connection(
            url, source_system=source_system, source_component=source_component, dialect=dialect
        )
        self.received: list[Any] = []

    def close(self) -> None:
        self.conn.close()

    def drain(self) -> list[Any]:
        out = []
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
        self.received.extend(out)
        return out

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(
            M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0
        )

    def command(self, command: int, *params: float) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.conn.mav.command_long_send(1, 1, command, 0, *p)

    def setpoint(
        self,
        pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
        vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
        acc: tuple[float, float, float] = (0.0, 0.0, 0.0),
        type_mask: int | None = None,
        frame: int = M.MAV_FRAME_LOCAL_NED,
        yaw: float = 0.0,
    ) -> None:
        mask = (
            type_mask
            if type_mask is not None
            else M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        )
        self.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, frame, mask, *pos, *vel, *acc, yaw, 0.0
        )

    def pump(self, dt_s: float) -> list[Any]:
        """Advance a manual-clock mock by dt_s (or sleep for a threaded one) and drain.

        Drains every 0.1 s: a loopback UDP socket's buffer holds only ~200 datagrams.
        """
        out: list[Any] = []
        left = dt_s
        while left > 1e-9:
            step = min(left, 0.1)
            if self.mock.manual_clock:
                self.mock.advance(step)
            else:
                time.sleep(step)
            out.extend(self.drain())
            left -= step
        return out

    def wait_msg(
        self,
        mtype: str,
        predicate: Callable[[Any], bool] = lambda m: True,
        timeout_s: float = 5.0,
        step_s: float = 0.01,
        each_step: Callable[[], None] | None = None,
    ) -> Any:
        """Wait (sim time for manual clock, wall time otherwise) for a matching message."""
        waited = 0.0
        while waited <= timeout_s:
            for msg in self.drain():
                if msg.get_type() == mtype and predicate(msg):
                    return msg
            if each_step is not None:
                each_step()
            if self.mock.manual_clock:
                self.mock.advance(step_s)
            else:
                time.sleep(step_s)
            waited += step_s
        raise AssertionError(f"no {mtype} matching within {timeout_s} s")

    def wait_ack(self, command: int, timeout_s: float = 2.0) -> Any:
        return self.wait_msg("COMMAND_ACK", lambda m: m.command == command, timeout_s)

    def texts(self) -> list[str]:
        """All STATUSTEXT received so far, MAVLink 2 chunks (same non-zero id) joined."""
        self.drain()
        out: list[str] = []
        last_id = 0
        for m in self.received:
            if m.get_type() != "STATUSTEXT":
                continue
            if m.id != 0 and m.id == last_id and m.chunk_seq > 0:
                out[-1] += m.text
            else:
                out.append(m.text)
            last_id = m.id
        return out

    def wait_text(self, fragment: str, timeout_s: float = 5.0) -> str:
        """Wait for a (reassembled) STATUSTEXT containing ``fragment``."""
        waited = 0.0
        while waited <= timeout_s:
            for text in self.texts():
                if fragment in text:
                    return text
            self.pump(0.01)
            waited += 0.01
        raise AssertionError(f"no STATUSTEXT with {fragment!r} within {timeout_s} s")


@pytest.fixture
def mav_client() -> Iterator[Callable[..., MavClient]]:
    """Factory: ``client = mav_client(mock)``; clients are closed after the test."""
    clients: list[MavClient] = []

    def make(mock: Any, **kw: Any) -> MavClient:
        client = MavClient(mock, **kw)
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.close()


@pytest.fixture(autouse=True, scope="session")
def _prompt_gil_handoff() -> Iterator[None]:
    """As ``mavtraj fly`` does: hand the GIL over within 1 ms, so the setpoint thread is not
    held up 5 ms by the in-process mock's simulation thread."""
    from mavtraj.fly_cli import GIL_SWITCH_INTERVAL_S

    old = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    yield
    sys.setswitchinterval(old)


# ------------------------------------------------------------------ arm audit (issue 7)
MAV_CMD_COMPONENT_ARM_DISARM = 400
ARM_AUDIT: list[tuple[str, int, bool]] = []  # (test, arm commands the mocks got, allowed)


@pytest.fixture(autouse=True)
def _arm_audit(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Every mock flight of the flight tests (``test_fly_*``): the mocks count each
    MAV_CMD_COMPONENT_ARM_DISARM(1) they receive (mock side: what reached the autopilot over
    the socket), and a test whose flights were not given ``arm`` must have sent none."""
    if not request.node.module.__name__.rsplit(".", 1)[-1].startswith("test_fly_"):
        yield
        return
    from mavtraj import fly as fly_module
    from sitl_mocks.commands import CommandService

    arms: list[int] = []
    allowed: list[bool] = []
    orig_dispatch = CommandService.dispatch  # every COMMAND_LONG/INT a mock receives
    orig_init = fly_module._Flight.__init__

    def dispatch(self: Any, cmd: Any) -> None:
        if cmd.command == MAV_CMD_COMPONENT_ARM_DISARM and cmd.p and cmd.p[0] == 1.0:
            arms.append(1)
        orig_dispatch(self, cmd)

    def init(self: Any, link: Any, opts: Any) -> None:
        allowed.append(bool(opts.arm))
        orig_init(self, link, opts)

    monkeypatch.setattr(CommandService, "dispatch", dispatch)
    monkeypatch.setattr(fly_module._Flight, "__init__", init)
    yield
    ARM_AUDIT.append((request.node.nodeid, len(arms), any(allowed)))
    assert not arms or any(allowed), (
        f"{len(arms)} arm command(s) reached a mock although no flight of this test was "
        "allowed to arm"
    )

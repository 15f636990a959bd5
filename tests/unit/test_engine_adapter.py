"""The fly() adapter's request checks (arming policy, readiness, whole-plan geofence) against a
stub link: everything here is refused before anything flies. Its flights are tested on the
mocks in tests/integration/test_daemon_e2e.py and test_daemon_flight.py."""

from __future__ import annotations

import threading

import pytest

from mavtraj.clock import WallClock
from mavtraj.daemon.config import DaemonConfig, LinkConfig
from mavtraj.daemon.engine_adapter import FlyAdapterEngine
from mavtraj.daemon.engine_api import (
    Engine,
    EnginePolicy,
    EngineState,
    GotoRequest,
    RequestRefused,
    StateChanged,
    Waypoint,
)
from mavtraj.daemon.geofence import Geofence
from mavtraj.errors import ConfigError
from mavtraj.link.base import (
    AutopilotIdentity,
    AutopilotKind,
    AutopilotLink,
    LandedState,
    LinkHealth,
    VehicleState,
)
from tests.unit.test_daemon_server import FakeEngine


class StubLink(AutopilotLink):
    """An autopilot that is always there, in the air at ``position`` (commands unsupported)."""

    def __init__(self, position=(0.0, 0.0, -2.0), velocity=(0.0, 0.0, 0.0), armed=True):
        self.position, self.velocity, self.armed = position, velocity, armed

    def connect(self):
        pass

    def identify(self, timeout_s):
        return AutopilotIdentity(AutopilotKind.PX4, 1, 1, 12, 2)

    def wait_ready(self, timeout_s):
        return self.state()

    def state(self):
        return VehicleState(self.position, self.velocity, 1.0, 1.0, 0.0, "HOLD", 0, False,
                            self.armed, LandedState.IN_AIR if self.armed else
                            LandedState.ON_GROUND, 1.0)  # fmt: skip

    def health(self):
        return LinkHealth(0.1, 0.02, 1.0, 50.0, 0)

    def clock(self):
        return WallClock()

    def send_setpoint(self, sp):
        raise AssertionError("nothing may fly in these tests")

    def set_mode(self, mode, timeout_s):
        raise AssertionError("nothing may fly in these tests")

    def arm(self, timeout_s):
        raise AssertionError("never armed in these tests")

    def takeoff(self, altitude_m, timeout_s):
        raise AssertionError("nothing may fly in these tests")

    def close(self):
        pass

    @property
    def kind(self):
        return AutopilotKind.PX4


def started(cfg: DaemonConfig, link: StubLink) -> FlyAdapterEngine:
    eng = FlyAdapterEngine(cfg, link_factory=lambda c: link)
    idle = threading.Event()
    eng.subscribe(lambda ev: isinstance(ev, StateChanged) and ev.state is EngineState.IDLE
                  and idle.set())  # fmt: skip
    eng.start()
    assert idle.wait(30), "the adapter never became idle with a present autopilot"
    return eng


def goto(*ned, arm=False, **kw):
    return GotoRequest(tuple(Waypoint(position_ned_m=p, **kw) for p in ned), arm=arm)


@pytest.fixture
def cfg():
    return DaemonConfig(geofence=Geofence(radius_m=20.0, floor_m=0.0, ceiling_m=6.0))


def test_both_engines_satisfy_the_protocol(cfg):
    assert isinstance(FakeEngine(), Engine)
    assert isinstance(FlyAdapterEngine(cfg, link_factory=lambda c: StubLink()), Engine)


def test_refused_while_waiting_for_the_autopilot(cfg):
    eng = FlyAdapterEngine(cfg, link_factory=lambda c: StubLink())  # not started
    with pytest.raises(RequestRefused) as ei:
        eng.submit(goto((1.0, 0.0, -2.0)))
    assert ei.value.code == "not_ready"
    assert eng.status().state is EngineState.WAITING_FOR_AUTOPILOT


def test_arming_needs_the_request_and_the_config(cfg):
    eng = started(cfg, StubLink(armed=False))
    try:
        with pytest.raises(RequestRefused) as ei:
            eng.submit(goto((1.0, 0.0, -2.0), arm=True))
        assert (ei.value.code, ei.value.field_name) == ("arming_not_allowed", "arm")
        with pytest.raises(RequestRefused) as ei:
            eng.submit(goto((1.0, 0.0, -2.0), arm=False))
        assert ei.value.code == "disarmed"
        eng.set_policy(EnginePolicy(allow_arm=True, fence=cfg.geofence))
        # now allowed: but the goal's plan from the take-off point leaves the 6 m ceiling
        with pytest.raises(RequestRefused) as ei:
            eng.submit(goto((0.0, 0.0, -7.0), arm=True))
        assert ei.value.code == "geofence" and "above_ceiling" in ei.value.message
    finally:
        eng.shutdown(10)


def test_a_plan_leaving_the_fence_between_inside_goals_is_refused(cfg):
    # climbing at 15 m/s at 1 m: stopping at 5 m within 2 s overshoots the 6 m ceiling
    eng = started(cfg, StubLink(position=(0.0, 0.0, -1.0), velocity=(0.0, 0.0, -15.0)))
    try:
        assert cfg.geofence.check_point((0.0, 0.0, -5.0)) is None
        with pytest.raises(RequestRefused) as ei:
            eng.submit(goto((0.0, 0.0, -5.0), duration_s=2.0))
        assert ei.value.code == "geofence" and ei.value.field_name == "goals[0]"
        assert "the plan leaves the fence" in ei.value.message
        assert "at plan time" in ei.value.message
        # the second leg of a list is planned from the first goal (arriving at 10 m/s up)
        with pytest.raises(RequestRefused) as ei:
            eng.submit(GotoRequest((
                Waypoint(position_ned_m=(0.0, 0.0, -2.0), velocity_ned_m_s=(0.0, 0.0, -10.0)),
                Waypoint(position_ned_m=(0.0, 0.0, -5.0), duration_s=2.0))))  # fmt: skip
        assert ei.value.field_name == "goals[1]"
        assert "above_ceiling" in ei.value.message
        assert eng.status().plan_id is None  # nothing was queued
    finally:
        eng.shutdown(10)


def test_unsupported_link_options_refuse_to_start(tmp_path):
    with pytest.raises(ConfigError, match=r"link\.component_id = 42"):
        FlyAdapterEngine(DaemonConfig(link=LinkConfig(component_id=42)),
                         link_factory=lambda c: StubLink())  # fmt: skip
    key = tmp_path / "k"
    with pytest.raises(ConfigError, match="signing is not wired"):
        FlyAdapterEngine(DaemonConfig(link=LinkConfig(signing_key_file=key)),
                         link_factory=lambda c: StubLink())  # fmt: skip


def test_status_snapshot_and_notes(cfg):
    eng = started(cfg, StubLink())
    try:
        st = eng.status()
        assert st.state is EngineState.IDLE
        assert st.position_ned_m == (0.0, 0.0, -2.0)
        assert st.link["telemetry_rate_hz"] == 50.0
        assert any("adapter" in n for n in st.notes)
    finally:
        eng.shutdown(10)

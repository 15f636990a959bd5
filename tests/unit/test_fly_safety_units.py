"""Issue 7's pure pieces: floor and reach decisions, strict JSON, the signal guard, the stall
hold and bounded statistics of the stream, the tlog writer under a full disk, TimeSync's
reboot evidence, the UDP send-error trap, and the one place that arms."""

from __future__ import annotations

import math
import os
import re
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mavtraj.clock import ManualClock, TimeSync, WallClock
from mavtraj.errors import InvalidInputError, LinkError
from mavtraj.fly import (
    MAX_SAMPLES,
    FlyOptions,
    SignalGuard,
    _Flight,
    check_goal,
    floor_violation,
    ground_down_m,
    strict_json_value,
)
from mavtraj.link.base import LandedState, PositionSample, VehicleState
from mavtraj.link.mavlink_link import MavlinkLink, _SendErrorTrap, check_connection
from mavtraj.link.tlog import TlogWriter
from mavtraj.setpoints import HoldSource, Setpoint
from mavtraj.stream import INTERVAL_WINDOW, Streamer

ROOT = Path(__file__).resolve().parents[2]


def state(pos=(0.0, 0.0, -5.0), armed=True, landed=LandedState.IN_AIR):
    return VehicleState(pos, (0.0, 0.0, 0.0), 1.0, 1.0, 0.0, "OFFBOARD", 0, True, armed,
                        landed, 1.0)  # fmt: skip


# ------------------------------------------------------------------ floor and reach
def test_ground_reference_is_the_start_on_the_ground_and_home_in_the_air():
    assert ground_down_m(state((0, 0, 0.4), landed=LandedState.ON_GROUND), True) == 0.4
    assert ground_down_m(state((0, 0, -5.0)), False) == 0.0
    assert ground_down_m(state((0, 0, 3.0)), False) == 3.0  # flying below home: at least there


@pytest.mark.parametrize(
    ("goal", "ok"),
    [((10, 0, -5), True), ((10, 0, -1.0), True), ((10, 0, -0.99), False), ((10, 0, 5), False),
     ((999, 0, -5), True), ((1001, 0, -5), False), ((math.inf, 0, -5), False)],
)  # fmt: skip
def test_check_goal_floor_and_distance(goal, ok):
    opts = FlyOptions((1.0, 0.0, -2.0))
    if ok:
        check_goal(goal, (0.0, 0.0, -5.0), 0.0, opts)
    else:
        with pytest.raises(InvalidInputError, match=r"--allow-below|--max-distance"):
            check_goal(goal, (0.0, 0.0, -5.0), 0.0, opts)


def test_allow_below_skips_the_floor_but_not_the_distance():
    opts = FlyOptions((1.0, 0.0, -2.0), allow_below=True)
    check_goal((10, 0, 5), (0, 0, -5), 0.0, opts)
    with pytest.raises(InvalidInputError, match="--max-distance"):
        check_goal((5000, 0, -5), (0, 0, -5), 0.0, opts)


def test_floor_violation_allows_a_start_below_the_floor_but_never_lower():
    assert floor_violation(np.array([-3.0, -2.0, -1.5]), -1.0, -3.0) is None
    assert floor_violation(np.array([-3.0, -0.5, -1.5]), -1.0, -3.0) == -0.5
    assert floor_violation(np.array([-0.5, -0.6, -2.0]), -1.0, -0.5) is None  # starts low
    assert floor_violation(np.array([-0.5, -0.2, -2.0]), -1.0, -0.5) == -0.2
    assert floor_violation(np.array([-3.0, math.nan]), -1.0, -3.0) is not None


@pytest.mark.parametrize(
    "kw",
    [{"identify_timeout_s": math.nan}, {"identify_timeout_s": math.inf},
     {"ready_timeout_s": -5.0}, {"command_timeout_s": 1e9}, {"hold_s": math.nan},
     {"duration_s": 1e308}, {"max_distance_m": math.inf}, {"min_altitude_m": -1.0},
     {"goal_velocity_m_s": (1e200, 0.0, 0.0)}],
)  # fmt: skip
def test_every_duration_and_limit_is_finite_positive_and_bounded(kw):
    with pytest.raises(InvalidInputError):
        FlyOptions((1.0, 0.0, -2.0), **kw)


def test_strict_json_value_turns_non_finite_into_null():
    assert strict_json_value({"a": math.nan, "b": [1.0, math.inf], "c": {"d": -math.inf}}) == {
        "a": None, "b": [1.0, None], "c": {"d": None}}  # fmt: skip


# ------------------------------------------------------------------ signals
def test_signal_guard_defers_during_the_hand_over_and_raises_otherwise():
    guard = SignalGuard().install()
    try:
        with guard.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler runs between bytecodes: nothing raised here
        assert guard.pending == signal.SIGTERM
        with pytest.raises(KeyboardInterrupt) as exc:
            os.kill(os.getpid(), signal.SIGHUP)
            time.sleep(0.5)
        assert exc.value.signum == signal.SIGHUP  # type: ignore[attr-defined]
        os.kill(os.getpid(), signal.SIGINT)  # after the first: deferred, never raised
        time.sleep(0.05)
        assert guard.pending == signal.SIGINT
    finally:
        guard.restore()
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


# ------------------------------------------------------------------ stream: stall, bounds
class _Sink:
    def __init__(self) -> None:
        self.sent: list[Setpoint] = []

    def send_setpoint(self, sp: Setpoint) -> None:
        self.sent.append(sp)


class _Ramp:
    """x = t (1 m/s north)."""

    def at(self, t: float) -> Setpoint:
        return Setpoint(t, position_ned_m=(t, 0.0, -5.0))


def test_a_stall_holds_the_last_setpoint_until_resumed():
    clock = ManualClock()
    sink = _Sink()
    st = Streamer(sink, _Ramp(), clock, 50.0, stall_hold_s=1.0, wall=clock.now)
    for _ in range(10):
        st.step()
    last = sink.sent[-1].position_ned_m
    clock.advance(3.0)  # the process was stopped for 3 s
    for _ in range(5):
        st.step()
    assert st.stalled and st.stalls == 1
    assert all(sp.position_ned_m == last for sp in sink.sent[-5:])  # no jump ahead
    st.resume(HoldSource((9.0, 0.0, -5.0)))
    st.step()
    assert not st.stalled and sink.sent[-1].position_ned_m == (9.0, 0.0, -5.0)


def test_interval_statistics_are_bounded():
    clock = ManualClock()
    st = Streamer(_Sink(), _Ramp(), clock, 100.0)
    for _ in range(INTERVAL_WINDOW + 500):
        st.step()
    assert len(st._intervals) == INTERVAL_WINDOW
    s = st.stats()
    assert s.count == INTERVAL_WINDOW + 500 and s.p50_s == pytest.approx(0.01)


def test_transient_send_errors_are_counted_and_a_persistent_one_stops_the_stream():
    class Flaky:
        fail = 3

        def send_setpoint(self, sp: Setpoint) -> None:
            if self.fail > 0:
                self.fail -= 1
                raise LinkError("ENOBUFS")

    clock = ManualClock()
    st = Streamer(Flaky(), _Ramp(), clock, 50.0)
    for _ in range(10):
        st.step()
    assert st.send_errors == 3

    class Dead:
        def send_setpoint(self, sp: Setpoint) -> None:
            raise LinkError("network unreachable")

    st = Streamer(Dead(), _Ramp(), ManualClock(), 50.0)
    with pytest.raises(LinkError):
        for _ in range(20):
            st.step()


class _FakeLink:
    def __init__(self) -> None:
        self.t = 0.0

    def drain_positions(self) -> list[PositionSample]:
        out = []
        for _ in range(100):
            self.t += 0.02
            out.append(PositionSample(None, self.t, (self.t, 0.0, -5.0), (1.0, 0.0, 0.0)))
        return out


def test_flight_records_are_bounded():
    f = _Flight(_FakeLink(), FlyOptions((10.0, 0.0, -5.0)))  # type: ignore[arg-type]
    f.clock = WallClock()
    for _ in range(MAX_SAMPLES // 100 + 50):
        f._collect()
    assert len(f.samples) == MAX_SAMPLES
    for e in range(10_000):
        f.track.add(float(e % 7))
    assert f.track.n == 10_000 and f.track.max == 6.0  # streaming, no list behind it


# ------------------------------------------------------------------ recording
def test_tlog_writer_on_a_full_disk_reports_once_and_never_raises(caplog):
    w = TlogWriter("/dev/full")
    for _ in range(2000):
        w.write(b"\xfd" + bytes(20))
    w.close()
    assert w.error is not None and "No space" in w.error
    assert w.dropped > 0
    assert sum("recording stopped" in r.getMessage() for r in caplog.records) == 1


def test_tlog_writer_drops_and_counts_on_a_full_queue(tmp_path):
    w = TlogWriter(tmp_path / "x.tlog", queue_size=4)
    block = threading.Event()
    orig = w._f.write  # type: ignore[union-attr]

    def slow(b: bytes) -> int:
        block.wait(2.0)
        return orig(b)

    w._f.write = slow  # type: ignore[union-attr,method-assign]
    for _ in range(50):
        w.write(b"abc")
    block.set()
    w.close()
    assert w.dropped > 0 and w.count + w.dropped == 50


# ------------------------------------------------------------------ time sync
def test_one_bogus_stamp_is_not_a_reboot():
    sync = TimeSync(refit_every=1)
    for i in range(50):
        sync.observe(500.0 + 0.02 * i, 1.0 + 0.02 * i)
    before = sync.estimate()
    sync.observe(0.001, 2.0)  # one corrupted time_boot_ms
    for i in range(50, 60):
        sync.observe(500.0 + 0.02 * i, 1.0 + 0.02 * i)
    offset, rate = sync.estimate()
    assert before is not None
    assert offset + rate * 2.19 == pytest.approx(501.19, abs=0.01)
    assert sync.reboots == 0 and sync.rejected == 1


def test_timesync_round_trips_stamp_samples_at_the_autopilot_time():
    sync = TimeSync()
    # autopilot time = local + 100; the link adds 0.3 s each way
    for k in range(5):
        sent = 10.0 + k
        sync.observe_roundtrip(sent + 0.3 + 100.0, sent, sent + 0.6)
    clock = WallClock(sync)
    # a sample stamped 115.0 by the autopilot arrived at local 15.3: taken at 15.0
    assert clock.stamp(115.0, 15.3) == pytest.approx(15.0)
    assert WallClock().stamp(115.0, 15.3) == 15.3


# ------------------------------------------------------------------ link
def test_pymavlink_swallowed_send_errors_surface_as_link_errors():
    class Broken:
        def sendto(self, *a: object) -> int:
            raise OSError(101, "Network is unreachable")

    link = MavlinkLink("udpout:127.0.0.1:9")
    link.connect()
    trap = link._conn.port
    real = trap._sock
    try:
        assert isinstance(trap, _SendErrorTrap)
        trap._sock = Broken()
        with pytest.raises(LinkError, match="unreachable"):
            link._send(link._conn.mav.heartbeat_encode(18, 8, 0, 0, 4))
    finally:
        trap._sock = real
        link.close()


@pytest.mark.parametrize(
    ("text", "ok"),
    [("udpin:127.0.0.1:14540", True), ("udpout:127.0.0.1:14540", True),
     ("tcp:127.0.0.1:5760", True), ("127.0.0.1:14550", True), ("udpin:0.0.0.0:0", True),
     ("udpin:127.0.0.1:99999", False), ("tcp:127.0.0.1:0", False), ("udpout::5", False),
     ("garbage", False), ("/dev/ttyNOPE", False), ("udpin:127.0.0.1:x", False), ("", False)],
)  # fmt: skip
def test_connection_strings_are_checked(text, ok):
    if ok:
        check_connection(text)
    else:
        with pytest.raises(InvalidInputError):
            check_connection(text)


def test_only_one_place_in_the_code_arms():
    """`link.arm(` is called from _Flight._ensure_armed only (which checks --arm); the other
    `.arm(` calls are MAVSDK's plugin call inside MavsdkLink.arm itself and the daemon link
    wrapper's plain delegation."""
    calls = sorted(
        path.name
        for path in (ROOT / "src" / "mavtraj").rglob("*.py")
        for _ in re.finditer(r"\.arm\(", path.read_text(encoding="utf-8"))
    )
    assert calls == ["engine_adapter.py", "fly.py", "mavsdk_link.py"]
    # The daemon's link wrapper only delegates (fly decides whether to call it).
    adapter_path = ROOT / "src" / "mavtraj" / "daemon" / "engine_adapter.py"
    adapter = adapter_path.read_text(encoding="utf-8")
    body = adapter[adapter.index("    def arm(") :].split("\n    def ", 1)[0]
    assert [ln.strip() for ln in body.strip().splitlines()[1:]] == ["self.inner.arm(timeout_s)"]
    mavsdk = (ROOT / "src" / "mavtraj" / "link" / "mavsdk_link.py").read_text(encoding="utf-8")
    assert "self._action.arm()" in mavsdk[mavsdk.index("def arm(") : mavsdk.index("def disarm(")]
    text = (ROOT / "src" / "mavtraj" / "fly.py").read_text(encoding="utf-8")
    ensure = text[text.index("def _ensure_armed") : text.index("def disarm_if_ours_on_ground")]
    assert "self.link.arm(" in ensure and "if not self.arm_allowed" in ensure

"""Streamer: deadlines on an injected clock, sampling at send time, overruns, rate validation."""

import pytest

from mavtraj.clock import ManualClock
from mavtraj.errors import InvalidInputError
from mavtraj.setpoints import HoldSource, Setpoint, TrajectorySource, YawMode, YawPolicy
from mavtraj.stream import Streamer, validate_rate_hz
from tests.unit.test_setpoints import LineTrajectory


class Sink:
    def __init__(self, clock, delays=None):
        self.clock = clock
        self.sent: list[tuple[float, Setpoint]] = []
        self.delays = delays or {}

    def send_setpoint(self, sp):
        self.sent.append((self.clock.now(), sp))
        d = self.delays.get(len(self.sent))
        if d:
            self.clock.advance(d)  # this send took d seconds


@pytest.mark.parametrize("rate", [5, 0, 150, float("nan")])
def test_rate_out_of_range_is_refused(rate):
    with pytest.raises(InvalidInputError, match="rate_hz"):
        validate_rate_hz(rate)


def test_deadlines_are_absolute_and_intervals_exact():
    clock = ManualClock(100.0)
    sink = Sink(clock)
    st = Streamer(sink, HoldSource((0, 0, 0)), clock, rate_hz=50)
    st.run_for(1.0)
    times = [t for t, _ in sink.sent]
    assert len(times) == 50
    assert times == pytest.approx([100.0 + 0.02 * k for k in range(50)])
    s = st.stats()
    assert s.overruns == 0 and s.p99_s == pytest.approx(0.02) and s.max_s == pytest.approx(0.02)


def test_samples_the_trajectory_at_the_actual_send_time():
    clock = ManualClock(0.0)
    sink = Sink(clock, delays={3: 0.013})  # third send is slow: the fourth goes late
    src = TrajectorySource(LineTrajectory(), 0.0, YawPolicy(YawMode.FREE))
    st = Streamer(sink, src, clock, rate_hz=50)
    for _ in range(6):
        st.step()
    for t, sp in sink.sent:
        assert sp.time_s == pytest.approx(t)
        assert sp.position_ned_m[0] == pytest.approx(0.5 * t * t)
    # no drift: the fifth setpoint is back on its deadline
    assert sink.sent[4][0] == pytest.approx(0.08)
    assert st.stats().overruns == 0


def test_overrun_is_counted_and_schedule_skips_without_bursting():
    clock = ManualClock(0.0)
    sink = Sink(clock, delays={2: 0.065})  # blocks for 3+ periods
    st = Streamer(sink, HoldSource((0, 0, 0)), clock, rate_hz=50)
    for _ in range(5):
        st.step()
    times = [t for t, _ in sink.sent]
    assert times[:3] == pytest.approx([0.0, 0.02, 0.085])
    assert times[3] == pytest.approx(0.1)  # next deadline still ahead, not a burst at 0.085
    assert st.stats().overruns == 1


def test_source_switch_and_thread_stop():
    import threading
    import time

    from mavtraj.clock import WallClock

    clock = WallClock()
    lock = threading.Lock()
    sent = []

    class S:
        def send_setpoint(self, sp):
            with lock:
                sent.append(sp)

    st = Streamer(S(), HoldSource((0, 0, 0)), clock, rate_hz=100)
    st.start_thread()
    time.sleep(0.05)
    st.source = HoldSource((1, 1, 1))
    time.sleep(0.05)
    st.stop()
    assert not st.running
    with lock:
        n = len(sent)
        assert sent[-1].position_ned_m == (1.0, 1.0, 1.0)
    time.sleep(0.03)
    assert len(sent) == n  # nothing sent after stop()


def test_stop_is_honoured_while_the_clock_stalls():
    """stop() returns within a period even when the stream clock does not advance (an
    autopilot that went silent or rebooted): the wait is sliced and checks the stop flag."""
    import threading
    import time

    class StalledClock:
        def now(self) -> float:
            return 10.0

        def sleep_until(self, t_s: float) -> None:
            time.sleep(0.005)

        def stamp(self, autopilot_time_s, local_s):
            return 10.0

    sent = []
    st = Streamer(type("S", (), {"send_setpoint": lambda self, sp: sent.append(sp)})(),
                  HoldSource((0, 0, 0)), StalledClock(), rate_hz=50)  # fmt: skip
    st.start_thread()
    time.sleep(0.05)
    t0 = time.monotonic()
    st.stop(timeout_s=2.0)
    assert time.monotonic() - t0 < 0.5
    assert not st.running
    assert st.error is None
    assert not any(t.name == "mavtraj-stream" and t.is_alive() for t in threading.enumerate())
    assert len(sent) == 1  # the first setpoint went out at t0; the clock never reached the next

"""Issue 7's flight-safety regressions, each over real loopback sockets to sitl_mocks: never
arm unasked, never die without handing over, never plan into the ground."""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from mavtraj.cli import main
from mavtraj.errors import EngagementError, LinkTimeoutError
from mavtraj.fly import EXIT_ABORTED, EXIT_BAD_INPUT, EXIT_LINK_LOST
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import MavlinkLink
from sitl_mocks import ArduPilotMock, Faults, MockOptions, Px4Mock
from tests.integration.test_fly_support import (
    SPEEDUP,
    ardupilot_link,
    no_stream_threads,
    px4_link,
    run,
    setpoints_stopped,
)

M = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[2]
PROFILE = str(ROOT / "configs" / "vehicles" / "dji_phantom4pro.toml")
ARM_DISARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def hover(d: float = -3.0, **kw: Any) -> MockOptions:
    return MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, d),
                       **kw)  # fmt: skip


def conn(mock: Any) -> str:
    kind = mock.link_description.split(":", 1)[0]
    return f"udpout:127.0.0.1:{mock.port}" if kind == "udpin" else f"tcp:127.0.0.1:{mock.port}"


def fly_cli(mock: Any, *extra: str) -> int:
    return main(["fly", "--connect", conn(mock), "--autopilot", mock.AUTOPILOT_NAME, *extra])


def reboot_on_first_mode_change(mock: Any) -> None:
    """The autopilot reboots the moment the engagement asks for OFFBOARD/GUIDED (a brown-out,
    a watchdog reset): it comes back disarmed. Deterministic: triggered by the request."""
    original = mock.commands.dispatch  # the mock's command service (sitl_mocks/commands.py)
    fired = []

    def dispatch(cmd: Any) -> None:
        if cmd.command == M.MAV_CMD_DO_SET_MODE and not fired:
            fired.append(1)
            mock._begin_reboot()
            return  # lost in the reboot
        original(cmd)

    mock.commands.dispatch = dispatch


# ------------------------------------------------------------------ 1. never arm unasked
@pytest.mark.parametrize("mock_cls", [Px4Mock, ArduPilotMock], ids=["px4", "ardupilot"])
def test_a_vehicle_that_reboots_during_engagement_is_not_armed_without_arm(mock_cls):
    with mock_cls(options=hover(ready_delay_s=0.5)) as mock:
        reboot_on_first_mode_change(mock)
        link = px4_link(mock) if mock_cls is Px4Mock else ardupilot_link(mock)
        with pytest.raises(EngagementError, match="will not arm"):
            run(link, goal_position_m=(5.0, 0.0, -3.0), arm=False)
        assert mock.stats().get(f"cmd_{ARM_DISARM}", 0) == 0  # no arm command on the wire
        assert not mock.truth().armed
        assert no_stream_threads()


def test_arm_permission_does_not_extend_to_a_vehicle_that_was_armed():
    # --arm is for a vehicle on the ground; one that was flying and rebooted is not re-armed
    with Px4Mock(options=hover(ready_delay_s=0.5)) as mock:
        reboot_on_first_mode_change(mock)
        with pytest.raises(EngagementError, match="will not arm"):
            run(px4_link(mock), goal_position_m=(5.0, 0.0, -3.0), arm=True)
        assert mock.stats().get(f"cmd_{ARM_DISARM}", 0) == 0


# ------------------------------------------------------------------ 2. the profile's limits
def test_fly_applies_the_profile_limits_like_plan(tmp_path, capsys):
    prof = tmp_path / "slow.toml"
    prof.write_text(
        Path(PROFILE).read_text().replace("max_speed_m_s = 20.0", "max_speed_m_s = 2.0")
    )
    assert main(["plan", "--vehicle", str(prof), "--from", "0,0,-5", "--to", "10,0,-5",
                 "--json"]) == 0  # fmt: skip
    planned = json.loads(capsys.readouterr().out)
    assert planned["limits"]["max_speed_m_s"] == {"value": 2.0, "source": f"profile {prof}"}
    with Px4Mock(options=hover(-5.0)) as mock:
        rc = fly_cli(mock, "--to", "10,0,-5", "--vehicle", str(prof), "--json")
    s = json.loads(capsys.readouterr().out)
    assert rc == 0, s
    assert s["limits"]["max_speed_m_s"] == {"value": 2.0, "source": f"profile {prof}"}
    assert s["limits"]["max_thrust_n"]["source"] == f"profile {prof}"
    assert s["planned_duration_s"] >= 10.0 / 2.0  # 2 m/s: no 3.4 s dash at 11 m/s
    assert s["planned_duration_s"] == pytest.approx(planned["duration_s"], rel=0.03)


# ------------------------------------------------------------------ 3. floor and reach
@pytest.mark.parametrize(
    ("start_d", "to", "fragment"),
    [
        (0.0, "10,0,5", "--allow-below"),  # D positive: 5 m underground, a sign slip
        (-5.0, "10,0,-0.5", "--allow-below"),  # 0.5 m above home: under the 1 m floor
        (-5.0, "2000,0,-5", "--max-distance"),
        (-5.0, "1e200,0,-5", "--max-distance"),
        (-3.0, "6,0,-1.5,0,0,-2.5", "dips"),  # arrive climbing 2.5 m/s: from below
    ],
    ids=["underground", "under-the-floor", "too-far", "absurd", "path-dips"],
)
def test_goals_below_the_floor_or_out_of_reach_are_refused_before_anything_is_commanded(
    start_d, to, fragment, capsys
):
    opts = MockOptions(speedup=SPEEDUP) if start_d == 0.0 else hover(start_d)
    with Px4Mock(options=opts) as mock:
        rc = fly_cli(mock, f"--to={to}", "--arm")
        err = capsys.readouterr().err
        assert rc == EXIT_BAD_INPUT, err
        assert fragment in err and len(err.strip().splitlines()) == 1, err
        st = mock.stats()
        assert st.get("setpoints", 0) == 0
        assert st.get(f"cmd_{M.MAV_CMD_DO_SET_MODE}", 0) == 0
        assert st.get(f"cmd_{ARM_DISARM}", 0) == 0


def test_allow_below_lifts_the_floor(capsys):
    with Px4Mock(options=hover(-3.0)) as mock:
        rc = fly_cli(mock, "--to", "3,0,-0.6", "--allow-below", "--json")
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["limits"]["min_altitude_m"] == {"value": None, "source": "--allow-below"}


# ------------------------------------------------------------------ 4. SIGTERM, SIGHUP, 2x Ctrl-C
class _FlyProcess:
    """``mavtraj -v fly`` in its own process (signals are process-wide), against an
    in-process mock; stderr is read line by line to act on the phases it logs."""

    def __init__(self, mock: Any, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mavtraj", "-v", "fly", "--connect", conn(mock),
             "--autopilot", mock.AUTOPILOT_NAME, *args],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        self.lines: list[str] = []
        self._cv = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            with self._cv:
                self.lines.append(line)
                self._cv.notify_all()

    def wait_line(self, fragment: str, timeout_s: float = 60.0) -> None:
        with self._cv:
            ok = self._cv.wait_for(
                lambda: any(fragment in ln for ln in self.lines) or self.proc.poll() is not None,
                timeout_s,
            )
        assert ok and any(fragment in ln for ln in self.lines), "".join(self.lines[-20:])

    def finish(self, timeout_s: float = 90.0) -> tuple[int, str]:
        assert self.proc.stdout is not None
        out = self.proc.stdout.read()  # the summary is small; stderr has its own reader
        self.proc.wait(timeout_s)
        self._reader.join(5.0)
        return self.proc.returncode, out

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self._reader.join(5.0)
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()


@pytest.mark.parametrize(
    ("signals", "rc_want", "status"),
    [
        ((signal.SIGTERM,), 143, "terminated"),
        ((signal.SIGHUP,), 129, "hangup"),
        ((signal.SIGINT, signal.SIGINT), 130, "interrupted"),  # the second during the hand-over
    ],
    ids=["sigterm", "sighup", "ctrl-c-twice"],
)
def test_signals_hand_over_and_print_the_summary(signals, rc_want, status):
    with Px4Mock(options=hover(-5.0)) as mock:
        fp = _FlyProcess(mock, "--to", "10,0,-5", "--duration", "30", "--json")
        try:
            fp.wait_line("phase: fly")
            mock.wait_until(lambda t: math.dist(t.position_ned_m, (0, 0, -5)) > 0.3, 30.0)
            fp.proc.send_signal(signals[0])
            if len(signals) > 1:
                fp.wait_line("handing over")
                fp.proc.send_signal(signals[1])
            rc, out = fp.finish()
        finally:
            fp.kill()
        assert rc == rc_want, "".join(fp.lines[-20:])
        assert out.strip(), "".join(fp.lines[-30:])
        s = json.loads(out)  # strict JSON, printed after the hand-over
        assert s["status"] == status
        assert mock.truth().mode == "HOLD"  # handed over, not left in offboard failsafe
        assert setpoints_stopped(mock)


# ------------------------------------------------------------------ 5. NaN telemetry
class _NanAutopilot:
    """A PX4-identifying peer that answers commands but reports NaN positions."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1,
                                               source_component=1)  # fmt: skip
        self.port = self.conn.port.getsockname()[1]
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=False)
            if msg is not None and msg.get_type() == "COMMAND_LONG":
                self.conn.mav.command_ack_send(msg.command, M.MAV_RESULT_ACCEPTED)
            with contextlib.suppress(OSError):  # sends nothing until mavtraj's first message
                if k % 25 == 0:
                    self.conn.mav.heartbeat_send(
                        M.MAV_TYPE_QUADROTOR,
                        M.MAV_AUTOPILOT_PX4,
                        M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        0,
                        3,
                    )
                ms = int((time.monotonic() - t0) * 1000)
                self.conn.mav.local_position_ned_send(ms, math.nan, 0.0, -5.0, 0.0, 0.0, 0.0)
            k += 1
            time.sleep(0.02)

    def close(self) -> None:
        self._stop.set()
        self._t.join(2.0)
        self.conn.close()


def test_nan_telemetry_is_no_telemetry():
    peer = _NanAutopilot()
    try:
        link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}", AutopilotKind.PX4)
        try:
            link.connect()
            link.identify(5.0)
            with pytest.raises(LinkTimeoutError, match="no local position"):
                link.wait_ready(2.0)  # a NaN position is never "ready"
            assert link.telemetry_rejected > 10
            st = link.state()
            assert st.position_ned_m is None  # nothing non-finite was taken
            assert not link.health().telemetry_age_s <= 1.0  # stale: the watchdog holds
        finally:
            link.close()
    finally:
        peer.close()


# ------------------------------------------------------------------ 6. a stalled process
def _our_setpoints(tlog: Path) -> list[tuple[float, tuple[float, float, float]]]:
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
        if m.get_srcComponent() == 191:
            out.append((m._timestamp, (m.x, m.y, m.z)))
    log.close()
    return out


def test_a_stalled_process_holds_instead_of_jumping_ahead(tmp_path):
    tlog = tmp_path / "mock.tlog"
    with Px4Mock(options=hover(-5.0, record_path=tlog)) as mock:
        fp = _FlyProcess(mock, "--to", "20,0,-5", "--duration", "16", "--json")
        try:
            fp.wait_line("phase: fly")
            mock.wait_until(lambda t: t.position_ned_m[0] > 1.0, 30.0)
            fp.proc.send_signal(signal.SIGSTOP)
            time.sleep(3.0)  # a 3 s stall of the whole process (kill -STOP; kill -CONT)
            fp.proc.send_signal(signal.SIGCONT)
            rc, out = fp.finish()
        finally:
            fp.kill()
    sps = _our_setpoints(tlog)
    gaps = [(b[0] - a[0], a, b) for a, b in itertools.pairwise(sps)]
    gap, before, after = max(gaps)
    assert gap > 2.0  # the stall is in the recording (sim seconds)
    jump = math.dist(before[1], after[1])
    assert jump < 0.2, f"first setpoint after the stall jumped {jump:.2f} m ahead"
    assert rc != EXIT_LINK_LOST, "".join(fp.lines[-20:])
    s = json.loads(out)
    assert s["status"] in ("ok", "pilot_takeover", "telemetry_lost"), (s, "".join(fp.lines[-40:]))
    assert s["stalls"] >= 1


# ------------------------------------------------------------------ 7. disk full, dead threads
def test_disk_full_recording_never_takes_the_flight_down(capsys, caplog):
    with Px4Mock(options=MockOptions(speedup=SPEEDUP)) as mock:
        rc = fly_cli(mock, "--to", "3,0,-3", "--arm", "--record", "/dev/full", "--json")
        out, err = capsys.readouterr()
        s = json.loads(out)
        assert rc == 0, err
        assert s["status"] == "ok"
        assert "No space" in s["record"]["error"] and s["record"]["dropped"] > 0
        assert err.count("recording failed") == 1  # reported once
        assert sum("recording stopped" in r.getMessage() for r in caplog.records) == 1
        assert mock.truth().mode == "HOLD"  # handed over as usual


class _FailingLink(MavlinkLink):
    """A link whose setpoint path breaks mid-flight with an unexpected (non-link) error."""

    fail_after = 150

    def send_setpoint(self, sp: Any) -> None:
        self.fail_after -= 1
        if self.fail_after < 0:
            raise RuntimeError("boom in the setpoint path")
        super().send_setpoint(sp)


def test_an_exception_in_the_stream_thread_leads_to_the_hand_over():
    with Px4Mock(options=hover(-5.0)) as mock:
        link = _FailingLink(f"udpout:127.0.0.1:{mock.port}", AutopilotKind.PX4)
        r = run(link, goal_position_m=(10.0, 0.0, -5.0), duration_s=20.0)
        assert r.summary["status"] == "stream_failed" and r.exit_code == EXIT_ABORTED
        assert "boom" in r.message
        assert mock.truth().mode == "HOLD"  # handed over: not left to the offboard failsafe
        assert no_stream_threads()


class _HeartbeatBreaksLink(MavlinkLink):
    """The heartbeat thread hits an unexpected (non-link) error after a few heartbeats."""

    heartbeats_left = 4

    def _send(self, msg: Any) -> None:
        if msg.get_type() == "HEARTBEAT":
            self.heartbeats_left -= 1
            if self.heartbeats_left < 0:
                raise RuntimeError("boom in the heartbeat thread")
        super()._send(msg)


def test_an_exception_in_the_heartbeat_thread_leads_to_the_hand_over():
    with Px4Mock(options=hover(-5.0)) as mock:
        link = _HeartbeatBreaksLink(f"udpout:127.0.0.1:{mock.port}", AutopilotKind.PX4)
        r = run(link, goal_position_m=(10.0, 0.0, -5.0), duration_s=30.0)
        assert r.summary["status"] == "stream_failed" and r.exit_code == EXIT_ABORTED
        assert "heartbeat" in r.message
        assert mock.truth().mode == "HOLD"
        assert no_stream_threads()


# ------------------------------------------------------------------ 8. disarm after a failure
def test_ardupilot_is_disarmed_when_the_engagement_fails_on_the_ground():
    # the RC mode switch reverts the early GUIDED after mavtraj armed: NAV_TAKEOFF fails
    opts = MockOptions(speedup=1.0, ready_delay_s=2.0, early_mode_override_s=3.0)
    with ArduPilotMock(options=opts) as mock:
        with pytest.raises(EngagementError):
            run(ardupilot_link(mock), goal_position_m=(3.0, 0.0, -3.0), takeoff_timeout_s=10.0)
        tr = mock.truth()
        assert tr.landed
        assert not tr.armed  # mavtraj armed it, so mavtraj disarmed it
        assert no_stream_threads()


# ------------------------------------------------------------------ bad input, before connecting
@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--connect", "garbage"], "--connect"),
        (["--connect", "udpin:127.0.0.1:99999"], "port 99999"),
        (["--connect", "/dev/ttyNOPE0"], "no such serial device"),
        (["--identify-timeout", "nan"], "--identify-timeout"),
        (["--identify-timeout", "inf"], "--identify-timeout"),
        (["--identify-timeout=-5"], "--identify-timeout"),
        (["--ready-timeout", "1e9"], "--ready-timeout"),
        (["--hold-s", "nan"], "--hold-s"),
        (["--duration", "1e308"], "--duration"),
        (["--takeoff-alt", "nan"], "--takeoff-alt"),
        (["--plot", "/proc/x.png"], "--plot"),
        (["--plot", "x.bmp"], "unsupported extension"),
        (["--record", "/proc/x.tlog"], "--record"),
        (["--max-distance", "inf"], "--max-distance"),
    ],
)
def test_bad_flags_exit_2_before_connecting(argv, fragment, capsys):
    base = {"--connect": "udpout:127.0.0.1:9"}
    if argv[0] == "--connect":
        base["--connect"] = argv[1]
        argv = []
    t0 = time.monotonic()
    rc = main(["fly", "--connect", base["--connect"], "--autopilot", "px4", "--to", "1,0,-2",
               *argv])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2, err
    assert fragment in err and len(err.strip().splitlines()) == 1, err
    assert time.monotonic() - t0 < 5.0  # nothing waited for an autopilot


def test_a_directory_as_plot_or_record_is_refused(tmp_path, capsys):
    for flag in ("--plot", "--record"):
        rc = main(["fly", "--connect", "udpout:127.0.0.1:9", "--autopilot", "px4",
                   "--to", "1,0,-2", flag, str(tmp_path)])  # fmt: skip
        assert rc == 2 and "is a directory" in capsys.readouterr().err


def test_a_second_mavtraj_on_the_same_udpin_port_is_refused(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    first = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")  # SO_REUSEADDR, as mavtraj's
    try:
        rc = main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--autopilot", "px4",
                   "--to", "1,0,-2"])  # fmt: skip
        assert rc == 2
        assert "already in use" in capsys.readouterr().err
    finally:
        first.close()


def test_json_summary_is_strict_even_when_nothing_was_flown(capsys):
    # the goal is infeasible for the limit: refused before arming, with a strict-JSON summary
    with Px4Mock(options=hover(-5.0)) as mock:
        rc = fly_cli(mock, "--to", "5,0,-5,0,0,0", "--max-speed", "0.5", "--duration", "1",
                     "--json")  # fmt: skip
    out = capsys.readouterr().out
    s = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert rc == EXIT_ABORTED and s["status"] == "infeasible"
    assert s["final_position_error_m"] is None and s["setpoint_interval_s"]["p99"] is None


# ------------------------------------------------------------------ latency: autopilot stamps
@pytest.mark.realtime
def test_one_way_latency_is_not_mistaken_for_deviation():
    """0.3 s each way: the vehicle really lags the plan by one latency (0.9 m at 3 m/s), but
    telemetry stamped on arrival lags it by two (1.8 m: a "deviation" replan of a good
    flight); stamped with the autopilot's time (TIMESYNC offset) only the real lag counts."""
    opts = MockOptions(speedup=1.0, start_airborne=True, start_position_ned_m=(0.0, 0.0, -5.0))
    with Px4Mock(options=opts, faults=Faults(latency_s=0.3)) as mock:
        link = px4_link(mock, clock_mode="wall")
        r = run(link, goal_position_m=(10.0, 0.0, -5.0), max_speed_m_s=3.0, hold_s=1.0)
    s = r.summary
    assert s["status"] == "ok", (r.message, s)
    assert s["replans"] == 0, s
    assert link.sync.roundtrip_offset() is not None  # TIMESYNC answered
    rtt = link.sync.roundtrip_offset()[1]
    assert rtt == pytest.approx(0.6, abs=0.15)

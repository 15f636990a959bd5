"""`mavtraj goto/hold/land/cancel/status` against a control server with the TEST-DOUBLE
engine of test_daemon_server (the real engine: tests/integration/test_daemon_e2e.py)."""

from __future__ import annotations

import json
import tempfile
import threading
from pathlib import Path

import pytest

from mavtraj.cli import main
from mavtraj.daemon.engine_api import EngineState, FlightEnded, RequestRefused, StateChanged
from mavtraj.daemon.server import ControlServer
from mavtraj.daemon_cli import parse_goals
from mavtraj.errors import InvalidInputError
from tests.unit.test_daemon_server import FakeEngine

SUMMARY = {"status": "ok", "planned_duration_s": 2.0, "actual_duration_s": None, "cost": 1.0,
           "final_position_error_m": 0.1, "final_velocity_error_m_s": 0.0,
           "max_tracking_error_m": 0.2, "rms_tracking_error_m": 0.1,
           "setpoint_interval_s": {"p50": 0.02, "p99": 0.021, "max": 0.03}, "overruns": 0,
           "replans": 0}  # fmt: skip


class FlyingFake(FakeEngine):
    """Ends every submitted plan at once with ``outcome`` (from another thread, as an engine)."""

    outcome = ("ok", 0)

    def submit(self, request):
        receipt = super().submit(request)
        status, code = self.outcome

        def finish():
            self.emit(StateChanged(EngineState.FLYING, receipt.plan_id, 0, "goal"))
            self.emit(FlightEnded(receipt.plan_id, 1, 1, status, code, "msg",
                                  dict(SUMMARY, status=status)))  # fmt: skip

        threading.Timer(0.05, finish).start()
        return receipt


@pytest.fixture
def served():
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as tmp:
        eng = FlyingFake()
        srv = ControlServer(eng, Path(tmp) / "c.sock")
        srv.start()
        yield eng, str(srv.path)
        srv.stop()


def test_parse_goals():
    assert parse_goals("1,2,-3; 4,5,-6") == [[1, 2, -3], [4, 5, -6]]
    for bad, frag in (("1,2", "expected 3 numbers"), ("1,2,x", "expected N,E,D numbers"),
                      ("1,2,nan", "D must be finite"), ("1,2,3;", "empty"),
                      ("1,inf,3", "E must be finite")):  # fmt: skip
        with pytest.raises(InvalidInputError, match=frag):
            parse_goals(bad)


def test_goto_wait_json_prints_the_fly_summary_and_exit_code(served, capsys):
    eng, sock = served
    assert main(["goto", "1,2,-3;4,5,-6", "--arm", "--wait", "--json", "--max-speed", "3",
                 "--socket", sock]) == 0  # fmt: skip
    s = json.loads(capsys.readouterr().out)
    assert s == SUMMARY
    (req,) = eng.submitted
    assert req.arm is True and len(req.waypoints) == 2
    assert req.waypoints[1].max_speed_m_s == 3.0
    eng.outcome = ("geofence_breach", 6)
    assert main(["goto", "1,2,-3", "--wait", "--socket", sock]) == 6
    cap = capsys.readouterr()
    assert "status                geofence_breach" in cap.out
    assert "actual      2.00 s / unknown" in cap.out  # null printed as unknown, never nan
    assert "mavtraj goto: flying" in cap.err


def test_goto_without_wait_and_refusals(served, capsys):
    eng, sock = served
    assert main(["goto", "1,2,-3", "--socket", sock]) == 0
    assert "plan 1 accepted: 1 goal(s)" in capsys.readouterr().out
    eng.refuse = RequestRefused("arming_not_allowed", "config says no", "arm")
    assert main(["goto", "1,2,-3", "--arm", "--socket", sock]) == 3
    assert "refused (arm): config says no [arming_not_allowed]" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", ["hold", "land", "cancel"])
def test_simple_commands(served, capsys, cmd):
    eng, sock = served
    assert main([cmd, "--socket", sock]) == 0
    assert eng.calls[-1] == cmd
    assert capsys.readouterr().out.strip() == f"{cmd}: {cmd}"


def test_status_text_and_json(served, capsys):
    _, sock = served
    assert main(["status", "--socket", sock]) == 0
    out = capsys.readouterr().out
    assert "state        idle" in out and "heartbeat unknown" in out
    assert main(["status", "--json", "--socket", sock]) == 0
    assert json.loads(capsys.readouterr().out)["state"] == "idle"


def test_no_daemon_is_exit_4_without_a_traceback(tmp_path, capsys):
    sock = str(tmp_path / "none.sock")
    for argv in (["status", "--socket", sock], ["hold", "--socket", sock],
                 ["goto", "1,2,-3", "--wait", "--socket", sock]):  # fmt: skip
        assert main(argv) == 4
        err = capsys.readouterr().err
        assert "no mavtraj daemon on" in err and "Traceback" not in err
    assert main(["goto", "1,2", "--socket", sock]) == 2  # bad input first, no connection
    assert "expected 3 numbers" in capsys.readouterr().err
    assert main(["goto", "--socket", sock]) == 2
    assert "give the goals once" in capsys.readouterr().err


def test_negative_first_north_via_goals_flag(served, capsys):
    eng, sock = served
    assert main(["goto", "--goals", "-5,0,-3", "--socket", sock]) == 0
    assert main(["goto", "--goals=-5,0,-3;-1,1,-2", "--socket", sock]) == 0
    assert [w.position_ned_m for w in eng.submitted[1].waypoints] == [(-5, 0, -3), (-1, 1, -2)]


def test_status_watch_streams_events_until_the_daemon_goes(capsys):
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as tmp:
        eng = FakeEngine()
        srv = ControlServer(eng, Path(tmp) / "c.sock")
        srv.start()
        rc: list[int] = []
        th = threading.Thread(
            target=lambda: rc.append(
                main(["status", "--watch", "--json", "--socket", str(srv.path)])
            ),
            daemon=True,
        )
        th.start()
        while not eng.subs or srv.counters["requests"] < 2:  # status, then subscribe
            threading.Event().wait(0.01)
        eng.emit(StateChanged(EngineState.FLYING, 4, 0, "goal"))
        eng.emit(FlightEnded(4, 1, 1, "ok", 0, "done", {}))
        while srv.counters["events"] < 2:
            threading.Event().wait(0.01)
        srv.stop()
        th.join(30)
    assert rc == [4]  # the daemon went away: exit 4, no traceback
    lines = capsys.readouterr().out.splitlines()
    assert json.loads(lines[0])["state"] == "idle"
    evs = [json.loads(x) for x in lines[1:]]
    assert [e["event"] for e in evs] == ["state", "flight_ended"]

"""End to end: a real `mavtraj daemon` process and the PX4 mock over real loopback MAVLink;
`mavtraj goto ... --arm --wait --json` over the control socket flies the shipped profile to the
goal and prints `mavtraj fly`'s summary.

The flight is timed on the mock's clock (the daemon's link follows the sped-up autopilot
clock); the only wall-clock numbers are generous waits, never assertions. As the flight
tests do, it flies the shipped profile with default settings: `fly()` reads the autopilot's
envelope at engage and plans inside it.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import tempfile
from pathlib import Path

import pytest

from mavtraj.cli import main
from sitl_mocks import MockOptions, Px4Mock
from tests.integration.daemon_support import PROFILE, daemon, request, write_config
from tests.integration.test_fly_support import FINAL_POSITION_M, RMS_TRACKING_M, SPEEDUP

# The keys `mavtraj fly --json` promises (DESIGN.md's contract); fly may add more.
FLY_KEYS = {
    "status", "planned_duration_s", "actual_duration_s", "cost", "final_position_error_m",
    "final_velocity_error_m_s", "max_tracking_error_m", "rms_tracking_error_m",
    "setpoint_interval_s", "overruns", "replans", "stalls", "telemetry_rejected", "limits",
    "arrival_position_error_m", "settle_time_s", "lead_s", "lead_source",
}  # fmt: skip


@pytest.fixture
def d():
    with tempfile.TemporaryDirectory(prefix="mt", dir="/tmp") as tmp:
        yield Path(tmp)


def test_goto_arm_wait_json_reaches_the_goal_on_the_px4_mock(d, capsys):
    sock = d / "ctl.sock"
    rec = d / "rec"
    with Px4Mock(options=MockOptions(vehicle_toml=str(PROFILE), speedup=SPEEDUP)) as mock:
        cfg = write_config(
            d / "daemon.toml",
            sock,
            f"udpout:127.0.0.1:{mock.port}",
            flight=f'vehicle = "{PROFILE}"\nallow_arm = true\n',
        )
        with daemon(cfg, sock, "--record", str(rec), "--log-format", "json") as proc:
            proc.wait_state(sock, "idle")  # the autopilot is identified and has a position
            assert stat.S_IMODE(os.lstat(sock).st_mode) == 0o600

            # refused before anything flies: outside the (default 100 m) geofence
            assert main(["goto", "150,0,-5", "--arm", "--socket", str(sock)]) == 3
            assert "geofence outside_radius" in capsys.readouterr().err

            rc = main(["goto", "4,1,-3", "--arm", "--wait", "--json", "--socket", str(sock)])
            out = capsys.readouterr().out
            s = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
            assert rc == 0, s
            assert set(s) >= FLY_KEYS, sorted(FLY_KEYS - set(s))
            assert s["status"] == "ok"
            assert s["final_position_error_m"] <= FINAL_POSITION_M
            assert s["rms_tracking_error_m"] <= RMS_TRACKING_M

            truth = mock.truth()
            assert truth.armed
            assert truth.mode == "HOLD"  # handed over to Hold (AUTO.LOITER), not left in OFFBOARD
            n, e, dn = truth.position_ned_m
            assert abs(n - 4.0) < 0.5 and abs(e - 1.0) < 0.5 and abs(dn + 3.0) < 0.5

            st = request(sock, "status")["result"]
            assert st["state"] == "idle"
            assert st["last_result"]["status"] == "ok"
            assert st["last_result"]["goals_done"] == 1
            assert st["last_result"]["summary"]["replans"] == s["replans"]
            assert st["control"]["dropped_slow"] == 0

            assert main(["status", "--json", "--socket", str(sock)]) == 0
            assert json.loads(capsys.readouterr().out)["autopilot"] == "px4"

            rc_term, err = proc.terminate(signal.SIGTERM)
        assert rc_term == 0, err
        assert "Traceback" not in err
        # --log-format json: every log line is a strict JSON object
        lines = [json.loads(x) for x in err.splitlines() if x.strip()]
        assert any("plan 1 ended: ok" in x["msg"] for x in lines), err[-2000:]
    # --record: the MAVLink traffic of the session, both directions
    (tlog,) = rec.glob("*.tlog")
    assert tlog.stat().st_size > 10_000

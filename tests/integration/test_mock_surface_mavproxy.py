"""MAVProxy (the ground station many ArduPilot users script against) as a smoke-test peer of
the ArduPilot mock: it connects, downloads all parameters, sees no fence breach, and its
mode / arm / takeoff / guided / wp, fence and rally list commands work and move the vehicle.

Optional: skipped unless ``mavproxy.py`` is installed (``pip install '.[mavproxy]'``).
Commands are typed into MAVProxy's console (stdin) once it reports the vehicle online.
Wall clock, mock at 2x; waits are bounded, the assertions are about what happened.
"""

from __future__ import annotations

import math
import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl_mocks import ArduPilotMock, MockOptions
from tests.integration._surface import offset_deg

pytestmark = pytest.mark.realtime

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


class Console:
    def __init__(self, port: int, cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [MAVPROXY, "--master", f"tcp:127.0.0.1:{port}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            cwd=cwd, text=True,
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        self.log: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def expect(self, fragment: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.log.append(line)
            if fragment in line:
                return line
        raise AssertionError(f"MAVProxy never said {fragment!r}; output:\n{''.join(self.log)}")

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout=5)
        self.proc.stdout.close()


@pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="MAVProxy is not installed")
def test_mavproxy_flies_the_ardupilot_mock(tmp_path: Path) -> None:
    opts = MockOptions(speedup=2.0, ready_delay_s=0.5)
    with ArduPilotMock(options=opts) as mock:
        mp = Console(mock.port, tmp_path)
        try:
            mp.expect("online system 1")
            mp.expect(
                "Received 1349 parameters", 40.0
            )  # the full table (after its FTP try times out)
            mp.send("mode GUIDED")
            mp.expect("DO_SET_MODE: ACCEPTED")
            mp.send("arm throttle")
            mp.expect("COMPONENT_ARM_DISARM: ACCEPTED")
            mp.send("takeoff 5")
            mp.expect("NAV_TAKEOFF: ACCEPTED")
            mock.wait_until(lambda t: abs(t.position_ned_m[2] + 5.0) < 0.2, 15.0)
            lat, lon = offset_deg(12.0, -5.0)
            mp.send(f"guided {lat:.7f} {lon:.7f} 8")
            mp.expect("DO_REPOSITION: ACCEPTED")
            mock.wait_until(lambda t: math.dist(t.position_ned_m, (12.0, -5.0, -8.0)) < 0.3, 15.0)
            mp.send("wp list")
            mp.expect("Requesting 1 waypoints")  # home, item 0
            mp.send("fence list")
            mp.expect("Requesting 0 fence items")
            mp.send("rally list")
            mp.expect("Requesting 0 rally items")
            mp.send("mode RTL")
            mp.expect("DO_SET_MODE: ACCEPTED")
            mock.wait_until(lambda t: t.mode == "RTL", 5.0)
        finally:
            mp.close()
    assert not any("fence breach" in line.lower() for line in mp.log), "".join(mp.log)

"""Run a mock autopilot as a subprocess (``python -m sitl_mocks``), e.g. so that a test's
own timing is not disturbed by the mock sharing its interpreter (GIL).

    with MockProcess("px4", link="udpin:127.0.0.1:0", options=MockOptions(speedup=4)) as proc:
        client_url = f"udpout:127.0.0.1:{proc.port}"

Only what travels on the command line is available: there is no ``truth()`` across the
process boundary (use the MAVLink telemetry, or an in-process mock).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from types import TracebackType
from typing import Any

from sitl_mocks.options import Faults, MockConfigError, MockOptions

__all__ = ["MockProcess", "cli_args"]

_PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def _vec(v: tuple[float, float, float]) -> str:
    return ",".join(repr(float(x)) for x in v)


def cli_args(
    autopilot: str, link: str, options: MockOptions, faults: Faults, system_id: int
) -> list[str]:
    """The ``python -m sitl_mocks`` arguments equivalent to these options and faults."""
    o, f = options, faults
    args = [autopilot, "--link", link, "--speedup", repr(o.speedup), "--seed", str(o.seed)]
    args += ["--start", _vec(o.start_position_ned_m), "--wind", _vec(o.wind_ned_m_s)]
    args += ["--system-id", str(system_id), "--spool-up", repr(o.spool_up_s)]
    args += ["--early-override", repr(o.early_mode_override_s)]
    args += ["--clock-on-connect" if o.clock_starts_on_connect else "--no-clock-on-connect"]
    if o.ready_delay_s is not None:
        args += ["--ready-delay", repr(o.ready_delay_s)]
    else:
        args += ["--ready-delay", "1.0" if autopilot == "px4" else "2.0"]
    if o.vehicle_toml is not None:
        args += ["--vehicle", str(o.vehicle_toml)]
    for name, value in o.params.items():
        args += ["--param", f"{name}={float(value)!r}"]
    if o.record_path is not None:
        args += ["--record", str(o.record_path)]
    if o.start_airborne:
        args.append("--airborne")
    if o.allow_remote:
        args.append("--allow-remote")
    args += ["--loss-up", repr(f.loss_up), "--loss-down", repr(f.loss_down)]
    args += [
        "--latency",
        repr(f.latency_s),
        "--jitter",
        repr(f.jitter_s),
        "--gust",
        repr(f.gust_m_s),
    ]
    if f.wander_m_s > 0.0:
        args += ["--wander", repr(f.wander_m_s)]
    if f.refuse_mode:
        args.append("--refuse-mode")
    if f.refuse_arm:
        args.append("--refuse-arm")
    for sf in f.schedule:
        n, e, d = sf.offset_ned_m
        spec = f"{sf.kind}@{sf.at_s!r}:n={n!r},e={e!r},d={d!r},duration={sf.duration_s!r}"
        if sf.mode is not None:
            spec += f",mode={sf.mode}"
        args += ["--fault", spec]
    args.append("--quiet")
    return args


class MockProcess:
    """A mock autopilot in a child process; ``start()`` returns once its link is bound."""

    def __init__(
        self,
        autopilot: str,
        link: str | None = None,
        options: MockOptions | None = None,
        faults: Faults | None = None,
        system_id: int = 1,
        start_timeout_s: float = 15.0,
    ) -> None:
        if autopilot not in ("px4", "ardupilot"):
            raise MockConfigError(f"autopilot must be 'px4' or 'ardupilot', got {autopilot!r}")
        self.autopilot = autopilot
        default = "udpin:127.0.0.1:0" if autopilot == "px4" else "tcpin:127.0.0.1:0"
        self.argv = cli_args(
            autopilot, link or default, options or MockOptions(), faults or Faults(), system_id
        )
        self.start_timeout_s = start_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self._stderr: Any = None
        self.link_description = ""
        self.port = 0

    def start(self) -> MockProcess:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(_PACKAGE_ROOT), env.get("PYTHONPATH", "")) if p
        )
        self._stderr = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl_mocks", *self.argv],
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
        )
        assert self.proc.stdout is not None
        first = self.proc.stdout.readline()  # "<autopilot> mock: link KIND:HOST:PORT"
        if " link " not in first:
            self.proc.wait(timeout=self.start_timeout_s)
            self._stderr.seek(0)
            err = self._stderr.read()
            self.stop()
            raise MockConfigError(f"mock process did not start: {err.strip() or first.strip()}")
        self.link_description = first.split(" link ", 1)[1].strip()
        self.port = int(self.link_description.rsplit(":", 1)[1])
        return self

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGTERM, wait, return the exit code (0 for a clean stop)."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        return self.proc.returncode

    def __enter__(self) -> MockProcess:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

"""Reader for the conformance recordings (``../shared/data/conformance/*.tlog``).

Follows the README's "Time base": t = 0 is the tlog stamp of an experiment's first
SET_POSITION_TARGET_LOCAL_NED after its ``EXP <name>`` marker; vehicle samples are put on the
host clock as time_boot_ms + a running lower envelope (+-0.5 s) of (receive - time_boot_ms).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

ROOT = Path(__file__).resolve().parents[2]
CONFORMANCE = ROOT.parent / "shared" / "data" / "conformance"
TLOGS = {
    "ardupilot": CONFORMANCE / "arducopter_sitl_guided_experiments.tlog",
    "px4": CONFORMANCE / "px4_sih_offboard_experiments.tlog",
}
MOVE_S = {"step": 6.0, "smooth": 6.0, "aggressive": 2.5, "velocity": 3.0, "diagonal": 5.0}
HOLD_S = 4.0


@dataclass(frozen=True)
class Experiment:
    """One experiment on the host clock, t = 0 at its first setpoint. Positions NED [m]."""

    name: str
    move_s: float
    cmd_t: np.ndarray  # (M,) setpoint send times, including the settle phase before t = 0
    cmd_p: np.ndarray  # (M, 3) commanded positions
    t: np.ndarray  # (N,) vehicle sample times
    p: np.ndarray  # (N, 3) LOCAL_POSITION_NED

    def window(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        keep = (self.t >= t0) & (self.t <= t1)
        return self.t[keep], self.p[keep]


def _lower_envelope(recv: np.ndarray, boot: np.ndarray, half_s: float = 0.5) -> np.ndarray:
    off = recv - boot
    out = np.empty_like(off)
    lo = hi = 0
    for i in range(recv.size):
        while recv[lo] < recv[i] - half_s:
            lo += 1
        while hi < recv.size and recv[hi] <= recv[i] + half_s:
            hi += 1
        out[i] = off[lo:hi].min()
    return boot + out


@cache
def load(autopilot: str) -> dict[str, Experiment]:
    path = TLOGS[autopilot]
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared/ not beside the checkout)")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    markers: list[tuple[float, str]] = []
    sp_t: list[float] = []
    sp_p: list[tuple[float, float, float]] = []
    recv: list[float] = []
    boot: list[float] = []
    pos: list[tuple[float, float, float]] = []
    types = ["STATUSTEXT", "SET_POSITION_TARGET_LOCAL_NED", "LOCAL_POSITION_NED"]
    try:
        msgs = list(iter(lambda: log.recv_match(type=types), None))
    finally:
        log.close()
    for m in msgs:
        mt, src = m.get_type(), m.get_srcSystem()
        if mt == "STATUSTEXT" and src == 255:
            markers.append((m._timestamp, m.text))
        elif mt == "SET_POSITION_TARGET_LOCAL_NED" and src == 255:
            sp_t.append(m._timestamp)
            sp_p.append((m.x, m.y, m.z))
        elif mt == "LOCAL_POSITION_NED" and src == 1:
            recv.append(m._timestamp)
            boot.append(m.time_boot_ms / 1000.0)
            pos.append((m.x, m.y, m.z))
    spt, spp = np.array(sp_t), np.array(sp_p)
    vt = _lower_envelope(np.array(recv), np.array(boot))
    vp = np.array(pos)
    out: dict[str, Experiment] = {}
    for ts, text in markers:
        if not text.startswith("EXP "):
            continue
        name = text[4:]
        i0 = int(np.searchsorted(spt, ts))
        t0 = spt[i0]
        end = t0 + MOVE_S[name] + HOLD_S
        keep_c = (spt >= t0 - 3.0) & (spt <= end + 0.1)
        keep_v = (vt >= t0 - 3.0) & (vt <= end + 0.1)
        out[name] = Experiment(
            name, MOVE_S[name], spt[keep_c] - t0, spp[keep_c], vt[keep_v] - t0, vp[keep_v]
        )
    return out

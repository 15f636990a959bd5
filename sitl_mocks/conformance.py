"""Read the conformance recordings (``shared/data/conformance/*.tlog``) into experiments.

Each recording holds a real autopilot (ArduCopter SITL in GUIDED, PX4 SIH in OFFBOARD)
answering five setpoint experiments; the recorder (system 255) marks them with
STATUSTEXT ``EXP <name>``, ``HOLD <name>``, ``END <name>`` (see the folder's README).

Time base (as the README defines it): t = 0 is the tlog timestamp of the experiment's
first SET_POSITION_TARGET_LOCAL_NED. Vehicle samples (LOCAL_POSITION_NED) are put on the
host clock as ``time_boot_ms`` plus a running lower envelope (+-0.5 s) of
(receive time - time_boot_ms), which removes receive jitter. Frames: local NED, SI units.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "EXPERIMENTS",
    "Experiment",
    "Setpoint",
    "load_experiments",
    "recording_path",
]

#: the five experiments, in recording order
EXPERIMENTS = ("step", "smooth", "aggressive", "velocity", "diagonal")

#: move-phase length T [s] of each experiment (README table); the hold lasts 4 s after it
MOVE_S = {"step": 6.0, "smooth": 6.0, "aggressive": 2.5, "velocity": 3.0, "diagonal": 5.0}

_FILES = {
    "ardupilot": "arducopter_sitl_guided_experiments.tlog",
    "px4": "px4_sih_offboard_experiments.tlog",
}


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One recorded SET_POSITION_TARGET_LOCAL_NED, sent at ``t_s`` (experiment time)."""

    t_s: float
    type_mask: int
    frame: int
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    acceleration_ned_m_s2: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Experiment:
    """One experiment: the setpoints sent from EXP to END and the vehicle's answer.

    ``t_s`` / ``position_ned_m`` / ``velocity_ned_m_s``: LOCAL_POSITION_NED samples on the
    experiment's time base, from ``pre_s`` before t = 0 to the END marker.
    ``previous_setpoint``: the last setpoint before t = 0 (the settle target).
    ``tilt_deg``: (t [s], tilt [deg]) from ATTITUDE, acos(cos roll cos pitch).
    """

    name: str
    move_s: float
    end_s: float
    setpoints: tuple[Setpoint, ...]
    previous_setpoint: Setpoint
    t_s: tuple[float, ...]
    position_ned_m: tuple[tuple[float, float, float], ...]
    velocity_ned_m_s: tuple[tuple[float, float, float], ...]
    tilt_deg: tuple[tuple[float, float], ...]

    def position_at(self, t_s: float) -> tuple[float, float, float]:
        """Recorded position [m] at ``t_s``, linearly interpolated."""
        return _interp(self.t_s, self.position_ned_m, t_s)

    def commanded_position_at(self, t_s: float) -> tuple[float, float, float] | None:
        """The position of the last setpoint sent at or before ``t_s`` (zero-order hold),
        None if it has no position (velocity experiment)."""
        sp = self.previous_setpoint
        for s in self.setpoints:
            if s.t_s > t_s:
                break
            sp = s
        if sp.type_mask & 0x7:
            return None
        return sp.position_ned_m


def recording_path(autopilot: str, root: str | Path | None = None) -> Path:
    """Path of the recording for ``autopilot`` ("ardupilot" or "px4").

    ``root`` defaults to ``../shared/data/conformance`` beside the repository root.
    """
    if autopilot not in _FILES:
        raise ValueError(f"autopilot must be 'ardupilot' or 'px4', got {autopilot!r}")
    if root is None:
        root = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "conformance"
    return Path(root) / _FILES[autopilot]


def _interp(
    ts: tuple[float, ...], ps: tuple[tuple[float, float, float], ...], t: float
) -> tuple[float, float, float]:
    i = bisect.bisect_right(ts, t)
    if i <= 0:
        return ps[0]
    if i >= len(ts):
        return ps[-1]
    t0, t1 = ts[i - 1], ts[i]
    w = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
    a, b = ps[i - 1], ps[i]
    return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]))


def _lower_envelope(times: list[float], offsets: list[float], half_window_s: float) -> list[float]:
    """Running minimum of ``offsets`` over +-half_window_s of ``times`` (sorted times)."""
    out: list[float] = []
    dq: deque[int] = deque()
    j = 0  # next index to enter the window
    n = len(times)
    lo = 0
    for i in range(n):
        while j < n and times[j] <= times[i] + half_window_s:
            while dq and offsets[dq[-1]] >= offsets[j]:
                dq.pop()
            dq.append(j)
            j += 1
        while times[lo] < times[i] - half_window_s:
            lo += 1
        while dq[0] < lo:
            dq.popleft()
        out.append(offsets[dq[0]])
    return out


def load_experiments(path: str | Path, pre_s: float = 2.0) -> dict[str, Experiment]:
    """Parse a conformance tlog into its experiments (keys as :data:`EXPERIMENTS`)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    markers: list[tuple[float, str]] = []
    sent: list[tuple[float, Setpoint]] = []
    pos_raw: list[tuple[float, int, tuple[float, float, float], tuple[float, float, float]]] = []
    att_raw: list[tuple[float, int, float]] = []
    try:
        while True:
            msg = conn.recv_match()
            if msg is None:
                break
            mtype = msg.get_type()
            src = msg.get_srcSystem()
            t = float(msg._timestamp)
            if src == 255:
                if mtype == "STATUSTEXT":
                    markers.append((t, str(msg.text)))
                elif mtype == "SET_POSITION_TARGET_LOCAL_NED":
                    sent.append(
                        (
                            t,
                            Setpoint(
                                0.0,
                                int(msg.type_mask),
                                int(msg.coordinate_frame),
                                (msg.x, msg.y, msg.z),
                                (msg.vx, msg.vy, msg.vz),
                                (msg.afx, msg.afy, msg.afz),
                            ),
                        )
                    )
            elif src == 1:
                if mtype == "LOCAL_POSITION_NED":
                    pos_raw.append(
                        (t, int(msg.time_boot_ms), (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz))
                    )
                elif mtype == "ATTITUDE":
                    tilt = math.degrees(
                        math.acos(max(-1.0, min(1.0, math.cos(msg.roll) * math.cos(msg.pitch))))
                    )
                    att_raw.append((t, int(msg.time_boot_ms), tilt))
    finally:
        conn.close()

    def host_times(raw_t: list[float], boot_ms: list[int]) -> list[float]:
        offsets = [rt - b * 1e-3 for rt, b in zip(raw_t, boot_ms, strict=True)]
        env = _lower_envelope(raw_t, offsets, 0.5)
        return [b * 1e-3 + e for b, e in zip(boot_ms, env, strict=True)]

    pos_t = host_times([r[0] for r in pos_raw], [r[1] for r in pos_raw])
    att_t = host_times([a[0] for a in att_raw], [a[1] for a in att_raw])
    out: dict[str, Experiment] = {}
    for name in EXPERIMENTS:
        t_exp = next(t for t, s in markers if s == f"EXP {name}")
        t_end = next(t for t, s in markers if s == f"END {name}")
        during = [(t, s) for t, s in sent if t_exp <= t <= t_end]
        before = [s for t, s in sent if t < t_exp]
        t0 = during[0][0]
        setpoints = tuple(
            Setpoint(
                t - t0,
                s.type_mask,
                s.frame,
                s.position_ned_m,
                s.velocity_ned_m_s,
                s.acceleration_ned_m_s2,
            )
            for t, s in during
        )
        idx = [i for i, t in enumerate(pos_t) if t0 - pre_s <= t <= t_end]
        aidx = [i for i, t in enumerate(att_t) if t0 - pre_s <= t <= t_end]
        out[name] = Experiment(
            name=name,
            move_s=MOVE_S[name],
            end_s=t_end - t0,
            setpoints=setpoints,
            previous_setpoint=before[-1],
            t_s=tuple(pos_t[i] - t0 for i in idx),
            position_ned_m=tuple(pos_raw[i][2] for i in idx),
            velocity_ned_m_s=tuple(pos_raw[i][3] for i in idx),
            tilt_deg=tuple((att_t[i] - t0, att_raw[i][2]) for i in aidx),
        )
    return out

"""Replay the conformance recordings into the mocks and compare their answers.

Each recorded setpoint stream (SET_POSITION_TARGET_LOCAL_NED from system 255, with its
send times) is sent over real MAVLink on loopback to a manual-clock mock (the mock's
clock, 10 ms ticks; a setpoint goes out once the mock's clock has reached its recorded
send time). The mock starts from the recorded state at t = 0: airborne at the recorded
position, in GUIDED / OFFBOARD holding the previous (settle) setpoint, with the recorded
velocity. Its position is then compared with the real one at the recorded sample times
over move + hold (0 <= t <= T + 4 s). Optionally (``--estimator-bias``) its estimator
starts with the velocity bias the recording shows over the second before t = 0 (mean
reported velocity minus the reported position's rate: PX4 SIH's hover wander, up to
0.4 m/s), left to decay as the mock's wander model does (5 s, no noise).

    python -m sitl_mocks.calibrate [--autopilot px4|ardupilot] [--json]

Frames: local NED, SI units. Figures follow ``shared/data/conformance/README.md``
(overshoot along the command direction, peak horizontal acceleration from a 9-sample
(0.16 s) Savitzky-Golay derivative of the 50 Hz velocity, tilt acos(cos roll cos pitch)).
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sitl_mocks.conformance import EXPERIMENTS, Experiment, load_experiments, recording_path
from sitl_mocks.options import MockOptions

__all__ = [
    "SIM_VEHICLE",
    "Comparison",
    "Figures",
    "command_direction",
    "compare",
    "compare_all",
    "figures",
    "replay",
    "velocity_bias",
]

_VEHICLES = Path(__file__).resolve().parent / "vehicles"
#: the simulated airframe of each recording (SITL's quad, PX4's SIH quadx)
SIM_VEHICLE = {
    "ardupilot": _VEHICLES / "arducopter_sitl_quad.toml",
    "px4": _VEHICLES / "px4_sih_quadx.toml",
}


Vec3 = tuple[float, float, float]
#: (t [s], estimated position NED [m], velocity NED [m/s], (t [s], tilt [deg]))
Trace = tuple[list[float], list[Vec3], list[Vec3], list[tuple[float, float]]]


@dataclass(frozen=True, slots=True)
class Figures:
    """Response figures of one experiment (README definitions, see module doc)."""

    delay_s: float | None
    overshoot_m: float
    peak_accel_m_s2: float
    peak_tilt_deg: float
    peak_speed_m_s: float
    #: RMS of |p - commanded p| (zero-order hold) over the move / move + hold; None for the
    #: velocity experiment
    rms_cmd_move_m: float | None
    rms_cmd_all_m: float | None


@dataclass(frozen=True, slots=True)
class Comparison:
    """Mock against the real autopilot for one experiment."""

    autopilot: str
    experiment: str
    rms_diff_m: float  # RMS of |p_mock - p_real| over 0 <= t <= T + 4
    rms_along_m: float  # the same for the component along the command direction only
    max_diff_m: float
    real: Figures
    mock: Figures


def _sg_derivative(v: list[float], dt: float) -> list[float]:
    """Savitzky-Golay first derivative, 9 samples, order 2 (= order 1 for the slope)."""
    w = [-4, -3, -2, -1, 0, 1, 2, 3, 4]
    norm = 60.0 * dt
    out = []
    for i in range(len(v)):
        if i < 4 or i >= len(v) - 4:
            out.append(0.0)
            continue
        out.append(sum(c * v[i + j - 4] for j, c in enumerate(w)) / norm)
    return out


def _resample(ts: list[float], xs: list[float], t0: float, t1: float, dt: float) -> list[float]:
    out, j = [], 0
    n = round((t1 - t0) / dt) + 1
    for k in range(n):
        t = t0 + k * dt
        while j + 1 < len(ts) and ts[j + 1] < t:
            j += 1
        if j + 1 >= len(ts):
            out.append(xs[-1])
            continue
        a, b = ts[j], ts[j + 1]
        w = min(max((t - a) / (b - a), 0.0), 1.0) if b > a else 0.0
        out.append(xs[j] + w * (xs[j + 1] - xs[j]))
    return out


def figures(
    exp: Experiment,
    ts: list[float],
    pos: list[tuple[float, float, float]],
    vel: list[tuple[float, float, float]],
    tilt: list[tuple[float, float]],
) -> Figures:
    """Response figures of a trajectory (ts [s] on the experiment's base) to ``exp``."""
    t_end = exp.move_s + 4.0
    last = exp.setpoints[-1]
    p_start = _interp_list(ts, pos, 0.0)
    if exp.name == "velocity":
        u = (0.0, 1.0, 0.0)
        final = None
    else:
        final = last.position_ned_m
        d = [final[i] - p_start[i] for i in range(3)]
        n = math.sqrt(sum(c * c for c in d))
        u = (d[0] / n, d[1] / n, d[2] / n)
    win = [i for i, t in enumerate(ts) if 0.0 <= t <= t_end]
    disp = [sum((pos[i][k] - p_start[k]) * u[k] for k in range(3)) for i in win]
    # straight-line drift fitted over -0.5 <= t <= 0 (where the trace has samples there)
    pre = [(ts[i], sum((pos[i][k] - p_start[k]) * u[k] for k in range(3))) for i in range(len(ts))
           if -0.5 <= ts[i] <= 0.0]  # fmt: skip
    slope = 0.0
    if len(pre) >= 3:
        mt = sum(t for t, _ in pre) / len(pre)
        md = sum(d for _, d in pre) / len(pre)
        den = sum((t - mt) ** 2 for t, _ in pre)
        slope = sum((t - mt) * (d - md) for t, d in pre) / den if den > 0.0 else 0.0
    delay = next(
        (ts[i] for i, dd in zip(win, disp, strict=True) if abs(dd - slope * ts[i]) > 0.05), None
    )
    if final is None:
        # stopping distance after the zero-velocity command at t = T
        p_t = _interp_list(ts, pos, exp.move_s)
        overshoot = max(sum((pos[i][k] - p_t[k]) * u[k] for k in range(3)) for i in win)
    else:
        overshoot = max(0.0, max(sum((pos[i][k] - final[k]) * u[k] for k in range(3)) for i in win))
    dt = 0.02
    vx = _resample(ts, [v[0] for v in vel], 0.0, t_end, dt)
    vy = _resample(ts, [v[1] for v in vel], 0.0, t_end, dt)
    ax, ay = _sg_derivative(vx, dt), _sg_derivative(vy, dt)
    peak_acc = max(math.hypot(a, b) for a, b in zip(ax, ay, strict=True))
    peak_speed = max(math.hypot(a, b) for a, b in zip(vx, vy, strict=True))
    peak_tilt = max((x for t, x in tilt if 0.0 <= t <= t_end), default=0.0)
    rms_move = rms_all = None
    if final is not None:
        e_move, e_all = [], []
        for t in [k * dt for k in range(round(t_end / dt) + 1)]:
            c = exp.commanded_position_at(t)
            if c is None:
                continue
            e = math.dist(_interp_list(ts, pos, t), c)
            e_all.append(e * e)
            if t <= exp.move_s:
                e_move.append(e * e)
        rms_move = math.sqrt(sum(e_move) / len(e_move))
        rms_all = math.sqrt(sum(e_all) / len(e_all))
    return Figures(delay, overshoot, peak_acc, peak_tilt, peak_speed, rms_move, rms_all)


def command_direction(exp: Experiment) -> tuple[float, float, float]:
    """Unit direction u of the command (from the start point to the final target; east
    for the velocity experiment)."""
    if exp.name == "velocity":
        return (0.0, 1.0, 0.0)
    final = exp.setpoints[-1].position_ned_m
    p0 = exp.position_at(0.0)
    d = [final[i] - p0[i] for i in range(3)]
    n = math.sqrt(sum(c * c for c in d))
    return (d[0] / n, d[1] / n, d[2] / n)


def _interp_list(
    ts: list[float], ps: list[tuple[float, float, float]], t: float
) -> tuple[float, float, float]:
    import bisect

    i = bisect.bisect_right(ts, t)
    if i <= 0:
        return ps[0]
    if i >= len(ts):
        return ps[-1]
    a, b = ts[i - 1], ts[i]
    w = (t - a) / (b - a) if b > a else 0.0
    pa, pb = ps[i - 1], ps[i]
    return (pa[0] + w * (pb[0] - pa[0]), pa[1] + w * (pb[1] - pa[1]), pa[2] + w * (pb[2] - pa[2]))


def velocity_bias(
    exp: Experiment, at_s: float = 0.0, window_s: float = 1.0
) -> tuple[float, float, float]:
    """The recorded estimator's velocity bias before ``at_s`` [m/s] (NED): the mean reported
    velocity minus the reported position's mean rate over at_s - window_s <= t <= at_s."""
    idx = [i for i, t in enumerate(exp.t_s) if at_s - window_s <= t <= at_s]
    if len(idx) < 2:
        return (0.0, 0.0, 0.0)
    i0, i1 = idx[0], idx[-1]
    dt = exp.t_s[i1] - exp.t_s[i0]
    out = []
    for k in range(3):
        v_mean = sum(exp.velocity_ned_m_s[i][k] for i in idx) / len(idx)
        rate = (exp.position_ned_m[i1][k] - exp.position_ned_m[i0][k]) / dt if dt > 0 else 0.0
        out.append(v_mean - rate)
    return (out[0], out[1], out[2])


def replay(
    autopilot: str,
    exp: Experiment,
    vehicle_toml: str | Path | None = None,
    params: dict[str, float] | None = None,
    estimator_bias: bool = False,
    start_s: float = 0.0,
) -> Trace:
    """Replay ``exp`` into a fresh manual-clock mock over loopback MAVLink.

    Returns (t [s], estimated position NED [m], velocity NED [m/s], (t, tilt [deg])),
    sampled every 10 ms tick from t = 0 to the END marker.
    ``params``: parameter overrides, set over PARAM_SET before the replay.
    ``estimator_bias``: start the mock's estimator with the recording's velocity bias
    (:func:`velocity_bias`), decaying as the mock's wander model does (without its noise).
    ``start_s`` (<= 0): start from the recorded state at that time, holding the settle
    setpoint (sent at 50 Hz, as the recorder did) until t = 0; the trace then has samples
    before t = 0 too.
    """
    from pymavlink import mavutil

    from sitl_mocks.ardupilot import ArduPilotMock
    from sitl_mocks.px4 import Px4Mock

    if vehicle_toml is None:
        vehicle_toml = SIM_VEHICLE[autopilot]
    if start_s > 0.0:
        raise ValueError(f"start_s must be <= 0, got {start_s!r}")
    p0 = exp.position_at(start_s)
    v0 = _interp_list(list(exp.t_s), list(exp.velocity_ned_m_s), start_s)
    opts = MockOptions(
        vehicle_toml=vehicle_toml, start_airborne=True, start_position_ned_m=p0, seed=0
    )
    cls: Any = ArduPilotMock if autopilot == "ardupilot" else Px4Mock
    mock = cls(options=opts, manual_clock=True).start()
    kind = mock.link_description.split(":", 1)[0]
    url = f"udpout:127.0.0.1:{mock.port}" if kind == "udpin" else f"tcp:127.0.0.1:{mock.port}"
    dialect = "ardupilotmega" if autopilot == "ardupilot" else "common"
    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect=dialect)
    m = conn.mav
    tick = mock.TICK_S

    def send(sp: Any) -> None:
        m.set_position_target_local_ned_send(
            0, 1, 1, sp.frame, sp.type_mask, *sp.position_ned_m, *sp.velocity_ned_m_s,
            *sp.acceleration_ned_m_s2, 0.0, 0.0,
        )  # fmt: skip

    def drain() -> None:
        while conn.recv_match(blocking=False) is not None:
            pass

    try:
        m.heartbeat_send(6, 8, 0, 0, 0)
        mock.advance(tick)
        for name, value in (params or {}).items():
            # the parameter's own MAV_PARAM_TYPE (PX4 refuses a mismatch; packs ints bytewise)
            d = mock.params.definition(name)
            raw = float(value)
            if d.is_int and mock.PARAM_BYTEWISE:
                raw = struct.unpack("<f", struct.pack("<i", round(value)))[0]
            m.param_set_send(1, 1, name.encode(), raw, d.mav_type)
        mock.advance(tick)
        for name, value in (params or {}).items():
            if not math.isclose(mock.params.get(name), value, rel_tol=1e-6, abs_tol=0.5):
                raise RuntimeError(f"{autopilot} mock did not take PARAM_SET {name}={value!r}")
        # into GUIDED / OFFBOARD, holding the settle setpoint
        send(exp.previous_setpoint)
        mock.advance(tick)
        custom = 4 if autopilot == "ardupilot" else 6
        m.command_long_send(1, 1, 176, 0, 1, custom, 0, 0, 0, 0, 0)
        send(exp.previous_setpoint)
        mock.advance(tick)
        send(exp.previous_setpoint)
        mock.advance(tick)
        drain()
        want = "GUIDED" if autopilot == "ardupilot" else "OFFBOARD"
        if mock.truth().mode != want:
            raise RuntimeError(f"{autopilot} mock did not enter {want}: {mock.truth().mode}")
        # the recorded state at t = 0
        with mock._lock:
            mock.sim.position_ned_m = list(p0)
            b = velocity_bias(exp, start_s) if estimator_bias else (0.0, 0.0, 0.0)
            mock.sim.velocity_bias_ned_m_s = list(b)
            mock.sim.velocity_ned_m_s = [v0[i] - b[i] for i in range(3)]
            if mock.sim.controller is not None:
                mock.sim.controller.reset()
        t0 = mock.sim_time_s()
        ts: list[float] = []
        pos: list[tuple[float, float, float]] = []
        vel: list[tuple[float, float, float]] = []
        tilt: list[tuple[float, float]] = []
        k = 0
        sps = exp.setpoints
        n_pre = round(-start_s / tick)
        n_ticks = n_pre + math.ceil(exp.end_s / tick) + 1
        for step in range(n_ticks):
            t = start_s + step * tick
            if t < -1e-9 and step % 2 == 0:
                send(exp.previous_setpoint)
            while k < len(sps) and sps[k].t_s <= t + 1e-9:
                send(sps[k])
                k += 1
            mock.advance(tick)
            if step % 5 == 0:
                drain()
            tr = mock.truth()
            s = mock.sim
            t_here = start_s + tr.sim_time_s - t0
            ts.append(t_here)
            pos.append(tr.estimated_position_ned_m)
            vel.append(tr.velocity_ned_m_s)
            c = math.cos(s.roll_rad) * math.cos(s.pitch_rad)
            tilt.append((t_here, math.degrees(math.acos(max(-1.0, min(1.0, c))))))
        return ts, pos, vel, tilt
    finally:
        conn.close()
        mock.stop()


def compare(autopilot: str, exp: Experiment, estimator_bias: bool = False, **kw: Any) -> Comparison:
    """Replay ``exp`` (:func:`replay`) and compare the mock's position with the recorded
    one. ``estimator_bias``: start the mock's estimator with the recorded velocity bias."""
    ts, pos, vel, tilt = replay(autopilot, exp, estimator_bias=estimator_bias, **kw)
    t_end = exp.move_s + 4.0
    u = command_direction(exp)
    diffs, along = [], []
    for t, p in zip(exp.t_s, exp.position_ned_m, strict=True):
        if 0.0 <= t <= t_end:
            q = _interp_list(ts, pos, t)
            diffs.append(math.dist(p, q))
            along.append(sum((q[i] - p[i]) * u[i] for i in range(3)))
    rms = math.sqrt(sum(d * d for d in diffs) / len(diffs))
    rms_along = math.sqrt(sum(d * d for d in along) / len(along))
    real = figures(
        exp, list(exp.t_s), list(exp.position_ned_m), list(exp.velocity_ned_m_s), list(exp.tilt_deg)
    )
    mock = figures(exp, ts, pos, vel, tilt)
    return Comparison(autopilot, exp.name, rms, rms_along, max(diffs), real, mock)


def compare_all(autopilot: str, root: str | Path | None = None, **kw: Any) -> list[Comparison]:
    exps = load_experiments(recording_path(autopilot, root))
    return [compare(autopilot, exps[name], **kw) for name in EXPERIMENTS]


def _fmt(x: float | None, nd: int = 2) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl_mocks.calibrate", description=__doc__)
    ap.add_argument("--autopilot", choices=("ardupilot", "px4"), action="append")
    ap.add_argument("--root", help="folder of the conformance recordings")
    ap.add_argument("--json", action="store_true")
    ap.add_argument(
        "--estimator-bias",
        action="store_true",
        help="start the mock's estimator with the velocity bias recorded before t = 0",
    )
    a = ap.parse_args(argv)
    out: list[Comparison] = []
    for autopilot in a.autopilot or ["ardupilot", "px4"]:
        path = recording_path(autopilot, a.root)
        if not path.exists():
            print(f"recording not found: {path}", file=sys.stderr)
            return 2
        out.extend(compare_all(autopilot, a.root, estimator_bias=a.estimator_bias))
    if a.json:
        print(json.dumps([asdict(c) for c in out], indent=1))
        return 0
    print(
        "| autopilot | experiment | RMS diff 3-D / along (m) | max diff (m) "
        "| RMS err vs cmd, move+hold, real / mock (m) | delay real / mock (s) "
        "| overshoot real / mock (m) | peak accel real / mock (m/s^2) "
        "| peak tilt real / mock (deg) | peak speed real / mock (m/s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c in out:
        r, m = c.real, c.mock
        print(
            f"| {c.autopilot} | {c.experiment} | {c.rms_diff_m:.2f} / {c.rms_along_m:.2f} | "
            f"{c.max_diff_m:.2f} | {_fmt(r.rms_cmd_all_m)} / {_fmt(m.rms_cmd_all_m)} | "
            f"{_fmt(r.delay_s)} / {_fmt(m.delay_s)} | {r.overshoot_m:.2f} / {m.overshoot_m:.2f} | "
            f"{r.peak_accel_m_s2:.2f} / {m.peak_accel_m_s2:.2f} | "
            f"{r.peak_tilt_deg:.1f} / {m.peak_tilt_deg:.1f} | "
            f"{r.peak_speed_m_s:.2f} / {m.peak_speed_m_s:.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

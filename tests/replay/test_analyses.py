"""Unit tests of the replay's building blocks: quantiles, the drag fit, the decimator, the
watchdog adapter (it must give the live watchdog's own decisions), detection and the CSV."""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest

from mavtraj.replay import detect_format, replay_file
from mavtraj.replay.analyses import Decimator, DragFit, Quantiles, body_z_ned
from mavtraj.replay.types import StateSample, Warnings
from mavtraj.replay.watchdog_adapter import WatchdogInput, replay_decide
from mavtraj.watchdog import Action, Reason, WatchdogLimits


def test_quantiles_match_numpy_within_one_percent() -> None:
    rng = np.random.default_rng(7)
    x = rng.lognormal(mean=-1.0, sigma=1.2, size=20000)
    q = Quantiles()
    for v in x:
        q.add(float(v))
    for p in (0.5, 0.95):
        got = q.quantile(p)
        assert got is not None
        want = float(np.quantile(x, p))
        assert abs(got - want) <= 0.011 * want
    assert q.max == pytest.approx(float(x.max()), rel=1e-15)
    assert q.summary()["mean"] == pytest.approx(float(x.mean()), rel=1e-9)
    assert Quantiles().summary()["p50"] is None


def _synthetic_fit(theta: float, noise: float, seconds: float) -> DragFit:
    """A multirotor weaving about with thrust along body z and drag -theta v."""
    rng = random.Random(3)
    fit = DragFit()
    g = 9.81
    for k in range(int(seconds * 10)):
        t = 0.1 * k
        v = (3 * math.sin(0.7 * t), 2 * math.cos(0.4 * t), 0.5 * math.sin(0.3 * t))
        f = (1.5 * math.sin(1.1 * t), 1.0 * math.cos(0.9 * t), -g + 0.3 * math.sin(t))  # T/m
        a = (
            f[0] - theta * v[0] + rng.gauss(0, noise),
            f[1] - theta * v[1] + rng.gauss(0, noise),
            g + f[2] - theta * v[2] + rng.gauss(0, noise),
        )
        n = math.sqrt(sum(c * c for c in f))
        b = (-f[0] / n, -f[1] / n, -f[2] / n)  # body z points against the thrust
        fit.add(t, a, v, b)
    return fit


def test_drag_fit_recovers_theta_with_an_honest_interval() -> None:
    res = _synthetic_fit(0.4, 0.2, 120.0).result(mass_kg=2.0)
    assert res["identifiable"]
    lo, hi = res["ci95_per_s"]
    assert lo < 0.4 < hi and hi - lo < 0.1
    assert res["kd_kg_s"] == pytest.approx(2.0 * res["kd_over_m_per_s"])


def test_drag_fit_says_when_it_cannot_tell() -> None:
    fit = DragFit()
    for k in range(600):  # hover: no velocity across the thrust axis
        fit.add(0.1 * k, (0.0, 0.0, 0.0), (0.0, 0.0, 0.01), (0.0, 0.0, 1.0))
    res = fit.result(1.0)
    assert not res["identifiable"] and "too little motion" in res["reason"]
    assert not DragFit().result(1.0)["identifiable"]


def test_drag_blocks_stay_bounded() -> None:
    fit = DragFit()
    for k in range(200000):
        fit.add(0.1 * k, (0.1, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    assert len(fit.blocks) <= DragFit.MAX_BLOCKS
    assert fit.result(1.0)["kd_over_m_per_s"] == pytest.approx(-0.1)


def test_body_z_level_and_tilted() -> None:
    assert body_z_ned(0.0, 0.0, 1.0) == pytest.approx((0.0, 0.0, 1.0))
    # pitch nose-down 30 deg facing north: thrust (against body z) leans north
    bz = body_z_ned(0.0, -math.radians(30), 0.0)
    assert bz[0] == pytest.approx(-0.5) and bz[2] == pytest.approx(math.sqrt(3) / 2)


def test_decimator_is_bounded() -> None:
    d = Decimator(cap=100)
    for k in range(100000):
        d.add((float(k),))
    assert len(d.rows) < 100 and d.stride >= 1024
    ts = [r[0] for r in d.rows]
    assert ts == sorted(ts) and ts[0] == 0.0


def _state(**kw: object) -> StateSample:
    base: dict[str, object] = dict(
        t_s=10.0,
        position_ned_m=(0.0, 0.0, -5.0),
        velocity_ned_m_s=(0.0, 0.0, 0.0),
        yaw_rad=0.0,
        roll_rad=0.0,
        pitch_rad=0.0,
        mode="GUIDED",
        guided=True,
        armed=True,
        landed="in_air",
        heartbeat_t_s=None,
        autopilot_t_s=10.0,
        host_t_s=None,
    )
    base.update(kw)
    return StateSample(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("state", "t", "expected", "replans", "want"),
    [
        (_state(), 10.0, (0.0, 0.0, -5.0), 0, (Action.CONTINUE, Reason.NOMINAL)),
        (_state(), 10.0, (2.0, 0.0, -5.0), 0, (Action.REPLAN, Reason.DEVIATION)),
        (_state(), 10.0, (2.0, 0.0, -5.0), 3, (Action.HOLD, Reason.DEVIATION)),
        (_state(), 10.0, (20.0, 0.0, -5.0), 0, (Action.HOLD, Reason.LARGE_DEVIATION)),
        (_state(), 11.5, None, 0, (Action.HOLD, Reason.TELEMETRY_LOST)),
        (_state(heartbeat_t_s=5.0, host_t_s=10.0), 10.0, None, 0, (Action.ABORT, Reason.LINK_LOST)),
        (_state(mode="LOITER", guided=False), 10.0, None, 0, (Action.ABORT, Reason.PILOT_TAKEOVER)),
        (_state(armed=False), 10.0, None, 0, (Action.ABORT, Reason.DISARMED)),
    ],
)
def test_adapter_gives_the_live_watchdogs_decisions(
    state: StateSample,
    t: float,
    expected: tuple[float, float, float] | None,
    replans: int,
    want: tuple[Action, Reason],
) -> None:
    d = replay_decide(WatchdogInput(t, state, expected, replans, False), WatchdogLimits())
    assert (d.action, d.reason) == want


def test_adapter_as_if_guided() -> None:
    st = _state(mode="STABILIZE", guided=False)
    d = replay_decide(WatchdogInput(10.0, st, None, 0, True), WatchdogLimits())
    assert d.action is Action.CONTINUE


def test_watchdog_replay_holds_on_a_telemetry_gap(tmp_path: Path) -> None:
    rows = ["t_s,n_m,e_m,d_m,vn_m_s,ve_m_s,vd_m_s,mode,armed,sp_n_m,sp_e_m,sp_d_m"]
    for k in range(100):
        t = 0.1 * k + (2.0 if k >= 50 else 0.0)  # a 2.1 s hole at 4.9 s
        rows.append(f"{t:.2f},0,0,-5,0,0,0,GUIDED,1,0,0,-5")
    p = tmp_path / "gap.csv"
    p.write_text("\n".join(rows) + "\n")
    res = replay_file(p)
    (seg,) = res["segments"]
    wd = seg["watchdog"]
    assert wd["stopped"]["reason"] == "telemetry_lost"
    assert 5.9 < wd["stopped"]["t_s"] < 6.1  # 1 s (telemetry_timeout_s) after the last sample
    assert seg["tracking"]["position_error_m"]["max"] == 0.0


def test_warnings_are_deduplicated_and_bounded() -> None:
    w = Warnings(limit=3)
    for k in range(10):
        w.add("same", "the same thing")
        w.add(f"k{k}", f"thing {k}")
    out = w.as_list()
    assert out[0] == "the same thing (10 times)"
    assert len(out) == 3 + 1 and out[-1].startswith("more warnings")


def test_detect_by_content_not_name(tmp_path: Path) -> None:
    from tests.replay.conftest import shared_log

    src = shared_log("pyulog_sample_ulg")
    p = tmp_path / "flight.tlog"  # a ULog misnamed .tlog
    p.write_bytes(src.read_bytes()[:4096])
    assert detect_format(p) == "ulog"
    c = tmp_path / "x.dat"
    c.write_text("# comment\nt_s,n_m,e_m,d_m,vn_m_s,ve_m_s,vd_m_s\n")
    assert detect_format(c) == "csv"


def test_vectorised_euler_matches_the_scalar_one() -> None:
    from mavtraj.replay.modes import quat_to_euler
    from mavtraj.replay.ulog_reader import _euler

    rng = np.random.default_rng(1)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    got = _euler(q)
    for k in range(len(q)):
        assert got[k] == pytest.approx(quat_to_euler(*q[k]), abs=1e-12)

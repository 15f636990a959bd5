"""Each shared log reads, segments and replays to its golden output, and agrees with what the
logs' READMEs say about them (../shared/data/logs/README.md, ../shared/data/conformance/README.md).
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from mavtraj.replay import replay_file
from tests.replay.conftest import GOLDEN, LOGS, shared_log
from tests.replay.make_golden import golden_view


def _close(a: Any, b: Any, path: str) -> None:
    if isinstance(a, dict):
        assert sorted(a) == sorted(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.fixture(scope="module")
def results() -> dict[str, dict[str, Any]]:
    return {}


def _replay(name: str, cache: dict[str, dict[str, Any]]) -> dict[str, Any]:
    if name not in cache:
        cache[name] = replay_file(shared_log(name))
    return cache[name]


@pytest.mark.parametrize("name", sorted(LOGS))
def test_golden(name: str, results: dict[str, dict[str, Any]]) -> None:
    res = _replay(name, results)
    want = json.loads((GOLDEN / f"{name}.json").read_text())
    _close(golden_view(res), want, name)
    # strict JSON all the way down
    json.dumps({k: v for k, v in res.items() if not k.startswith("_")}, allow_nan=False)


def _modes(res: dict[str, Any]) -> list[str]:
    return [s["mode"] for s in res["segments"]]


def test_dronekit_real_flight_modes_and_gcs_ignored(results: dict[str, dict[str, Any]]) -> None:
    res = _replay("dronekit_tlog", results)
    # README: Stabilize / Loiter / RTL; the GCS (system 255) heartbeats are not the autopilot
    assert set(_modes(res)) == {"STABILIZE", "LOITER", "RTL"}
    assert res["position_source"] == "LOCAL_POSITION_NED"
    assert res["setpoint_samples"] == 0
    for s in res["segments"]:
        assert s["tracking"]["available"] is False
        assert s["watchdog"]["reference"] == "mavtraj plan"
    assert any("gap" in w for w in res["warnings"])  # LOCAL_POSITION_NED pauses for 66 s


def test_quadplane_guided_window(results: dict[str, dict[str, Any]]) -> None:
    res = _replay("quadplane_tlog", results)
    guided = [s for s in res["segments"] if s["mode"] == "GUIDED"]
    assert len(guided) == 1
    # README: GUIDED from about 85 s to 123 s into the log (QuadPlane's own names: QLOITER...)
    t0 = res["start_s"]
    assert abs(guided[0]["start_s"] - t0 - 85) < 1.5
    assert abs(guided[0]["end_s"] - t0 - 123) < 1.5
    assert "QLOITER" in _modes(res) and "QLAND" in _modes(res)
    assert res["setpoint_source"] == "POSITION_TARGET_GLOBAL_INT"
    # a fixed-wing's drag is not the multirotor model's: it must not be claimed
    assert res["drag"]["identifiable"] is False


def test_arducopter_bin_matches_its_session(results: dict[str, dict[str, Any]]) -> None:
    res = _replay("arducopter_bin", results)
    assert _modes(res) == ["GUIDED", "LAND"]
    g, land = res["segments"]
    # conformance README: armed at 42.9 s, LAND commanded at 110.31 s (MSG GCS:LAND)
    assert 42.9 <= g["start_s"] < 43.1
    assert 110.31 <= land["start_s"] < 110.5
    # the same session's tlog, on the same (boot) clock, has the GUIDED segment end there too
    tl = _replay("arducopter_conformance_tlog", results)
    tg = next(s for s in tl["segments"] if s["mode"] == "GUIDED")
    assert abs(tg["end_s"] - g["end_s"]) < 0.15
    # ArduCopter shapes its targets: the PSC target is tracked to decimetres
    assert g["tracking"]["position_error_m"]["p95"] < 0.5
    assert land["watchdog"]["stopped"]["reason"] == "disarmed"


def test_px4_sih_ulog_matches_its_session(results: dict[str, dict[str, Any]]) -> None:
    res = _replay("px4_sih_ulg", results)
    off = next(s for s in res["segments"] if s["mode"] == "OFFBOARD")
    land = next(s for s in res["segments"] if s["mode"] == "AUTO.LAND")
    # README: "Landing at current position" at 38.73 s, disarm at 50.68 s
    assert abs(off["end_s"] - 38.73) < 0.05
    assert abs(land["end_s"] - 50.68) < 0.05
    # the 10 m step at 16.12 s: the tracking error reaches ~10 m; peak speed 5.10 m/s
    assert 9.5 < off["tracking"]["position_error_m"]["max"] < 10.5
    assert abs(off["flown"]["max_speed_m_s"] - 5.1) < 0.4
    # SIH's drag: SIH_KDV 1 N/(m/s) on SIH_MASS 1 kg -> kd/m = 1 /s
    d = res["drag"]
    assert d["identifiable"]
    assert 0.75 < d["kd_over_m_per_s"] < 1.1


def test_px4_conformance_tlog_drag_contains_sih_value(results: dict[str, dict[str, Any]]) -> None:
    d = _replay("px4_conformance_tlog", results)["drag"]
    lo, hi = d["ci95_per_s"]
    assert d["identifiable"] and lo <= 1.0 <= hi  # SIH_KDV / SIH_MASS = 1 /s


def test_pyulog_sample_modes(results: dict[str, dict[str, Any]]) -> None:
    res = _replay("pyulog_sample_ulg", results)
    assert _modes(res) == [
        "AUTO.LOITER",
        "AUTO.TAKEOFF",
        "AUTO.LOITER",
        "AUTO.RTL",
        "AUTO.LOITER",
    ]
    assert res["setpoint_source"] == "trajectory_setpoint"

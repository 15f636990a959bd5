"""``mavtraj plan`` with the autopilots' envelope flags: JSON fields, replay, exit codes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mavtraj.cli import main

ROOT = Path(__file__).resolve().parents[2]
P4 = str(ROOT / "configs" / "vehicles" / "dji_phantom4pro.toml")
# issue 8's flight (NED): 10 m north, 5 m east, 5 m up, from rest to rest
HOP = ["--from", "0,0,0", "--to", "10,5,-5"]
PX4_FLAGS = [
    "--max-horizontal-speed", "12",
    "--max-climb-speed", "3",
    "--max-descent-speed", "1.5",
    "--max-horizontal-accel", "5",
    "--max-up-accel", "4",
    "--max-down-accel", "3",
    "--max-tilt", "45",
]  # fmt: skip
PEAKS = (
    "max_horizontal_speed_m_s",
    "max_climb_speed_m_s",
    "max_descent_speed_m_s",
    "max_horizontal_acceleration_m_s2",
    "max_up_acceleration_m_s2",
    "max_down_acceleration_m_s2",
)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _strict(text: str) -> dict:
    def bad(c: str) -> None:
        raise AssertionError(f"non-strict JSON constant {c}")

    return json.loads(text, parse_constant=bad)


def test_plan_envelope_json_reports_peaks_and_binding(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    rc, out, err = run(capsys, "plan", "--vehicle", P4, *HOP, *PX4_FLAGS, "--json")
    assert rc == 0, err
    d = _strict(out)
    assert d["status"] == "limit_binding"
    assert d["binding_limits"] == ["max_horizontal_acceleration_m_s2"]
    limits = {"max_horizontal_speed_m_s": 12.0, "max_climb_speed_m_s": 3.0,
              "max_descent_speed_m_s": 1.5, "max_horizontal_acceleration_m_s2": 5.0,
              "max_up_acceleration_m_s2": 4.0, "max_down_acceleration_m_s2": 3.0}  # fmt: skip
    for key in PEAKS:
        assert d["problem"][key] == limits[key]
        assert d[key] <= limits[key] * (1 + 1e-9)
        assert 0.0 <= d["t_" + key.rsplit("_m_s", 1)[0] + "_s"] <= d["duration_s"]
    assert d["max_horizontal_acceleration_m_s2"] == pytest.approx(5.0, rel=1e-7)
    assert d["max_tilt_deg"] <= 45.0
    # the dumped problem replays to the same plan
    dumped = tmp_path / "problem.json"
    dumped.write_text(out)
    rc, out2, _ = run(capsys, "plan", "--problem", str(dumped), "--json")
    assert rc == 0
    assert _strict(out2)["duration_s"] == d["duration_s"]


def test_plan_envelope_text_names_the_binding_limit(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "plan", "--vehicle", P4, *HOP, "--max-up-accel", "1.5")
    assert rc == 0
    assert "binding limits:    max_up_acceleration_m_s2" in out
    assert "peak vertical:" in out


def test_plan_envelope_infeasible_exit_1_strict_json(capsys: pytest.CaptureFixture[str]) -> None:
    # starts climbing at 4 m/s (NED: -4 down): a 3 m/s climb limit cannot hold
    rc, out, err = run(
        capsys, "plan", "--vehicle", P4, "--from", "0,0,0,0,0,-4", "--to", "10,5,-5",
        "--max-climb-speed", "3", "--json",
    )  # fmt: skip
    assert rc == 1
    d = _strict(out)
    assert d["status"] == "infeasible"
    assert d["duration_s"] is None and d["cost"] is None
    assert err.count("\n") == 1
    assert "max_climb_speed_m_s=3.0 is below the start climb speed 4.0 m/s" in err


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--max-up-accel", "-3"], "max_up_acceleration_m_s2 must be > 0, got -3.0"),
        (["--max-climb-speed", "nan"], "max_climb_speed_m_s must be finite"),
        (["--gravity", "0", "--max-descent-speed", "2"], "max_descent_speed_m_s needs gravity"),
    ],
)
def test_plan_envelope_bad_input_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], match: str
) -> None:
    rc, out, err = run(capsys, "plan", "--mass", "1.4", *HOP, *argv)
    assert rc == 2
    assert out == ""
    assert err.count("\n") == 1
    assert match in err


def test_plan_envelope_pareto_respects_limits(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(
        capsys, "plan", "--vehicle", P4, *HOP, "--max-horizontal-accel", "3", "--pareto", "4",
        "--json",
    )  # fmt: skip
    assert rc == 0, err
    rows = _strict(out)
    assert [r["status"] for r in rows].count("limit_binding") >= 2
    assert all(math.isfinite(r["duration_s"]) for r in rows)

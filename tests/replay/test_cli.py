"""`mavtraj replay` end to end on one log: summary, strict JSON, segments, report, plot,
--write-profile, argument errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from mavtraj.cli import main
from mavtraj.config import load_vehicle
from tests.replay.conftest import shared_log


def _strict(text: str) -> Any:
    def no_const(name: str) -> Any:
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=no_const)


def test_json_has_the_contract_keys(capsys: pytest.CaptureFixture[str]) -> None:
    log = shared_log("arducopter_bin")
    assert main(["replay", str(log), "--json", "--no-progress"]) == 0
    out = _strict(capsys.readouterr().out)
    for key in ("format", "duration_s", "state_samples", "segments", "warnings"):
        assert key in out
    assert out["format"] == "dataflash"
    for seg in out["segments"]:
        for key in ("mode", "start_s", "end_s", "tracking", "what_if", "watchdog", "flown"):
            assert key in seg
    assert {"drag", "tracking"} <= set(out)
    assert not any(k.startswith("_") for k in out)


def test_summary_lists_modes_and_drag(capsys: pytest.CaptureFixture[str]) -> None:
    log = shared_log("px4_sih_ulg")
    assert main(["replay", str(log), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "OFFBOARD" in out and "AUTO.LAND" in out
    assert "drag: kd/m =" in out


def test_list_segments_has_no_analyses(capsys: pytest.CaptureFixture[str]) -> None:
    log = shared_log("dronekit_tlog")
    assert main(["replay", str(log), "--list-segments", "--json", "--no-progress"]) == 0
    out = _strict(capsys.readouterr().out)
    assert [s["mode"] for s in out["segments"]] == [
        "STABILIZE",
        "LOITER",
        "STABILIZE",
        "RTL",
        "STABILIZE",
    ]
    assert all("what_if" not in s for s in out["segments"])


def test_segment_by_mode_and_by_window(capsys: pytest.CaptureFixture[str]) -> None:
    log = shared_log("arducopter_bin")
    assert main(["replay", str(log), "--segment", "land", "--json", "--no-progress"]) == 0
    out = _strict(capsys.readouterr().out)
    assert [s["mode"] for s in out["segments"]] == ["LAND"]
    # the window around the aggressive experiment (BIN times: EXP aggressive at 80.232 s)
    assert main(["replay", str(log), "--segment", "80.2:86.8", "--json", "--no-progress"]) == 0
    out = _strict(capsys.readouterr().out)
    (seg,) = out["segments"]
    assert seg["mode"] == "GUIDED"
    assert 80.2 <= seg["start_s"] < 80.4 and 86.6 < seg["end_s"] <= 86.8
    assert out["state_samples"] == seg["state_samples"] == 66  # XKF1 at 10 Hz


def test_report_plot_and_profile(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = shared_log("px4_sih_ulg")
    report, plot, prof = tmp_path / "r.json", tmp_path / "p.png", tmp_path / "v.toml"
    rc = main(
        [
            "replay",
            str(log),
            "--report",
            str(report),
            "--plot",
            str(plot),
            "--write-profile",
            str(prof),
            "--no-progress",
        ]
    )
    assert rc == 0
    capsys.readouterr()
    r = _strict(report.read_text())
    assert plot.read_bytes().startswith(b"\x89PNG")
    p = load_vehicle(prof)  # the written profile is a valid profile
    d = r["drag"]
    assert math.isclose(p.drag_kg_s, d["kd_kg_s"], rel_tol=1e-12)
    assert math.isclose(p.mass_kg, 1.388)


def test_write_profile_refuses_unidentifiable_drag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = shared_log("pyulog_sample_ulg")
    rc = main(["replay", str(log), "--write-profile", str(tmp_path / "v.toml"), "--no-progress"])
    assert rc == 2
    assert "not identifiable" in capsys.readouterr().err
    assert not (tmp_path / "v.toml").exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--segment", "5:1"], "START < END"),
        (["--segment", "a:b"], "needs numbers"),
        (["--vehicle", "no/such.toml"], "no/such.toml"),
    ],
)
def test_bad_arguments(args: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    log = shared_log("pyulog_sample_ulg")
    assert main(["replay", str(log), *args, "--no-progress"]) == 2
    assert needle in capsys.readouterr().err


def test_missing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["replay", str(tmp_path / "nothing.tlog"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "nothing.tlog" in err and "Traceback" not in err


def test_progress_bar_on_a_long_log_goes_to_stderr(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import sys

    log = shared_log("px4_sih_ulg")  # 11.6 MB: over the 2 MB threshold
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert main(["replay", str(log), "--json"]) == 0
    out, err = capsys.readouterr()
    _strict(out)  # stdout stays strict JSON
    assert "B/s" in err or "MB" in err  # tqdm's byte counter


def test_default_profile_missing_is_a_clear_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    import mavtraj.replay.engine as engine

    monkeypatch.setattr(engine, "DEFAULT_PROFILE", tmp_path / "none.toml")
    log = shared_log("pyulog_sample_ulg")
    assert main(["replay", str(log), "--no-progress"]) == 2
    assert "give --vehicle FILE.toml" in capsys.readouterr().err

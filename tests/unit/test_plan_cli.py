"""``mavtraj plan``: JSON contract, exit codes, one-line errors, plots and Pareto output."""

from __future__ import annotations

import csv
import json
from itertools import pairwise
from pathlib import Path

import pytest

from mavtraj.cli import main

ROOT = Path(__file__).resolve().parents[2]
P4 = str(ROOT / "configs" / "vehicles" / "dji_phantom4pro.toml")
CASE1 = ["--from", "-1.5,0,1,1,0,-1", "--to", "10,2,5,0,2,0", "--frame", "enu"]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_plan_json_contract_reproduces_paper_case1(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(
        capsys,
        "plan",
        "--vehicle",
        P4,
        "--drag-model",
        "paper",
        "--gravity",
        "9.8",
        "--time-weight",
        "1",
        *CASE1,
        "--json",
    )
    assert rc == 0, err
    d = json.loads(out)
    for key in ("status", "duration_s", "cost", "method", "characteristic_q", "max_speed_m_s"):
        assert key in d
    assert d["status"] == "ok"
    assert d["method"] == "exact"
    assert d["duration_s"] == pytest.approx(2.6813056, abs=5e-7)
    assert d["cost"] == pytest.approx(355.80801, abs=5e-5)
    assert d["characteristic_q"] == pytest.approx(0.15716017, abs=1e-8)
    assert d["frame"] == "enu"


def test_plan_text_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "c1.png"
    rc, out, _ = run(capsys, "plan", "--vehicle", P4, *CASE1, "--duration", "3", "--plot", str(png))
    assert rc == 0
    assert "duration:          3.000000 s" in out
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_infeasible_exit_1_with_reason(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "plan", "--vehicle", P4, *CASE1, "--max-speed", "1", "--json")
    assert rc == 1
    assert json.loads(out)["status"] == "infeasible"
    assert err.count("\n") == 1
    assert "below the start speed" in err


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--mass", "-1", "--from", "0,0,0", "--to", "1,0,0"], "--mass must be > 0"),
        (["--mass", "1", "--from", "0,0", "--to", "1,0,0"], "--from needs 3 or 6"),
        (["--mass", "1", "--from", "0,x,0", "--to", "1,0,0"], "--from item 1 is not a number"),
        (["--mass", "1", "--from", "0,0,0", "--to", "1,0,nan"], "--to item 2 must be finite"),
        (
            ["--mass", "1", "--from", "0,0,0", "--to", "1,0,0", "--duration", "-1"],
            "--duration must be in [0.001, 1e+06] s, got -1.0",
        ),
        (
            ["--vehicle", "/nonexistent.toml", "--from", "0,0,0", "--to", "1,0,0"],
            "cannot read vehicle profile",
        ),
        (["--from", "0,0,0", "--to", "1,0,0"], "give --vehicle"),
    ],
)
def test_plan_bad_input_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], match: str
) -> None:
    rc, out, err = run(capsys, "plan", *argv)
    assert rc == 2
    assert out == ""
    assert err.count("\n") == 1
    assert match in err


def test_plan_pareto_csv_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    csv_path, png = tmp_path / "p.csv", tmp_path / "p.png"
    rc, _, err = run(
        capsys,
        "plan",
        "--vehicle",
        P4,
        *CASE1,
        "--no-limits",
        "--pareto",
        "9",
        "--pareto-csv",
        str(csv_path),
        "--pareto-plot",
        str(png),
    )
    assert rc == 0, err
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 9
    tf = [float(r["duration_s"]) for r in rows]
    effort = [float(r["effort"]) for r in rows]
    # A larger C_I buys a shorter flight with more control effort (the paper's Fig. 3).
    assert all(a > b for a, b in pairwise(tf))
    assert all(a < b for a, b in pairwise(effort))
    assert png.stat().st_size > 10_000


def test_plan_problem_replay(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, out, _ = run(capsys, "plan", "--vehicle", P4, *CASE1, "--max-speed", "5", "--json")
    assert rc == 0
    dumped = tmp_path / "problem.json"
    dumped.write_text(out)
    first = json.loads(out)
    rc, out2, _ = run(capsys, "plan", "--problem", str(dumped), "--json")
    assert rc == 0
    second = json.loads(out2)
    assert second["duration_s"] == first["duration_s"]
    assert second["status"] == "limit_binding"

"""``mavtraj plan`` under hostile input (issue 7): one-line exit-2 errors naming the flag,
never a traceback, never an "ok" plan with NaN in it, strict JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavtraj.cli import main

ROOT = Path(__file__).resolve().parents[2]
P4 = str(ROOT / "configs" / "vehicles" / "dji_phantom4pro.toml")
BASE = ["plan", "--from", "0,0,0", "--to", "10,2,-5", "--mass", "1.4"]


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--duration", "1e-300"], "--duration"),
        (["--duration", "1e308"], "--duration"),
        (["--drag", "1e308"], "--drag"),
        (["--gravity", "1e308"], "--gravity"),
        (["--gravity=-9.81"], "--gravity"),
        (["--drag", "1", "--wind", "1e200,0,0"], "--wind"),
        (["--pareto", "0"], "--pareto"),
        (["--pareto", "100000000"], "--pareto"),
        (["--pareto-csv", "x.csv"], "needs --pareto"),
        (["--plot", "/proc/x.png"], "--plot"),
        (["--plot", "out.bmp"], "unsupported extension"),
        (["--pareto", "3", "--pareto-csv", "/proc/x.csv"], "--pareto-csv"),
        (["--pareto", "3", "--pareto-plot", "noext"], "--pareto-plot"),
        (["--to", "1e300,0,0"], "--to"),
    ],
)
def test_absurd_inputs_are_refused_naming_the_flag(extra, fragment, capsys):
    rc, _, err = run(capsys, *BASE, *extra)
    assert rc == 2, err
    assert fragment in err and len(err.strip().splitlines()) == 1, err


def test_a_directory_is_not_a_plot(tmp_path, capsys):
    rc, _, err = run(capsys, *BASE, "--plot", str(tmp_path))
    assert rc == 2 and "is a directory" in err
    assert not Path(str(tmp_path) + ".png").exists()


@pytest.mark.parametrize(
    "doc",
    [[1, 2], 3, None, "problem", {"problem": "x"}, {"vehicle": "quad"},
     {"start": {"position_m": [0, 0, 0]}, "goal": {"position_m": [1, 0, 0]},
      "vehicle": {"mass_kg": 1.4}, "duration_s": "3"},
     {"start": {"position_m": [0, 0, 0]}, "goal": {"position_m": [1, 0, 0]},
      "vehicle": {"mass_kg": 1.4}, "duration_s": True},
     {"start": {"position_m": [0, 0, 0]}, "goal": {"position_m": [1, 0, 0]},
      "vehicle": {"mass_kg": 1.4}, "duration_s": 1e308}],
)  # fmt: skip
def test_malformed_problem_files_are_one_line_errors(doc, tmp_path, capsys):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    rc, _, err = run(capsys, "plan", "--problem", str(path))
    assert rc == 2, err
    assert "--problem" in err and len(err.strip().splitlines()) == 1, err


def test_a_valid_problem_still_replays(tmp_path, capsys):
    rc, out, _ = run(capsys, *BASE, "--json")
    assert rc == 0
    path = tmp_path / "p.json"
    path.write_text(out, encoding="utf-8")
    rc, out2, err = run(capsys, "plan", "--problem", str(path), "--json")
    assert rc == 0, err
    assert json.loads(out2)["duration_s"] == pytest.approx(json.loads(out)["duration_s"])


def test_infeasible_json_is_strict_and_limits_are_reported(capsys):
    rc, out, _ = run(capsys, "plan", "--vehicle", P4, "--from", "0,0,0,9,0,0", "--to", "10,0,0",
                     "--max-speed", "5", "--json")  # fmt: skip
    assert rc == 1
    s = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert s["status"] == "infeasible"
    assert s["limits"]["max_speed_m_s"] == {"value": 5.0, "source": "--max-speed"}
    assert s["limits"]["max_thrust_n"] == {"value": 30.0, "source": f"profile {P4}"}


def test_the_solver_never_returns_ok_with_non_finite_numbers():
    import warnings

    from mavtraj.solver import BoundaryState, Vehicle, solve

    v = Vehicle(1.4, 0.08, 10.0, (0.0, 0.0, 9.81))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow on the way is expected
        for d in (1e-300, 1e308):
            sol = solve(BoundaryState((0, 0, 0)), BoundaryState((10, 0, 0)), v, d)
            assert sol.status == "infeasible" and sol.trajectory is None and sol.message

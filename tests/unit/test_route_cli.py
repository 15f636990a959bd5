"""``mavtraj plan --route``: route files (local and geodetic), JSON, plot, exit codes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mavtraj.cli import main
from mavtraj.errors import ConfigError
from mavtraj.route_cli import load_route, parse_route

ROOT = Path(__file__).resolve().parents[2]
P4 = str(ROOT / "configs" / "vehicles" / "dji_phantom4pro.toml")
FIREFLY = str(ROOT / "configs" / "vehicles" / "sikorsky_firefly.toml")
SQUARE = str(ROOT / "configs" / "routes" / "square_ned.toml")
SURVEY = str(ROOT / "configs" / "routes" / "survey_geodetic.toml")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_square_json_totals_legs_and_saving(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "plan", "--route", SQUARE, "--vehicle", P4, "--json")
    assert rc == 0, err
    d = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert d["status"] == "ok"
    assert d["frame"] == "ned" and d["vehicle"] == "DJI Phantom 4 Pro"
    assert len(d["legs"]) == 4  # closed: back to the start
    assert sum(leg["duration_s"] for leg in d["legs"]) == pytest.approx(d["duration_s"])
    assert sum(leg["cost"] for leg in d["legs"]) == pytest.approx(d["cost"])
    assert d["legs"][-1]["velocity_out_m_s"] == [0.0, 0.0, 0.0]
    save = d["saving_vs_stop_at_each_pct"]
    assert save["cost"] > 5.0 and save["effort"] > 5.0 and save["time"] > 5.0
    base = d["stop_at_each"]
    assert base["cost"] > d["cost"]
    assert save["cost"] == pytest.approx(100 * (base["cost"] - d["cost"]) / base["cost"])
    assert d["max_speed_m_s"] <= 20.0  # the profile's limit


def test_text_output_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "route.png"
    rc, out, err = run(capsys, "plan", "--route", SURVEY, "--vehicle", P4, "--plot", str(png))
    assert rc == 0, err
    assert "stop at each:" in out and "saving" in out
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_geodetic_waypoints_are_converted_around_the_origin() -> None:
    r = load_route(SURVEY)
    assert r.frame == "ned" and r.origin == (47.397742, 8.545594, 488.0)
    # independent check: a degree of latitude at 47.4 deg is 111.18 km (WGS-84 meridian
    # arc), a degree of longitude 111.32 km * cos(lat) * (1 + small)
    np.testing.assert_allclose(r.waypoints_m[0], (0.0, 0.0, -15.0), atol=1e-6)
    assert r.waypoints_m[1][0] == pytest.approx(0.00045 * 111_180.0, rel=2e-3)
    assert r.waypoints_m[2][1] == pytest.approx(
        0.000265 * 111_320.0 * math.cos(math.radians(47.398)), rel=5e-3
    )
    np.testing.assert_allclose(r.waypoints_m[:, 2], -15.0, atol=1e-3)  # same altitude
    assert r.stop_at == (4,)


def test_enu_frame_and_duration_flag(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "r.toml"
    f.write_text(
        '[route]\nframe = "enu"\n'
        "[[waypoint]]\nposition_m = [0, 0, 10]\n"
        "[[waypoint]]\nposition_m = [30, 0, 10]\nvelocity_m_s = [0, 3, 0]\n"
        "[[waypoint]]\nposition_m = [30, 30, 15]\n",
        encoding="utf-8",
    )
    rc, out, err = run(capsys, "plan", "--route", str(f), "--vehicle", P4, "--json",
                       "--duration", "30")  # fmt: skip
    assert rc == 0, err
    d = json.loads(out)
    assert d["frame"] == "enu"
    assert d["duration_s"] == pytest.approx(30.0, rel=1e-12)
    assert d["legs"][0]["velocity_out_m_s"] == [0.0, 3.0, 0.0]
    assert d["problem"]["vehicle"]["gravity_m_s2"] == [0.0, 0.0, -9.81]  # ENU: z up


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[route]\ncolour = 1\n", "unknown key route.colour"),
        ("[[waypoint]]\nposition_m = [0, 0, 0]\n", "at least 2"),
        ("[[waypoint]]\nposition_m = [0, 0, 0]\n[[waypoint]]\nposition = [1, 0, 0]\n",
         "unknown key 'position' in waypoint 1"),
        ("[[waypoint]]\nposition_m = [0, 0, 0]\n[[waypoint]]\nposition_m = [1, nan, 0]\n",
         "waypoint 1 position_m item 1"),
        ("[[waypoint]]\nposition_m = [0, 0, 0]\n[[waypoint]]\nlat_deg = 1.0\nlon_deg = 2.0\n"
         "alt_m = 3.0\n", "give an [origin]"),
        ("[[waypoint]]\nposition_m = [0, 0, 0]\n[[waypoint]]\nposition_m = [1, 0, 0]\n"
         "stop = 1\n", "waypoint 1 stop"),
        ("[mission]\n", "unknown table [mission]"),
        ('[route]\nframe = "xyz"\n', "route.frame"),
    ],
)  # fmt: skip
def test_bad_route_files_name_the_key(text: str, needle: str) -> None:
    import tomllib

    with pytest.raises(ConfigError) as exc:
        parse_route(tomllib.loads(text), "r.toml")
    assert needle in str(exc.value)
    assert "r.toml" in str(exc.value)


def test_bad_input_is_exit_2_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "dup.toml"
    f.write_text(
        "[[waypoint]]\nposition_m = [0, 0, 0]\n[[waypoint]]\nposition_m = [0, 0, 0]\n",
        encoding="utf-8",
    )
    rc, _, err = run(capsys, "plan", "--route", str(f), "--vehicle", P4)
    assert rc == 2
    assert "waypoints_m[0] and [1]" in err and len(err.strip().splitlines()) == 1
    rc, _, err = run(capsys, "plan", "--route", str(tmp_path / "missing.toml"), "--vehicle", P4)
    assert rc == 2 and "cannot read route file" in err


def test_infeasible_limit_is_exit_1_naming_the_leg(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "plan", "--route", SQUARE, "--vehicle", P4, "--max-thrust", "5",
                       "--json")  # fmt: skip
    assert rc == 1
    d = json.loads(out)
    assert d["status"] == "infeasible" and d["cost"] is None
    assert "leg " in err and "max_thrust_n=5.0" in err


def test_limit_binding_route_on_the_helicopter(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "plan", "--route", SQUARE, "--vehicle", FIREFLY, "--max-speed", "2",
                       "--json")  # fmt: skip
    assert rc == 0, err
    d = json.loads(out)
    assert d["status"] == "limit_binding"
    assert d["max_speed_m_s"] <= 2.0 * (1 + 1e-9)
    assert d["limit_factor"] > 1.0

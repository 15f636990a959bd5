"""Vehicle profiles: the shipped ones load; malformed ones fail naming the key and file."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavtraj.config import load_vehicle, parse_vehicle
from mavtraj.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["dji_phantom4pro.toml", "sikorsky_firefly.toml"])
def test_shipped_profiles_load(name: str) -> None:
    prof = load_vehicle(ROOT / "configs" / "vehicles" / name)
    assert prof.mass_kg > 0
    ned = prof.vehicle("ned")
    enu = prof.vehicle("enu")
    assert ned.gravity_m_s2 == (0.0, 0.0, prof.gravity_m_s2)
    assert enu.gravity_m_s2 == (0.0, 0.0, -prof.gravity_m_s2)
    assert prof.aero() is None
    assert prof.max_speed_m_s is not None and prof.max_speed_m_s > 0


def test_paper_drag_model_builds_aero() -> None:
    prof = parse_vehicle(
        {
            "vehicle": {
                "mass_kg": 1.388,
                "drag_model": "paper",
                "drag_coefficient": 0.3,
                "length_m": 0.35,
                "air_density_kg_m3": 1.225,
            }
        }
    )
    veh = prof.vehicle("enu")
    assert veh.aero is not None
    assert veh.drag_kg_s == 0.0
    assert veh.aero.characteristic_value(1.388, 12.338962679253067) == pytest.approx(
        0.15716017450195346, rel=1e-14
    )


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"vehicle": {"mass_kg": 1.0, "masss": 2}}, r"unknown key vehicle.masss = 2"),
        ({"vehicle": {"mass_kg": 1.0}, "planner": {}}, r"unknown table \[planner\]"),
        ({"vehicle": {"drag_kg_s": 0.1}}, r"missing required key vehicle.mass_kg"),
        ({"vehicle": {"mass_kg": -1.0}}, r"vehicle.mass_kg must be > 0, got -1.0"),
        ({"vehicle": {"mass_kg": "1"}}, r"vehicle.mass_kg must be a number, got '1'"),
        ({"vehicle": {"mass_kg": True}}, r"vehicle.mass_kg must be a number, got True"),
        ({"vehicle": {"mass_kg": float("nan")}}, r"vehicle.mass_kg must be finite"),
        ({"vehicle": {"mass_kg": 1.0, "drag_kg_s": -2}}, r"vehicle.drag_kg_s must be >= 0"),
        ({"vehicle": {"mass_kg": 1.0, "drag_model": "cubic"}}, r"drag_model must be 'linear' or"),
        ({"vehicle": {"mass_kg": 1.0, "drag_model": "paper"}}, r"needs drag_coefficient, length_m"),
        ({}, r"missing \[vehicle\] table"),
    ],
)
def test_bad_profiles(doc: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_vehicle(doc, "test.toml")


def test_unreadable_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read vehicle profile"):
        load_vehicle(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\nmass_kg = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_vehicle(bad)


# ---------------------------------------------------------------- [limits] (planning limits)
def test_shipped_profiles_have_planning_limits() -> None:
    p4 = load_vehicle(ROOT / "configs" / "vehicles" / "dji_phantom4pro.toml")
    assert p4.limits.max_tilt_deg == 25.0
    assert p4.limits.max_climb_speed_m_s == 5.0
    assert p4.limits.max_descent_speed_m_s == 3.0
    assert p4.limits.max_horizontal_accel_m_s2 == 4.0
    ff = load_vehicle(ROOT / "configs" / "vehicles" / "sikorsky_firefly.toml")
    assert ff.limits.max_tilt_deg == 20.0
    assert ff.limits.max_horizontal_accel_m_s2 is None  # not given: unknown, not invented


def test_limits_table_is_optional() -> None:
    prof = parse_vehicle({"vehicle": {"mass_kg": 1.0}})
    assert prof.limits.max_tilt_deg is None and prof.limits.max_up_accel_m_s2 is None


@pytest.mark.parametrize(
    ("limits", "match"),
    [
        ({"max_tilt": 30}, r"unknown key limits.max_tilt = 30 \(known: "),
        ({"max_tilt_deg": 90}, r"limits.max_tilt_deg must be below 90, got 90.0"),
        ({"max_tilt_deg": 0}, r"limits.max_tilt_deg must be > 0, got 0.0"),
        ({"max_climb_speed_m_s": -1}, r"limits.max_climb_speed_m_s must be > 0, got -1.0"),
        ({"max_up_accel_m_s2": float("inf")}, r"limits.max_up_accel_m_s2 must be finite"),
        ({"max_down_accel_m_s2": "3"}, r"limits.max_down_accel_m_s2 must be a number, got '3'"),
        ({"max_horizontal_accel_m_s2": True}, r"max_horizontal_accel_m_s2 must be a number"),
    ],
)
def test_bad_limits(limits: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_vehicle({"vehicle": {"mass_kg": 1.0}, "limits": limits}, "test.toml")


def test_limits_must_be_a_table() -> None:
    with pytest.raises(ConfigError, match=r"test.toml: \[limits\] must be a table"):
        parse_vehicle({"vehicle": {"mass_kg": 1.0}, "limits": 3}, "test.toml")

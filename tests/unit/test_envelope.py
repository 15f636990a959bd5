"""The autopilot envelope: parameter names, mapping to SI planning limits, tightest-of layers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mavtraj.config import load_vehicle
from mavtraj.envelope import (
    LIMIT_FIELDS,
    PlanningLimits,
    autopilot_limits,
    combine_limits,
    envelope_param_names,
    profile_limits,
    stock_autopilot_limits,
)
from mavtraj.errors import InvalidInputError
from mavtraj.link.base import AutopilotKind

ROOT = Path(__file__).resolve().parents[2]
CONFORMANCE = ROOT.parent / "shared" / "data" / "conformance"
P4 = ROOT / "configs" / "vehicles" / "dji_phantom4pro.toml"


def _dump(name: str) -> dict[str, float]:
    path = CONFORMANCE / name
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared/ not beside the checkout)")
    out: dict[str, float] = {}
    for line in path.read_text().splitlines():
        key, _, value = line.partition("\t")
        out[key] = float(value)
    return out


def test_param_names_are_the_issue_lists() -> None:
    assert envelope_param_names("px4") == (
        "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_ACC_HOR",
        "MPC_ACC_HOR_MAX", "MPC_ACC_UP_MAX", "MPC_ACC_DOWN_MAX", "MPC_TILTMAX_AIR",
        "MPC_JERK_AUTO", "MPC_JERK_MAX",
    )  # fmt: skip
    assert set(envelope_param_names(AutopilotKind.ARDUPILOT)) == {
        "ANGLE_MAX", "PSC_ANGLE_MAX", "WPNAV_SPEED", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN",
        "WPNAV_ACCEL", "WPNAV_ACCEL_Z", "PSC_JERK_XY", "PSC_JERK_Z",
    }  # fmt: skip
    assert envelope_param_names(AutopilotKind.OTHER) == ()
    with pytest.raises(InvalidInputError, match="autopilot must be 'px4' or 'ardupilot'"):
        envelope_param_names("inav")


def test_the_real_dumps_have_every_name() -> None:
    for kind, dump in (("px4", "px4_sih_params.txt"), ("ardupilot", "arducopter_sitl_params.txt")):
        params = _dump(dump)
        assert [n for n in envelope_param_names(kind) if n not in params] == []


def test_arducopter_dump_maps_to_si_with_margins() -> None:
    env = autopilot_limits("ardupilot", _dump("arducopter_sitl_params.txt"))
    lim = env.limits
    assert lim.max_horizontal_speed_m_s == pytest.approx(10.0 * 0.9)  # WPNAV_SPEED 1000 cm/s
    assert lim.max_climb_speed_m_s == pytest.approx(2.5 * 0.9)
    assert lim.max_descent_speed_m_s == pytest.approx(1.5 * 0.9)
    # WPNAV_ACCEL 250 cm/s^2 x 0.8 = 2.0, but the shaper's jerk (PSC_JERK_XY 5 m/s^3) ramps an
    # acceleration step within 0.3 s only up to 5 x 0.3 x 0.8 = 1.2 m/s^2: the tighter counts
    assert lim.max_horizontal_accel_m_s2 == pytest.approx(5.0 * 0.3 * 0.8)
    assert lim.max_up_accel_m_s2 == lim.max_down_accel_m_s2 == pytest.approx(1.0 * 0.8)
    assert lim.max_tilt_deg == pytest.approx(30.0 * 0.8)  # ANGLE_MAX 3000 cdeg; PSC_ANGLE_MAX 0
    assert lim.max_horizontal_jerk_m_s3 == pytest.approx(4.0)
    assert env.sources["max_tilt_deg"] == "autopilot:ANGLE_MAX"
    assert env.sources["max_horizontal_accel_m_s2"] == "autopilot:PSC_JERK_XY"
    assert env.sources["max_up_accel_m_s2"] == "autopilot:WPNAV_ACCEL_Z"
    assert env.missing == () and env.ignored == {}
    # without PSC_JERK_XY, WPNAV_ACCEL bounds it
    no_jerk = {k: v for k, v in _dump("arducopter_sitl_params.txt").items() if k != "PSC_JERK_XY"}
    assert autopilot_limits("ardupilot", no_jerk).limits.max_horizontal_accel_m_s2 == (
        pytest.approx(2.5 * 0.8)
    )
    # the conformance diagonal (2.31 m/s^2 horizontal, tracked at 0.11 m RMS) is what the
    # plan may ask; the aggressive quintic (9.24 m/s^2, flown at 4.6 and overshot 3.6 m) is not
    assert lim.max_horizontal_accel_m_s2 < 2.31 < 9.24


def test_px4_dump_maps_to_si_with_margins() -> None:
    env = autopilot_limits(AutopilotKind.PX4, _dump("px4_sih_params.txt"))
    lim = env.limits
    assert lim.max_horizontal_speed_m_s == pytest.approx(12.0 * 0.9)
    assert lim.max_climb_speed_m_s == pytest.approx(3.0 * 0.9)
    assert lim.max_descent_speed_m_s == pytest.approx(1.5 * 0.9)
    assert lim.max_horizontal_accel_m_s2 == pytest.approx(3.0 * 0.8)  # MPC_ACC_HOR (< _MAX 5)
    assert env.sources["max_horizontal_accel_m_s2"] == "autopilot:MPC_ACC_HOR"
    assert lim.max_up_accel_m_s2 == 4.0 and lim.max_down_accel_m_s2 == 3.0
    assert lim.max_tilt_deg == pytest.approx(36.0)  # MPC_TILTMAX_AIR 45 deg, saturated at 46-48
    assert lim.max_horizontal_jerk_m_s3 == pytest.approx(3.2)  # MPC_JERK_AUTO 4 < MPC_JERK_MAX 8
    assert lim.max_vertical_jerk_m_s3 is None


def test_missing_and_bad_parameters_are_tolerated_and_named() -> None:
    env = autopilot_limits(
        "px4", {"MPC_XY_VEL_MAX": 12.0, "MPC_TILTMAX_AIR": math.nan, "MPC_ACC_HOR": -1.0}
    )
    assert env.limits.max_horizontal_speed_m_s == pytest.approx(10.8)
    assert env.limits.max_tilt_deg is None
    assert env.limits.max_horizontal_accel_m_s2 is None
    assert set(env.ignored) == {"MPC_TILTMAX_AIR", "MPC_ACC_HOR"}
    assert "not a finite number: nan" in env.ignored["MPC_TILTMAX_AIR"]
    assert "MPC_Z_VEL_MAX_UP" in env.missing and "MPC_XY_VEL_MAX" not in env.missing
    assert autopilot_limits("px4", {}).limits == PlanningLimits()


def test_psc_angle_max_replaces_angle_max_when_set() -> None:
    env = autopilot_limits("ardupilot", {"ANGLE_MAX": 4500, "PSC_ANGLE_MAX": 20})
    assert env.limits.max_tilt_deg == pytest.approx(16.0)
    assert env.sources["max_tilt_deg"] == "autopilot:PSC_ANGLE_MAX"
    env = autopilot_limits("ardupilot", {"ANGLE_MAX": 4500, "PSC_ANGLE_MAX": 0})
    assert env.limits.max_tilt_deg == pytest.approx(36.0)
    assert env.ignored == {}


def test_stock_limits_equal_the_dumps() -> None:
    for kind, dump in (("px4", "px4_sih_params.txt"), ("ardupilot", "arducopter_sitl_params.txt")):
        stock = stock_autopilot_limits(kind)
        assert stock.limits == autopilot_limits(kind, _dump(dump)).limits
        assert all(s.startswith("default:") for s in stock.sources.values())


def test_planning_limits_validate_and_give_solver_kwargs() -> None:
    lim = PlanningLimits(max_tilt_deg=30, max_horizontal_accel_m_s2=2.0, max_thrust_n=30.0)
    assert lim.max_tilt_deg == 30.0 and isinstance(lim.max_tilt_deg, float)
    assert lim.as_solver_kwargs() == {
        "max_horizontal_acceleration_m_s2": 2.0,
        "max_tilt_deg": 30.0,
        "max_thrust_n": 30.0,
    }
    solver_limits = lim.to_solver_limits()  # the solver's own Limits, same names
    assert solver_limits.max_horizontal_acceleration_m_s2 == 2.0
    assert solver_limits.max_tilt_deg == 30.0 and solver_limits.max_speed_m_s is None
    slower = lim.scaled_accelerations(0.5)
    assert slower.max_horizontal_accel_m_s2 == 1.0 and slower.max_thrust_n == 30.0
    assert math.tan(math.radians(slower.max_tilt_deg or 0)) == pytest.approx(
        0.5 * math.tan(math.radians(30.0))
    )
    assert (
        "max_horizontal_jerk_m_s3"
        not in PlanningLimits(max_horizontal_jerk_m_s3=4).as_solver_kwargs()
    )
    for bad, match in (
        ({"max_tilt_deg": 90.0}, "max_tilt_deg must be below 90, got 90.0"),
        ({"max_climb_speed_m_s": 0.0}, "max_climb_speed_m_s must be finite and > 0, got 0.0"),
        ({"max_up_accel_m_s2": math.nan}, "max_up_accel_m_s2 must be finite and > 0, got nan"),
        ({"max_speed_m_s": "5"}, "max_speed_m_s must be a number or None, got '5'"),
    ):
        with pytest.raises(InvalidInputError, match=match):
            PlanningLimits(**bad)  # type: ignore[arg-type]


def test_profile_limits_from_the_shipped_profile() -> None:
    prof = load_vehicle(P4)
    lim = profile_limits(prof)
    assert lim.max_tilt_deg == 25.0
    assert lim.max_speed_m_s == 20.0 and lim.max_thrust_n == 30.0
    assert lim.max_horizontal_speed_m_s == 14.0


def test_combine_takes_the_tightest_with_sources_and_strict_json() -> None:
    prof = profile_limits(load_vehicle(P4))  # tilt 25, h-accel 4, climb 5, descent 3
    ap = autopilot_limits("ardupilot", _dump("arducopter_sitl_params.txt"))  # tilt 24, acc 2
    flags = PlanningLimits(max_tilt_deg=30.0, max_climb_speed_m_s=1.0)
    res = combine_limits(profile=prof, autopilot=ap, flags=flags)
    lim, src = res.limits, res.sources
    assert lim.max_tilt_deg == pytest.approx(24.0) and src["max_tilt_deg"] == "autopilot:ANGLE_MAX"
    assert lim.max_climb_speed_m_s == 1.0 and src["max_climb_speed_m_s"] == "flag"
    assert lim.max_horizontal_accel_m_s2 == pytest.approx(1.2)
    assert src["max_horizontal_accel_m_s2"] == "autopilot:PSC_JERK_XY"
    assert lim.max_thrust_n == 30.0 and src["max_thrust_n"] == "profile"
    assert lim.max_horizontal_speed_m_s == pytest.approx(9.0)  # WPNAV_SPEED 9 < profile 14
    assert lim.max_vertical_jerk_m_s3 == pytest.approx(4.0)
    out = res.to_json()
    assert set(out) == set(LIMIT_FIELDS)
    assert out["max_tilt_deg"] == {"value": pytest.approx(24.0), "source": "autopilot:ANGLE_MAX"}
    json.dumps(out, allow_nan=False)  # strict JSON


def test_combine_without_autopilot_and_with_defaults() -> None:
    res = combine_limits(profile=PlanningLimits(max_tilt_deg=25.0))
    assert res.limits.max_tilt_deg == 25.0 and res.source("max_tilt_deg") == "profile"
    assert res.to_json()["max_up_accel_m_s2"] == {"value": None, "source": None}
    res = combine_limits(
        profile=PlanningLimits(max_tilt_deg=40.0), defaults=stock_autopilot_limits("px4")
    )
    assert res.limits.max_tilt_deg == 40.0  # defaults only fill what nothing else gives
    assert res.limits.max_up_accel_m_s2 == 4.0
    assert res.source("max_up_accel_m_s2") == "default:MPC_ACC_UP_MAX"
    res = combine_limits(defaults=PlanningLimits(max_speed_m_s=5.0))
    assert res.source("max_speed_m_s") == "default"
    # ties go to the flag
    res = combine_limits(
        profile=PlanningLimits(max_tilt_deg=30), flags=PlanningLimits(max_tilt_deg=30)
    )
    assert res.source("max_tilt_deg") == "flag"
    assert combine_limits().to_json()["max_tilt_deg"] == {"value": None, "source": None}

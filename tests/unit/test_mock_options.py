"""Options, vehicle profiles and connection strings of sitl_mocks."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_mocks import Faults, MockConfigError, MockOptions, ScheduledFault, load_vehicle
from sitl_mocks.link import parse_link


def test_builtin_vehicle_is_the_small_quad() -> None:
    v = load_vehicle(None)
    assert v.mass_kg == pytest.approx(1.388)
    assert v.max_thrust_n > v.mass_kg * v.gravity_m_s2


def test_profiles_load_vehicle_and_mock_tables() -> None:
    p4 = load_vehicle("configs/vehicles/dji_phantom4pro.toml")
    assert (p4.mass_kg, p4.drag_kg_s, p4.max_tilt_deg) == (1.388, 0.08, 35.0)
    heli = load_vehicle("configs/vehicles/sikorsky_firefly.toml")
    assert heli.mass_kg == 930.0 and heli.thrust_time_constant_s == 0.3


def test_unknown_mock_key_is_named(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text("[vehicle]\nmass_kg = 2.0\nmax_thrust_n = 50.0\n[mock]\nmax_tilt = 30\n")
    with pytest.raises(MockConfigError, match="'max_tilt'"):
        load_vehicle(path)


def test_simulator_airframes_load(tmp_path: Path) -> None:
    sitl = load_vehicle("sitl_mocks/vehicles/arducopter_sitl_quad.toml")
    assert (sitl.mass_kg, sitl.drag_kg_s, sitl.drag_quadratic_kg_m) == (3.0, 0.3, 0.129)
    sih = load_vehicle("sitl_mocks/vehicles/px4_sih_quadx.toml")
    assert (sih.mass_kg, sih.drag_kg_s, sih.max_thrust_n) == (1.0, 1.0, 20.0)
    path = tmp_path / "v.toml"
    path.write_text(
        "[vehicle]\nmass_kg = 2.0\nmax_thrust_n = 50.0\n[mock]\ndrag_quadratic_kg_m = -1\n"
    )
    with pytest.raises(MockConfigError, match="drag_quadratic_kg_m must be finite and >= 0"):
        load_vehicle(path)


def test_bad_profile_values_are_named(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text("[vehicle]\nmass_kg = 10.0\nmax_thrust_n = 50.0\n")
    with pytest.raises(MockConfigError, match="cannot lift"):
        load_vehicle(path)
    with pytest.raises(MockConfigError, match="cannot read"):
        load_vehicle(tmp_path / "missing.toml")


def test_options_and_faults_validate() -> None:
    with pytest.raises(MockConfigError, match="speedup"):
        MockOptions(speedup=0.0)
    with pytest.raises(MockConfigError, match="loss_up"):
        Faults(loss_up=1.5)
    with pytest.raises(MockConfigError, match="unknown fault kind"):
        ScheduledFault(1.0, "meteor")
    with pytest.raises(MockConfigError, match=r"wander_m_s must be finite and >= 0, got -0\.1"):
        Faults(wander_m_s=-0.1)
    assert Faults(schedule=(ScheduledFault(1.0, "reboot"),)).schedule[0].kind == "reboot"


def test_links_are_loopback_only_unless_allowed() -> None:
    assert parse_link("udpin:127.0.0.1:0", False).kind == "udpin"
    assert parse_link("tcpin:localhost:5760", False).port == 5760
    with pytest.raises(MockConfigError, match="loopback"):
        parse_link("udpin:0.0.0.0:14540", False)
    assert parse_link("udpin:0.0.0.0:14540", True).host == "0.0.0.0"
    with pytest.raises(MockConfigError, match="expected"):
        parse_link("serial:/dev/ttyS0", False)
    with pytest.raises(MockConfigError, match="needs a port"):
        parse_link("udpout:127.0.0.1:0", False)


def test_cli_args_round_trip_through_the_parser() -> None:
    from sitl_mocks.__main__ import build_parser
    from sitl_mocks.process import cli_args

    opts = MockOptions(speedup=3.5, seed=4, start_position_ned_m=(1.0, 2.0, -3.0),
                       start_airborne=True, ready_delay_s=0.7, wind_ned_m_s=(1.0, -1.0, 0.0),
                       spool_up_s=0.1, early_mode_override_s=2.0)  # fmt: skip
    faults = Faults(loss_up=0.1, loss_down=0.2, latency_s=0.05, jitter_s=0.01, gust_m_s=1.5,
                    wander_m_s=0.3, refuse_arm=True,
                    schedule=(ScheduledFault(4.0, "position_jump", (3.0, 0.0, -1.0)),
                              ScheduledFault(6.0, "pilot_takeover", mode="LOITER")))  # fmt: skip
    ns = build_parser().parse_args(cli_args("ardupilot", "tcpin:127.0.0.1:0", opts, faults, 3))
    assert (ns.autopilot, ns.link, ns.speedup, ns.seed, ns.system_id) == (
        "ardupilot", "tcpin:127.0.0.1:0", 3.5, 4, 3)  # fmt: skip
    assert ns.start == (1.0, 2.0, -3.0) and ns.airborne and ns.ready_delay == 0.7
    assert ns.wind == (1.0, -1.0, 0.0) and ns.spool_up == 0.1 and ns.early_override == 2.0
    assert not ns.clock_on_connect
    assert (ns.loss_up, ns.loss_down, ns.latency, ns.jitter, ns.gust) == (0.1, 0.2, 0.05, 0.01, 1.5)
    assert ns.wander == 0.3
    assert ns.refuse_arm and not ns.refuse_mode
    assert tuple(ns.fault) == faults.schedule

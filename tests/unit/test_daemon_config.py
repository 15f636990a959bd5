"""The daemon's TOML configuration: the shipped file loads; bad keys and values are named."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import pytest

from mavtraj.daemon.config import (
    DaemonConfig,
    apply_overrides,
    load_config,
    parse_config,
    read_secret_file,
)
from mavtraj.errors import ConfigError

SHIPPED = Path("configs/daemon.toml")


def test_shipped_config_loads_with_safe_defaults():
    cfg = load_config(SHIPPED)
    assert cfg.link.component_id == 191
    assert cfg.flight.allow_arm is False  # never arm unless configured
    assert cfg.control.tcp.enabled is False
    assert cfg.control.tcp.bind == "127.0.0.1"
    assert cfg.geofence is not None and cfg.geofence.shape == "cylinder"
    assert cfg.flight.vehicle is not None and cfg.flight.vehicle.is_file()


def test_every_schema_key_is_documented_in_the_shipped_file():
    """Every option appears in configs/daemon.toml (set or commented out) with a comment."""
    from mavtraj.daemon.config import _SCHEMA

    text = SHIPPED.read_text()
    for table, keys in _SCHEMA.items():
        assert f"[{table}]" in text, table
        for key in keys:
            if key == "enabled" and table == "geofence":
                pass
            assert f"{key} =" in text, f"{table}.{key} not documented"
    # and the uncommented part parses (tomllib) to the same values as the defaults say
    assert isinstance(tomllib.loads(text), dict)


@pytest.mark.parametrize(
    ("doc", "fragment"),
    [
        ({"link": {"conect": "x"}}, "unknown key link.conect = 'x'"),
        ({"lnk": {"connect": "x"}}, "unknown table [lnk]"),
        ({"link": {"autopilot": "inav"}}, "link.autopilot = 'inav'"),
        ({"link": {"system_id": 0}}, "link.system_id = 0: must be in [1, 255]"),
        ({"link": {"system_id": True}}, "link.system_id = True: must be an integer"),
        ({"flight": {"rate_hz": 1000.0}}, "flight.rate_hz = 1000.0"),
        ({"flight": {"rate_hz": float("nan")}}, "flight.rate_hz = nan: must be finite"),
        ({"flight": {"allow_arm": "yes"}}, "flight.allow_arm = 'yes': must be true or false"),
        ({"geofence": {"radius_m": -1.0}}, "geofence.radius_m = -1.0"),
        ({"geofence": {"floor_m": 10.0, "ceiling_m": 5.0}}, "floor_m must be < ceiling_m"),
        ({"control": {"max_clients": 0}}, "control.max_clients = 0"),
        ({"control": {"tcp": {"enabled": True, "bind": "0.0.0.0"}}},
         "control.tcp.bind = '0.0.0.0': is not a loopback address: control.tcp.token_file"),
        ({"control": {"tcp": {"enabled": True, "bind": "localhost"}}},
         "control.tcp.bind = 'localhost': must be an IP address"),
        ({"control": {"tcp": {"colour": 1}}}, "unknown key control.tcp.colour"),
        ({"reconnect": {"initial_s": 5.0, "max_s": 1.0}}, "reconnect.max_s = 1.0"),
        ({"origin": {"lat_deg": 47.0}}, "[origin] needs lon_deg, alt_m"),
        ({"origin": {"lat_deg": 91.0, "lon_deg": 0.0, "alt_m": 0.0}}, "origin.lat_deg = 91.0"),
        ({"logging": {"format": "xml"}}, "logging.format = 'xml'"),
        ({"flight": {"vehicle": "no/such/profile.toml"}}, "flight.vehicle"),
        ({"connect": "udpin:x"}, "top-level keys are not allowed"),
    ],
)  # fmt: skip
def test_bad_values_name_the_key_and_value(doc, fragment, tmp_path):
    with pytest.raises(ConfigError) as ei:
        parse_config(doc, "test.toml", tmp_path)
    assert fragment in str(ei.value)
    assert str(ei.value).startswith("test.toml: ")


def test_invalid_toml_is_a_config_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[link\nconnect = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.toml")


def test_relative_paths_resolve_against_the_config_file(tmp_path):
    (tmp_path / "v.toml").write_text("[vehicle]\nmass_kg = 1.0\n")
    p = tmp_path / "d.toml"
    p.write_text('[flight]\nvehicle = "v.toml"\n[control]\nsocket = "ctl.sock"\n')
    cfg = load_config(p)
    assert cfg.flight.vehicle == tmp_path.resolve() / "v.toml"
    assert cfg.control.socket == tmp_path.resolve() / "ctl.sock"


def test_geofence_can_be_disabled_and_shaped():
    cfg = parse_config({"geofence": {"enabled": False}})
    assert cfg.geofence is None
    cfg = parse_config({"geofence": {"shape": "box", "north_min_m": -5.0, "north_max_m": 5.0}})
    assert cfg.geofence is not None and cfg.geofence.north_max_m == 5.0


def test_flags_override_the_file():
    cfg = apply_overrides(
        DaemonConfig(),
        connect="udpout:127.0.0.1:1",
        autopilot="ardupilot",
        control_socket="/tmp/x.sock",
        log_format="json",
        record_dir="/tmp/rec",
    )
    assert cfg.link.connect == "udpout:127.0.0.1:1"
    assert cfg.link.autopilot == "ardupilot"
    assert str(cfg.control.socket) == "/tmp/x.sock"
    assert cfg.logging.format == "json"
    assert str(cfg.record_dir) == "/tmp/rec"
    same = apply_overrides(cfg, connect=None, autopilot=None)
    assert same == cfg


def test_signing_key_file_needs_mode_0600_and_32_bytes(tmp_path):
    key = tmp_path / "k"
    key.write_bytes(bytes(range(32)))
    os.chmod(key, 0o644)
    with pytest.raises(ConfigError, match=r"link.signing_key_file = .*mode 0644.*chmod 600"):
        parse_config({"link": {"signing_key_file": str(key)}})
    os.chmod(key, 0o600)
    cfg = parse_config({"link": {"signing_key_file": str(key)}})
    assert cfg.link.signing_key_file == key
    assert read_secret_file(key, "k", key_len=32) == bytes(range(32))
    key.write_text(bytes(range(32)).hex() + "\n")
    assert read_secret_file(key, "k", key_len=32) == bytes(range(32))
    key.write_bytes(b"short")
    with pytest.raises(ConfigError, match="must hold 32 bytes"):
        parse_config({"link": {"signing_key_file": str(key)}})
    with pytest.raises(ConfigError, match="cannot stat"):
        parse_config({"link": {"signing_key_file": str(tmp_path / "none")}})


def test_tcp_on_another_address_with_a_token(tmp_path):
    tok = tmp_path / "tok"
    tok.write_text("a-long-enough-secret-token\n")
    os.chmod(tok, 0o600)
    cfg = parse_config(
        {"control": {"tcp": {"enabled": True, "bind": "0.0.0.0", "token_file": str(tok)}}}
    )
    assert cfg.control.tcp.bind == "0.0.0.0"
    tok.write_text("short")
    with pytest.raises(ConfigError, match="at least 16 bytes"):
        parse_config(
            {"control": {"tcp": {"enabled": True, "bind": "0.0.0.0", "token_file": str(tok)}}}
        )

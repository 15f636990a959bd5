"""The daemon's configuration: a TOML file (``configs/daemon.toml`` documents every key),
strictly validated into frozen dataclasses; command-line flags override the file.

Unknown tables or keys, wrong types and out-of-range values raise
:class:`~mavtraj.errors.ConfigError` naming the key and the value; the daemon does not start
(and a SIGHUP reload keeps the previous configuration). Relative paths in the file are relative
to the file's directory.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import math
import os
import stat
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavtraj.daemon.geofence import Geofence
from mavtraj.errors import ConfigError, InvalidInputError
from mavtraj.frames import Geodetic

__all__ = [
    "ControlConfig",
    "DaemonConfig",
    "FlightConfig",
    "LinkConfig",
    "LoggingConfig",
    "ReconnectConfig",
    "TcpConfig",
    "apply_overrides",
    "load_config",
    "parse_config",
    "read_secret_file",
]

DEFAULT_SOCKET = "/run/mavtraj/control.sock"
COMPANION_COMPONENT_ID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER


@dataclass(frozen=True, slots=True)
class LinkConfig:
    connect: str = "udpin:127.0.0.1:14540"
    autopilot: str = "px4"
    system_id: int | None = None  # the autopilot's; None: the first one heard
    component_id: int = COMPANION_COMPONENT_ID  # ours (MAV_COMP_ID_ONBOARD_COMPUTER)
    baud: int = 57600
    clock: str = "auto"
    signing_key_file: Path | None = None  # MAVLink 2 signing secret (32 bytes), mode 0600


@dataclass(frozen=True, slots=True)
class ReconnectConfig:
    initial_s: float = 0.5
    max_s: float = 10.0
    factor: float = 2.0


@dataclass(frozen=True, slots=True)
class TcpConfig:
    enabled: bool = False
    bind: str = "127.0.0.1"
    port: int = 5790
    token_file: Path | None = None  # required when bind is not a loopback address


@dataclass(frozen=True, slots=True)
class ControlConfig:
    socket: Path = Path(DEFAULT_SOCKET)
    max_clients: int = 16
    client_queue: int = 256  # queued replies/events per client before it is dropped
    max_line_bytes: int = 65536
    tcp: TcpConfig = field(default_factory=TcpConfig)


@dataclass(frozen=True, slots=True)
class FlightConfig:
    vehicle: Path | None = None  # a vehicle profile (configs/vehicles/*.toml); None: Case 1
    allow_arm: bool = False
    takeoff_alt_m: float = 2.0
    max_tilt_deg: float | None = None
    rate_hz: float = 50.0
    default_hold_s: float = 1.0


@dataclass(frozen=True, slots=True)
class LoggingConfig:
    level: str = "info"
    format: str = "text"


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    link: LinkConfig = field(default_factory=LinkConfig)
    reconnect: ReconnectConfig = field(default_factory=ReconnectConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    flight: FlightConfig = field(default_factory=FlightConfig)
    geofence: Geofence | None = field(default_factory=Geofence)  # None: disabled
    origin: Geodetic | None = None
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    record_dir: Path | None = None
    source: str = "<defaults>"


# ---------------------------------------------------------------------- value checks
Check = Callable[[str, Any], Any]


def _err(source: str, key: str, value: Any, want: str) -> ConfigError:
    return ConfigError(f"{source}: {key} = {value!r}: {want}")


def _string(choices: tuple[str, ...] | None = None, nonempty: bool = True) -> Check:
    def check(key: str, v: Any) -> Any:
        if not isinstance(v, str):
            raise InvalidInputError("must be a string")
        if nonempty and not v:
            raise InvalidInputError("must not be empty")
        if choices is not None and v not in choices:
            raise InvalidInputError(f"must be one of {', '.join(choices)}")
        return v

    return check


def _int(lo: int, hi: int) -> Check:
    def check(key: str, v: Any) -> Any:
        if isinstance(v, bool) or not isinstance(v, int):
            raise InvalidInputError("must be an integer")
        if not lo <= v <= hi:
            raise InvalidInputError(f"must be in [{lo}, {hi}]")
        return v

    return check


def _float(lo: float, hi: float, lo_open: bool = False) -> Check:
    def check(key: str, v: Any) -> Any:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise InvalidInputError("must be a number")
        x = float(v)
        if not math.isfinite(x):
            raise InvalidInputError("must be finite")
        if x < lo or x > hi or (lo_open and x == lo):
            raise InvalidInputError(f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
        return x

    return check


def _bool(key: str, v: Any) -> Any:
    if not isinstance(v, bool):
        raise InvalidInputError("must be true or false")
    return v


def _path(key: str, v: Any) -> Any:
    if not isinstance(v, str) or not v:
        raise InvalidInputError("must be a non-empty path string")
    return v


# table -> key -> check (every key optional; defaults from the dataclasses)
_SCHEMA: dict[str, dict[str, Check]] = {
    "link": {
        "connect": _string(),
        "autopilot": _string(("px4", "ardupilot")),
        "system_id": _int(1, 255),
        "component_id": _int(1, 255),
        "baud": _int(1200, 4_000_000),
        "clock": _string(("auto", "wall", "autopilot")),
        "signing_key_file": _path,
    },
    "reconnect": {
        "initial_s": _float(0.0, 60.0, lo_open=True),
        "max_s": _float(0.0, 600.0, lo_open=True),
        "factor": _float(1.0, 10.0),
    },
    "control": {
        "socket": _path,
        "max_clients": _int(1, 1024),
        "client_queue": _int(8, 65536),
        "max_line_bytes": _int(1024, 1 << 20),
    },
    "control.tcp": {
        "enabled": _bool,
        "bind": _string(),
        "port": _int(1, 65535),
        "token_file": _path,
    },
    "flight": {
        "vehicle": _path,
        "allow_arm": _bool,
        "takeoff_alt_m": _float(0.5, 100.0),
        "max_tilt_deg": _float(5.0, 85.0),
        "rate_hz": _float(10.0, 100.0),
        "default_hold_s": _float(0.0, 3600.0),
    },
    "geofence": {
        "enabled": _bool,
        "shape": _string(("box", "cylinder", "none")),
        "radius_m": _float(0.0, 1e6, lo_open=True),
        "north_min_m": _float(-1e6, 1e6),
        "north_max_m": _float(-1e6, 1e6),
        "east_min_m": _float(-1e6, 1e6),
        "east_max_m": _float(-1e6, 1e6),
        "floor_m": _float(-1e4, 1e5),
        "ceiling_m": _float(-1e4, 1e5),
    },
    "origin": {
        "lat_deg": _float(-90.0, 90.0),
        "lon_deg": _float(-180.0, 180.0),
        "alt_m": _float(-1e4, 1e5),
    },
    "logging": {
        "level": _string(("debug", "info", "warning", "error")),
        "format": _string(("text", "json")),
    },
    "record": {"dir": _path},
}


def _flatten(data: Mapping[str, Any], source: str) -> dict[str, dict[str, Any]]:
    """{"control": {...,"tcp": {...}}} -> {"control": {...}, "control.tcp": {...}}, checked."""
    out: dict[str, dict[str, Any]] = {}

    def walk(prefix: str, table: Mapping[str, Any]) -> None:
        keys: dict[str, Any] = {}
        for k, v in table.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                if name not in _SCHEMA:
                    known = ", ".join(f"[{t}]" for t in _SCHEMA)
                    raise ConfigError(f"{source}: unknown table [{name}] (known: {known})")
                walk(name, v)
            elif not prefix:
                raise ConfigError(
                    f"{source}: {name} = {v!r}: top-level keys are not allowed; put it in a table"
                )
            else:
                keys[k] = v
        if prefix:
            out[prefix] = keys

    walk("", data)
    return out


def parse_config(
    data: Mapping[str, Any], source: str = "<memory>", base_dir: Path | None = None
) -> DaemonConfig:
    """Validate a parsed TOML document. ``base_dir`` resolves relative paths."""
    base = base_dir if base_dir is not None else Path.cwd()
    tables = _flatten(data, source)
    vals: dict[str, dict[str, Any]] = {t: {} for t in _SCHEMA}
    for table, keys in tables.items():
        schema = _SCHEMA[table]
        for k, v in keys.items():
            key = f"{table}.{k}"
            if k not in schema:
                raise ConfigError(
                    f"{source}: unknown key {key} = {v!r} (known in [{table}]: "
                    f"{', '.join(sorted(schema))})"
                )
            try:
                vals[table][k] = schema[k](key, v)
            except InvalidInputError as exc:
                raise _err(source, key, v, str(exc)) from None

    def path(v: str | None) -> Path | None:
        if v is None:
            return None
        p = Path(v).expanduser()
        return p if p.is_absolute() else (base / p)

    link_v = dict(vals["link"])
    for k in ("signing_key_file",):
        if k in link_v:
            link_v[k] = path(link_v[k])
    link = LinkConfig(**link_v)
    if link.signing_key_file is not None:
        read_secret_file(link.signing_key_file, "link.signing_key_file", source, key_len=32)

    rc = ReconnectConfig(**vals["reconnect"])
    if rc.max_s < rc.initial_s:
        raise _err(source, "reconnect.max_s", rc.max_s, f"must be >= initial_s ({rc.initial_s:g})")

    tcp_v = dict(vals["control.tcp"])
    if "token_file" in tcp_v:
        tcp_v["token_file"] = path(tcp_v["token_file"])
    tcp = TcpConfig(**tcp_v)
    if tcp.enabled:
        try:
            addr = ipaddress.ip_address(tcp.bind)
        except ValueError:
            raise _err(
                source, "control.tcp.bind", tcp.bind, "must be an IP address (no host names)"
            ) from None
        if not addr.is_loopback and tcp.token_file is None:
            raise _err(
                source,
                "control.tcp.bind",
                tcp.bind,
                "is not a loopback address: control.tcp.token_file is required",
            )
        if tcp.token_file is not None:
            read_secret_file(tcp.token_file, "control.tcp.token_file", source)
    ctl_v = dict(vals["control"])
    if "socket" in ctl_v:
        ctl_v["socket"] = path(ctl_v["socket"])
    control = ControlConfig(tcp=tcp, **ctl_v)

    fl_v = dict(vals["flight"])
    if "vehicle" in fl_v:
        fl_v["vehicle"] = path(fl_v["vehicle"])
        if not fl_v["vehicle"].is_file():
            raise _err(source, "flight.vehicle", str(fl_v["vehicle"]), "no such file")
    flight = FlightConfig(**fl_v)

    gf_v = dict(vals["geofence"])
    enabled = gf_v.pop("enabled", True)
    geofence: Geofence | None = None
    if enabled:
        try:
            geofence = Geofence(**gf_v)
        except InvalidInputError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    origin: Geodetic | None = None
    if vals["origin"]:
        missing = [k for k in ("lat_deg", "lon_deg", "alt_m") if k not in vals["origin"]]
        if missing:
            raise ConfigError(f"{source}: [origin] needs {', '.join(missing)}")
        origin = Geodetic(**vals["origin"])

    record = vals["record"].get("dir")
    return DaemonConfig(
        link=link,
        reconnect=rc,
        control=control,
        flight=flight,
        geofence=geofence,
        origin=origin,
        logging=LoggingConfig(**vals["logging"]),
        record_dir=path(record),
        source=source,
    )


def load_config(path: str | Path) -> DaemonConfig:
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read config {str(p)!r}: {exc.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_config(data, str(p), p.resolve().parent)


def apply_overrides(cfg: DaemonConfig, **flags: Any) -> DaemonConfig:
    """Flags win over the file. Known flags: connect, autopilot, control_socket, log_format,
    record_dir (None: not given)."""
    link, control, logging_, record = cfg.link, cfg.control, cfg.logging, cfg.record_dir
    if flags.get("connect") is not None:
        link = dataclasses.replace(link, connect=_string()("--connect", flags["connect"]))
    if flags.get("autopilot") is not None:
        link = dataclasses.replace(link, autopilot=flags["autopilot"])
    if flags.get("control_socket") is not None:
        control = dataclasses.replace(control, socket=Path(flags["control_socket"]))
    if flags.get("log_format") is not None:
        logging_ = dataclasses.replace(logging_, format=flags["log_format"])
    if flags.get("record_dir") is not None:
        record = Path(flags["record_dir"])
    return dataclasses.replace(cfg, link=link, control=control, logging=logging_, record_dir=record)


def read_secret_file(
    path: Path, key: str, source: str = "<config>", key_len: int | None = None
) -> bytes:
    """A secret from a file that only its owner may read (mode 0600 or stricter).

    ``key_len``: the secret must be that many raw bytes or twice as many hex digits (a
    trailing newline is ignored)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise _err(source, key, str(path), f"cannot stat: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise _err(source, key, str(path), "is not a regular file")
    if st.st_mode & 0o077:
        raise _err(
            source,
            key,
            str(path),
            f"mode {stat.S_IMODE(st.st_mode):04o} lets others read it; chmod 600 it",
        )
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise _err(source, key, str(path), f"cannot read: {exc.strerror}") from None
    secret = data.rstrip(b"\r\n")
    if key_len is not None:
        if len(secret) == 2 * key_len:
            try:
                secret = bytes.fromhex(secret.decode("ascii"))
            except (UnicodeDecodeError, ValueError):
                raise _err(source, key, str(path), "is not hex") from None
        elif len(data) == key_len:
            secret = data
        else:
            raise _err(
                source,
                key,
                str(path),
                f"must hold {key_len} bytes (or {2 * key_len} hex digits), has {len(secret)}",
            )
    elif len(secret) < 16:
        raise _err(source, key, str(path), f"must hold at least 16 bytes, has {len(secret)}")
    return secret

"""The control API's wire format: JSON lines, one request -> one reply carrying its ``id``.

Requests (UTF-8 JSON objects, one per line)::

    {"id": 1, "cmd": "goto", "arm": false, "goals": [
        {"ned": [10, 2, -5]},                                   # local NED [m]
        {"geodetic": {"lat_deg": 47.39, "lon_deg": 8.54, "alt_m": 500},
         "velocity_ned": [0, 0, 0], "max_speed_m_s": 5, "duration_s": 8,
         "time_weight": 10, "hold_s": 2}]}
    {"id": 2, "cmd": "hold"}      also "land", "cancel", "status", "subscribe"

``id`` is an integer or a string (required). Over TCP every request also carries ``"token"``.
Replies: ``{"id": 1, "ok": true, "result": {...}}`` or
``{"id": 1, "ok": false, "error": {"code": ..., "message": ..., "field": ...}}``.
Events (after ``subscribe``): ``{"event": "state"|"progress"|"flight_ended", "seq": n, ...}``.

Everything written is strict JSON (:func:`dumps`): NaN and infinities become null. Reading,
``NaN``/``Infinity`` literals and overflowing numbers are accepted by the parser only so that
the check can name the field that holds them.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mavtraj.daemon.engine_api import (
    MAX_WAYPOINTS,
    EngineEvent,
    EngineStatus,
    GotoRequest,
    Waypoint,
)
from mavtraj.errors import InvalidInputError, MavtrajError
from mavtraj.frames import Geodetic

__all__ = [
    "COMMANDS",
    "ProtocolError",
    "Request",
    "dumps",
    "error_reply",
    "event_dict",
    "json_safe",
    "ok_reply",
    "parse_request",
    "status_dict",
]

COMMANDS = ("goto", "hold", "land", "cancel", "status", "subscribe")
_COMMON_KEYS = {"id", "cmd", "token"}
_GOTO_KEYS = {"goals", "arm"}
_GOAL_KEYS = {
    "ned",
    "geodetic",
    "velocity_ned",
    "max_speed_m_s",
    "duration_s",
    "time_weight",
    "hold_s",
}
_GEODETIC_KEYS = ("lat_deg", "lon_deg", "alt_m")


class ProtocolError(MavtrajError):
    """A request that cannot be served; ``code``: bad_json, bad_request, unknown_command,
    unauthorized, ... ; ``field``: the offending field's path (e.g. ``goals[0].ned[2]``)."""

    def __init__(
        self, code: str, message: str, field: str | None = None, request_id: Any = None
    ) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.field = field
        self.request_id = request_id


@dataclasses.dataclass(frozen=True, slots=True)
class Request:
    id: int | str
    cmd: str
    token: str | None = None
    goto: GotoRequest | None = None


def _loads(line: bytes) -> Any:
    def constant(name: str) -> float:
        return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}[name]

    return json.loads(line, parse_constant=constant)


def _number(value: Any, field: str, rid: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ProtocolError("bad_request", f"{field} must be a number, got {value!r}", field, rid)
    x = float(value)
    if not math.isfinite(x):
        raise ProtocolError("bad_request", f"{field} must be finite, got {value!r}", field, rid)
    return x


def _vec3(value: Any, field: str, rid: Any) -> tuple[float, float, float]:
    if not isinstance(value, list):
        raise ProtocolError(
            "bad_request",
            f"{field} must be a list of 3 numbers [N, E, D], got {value!r}",
            field,
            rid,
        )
    if len(value) != 3:
        raise ProtocolError(
            "bad_request",
            f"{field} must have 3 components [N, E, D], got {len(value)}",
            field,
            rid,
        )
    a = [_number(x, f"{field}[{i}]", rid) for i, x in enumerate(value)]
    return (a[0], a[1], a[2])


def _unknown(obj: Mapping[str, Any], known: set[str], where: str, rid: Any) -> None:
    for k in obj:
        if k not in known:
            name = f"{where}.{k}" if where else k
            raise ProtocolError(
                "bad_request",
                f"unknown field {name!r} (known: {', '.join(sorted(known))})",
                name,
                rid,
            )


def _goal(obj: Any, where: str, rid: Any, default_hold_s: float) -> Waypoint:
    if not isinstance(obj, dict):
        raise ProtocolError("bad_request", f"{where} must be an object, got {obj!r}", where, rid)
    _unknown(obj, _GOAL_KEYS, where, rid)
    ned = obj.get("ned")
    geo = obj.get("geodetic")
    if (ned is None) == (geo is None):
        raise ProtocolError(
            "bad_request", f"{where} needs exactly one of 'ned' or 'geodetic'", where, rid
        )
    position = _vec3(ned, f"{where}.ned", rid) if ned is not None else None
    geodetic = None
    if geo is not None:
        f = f"{where}.geodetic"
        if not isinstance(geo, dict):
            raise ProtocolError("bad_request", f"{f} must be an object, got {geo!r}", f, rid)
        _unknown(geo, set(_GEODETIC_KEYS), f, rid)
        vals = {}
        for k in _GEODETIC_KEYS:
            if k not in geo:
                raise ProtocolError("bad_request", f"{f}.{k} is required", f"{f}.{k}", rid)
            vals[k] = _number(geo[k], f"{f}.{k}", rid)
        try:
            geodetic = Geodetic(**vals)
        except InvalidInputError as exc:
            raise ProtocolError("bad_request", f"{f}: {exc}", f, rid) from None
    vel = obj.get("velocity_ned", [0.0, 0.0, 0.0])
    velocity = _vec3(vel, f"{where}.velocity_ned", rid)
    opt: dict[str, float | None] = {}
    for k in ("max_speed_m_s", "duration_s", "time_weight", "hold_s"):
        v = obj.get(k)
        opt[k] = None if v is None else _number(v, f"{where}.{k}", rid)
    for k in ("max_speed_m_s", "duration_s"):
        v = opt[k]
        if v is not None and v <= 0:
            raise ProtocolError(
                "bad_request", f"{where}.{k} must be > 0, got {v!r}", f"{where}.{k}", rid
            )
    tw = opt["time_weight"]
    if tw is not None and tw < 0:
        raise ProtocolError(
            "bad_request",
            f"{where}.time_weight must be >= 0, got {tw!r}",
            f"{where}.time_weight",
            rid,
        )
    hold = opt["hold_s"] if opt["hold_s"] is not None else default_hold_s
    if not 0.0 <= hold <= 3600.0:
        raise ProtocolError(
            "bad_request",
            f"{where}.hold_s must be in [0, 3600] s, got {hold!r}",
            f"{where}.hold_s",
            rid,
        )
    return Waypoint(
        position_ned_m=position,
        geodetic=geodetic,
        velocity_ned_m_s=velocity,
        max_speed_m_s=opt["max_speed_m_s"],
        duration_s=opt["duration_s"],
        time_weight=tw,
        hold_s=hold,
    )


def parse_request(line: bytes, default_hold_s: float = 1.0) -> Request:
    """Parse and validate one request line; raises :class:`ProtocolError`."""
    try:
        obj = _loads(line)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, bad UTF-8, huge ints
        raise ProtocolError("bad_json", f"not valid JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError("bad_request", f"a request must be a JSON object, got {obj!r:.80}")
    rid = obj.get("id")
    if isinstance(rid, bool) or not isinstance(rid, int | str):
        raise ProtocolError(
            "bad_request", f"id must be an integer or a string, got {rid!r:.80}", "id", None
        )
    if isinstance(rid, str) and len(rid) > 128:
        raise ProtocolError("bad_request", "id must be at most 128 characters", "id", None)
    cmd = obj.get("cmd")
    if cmd not in COMMANDS:
        raise ProtocolError(
            "unknown_command",
            f"cmd must be one of {', '.join(COMMANDS)}, got {cmd!r:.80}",
            "cmd",
            rid,
        )
    token = obj.get("token")
    if token is not None and not isinstance(token, str):
        raise ProtocolError("bad_request", "token must be a string", "token", rid)
    if cmd != "goto":
        _unknown(obj, _COMMON_KEYS, "", rid)
        return Request(rid, cmd, token)
    _unknown(obj, _COMMON_KEYS | _GOTO_KEYS, "", rid)
    arm = obj.get("arm", False)
    if not isinstance(arm, bool):
        raise ProtocolError("bad_request", f"arm must be true or false, got {arm!r}", "arm", rid)
    goals = obj.get("goals")
    if not isinstance(goals, list) or not 1 <= len(goals) <= MAX_WAYPOINTS:
        raise ProtocolError(
            "bad_request",
            f"goals must be a list of 1 to {MAX_WAYPOINTS} waypoints, got {goals!r:.80}",
            "goals",
            rid,
        )
    wps = tuple(_goal(g, f"goals[{i}]", rid, default_hold_s) for i, g in enumerate(goals))
    return Request(rid, cmd, token, GotoRequest(wps, arm))


# ---------------------------------------------------------------------- output
def json_safe(obj: Any) -> Any:
    """Plain JSON types: NaN/inf -> None, tuples -> lists, enums -> values, paths -> str,
    dataclasses -> dicts."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, enum.Enum):
        return json_safe(obj.value)
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: json_safe(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item"):  # numpy scalars
        return json_safe(obj.item())
    return str(obj)


def dumps(obj: Any) -> bytes:
    """One strict-JSON line (newline-terminated)."""
    return (json.dumps(json_safe(obj), allow_nan=False, separators=(",", ":")) + "\n").encode()


def ok_reply(rid: Any, result: Mapping[str, Any]) -> dict[str, Any]:
    return {"id": rid, "ok": True, "result": dict(result)}


def error_reply(rid: Any, code: str, message: str, field: str | None = None) -> dict[str, Any]:
    return {"id": rid, "ok": False, "error": {"code": code, "message": message, "field": field}}


def event_dict(ev: EngineEvent, seq: int) -> dict[str, Any]:
    d = json_safe(ev)
    assert isinstance(d, dict)
    return {"event": d.pop("kind"), "seq": seq, **d}


def status_dict(st: EngineStatus) -> dict[str, Any]:
    d = json_safe(st)
    assert isinstance(d, dict)
    return d

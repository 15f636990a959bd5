# mypy: disable-error-code="no-any-return"
"""Parameter microservice: the parameter tables, a Python accessor, and PARAM_* messages.

``ParamStore`` holds every parameter of one autopilot with its real name, MAVLink type and
default (from the dumps of real ArduCopter SITL and PX4 SIH, ``sitl_mocks/data/*.tsv``).
Values are floats in the autopilot's own units (ArduPilot ANGLE_MAX in centidegrees,
WPNAV_SPEED in cm/s; PX4 in SI units); integer parameters hold integral floats. Values set
through PARAM_SET or ``store.set`` persist for the mock's lifetime (also across a reboot).

``ParamService`` speaks the MAVLink parameter protocol:

- PARAM_REQUEST_LIST: every parameter once, in index order, paced (``LIST_PER_TICK`` per
  10 ms tick) as the real autopilots pace theirs, so a UDP client's buffer does not overflow.
- PARAM_REQUEST_READ by index or name: one PARAM_VALUE; an unknown name gets no answer
  (both autopilots).
- PARAM_SET: the value is stored and echoed as PARAM_VALUE; NaN/inf is ignored
  (ArduPilot ``GCS_Param.cpp`` handle_param_set; PX4 ``mavlink_parameters.cpp``); an
  unknown name is ignored (PX4 also sends STATUSTEXT "[pm] unknown param: NAME"). PX4
  refuses a PARAM_SET whose param_type is not the parameter's ("[pm] param types mismatch
  param: NAME"); ArduPilot uses its own type whatever the message says.
- PX4 starts a PARAM_REQUEST_LIST with its ``_HASH_CHECK`` pseudo-parameter (UINT32, index
  -1, a CRC of the table) and answers a read by an index it lacks with "[pm] unknown param
  ID: N"; ArduPilot answers neither.
- Encoding: PX4 packs INT32 bytewise into the float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_
  BYTEWISE), ArduPilot casts integers to float (PARAM_ENCODE_C_CAST) and reports the
  parameter's own type (INT8/INT16/INT32/REAL32). ArduPilot answers a PARAM_SET with
  param_index 65535 (``send_parameter_value`` passes -1).
"""

from __future__ import annotations

import logging
import math
import struct
import zlib
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl_mocks.base import MockAutopilot

__all__ = ["ParamDef", "ParamService", "ParamStore", "ParamView", "load_table"]

log = logging.getLogger(__name__)

#: MAV_PARAM_TYPE values by name, and the integer range of each integer type
PARAM_TYPES = {"UINT8": 1, "INT8": 2, "UINT16": 3, "INT16": 4, "UINT32": 5, "INT32": 6,
               "REAL32": 9}  # fmt: skip
_INT_RANGE = {
    "UINT8": (0, 255),
    "INT8": (-128, 127),
    "UINT16": (0, 65535),
    "INT16": (-32768, 32767),
    "UINT32": (0, 2**32 - 1),
    "INT32": (-(2**31), 2**31 - 1),
}


class ParamError(KeyError):
    """An unknown parameter name, or a value the parameter cannot take."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "parameter error"


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter: name (<= 16 chars), MAV_PARAM_TYPE suffix (REAL32, INT32, ...), default."""

    name: str
    type_name: str
    default: float

    @property
    def is_int(self) -> bool:
        return self.type_name != "REAL32"

    @property
    def mav_type(self) -> int:
        return PARAM_TYPES[self.type_name]


def load_table(filename: str) -> tuple[ParamDef, ...]:
    """Read a packaged table (``sitl_mocks/data/FILENAME``): ``NAME<TAB>TYPE<TAB>VALUE`` rows."""
    text = resources.files("sitl_mocks.data").joinpath(filename).read_text(encoding="ascii")
    out = []
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        name, type_name, value = line.split("\t")
        if type_name not in PARAM_TYPES:
            raise ValueError(f"{filename}: parameter {name} has unknown type {type_name!r}")
        out.append(ParamDef(name, type_name, float(value)))
    return tuple(out)


HASH_PARAM = "_HASH_CHECK"

_TABLE_CACHE: dict[str, tuple[ParamDef, ...]] = {}


def cached_table(filename: str) -> tuple[ParamDef, ...]:
    if filename not in _TABLE_CACHE:
        _TABLE_CACHE[filename] = load_table(filename)
    return _TABLE_CACHE[filename]


ChangeHook = Callable[[str, float], None]


class ParamStore:
    """The parameters of one mock: ``get(name) -> float``, ``set(name, value)``, change hooks.

    ``get`` raises :class:`ParamError` (a KeyError) for an unknown name. ``set`` checks the
    value (finite; integer types rounded to the nearest integer and range-checked), stores it
    and calls every hook registered with :meth:`on_change` as ``hook(name, value)``.
    """

    def __init__(self, table: Iterable[ParamDef]) -> None:
        self._defs: dict[str, ParamDef] = {}
        for d in table:
            self._defs[d.name] = d
        self._names = list(self._defs)
        self._index = {n: i for i, n in enumerate(self._names)}
        self._values = {n: d.default for n, d in self._defs.items()}
        self._hooks: list[tuple[frozenset[str] | None, ChangeHook]] = []

    def __contains__(self, name: object) -> bool:
        return name in self._defs

    def __len__(self) -> int:
        return len(self._names)

    def names(self) -> list[str]:
        """Every name, in the autopilot's index order."""
        return list(self._names)

    def definition(self, name: str) -> ParamDef:
        try:
            return self._defs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def index(self, name: str) -> int:
        self.definition(name)
        return self._index[name]

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def get(self, name: str) -> float:
        """Current value of ``name`` (float, in the autopilot's units)."""
        try:
            return self._values[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def default(self, name: str) -> float:
        return self.definition(name).default

    def set(self, name: str, value: float) -> float:
        """Store ``value`` (checked and, for integer types, rounded); returns the stored value."""
        d = self.definition(name)
        v = float(value)
        if not math.isfinite(v):
            raise ParamError(f"parameter {name} must be finite, got {value!r}")
        if d.is_int:
            lo, hi = _INT_RANGE[d.type_name]
            v = float(round(v))
            if not lo <= v <= hi:
                raise ParamError(f"parameter {name} ({d.type_name}) must be in [{lo}, {hi}], "
                                 f"got {value!r}")  # fmt: skip
        else:
            v = struct.unpack("<f", struct.pack("<f", v))[0]  # a float32, as on the wire
        old = self._values[name]
        self._values[name] = v
        if v != old:
            log.info("param %s = %s", name, v)
            for names, hook in list(self._hooks):
                if names is None or name in names:
                    hook(name, v)
        return v

    def update(self, values: Mapping[str, float]) -> None:
        for name, value in values.items():
            self.set(name, value)

    def on_change(self, hook: ChangeHook, names: Iterable[str] | None = None) -> None:
        """Call ``hook(name, value)`` after a value changes (all names, or only ``names``)."""
        self._hooks.append((frozenset(names) if names is not None else None, hook))

    def view(self, overrides: Mapping[str, float] | None = None) -> ParamView:
        """A live read-only ``Mapping[str, float]`` of the current values (what the ported
        position controllers read by real name each step: a PARAM_SET applies at once).
        ``overrides`` (a live mapping too, e.g. a DO_CHANGE_SPEED speed) wins where it has
        a name; it does not change the stored parameter."""
        return ParamView(self, overrides)


class ParamView(Mapping[str, float]):
    """Read-only live view of a :class:`ParamStore`: ``view[name]`` is ``store.get(name)``,
    or ``overrides[name]`` where the overrides mapping holds it."""

    __slots__ = ("_overrides", "_store")

    def __init__(self, store: ParamStore, overrides: Mapping[str, float] | None = None) -> None:
        self._store = store
        self._overrides = overrides

    def __getitem__(self, name: str) -> float:
        o = self._overrides
        if o is not None and name in o:
            return o[name]
        return self._store.get(name)

    def __iter__(self) -> Iterator[str]:
        return iter(self._store.names())

    def __len__(self) -> int:
        return len(self._store)

    def __contains__(self, name: object) -> bool:
        return name in self._store


class ParamService:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET for one mock."""

    HANDLES = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")
    LIST_PER_TICK = 10

    def __init__(
        self, mock: MockAutopilot, store: ParamStore, *, bytewise: bool, set_reply_index: bool
    ) -> None:
        self.mock = mock
        self.store = store
        self.bytewise = bytewise  # PX4: encoding, _HASH_CHECK, type check, "[pm]" texts
        self.set_reply_index = set_reply_index  # False: ArduPilot's -1 (65535) on PARAM_SET
        self._queue: deque[str] = deque()

    def on_boot(self) -> None:
        self._queue.clear()

    # --- encoding ---
    def encode(self, name: str) -> tuple[float, int]:
        d = self.store.definition(name)
        value = self.store.get(name)
        if d.is_int and self.bytewise:
            fmt = "<I" if d.type_name.startswith("U") else "<i"
            return struct.unpack("<f", struct.pack(fmt, int(value)))[0], d.mav_type
        return float(value), d.mav_type

    def decode(self, name: str, raw: float, wire_type: int) -> float:
        d = self.store.definition(name)
        if d.is_int and self.bytewise:
            data = struct.pack("<f", raw)
            return float(struct.unpack("<I" if d.type_name == "UINT32" else "<i", data)[0])
        return float(raw)

    def send_value(self, name: str, index: int | None = None) -> None:
        value, ptype = self.encode(name)
        idx = self.store.index(name) if index is None else index
        self.mock.send(
            self.mock.m.MAVLink_param_value_message(
                name.encode(), value, ptype, len(self.store), idx
            )
        )

    # --- handlers ---
    def hash_check(self) -> int:
        """PX4's _HASH_CHECK: a CRC32 over every name and encoded value (param_hash_check)."""
        crc = 0
        for name in self.store.names():
            value, _ = self.encode(name)
            crc = zlib.crc32(name.encode() + struct.pack("<f", value), crc)
        return crc

    def send_hash_check(self) -> None:
        raw = struct.unpack("<f", struct.pack("<I", self.hash_check()))[0]
        self.mock.send(
            self.mock.m.MAVLink_param_value_message(
                HASH_PARAM.encode(), raw, self.mock.m.MAV_PARAM_TYPE_UINT32, len(self.store), 65535
            )
        )

    def on_param_request_list(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        self._queue = deque(self.store.names())
        if self.bytewise:
            self._queue.appendleft(HASH_PARAM)

    def on_param_request_read(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        if msg.param_index >= 0:
            name = self.store.name_at(msg.param_index)
            if name is not None:
                self.send_value(name)
                return
            if self.bytewise:
                self.mock.statustext(f"[pm] unknown param ID: {msg.param_index}")
        else:
            name = param_id(msg.param_id)
            if name in self.store:
                self.send_value(name)
                return
            if self.bytewise and name == HASH_PARAM:
                self.send_hash_check()
                return
        self.mock.count("param_unknown")

    def on_param_set(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        name = param_id(msg.param_id)
        if name not in self.store:
            self.mock.count("param_unknown")
            self.mock.on_unknown_param_set(name)
            return
        d = self.store.definition(name)
        if self.bytewise and msg.param_type != d.mav_type:
            self.mock.count("param_rejected")
            self.mock.statustext(f"[pm] param types mismatch param: {name}")
            return
        value = self.decode(name, msg.param_value, msg.param_type)
        try:
            self.store.set(name, value)
        except ParamError as exc:
            self.mock.count("param_rejected")
            log.info("PARAM_SET rejected: %s", exc)
            return
        self.send_value(name, None if self.set_reply_index else 65535)

    def tick(self) -> None:
        for _ in range(min(self.LIST_PER_TICK, len(self._queue))):
            name = self._queue.popleft()
            if name == HASH_PARAM:
                self.send_hash_check()
            else:
                self.send_value(name)


def param_id(raw: Any) -> str:
    """A PARAM_* message's param_id field as a str (NUL-terminated, up to 16 chars)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]

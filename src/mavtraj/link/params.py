"""PARAM protocol client: read named parameters from an autopilot, pipelined, never hanging.

The MAVLink parameter protocol (https://mavlink.io/en/services/parameter.html) as the two
autopilots implement it:

* ``PARAM_REQUEST_READ`` with ``param_index = -1`` asks for one parameter by name; the
  autopilot answers with ``PARAM_VALUE``.
* A name the autopilot does not have gets **no** ``PARAM_VALUE``. ArduPilot drops the request
  silently (``GCS_MAVLINK::param_io_timer`` returns when ``AP_Param::find`` fails,
  ArduPilot/ardupilot ``libraries/GCS_MAVLink/GCS_Param.cpp``); PX4 of Feb 2025 does the same,
  newer PX4 sends ``PARAM_ERROR`` with ``MAV_PARAM_ERROR_DOES_NOT_EXIST``
  (PX4/PX4-Autopilot ``src/modules/mavlink/mavlink_parameters.cpp``). So each name has a
  per-try timeout and a bounded number of tries, after which it is reported missing; a
  ``PARAM_ERROR`` ends it at once.
* ArduPilot queues name requests in a 20-entry buffer shared by all links and drops requests
  when it is full (``param_requests(20)`` in ``GCS_Param.cpp``), so at most ``window``
  requests (default 10) are outstanding at a time; a dropped one is simply retried.
* Values travel in a float32 field. ArduPilot *casts* integers to float
  (``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``); PX4 copies the integer's bytes into the
  float (``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``; ``memcpy`` in
  ``mavlink_parameters.cpp``), little endian from the first byte. See
  ``../shared/data/conformance/README.md``: "ArduPilot casts integers to floats, PX4 packs
  them bytewise".

Layers: :class:`PipelinedRead` is the pure, time-injected bookkeeping (what to send when, what
is missing); :class:`ParamClient` drives it over a link: its :meth:`ParamClient.handle` is called
by the link's receive thread with each ``PARAM_VALUE``/``PARAM_ERROR``, and
:meth:`ParamClient.read` blocks the caller until every name has an answer or is given up.
"""

from __future__ import annotations

import enum
import logging
import math
import struct
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from mavtraj.errors import InvalidInputError

__all__ = [
    "PARAM_MESSAGE_TYPES",
    "ParamClient",
    "ParamEncoding",
    "ParamReadResult",
    "PipelinedRead",
    "decode_param_value",
]

log = logging.getLogger(__name__)

#: Message types a link should route to :meth:`ParamClient.handle`.
PARAM_MESSAGE_TYPES = frozenset({"PARAM_VALUE", "PARAM_ERROR"})

PARAM_ID_MAX_LEN = 16  # MAVLink param_id: char[16], not NUL-terminated when full

# MAV_PARAM_TYPE values (common.xml); pymavlink has the same numbers as M.MAV_PARAM_TYPE_*.
_UINT8, _INT8, _UINT16, _INT16, _UINT32, _INT32, _UINT64, _INT64, _REAL32, _REAL64 = range(1, 11)
_INT_FORMATS = {_UINT8: "<B", _INT8: "<b", _UINT16: "<H", _INT16: "<h", _UINT32: "<I", _INT32: "<i"}
_PARAM_ERROR_DOES_NOT_EXIST = 1  # MAV_PARAM_ERROR_DOES_NOT_EXIST
_CAP_PARAM_ENCODE_BYTEWISE = 16  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
_CAP_PARAM_ENCODE_C_CAST = 131072  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST


class ParamEncoding(enum.Enum):
    """How integer parameters are carried in PARAM_VALUE's float32 field."""

    C_CAST = "c_cast"  # ArduPilot: value = (float)int
    BYTEWISE = "bytewise"  # PX4: the integer's little-endian bytes in the float's bytes

    @classmethod
    def from_capabilities(cls, capabilities: int, default: ParamEncoding) -> ParamEncoding:
        """From AUTOPILOT_VERSION.capabilities (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_*)."""
        if capabilities & _CAP_PARAM_ENCODE_BYTEWISE:
            return cls.BYTEWISE
        if capabilities & _CAP_PARAM_ENCODE_C_CAST:
            return cls.C_CAST
        return default


def _raw_value_bytes(msg: Any) -> bytes | None:
    """The 4 wire bytes of PARAM_VALUE.param_value, if the frame is at hand.

    ``param_value`` is the first payload field (MAVLink orders fields by size). Reading the
    bytes keeps integer values whose bit pattern is a signalling NaN intact; converting such a
    float32 to a Python float may quiet the NaN and change a bit.
    """
    try:
        buf = bytes(msg.get_msgbuf())
    except (AttributeError, TypeError):
        return None
    if len(buf) < 8:
        return None
    if buf[0] == 0xFD:  # MAVLink 2: 10-byte header, trailing zero bytes of the payload cut
        payload = buf[10 : 10 + buf[1]]
    elif buf[0] == 0xFE:  # MAVLink 1: 6-byte header
        payload = buf[6 : 6 + buf[1]]
    else:
        return None
    return (payload[:4] + b"\x00\x00\x00\x00")[:4]


def decode_param_value(
    value: float, param_type: int, encoding: ParamEncoding, raw: bytes | None = None
) -> int | float:
    """Decode PARAM_VALUE's ``param_value`` into the parameter's value.

    ``param_type`` is MAV_PARAM_TYPE; REAL32 gives a float, the 8/16/32-bit integer types an
    int. ``raw`` (optional) are the 4 wire bytes of the field (used for BYTEWISE). Raises
    :class:`InvalidInputError` for types a float32 cannot carry (64-bit) or a C-cast integer
    that is not integral.
    """
    if param_type == _REAL32:
        return float(value)
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        raise InvalidInputError(f"param_type {param_type} cannot be carried in PARAM_VALUE")
    if encoding is ParamEncoding.BYTEWISE:
        bits = raw if raw is not None and len(raw) == 4 else struct.pack("<f", value)
        size = struct.calcsize(fmt)
        return int(struct.unpack(fmt, bits[:size])[0])
    if not math.isfinite(value) or value != math.floor(value):
        raise InvalidInputError(f"integer parameter (type {param_type}) sent as {value!r}")
    return int(value)


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not name or len(name) > PARAM_ID_MAX_LEN:
        raise InvalidInputError(
            f"parameter name must be 1-{PARAM_ID_MAX_LEN} characters, got {name!r}"
        )
    if not name.isascii() or not name.isprintable():
        raise InvalidInputError(f"parameter name must be printable ASCII, got {name!r}")
    return name


@dataclass(frozen=True, slots=True)
class ParamReadResult:
    """The answer to a read of several names.

    ``values``: name -> value (int for integer types, float for REAL32) for every name that
    answered; ``missing``: names with no PARAM_VALUE after every try, or refused with
    PARAM_ERROR (in request order); ``undecodable``: name -> reason for answers that could not
    be decoded; ``requests_sent``: PARAM_REQUEST_READ messages sent, retries included;
    ``elapsed_s``: time the read took [s, on the client's time source].
    """

    values: Mapping[str, int | float]
    missing: tuple[str, ...]
    undecodable: Mapping[str, str] = field(default_factory=dict)
    requests_sent: int = 0
    elapsed_s: float = 0.0

    def get(self, name: str) -> int | float | None:
        return self.values.get(name)


@dataclass(slots=True)
class _Pending:
    tries: int
    deadline_s: float


class PipelinedRead:
    """Pure bookkeeping of a pipelined read of ``names`` (no I/O, time passed in).

    At most ``window`` names are outstanding. A name is sent, waited for ``per_try_s``, resent
    up to ``tries`` times in all, then given up as missing. Call :meth:`due` with the current
    time to learn which names to send (first sends and retries); :meth:`deliver` /
    :meth:`refuse` when an answer arrives; :meth:`done` says when nothing is outstanding.
    Worst case a read ends after ``ceil(len(names) / window) * tries * per_try_s`` seconds.
    """

    def __init__(
        self, names: Iterable[str], *, window: int = 10, per_try_s: float = 0.75, tries: int = 3
    ) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise InvalidInputError(f"window must be an integer >= 1, got {window!r}")
        if isinstance(tries, bool) or not isinstance(tries, int) or tries < 1:
            raise InvalidInputError(f"tries must be an integer >= 1, got {tries!r}")
        if not (isinstance(per_try_s, int | float) and math.isfinite(per_try_s) and per_try_s > 0):
            raise InvalidInputError(f"per_try_s must be a finite number > 0 s, got {per_try_s!r}")
        self.names: tuple[str, ...] = tuple(dict.fromkeys(_check_name(n) for n in names))
        self.window = window
        self.per_try_s = float(per_try_s)
        self.tries = tries
        self._queue = list(self.names)  # not yet sent, in order
        self._pending: dict[str, _Pending] = {}
        self.answered: set[str] = set()
        self.refused: set[str] = set()
        self.given_up: set[str] = set()
        self.sent = 0

    def done(self) -> bool:
        """Nothing left to send or wait for."""
        return not self._queue and not self._pending

    def is_outstanding(self, name: str) -> bool:
        return name in self._pending or name in self._queue

    def due(self, now_s: float) -> list[str]:
        """Names to send at ``now_s``: retries whose try timed out, then new names."""
        out: list[str] = []
        for name, p in list(self._pending.items()):
            if now_s >= p.deadline_s:
                if p.tries >= self.tries:
                    del self._pending[name]
                    self.given_up.add(name)
                    log.debug("parameter %s: no answer after %d tries", name, p.tries)
                else:
                    p.tries += 1
                    p.deadline_s = now_s + self.per_try_s
                    out.append(name)
        while self._queue and len(self._pending) < self.window:
            name = self._queue.pop(0)
            self._pending[name] = _Pending(1, now_s + self.per_try_s)
            out.append(name)
        self.sent += len(out)
        return out

    def next_deadline(self) -> float | None:
        """When :meth:`due` next has something to do (None when done)."""
        if not self._pending:
            return None
        return min(p.deadline_s for p in self._pending.values())

    def deliver(self, name: str) -> bool:
        """An answer for ``name`` arrived (True if it was one this read asked for)."""
        if name not in self.names or name in self.answered:
            return False
        self._pending.pop(name, None)
        if name in self._queue:
            self._queue.remove(name)
        self.given_up.discard(name)  # a late answer still counts
        self.answered.add(name)
        return True

    def refuse(self, name: str) -> bool:
        """The autopilot said ``name`` does not exist (PARAM_ERROR)."""
        if name not in self.names or name in self.answered:
            return False
        self._pending.pop(name, None)
        if name in self._queue:
            self._queue.remove(name)
        self.refused.add(name)
        return True

    def missing(self) -> tuple[str, ...]:
        """Names without an answer, in request order."""
        return tuple(n for n in self.names if n not in self.answered)


@dataclass(frozen=True, slots=True)
class _Value:
    value: int | float | None
    error: str | None
    local_s: float


class ParamClient:
    """A PARAM protocol client over a link that owns the connection and the receive thread.

    ``send_request(name)`` must send one PARAM_REQUEST_READ for ``name`` (param_index -1) to
    the autopilot; the link provides it (it owns the encoder and the target ids). The link
    calls :meth:`handle` from its receive thread with every PARAM_VALUE and PARAM_ERROR from
    the autopilot's system (:data:`PARAM_MESSAGE_TYPES`); :meth:`handle` only takes this
    client's own lock, so the link may call it while holding its own. ``component_id``
    (optional) keeps only answers from that component (the autopilot's, normally 1).
    ``time_source`` gives seconds (monotonic); waits are real waits on a condition bounded by
    deadlines on that time source.
    """

    def __init__(
        self,
        send_request: Callable[[str], None],
        encoding: ParamEncoding,
        *,
        component_id: int | None = None,
        time_source: Callable[[], float] = time.monotonic,
    ) -> None:
        self._send_request = send_request
        self.encoding = encoding
        self._component_id = component_id
        self._now = time_source
        self._cv = threading.Condition()
        self._values: dict[str, _Value] = {}
        self._refused: dict[str, float] = {}
        self._read_lock = threading.Lock()  # one read at a time

    # ------------------------------------------------------------------ receive side
    def handle(self, msg: Any) -> None:
        """Take one PARAM_VALUE or PARAM_ERROR (receive thread). Malformed ones are logged."""
        mtype = msg.get_type()
        if mtype not in PARAM_MESSAGE_TYPES:
            return
        if self._component_id is not None:
            try:
                if msg.get_srcComponent() != self._component_id:
                    return
            except AttributeError:
                pass
        name = msg.param_id
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        name = str(name).rstrip("\x00")
        now = self._now()
        if mtype == "PARAM_ERROR":
            if msg.error == _PARAM_ERROR_DOES_NOT_EXIST and name:
                with self._cv:
                    self._refused[name] = now
                    self._cv.notify_all()
            else:
                log.info("PARAM_ERROR %s for %r (index %s)", msg.error, name, msg.param_index)
            return
        if not name or name == "_HASH_CHECK":
            return
        value: int | float | None
        error: str | None = None
        try:
            value = decode_param_value(
                float(msg.param_value), int(msg.param_type), self.encoding, _raw_value_bytes(msg)
            )
        except (InvalidInputError, TypeError, ValueError, struct.error) as exc:
            value, error = None, str(exc)
            log.warning("parameter %s: cannot decode %r: %s", name, msg.param_value, exc)
        with self._cv:
            self._values[name] = _Value(value, error, now)
            self._cv.notify_all()

    def cached(self, name: str) -> int | float | None:
        """The last value received for ``name`` (from any PARAM_VALUE), or None."""
        with self._cv:
            v = self._values.get(name)
            return None if v is None else v.value

    # ------------------------------------------------------------------ requests
    def read(
        self,
        names: Iterable[str],
        *,
        window: int = 10,
        per_try_s: float = 0.75,
        tries: int = 3,
        timeout_s: float | None = None,
    ) -> ParamReadResult:
        """Read ``names`` (pipelined; see :class:`PipelinedRead` for the parameters).

        Only answers that arrive after this call starts count (a value cached from before
        is not trusted to be current). ``timeout_s`` (optional) bounds the whole read [s];
        names still outstanding then are reported missing. Never raises for a missing name;
        raises :class:`~mavtraj.errors.LinkError` if a request cannot be sent.
        """
        plan = PipelinedRead(names, window=window, per_try_s=per_try_s, tries=tries)
        if timeout_s is not None and not (math.isfinite(timeout_s) and timeout_s > 0):
            raise InvalidInputError(f"timeout_s must be a finite number > 0 s, got {timeout_s!r}")
        with self._read_lock:
            t0 = self._now()
            hard_deadline = math.inf if timeout_s is None else t0 + timeout_s
            values: dict[str, int | float] = {}
            undecodable: dict[str, str] = {}

            def collect() -> None:  # under self._cv
                for name in plan.names:
                    if name in plan.answered or name in plan.refused:
                        continue
                    v = self._values.get(name)
                    if v is not None and v.local_s >= t0:
                        plan.deliver(name)
                        if v.value is not None:
                            values[name] = v.value
                        else:
                            undecodable[name] = v.error or "undecodable"
                        continue
                    r = self._refused.get(name)
                    if r is not None and r >= t0:
                        plan.refuse(name)

            while True:
                now = self._now()
                with self._cv:
                    collect()
                if plan.done() or now >= hard_deadline:
                    break
                for name in plan.due(now):
                    self._send_request(name)
                nxt = plan.next_deadline()
                wake = min(nxt if nxt is not None else now + per_try_s, hard_deadline)
                with self._cv:
                    collect()
                    if plan.done():
                        break
                    self._cv.wait(max(0.0, min(wake - self._now(), per_try_s)))
            with self._cv:
                collect()
            missing = tuple(n for n in plan.missing() if n not in undecodable)
            if missing:
                log.info("parameters not on the autopilot (no answer): %s", ", ".join(missing))
            return ParamReadResult(
                values=dict(values),
                missing=missing,
                undecodable=dict(undecodable),
                requests_sent=plan.sent,
                elapsed_s=self._now() - t0,
            )

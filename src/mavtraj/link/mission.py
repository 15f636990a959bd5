"""Mission protocol client: download the autopilot's stored mission, bounded, never hanging.

The MAVLink mission protocol (https://mavlink.io/en/services/mission.html; mavlink/mavlink-devguide
``en/services/mission.md``), download direction, as PX4 ``mavlink_mission.cpp`` and ArduPilot
``GCS_MAVLink/MissionItemProtocol.cpp`` serve it:

* ``MISSION_REQUEST_LIST`` (mission_type MISSION) -> ``MISSION_COUNT``;
* for each seq 0..count-1: ``MISSION_REQUEST_INT`` -> ``MISSION_ITEM_INT``;
* ``MISSION_ACK`` (ACCEPTED) from the client at the end.

Each request is retried after ``per_try_s`` up to ``tries`` times (MAVSDK's
``MAVLinkMissionTransfer`` retries each request the same way), then the download fails naming
what was missing. An autopilot that answers a ``MISSION_REQUEST_INT`` with the float
``MISSION_ITEM`` is served with ``MISSION_REQUEST`` from then on; one that never answers the
``_INT`` request gets ``MISSION_REQUEST`` for the last tries. A ``MISSION_ACK`` with an error
result during the download ends it with that result named. Items out of sequence are ignored
(counted); the expected one is re-requested on its timeout.

ArduPilot's item 0 is home (``AP_Mission``): it is downloaded like any item and marked by the
conversion (:mod:`mavtraj.mission_route`), not here.

Layers, as :mod:`mavtraj.link.params`: :class:`MissionDownload` is the pure, time-injected state
machine (what to send when); :class:`MissionClient` drives it over a link, whose receive thread
calls :meth:`MissionClient.handle` with every message in :data:`MISSION_MESSAGE_TYPES`. The
client also keeps the last ``GPS_GLOBAL_ORIGIN`` and ``HOME_POSITION`` (the geodetic anchors
the conversion needs).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _M

from mavtraj.errors import InvalidInputError, LinkError, LinkTimeoutError

__all__ = [
    "GLOBAL_FRAMES",
    "LOCAL_FRAMES",
    "MISSION_MESSAGE_TYPES",
    "GeoPoint",
    "MissionClient",
    "MissionDownload",
    "MissionDownloadError",
    "MissionItem",
    "Outgoing",
    "command_name",
    "frame_name",
    "item_from_message",
    "result_name",
]

log = logging.getLogger(__name__)

#: Message types a link should route to :meth:`MissionClient.handle`.
MISSION_MESSAGE_TYPES = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_ACK",
        "GPS_GLOBAL_ORIGIN",
        "HOME_POSITION",
    }
)

MISSION_TYPE_MISSION = 0  # MAV_MISSION_TYPE_MISSION
MAX_ITEMS = 10_000  # far above what either autopilot stores; bounds memory and time

#: Frames whose x/y are latitude/longitude (MISSION_ITEM_INT: degE7; MISSION_ITEM: deg).
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})  # GLOBAL, _RELATIVE_ALT, _INT, ..., TERRAIN
#: Frames whose x/y are metres (MISSION_ITEM_INT: m x 1e4, per the MAVLink spec).
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})


def _enum_name(enum: str, value: int) -> str:
    entry = _M.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


def command_name(command: int) -> str:
    """pymavlink's name of a MAV_CMD (e.g. ``MAV_CMD_NAV_WAYPOINT``)."""
    return _enum_name("MAV_CMD", command)


def frame_name(frame: int) -> str:
    return _enum_name("MAV_FRAME", frame)


def result_name(result: int) -> str:
    return _enum_name("MAV_MISSION_RESULT", result)


class MissionDownloadError(LinkError):
    """A mission download that could not complete (the reason names the step and seq)."""


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One downloaded mission item, in real units.

    ``x``/``y``: latitude/longitude [deg] for global frames (:data:`GLOBAL_FRAMES`), north/east
    (or the frame's own axes) [m] for local frames; ``z``: altitude [m] in the frame's
    reference (AMSL for GLOBAL, above home for GLOBAL_RELATIVE_ALT, down [m] for LOCAL_NED).
    ``params``: param1..param4 as sent (NaN kept). ``as_int``: it came as MISSION_ITEM_INT.
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    mission_type: int = MISSION_TYPE_MISSION
    as_int: bool = True

    @property
    def command_name(self) -> str:
        return command_name(self.command)

    @property
    def frame_name(self) -> str:
        return frame_name(self.frame)


def item_from_message(msg: Any) -> MissionItem:
    """A :class:`MissionItem` from a pymavlink MISSION_ITEM_INT or MISSION_ITEM."""
    as_int = msg.get_type() == "MISSION_ITEM_INT"
    frame = int(msg.frame)
    x, y = float(msg.x), float(msg.y)
    if as_int:
        scale = 1e7 if frame in GLOBAL_FRAMES else 1e4 if frame in LOCAL_FRAMES else 1.0
        x, y = x / scale, y / scale
    return MissionItem(
        seq=int(msg.seq),
        frame=frame,
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        params=(float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
        x=x,
        y=y,
        z=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", 0)),
        as_int=as_int,
    )


@dataclass(frozen=True, slots=True)
class Outgoing:
    """What the state machine wants sent: ``kind`` is ``"REQUEST_LIST"``, ``"REQUEST_INT"``,
    ``"REQUEST"`` (with ``seq``) or ``"ACK"`` (with ``result``, MAV_MISSION_RESULT)."""

    kind: str
    seq: int = 0
    result: int = 0


class MissionDownload:
    """Pure state machine of one mission download (no I/O, time passed in).

    Call :meth:`start` once, then :meth:`on_message` with each relevant message and
    :meth:`due` with the current time; each returns the :class:`Outgoing` messages to send.
    :attr:`done` / :attr:`error` say how it ended; :attr:`items` are the items in seq order.
    """

    def __init__(
        self,
        *,
        per_try_s: float = 1.0,
        tries: int = 5,
        mission_type: int = MISSION_TYPE_MISSION,
        max_items: int = MAX_ITEMS,
    ) -> None:
        if not (isinstance(per_try_s, int | float) and math.isfinite(per_try_s) and per_try_s > 0):
            raise InvalidInputError(f"per_try_s must be a finite number > 0 s, got {per_try_s!r}")
        if isinstance(tries, bool) or not isinstance(tries, int) or tries < 1:
            raise InvalidInputError(f"tries must be an integer >= 1, got {tries!r}")
        self.per_try_s = float(per_try_s)
        self.tries = tries
        self.mission_type = mission_type
        self.max_items = max_items
        self.count: int | None = None
        self.items: list[MissionItem] = []
        self.done = False
        self.error: str | None = None
        self.use_int = True
        self.requests_sent = 0
        self.out_of_sequence = 0
        self._step = "idle"  # idle, list, items, finished
        self._try = 0
        self._deadline = math.inf

    @property
    def finished(self) -> bool:
        return self.done or self.error is not None

    def next_deadline(self) -> float | None:
        return None if self.finished else self._deadline

    def _request(self, now_s: float, new: bool) -> list[Outgoing]:
        self._try = 1 if new else self._try + 1
        self._deadline = now_s + self.per_try_s
        self.requests_sent += 1
        if self._step == "list":
            return [Outgoing("REQUEST_LIST")]
        seq = len(self.items)
        # never answered the _INT request: the last tries ask for the float item
        if self.use_int and not new and self._try > max(1, self.tries - 2) and seq == 0:
            self.use_int = False
            log.info("mission: no MISSION_ITEM_INT for seq 0, trying MISSION_REQUEST")
        return [Outgoing("REQUEST_INT" if self.use_int else "REQUEST", seq=seq)]

    def _fail(self, reason: str) -> list[Outgoing]:
        self.error = reason
        self._step = "finished"
        log.warning("mission download failed: %s", reason)
        return []

    def start(self, now_s: float) -> list[Outgoing]:
        if self._step != "idle":
            raise InvalidInputError("MissionDownload.start called twice")
        self._step = "list"
        return self._request(now_s, new=True)

    def _finish(self) -> list[Outgoing]:
        self.done = True
        self._step = "finished"
        return [Outgoing("ACK", result=0)]  # MAV_MISSION_ACCEPTED

    def on_message(self, msg: Any, now_s: float) -> list[Outgoing]:
        """Feed one MISSION_COUNT / MISSION_ITEM_INT / MISSION_ITEM / MISSION_ACK."""
        if self.finished or self._step == "idle":
            return []
        mtype = msg.get_type()
        if int(getattr(msg, "mission_type", 0)) != self.mission_type:
            return []
        if mtype == "MISSION_ACK":
            if msg.type != 0:  # an error result ends the download
                where = "the count" if self._step == "list" else f"item {len(self.items)}"
                return self._fail(
                    f"the autopilot answered MISSION_ACK {result_name(msg.type)} "
                    f"while mavtraj waited for {where}"
                )
            return []
        if mtype == "MISSION_COUNT":
            if self._step != "list":
                return []
            count = int(msg.count)
            if count > self.max_items:
                return self._fail(f"MISSION_COUNT {count} is more than {self.max_items} items")
            self.count = count
            if count == 0:
                return self._finish()
            self._step = "items"
            return self._request(now_s, new=True)
        if mtype in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._step == "items":
            expected = len(self.items)
            if int(msg.seq) != expected:
                self.out_of_sequence += 1
                log.debug("mission: item %d while waiting for %d (ignored)", msg.seq, expected)
                return []
            try:
                it = item_from_message(msg)
            except (TypeError, ValueError, AttributeError) as exc:
                return self._fail(f"item {expected}: undecodable ({exc})")
            if mtype == "MISSION_ITEM" and self.use_int:
                self.use_int = False
                log.info("mission: the autopilot answers with MISSION_ITEM; using MISSION_REQUEST")
            self.items.append(it)
            assert self.count is not None
            if len(self.items) == self.count:
                return self._finish()
            return self._request(now_s, new=True)
        return []

    def due(self, now_s: float) -> list[Outgoing]:
        """Retries whose timeout passed (or the failure after the last try)."""
        if self.finished or self._step == "idle" or now_s < self._deadline:
            return []
        if self._try >= self.tries:
            what = "MISSION_COUNT" if self._step == "list" else f"mission item {len(self.items)}"
            return self._fail(
                f"no {what} after {self._try} requests, {self.per_try_s:g} s apart"
                + ("" if self.count is None else f" (count {self.count})")
            )
        return self._request(now_s, new=False)


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """A geodetic position from GPS_GLOBAL_ORIGIN or HOME_POSITION: lat/lon [deg], altitude
    AMSL [m]; ``local_ned_m``: HOME_POSITION's x/y/z in the local frame (None for the origin);
    ``local_s``: arrival [s, the client's time source]."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    local_ned_m: tuple[float, float, float] | None
    local_s: float


class MissionClient:
    """Mission download over a link that owns the connection and the receive thread.

    ``send(out)`` must encode and send one :class:`Outgoing` to the autopilot (target ids and
    mission_type MISSION are the link's business). ``request_message(msg_id)`` (optional) asks
    the autopilot for one message (MAV_CMD_REQUEST_MESSAGE); used for GPS_GLOBAL_ORIGIN and
    HOME_POSITION. :meth:`handle` takes only this client's lock.
    """

    def __init__(
        self,
        send: Callable[[Outgoing], None],
        *,
        request_message: Callable[[int], None] | None = None,
        component_id: int | None = None,
        time_source: Callable[[], float] = time.monotonic,
    ) -> None:
        self._send = send
        self._request_message = request_message
        self._component_id = component_id
        self._now = time_source
        self._cv = threading.Condition()
        self._active: MissionDownload | None = None
        self._outbox: list[Outgoing] = []
        self._origin: GeoPoint | None = None
        self._home: GeoPoint | None = None
        self._lock = threading.Lock()  # one download at a time
        #: the last download's state machine (requests_sent, out_of_sequence, ...), or None
        self.last_download: MissionDownload | None = None

    def handle(self, msg: Any) -> None:
        """Take one message of :data:`MISSION_MESSAGE_TYPES` (receive thread)."""
        mtype = msg.get_type()
        if mtype not in MISSION_MESSAGE_TYPES:
            return
        if self._component_id is not None:
            try:
                if msg.get_srcComponent() != self._component_id:
                    return
            except AttributeError:
                pass
        now = self._now()
        if mtype in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
            try:
                lat, lon, alt = msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
                local = None
                if mtype == "HOME_POSITION":
                    local = (float(msg.x), float(msg.y), float(msg.z))
            except (AttributeError, TypeError) as exc:
                log.warning("%s undecodable: %s", mtype, exc)
                return
            if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and math.isfinite(alt)) or (
                local is not None and not all(math.isfinite(v) for v in local)
            ):
                log.warning("%s ignored: lat %r lon %r alt %r", mtype, lat, lon, alt)
                return
            point = GeoPoint(lat, lon, alt, local, now)
            with self._cv:
                if mtype == "GPS_GLOBAL_ORIGIN":
                    self._origin = point
                else:
                    self._home = point
                self._cv.notify_all()
            return
        with self._cv:
            dl = self._active
            if dl is not None:
                self._outbox.extend(dl.on_message(msg, now))
                self._cv.notify_all()

    def origin(self) -> GeoPoint | None:
        with self._cv:
            return self._origin

    def home(self) -> GeoPoint | None:
        with self._cv:
            return self._home

    def wait_anchors(
        self, timeout_s: float, *, retry_s: float = 1.0
    ) -> tuple[GeoPoint | None, GeoPoint | None]:
        """(origin, home): asks for whichever is unknown (MAV_CMD_REQUEST_MESSAGE, again every
        ``retry_s`` [s]) and waits until both are known or ``timeout_s`` [s] passes; either
        may be None then (ArduPilot sends GPS_GLOBAL_ORIGIN once, when its EKF origin is set,
        and answers the request; PX4 streams both slowly)."""
        deadline = self._now() + timeout_s
        next_ask = self._now()
        while True:
            now = self._now()
            with self._cv:
                want = []
                if self._origin is None:
                    want.append(_M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
                if self._home is None:
                    want.append(_M.MAVLINK_MSG_ID_HOME_POSITION)
            if not want or now >= deadline:
                break
            if self._request_message is not None and now >= next_ask:
                next_ask = now + retry_s
                for msg_id in want:
                    try:
                        self._request_message(msg_id)
                    except LinkError as exc:
                        log.info("request of message %d failed: %s", msg_id, exc)
            with self._cv:
                if self._origin is None or self._home is None:
                    self._cv.wait(max(0.0, min(deadline - now, next_ask - now, 0.1)))
        with self._cv:
            return self._origin, self._home

    def download(
        self, *, per_try_s: float = 1.0, tries: int = 5, timeout_s: float | None = None
    ) -> list[MissionItem]:
        """Download the stored mission (mission_type MISSION), items in seq order.

        Raises :class:`MissionDownloadError` naming the step that failed (no answer after
        every retry, an error MISSION_ACK) or :class:`~mavtraj.errors.LinkTimeoutError` when
        ``timeout_s`` [s] bounds the whole download and runs out.
        """
        dl = MissionDownload(per_try_s=per_try_s, tries=tries)
        self.last_download = dl
        if timeout_s is not None and not (math.isfinite(timeout_s) and timeout_s > 0):
            raise InvalidInputError(f"timeout_s must be a finite number > 0 s, got {timeout_s!r}")
        with self._lock:
            t0 = self._now()
            hard = math.inf if timeout_s is None else t0 + timeout_s
            with self._cv:
                self._active = dl
                self._outbox = dl.start(t0)
            try:
                while True:
                    with self._cv:
                        out, self._outbox = self._outbox, []
                    for o in out:
                        self._send(o)
                    now = self._now()
                    with self._cv:
                        if dl.finished and not self._outbox:
                            break
                        self._outbox.extend(dl.due(now))
                        if self._outbox:
                            continue
                        if dl.finished:
                            break
                        if now >= hard:
                            raise LinkTimeoutError(
                                f"mission download not complete after {timeout_s:g} s "
                                f"({len(dl.items)} of {dl.count if dl.count is not None else '?'} "
                                "items)"
                            )
                        nxt = dl.next_deadline()
                        wake = min(nxt if nxt is not None else now + 0.1, hard)
                        self._cv.wait(max(0.0, min(wake - now, 0.1)))
            finally:
                with self._cv:
                    self._active = None
            if dl.error is not None:
                raise MissionDownloadError(dl.error)
            log.info(
                "mission downloaded: %d items, %d requests, %d out of sequence",
                len(dl.items), dl.requests_sent, dl.out_of_sequence,
            )  # fmt: skip
            return list(dl.items)

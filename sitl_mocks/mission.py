# mypy: disable-error-code="no-any-return"
"""Mission microservice: upload, download, clear, set current, MISSION_CURRENT, item reached.

The MAVLink mission protocol (https://mavlink.io/en/services/mission.html), as PX4
``mavlink_mission.cpp`` and ArduPilot ``GCS_MAVLink/MissionItemProtocol*.cpp`` serve it:

- upload: MISSION_COUNT -> MISSION_REQUEST_INT seq 0..n-1 (repeated every ``RETRY_S`` of
  sim time, at most ``RETRIES`` times, while an item is missing) -> MISSION_ITEM_INT (or
  MISSION_ITEM) -> MISSION_ACK ACCEPTED after the last. A count of 0 clears. An item with
  the wrong seq gets the expected one requested again.
- download: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT (or MISSION_REQUEST,
  answered with MISSION_ITEM) for each seq; an out-of-range seq -> MISSION_ACK
  INVALID_SEQUENCE.
- MISSION_CLEAR_ALL -> MISSION_ACK ACCEPTED (mission_type ALL clears all three lists).
- MISSION_SET_CURRENT and MAV_CMD_DO_SET_MISSION_CURRENT choose the current item;
  MISSION_CURRENT (seq, total, mission_state) is streamed and sent on every change;
  MISSION_ITEM_REACHED when the personality reports an item reached.
- Three lists by mission_type: MISSION, FENCE, RALLY (MAVProxy's wp/fence/rally list).

ArduPilot (``home_is_item0``): mission item 0 is home. Its download always gives the
current home (MAV_FRAME_GLOBAL, altitude AMSL; ``AP_Mission::read_cmd_from_storage`` reads
index 0 from the AHRS home), whatever was uploaded there; an empty mission has count 1.
ArduPilot reports the altitude frames without the ``_INT`` suffix (``AP_Mission``
mission_cmd_to_mavlink_int: GLOBAL 0, GLOBAL_RELATIVE_ALT 3, GLOBAL_TERRAIN_ALT 10). PX4
reports them in the variant of the request: ``_INT`` frames in MISSION_ITEM_INT (observed on
SIH: frame 3 uploaded comes back as 6; ``mavlink_mission.cpp`` format_mavlink_mission_item
in int mode), plain ones in MISSION_ITEM. In the download, PX4 sets ``current`` on the
current item; ArduPilot forces autocontinue to 1 and sets ``current`` where the item's
command id equals the running nav command's index (its own quirk,
``MissionItemProtocol_Waypoints::get_item``), so 0 everywhere before AUTO starts.

Items are kept as MISSION_ITEM_INT fields: x/y are degE7 for global frames (a MISSION_ITEM
float lat/lon is rounded to degE7) and m × 1e4 for local frames.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl_mocks.base import MockAutopilot
    from sitl_mocks.commands import Command

__all__ = ["MissionItem", "MissionService"]

log = logging.getLogger(__name__)

RETRY_S = 0.5
RETRIES = 5
_INT_FRAME_TO_FLOAT = {5: 0, 6: 3, 11: 10}  # GLOBAL_INT -> GLOBAL, ...
_FLOAT_FRAME_TO_INT = {v: k for k, v in _INT_FRAME_TO_FLOAT.items()}
_LOCAL_FRAMES = {1, 7, 8, 9, 12, 20, 21}


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One stored item, as MISSION_ITEM_INT fields (x, y: degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7


@dataclass
class _Upload:
    mission_type: int
    count: int
    items: list[MissionItem]
    partner: tuple[int, int]
    last_request_s: float
    retries: int = 0


class MissionService:
    HANDLES = (
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_CLEAR_ALL",
        "MISSION_SET_CURRENT",
        "MISSION_ACK",
    )

    def __init__(self, mock: MockAutopilot, *, home_is_item0: bool) -> None:
        self.mock = mock
        self.home_is_item0 = home_is_item0
        self.lists: dict[int, list[MissionItem]] = {0: [], 1: [], 2: []}
        self.current_seq = 0  # ArduPilot: 0 = none chosen yet (item 0 is home)
        self.state_active = False  # MISSION_CURRENT.mission_state ACTIVE vs NOT_STARTED
        self.finished = False
        self._upload: _Upload | None = None
        self._last_current_sent: tuple[int, int] | None = None
        mock.commands.register(mock.m.MAV_CMD_DO_SET_MISSION_CURRENT, self._cmd_set_current)

    # ------------------------------------------------------------------ public (personality)
    @property
    def items(self) -> list[MissionItem]:
        """The stored MISSION list (ArduPilot: without the home item)."""
        return list(self.lists[0])

    def count(self, mission_type: int = 0) -> int:
        n = len(self.lists.get(mission_type, []))
        return n + 1 if self.home_is_item0 and mission_type == 0 else n

    def item(self, seq: int) -> MissionItem | None:
        """Mission item by its MAVLink seq (ArduPilot: seq 0 is home)."""
        if self.home_is_item0:
            if seq == 0:
                return self._home_item()
            seq -= 1
        lst = self.lists[0]
        return lst[seq] if 0 <= seq < len(lst) else None

    def set_current(self, seq: int, *, active: bool | None = None) -> None:
        self.current_seq = seq
        if active is not None:
            self.state_active = active
        self.send_current()

    def reached(self, seq: int) -> None:
        self.mock.send(self.mock.m.MAVLink_mission_item_reached_message(seq))
        self.mock.count("mission_items_reached")

    def send_current(self) -> None:
        self.mock.send(self.msg_mission_current())

    # ------------------------------------------------------------------ telemetry
    def msg_mission_current(self) -> Any:
        m = self.mock.m
        total = self.count(0)
        if total == 0 or (self.home_is_item0 and total == 1):
            state = m.MISSION_STATE_NO_MISSION
        elif self.finished:
            state = m.MISSION_STATE_COMPLETE
        elif self.state_active:
            state = m.MISSION_STATE_ACTIVE
        else:
            state = m.MISSION_STATE_NOT_STARTED
        return m.MAVLink_mission_current_message(self.current_seq, total, state, 0)

    # ------------------------------------------------------------------ upload
    def on_mission_count(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        mtype = self._mtype(msg)
        if mtype is None:
            return
        if msg.count == 0:
            self._store(mtype, [])
            self._ack(msg, self.mock.m.MAV_MISSION_ACCEPTED, mtype)
            return
        self._upload = _Upload(
            mtype, msg.count, [], (msg.get_srcSystem(), msg.get_srcComponent()),
            self.mock.sim_time_s(),
        )  # fmt: skip
        self._request(0)

    def on_mission_item_int(self, msg: Any) -> None:
        self._on_item(msg, is_int=True)

    def on_mission_item(self, msg: Any) -> None:
        self._on_item(msg, is_int=False)

    def _on_item(self, msg: Any, *, is_int: bool) -> None:
        if not self.mock.targets_me(msg):
            return
        up = self._upload
        if up is None or self._mtype(msg) != up.mission_type:
            # not an upload: ArduPilot's guided goto (current = 2) and friends
            self.mock._on_mission_item_outside_upload(msg, self._to_item(msg, is_int))
            return
        expected = len(up.items)
        if msg.seq != expected:
            self.mock.count("mission_item_out_of_sequence")
            self._request(expected)
            return
        new = self._to_item(msg, is_int)
        bad = self._invalid(new)
        if bad is not None:
            # the upload is refused with the field named (PX4 mavlink_mission.cpp
            # parse_mavlink_mission_item, ArduPilot mavlink_int_to_mission_cmd)
            self._upload = None
            self.mock.count("mission_item_invalid")
            self.mock.statustext(f"Mission item {msg.seq} rejected: {bad[1]}")
            self._ack(msg, bad[0], up.mission_type)
            return
        up.items.append(new)
        up.retries = 0
        if len(up.items) < up.count:
            self._request(len(up.items))
            return
        self._upload = None
        self._store(up.mission_type, up.items)
        self._ack(msg, self.mock.m.MAV_MISSION_ACCEPTED, up.mission_type)
        if self.home_is_item0 and up.mission_type == 0:
            self.mock.statustext("Flight plan received")  # MissionItemProtocol_Waypoints

    def _to_item(self, msg: Any, is_int: bool) -> MissionItem:
        if is_int:
            x, y = int(msg.x), int(msg.y)
        elif not (math.isfinite(msg.x) and math.isfinite(msg.y)):
            x = y = 2**31 - 1  # refused by _invalid
        elif msg.frame in _LOCAL_FRAMES:
            x, y = round(msg.x * 1e4), round(msg.y * 1e4)
        else:
            x, y = round(msg.x * 1e7), round(msg.y * 1e7)
        return MissionItem(
            msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1,
            msg.param2, msg.param3, msg.param4, x, y, float(msg.z), self._mtype(msg) or 0,
        )  # fmt: skip

    def _invalid(self, it: MissionItem) -> tuple[int, str] | None:
        """(MAV_MISSION_RESULT, reason) for an item the autopilot would refuse, else None."""
        m = self.mock.m
        if not all(math.isfinite(v) for v in (it.param1, it.param2, it.param3)):
            return m.MAV_MISSION_INVALID_PARAM1, "param1-3 must be finite"
        if it.frame in _LOCAL_FRAMES:
            return None
        if not math.isfinite(it.z):
            return m.MAV_MISSION_INVALID_PARAM7, f"altitude {it.z!r} is not finite"
        if abs(it.x) > 900_000_000:
            return m.MAV_MISSION_INVALID_PARAM5_X, f"latitude {it.x / 1e7!r} out of range"
        if abs(it.y) > 1_800_000_000:
            return m.MAV_MISSION_INVALID_PARAM6_Y, f"longitude {it.y / 1e7!r} out of range"
        return None

    def _store(self, mtype: int, items: list[MissionItem]) -> None:
        if self.home_is_item0 and mtype == 0:
            items = [replace(it, seq=it.seq - 1) for it in items[1:]]
        self.lists[mtype] = list(items)
        log.info("mission type %d: %d items stored", mtype, len(items))
        if mtype == 0:
            self.current_seq = 0
            self.state_active = False
            self.finished = False
            self.mock._on_mission_changed()
            self.send_current()

    def _request(self, seq: int) -> None:
        up = self._upload
        if up is None:
            return
        up.last_request_s = self.mock.sim_time_s()
        self.mock.send(
            self.mock.m.MAVLink_mission_request_int_message(
                up.partner[0], up.partner[1], seq, up.mission_type
            )
        )

    def tick(self) -> None:
        up = self._upload
        if up is None:
            return
        if self.mock.sim_time_s() - up.last_request_s < RETRY_S:
            return
        if up.retries >= RETRIES:
            self.mock.count("mission_upload_timeouts")
            self._upload = None
            m = self.mock.m
            if self.home_is_item0:
                self.mock.statustext("Mission upload timeout", m.MAV_SEVERITY_WARNING)
            self.mock.send(
                m.MAVLink_mission_ack_message(
                    up.partner[0], up.partner[1], m.MAV_MISSION_OPERATION_CANCELLED,
                    up.mission_type,
                )
            )  # fmt: skip
            return
        up.retries += 1
        self._request(len(up.items))

    # ------------------------------------------------------------------ download
    def on_mission_request_list(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        mtype = self._mtype(msg)
        if mtype is None:
            return
        self.mock.send(
            self.mock.m.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), self.count(mtype), mtype
            )
        )

    def on_mission_request_int(self, msg: Any) -> None:
        self._send_item(msg, as_int=True)

    def on_mission_request(self, msg: Any) -> None:
        self._send_item(msg, as_int=False)

    def _download_item(self, mtype: int, seq: int, as_int: bool = True) -> MissionItem | None:
        if mtype == 0:
            it = self.item(seq)
        else:
            lst = self.lists[mtype]
            it = lst[seq] if 0 <= seq < len(lst) else None
        if it is None:
            return None
        frame = it.frame
        if self.home_is_item0 or not as_int:
            frame = _INT_FRAME_TO_FLOAT.get(frame, frame)
        else:
            frame = _FLOAT_FRAME_TO_INT.get(frame, frame)
        autocontinue = it.autocontinue
        if self.home_is_item0:
            # MissionItemProtocol_Waypoints::get_item: autocontinue is always 1, and current
            # is 1 where the item's *command id* equals the index of the nav command being
            # executed (``cmd.id == get_current_nav_cmd().index``, as ArduPilot has it); no
            # command runs before AUTO starts (index AP_MISSION_CMD_INDEX_NONE)
            autocontinue = 1
            running = mtype == 0 and self.state_active and not self.finished
            current = 1 if running and it.command == self.current_seq else 0
        else:
            # PX4 mavlink_mission.cpp: current = 1 on the current item
            current = 1 if mtype == 0 and seq == self.current_seq else 0
        return replace(
            it, seq=seq, frame=frame, current=current, autocontinue=autocontinue,
            mission_type=mtype,
        )  # fmt: skip

    def _send_item(self, msg: Any, *, as_int: bool) -> None:
        if not self.mock.targets_me(msg):
            return
        m = self.mock.m
        mtype = self._mtype(msg)
        if mtype is None:
            return
        it = self._download_item(mtype, msg.seq, as_int)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if it is None:
            self._ack(msg, m.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        if as_int:
            out = m.MAVLink_mission_item_int_message(
                src[0], src[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype,
            )  # fmt: skip
        else:
            scale = 1e4 if it.frame in _LOCAL_FRAMES else 1e7
            out = m.MAVLink_mission_item_message(
                src[0], src[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x / scale, it.y / scale, it.z,
                mtype,
            )  # fmt: skip
        self.mock.send(out)

    def on_mission_ack(self, msg: Any) -> None:
        self.mock.count("mission_acks_received")

    # ------------------------------------------------------------------ clear / current
    def on_mission_clear_all(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        mtype = getattr(msg, "mission_type", 0)
        types = list(self.lists) if mtype == self.mock.m.MAV_MISSION_TYPE_ALL else [mtype]
        if any(t not in self.lists for t in types):
            self._ack(msg, self.mock.m.MAV_MISSION_UNSUPPORTED, mtype)
            return
        for t in types:
            self._store(t, [self._home_item()] if self.home_is_item0 and t == 0 else [])
        self._ack(msg, self.mock.m.MAV_MISSION_ACCEPTED, mtype)

    def on_mission_set_current(self, msg: Any) -> None:
        if not self.mock.targets_me(msg):
            return
        if not self._choose(msg.seq):
            self.mock.count("mission_set_current_invalid")

    def _cmd_set_current(self, cmd: Command) -> int:
        m = self.mock.m
        seq = cmd.p[0]
        if not math.isfinite(seq) or not self._choose(round(seq)):
            return m.MAV_RESULT_DENIED
        return m.MAV_RESULT_ACCEPTED

    def _choose(self, seq: int) -> bool:
        first = 1 if self.home_is_item0 else 0
        if not first <= seq < self.count(0):
            return False
        self.finished = False
        self.current_seq = seq
        self.mock._on_mission_set_current(seq)
        self.send_current()
        return True

    # ------------------------------------------------------------------ helpers
    def _home_item(self) -> MissionItem:
        mock = self.mock
        lat, lon, alt = mock.geodetic(mock.home_ned_m())
        return MissionItem(
            0, mock.m.MAV_FRAME_GLOBAL, mock.m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
            round(lat * 1e7), round(lon * 1e7), float(round(alt, 2)), 0,
        )  # fmt: skip

    def _mtype(self, msg: Any) -> int | None:
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype not in self.lists:
            self._ack(msg, self.mock.m.MAV_MISSION_UNSUPPORTED, mtype)
            return None
        return mtype

    def _ack(self, msg: Any, result: int, mtype: int) -> None:
        self.mock.send(
            self.mock.m.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), result, mtype
            )
        )

"""The mission download state machine (pure, time injected) and the client's threading."""

from __future__ import annotations

import math
import threading
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from mavtraj.errors import InvalidInputError, LinkTimeoutError
from mavtraj.link.mission import (
    MissionClient,
    MissionDownload,
    MissionDownloadError,
    Outgoing,
    command_name,
    item_from_message,
)


def _count(n: int, mission_type: int = 0) -> Any:
    return M.MAVLink_mission_count_message(1, 1, n, mission_type)


def _item_int(seq: int, lat: float = 47.4, lon: float = 8.5, alt: float = 10.0,
              frame: int = 6, command: int = 16, p1: float = 0.0) -> Any:  # fmt: skip
    return M.MAVLink_mission_item_int_message(
        1, 1, seq, frame, command, 0, 1, p1, 0, 0, math.nan, round(lat * 1e7), round(lon * 1e7),
        alt, 0,
    )  # fmt: skip


def _item_float(seq: int, lat: float = 47.4, lon: float = 8.5, alt: float = 10.0) -> Any:
    return M.MAVLink_mission_item_message(1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, lat, lon, alt, 0)


def _ack(result: int) -> Any:
    return M.MAVLink_mission_ack_message(1, 1, result, 0)


def test_happy_path_sends_list_requests_and_ack() -> None:
    dl = MissionDownload(per_try_s=1.0, tries=3)
    assert dl.start(0.0) == [Outgoing("REQUEST_LIST")]
    assert dl.on_message(_count(2), 0.1) == [Outgoing("REQUEST_INT", seq=0)]
    assert dl.on_message(_item_int(0), 0.2) == [Outgoing("REQUEST_INT", seq=1)]
    assert dl.on_message(_item_int(1, lat=47.5, alt=12.5), 0.3) == [Outgoing("ACK", result=0)]
    assert dl.done and dl.error is None
    assert [it.seq for it in dl.items] == [0, 1]
    assert dl.items[1].x == pytest.approx(47.5, abs=1e-7) and dl.items[1].z == 12.5
    assert dl.items[1].command_name == "MAV_CMD_NAV_WAYPOINT"
    assert math.isnan(dl.items[0].params[3])  # NaN params are kept as sent


def test_empty_mission_acknowledged_and_done() -> None:
    dl = MissionDownload()
    dl.start(0.0)
    assert dl.on_message(_count(0), 0.1) == [Outgoing("ACK", result=0)]
    assert dl.done and dl.items == []


def test_retries_then_fails_naming_the_missing_seq() -> None:
    dl = MissionDownload(per_try_s=0.5, tries=3)
    dl.start(0.0)
    assert dl.due(0.4) == []  # not yet
    assert dl.due(0.5) == [Outgoing("REQUEST_LIST")]  # retry of the list request
    dl.on_message(_count(3), 0.6)
    dl.on_message(_item_int(0), 0.7)
    assert dl.due(1.2) == [Outgoing("REQUEST_INT", seq=1)]
    assert dl.due(1.7) == [Outgoing("REQUEST_INT", seq=1)]
    assert dl.due(2.2) == []
    assert dl.error is not None and "mission item 1" in dl.error and "3 requests" in dl.error
    assert dl.on_message(_item_int(1), 2.3) == []  # late: the download is over


def test_no_count_at_all_fails() -> None:
    dl = MissionDownload(per_try_s=0.5, tries=2)
    dl.start(0.0)
    dl.due(0.5)
    dl.due(1.0)
    assert dl.error is not None and "MISSION_COUNT" in dl.error


def test_out_of_sequence_items_ignored_and_other_mission_types() -> None:
    dl = MissionDownload()
    dl.start(0.0)
    assert dl.on_message(_count(5, mission_type=1), 0.1) == []  # a fence count: not ours
    dl.on_message(_count(2), 0.1)
    assert dl.on_message(_item_int(1), 0.2) == []
    assert dl.out_of_sequence == 1 and dl.items == []
    dl.on_message(_item_int(0), 0.3)
    assert len(dl.items) == 1


def test_float_item_answer_switches_to_mission_request() -> None:
    dl = MissionDownload()
    dl.start(0.0)
    dl.on_message(_count(2), 0.1)
    assert dl.on_message(_item_float(0, 47.25, 8.75, 3.0), 0.2) == [Outgoing("REQUEST", seq=1)]
    it = dl.items[0]
    assert not it.as_int and it.x == pytest.approx(47.25) and it.y == pytest.approx(8.75)


def test_int_request_never_answered_falls_back_to_mission_request() -> None:
    dl = MissionDownload(per_try_s=0.5, tries=4)
    dl.start(0.0)
    dl.on_message(_count(1), 0.0)
    kinds = [o.kind for t in (0.5, 1.0, 1.5) for o in dl.due(t)]
    assert kinds == ["REQUEST_INT", "REQUEST", "REQUEST"]


def test_error_ack_ends_the_download_with_its_name() -> None:
    dl = MissionDownload()
    dl.start(0.0)
    dl.on_message(_count(2), 0.1)
    dl.on_message(_ack(M.MAV_MISSION_INVALID_SEQUENCE), 0.2)
    assert dl.error is not None and "MAV_MISSION_INVALID_SEQUENCE" in dl.error
    assert "item 0" in dl.error


def test_count_over_the_bound_refused() -> None:
    dl = MissionDownload(max_items=10)
    dl.start(0.0)
    dl.on_message(_count(11), 0.1)
    assert dl.error is not None and "11" in dl.error


def test_local_frame_item_scaled_to_metres() -> None:
    msg = M.MAVLink_mission_item_int_message(1, 1, 0, 1, 16, 0, 1, 0, 0, 0, 0, 123456, -20000,
                                             -5.0, 0)  # fmt: skip
    it = item_from_message(msg)
    assert (it.x, it.y, it.z) == (pytest.approx(12.3456), pytest.approx(-2.0), -5.0)


def test_bad_arguments_and_names() -> None:
    with pytest.raises(InvalidInputError, match="per_try_s"):
        MissionDownload(per_try_s=math.nan)
    with pytest.raises(InvalidInputError, match="tries"):
        MissionDownload(tries=0)
    assert command_name(21) == "MAV_CMD_NAV_LAND"
    assert command_name(64999) == "MAV_CMD(64999)"


class _FakeAutopilot:
    """Answers the client's requests from another thread, as a receive thread would."""

    def __init__(self, items: list[Any], drop_first: int = 0) -> None:
        self.items = items
        self.drop = drop_first
        self.client: MissionClient | None = None
        self.sent: list[Outgoing] = []

    def send(self, out: Outgoing) -> None:
        self.sent.append(out)
        if self.drop > 0:
            self.drop -= 1
            return
        reply: Any = None
        if out.kind == "REQUEST_LIST":
            reply = _count(len(self.items))
        elif out.kind in ("REQUEST_INT", "REQUEST"):
            reply = self.items[out.seq]
        if reply is not None:
            assert self.client is not None
            threading.Thread(target=self.client.handle, args=(reply,)).start()


def test_client_downloads_through_a_lossy_transport() -> None:
    ap = _FakeAutopilot([_item_int(i, lat=47.0 + i * 1e-4) for i in range(4)], drop_first=2)
    client = MissionClient(ap.send)
    ap.client = client
    items = client.download(per_try_s=0.05, tries=5, timeout_s=5.0)
    assert [it.seq for it in items] == [0, 1, 2, 3]
    assert items[3].x == pytest.approx(47.0003, abs=1e-7)
    assert ap.sent[-1] == Outgoing("ACK", result=0)
    assert [o.kind for o in ap.sent[:3]] == ["REQUEST_LIST"] * 3


def test_client_dead_link_raises_a_clear_error() -> None:
    client = MissionClient(lambda out: None)
    with pytest.raises(MissionDownloadError, match="no MISSION_COUNT after 3 requests"):
        client.download(per_try_s=0.02, tries=3)
    with pytest.raises(LinkTimeoutError, match="not complete after"):
        client.download(per_try_s=0.05, tries=100, timeout_s=0.2)


def test_client_keeps_origin_and_home_and_ignores_bad_ones() -> None:
    client = MissionClient(lambda out: None)
    client.handle(M.MAVLink_gps_global_origin_message(473977420, 85455940, 488000, 0))
    client.handle(M.MAVLink_home_position_message(
        473977420, 85455940, 488500, 1.0, 2.0, 0.5, (1, 0, 0, 0), 0, 0, 0, 0))  # fmt: skip
    o, h = client.wait_anchors(0.01)
    assert o is not None and o.lat_deg == pytest.approx(47.397742) and o.alt_amsl_m == 488.0
    assert h is not None and h.local_ned_m == (1.0, 2.0, 0.5) and h.alt_amsl_m == 488.5
    client.handle(M.MAVLink_gps_global_origin_message(950000000, 0, 0, 0))  # lat 95 deg
    assert client.origin() == o


def test_wait_anchors_asks_again_until_answered() -> None:
    asked: list[int] = []
    client: MissionClient

    def request(msg_id: int) -> None:
        asked.append(msg_id)
        if asked.count(msg_id) == 3:  # the first two requests are lost
            msg = (
                M.MAVLink_gps_global_origin_message(473977420, 85455940, 488000, 0)
                if msg_id == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
                else M.MAVLink_home_position_message(
                    473977420, 85455940, 488000, 0, 0, 0, (1, 0, 0, 0), 0, 0, 0, 0
                )
            )
            threading.Thread(target=client.handle, args=(msg,)).start()

    client = MissionClient(lambda out: None, request_message=request)
    origin, home = client.wait_anchors(5.0, retry_s=0.02)
    assert origin is not None and home is not None
    assert asked.count(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN) == 3
    assert asked.count(M.MAVLINK_MSG_ID_HOME_POSITION) == 3
    # nothing answers: both None after the timeout, asked again each retry_s
    silent = MissionClient(lambda out: None, request_message=lambda msg_id: None)
    assert silent.wait_anchors(0.1, retry_s=0.02) == (None, None)

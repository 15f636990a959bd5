"""A mission uploaded to each mock (pymavlink, and MAVSDK's mission_raw) is downloaded by
mavtraj's mission client over real loopback MAVLink, converted to a local-NED route and solved
with the shipped profile; the route passes through the uploaded waypoints.

The mocks run threaded (sped up); the waits are the clients' own bounded timeouts. The
expected local positions are computed independently with pymap3d from the uploaded degE7
lat/lon and the mocks' home altitude.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pymap3d
import pytest

from mavtraj.config import load_vehicle
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import MavlinkLink
from mavtraj.mission_route import MissionRefusedError, mission_to_route
from mavtraj.solver import solve_route
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock
from tests.integration._surface import FIELDS, HOME_ALT, HOME_LAT, HOME_LON, home_item, item
from tests.integration._surface import upload as pymavlink_upload

PROFILE = "configs/vehicles/dji_phantom4pro.toml"
WP, TAKEOFF, LAND = 16, 22, 21
SPEEDUP = 4.0


def _mission(kind: str) -> list[dict[str, Any]]:
    body = [
        item(0, TAKEOFF, alt_m=5.0),
        item(1, WP, 12.0, 0.0, 5.0),
        item(2, WP, 12.0, 8.0, 6.0, params=(1.5, 0.0, 0.0, 0.0)),  # hold 1.5 s
        item(3, WP, 0.0, 8.0, 6.0),
    ]
    body[0]["current"] = 1  # MAVSDK insists on exactly one current item
    if kind == "ardupilot":
        body[0]["current"] = 0
        return [home_item(current=1)] + [dict(it, seq=it["seq"] + 1) for it in body]
    return body


def _url(mock: Any) -> str:
    kind = mock.link_description.split(":", 1)[0]
    return f"udpout:127.0.0.1:{mock.port}" if kind == "udpin" else f"tcp:127.0.0.1:{mock.port}"


def _mock(kind: str) -> Px4Mock | ArduPilotMock:
    cls = Px4Mock if kind == "px4" else ArduPilotMock
    return cls(options=MockOptions(speedup=SPEEDUP, seed=5))


def _expected_ned(it: dict[str, Any]) -> np.ndarray:
    """Local NED of an uploaded GLOBAL_RELATIVE_ALT item about the mocks' origin (home)."""
    n, e, d = pymap3d.geodetic2ned(
        it["x"] / 1e7, it["y"] / 1e7, HOME_ALT + it["z"], HOME_LAT, HOME_LON, HOME_ALT
    )
    return np.array([n, e, d])


def _download_and_check(mock: Any, kind: str, uploaded: list[dict[str, Any]]) -> None:
    link = MavlinkLink(_url(mock), AutopilotKind(kind))
    try:
        link.identify(10.0)
        state = link.wait_ready(15.0)
        client = link.mission_client()
        origin, home = client.wait_anchors(10.0)
        assert origin is not None and home is not None
        assert origin.lat_deg == pytest.approx(HOME_LAT, abs=1e-7)
        items = link.download_mission(timeout_s=20.0)
        # every field as uploaded (the altitude frame in the autopilot's spelling: PX4 _INT
        # frames in MISSION_ITEM_INT, ArduPilot without; ArduPilot's item 0 is its home)
        assert len(items) == len(uploaded)
        for got, up in zip(items, uploaded, strict=True):
            assert (got.seq, got.command) == (up["seq"], up["command"])
            assert got.x == pytest.approx(up["x"] / 1e7, abs=1e-9)
            assert got.y == pytest.approx(up["y"] / 1e7, abs=1e-9)
            assert got.z == pytest.approx(up["z"], abs=1e-5)
            assert got.params[0] == up["param1"]
        assert {it.frame for it in items[-3:]} == ({6} if kind == "px4" else {3})
        route = mission_to_route(items, autopilot=kind, origin=origin, home=home)
        flown = uploaded[1:] if kind == "ardupilot" else uploaded
        assert route.seqs == tuple(it["seq"] for it in flown)
        # the mission's waypoints to 1 cm (the takeoff row's horizontal position is the start's)
        for row, up in enumerate(flown[1:], start=1):
            np.testing.assert_allclose(route.waypoints_ned_m[row], _expected_ned(up), atol=0.01)
        assert route.waypoints_ned_m[0, 2] == pytest.approx(-5.0, abs=0.01)  # takeoff to 5 m
        assert route.climb_from_start and route.hold_s == {2: 1.5} and route.stop_at == (2,)
        # solve it from where the vehicle is, with the shipped profile and its limits
        assert state.position_ned_m is not None
        rows, stops, holds = route.route_from(state.position_ned_m)
        assert rows.shape == (5, 3) and stops == (3,) and holds == {3: 1.5}
        prof = load_vehicle(PROFILE)
        sol = solve_route(
            rows, prof.vehicle("ned"), stop_at=stops, max_speed_m_s=prof.max_speed_m_s,
            max_thrust_n=prof.max_thrust_n, max_tilt_deg=prof.max_tilt_deg,
        )  # fmt: skip
        assert sol.status in ("ok", "limit_binding"), sol.message
        assert sol.trajectory is not None
        at = sol.trajectory.sample(sol.arrival_times_s)
        np.testing.assert_allclose(at.position, rows, atol=1e-6)  # through every waypoint
        assert float(np.linalg.norm(at.velocity[3])) < 1e-6  # stops at the hold
        assert float(np.linalg.norm(at.velocity[2])) > 0.5  # flies through the others
        dense = sol.trajectory.sample(np.linspace(0.0, sol.duration_s, 2001))
        assert float(np.max(-dense.position[:, 2])) < 6.5  # no overshoot far above the plan
        assert float(np.min(-dense.position[:, 2])) > -0.5  # nor into the ground
    finally:
        link.close()


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_pymavlink_upload_downloaded_converted_and_solved(kind: str, mav_client) -> None:  # type: ignore[no-untyped-def]
    uploaded = _mission(kind)
    with _mock(kind) as mock:
        client = mav_client(mock)
        client.heartbeat()
        assert pymavlink_upload(client, uploaded) == 0  # MAV_MISSION_ACCEPTED
        client.close()
        _download_and_check(mock, kind, uploaded)


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_unsupported_item_refused_by_seq_and_name(kind: str, mav_client) -> None:  # type: ignore[no-untyped-def]
    uploaded = _mission(kind)
    land = item(len(uploaded), LAND, 0.0, 8.0, 0.0)
    uploaded.append(land)
    with _mock(kind) as mock:
        client = mav_client(mock)
        client.heartbeat()
        assert pymavlink_upload(client, uploaded) == 0
        client.close()
        link = MavlinkLink(_url(mock), AutopilotKind(kind))
        try:
            link.identify(10.0)
            origin, home = link.mission_client().wait_anchors(15.0)
            items = link.download_mission(timeout_s=20.0)
            with pytest.raises(
                MissionRefusedError, match=rf"item {land['seq']} \(MAV_CMD_NAV_LAND\)"
            ):
                mission_to_route(items, autopilot=kind, origin=origin, home=home)
        finally:
            link.close()


def test_empty_mission_downloads_as_empty() -> None:
    with _mock("px4") as mock:
        link = MavlinkLink(_url(mock), AutopilotKind.PX4)
        try:
            link.identify(10.0)
            assert link.download_mission(timeout_s=10.0) == []
        finally:
            link.close()


@pytest.mark.mavsdk
@pytest.mark.realtime
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_mavsdk_mission_raw_upload_downloaded_converted_and_solved(kind: str) -> None:
    pytest.importorskip("mavsdk")
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw

    uploaded = _mission(kind)
    with _mock(kind) as mock:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        scheme = "udpout" if mock.link_description.startswith("udpin") else "tcpout"
        assert int(sdk.add_any_connection(f"{scheme}://127.0.0.1:{mock.port}")) == 0
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the mock"
        plugin = MissionRaw(system)
        try:
            plugin.upload_mission([MissionItem(**{f: d[f] for f in FIELDS}) for d in uploaded])
        finally:
            plugin.destroy()
            if hasattr(system, "destroy"):
                system.destroy()
            sdk.destroy()
        time.sleep(0.2)
        assert mock.mission.count() == len(uploaded)
        _download_and_check(mock, kind, uploaded)


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_download_through_a_lossy_link(kind: str, mav_client) -> None:  # type: ignore[no-untyped-def]
    """30 % of the messages lost each way (seeded): the retries still bring every item."""
    from sitl_mocks.options import Faults

    uploaded = _mission(kind)
    with _mock(kind) as mock:
        client = mav_client(mock)
        client.heartbeat()
        assert pymavlink_upload(client, uploaded) == 0
        client.close()
        mock._link.faults = Faults(loss_up=0.3, loss_down=0.3)  # the link from now on
        link = MavlinkLink(_url(mock), AutopilotKind(kind))
        try:
            link.identify(20.0)
            mc = link.mission_client()
            items = mc.download(per_try_s=0.3, tries=30, timeout_s=60.0)
            origin, home = mc.wait_anchors(30.0, retry_s=0.3)
        finally:
            link.close()
        assert [
            (it.seq, it.command, round(it.x * 1e7), round(it.y * 1e7), it.z) for it in items
        ] == [(u["seq"], u["command"], u["x"], u["y"], pytest.approx(u["z"])) for u in uploaded]
        assert mc.last_download is not None
        assert mc.last_download.requests_sent > len(uploaded) + 1  # some were retried
        assert mock._link.counters["rx_dropped"] > 0
        route = mission_to_route(items, autopilot=kind, origin=origin, home=home)
        assert route.seqs[-1] == uploaded[-1]["seq"]

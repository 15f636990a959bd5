"""Mission items -> route in local NED: frames, altitudes, home item, holds, refusals."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from mavtraj.config import load_vehicle
from mavtraj.errors import InvalidInputError
from mavtraj.frames import Geodetic
from mavtraj.link.mission import GeoPoint, MissionItem
from mavtraj.mission_route import MissionRefusedError, mission_to_route, route_toml
from mavtraj.route_cli import parse_route
from mavtraj.solver import solve_route

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0
ORIGIN = GeoPoint(LAT0, LON0, ALT0, None, 0.0)
HOME = GeoPoint(LAT0, LON0, ALT0 + 0.5, (0.0, 0.0, -0.5), 0.0)  # home 0.5 m above the origin
WP, TAKEOFF, LAND, RTL, DO_SPEED = 16, 22, 21, 20, 178


def it(seq: int, cmd: int = WP, lat: float = LAT0, lon: float = LON0, z: float = 10.0,
       frame: int = 6, p: tuple[float, float, float, float] = (0, 0, 0, math.nan),
       **kw: object) -> MissionItem:  # fmt: skip
    return MissionItem(seq, frame, cmd, 0, 1, p, lat, lon, z, **kw)  # type: ignore[arg-type]


def _ned(lat: float, lon: float, alt: float) -> np.ndarray:
    return np.array(pymap3d.geodetic2ned(lat, lon, alt, LAT0, LON0, ALT0))


def test_relative_and_absolute_altitudes_and_local_frame() -> None:
    items = [
        it(0, lat=LAT0 + 1e-4, z=10.0, frame=6),  # 10 m above home
        it(1, lat=LAT0 + 1e-4, lon=LON0 + 2e-4, z=ALT0 + 12.0, frame=0),  # AMSL
        it(2, lat=LAT0, lon=LON0 + 2e-4, z=7.0, frame=3),
        it(3, lat=3.0, lon=-4.0, z=-6.0, frame=1),  # LOCAL_NED [m]
    ]
    r = mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    exp = np.array([
        _ned(LAT0 + 1e-4, LON0, ALT0 + 10.5),
        _ned(LAT0 + 1e-4, LON0 + 2e-4, ALT0 + 12.0),
        _ned(LAT0, LON0 + 2e-4, ALT0 + 7.5),
        [3.0, -4.0, -6.0],
    ])  # fmt: skip
    np.testing.assert_allclose(r.waypoints_ned_m, exp, atol=1e-6)
    assert r.seqs == (0, 1, 2, 3) and r.stop_at == () and r.origin_source == "GPS_GLOBAL_ORIGIN"
    assert r.home_ned_m == pytest.approx((0.0, 0.0, -0.5), abs=1e-6)


def test_home_position_anchor_when_there_is_no_origin() -> None:
    home = GeoPoint(LAT0 + 1e-4, LON0, ALT0, (11.0, 0.5, -0.2), 0.0)  # home's local position
    r = mission_to_route([it(0, lat=LAT0 + 2e-4, z=5.0)], autopilot="px4", home=home)
    exp = _ned(LAT0 + 2e-4, LON0, ALT0 + 5.0) - _ned(LAT0 + 1e-4, LON0, ALT0)
    # exp is taken about the origin's tangent plane, the conversion about home's: 11 m apart,
    # they differ by ~(11 m)^2 / R = 2e-5 m
    np.testing.assert_allclose(r.waypoints_ned_m[0], exp + np.array([11.0, 0.5, -0.2]), atol=1e-4)
    assert r.origin_source == "HOME_POSITION"


def test_ardupilot_item0_is_home_and_gives_the_home_altitude() -> None:
    items = [
        it(0, lat=LAT0, lon=LON0, z=ALT0 + 1.0, frame=0),  # home, AMSL
        it(1, lat=LAT0 + 1e-4, z=5.0, frame=3),
    ]
    r = mission_to_route(items, autopilot="ardupilot", origin=ORIGIN)  # no HOME_POSITION
    np.testing.assert_allclose(r.waypoints_ned_m[0], _ned(LAT0 + 1e-4, LON0, ALT0 + 6.0), atol=1e-6)
    assert r.seqs == (1,) and any("home (ArduPilot)" in n for n in r.notes)
    with pytest.raises(InvalidInputError, match="empty"):
        mission_to_route(items[:1], autopilot="ardupilot", origin=ORIGIN)
    # on PX4 item 0 is a waypoint like any other
    r = mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    assert r.seqs == (0, 1)
    np.testing.assert_allclose(r.waypoints_ned_m[0], _ned(LAT0, LON0, ALT0 + 1.0), atol=1e-6)


def test_hold_is_a_stop_and_takeoff_a_climb_from_the_start() -> None:
    items = [
        it(0, TAKEOFF, lat=0.0, lon=0.0, z=5.0),
        it(1, lat=LAT0 + 1e-4, z=5.0, p=(2.5, 0.0, 0.0, math.nan)),
        it(2, lat=LAT0 + 1e-4, lon=LON0 + 1e-4, z=5.0),
    ]
    r = mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    assert r.climb_from_start and r.stop_at == (1,) and r.hold_s == {1: 2.5}
    rows, stops, holds = r.route_from((1.0, 2.0, -0.5))  # on the ground at (1, 2)
    assert rows.shape == (4, 3)
    np.testing.assert_allclose(rows[1], [1.0, 2.0, -5.5], atol=1e-6)  # straight up, 5 m over home
    assert stops == (2,) and holds == {2: 2.5}
    assert r.row_seqs((1.0, 2.0, -0.5)) == [None, 0, 1, 2]
    # already higher than the takeoff altitude: no climb row (PX4's "Already higher")
    rows2, stops2, _ = r.route_from((0.0, 0.0, -8.0))
    assert rows2.shape == (3, 3) and stops2 == (1,)
    assert r.row_seqs((0.0, 0.0, -8.0)) == [None, 1, 2]
    with pytest.raises(MissionRefusedError, match=r"item 0 \(MAV_CMD_NAV_TAKEOFF\)"):
        mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME, takeoff="refuse")


def test_unsupported_items_are_all_listed_by_seq_and_name() -> None:
    items = [
        it(0, lat=LAT0 + 1e-4),
        it(1, DO_SPEED, frame=2),
        it(2, lat=LAT0 + 2e-4),
        it(3, TAKEOFF),
        it(4, LAND),
        it(5, RTL, frame=2),
    ]
    with pytest.raises(MissionRefusedError) as exc:
        mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    msg = str(exc.value)
    assert [p.seq for p in exc.value.problems] == [1, 3, 4, 5]
    for s in ("item 1 (MAV_CMD_DO_CHANGE_SPEED)", "item 3 (MAV_CMD_NAV_TAKEOFF)",
              "item 4 (MAV_CMD_NAV_LAND)", "item 5 (MAV_CMD_NAV_RETURN_TO_LAUNCH)",
              "4 of 6 items"):  # fmt: skip
        assert s in msg


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (it(1, lat=math.nan), "lat/lon nan"),
        (it(1, z=math.inf), "altitude z inf"),
        (it(1, lat=91.0), "latitude 91.0 out of range"),
        (it(1, lon=-181.0), "longitude -181.0 out of range"),
        (it(1, lat=0.0, lon=0.0), "0/0"),
        (it(1, p=(math.nan, 0, 0, 0)), "param1-3 must be finite"),
        (it(1, p=(-1.0, 0, 0, 0)), "hold time"),
        (it(1, frame=11), "terrain"),
        (it(1, frame=8), "MAV_FRAME_BODY_NED not supported"),
        (it(1, z=-1.0, frame=6), "not above the ground"),
        (it(1, z=ALT0, frame=5), "not above the ground"),
        (it(1, cmd=64999), r"MAV_CMD\(64999\)"),
    ],
)
def test_malformed_items_refused_naming_the_item(bad: MissionItem, match: str) -> None:
    items = [it(0, lat=LAT0 + 1e-4), bad]
    with pytest.raises(MissionRefusedError, match=match) as exc:
        mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    assert [p.seq for p in exc.value.problems] == [1]


def test_relative_frame_without_home_and_no_anchor_at_all() -> None:
    with pytest.raises(MissionRefusedError, match="needs home's altitude"):
        mission_to_route([it(0)], autopilot="px4", origin=ORIGIN)
    with pytest.raises(InvalidInputError, match="neither GPS_GLOBAL_ORIGIN nor HOME_POSITION"):
        mission_to_route([it(0)], autopilot="px4")
    with pytest.raises(InvalidInputError, match="empty"):
        mission_to_route([], autopilot="px4", origin=ORIGIN)
    with pytest.raises(InvalidInputError, match="out of order"):
        mission_to_route([it(1)], autopilot="px4", origin=ORIGIN, home=HOME)
    with pytest.raises(InvalidInputError, match="autopilot"):
        mission_to_route([it(0)], autopilot="inav", origin=ORIGIN)  # type: ignore[arg-type]


def test_consecutive_duplicates_merged_with_a_note() -> None:
    items = [it(0, lat=LAT0 + 1e-4), it(1, lat=LAT0 + 1e-4, p=(1.0, 0, 0, 0)), it(2)]
    r = mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    assert r.seqs == (0, 2) and r.stop_at == (0,) and r.hold_s == {0: 1.0}
    assert any("same point as item 0, merged" in n for n in r.notes)


def test_route_file_round_trip_and_solve_through_the_waypoints() -> None:
    items = [
        it(0, lat=LAT0 + 1e-4, z=6.0),
        it(1, lat=LAT0 + 1e-4, lon=LON0 + 1e-4, z=6.0, p=(3.0, 0, 0, math.nan)),
        it(2, lat=LAT0, lon=LON0 + 1e-4, z=8.0),
    ]
    r = mission_to_route(items, autopilot="px4", origin=Geodetic(LAT0, LON0, ALT0), home=HOME)
    start = (0.0, 0.0, -5.0)
    import tomllib

    text = route_toml(r, start, name='my "mission"')
    route = parse_route(tomllib.loads(text), "mission.toml")
    rows, stops, _ = r.route_from(start)
    np.testing.assert_array_equal(route.waypoints_m, rows)  # repr floats: exact
    assert route.stop_at == stops == (2,) and route.name == 'my "mission"'
    assert "hold 3 s" in text and "mission item 1" in text
    prof = load_vehicle("configs/vehicles/dji_phantom4pro.toml")
    sol = solve_route(rows, prof.vehicle("ned"), stop_at=stops,
                      max_speed_m_s=prof.max_speed_m_s, max_thrust_n=prof.max_thrust_n,
                      max_tilt_deg=prof.max_tilt_deg)  # fmt: skip
    assert sol.status in ("ok", "limit_binding") and sol.trajectory is not None
    s = sol.trajectory.sample(sol.arrival_times_s)
    np.testing.assert_allclose(s.position, rows, atol=1e-9)
    assert np.linalg.norm(s.velocity[2]) < 1e-9  # the hold waypoint is a stop


def test_ground_check_compares_altitudes_not_ned_down() -> None:
    """2.5 km out, 0.4 m above home is above the ground although its NED down is > 0 (the
    tangent plane rises d²/2R = 0.49 m above the sphere there); 0.5 m below home is refused."""
    lat = LAT0 + 2500.0 / 111_200.0
    r = mission_to_route([it(0, lat=lat, z=0.4, frame=3)], autopilot="px4", origin=ORIGIN,
                         home=GeoPoint(LAT0, LON0, ALT0, (0.0, 0.0, 0.0), 0.0))  # fmt: skip
    assert r.waypoints_ned_m[0, 2] > 0.0  # "below" the tangent plane through home
    with pytest.raises(MissionRefusedError, match=r"-0.50 m above home"):
        mission_to_route([it(0, lat=lat, z=-0.5, frame=3)], autopilot="px4", origin=ORIGIN,
                         home=GeoPoint(LAT0, LON0, ALT0, (0.0, 0.0, 0.0), 0.0))  # fmt: skip


def test_takeoff_params_are_not_used_and_a_bad_ardupilot_home_is_named() -> None:
    items = [it(0, TAKEOFF, lat=0.0, lon=0.0, z=5.0, p=(math.nan, math.nan, math.nan, math.nan))]
    r = mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    assert r.climb_from_start and r.waypoints_ned_m[0, 2] == pytest.approx(-5.5, abs=1e-6)
    bad_home = [it(0, lon=200.0, z=ALT0, frame=0), it(1, lat=LAT0 + 1e-4)]
    with pytest.raises(MissionRefusedError, match=r"item 0 .*should be home"):
        mission_to_route(bad_home, autopilot="ardupilot", origin=ORIGIN, home=HOME)


def test_autocontinue_zero_is_a_stop_with_a_note() -> None:
    items = [
        MissionItem(0, 6, WP, 0, 0, (0, 0, 0, math.nan), LAT0 + 1e-4, LON0, 5.0),
        it(1, lat=LAT0 + 2e-4),
    ]
    r = mission_to_route(items, autopilot="px4", origin=ORIGIN, home=HOME)
    assert r.stop_at == (0,) and r.hold_s == {}
    assert any("autocontinue 0" in n for n in r.notes)

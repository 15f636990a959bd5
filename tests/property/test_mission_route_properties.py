"""Hypothesis: any downloaded mission converts to finite waypoints or is refused with an
InvalidInputError (never another exception, never a silently dropped item), and geodetic
waypoints come back to their lat/lon/alt through the inverse conversion."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtraj.errors import InvalidInputError
from mavtraj.frames import Geodetic, ned_to_geodetic
from mavtraj.link.mission import GeoPoint, MissionItem
from mavtraj.mission_route import MissionRefusedError, MissionRoute, mission_to_route

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0
ORIGIN = GeoPoint(LAT0, LON0, ALT0, None, 0.0)
HOME = GeoPoint(LAT0, LON0, ALT0, (0.0, 0.0, 0.0), 0.0)
ORIGIN_G = Geodetic(LAT0, LON0, ALT0)

anything = st.floats(allow_nan=True, allow_infinity=True, width=32)
frames = st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 99])
commands = st.sampled_from([16, 16, 16, 20, 21, 22, 178, 183, 201, 31000])


@st.composite
def wild_items(draw: st.DrawFn) -> list[MissionItem]:
    n = draw(st.integers(0, 6))
    out = []
    for seq in range(n):
        out.append(
            MissionItem(
                seq,
                draw(frames),
                draw(commands),
                0,
                1,
                (draw(anything), draw(anything), draw(anything), draw(anything)),
                draw(st.one_of(anything, st.floats(47.39, 47.40))),
                draw(st.one_of(anything, st.floats(8.54, 8.55))),
                draw(anything),
            )
        )
    return out


@settings(max_examples=300, deadline=None)
@given(items=wild_items(), autopilot=st.sampled_from(["px4", "ardupilot"]))
def test_any_mission_converts_or_is_refused_cleanly(
    items: list[MissionItem], autopilot: str
) -> None:
    try:
        r = mission_to_route(items, autopilot=autopilot, origin=ORIGIN, home=HOME)  # type: ignore[arg-type]
    except MissionRefusedError as exc:
        assert exc.problems and all(f"item {p.seq} (" in str(exc) for p in exc.problems)
        return
    except InvalidInputError:
        return
    assert isinstance(r, MissionRoute)
    assert np.all(np.isfinite(r.waypoints_ned_m)) and r.waypoints_ned_m.shape[1] == 3
    # every item is accounted for: flown (a row or merged into one, noted) or home
    flown = items[1:] if autopilot == "ardupilot" else items
    merged = sum("merged" in n for n in r.notes)
    assert len(r.seqs) + merged == len(flown)
    assert all(it.command in (16, 22) for it in flown)


@settings(max_examples=200, deadline=None)
@given(
    dn=st.floats(-2000.0, 2000.0), de=st.floats(-2000.0, 2000.0), up=st.floats(0.5, 300.0),
    relative=st.booleans(),
)  # fmt: skip
def test_geodetic_waypoints_round_trip(dn: float, de: float, up: float, relative: bool) -> None:
    lat = LAT0 + dn / 111_000.0
    lon = LON0 + de / 75_000.0
    z = up if relative else ALT0 + up
    item = MissionItem(0, 3 if relative else 0, 16, 0, 1, (0, 0, 0, math.nan), lat, lon, z)
    r = mission_to_route([item], autopilot="px4", origin=ORIGIN, home=HOME)
    g = ned_to_geodetic(r.waypoints_ned_m[0], ORIGIN_G)
    assert abs(g.lat_deg - lat) < 1e-10 and abs(g.lon_deg - lon) < 1e-10
    assert abs(g.alt_m - (ALT0 + up)) < 1e-5

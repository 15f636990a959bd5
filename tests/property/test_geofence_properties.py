"""The geofence's vectorised plan check agrees with its point check, for any fence and point."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtraj.daemon.geofence import Geofence

coord = st.floats(-200.0, 200.0, allow_nan=False)


@st.composite
def fences(draw):
    shape = draw(st.sampled_from(["box", "cylinder", "none"]))
    n0, n1 = sorted(draw(st.lists(coord, min_size=2, max_size=2, unique=True)))
    e0, e1 = sorted(draw(st.lists(coord, min_size=2, max_size=2, unique=True)))
    f, c = sorted(draw(st.lists(st.floats(-20, 120), min_size=2, max_size=2, unique=True)))
    return Geofence(
        shape=shape,
        radius_m=draw(st.floats(0.5, 150.0)),
        north_min_m=n0,
        north_max_m=n1,
        east_min_m=e0,
        east_max_m=e1,
        floor_m=f,
        ceiling_m=c,
    )


@settings(max_examples=300, deadline=None)
@given(fences(), st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=20))
def test_plan_check_agrees_with_point_check(fence, points):
    pts = np.array(points, dtype=float)

    class Polyline:  # sample(t) returns the given points at t = 0, 1, ..., n-1
        duration_s = float(len(points) - 1)

        def sample(self, t):
            return pts[np.clip(np.rint(t).astype(int), 0, len(points) - 1)]

    expected = next((i for i, p in enumerate(points) if fence.check_point(p) is not None), None)
    got = fence.check_plan(Polyline(), step_s=1.0)
    if expected is None:
        assert got is None
    else:
        assert got is not None
        assert got.t_s == float(expected)
        assert got.reason is fence.check_point(points[expected]).reason

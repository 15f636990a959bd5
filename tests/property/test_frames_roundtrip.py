"""Hypothesis: frame conversions round-trip."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtraj.frames import (
    Geodetic,
    enu_to_ned,
    geodetic_to_ned,
    ned_to_enu,
    ned_to_geodetic,
    wrap_pi,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)

finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(st.tuples(finite, finite, finite))
def test_enu_ned_roundtrip(v):
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_array_equal(enu_to_ned(ned_to_enu(v)), v)
    # norms and the vertical magnitude are preserved
    assert np.linalg.norm(enu_to_ned(v)) == pytest.approx(np.linalg.norm(v), rel=1e-15)


@given(st.floats(-10.0, 10.0))
def test_yaw_roundtrip(yaw):
    back = yaw_ned_to_enu(yaw_enu_to_ned(yaw))
    assert abs(wrap_pi(back - yaw)) < 1e-9


@settings(max_examples=200)
@given(
    lat=st.floats(-85.0, 85.0),
    lon=st.floats(-180.0, 180.0),
    alt=st.floats(-400.0, 9000.0),
    n=st.floats(-5000.0, 5000.0),
    e=st.floats(-5000.0, 5000.0),
    d=st.floats(-3000.0, 300.0),
)
def test_geodetic_roundtrip(lat, lon, alt, n, e, d):
    origin = Geodetic(lat, lon, alt)
    p = ned_to_geodetic([n, e, d], origin)
    np.testing.assert_allclose(geodetic_to_ned(p, origin), [n, e, d], atol=1e-5)

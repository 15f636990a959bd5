"""Frame conversions: named examples (north is north, down is down)."""

import math

import numpy as np
import pytest

from mavtraj.errors import InvalidInputError
from mavtraj.frames import (
    Geodetic,
    enu_to_ned,
    geodetic_to_ned,
    ned_to_enu,
    ned_to_geodetic,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)


def test_enu_to_ned_axes():
    # 1 m east, 2 m north, 3 m up  ->  2 m north, 1 m east, 3 m up = -3 down
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])


def test_enu_to_ned_batches():
    a = np.arange(12.0).reshape(4, 3)
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(a)), a)


def test_bad_shape_names_the_problem():
    with pytest.raises(InvalidInputError, match="3 components"):
        enu_to_ned([1.0, 2.0])


@pytest.mark.parametrize(
    ("yaw_enu", "yaw_ned"),
    [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (-math.pi / 2, math.pi)],
)
def test_yaw_conversion(yaw_enu, yaw_ned):
    # ENU yaw 0 faces east, which is NED yaw +90 deg
    assert yaw_enu_to_ned(yaw_enu) == pytest.approx(yaw_ned)
    assert yaw_ned_to_enu(yaw_ned) == pytest.approx(math.remainder(yaw_enu, 2 * math.pi))


def test_geodetic_north_east_down():
    origin = Geodetic(47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zurich)
    north = geodetic_to_ned(Geodetic(47.397742 + 1e-4, 8.545594, 488.0), origin)
    assert north[0] == pytest.approx(11.12, abs=0.02) and abs(north[1]) < 1e-6
    east = geodetic_to_ned(Geodetic(47.397742, 8.545594 + 1e-4, 488.0), origin)
    assert east[1] == pytest.approx(7.53, abs=0.02) and abs(east[0]) < 1e-3
    up = geodetic_to_ned(Geodetic(47.397742, 8.545594, 498.0), origin)
    assert up[2] == pytest.approx(-10.0, abs=1e-6)
    back = ned_to_geodetic([100.0, -50.0, -20.0], origin)
    np.testing.assert_allclose(geodetic_to_ned(back, origin), [100.0, -50.0, -20.0], atol=1e-6)


def test_geodetic_validates():
    with pytest.raises(InvalidInputError, match="lat_deg"):
        Geodetic(91.0, 0.0, 0.0)

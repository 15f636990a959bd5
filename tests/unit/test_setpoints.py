"""Setpoints: type_mask from the fields present (named bits), validation, trajectory sampling."""

import math
from dataclasses import dataclass

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from mavtraj.errors import InvalidInputError
from mavtraj.setpoints import (
    HoldSource,
    Setpoint,
    TrajectorySource,
    YawMode,
    YawPolicy,
    type_mask,
)

M = mavlink
POS = (
    M.POSITION_TARGET_TYPEMASK_X_IGNORE
    | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | M.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
VEL = (
    M.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
ACC = (
    M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
YAW = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
RATE = M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


@dataclass
class _Sample:
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class LineTrajectory:
    """x(t) = a t^2 / 2 along one NED axis (a test double, not a planner)."""

    def __init__(self, accel=(1.0, 0.0, 0.0), duration_s=2.0, start=(0.0, 0.0, 0.0)):
        self.a = np.asarray(accel, float)
        self.start = np.asarray(start, float)
        self.duration_s = duration_s

    def sample(self, t):
        t = np.asarray(t, float)[:, None]
        return _Sample(
            self.start + 0.5 * self.a * t**2, self.a * t, np.broadcast_to(self.a, (t.shape[0], 3))
        )


def test_masks_match_the_documented_px4_values():
    full = Setpoint(0.0, (1, 2, 3), (0, 0, 0), (0, 0, 0), yaw_rad=0.5)
    assert type_mask(full) == RATE  # 2048 in PX4's docs
    no_yaw = Setpoint(0.0, (1, 2, 3), (0, 0, 0), (0, 0, 0))
    assert type_mask(no_yaw) == YAW | RATE  # 3072
    vel_only = Setpoint(0.0, velocity_ned_m_s=(1, 0, 0))
    assert type_mask(vel_only) == POS | ACC | YAW | RATE
    assert not type_mask(full) & M.POSITION_TARGET_TYPEMASK_FORCE_SET


def test_setpoint_validation_names_field_and_axis():
    with pytest.raises(InvalidInputError, match=r"velocity_ned_m_s axis E"):
        Setpoint(0.0, (0, 0, 0), (0, math.nan, 0))
    with pytest.raises(InvalidInputError, match="3 components"):
        Setpoint(0.0, (0, 0))
    with pytest.raises(InvalidInputError, match="at least one"):
        Setpoint(0.0)


def test_trajectory_source_samples_at_send_time_and_holds_goal():
    src = TrajectorySource(LineTrajectory(), t_start_s=10.0, yaw=YawPolicy(YawMode.FIXED, 0.3))
    sp = src.at(11.0)
    assert sp.time_s == pytest.approx(1.0)
    assert sp.position_ned_m == pytest.approx((0.5, 0, 0))
    assert sp.velocity_ned_m_s == pytest.approx((1, 0, 0))
    assert sp.yaw_rad == pytest.approx(0.3)
    end = src.at(20.0)
    assert end.position_ned_m == pytest.approx((2.0, 0, 0))
    assert end.velocity_ned_m_s == (0.0, 0.0, 0.0)
    assert src.goal_velocity_ned_m_s == pytest.approx((2.0, 0, 0))


def test_enu_trajectory_is_converted_once():
    # ENU accel +z (up) is NED -z (up); ENU +x (east) is NED +y
    src = TrajectorySource(
        LineTrajectory(accel=(1.0, 0.0, 2.0)), 0.0, YawPolicy(YawMode.FREE), "enu"
    )
    sp = src.at(1.0)
    assert sp.position_ned_m == pytest.approx((0.0, 0.5, -1.0))
    assert sp.acceleration_ned_m_s2 == pytest.approx((0.0, 1.0, -2.0))
    assert sp.yaw_rad is None


def test_travel_yaw_faces_direction_of_motion_and_keeps_it_when_slow():
    src = TrajectorySource(
        LineTrajectory(accel=(0.0, 1.0, 0.0)), 0.0, YawPolicy(YawMode.TRAVEL, 0.0)
    )
    assert src.at(0.1).yaw_rad == 0.0  # too slow: keep the initial yaw
    assert src.at(1.5).yaw_rad == pytest.approx(math.pi / 2)  # moving east
    assert src.at(5.0).yaw_rad == pytest.approx(math.pi / 2)  # holding: keep facing east


def test_hold_policy_takes_current_yaw():
    pol = YawPolicy(YawMode.HOLD).with_current(1.0)
    assert pol.yaw_rad == 1.0
    with pytest.raises(InvalidInputError, match="FIXED"):
        YawPolicy(YawMode.FIXED)


def test_hold_source():
    sp = HoldSource((1.0, 2.0, -3.0), 0.5).at(99.0)
    assert sp.position_ned_m == (1.0, 2.0, -3.0) and sp.velocity_ned_m_s == (0.0, 0.0, 0.0)

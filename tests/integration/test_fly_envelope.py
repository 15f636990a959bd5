"""Issue 8 on the calibrated mocks: the shipped profile, default flags, both autopilots.

The mocks shape and limit setpoints like ArduCopter's AC_PosControl and PX4's position
controller (sitl_mocks/README.md). With the envelope read at engage (PARAM protocol) the issue's
flights arrive within 0.3 m with at most one replan; without it (``--no-autopilot-limits``) the
same flight fails on the mock as it does on the real autopilots. All timing is the mocks' clock.
"""

from __future__ import annotations

import json

import pytest

from mavtraj.arrival import EXIT_NOT_ARRIVED, ArrivalConfig
from mavtraj.lead import LeadPolicy
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock
from tests.integration.test_fly_support import (
    SPEEDUP,
    ardupilot_link,
    assert_bounds,
    bound_violations,
    log_flight,
    px4_link,
    run,
)

MOCKS = {"px4": (Px4Mock, px4_link), "ardupilot": (ArduPilotMock, ardupilot_link)}

# The issue's flights (NED, from a 3 m take-off): goal position [m], goal velocity [m/s].
FLIGHTS = {
    "short-hop": ((2.0, 0.0, -3.0), (0.0, 0.0, 0.0)),
    "leg-30m": ((30.0, 0.0, -5.0), (0.0, 0.0, 0.0)),
    "climb-sideways": ((4.0, 3.0, -10.0), (0.0, 0.0, 0.0)),
    "goal-velocity": ((8.0, 0.0, -4.0), (2.0, 0.0, 0.0)),
}


@pytest.mark.parametrize("autopilot", sorted(MOCKS))
@pytest.mark.parametrize("flight", sorted(FLIGHTS))
def test_issue_flights_arrive_within_the_envelope(autopilot, flight):
    mock_cls, link = MOCKS[autopilot]
    goal_p, goal_v = FLIGHTS[flight]
    with mock_cls(options=MockOptions(speedup=SPEEDUP)) as mock:
        r = run(link(mock), goal_position_m=goal_p, goal_velocity_m_s=goal_v, takeoff_alt_m=3.0)
    assert_bounds(r)
    lim = r.summary["limits"]
    # every limit with its source; the autopilot's parameters were read over PARAM
    assert any(str(v["source"]).startswith("autopilot:") for v in lim.values()), lim
    h = lim["max_horizontal_accel_m_s2"]
    assert h["value"] is not None and h["source"] == (
        "autopilot:MPC_ACC_HOR" if autopilot == "px4" else "autopilot:PSC_JERK_XY"
    )
    assert lim["max_tilt_deg"]["value"] <= 25.0  # the profile's P-mode tilt (or tighter)


@pytest.mark.parametrize("autopilot", sorted(MOCKS))
def test_without_the_autopilot_envelope_the_same_flight_fails(autopilot):
    """The mock is hard enough: a flight planned at the profile's limits alone
    (``--no-autopilot-limits``: the plans the issue saw fail on the real autopilots) breaks the
    bounds the same flight meets with the envelope (here and in test_fly_px4)."""
    mock_cls, link = MOCKS[autopilot]
    # PX4: the README's flight (ends 0.45 m off moving); ArduCopter: the 30 m leg (its shaper
    # lags a plan beyond WPNAV_ACCEL/PSC_JERK_XY: RMS 0.66 m)
    goal_p, goal_v = (
        ((10.0, 2.0, -5.0), (0.0, 2.0, 0.0)) if autopilot == "px4" else FLIGHTS["leg-30m"]
    )
    with mock_cls(options=MockOptions(speedup=SPEEDUP)) as mock:
        r = run(
            link(mock),
            goal_position_m=goal_p,
            goal_velocity_m_s=goal_v,
            takeoff_alt_m=3.0,
            autopilot_limits=False,
        )
    log_flight(r, f"no-autopilot-limits {autopilot}")
    s = r.summary
    text = json.dumps(s, allow_nan=False)
    assert all(not str(v["source"]).startswith("autopilot:") for v in s["limits"].values())
    assert bound_violations(r) != [], text


def test_lead_is_reported_and_a_fixed_lead_is_flown():
    with Px4Mock(options=MockOptions(speedup=SPEEDUP)) as mock:
        r = run(
            px4_link(mock),
            goal_position_m=FLIGHTS["short-hop"][0],
            takeoff_alt_m=3.0,
            lead=LeadPolicy("fixed", 0.2),
        )
    assert_bounds(r)
    assert r.summary["lead_s"] == 0.2 and r.summary["lead_source"] == "flag"


def test_a_flight_that_does_not_settle_is_not_arrived_exit_7_and_handed_over():
    opts = MockOptions(speedup=SPEEDUP, start_airborne=True, start_position_ned_m=(0.0, 0.0, -4.0))
    with Px4Mock(options=opts) as mock:
        r = run(
            px4_link(mock),
            goal_position_m=(2.0, 0.0, -4.0),
            arrival=ArrivalConfig(radius_m=0.001, settle_s=0.5, timeout_s=1.0),  # unreachable
        )
        assert mock.truth().mode == "HOLD"  # held the goal, then handed over
    s = r.summary
    assert s["status"] == "not_arrived" and r.exit_code == EXIT_NOT_ARRIVED == 7
    assert "not arrived" in r.message
    assert s["settle_time_s"] is None
    assert s["arrival_position_error_m"] is not None and s["arrival_position_error_m"] > 0.001
    json.dumps(s, allow_nan=False)  # strict JSON

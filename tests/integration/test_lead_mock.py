"""Lead on the PX4 mock (manual clock, real loopback MAVLink): identify the lag from the first
3 s of a leg as it is flown, then fly the same leg with the setpoints fed that far ahead.

A 10 m quintic in 2.5 s (9.2 m/s^2, the conformance "aggressive" move) saturates the mock's tilt
and lags; the calibrated mock (sitl_mocks.posctl_px4) lags on a feasible 10 m / 4 s leg too, as
PX4 SIH does, and the identified lead lowers the error there as well.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from pymavlink import mavutil

from mavtraj.lead import LagIdentifier, shifted_rms
from sitl_mocks import Px4Mock

M = mavutil.mavlink
POS_ONLY = 3576  # VX..AZ, YAW, YAW_RATE ignored (pymavlink POSITION_TARGET_TYPEMASK_*)
PVA = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
ALT_D_M = -5.0
DIST_M = 10.0


@pytest.fixture
def px4() -> Iterator[Px4Mock]:
    mock = Px4Mock(link="udpin:127.0.0.1:0", manual_clock=True).start()
    yield mock
    mock.stop()


def _quintic(t: float, dur_s: float) -> tuple[float, float, float]:
    s = min(max(t / dur_s, 0.0), 1.0)
    p = DIST_M * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v = DIST_M / dur_s * (30 * s**2 - 60 * s**3 + 30 * s**4)
    a = DIST_M / dur_s**2 * (60 * s - 180 * s**2 + 120 * s**3)
    return p, v, a


def _airborne(client, mock) -> None:  # type: ignore[no-untyped-def]
    client.heartbeat()
    client.pump(1.2)
    for _ in range(60):
        client.setpoint((0.0, 0.0, ALT_D_M), type_mask=POS_ONLY)
        client.pump(0.02)
    client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    for _ in range(300):
        client.setpoint((0.0, 0.0, ALT_D_M), type_mask=POS_ONLY)
        client.pump(0.02)
    assert mock.truth().mode == "OFFBOARD" and mock.truth().armed


def _leg(client, mock, x0: float, sign: float, dur_s: float, lead_s: float):  # type: ignore[no-untyped-def]
    """Fly x0 -> x0 + sign * 10 m north, setpoints fed lead_s ahead; returns the RMS against the
    un-led plan over move + 3 s hold [m] and the identifier fed with the first 3 s."""
    client.drain()
    client.received.clear()
    ident = LagIdentifier(window_s=3.0)
    t0 = mock.now()
    plan_t, plan_p = [], []
    for _ in range(round((dur_s + 3.0) * 50)):
        t = mock.now() - t0
        p, v, a = _quintic(t + lead_s, dur_s)
        sp = (x0 + sign * p, 0.0, ALT_D_M)
        client.setpoint(sp, (sign * v, 0.0, 0.0), (sign * a, 0.0, 0.0), type_mask=PVA)
        ident.add_command(t, sp)
        plan_t.append(t)
        plan_p.append((x0 + sign * _quintic(t, dur_s)[0], 0.0, ALT_D_M))
        for m in client.pump(0.02):
            if m.get_type() == "LOCAL_POSITION_NED":
                ident.add_measurement(m.time_boot_ms / 1000.0 - t0, (m.x, m.y, m.z))
    lp = [m for m in client.received if m.get_type() == "LOCAL_POSITION_NED"]
    mt = np.array([m.time_boot_ms / 1000.0 - t0 for m in lp])
    mp = np.array([(m.x, m.y, m.z) for m in lp])
    keep = mt >= 0.0
    rms = shifted_rms(mt[keep], mp[keep], np.array(plan_t), np.array(plan_p), 0.0)
    return rms, ident


def test_identified_lead_lowers_the_tracking_error_on_a_saturating_leg(  # type: ignore[no-untyped-def]
    px4, mav_client
) -> None:
    client = mav_client(px4)
    _airborne(client, px4)
    rms_unled, ident = _leg(client, px4, 0.0, +1.0, 2.5, 0.0)
    assert ident.full
    est = ident.estimate()
    assert est.identified, est.reason
    assert est.lead_s is not None and 0.03 < est.lead_s < 1.0
    rms_led, ident2 = _leg(client, px4, DIST_M, -1.0, 2.5, est.lead_s)  # the same leg back
    assert rms_led < 0.95 * rms_unled, (rms_unled, rms_led, est)
    # identified against the setpoints as sent, the lag is the mock's own, lead or not
    again = ident2.estimate()
    assert again.lead_s == pytest.approx(est.lead_s, abs=0.05)


def test_a_feasible_leg_lags_like_px4_sih_and_the_lead_helps(px4, mav_client) -> None:  # type: ignore[no-untyped-def]
    """The calibrated mock lags on a feasible 10 m / 4 s leg too, as PX4 SIH does (DESIGN.md:
    0.39-0.47 s on every trajectory tried; the conformance smooth move best fits 0.50 s)."""
    client = mav_client(px4)
    _airborne(client, px4)
    rms_unled, ident = _leg(client, px4, 0.0, +1.0, 4.0, 0.0)
    est = ident.estimate()
    assert est.identified and est.lead_s is not None, est.reason
    assert 0.03 < est.lead_s < 0.8, est
    rms_led, _ = _leg(client, px4, DIST_M, -1.0, 4.0, est.lead_s)
    assert rms_led < 0.95 * rms_unled, (rms_unled, rms_led, est)

"""Hypothesis: PARAM decoding round-trips, the combined limits are the tightest, arrival rules."""

from __future__ import annotations

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from mavtraj.arrival import ArrivalConfig, ArrivalDetector
from mavtraj.envelope import LIMIT_FIELDS, PlanningLimits, combine_limits
from mavtraj.link.params import ParamEncoding, decode_param_value

INT32 = 6  # MAV_PARAM_TYPE_INT32


@given(st.integers(-(2**31), 2**31 - 1))
def test_bytewise_int32_round_trips_through_the_wire_bytes(value: int) -> None:
    raw = struct.pack("<i", value)
    as_float = struct.unpack("<f", raw)[0]
    assert decode_param_value(as_float, INT32, ParamEncoding.BYTEWISE, raw) == value
    if not math.isnan(as_float):  # a float32 NaN may be quieted by a float64 round trip
        assert decode_param_value(as_float, INT32, ParamEncoding.BYTEWISE) == value


@given(st.integers(-(2**24), 2**24))
def test_c_cast_ints_round_trip(value: int) -> None:
    assert decode_param_value(float(value), INT32, ParamEncoding.C_CAST) == value


limit = st.one_of(st.none(), st.floats(0.01, 89.0, allow_nan=False))
layer = st.fixed_dictionaries({name: limit for name in LIMIT_FIELDS}).map(
    lambda d: PlanningLimits(**d)
)


@settings(max_examples=200)
@given(st.one_of(st.none(), layer), st.one_of(st.none(), layer))
def test_combined_limits_are_the_tightest_of_the_layers(
    profile: PlanningLimits | None, flags: PlanningLimits | None
) -> None:
    res = combine_limits(profile=profile, flags=flags)
    for name in LIMIT_FIELDS:
        given_values = [getattr(x, name) for x in (profile, flags) if x is not None]
        given_values = [v for v in given_values if v is not None]
        got = getattr(res.limits, name)
        if not given_values:
            assert got is None and res.sources[name] is None
            continue
        assert got == min(given_values)
        src = res.sources[name]
        assert src in ("profile", "flag")
        assert getattr(profile if src == "profile" else flags, name) == got


@settings(max_examples=200)
@given(
    planned=st.floats(0.0, 20.0),
    enter=st.floats(0.0, 40.0),
    settle=st.floats(0.0, 2.0),
)
def test_a_vehicle_that_enters_and_stays_arrives_with_its_settle_time(
    planned: float, enter: float, settle: float
) -> None:
    cfg = ArrivalConfig(settle_s=settle, timeout_s=10.0)
    det = ArrivalDetector((0.0, 0.0, 0.0), planned, config=cfg)
    dt = 0.02
    k = 0
    while not det.done:
        t = k * dt
        p = (0.0, 0.0, 0.0) if t >= enter else (2.0, 0.0, 0.0)
        det.update(t, p, (0.0, 0.0, 0.0))
        k += 1
    res = det.result()
    first_inside = math.ceil(enter / dt - 1e-9) * dt
    arrive_by = max(planned, first_inside + settle)
    if arrive_by <= planned + cfg.timeout_s - dt:
        assert res.state == "arrived"
        assert res.settle_time_s is not None
        assert abs(res.settle_time_s - max(0.0, first_inside - planned)) <= dt + 1e-9
        assert res.arrived_at_s is not None and res.arrived_at_s >= planned - 1e-12
        assert res.arrival_position_error_m == 0.0
    elif arrive_by > planned + cfg.timeout_s + dt:
        assert res.state == "not_arrived" and res.settle_time_s is None

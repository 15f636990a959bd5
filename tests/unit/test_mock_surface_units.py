"""Unit tests of the mock-surface building blocks: the navigator leg and the parameter store."""

from __future__ import annotations

import math
import struct

import pytest

from sitl_mocks.navigation import Leg, LegLimits
from sitl_mocks.params import ParamDef, ParamError, ParamStore


@pytest.mark.parametrize(
    ("goal", "speed", "up", "down"),
    [((30.0, 0.0, 0.0), 5.0, 3.0, 1.5), ((3.0, 4.0, -12.0), 10.0, 2.5, 1.5),
     ((0.0, 0.0, 9.0), 5.0, 3.0, 1.5), ((0.5, 0.0, 0.0), 5.0, 3.0, 1.5)],
)  # fmt: skip
def test_leg_respects_its_limits_and_ends_at_the_goal(goal, speed, up, down) -> None:
    lim = LegLimits(speed, 2.5, up, down, 1.0)
    leg = Leg((0.0, 0.0, 0.0), goal)
    dt = 0.01
    prev_v = 0.0
    for _ in range(10_000):
        t = leg.step(dt, lim)
        v = t.velocity_ned_m_s
        assert math.hypot(v[0], v[1]) <= speed + 1e-9
        assert -up - 1e-9 <= v[2] <= down + 1e-9
        along = math.sqrt(sum(c * c for c in v))
        a_lim = min(2.5 / max(math.hypot(*leg.unit[:2]), 1e-9), 1.0 / max(abs(leg.unit[2]), 1e-9))
        if not leg.done:  # the last step stops from at most 2 a dt
            assert abs(along - prev_v) / dt <= a_lim * (1 + 1e-6)
        else:
            assert prev_v <= 2 * a_lim * dt + 1e-9
        prev_v = along
        if leg.done:
            break
    assert leg.done
    assert t.position_ned_m == pytest.approx(goal, abs=1e-9)
    assert t.velocity_ned_m_s == (0.0, 0.0, 0.0)


def test_zero_length_leg_is_done_at_once() -> None:
    leg = Leg((1.0, 2.0, 3.0), (1.0, 2.0, 3.0))
    t = leg.step(0.01, LegLimits(5.0, 2.0, 1.0, 1.0))
    assert leg.done and t.position_ned_m == (1.0, 2.0, 3.0)


def test_store_types_hooks_and_errors() -> None:
    store = ParamStore([ParamDef("A_INT8", "INT8", 3.0), ParamDef("B_REAL", "REAL32", 0.1),
                        ParamDef("C_U8", "UINT8", 0.0)])  # fmt: skip
    calls = []
    store.on_change(lambda n, v: calls.append((n, v)))
    assert store.set("A_INT8", 7.4) == 7.0
    assert store.set("B_REAL", 0.3) == struct.unpack("<f", struct.pack("<f", 0.3))[0]
    store.set("B_REAL", 0.3)  # unchanged: no second call
    assert [c[0] for c in calls] == ["A_INT8", "B_REAL"]
    with pytest.raises(ParamError, match=r"C_U8 \(UINT8\) must be in \[0, 255\]"):
        store.set("C_U8", -1)
    with pytest.raises(ParamError, match="unknown parameter 'Z'"):
        store.set("Z", 1.0)
    assert store.names() == ["A_INT8", "B_REAL", "C_U8"] and store.index("C_U8") == 2
    assert store.name_at(3) is None and store.default("A_INT8") == 3.0

"""PARAM protocol client: decoding (PX4 bytewise, ArduPilot C cast), pipelining, missing names.

Pure parts on injected time; the blocking client against a scripted autopilot (no sockets).
The same client against the mocks over loopback is in tests/integration/test_params_mocks.py.
"""

from __future__ import annotations

import math
import os
import struct
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as M

from mavtraj.errors import InvalidInputError
from mavtraj.link.params import (
    ParamClient,
    ParamEncoding,
    PipelinedRead,
    _raw_value_bytes,
    decode_param_value,
)


def _bytewise(i: int) -> float:
    return float(struct.unpack("<f", struct.pack("<i", i))[0])


# ---------------------------------------------------------------- decoding
@pytest.mark.parametrize("value", [0, 1, 7, -1, 255, 2**31 - 1, -(2**31), 3_000])
def test_px4_bytewise_int32_round_trips(value: int) -> None:
    raw = struct.pack("<i", value)
    got = decode_param_value(_bytewise(value), M.MAV_PARAM_TYPE_INT32, ParamEncoding.BYTEWISE, raw)
    assert got == value and isinstance(got, int)


def test_bytewise_without_raw_bytes_uses_the_float_bits() -> None:
    # 7 packed bytewise is a denormal float (9.8e-45): a C cast would read 0
    raw_float = _bytewise(7)
    assert raw_float < 1e-40
    assert decode_param_value(raw_float, M.MAV_PARAM_TYPE_INT32, ParamEncoding.BYTEWISE) == 7
    assert decode_param_value(raw_float, M.MAV_PARAM_TYPE_REAL32, ParamEncoding.BYTEWISE) == (
        raw_float
    )


@pytest.mark.parametrize(
    ("ptype", "raw", "want"),
    [
        (M.MAV_PARAM_TYPE_UINT8, b"\xfe\x00\x00\x00", 254),
        (M.MAV_PARAM_TYPE_INT8, b"\xfe\x00\x00\x00", -2),
        (M.MAV_PARAM_TYPE_UINT16, b"\x34\x12\x00\x00", 0x1234),
        (M.MAV_PARAM_TYPE_INT16, b"\xff\xff\x00\x00", -1),
        (M.MAV_PARAM_TYPE_UINT32, b"\xff\xff\xff\xff", 2**32 - 1),
    ],
)
def test_bytewise_small_and_unsigned_types(ptype: int, raw: bytes, want: int) -> None:
    value = struct.unpack("<f", raw)[0]
    assert decode_param_value(value, ptype, ParamEncoding.BYTEWISE, raw) == want


def test_signalling_nan_pattern_survives_through_the_wire_bytes() -> None:
    # int32 0x7F800001 is a signalling NaN as float32; the frame's bytes keep it exact
    value = 0x7F800001
    msg = M.MAVLink_param_value_message(b"BIG", 0.0, M.MAV_PARAM_TYPE_INT32, 1, 0)
    mav = M.MAVLink(None, 1, 1)
    buf = bytearray(msg.pack(mav))
    buf[10:14] = struct.pack("<i", value)  # patch the value bytes, recompute the CRC
    decoded = _decode_patched(buf)
    assert _raw_value_bytes(decoded) == struct.pack("<i", value)
    got = decode_param_value(
        decoded.param_value,
        M.MAV_PARAM_TYPE_INT32,
        ParamEncoding.BYTEWISE,
        _raw_value_bytes(decoded),
    )
    assert got == value


def _decode_patched(buf: bytearray) -> Any:
    from pymavlink.generator.mavcrc import x25crc

    n = buf[1]
    crc = x25crc(bytes(buf[1 : 10 + n]))
    crc.accumulate(struct.pack("B", M.MAVLink_param_value_message.crc_extra))
    buf[10 + n : 12 + n] = struct.pack("<H", crc.crc)
    return M.MAVLink(None, 2, 2).decode(buf)


def test_ardupilot_c_cast_integers_and_floats() -> None:
    assert decode_param_value(3000.0, M.MAV_PARAM_TYPE_INT16, ParamEncoding.C_CAST) == 3000
    assert decode_param_value(-5.0, M.MAV_PARAM_TYPE_INT8, ParamEncoding.C_CAST) == -5
    assert decode_param_value(2.5, M.MAV_PARAM_TYPE_REAL32, ParamEncoding.C_CAST) == 2.5
    with pytest.raises(InvalidInputError, match=r"sent as 2\.5"):
        decode_param_value(2.5, M.MAV_PARAM_TYPE_INT32, ParamEncoding.C_CAST)
    with pytest.raises(InvalidInputError, match="sent as nan"):
        decode_param_value(math.nan, M.MAV_PARAM_TYPE_INT32, ParamEncoding.C_CAST)
    with pytest.raises(InvalidInputError, match="param_type 8 cannot be carried"):
        decode_param_value(1.0, M.MAV_PARAM_TYPE_INT64, ParamEncoding.C_CAST)


def test_encoding_from_capabilities_uses_pymavlink_bits() -> None:
    bw = M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    cc = M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert ParamEncoding.from_capabilities(bw, ParamEncoding.C_CAST) is ParamEncoding.BYTEWISE
    assert ParamEncoding.from_capabilities(cc, ParamEncoding.BYTEWISE) is ParamEncoding.C_CAST
    # the recorded PX4 SIH advertises bytewise; the recorded ArduCopter neither (conformance)
    assert ParamEncoding.from_capabilities(59647, ParamEncoding.C_CAST) is ParamEncoding.BYTEWISE
    assert ParamEncoding.from_capabilities(64495, ParamEncoding.C_CAST) is ParamEncoding.C_CAST


# ---------------------------------------------------------------- pipelining, injected time
def test_pipeline_window_retries_and_gives_up() -> None:
    plan = PipelinedRead(["A", "B", "C", "D"], window=2, per_try_s=1.0, tries=2)
    assert plan.due(0.0) == ["A", "B"]  # window of 2
    assert plan.due(0.5) == []
    assert plan.deliver("A")
    assert plan.due(0.5) == ["C"]  # a slot freed
    assert plan.due(1.0) == ["B"]  # B's first try timed out: second try
    assert plan.due(1.5) == ["C"]
    assert plan.next_deadline() == 2.0
    assert plan.due(2.0) == ["D"]  # B out of tries: given up, and D takes its slot
    assert "B" in plan.given_up
    assert plan.is_outstanding("D") and not plan.is_outstanding("B")
    plan.deliver("C")
    plan.refuse("D")
    assert plan.done()
    assert plan.missing() == ("B", "D")
    assert plan.sent == 6


def test_pipeline_gives_up_every_name_within_the_worst_case_bound() -> None:
    names = [f"P{i}" for i in range(25)]
    plan = PipelinedRead(names, window=10, per_try_s=0.5, tries=3)
    t = 0.0
    while not plan.done():
        plan.due(t)
        nxt = plan.next_deadline()
        t = nxt if nxt is not None else t
        assert t <= math.ceil(25 / 10) * 3 * 0.5 + 1e-9
    assert plan.missing() == tuple(names)
    assert plan.sent == 75


def test_pipeline_late_answer_and_duplicates() -> None:
    plan = PipelinedRead(["A", "A", "B"], per_try_s=1.0, tries=1)
    assert plan.names == ("A", "B")
    plan.due(0.0)
    plan.due(1.0)  # both given up
    assert plan.done()
    assert plan.deliver("A")  # a late answer still counts
    assert not plan.deliver("A")
    assert not plan.deliver("Z")  # not asked for
    assert plan.missing() == ("B",)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"window": 0}, "window must be an integer >= 1, got 0"),
        ({"tries": 0}, "tries must be an integer >= 1, got 0"),
        ({"per_try_s": math.nan}, "per_try_s must be a finite number > 0 s, got nan"),
        ({"per_try_s": -1.0}, "per_try_s must be a finite number > 0 s, got -1.0"),
    ],
)
def test_pipeline_bad_settings(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        PipelinedRead(["A"], **kw)


@pytest.mark.parametrize("name", ["", "X" * 17, "MPC\x00X", "ÄNGLE"])
def test_bad_names(name: str) -> None:
    with pytest.raises(InvalidInputError, match="parameter name"):
        PipelinedRead([name])


# ---------------------------------------------------------------- the blocking client
class _ScriptedAutopilot:
    """Answers PARAM_REQUEST_READ synchronously with real pymavlink PARAM_VALUE messages."""

    def __init__(self, table: dict[str, tuple[float, int]], encoding: ParamEncoding) -> None:
        self.table = table
        self.requests: list[str] = []
        self.drop_first: set[str] = set()
        self.error_for: set[str] = set()
        self.client = ParamClient(self.request, encoding, component_id=1)
        self.mav = M.MAVLink(None, 1, 1)

    def _frame(self, msg: Any) -> Any:
        return M.MAVLink(None, 2, 2).decode(bytearray(msg.pack(self.mav)))

    def request(self, name: str) -> None:
        self.requests.append(name)
        if name in self.drop_first:
            self.drop_first.discard(name)
            return
        if name in self.error_for:
            self.client.handle(
                self._frame(
                    M.MAVLink_param_error_message(
                        245, 191, name.encode(), -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST
                    )
                )
            )
            return
        if name not in self.table:
            return  # both autopilots stay silent for an unknown name
        value, ptype = self.table[name]
        self.client.handle(
            self._frame(
                M.MAVLink_param_value_message(name.encode(), value, ptype, len(self.table), 65535)
            )
        )


def test_client_reads_pipelined_and_reports_missing() -> None:
    ap = _ScriptedAutopilot(
        {
            "MPC_XY_VEL_MAX": (12.0, M.MAV_PARAM_TYPE_REAL32),
            "COM_OBL_RC_ACT": (_bytewise(3), M.MAV_PARAM_TYPE_INT32),
        },
        ParamEncoding.BYTEWISE,
    )
    ap.drop_first.add("MPC_XY_VEL_MAX")  # lost once: retried
    res = ap.client.read(
        ["MPC_XY_VEL_MAX", "COM_OBL_RC_ACT", "NO_SUCH_PARAM"], per_try_s=0.02, tries=3
    )
    assert res.values == {"MPC_XY_VEL_MAX": 12.0, "COM_OBL_RC_ACT": 3}
    assert isinstance(res.values["COM_OBL_RC_ACT"], int)
    assert res.missing == ("NO_SUCH_PARAM",)
    assert ap.requests.count("NO_SUCH_PARAM") == 3
    assert ap.requests.count("MPC_XY_VEL_MAX") == 2
    assert ap.requests.count("COM_OBL_RC_ACT") == 1
    assert res.requests_sent == 6
    assert ap.client.cached("COM_OBL_RC_ACT") == 3


def test_client_param_error_ends_a_name_at_once() -> None:
    ap = _ScriptedAutopilot({}, ParamEncoding.BYTEWISE)
    ap.error_for.add("GONE")
    res = ap.client.read(["GONE"], per_try_s=10.0, tries=3)  # would take 30 s without it
    assert res.missing == ("GONE",)
    assert ap.requests == ["GONE"]


def test_client_ignores_other_components_and_reports_undecodable() -> None:
    ap = _ScriptedAutopilot({"ANGLE_MAX": (2.5, M.MAV_PARAM_TYPE_INT16)}, ParamEncoding.C_CAST)
    other = M.MAVLink(None, 1, 154)  # a gimbal answering with the same name
    ap.client.handle(
        M.MAVLink(None, 2, 2).decode(
            bytearray(
                M.MAVLink_param_value_message(b"X1", 1.0, M.MAV_PARAM_TYPE_REAL32, 1, 0).pack(other)
            )
        )
    )
    assert ap.client.cached("X1") is None
    res = ap.client.read(["ANGLE_MAX"], per_try_s=0.02, tries=1)
    assert res.values == {}
    assert res.missing == ()
    assert "sent as 2.5" in res.undecodable["ANGLE_MAX"]


def test_client_overall_timeout_bounds_the_read() -> None:
    ap = _ScriptedAutopilot({}, ParamEncoding.C_CAST)
    res = ap.client.read(["A", "B"], per_try_s=0.05, tries=1000, timeout_s=0.2)
    assert res.missing == ("A", "B")
    assert res.requests_sent < 2000  # stopped by timeout_s, not by running out of tries
    with pytest.raises(InvalidInputError, match="timeout_s must be"):
        ap.client.read(["A"], timeout_s=math.inf)

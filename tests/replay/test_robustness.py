"""Corrupt input gives a partial result with warnings or a clear error, never a traceback.

Hypothesis truncates the shared logs at random offsets and flips random bytes; the replay must
either return a strict-JSON result or raise :class:`~mavtraj.replay.LogFormatError` (a
MavtrajError the CLI prints as one line), for every format.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavtraj.cli import main
from mavtraj.errors import MavtrajError
from mavtraj.replay import LogFormatError, replay_file
from tests.replay.conftest import shared_log

PREFIX = 300_000  # bytes of each log the properties work on (keeps each example fast)
CSV_TEXT = (
    "# mavtraj replay csv\n"
    "t_s,n_m,e_m,d_m,vn_m_s,ve_m_s,vd_m_s,mode,armed,sp_n_m,sp_e_m,sp_d_m\n"
    + "".join(
        f"{0.1 * k:.1f},{0.05 * k:.3f},0,-2,0.5,0,0,GUIDED,1,{0.05 * k + 0.1:.3f},0,-2\n"
        for k in range(300)
    )
)
BASES: dict[str, bytes] = {}


def _base(kind: str) -> bytes:
    if kind not in BASES:
        if kind == "csv":
            BASES[kind] = CSV_TEXT.encode()
        else:
            name = {"tlog": "dronekit_tlog", "ulog": "pyulog_sample_ulg", "bin": "arducopter_bin"}
            with open(shared_log(name[kind]), "rb") as f:
                BASES[kind] = f.read(PREFIX)
    return BASES[kind]


def _check(path: Path) -> dict[str, Any] | None:
    try:
        res = replay_file(path)
    except LogFormatError as exc:
        assert str(exc)  # a message, naming the file
        assert str(path) in str(exc)
        return None
    text = json.dumps({k: v for k, v in res.items() if not k.startswith("_")}, allow_nan=False)
    assert json.loads(text)["format"] in ("tlog", "ulog", "dataflash", "csv")
    assert isinstance(res["warnings"], list)
    return res


SUFFIX = {"tlog": ".tlog", "ulog": ".ulg", "bin": ".BIN", "csv": ".csv"}
KINDS = sorted(SUFFIX)
_SETTINGS = settings(
    max_examples=20,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@pytest.mark.parametrize("kind", KINDS)
@_SETTINGS
@given(frac=st.floats(0.0, 1.0))
def test_truncated_anywhere(kind: str, frac: float, tmp_path: Path) -> None:
    data = _base(kind)
    full = _check(_write(tmp_path, kind, data))
    assert full is not None
    cut = int(len(data) * frac)
    res = _check(_write(tmp_path, kind, data[:cut]))
    if res is not None:
        assert res["state_samples"] <= full["state_samples"]


@pytest.mark.parametrize("kind", KINDS)
@_SETTINGS
@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), min_size=1, max_size=8))
def test_flipped_bytes(kind: str, flips: list[tuple[float, int]], tmp_path: Path) -> None:
    data = bytearray(_base(kind))
    for where, mask in flips:
        i = min(len(data) - 1, int(where * len(data)))
        data[i] ^= mask
    _check(_write(tmp_path, kind, bytes(data)))


def _write(tmp_path: Path, kind: str, data: bytes) -> Path:
    p = tmp_path / f"log{SUFFIX[kind]}"
    p.write_bytes(data)
    return p


def test_tlog_cut_inside_a_frame_is_reported(tmp_path: Path) -> None:
    data = _base("tlog")
    # walk the records to a boundary near the middle, then cut 5 bytes into the next frame
    off = 0
    while off < len(data) // 2:
        plen = data[off + 9]
        off += 16 + plen if data[off + 8] == 0xFE else 20 + plen
    res = _check(_write(tmp_path, "tlog", data[: off + 5]))
    assert res is not None
    assert any("cut off" in w for w in res["warnings"])


def test_tlog_junk_in_the_middle_is_skipped_and_counted(tmp_path: Path) -> None:
    data = _base("tlog")
    mid = len(data) // 2
    res = _check(_write(tmp_path, "tlog", data[:mid] + b"\x00" * 1000 + data[mid:]))
    full = _check(_write(tmp_path, "tlog", data))
    assert res is not None and full is not None
    assert any("skipped" in w for w in res["warnings"])
    assert full["state_samples"] - 2 <= res["state_samples"] <= full["state_samples"]


def test_out_of_order_samples_are_dropped_with_a_warning(tmp_path: Path) -> None:
    lines = CSV_TEXT.splitlines()
    body = lines[2:]
    body[100], body[101] = body[101], body[100]  # one pair swapped in time
    p = tmp_path / "ooo.csv"
    p.write_text("\n".join(lines[:2] + body) + "\n")
    res = _check(p)
    assert res is not None
    assert res["state_samples"] == 299
    assert any("out of time order" in w for w in res["warnings"])


def test_time_jump_is_reported(tmp_path: Path) -> None:
    lines = CSV_TEXT.splitlines()
    body = lines[2:]
    shifted = []
    for k, row in enumerate(body):
        cols = row.split(",")
        if k >= 150:
            cols[0] = f"{float(cols[0]) + 30:.1f}"
        shifted.append(",".join(cols))
    p = tmp_path / "jump.csv"
    p.write_text("\n".join(lines[:2] + shifted) + "\n")
    res = _check(p)
    assert res is not None
    assert any("gap of 30.1 s" in w for w in res["warnings"])


@pytest.mark.parametrize(
    ("name", "data", "needle"),
    [
        ("empty.tlog", b"", "empty file"),
        ("image.ulg", b"\x89PNG\r\n\x1a\n" + bytes(200), "PNG image"),
        ("noise.bin", bytes(range(256)) * 4, "first bytes 00 01 02"),
        ("notes.csv", b"hello,world\n1,2\n", "unknown log format"),
    ],
)
def test_not_a_log_is_a_clear_error(tmp_path: Path, name: str, data: bytes, needle: str) -> None:
    p = tmp_path / name
    p.write_bytes(data)
    with pytest.raises(LogFormatError, match=needle):
        replay_file(p)


def test_ulog_header_only_is_partial_with_warning(tmp_path: Path) -> None:
    data = _base("ulog")
    res = _check(_write(tmp_path, "ulog", data[:16]))
    assert res is not None
    assert res["state_samples"] == 0
    assert any("no usable state samples" in w for w in res["warnings"])


def test_csv_bad_rows_are_named(tmp_path: Path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(CSV_TEXT + "30.0,nan,0,-2,0,0,0,GUIDED,1,,,\n30.1,abc,0,0,0,0,0,GUIDED,1,,,\n")
    res = _check(p)
    assert res is not None
    assert any("line 303" in w and "n_m" in w for w in res["warnings"])


def test_csv_missing_columns_is_an_error(tmp_path: Path) -> None:
    p = tmp_path / "short.csv"
    p.write_text("t_s,n_m\n0,0\n")
    with pytest.raises(MavtrajError, match="vn_m_s"):
        replay_file(p)


@pytest.mark.parametrize("kind", KINDS)
def test_cli_prints_no_traceback_on_corrupt_input(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = bytearray(_base(kind))
    for i in range(7, len(data), 997):
        data[i] ^= 0x5A
    p = _write(tmp_path, kind, bytes(data[: len(data) // 3]))
    rc = main(["replay", str(p), "--json", "--no-progress"])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    if rc == 0:
        json.loads(out)
    else:
        assert rc == 2 and err.startswith("mavtraj replay: ")


def test_directory_is_not_a_log(tmp_path: Path) -> None:
    with pytest.raises(LogFormatError, match="directory"):
        replay_file(tmp_path)


def test_struct_helpers_agree_with_the_framing() -> None:
    # the tlog record header layout the robustness tests rely on: 8-byte BE stamp, then magic
    data = _base("tlog")
    (stamp,) = struct.unpack_from(">Q", data, 0)
    assert data[8] in (0xFE, 0xFD) and stamp > 10**15

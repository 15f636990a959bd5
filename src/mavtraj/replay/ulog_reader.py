"""PX4 ULog: the definitions section through pyulog, the data section streamed in chunks.

pyulog parses each format definition (``ULog.MessageFormat``) and gives each subscription's
numpy dtype (``ULog._MessageAddLogged``, which flattens nested types). pyulog's full parse keeps
every selected topic in memory, so the file is walked here, 1 MiB at a time, and each chunk's
samples are decoded with numpy and emitted in time order (memory flat in log length).

Topics (PX4-Autopilot msg/*.msg): ``vehicle_local_position`` (x, y, z, vx, vy, vz [m, m/s, NED],
``heading`` (``yaw`` before v1.10), ``xy_valid``/``z_valid``), ``vehicle_attitude`` (``q``,
body FRD to NED), ``vehicle_status`` (``nav_state``, ``arming_state`` 2 = armed),
``vehicle_land_detected`` (``landed``), and setpoints from ``trajectory_setpoint`` (position,
velocity, acceleration; NaN = not set), else ``vehicle_local_position_setpoint``.
Time: ULog timestamps, the PX4 boot clock [us] -> s.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pyulog import ULog

from mavtraj.link.base import LandedState
from mavtraj.replay.detect import ULOG_MAGIC, first_bytes_text
from mavtraj.replay.modes import is_guided, px4_nav_state_name
from mavtraj.replay.types import LogFormatError, Setpoint, StateSample, Warnings

__all__ = ["UlogReader"]

log = logging.getLogger(__name__)

_CHUNK = 1 << 20
_HDR = struct.Struct("<HB")
_TOPICS = (
    "vehicle_local_position",
    "vehicle_attitude",
    "vehicle_status",
    "vehicle_land_detected",
    "trajectory_setpoint",
    "vehicle_local_position_setpoint",
    "vehicle_command",
)
# vehicle_command ids that change the mode (MAVLink MAV_CMD_*): DO_SET_MODE, NAV_LAND,
# NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, MISSION_START, DO_REPOSITION
_MODE_COMMANDS = (176, 21, 20, 22, 300, 192)
COMMANDED_WINDOW_S = 3.0
_A, _D, _L, _C, _F, _I, _O = (ord(c) for c in "ADLCFIO")
_KNOWN_TYPES = {ord(c) for c in "FDIMPQARSOLCB"}


def _col(a: NDArray[Any], *names: str) -> NDArray[np.float64] | None:
    for n in names:
        if a.dtype.names is not None and n in a.dtype.names:
            return a[n].astype(np.float64)
    return None


def _vec(a: NDArray[Any], *groups: tuple[str, str, str]) -> NDArray[np.float64] | None:
    for g in groups:
        cols = [_col(a, n) for n in g]
        if all(c is not None for c in cols):
            return np.stack(cols, axis=-1)  # type: ignore[arg-type]
    return None


class UlogReader:
    format = "ulog"
    time_base = "PX4 boot clock (ULog timestamps), s"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.warnings = Warnings()
        self.bytes_total = self.path.stat().st_size
        self._done = 0
        self.setpoint_source: str | None = None
        self.info: dict[str, Any] = {}

    @property
    def bytes_done(self) -> int:
        return self._done

    def _definitions(self) -> tuple[dict[str, Any], int]:
        """The message formats ('F') of the definitions section, and where the data starts.

        The header and section are walked here (pyulog's own definitions parser can loop
        forever on some corruptions and leaves its file open when it raises); each format is
        parsed by pyulog's ``ULog.MessageFormat``.
        """
        formats: dict[str, Any] = {}
        with open(self.path, "rb") as f:
            head = f.read(16)
            if len(head) < 16 or not head.startswith(ULOG_MAGIC):
                raise LogFormatError(
                    f"{self.path}: ULog header unreadable ({len(head)} bytes; first bytes "
                    f"{first_bytes_text(head)})"
                )
            off = 16
            while True:
                h = f.read(3)
                if len(h) < 3:
                    break
                size, typ = _HDR.unpack(h)
                if typ in (_A, _L, _C) or typ not in _KNOWN_TYPES:
                    break  # the data section starts (or corruption: the data loop resyncs)
                data = f.read(size)
                if len(data) < size:
                    break
                if typ == _F:
                    try:
                        fmt = ULog.MessageFormat(data, None)
                    except Exception:  # garbage in a format message
                        self.warnings.add("ulog-bad-format", "unreadable format definitions")
                    else:
                        formats[fmt.name] = fmt
                elif typ == _I:
                    self._info(data)
                off += 3 + size
        if not formats:
            self.warnings.add("ulog-no-formats", "the ULog has no message formats")
        return formats, off

    def _info(self, data: bytes) -> None:
        # 'I': uint8 key length, "type name" key, value (ULog file format, "Information Message")
        try:
            klen = data[0]
            typ, _, key = data[1 : 1 + klen].decode("ascii").partition(" ")
            if key in ("sys_name", "ver_sw") and typ.startswith("char["):
                self.info[key] = data[1 + klen :].decode("ascii", "replace")
        except (IndexError, UnicodeDecodeError):
            pass

    def events(self) -> Iterator[StateSample | Setpoint]:
        formats, data_off = self._definitions()
        subs: dict[int, Any] = {}  # msg_id -> pyulog _MessageAddLogged
        names: dict[int, str] = {}
        ignored: set[int] = set()
        want: dict[int, tuple[bytearray, int]] = {}  # msg_id -> (its topic's buffer, size)
        bufs: dict[str, bytearray] = {t: bytearray() for t in _TOPICS}
        carry: dict[str, Any] = {
            "status_t": -1.0,
            "nav": -1,
            "armed": None,
            "landed": None,
            "q": None,
            "last_t": -math.inf,
            "cmd_t": None,  # the latest external mode command [s]
            "commanded": None,
        }
        dropouts = 0
        corrupt = 0
        with open(self.path, "rb") as f:
            f.seek(data_off)
            pending = b""
            pos = data_off
            while True:
                more = f.read(_CHUNK)
                buf = pending + more
                n = len(buf)
                off = 0
                while off + 3 <= n:
                    size = buf[off] | buf[off + 1] << 8
                    typ = buf[off + 2]
                    end = off + 3 + size
                    if typ == _D and size >= 2 and end <= n:  # the hot path
                        mid = buf[off + 3] | buf[off + 4] << 8
                        w = want.get(mid)
                        if w is not None:
                            if size - 2 >= w[1]:
                                tgt = w[0]
                                tgt += buf[off + 5 : off + 5 + w[1]]
                            else:
                                corrupt += 1
                        elif mid not in ignored:
                            corrupt += 1
                        off = end
                        continue
                    if typ not in _KNOWN_TYPES or size == 0:
                        corrupt += 1
                        # resynchronise: the next sync marker, or one byte on
                        k = buf.find(ULog.SYNC_BYTES, off + 1)
                        off = k if k >= 0 else off + 1
                        continue
                    if end > n:
                        break
                    if typ == _D:
                        pass  # a data message shorter than its id: skipped
                    elif typ == _A:
                        try:
                            sub = ULog._MessageAddLogged(buf[off + 3 : end], None, formats)
                        except Exception:  # unknown format name or garbage
                            corrupt += 1
                        else:
                            if sub.message_name in _TOPICS and sub.multi_id == 0:
                                subs[sub.msg_id] = sub
                                names[sub.msg_id] = sub.message_name
                                want[sub.msg_id] = (bufs[sub.message_name], sub.dtype.itemsize)
                            else:
                                ignored.add(sub.msg_id)
                    elif typ == _O:
                        dropouts += 1
                    off = end
                pending = buf[off:]
                pos += len(more)
                self._done = min(pos, self.bytes_total)
                if self.setpoint_source is None and names:
                    have = set(names.values())
                    self.setpoint_source = (
                        "trajectory_setpoint"
                        if "trajectory_setpoint" in have
                        else "vehicle_local_position_setpoint"
                        if "vehicle_local_position_setpoint" in have
                        else ""
                    )
                yield from self._emit(bufs, subs, names, carry)
                if not more:
                    break
        if pending:
            self.warnings.add(
                "ulog-truncated",
                f"the last {len(pending)} bytes are not a whole ULog message (truncated log?)",
            )
        if corrupt:
            self.warnings.add(
                "ulog-corrupt", f"{corrupt} corrupt or unknown ULog messages were skipped"
            )
        if dropouts:
            self.warnings.add("ulog-dropouts", f"the logger recorded {dropouts} dropouts")
        if "vehicle_local_position" not in names.values():
            self.warnings.add(
                "ulog-no-position", "the log has no vehicle_local_position: no state timeline"
            )
        if "vehicle_status" not in names.values():
            self.warnings.add("ulog-no-status", "no vehicle_status: modes and arming unknown")

    def _emit(
        self,
        bufs: dict[str, bytearray],
        subs: dict[int, Any],
        names: dict[int, str],
        carry: dict[str, Any],
    ) -> Iterator[StateSample | Setpoint]:
        dtypes = {names[m]: subs[m].dtype for m in subs}
        arr: dict[str, NDArray[Any]] = {}
        for topic, b in bufs.items():
            if b and topic in dtypes:
                dt = dtypes[topic]
                k = len(b) // dt.itemsize
                arr[topic] = np.frombuffer(bytes(b[: k * dt.itemsize]), dtype=dt)
                del b[:]
        # status-like topics: (time, value) steps applied in time order
        st = arr.get("vehicle_status")
        st_t = st["timestamp"].astype(np.float64) * 1e-6 if st is not None else np.empty(0)
        ld = arr.get("vehicle_land_detected")
        ld_t = ld["timestamp"].astype(np.float64) * 1e-6 if ld is not None else np.empty(0)
        att = arr.get("vehicle_attitude")
        att_t = att["timestamp"].astype(np.float64) * 1e-6 if att is not None else np.empty(0)
        att_q = _vec4(att) if att is not None else None
        eul = _euler(att_q) if att_q is not None else None

        # external mode-changing commands (a GCS or companion: vehicle_command.from_external)
        vc = arr.get("vehicle_command")
        cmd_t = np.empty(0)
        if vc is not None and vc.dtype.names is not None and "from_external" in vc.dtype.names:
            sel = np.isin(vc["command"], _MODE_COMMANDS) & (vc["from_external"] != 0)
            cmd_t = vc["timestamp"][sel].astype(np.float64) * 1e-6

        def apply_status(i: int) -> None:
            assert st is not None
            row = st[i]
            nav = int(row["nav_state"])
            if nav != carry["nav"] and carry["nav"] >= 0:
                t_chg = float(st_t[i])
                j = int(np.searchsorted(cmd_t, t_chg, side="right")) - 1
                last = float(cmd_t[j]) if j >= 0 else carry["cmd_t"]
                carry["commanded"] = (
                    None
                    if vc is None and carry["cmd_t"] is None
                    else last is not None and t_chg - last <= COMMANDED_WINDOW_S
                )
            carry["nav"] = nav
            carry["armed"] = int(row["arming_state"]) == 2

        events: list[tuple[float, int, StateSample | Setpoint]] = []
        lp = arr.get("vehicle_local_position")
        if lp is not None:
            t = lp["timestamp"].astype(np.float64) * 1e-6
            p = _vec(lp, ("x", "y", "z"))
            v = _vec(lp, ("vx", "vy", "vz"))
            hdg = _col(lp, "heading", "yaw")
            valid = np.ones(len(t), dtype=bool)
            for flag in ("xy_valid", "z_valid"):
                c = _col(lp, flag)
                if c is not None:
                    valid &= c != 0
            if not np.all(valid):
                self.warnings.add(
                    "ulog-invalid-pos",
                    "vehicle_local_position samples flagged invalid (xy_valid/z_valid) skipped",
                )
            ist = np.searchsorted(st_t, t, side="right") - 1
            ild = np.searchsorted(ld_t, t, side="right") - 1
            iat = np.searchsorted(att_t, t, side="right") - 1
            assert p is not None and v is not None
            for k in range(len(t)):
                if not valid[k]:
                    continue
                if ist[k] >= 0:
                    assert st is not None
                    apply_status(int(ist[k]))
                if ild[k] >= 0:
                    assert ld is not None
                    carry["landed"] = (
                        LandedState.ON_GROUND.value
                        if ld[ild[k]]["landed"]
                        else LandedState.IN_AIR.value
                    )
                roll = pitch = None
                yaw = None if hdg is None or not math.isfinite(hdg[k]) else float(hdg[k])
                if iat[k] >= 0 and eul is not None:
                    carry["q"] = eul[iat[k]]
                q = carry["q"]
                if q is not None:
                    roll, pitch, yq = float(q[0]), float(q[1]), float(q[2])
                    if yaw is None:
                        yaw = yq
                mode = px4_nav_state_name(carry["nav"]) if carry["nav"] >= 0 else "UNKNOWN"
                events.append(
                    (
                        float(t[k]),
                        1,
                        StateSample(
                            float(t[k]),
                            (float(p[k, 0]), float(p[k, 1]), float(p[k, 2])),
                            (float(v[k, 0]), float(v[k, 1]), float(v[k, 2])),
                            yaw,
                            roll,
                            pitch,
                            mode,
                            is_guided(mode),
                            carry["armed"],
                            carry["landed"],
                            None,
                            float(t[k]),
                            None,
                            carry["commanded"],
                        ),
                    )
                )
        # the status after this chunk's last sample carries into the next chunk
        if st is not None and len(st):
            apply_status(len(st) - 1)
        if len(cmd_t):
            carry["cmd_t"] = float(cmd_t[-1])
        if ld is not None and len(ld):
            carry["landed"] = (
                LandedState.ON_GROUND.value if ld[-1]["landed"] else LandedState.IN_AIR.value
            )
        if eul is not None and len(eul):
            carry["q"] = eul[-1]
        src = self.setpoint_source
        sp = arr.get(src) if src else None
        if sp is not None:
            t = sp["timestamp"].astype(np.float64) * 1e-6
            pp = _vec(sp, ("position[0]", "position[1]", "position[2]"), ("x", "y", "z"))
            vv = _vec(sp, ("velocity[0]", "velocity[1]", "velocity[2]"), ("vx", "vy", "vz"))
            aa = _vec(
                sp,
                ("acceleration[0]", "acceleration[1]", "acceleration[2]"),
                ("acc_x", "acc_y", "acc_z"),
            )
            assert src is not None
            for k in range(len(t)):
                events.append(
                    (
                        float(t[k]),
                        0,
                        Setpoint(float(t[k]), _opt3(pp, k), _opt3(vv, k), _opt3(aa, k), src),
                    )
                )
        events.sort(key=lambda e: (e[0], e[1]))
        for _, _, ev in events:
            yield ev


def _vec4(a: NDArray[Any]) -> NDArray[np.float64] | None:
    cols = [_col(a, f"q[{i}]") for i in range(4)]
    if any(c is None for c in cols):
        return None
    return np.stack(cols, axis=-1)  # type: ignore[arg-type]


def _euler(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Roll, pitch, yaw [rad] (ZYX) of body-FRD-to-NED quaternions (w, x, y, z), shape (N, 3);
    the vectorised :func:`mavtraj.replay.modes.quat_to_euler`."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def _opt3(a: NDArray[np.float64] | None, k: int) -> tuple[float, float, float] | None:
    """Row k as a tuple, or None if absent or not all finite (PX4: NaN = not controlled)."""
    if a is None:
        return None
    x, y, z = float(a[k, 0]), float(a[k, 1]), float(a[k, 2])
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return None
    return (x, y, z)

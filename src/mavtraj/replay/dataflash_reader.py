"""ArduPilot DataFlash binary logs (.BIN), streamed.

Messages are ``0xA3 0x95 <type>`` + payload, described by FMT messages (AP_Logger
LogStructure.h). The formats and their unit multipliers are pymavlink's DFReader tables
(``DFFormat``, ``FORMAT_TO_STRUCT``); the messages are cut here, 1 MiB at a time, because
``DFReader_binary`` maps the whole file and indexes every message's offset (memory that grows
with the log). A header-only pre-scan counts message types so that the best source is chosen
before the stream starts:

* position/velocity NED: ``XKF1`` (EKF3, core ``C`` = 0), else ``NKF1`` (EKF2), else ``EKF1``
  (PN/PE/PD [m], VN/VE/VD [m/s] about the EKF origin); else ``POS`` (Lat/Lng/Alt), else ``GPS``
  (Lat/Lng/Alt, Spd/GCrs/VZ), both converted to local NED about ``ORGN`` (type 0, the EKF
  origin) or the first fix.
* attitude: ``ATT`` Roll/Pitch/Yaw [deg].
* mode: ``MODE.Mode`` (a number, or a name in very old logs) or ``ModeNum``, named with the
  vehicle's own table (vehicle from the firmware banner in ``MSG``/``VER``: ArduCopter,
  ArduPlane, Rover, ArduSub).
* armed: ``ARM.ArmState``, ``EV`` 10/11 (ARMED/DISARMED), the "Arming motors" banner; landed:
  ``EV`` 18 (LAND_COMPLETE) / 28 (NOT_LANDED) (AP_Logger.h ``LogEvent``).
* setpoints: ``PSCN``/``PSCE``/``PSCD`` (TP*, TV*, TA*: target position, velocity, acceleration,
  NED, ArduPilot 4.2+).

Times: ``TimeUS`` (boot clock, us); older logs ``TimeMS`` (ms). A GPS message's ``TimeMS`` in old
logs is GPS time of week: then the boot-time ``T`` field is used.
"""

from __future__ import annotations

import logging
import math
import struct
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.DFReader import FORMAT_TO_STRUCT, DFFormat

from mavtraj.frames import Geodetic, geodetic_to_ned
from mavtraj.link.base import LandedState
from mavtraj.replay.modes import ardupilot_mode_name, is_guided
from mavtraj.replay.types import Setpoint, StateSample, Warnings

__all__ = ["DataflashReader"]

log = logging.getLogger(__name__)
M = mavutil.mavlink

_CHUNK = 1 << 20
_HEAD = b"\xa3\x95"
_FMT_TYPE = 0x80
_FMT_STRUCT = struct.Struct("<BB4s16s64s")
_POS_SOURCES = ("XKF1", "NKF1", "EKF1", "POS", "GPS")
_OTHER = ("MODE", "ATT", "EV", "ARM", "MSG", "ORGN", "PSCN", "PSCE", "PSCD", "VER")
_VEHICLES = {
    "ArduCopter": M.MAV_TYPE_QUADROTOR,
    "APM:Copter": M.MAV_TYPE_QUADROTOR,
    "ArduPlane": M.MAV_TYPE_FIXED_WING,
    "APM:Plane": M.MAV_TYPE_FIXED_WING,
    "ArduRover": M.MAV_TYPE_GROUND_ROVER,
    "Rover": M.MAV_TYPE_GROUND_ROVER,
    "ArduSub": M.MAV_TYPE_SUBMARINE,
}


class _Fmt:
    __slots__ = ("cols", "index", "length", "mults", "name", "strs", "struct")

    def __init__(self, f: DFFormat) -> None:
        self.name = f.name
        self.length = f.len
        self.struct = struct.Struct(f.msg_struct)
        self.mults = f.msg_mults
        self.cols = f.columns
        self.index = {c: i for i, c in enumerate(f.columns)}
        self.strs = [i for i, c in enumerate(f.msg_fmts) if FORMAT_TO_STRUCT[c][2] is str]

    def decode(self, payload: bytes) -> dict[str, Any]:
        vals = list(self.struct.unpack(payload))
        for i, m in enumerate(self.mults):
            if m is not None:
                vals[i] = vals[i] * m
        for i in self.strs:
            v = vals[i]
            if isinstance(v, bytes):
                vals[i] = v.split(b"\x00", 1)[0].decode("ascii", "replace")
        return dict(zip(self.cols, vals, strict=False))


class DataflashReader:
    format = "dataflash"
    time_base = "ArduPilot boot clock (TimeUS), s"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.warnings = Warnings()
        self.bytes_total = self.path.stat().st_size
        self._done = 0
        self.position_source = "none"
        self.vehicle = "unknown"
        self.setpoint_source: str | None = None

    @property
    def bytes_done(self) -> int:
        return self._done

    # ---------------------------------------------------------------- framing
    def _messages(self, wanted: set[str] | None, count: bool) -> Iterator[tuple[str, Any]]:
        """(name, decoded dict) for each wanted message; with ``wanted`` None, every message
        (decoded only for the firmware banner MSG/VER, else None); counts skipped bytes."""
        fmts: dict[int, _Fmt] = {}
        skipped = 0
        unknown = 0
        with open(self.path, "rb") as f:
            pending = b""
            pos = 0
            while True:
                more = f.read(_CHUNK)
                buf = pending + more
                n = len(buf)
                off = 0
                while off + 3 <= n:
                    if buf[off] != 0xA3 or buf[off + 1] != 0x95:
                        k = buf.find(_HEAD, off + 1)
                        k = n - 1 if k < 0 else k
                        skipped += k - off
                        off = k
                        continue
                    typ = buf[off + 2]
                    if typ == _FMT_TYPE:
                        end = off + 89
                        if end > n:
                            break
                        try:
                            ftype, flen, name, form, cols = _FMT_STRUCT.unpack_from(buf, off + 3)
                            form_s = form.split(b"\x00")[0].decode("ascii")
                            # DFFormat prints to stdout before raising on an unknown format
                            # char: check first (redirecting stdout is not thread-safe)
                            if not form_s or any(c not in FORMAT_TO_STRUCT for c in form_s):
                                raise ValueError(f"unknown format chars in {form_s!r}")
                            df = DFFormat(
                                ftype,
                                name.split(b"\x00")[0].decode("ascii"),
                                flen,
                                form_s,
                                cols.split(b"\x00")[0].decode("ascii"),
                            )
                            new = _Fmt(df)
                            if new.struct.size + 3 != flen:
                                raise ValueError("length does not match the format")
                            fmts[ftype] = new
                        except Exception:  # corrupt FMT: skip one byte and resync
                            skipped += 1
                            off += 1
                            continue
                        off = end
                        continue
                    fm = fmts.get(typ)
                    if fm is None:
                        unknown += 1
                        skipped += 1
                        off += 1
                        continue
                    end = off + fm.length
                    if end > n:
                        break
                    if wanted is None:
                        banner = fm.name in ("MSG", "VER")
                        yield fm.name, fm.decode(buf[off + 3 : end]) if banner else None
                    elif fm.name in wanted:
                        yield fm.name, fm.decode(buf[off + 3 : end])
                    off = end
                pending = buf[off:]
                pos += len(more)
                self._done = min(pos, self.bytes_total)
                if not more:
                    break
        if count:
            if pending:
                self.warnings.add(
                    "df-truncated",
                    f"the last {len(pending)} bytes are not a whole message (truncated log?)",
                )
            if skipped:
                self.warnings.add(
                    "df-skipped",
                    f"{skipped} bytes were not DataFlash messages and were skipped "
                    f"({unknown} headers of undefined types): corrupt log?",
                )

    # ---------------------------------------------------------------- events
    def events(self) -> Iterator[StateSample | Setpoint]:
        counts: Counter[str] = Counter()
        mav_type: int | None = None
        for name, m in self._messages(None, False):
            counts[name] += 1
            if m is not None and mav_type is None:
                mav_type = self._vehicle_from(m)
        self.position_source = next((s for s in _POS_SOURCES if counts[s]), "none")
        if self.position_source == "none":
            self.warnings.add(
                "df-no-position",
                "no position messages (XKF1, NKF1, EKF1, POS, GPS): no state timeline",
            )
        elif self.position_source in ("POS", "GPS"):
            self.warnings.add(
                "df-geodetic",
                f"no EKF local position in the log: positions from {self.position_source} "
                "converted to local NED about the EKF origin (ORGN) or the first fix",
            )
        if counts["PSCN"] and counts["PSCE"] and counts["PSCD"]:
            self.setpoint_source = "PSCN/PSCE/PSCD"
        if not counts["MODE"]:
            self.warnings.add("df-no-mode", "no MODE messages: the flight mode is unknown")
        wanted = set(_OTHER) | {self.position_source}
        mode = "UNKNOWN"
        commanded: bool | None = None
        armed: bool | None = None
        landed: str | None = None
        att: tuple[float, float, float] | None = None
        origin: Geodetic | None = None
        last_geo: tuple[float, tuple[float, float, float]] | None = None
        psc: dict[str, Any] = {}
        last_t = -math.inf
        for name, m in self._messages(wanted, True):
            t = _time_s(m, name)
            if t is None:
                continue
            if name == self.position_source:
                if name in ("XKF1", "NKF1") and m.get("C", 0) != 0:
                    continue  # another EKF core
                if name in ("XKF1", "NKF1", "EKF1"):
                    p = (m["PN"], m["PE"], m["PD"])
                    v = (m["VN"], m["VE"], m["VD"])
                else:
                    lat, lon = m.get("Lat"), m.get("Lng")
                    alt = m.get("Alt")
                    if lat is None or lon is None or alt is None or (lat == 0 and lon == 0):
                        continue
                    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                        self.warnings.add("df-bad-geo", f"implausible Lat/Lng skipped ({lat})")
                        continue
                    here = Geodetic(lat, lon, alt)
                    if origin is None:
                        origin = here
                    ned = geodetic_to_ned(here, origin)
                    p = (float(ned[0]), float(ned[1]), float(ned[2]))
                    if name == "GPS" and "Spd" in m:
                        crs = math.radians(m.get("GCrs", 0.0))
                        v = (m["Spd"] * math.cos(crs), m["Spd"] * math.sin(crs), m.get("VZ", 0.0))
                    elif last_geo is not None and t > last_geo[0]:
                        dt = t - last_geo[0]
                        q = last_geo[1]
                        v = ((p[0] - q[0]) / dt, (p[1] - q[1]) / dt, (p[2] - q[2]) / dt)
                    else:
                        v = (0.0, 0.0, 0.0)
                    last_geo = (t, p)
                if t < last_t:
                    pass  # left to the engine, which counts out-of-order samples
                last_t = t
                roll, pitch, yaw = att if att is not None else (None, None, None)
                if yaw is None and "Yaw" in m:
                    yaw = math.radians(m["Yaw"])
                yield StateSample(
                    t,
                    p,
                    v,
                    yaw,
                    roll,
                    pitch,
                    mode,
                    is_guided(mode),
                    armed,
                    landed,
                    None,
                    t,
                    None,
                    commanded,
                )
            elif name == "ATT":
                att = (math.radians(m["Roll"]), math.radians(m["Pitch"]), math.radians(m["Yaw"]))
            elif name == "MODE":
                # ModeReason (ArduPilot libraries/AP_Vehicle/ModeReason.h): 2 = GCS_COMMAND,
                # 0 = UNKNOWN; everything else (RC, failsafes, ...) is not a GCS command
                rsn = m.get("Rsn")
                commanded = None if rsn is None or rsn == 0 else rsn == 2
                raw = m.get("Mode")
                if isinstance(raw, str) and raw:
                    mode = raw.upper()
                else:
                    num = m.get("ModeNum", raw)
                    if num is None:
                        continue
                    if mav_type is None:
                        self.warnings.add(
                            "df-vehicle",
                            "the firmware banner was not found before the first MODE: mode "
                            "numbers are named as ArduCopter's",
                        )
                    mode = ardupilot_mode_name(mav_type, int(num))
            elif name in ("MSG", "VER"):
                text = str(m.get("Message", m.get("FWS", "")))
                if text.startswith("Arming motors"):
                    armed = True
                elif text.startswith("Disarming motors"):
                    armed = False
            elif name == "ARM":
                armed = bool(m.get("ArmState", 0))
            elif name == "EV":
                ev = m.get("Id")
                if ev == 10:
                    armed = True
                elif ev == 11:
                    armed = False
                elif ev == 18:
                    landed = LandedState.ON_GROUND.value
                elif ev == 28:
                    landed = LandedState.IN_AIR.value
            elif name == "ORGN":
                if m.get("Type", 0) == 0 and origin is None:
                    lat, lon = m.get("Lat", 0.0), m.get("Lng", 0.0)
                    if -90 <= lat <= 90 and -180 <= lon <= 180 and (lat, lon) != (0.0, 0.0):
                        origin = Geodetic(lat, lon, m.get("Alt", 0.0))
            elif name in ("PSCN", "PSCE", "PSCD") and self.setpoint_source:
                psc[name] = m
                if len(psc) == 3:
                    ts = {_time_s(x, n) for n, x in psc.items()}
                    if len(ts) == 1:
                        n_, e_, d_ = psc["PSCN"], psc["PSCE"], psc["PSCD"]
                        yield Setpoint(
                            t,
                            (n_["TPN"], e_["TPE"], d_["TPD"]),
                            (n_["TVN"], e_["TVE"], d_["TVD"]),
                            (n_["TAN"], e_["TAE"], d_["TAD"]),
                            "PSCN/PSCE/PSCD",
                        )
                    psc = {}

    def _vehicle_from(self, m: dict[str, Any]) -> int | None:
        text = str(m.get("Message", m.get("FWS", "")))
        for key, typ in _VEHICLES.items():
            if text.startswith(key) or f" {key}" in text:
                self.vehicle = key.replace("APM:", "Ardu")
                return int(typ)
        return None


def _time_s(m: dict[str, Any], name: str) -> float | None:
    us = m.get("TimeUS")
    if us is not None:
        return float(us) * 1e-6
    if name == "GPS" and "T" in m:  # old logs: TimeMS is GPS time of week, T is boot ms
        return float(m["T"]) * 1e-3
    ms = m.get("TimeMS")
    return None if ms is None else float(ms) * 1e-3

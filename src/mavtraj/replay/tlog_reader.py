"""MAVLink telemetry logs (.tlog): 8-byte big-endian UNIX time [us] + one raw MAVLink frame.

Frames are cut here (so that corrupt bytes can be skipped and counted) and decoded by
pymavlink (``MAVLink.decode``, which checks the CRC). A header-only pre-scan picks:

* the autopilot: the (system, component) whose HEARTBEAT has an autopilot other than
  MAV_AUTOPILOT_INVALID and a type other than GCS / onboard controller (a GCS is often system
  255; mavtraj's own recordings hold its companion heartbeats under the vehicle's system id);
* the position source: LOCAL_POSITION_NED (the EKF's local NED frame) where the autopilot
  sends it, else GLOBAL_POSITION_INT converted to local NED about GPS_GLOBAL_ORIGIN (if logged
  before the first fix) or the first fix (``mavtraj.frames.geodetic_to_ned``);
* the setpoint source: SET_POSITION_TARGET_LOCAL_NED sent *to* the autopilot (what a companion
  such as mavtraj commanded), else the autopilot's POSITION_TARGET_LOCAL_NED, else its
  POSITION_TARGET_GLOBAL_INT.

Times: ``t_s`` is the autopilot's boot clock: a position sample's own ``time_boot_ms``; other
messages get their tlog stamp (the recording host's clock) mapped onto the boot clock
(:class:`_BootClock`), so a tlog and the DataFlash log of the same session share one clock,
and a simulator running faster than real time keeps its own time. Logs whose
autopilot stamps are all zero fall back to the host clock (seconds since the first frame).
"""

from __future__ import annotations

import logging
import math
import struct
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavtraj.frames import Geodetic, geodetic_to_ned, ned_to_geodetic
from mavtraj.link.base import LandedState
from mavtraj.replay.detect import _TLOG_MAX_US, _TLOG_MIN_US
from mavtraj.replay.modes import is_guided, mavlink_mode_name
from mavtraj.replay.types import Setpoint, StateSample, Warnings

__all__ = ["TlogReader"]

log = logging.getLogger(__name__)
M = mavlink

_CHUNK = 1 << 20
_OFFSET_DECAY = 0.05  # [s/s]
_ID_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
_ID_LPOS = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ID_GPOS = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_ID_ATT = M.MAVLINK_MSG_ID_ATTITUDE
_ID_ESS = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
_ID_SET_PT = M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
_ID_PT_LOCAL = M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
_ID_PT_GLOBAL = M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT
_ID_ORIGIN = M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
_ID_CMD_LONG = M.MAVLINK_MSG_ID_COMMAND_LONG
_ID_CMD_INT = M.MAVLINK_MSG_ID_COMMAND_INT
_ID_SET_MODE = M.MAVLINK_MSG_ID_SET_MODE
_MODE_CMDS = (_ID_CMD_LONG, _ID_CMD_INT, _ID_SET_MODE)
COMMANDED_WINDOW_S = 3.0  # a mode change this soon after a mode command was commanded
# commands that change the mode without naming it (MAV_CMD_NAV_LAND, _RETURN_TO_LAUNCH,
# _TAKEOFF, MISSION_START)
_MODE_CHANGING_CMDS = (21, 20, 22, 300)
_LANDED = {
    M.MAV_LANDED_STATE_UNDEFINED: LandedState.UNDEFINED.value,
    M.MAV_LANDED_STATE_ON_GROUND: LandedState.ON_GROUND.value,
    M.MAV_LANDED_STATE_IN_AIR: LandedState.IN_AIR.value,
    M.MAV_LANDED_STATE_TAKEOFF: LandedState.TAKEOFF.value,
    M.MAV_LANDED_STATE_LANDING: LandedState.LANDING.value,
}
# POSITION_TARGET_TYPEMASK bits (MAVLink common.xml)
_IGN_POS, _IGN_VEL, _IGN_ACC = 0b111, 0b111000, 0b111000000
_FRAME_LOCAL_NED = (M.MAV_FRAME_LOCAL_NED,)
_NOT_AUTOPILOT_TYPES = (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER)


def _record_len(buf: bytes | bytearray, off: int) -> int:
    """Length of the record at ``off``; 0 if it is not a record, -1 if it runs past the end."""
    if off + 11 > len(buf):
        return -1
    (stamp,) = struct.unpack_from(">Q", buf, off)
    if not _TLOG_MIN_US <= stamp <= _TLOG_MAX_US:
        return 0
    magic = buf[off + 8]
    plen = buf[off + 9]
    if magic == 0xFE:
        n = 16 + plen
    elif magic == 0xFD:
        n = 20 + plen + (13 if buf[off + 10] & 0x01 else 0)
    else:
        return 0
    return n if off + n <= len(buf) else -1


def _header(buf: bytes | bytearray, off: int) -> tuple[int, int, int]:
    """(msgid, system, component) of the frame at record ``off``."""
    if buf[off + 8] == 0xFE:
        return buf[off + 13], buf[off + 11], buf[off + 12]
    return (
        buf[off + 15] | buf[off + 16] << 8 | buf[off + 17] << 16,
        buf[off + 13],
        buf[off + 14],
    )


class TlogReader:
    format = "tlog"
    time_base = "autopilot boot clock (time_boot_ms), s"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.warnings = Warnings()
        self.bytes_total = self.path.stat().st_size
        self._done = 0
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.autopilot: tuple[int, int] | None = None
        self.autopilot_code = 0
        self.mav_type = 0
        self.position_source = "LOCAL_POSITION_NED"
        self.setpoint_source: str | None = None
        self.frames = 0
        self.skipped_bytes = 0
        self.span_s: float | None = None  # first to last frame, on the host clock [s]

    @property
    def bytes_done(self) -> int:
        return self._done

    # ------------------------------------------------------------------ framing
    def _records(self, count_skips: bool) -> Iterator[tuple[bytes | bytearray, int, int]]:
        """(buffer, offset, length) of each record; skips and counts bytes that are not one."""
        skipped = 0
        with open(self.path, "rb") as f:
            buf = b""
            base = 0
            eof = False
            off = 0
            while True:
                if len(buf) - off < 300 and not eof:
                    more = f.read(_CHUNK)
                    base += off
                    buf = buf[off:] + more
                    off = 0
                    eof = not more
                    self._done = min(base, self.bytes_total)
                if off >= len(buf):
                    break
                n = _record_len(buf, off)
                if n > 0:
                    yield buf, off, n
                    off += n
                    continue
                if n < 0 and eof:  # a frame cut off at the end of the file
                    if count_skips:
                        self.warnings.add(
                            "tlog-truncated",
                            f"the last record is cut off ({len(buf) - off} bytes at the end "
                            "of the file were not a whole frame: truncated log?)",
                        )
                    break
                if n < 0:
                    continue  # read more
                # not a record: resynchronise on the next plausible stamp + start byte
                nxt = off + 1
                while nxt < len(buf) - 10 and _record_len(buf, nxt) == 0:
                    nxt += 1
                skipped += nxt - off
                off = nxt
        self._done = self.bytes_total
        if count_skips and skipped:
            self.skipped_bytes = skipped
            self.warnings.add(
                "tlog-skipped",
                f"{skipped} bytes were not tlog records and were skipped (corrupt log?)",
            )

    def _decode(self, buf: bytes | bytearray, off: int, n: int) -> mavlink.MAVLink_message | None:
        try:
            return self._mav.decode(bytearray(buf[off + 8 : off + n]))
        except Exception as exc:  # pymavlink raises MAVError and struct/Index errors on junk
            self.warnings.add("tlog-bad-frame", f"undecodable MAVLink frames skipped ({exc})")
            return None

    # ------------------------------------------------------------------ pre-scan
    def _prescan(self) -> None:
        counts: Counter[tuple[int, int, int]] = Counter()
        hb: Counter[tuple[int, int]] = Counter()
        hb_info: dict[tuple[int, int], tuple[int, int]] = {}
        set_targets: Counter[int] = Counter()
        for buf, off, n in self._records(count_skips=False):
            msgid, sysid, compid = _header(buf, off)
            counts[(msgid, sysid, compid)] += 1
            if msgid == _ID_HEARTBEAT:
                msg = self._decode(buf, off, n)
                if msg is None:
                    continue
                if msg.autopilot == M.MAV_AUTOPILOT_INVALID or msg.type in _NOT_AUTOPILOT_TYPES:
                    continue
                hb[(sysid, compid)] += 1
                hb_info[(sysid, compid)] = (msg.autopilot, msg.type)
            elif msgid == _ID_SET_PT:
                msg = self._decode(buf, off, n)
                if msg is not None:
                    set_targets[msg.target_system] += 1
        self.frames = sum(counts.values())
        if not hb:
            self.warnings.add(
                "tlog-no-autopilot",
                "no autopilot HEARTBEAT in the log: modes and arming are unknown; using the "
                "system that sends the most position messages",
            )
            pos = Counter(
                {(s, c): k for (m, s, c), k in counts.items() if m in (_ID_LPOS, _ID_GPOS)}
            )
            self.autopilot = pos.most_common(1)[0][0] if pos else None
        else:
            self.autopilot, _ = hb.most_common(1)[0]
            self.autopilot_code, self.mav_type = hb_info[self.autopilot]
            if len(hb) > 1:
                others = ", ".join(f"{s}/{c}" for (s, c) in hb if (s, c) != self.autopilot)
                self.warnings.add(
                    "tlog-several-autopilots",
                    f"several autopilots in the log; replaying system/component "
                    f"{self.autopilot[0]}/{self.autopilot[1]}, ignoring {others}",
                )
        if self.autopilot is None:
            return
        sysid, compid = self.autopilot
        if counts[(_ID_LPOS, sysid, compid)] == 0:
            self.position_source = "GLOBAL_POSITION_INT"
            if counts[(_ID_GPOS, sysid, compid)] == 0:
                self.position_source = "none"
        if set_targets[sysid] > 0:
            self.setpoint_source = "SET_POSITION_TARGET_LOCAL_NED"
        elif counts[(_ID_PT_LOCAL, sysid, compid)] > 0:
            self.setpoint_source = "POSITION_TARGET_LOCAL_NED"
        elif counts[(_ID_PT_GLOBAL, sysid, compid)] > 0:
            self.setpoint_source = "POSITION_TARGET_GLOBAL_INT"

    # ------------------------------------------------------------------ events
    def events(self) -> Iterator[StateSample | Setpoint]:
        self._prescan()
        if self.autopilot is None:
            self.warnings.add("tlog-no-position", "no position messages in the log")
            # still run through the file so truncation/corruption warnings are reported
            for _ in self._records(count_skips=True):
                pass
            return
        if self.position_source == "none":
            self.warnings.add(
                "tlog-no-position",
                "the autopilot sent neither LOCAL_POSITION_NED nor GLOBAL_POSITION_INT",
            )
        ap_sys, ap_comp = self.autopilot
        wanted_from_ap = {_ID_HEARTBEAT, _ID_ATT, _ID_ESS, _ID_ORIGIN}
        if self.position_source == "LOCAL_POSITION_NED":
            wanted_from_ap.add(_ID_LPOS)
        elif self.position_source == "GLOBAL_POSITION_INT":
            wanted_from_ap.add(_ID_GPOS)
        sp_src = self.setpoint_source
        if sp_src == "POSITION_TARGET_LOCAL_NED":
            wanted_from_ap.add(_ID_PT_LOCAL)
        elif sp_src == "POSITION_TARGET_GLOBAL_INT":
            wanted_from_ap.add(_ID_PT_GLOBAL)
            # the local frame's geodetic origin, from GLOBAL_POSITION_INT paired with the
            # LOCAL_POSITION_NED just before it (where GPS_GLOBAL_ORIGIN is not logged)
            wanted_from_ap.add(_ID_GPOS)
        last_local: tuple[float, tuple[float, float, float]] | None = None
        t0_us: int | None = None
        clock = _BootClock()
        pending_cmd: tuple[float, tuple[str, object] | None] | None = None
        commanded: bool | None = None
        mode = "UNKNOWN"
        guided = False
        armed: bool | None = None
        landed: str | None = None
        hb_t: float | None = None
        roll = pitch = yaw = None
        origin: Geodetic | None = None
        first_us = last_us = None
        for buf, off, n in self._records(count_skips=True):
            (last_us,) = struct.unpack_from(">Q", buf, off)
            if first_us is None:
                first_us = last_us
            self.span_s = (last_us - first_us) * 1e-6
            msgid, sysid, compid = _header(buf, off)
            from_ap = sysid == ap_sys and compid == ap_comp
            if not (
                (from_ap and msgid in wanted_from_ap)
                or (msgid == _ID_SET_PT and sp_src == "SET_POSITION_TARGET_LOCAL_NED")
                or (msgid in _MODE_CMDS and not from_ap)
            ):
                continue
            msg = self._decode(buf, off, n)
            if msg is None:
                continue
            (stamp_us,) = struct.unpack_from(">Q", buf, off)
            if t0_us is None:
                t0_us = stamp_us
            host = (stamp_us - t0_us) * 1e-6
            if from_ap and msgid in (_ID_LPOS, _ID_GPOS, _ID_ATT):
                if msg.time_boot_ms > 0:
                    clock.observe(msg.time_boot_ms * 1e-3, host)
                elif not clock.seen:
                    self.warnings.add(
                        "tlog-host-clock",
                        "the autopilot's time_boot_ms is 0: times are the recording host's",
                    )
                    self.time_base = "recording host clock, s since the first frame"
            t = clock(host)
            if clock.resets and "tlog-reboot" not in self.warnings._items:
                self.warnings.add(
                    "tlog-reboot",
                    f"the autopilot's clock went back at {host:.1f} s into the log (a reboot?): "
                    "samples before it that are later on the new clock are out of order",
                )
            if msgid in _MODE_CMDS:
                # a GCS or companion asked for a mode: the next mode change, if it is to the
                # mode asked for and within 3 s, is commanded (consumed by that change)
                if msg.target_system == ap_sys:
                    if msgid == _ID_SET_MODE:
                        pending_cmd = (host, ("custom", int(msg.custom_mode)))
                    elif msg.command == M.MAV_CMD_DO_SET_MODE:
                        pending_cmd = (host, ("set_mode", (msg.param2, msg.param3)))
                    elif msg.command in _MODE_CHANGING_CMDS:
                        pending_cmd = (host, None)
                continue
            if msgid == _ID_HEARTBEAT:
                hb_t = host
                new_mode = mavlink_mode_name(
                    msg.autopilot, msg.type, msg.base_mode, msg.custom_mode
                )
                if new_mode != mode and mode != "UNKNOWN":
                    commanded = pending_cmd is not None and (
                        host - pending_cmd[0] <= COMMANDED_WINDOW_S
                        and _asked_for(pending_cmd[1], msg.autopilot, msg.custom_mode)
                    )
                    pending_cmd = None
                mode = new_mode
                guided = is_guided(mode)
                armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            elif msgid == _ID_ATT:
                roll, pitch, yaw = msg.roll, msg.pitch, msg.yaw
            elif msgid == _ID_ESS:
                landed = _LANDED.get(msg.landed_state, LandedState.UNDEFINED.value)
            elif msgid == _ID_LPOS:
                if msg.time_boot_ms > 0:
                    t = msg.time_boot_ms * 1e-3  # the sample's own stamp, no receive jitter
                last_local = (t, (msg.x, msg.y, msg.z))
                yield StateSample(
                    t,
                    (msg.x, msg.y, msg.z),
                    (msg.vx, msg.vy, msg.vz),
                    yaw,
                    roll,
                    pitch,
                    mode,
                    guided,
                    armed,
                    landed,
                    hb_t,
                    msg.time_boot_ms * 1e-3 if msg.time_boot_ms > 0 else None,
                    host,
                    commanded,
                )
            elif msgid == _ID_ORIGIN:
                if origin is None:
                    origin = self._geodetic(msg.latitude, msg.longitude, msg.altitude * 1e-3)
            elif msgid == _ID_GPOS:
                if msg.lat == 0 and msg.lon == 0:
                    continue  # no fix yet
                here = self._geodetic(msg.lat, msg.lon, msg.alt * 1e-3)
                if here is None:
                    continue
                if self.position_source == "LOCAL_POSITION_NED":
                    if origin is None and last_local is not None and t - last_local[0] < 0.1:
                        lp = last_local[1]
                        origin = ned_to_geodetic((-lp[0], -lp[1], -lp[2]), here)
                    continue
                if origin is None:
                    origin = here
                ned = geodetic_to_ned(here, origin)
                if msg.time_boot_ms > 0:
                    t = msg.time_boot_ms * 1e-3
                yield StateSample(
                    t,
                    (float(ned[0]), float(ned[1]), float(ned[2])),
                    (msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01),
                    yaw if yaw is not None else _hdg(msg.hdg),
                    roll,
                    pitch,
                    mode,
                    guided,
                    armed,
                    landed,
                    hb_t,
                    msg.time_boot_ms * 1e-3 if msg.time_boot_ms > 0 else None,
                    host,
                    commanded,
                )
            elif msgid == _ID_SET_PT:
                if msg.target_system != ap_sys:
                    continue
                if msg.coordinate_frame not in _FRAME_LOCAL_NED:
                    self.warnings.add(
                        "tlog-sp-frame",
                        f"SET_POSITION_TARGET_LOCAL_NED in frame {msg.coordinate_frame} "
                        "(not MAV_FRAME_LOCAL_NED) ignored",
                    )
                    continue
                yield _local_setpoint(t, msg, "SET_POSITION_TARGET_LOCAL_NED")
            elif msgid == _ID_PT_LOCAL:
                if msg.coordinate_frame not in _FRAME_LOCAL_NED:
                    continue
                if msg.time_boot_ms > 0:
                    t = msg.time_boot_ms * 1e-3  # the autopilot's own stamp
                yield _local_setpoint(t, msg, "POSITION_TARGET_LOCAL_NED")
            elif msgid == _ID_PT_GLOBAL:
                if origin is None:
                    continue
                if msg.time_boot_ms > 0:
                    t = msg.time_boot_ms * 1e-3  # the autopilot's own stamp
                tgt = self._geodetic(msg.lat_int, msg.lon_int, msg.alt)
                if tgt is None:
                    continue
                if msg.coordinate_frame != M.MAV_FRAME_GLOBAL_INT:
                    # relative-altitude frames: compare horizontally only, see the warning
                    self.warnings.add(
                        "tlog-sp-relalt",
                        "POSITION_TARGET_GLOBAL_INT altitude is relative to home or terrain: "
                        "its down component is taken relative to the first fix",
                    )
                    tgt = Geodetic(tgt.lat_deg, tgt.lon_deg, origin.alt_m + msg.alt)
                ned = geodetic_to_ned(tgt, origin)
                vel = (msg.vx, msg.vy, msg.vz) if not msg.type_mask & _IGN_VEL else None
                yield Setpoint(
                    t,
                    (float(ned[0]), float(ned[1]), float(ned[2])),
                    vel,
                    None,
                    "POSITION_TARGET_GLOBAL_INT",
                )

    def _geodetic(self, lat_e7: int, lon_e7: int, alt_m: float) -> Geodetic | None:
        lat, lon = lat_e7 * 1e-7, lon_e7 * 1e-7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt_m)):
            self.warnings.add(
                "tlog-bad-geodetic", f"implausible latitude/longitude skipped ({lat}, {lon})"
            )
            return None
        return Geodetic(lat, lon, alt_m)


class _BootClock:
    """Host time [s] -> autopilot boot time [s], from the autopilot-stamped messages.

    boot = rate * host + u: the rate is the long-run slope (a simulator may run faster or slower
    than the host); u follows the lower envelope of the receive delay ((boot - rate * host) is
    largest when the delay is smallest), falling by at most 0.05 s per s, and restarts when the
    rate estimate moves by more than 0.5 %.
    """

    def __init__(self) -> None:
        self.seen = False
        self.first = (0.0, 0.0)
        self.rate = 1.0
        self.u = 0.0
        self.last_host = 0.0
        self.last_boot = 0.0
        self.resets = 0

    def observe(self, boot: float, host: float) -> None:
        if self.seen and boot < self.last_boot - 5.0:  # the autopilot rebooted: start again
            self.seen = False
            self.resets += 1
        self.last_boot = boot
        if not self.seen:
            self.seen = True
            self.first = (boot, host)
            self.u = boot - host
            self.last_host = host
            return
        db, dh = boot - self.first[0], host - self.first[1]
        restart = False
        if dh > 1.0 and db > 0:
            rate = db / dh
            restart = abs(rate - self.rate) > 0.005 * self.rate
            self.rate = rate
        u_new = boot - self.rate * host
        decayed = self.u - _OFFSET_DECAY * (host - self.last_host)
        self.u = u_new if restart else max(u_new, decayed)
        self.last_host = host

    def __call__(self, host: float) -> float:
        return self.rate * host + self.u if self.seen else host


def _asked_for(asked: tuple[str, object] | None, autopilot: int, custom_mode: int) -> bool:
    """Is ``custom_mode`` the mode a command asked for (None: a command naming no mode)?"""
    if asked is None:
        return True
    kind, val = asked
    if kind == "custom":
        return val == custom_mode
    assert isinstance(val, tuple)
    p2, p3 = float(val[0]), float(val[1])
    if autopilot == M.MAV_AUTOPILOT_PX4:  # param2 = main mode, param3 = sub mode
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return int(p2) == main and (int(p3) == 0 or int(p3) == sub)
    return int(p2) == custom_mode


def _hdg(cdeg: int) -> float | None:
    return None if cdeg == 65535 else math.radians(cdeg * 0.01)


def _local_setpoint(t: float, msg: mavlink.MAVLink_message, source: str) -> Setpoint:
    mask = msg.type_mask
    pos = None if mask & _IGN_POS == _IGN_POS else (msg.x, msg.y, msg.z)
    vel = None if mask & _IGN_VEL == _IGN_VEL else (msg.vx, msg.vy, msg.vz)
    acc = None if mask & _IGN_ACC == _IGN_ACC else (msg.afx, msg.afy, msg.afz)
    return Setpoint(t, pos, vel, acc, source)

"""Rebuild the parameter tables from the conformance recordings (maintainer tool).

    python -m sitl_mocks.data.build_tables ../shared/data/conformance

Values come from the text dumps (``NAME<TAB>VALUE``, already decoded); MAVLink types and the
autopilot's own parameter order (``param_index``) come from the PARAM_VALUE messages in the
tlog of the same session. Output: ``arducopter.tsv`` and ``px4.tsv`` beside this file, one
``NAME<TAB>TYPE<TAB>VALUE`` row per parameter in index order, TYPE a MAV_PARAM_TYPE_* suffix.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pymavlink import mavutil

_TYPES = {1: "UINT8", 2: "INT8", 3: "UINT16", 4: "INT16", 5: "UINT32", 6: "INT32", 9: "REAL32"}
_SESSIONS = {
    "arducopter.tsv": (
        "arducopter_sitl_params.txt",
        "arducopter_sitl_guided_experiments.tlog",
        "ardupilotmega",
        "ArduCopter V4.7.0-dev (2598e9d4), SITL quad, copter.parm defaults",
    ),
    "px4.tsv": (
        "px4_sih_params.txt",
        "px4_sih_offboard_experiments.tlog",
        "common",
        "PX4 main 5b6e441612 (Feb 2025), SIH quadx (airframe 10040)",
    ),
}


def build(conformance: Path, out_dir: Path) -> None:
    for out_name, (dump, tlog, dialect, what) in _SESSIONS.items():
        values: dict[str, str] = {}
        for line in (conformance / dump).read_text().splitlines():
            if line.strip():
                name, value = line.split("\t")
                values[name] = value
        conn = mavutil.mavlink_connection(str(conformance / tlog), dialect=dialect)
        meta: dict[str, tuple[int, int]] = {}
        while (msg := conn.recv_match(type="PARAM_VALUE")) is not None:
            if msg.get_srcSystem() != 1 or msg.param_id not in values:
                continue
            index = msg.param_index
            old = meta.get(msg.param_id)
            if old is None or (old[0] == 65535 and index != 65535):
                meta[msg.param_id] = (index, msg.param_type)
        order = sorted(values, key=lambda n: (meta[n][0], n))
        rows = [f"{n}\t{_TYPES[meta[n][1]]}\t{values[n]}" for n in order]
        header = [
            f"# {what}: {len(rows)} parameters in the autopilot's index order.",
            f"# Generated from shared/data/conformance/{dump} and {tlog}",
            "# by sitl_mocks/data/build_tables.py. NAME<TAB>MAV_PARAM_TYPE<TAB>VALUE",
        ]
        (out_dir / out_name).write_text("\n".join(header + rows) + "\n")
        print(f"{out_name}: {len(rows)} parameters")


if __name__ == "__main__":
    build(Path(sys.argv[1]), Path(__file__).parent)

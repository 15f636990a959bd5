"""Shared helpers for the replay tests: the recorded logs in ../shared/data (read, not copied)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data"
GOLDEN = Path(__file__).resolve().parent / "golden"

# name -> path relative to ../shared/data
LOGS = {
    "dronekit_tlog": "logs/dronekit_arducopter_real_flight.tlog",
    "pyulog_sample_ulg": "logs/pyulog_px4_sitl_takeoff_rtl_sample_px4_events.ulg",
    "quadplane_tlog": "logs/uavlogviewer_quadplane_sitl_guided_vtol.tlog",  # GPL-3.0: read only
    "arducopter_bin": "logs/arducopter_sitl_guided.BIN",
    "px4_sih_ulg": "logs/px4_sih_offboard.ulg",
    "arducopter_conformance_tlog": "conformance/arducopter_sitl_guided_experiments.tlog",
    "px4_conformance_tlog": "conformance/px4_sih_offboard_experiments.tlog",
}


def shared_log(name: str) -> Path:
    p = SHARED / LOGS[name]
    if not p.is_file():
        pytest.skip(f"{p} is not there (the shared data sits beside the checkout in CI)")
    return p

"""Regenerate the golden outputs: ``.venv/bin/python -m tests.replay.make_golden``.

Only run this after checking that a change in the numbers is intended (say why in the commit).
"""

from __future__ import annotations

import json
from typing import Any

from mavtraj.replay import replay_file
from tests.replay.conftest import GOLDEN, LOGS, SHARED


def golden_view(res: dict[str, Any]) -> dict[str, Any]:
    """The parts of a replay the golden files pin down."""
    segs = []
    for s in res["segments"]:
        trk = (s.get("tracking") or {}).get("position_error_m") or {}
        wd = s.get("watchdog") or {}
        segs.append(
            {
                "mode": s["mode"],
                "start_s": s["start_s"],
                "end_s": s["end_s"],
                "state_samples": s["state_samples"],
                "tracking_samples": trk.get("samples"),
                "tracking_p50_m": trk.get("p50"),
                "tracking_p95_m": trk.get("p95"),
                "tracking_max_m": trk.get("max"),
                "optimum_duration_s": (s.get("what_if") or {}).get("optimum_duration_s"),
                "watchdog_outcome": wd.get("outcome"),
                "watchdog_replans": wd.get("replans"),
            }
        )
    drag = res.get("drag") or {}
    return {
        "format": res["format"],
        "duration_s": res["duration_s"],
        "state_samples": res["state_samples"],
        "setpoint_samples": res["setpoint_samples"],
        "setpoint_source": res["setpoint_source"],
        "segments": segs,
        "drag_identifiable": drag.get("identifiable"),
        "drag_kd_over_m_per_s": drag.get("kd_over_m_per_s"),
        "warnings": res["warnings"],
    }


def main() -> None:
    GOLDEN.mkdir(exist_ok=True)
    for name, rel in LOGS.items():
        path = SHARED / rel
        if not path.is_file():
            print(f"skip {name}: {path} missing")
            continue
        view = golden_view(replay_file(path))
        (GOLDEN / f"{name}.json").write_text(json.dumps(view, indent=1) + "\n")
        print(f"{name}: {len(view['segments'])} segments, {view['state_samples']} samples")


if __name__ == "__main__":
    main()

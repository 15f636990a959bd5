"""The replay's outputs: terminal summary, strict JSON, the plot, a profile with identified drag.

Report layer only: matplotlib is imported inside :func:`plot_replay`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mavtraj.config import VehicleProfile
from mavtraj.errors import InvalidInputError

__all__ = ["plot_replay", "summary_text", "to_json", "write_profile"]


def to_json(result: dict[str, Any]) -> str:
    """Strict JSON (``allow_nan=False``); the internal plot rows are left out."""
    return json.dumps(
        {k: v for k, v in result.items() if not k.startswith("_")}, indent=2, allow_nan=False
    )


def _n(x: Any, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x, fmt)


def summary_text(r: dict[str, Any]) -> str:
    lines = [
        f"{r['file']}: {r['format']}, {_n(r['duration_s'], '.1f')} s, "
        f"{r['state_samples']} state samples ({r['position_source'] or '-'}), "
        f"{r['setpoint_samples']} setpoints ({r['setpoint_source'] or 'none'})",
        f"time base: {r['time_base']}; vehicle profile for the analyses: {r['vehicle_profile']}",
        "",
        f"{'#':>3} {'mode':<14} {'start s':>10} {'end s':>10} {'dur s':>7} {'n':>6}"
        f" {'trk p50':>8} {'p95':>7} {'max m':>7} {'opt s':>7} {'J/J*':>6} watchdog",
    ]
    for i, s in enumerate(r["segments"]):
        trk = (s.get("tracking") or {}).get("position_error_m") or {}
        wi = s.get("what_if") or {}
        wd = s.get("watchdog") or {}
        wtxt = "-"
        if wd:
            wtxt = str(wd["outcome"])
            if wd.get("replans"):
                wtxt += f", {wd['replans']} replans"
            if wd.get("stopped"):
                wtxt += f" ({wd['stopped']['reason']} at {wd['stopped']['t_s']:.2f} s)"
            if wd.get("reference") == "mavtraj plan":
                wtxt += " [vs own plan]"
        lines.append(
            f"{i:>3} {s['mode'][:14]:<14} {s['start_s']:>10.2f} {s['end_s']:>10.2f} "
            f"{s['duration_s']:>7.1f} {s['state_samples']:>6} {_n(trk.get('p50'), '8.3f'):>8} "
            f"{_n(trk.get('p95'), '7.3f'):>7} {_n(trk.get('max'), '7.3f'):>7} "
            f"{_n(wi.get('optimum_duration_s'), '7.2f'):>7} "
            f"{_n(wi.get('effort_ratio_flown_to_same_duration'), '6.2f'):>6} {wtxt}"
        )
    d = r.get("drag")
    if d:
        if d["identifiable"]:
            lo, hi = d["ci95_per_s"]
            lines.append(
                f"\ndrag: kd/m = {d['kd_over_m_per_s']:.3f} 1/s (95 % CI {lo:.3f} .. {hi:.3f}), "
                f"kd = {d['kd_kg_s']:.3f} kg/s at m = {d['mass_kg']:g} kg "
                f"({d['samples']} samples)"
            )
        else:
            lines.append(f"\ndrag: not identifiable: {d['reason']}")
    if r["warnings"]:
        lines.append("\nwarnings:")
        lines.extend(f"  - {w}" for w in r["warnings"])
    lines.append(
        "\n(trk: |position - setpoint| [m]; opt s: free-time optimum's duration; "
        "J/J*: flown effort over the optimum's at the flown duration)"
    )
    return "\n".join(lines)


def write_profile(r: dict[str, Any], profile: VehicleProfile, path: str | Path) -> float:
    """Write ``profile`` with the identified kd (``drag_kg_s``) as a TOML file; returns kd."""
    d = r.get("drag") or {}
    if not d.get("identifiable"):
        raise InvalidInputError(
            f"--write-profile: drag is not identifiable from this log: {d.get('reason', '-')}"
        )
    kd = float(d["kd_kg_s"])
    lo, hi = d["ci95_per_s"]
    vals: dict[str, Any] = {
        "name": f"{profile.name} (drag identified from {Path(r['file']).name})",
        "mass_kg": profile.mass_kg,
        "drag_kg_s": kd,
        "time_weight": profile.time_weight,
        "gravity_m_s2": profile.gravity_m_s2,
        "max_speed_m_s": profile.max_speed_m_s,
        "max_thrust_n": profile.max_thrust_n,
        "max_tilt_deg": profile.max_tilt_deg,
    }
    out = [
        f"# Written by mavtraj replay from {r['file']}",
        f"# kd/m = {d['kd_over_m_per_s']:.6g} 1/s, 95 % CI [{lo:.6g}, {hi:.6g}] 1/s, "
        f"{d['samples']} samples; kd = (kd/m) * mass_kg.",
        "",
        "[vehicle]",
    ]
    for k, v in vals.items():
        if v is None:
            continue
        out.append(f"{k} = {json.dumps(v)}" if isinstance(v, str) else f"{k} = {float(v)!r}")
    try:
        Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")
    except OSError as exc:
        raise InvalidInputError(f"cannot write {str(path)!r}: {exc.strerror}") from None
    return kd


def plot_replay(r: dict[str, Any], path: str | Path) -> None:
    """PNG: top view (east vs north), speed, tracking error; would-be replans/holds marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = np.array(r["_plot"]["rows"], dtype=float).reshape(-1, 6)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    if len(rows):
        t = rows[:, 0]
        axes[0].plot(rows[:, 2], rows[:, 1], "-", lw=1)
        axes[1].plot(t, rows[:, 4], "-", lw=1)
        axes[2].plot(t, rows[:, 5], "-", lw=1)
        for ax in axes[1:]:
            for s in r["segments"]:
                ax.axvline(s["start_s"], color="0.8", lw=0.8)
        colours = {"replan": "tab:orange", "hold": "tab:red", "abort": "k"}
        for tm, action in r["_plot"]["markers"]:
            k = int(np.clip(np.searchsorted(t, tm), 0, len(t) - 1))
            axes[0].plot(rows[k, 2], rows[k, 1], "o", color=colours.get(action, "k"), ms=5)
            axes[1].axvline(tm, color=colours.get(action, "k"), lw=1, ls="--")
    axes[0].set(xlabel="east [m]", ylabel="north [m]", title="path (local NED, top view)")
    axes[0].axis("equal")
    axes[1].set(
        xlabel="time [s] (log clock)",
        ylabel="speed [m/s]",
        title="speed (dashed: watchdog replan/hold/abort)",
    )
    axes[2].set(
        xlabel="time [s] (log clock)", ylabel="|position - setpoint| [m]", title="tracking error"
    )
    fig.suptitle(f"mavtraj replay: {Path(r['file']).name} ({r['format']})")
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    except OSError as exc:
        raise InvalidInputError(f"cannot write the plot {str(path)!r}: {exc.strerror}") from None
    finally:
        plt.close(fig)

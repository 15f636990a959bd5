"""Planned-vs-flown plot of one flight (CLI/report layer only; the core never imports this)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["plot_flight"]


def plot_flight(result: Any, path: str | Path) -> None:
    """Write a PNG: top view (east vs north), height vs time, tracking error vs time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    planned, flown = result.planned, result.flown
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    ax.plot(planned[:, 2], planned[:, 1], "-", lw=2, label="planned")
    ax.plot(flown[:, 2], flown[:, 1], "--", lw=1.2, label="flown")
    ax.plot(planned[-1, 2], planned[-1, 1], "k*", ms=10, label="goal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("top view (NED)")
    ax.axis("equal")
    ax.legend()
    ax = axes[1]
    t0 = planned[0, 0]
    ax.plot(planned[:, 0] - t0, -planned[:, 3], "-", lw=2, label="planned")
    ax.plot(flown[:, 0] - t0, -flown[:, 3], "--", lw=1.2, label="flown")
    ax.set_xlabel("time from plan start [s] (autopilot clock)")
    ax.set_ylabel("height above origin [m]")
    ax.set_title("height")
    ax.legend()
    ax = axes[2]
    inside = (flown[:, 0] >= planned[0, 0]) & (flown[:, 0] <= planned[-1, 0])
    if np.any(inside):
        tf = flown[inside, 0]
        ref = np.column_stack([np.interp(tf, planned[:, 0], planned[:, i]) for i in (1, 2, 3)])
        err = np.linalg.norm(flown[inside, 1:4] - ref, axis=1)
        ax.plot(tf - t0, err, "-")
    ax.set_xlabel("time from plan start [s]")
    ax.set_ylabel("|flown - planned| [m]")
    s = result.summary
    ax.set_title(
        f"tracking: rms {s['rms_tracking_error_m']:.3f} m, "
        f"final {s['final_position_error_m']:.3f} m"
    )
    fig.suptitle(f"mavtraj fly on {result.autopilot}: status {s['status']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

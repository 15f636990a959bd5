"""Figures for people: a trajectory like the paper's Fig. 2, a Pareto front like Fig. 3.

matplotlib is imported inside the functions (Agg backend), so nothing else pays for it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mavtraj.solver import Solution

__all__ = ["plot_pareto", "plot_solution"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_solution(
    sol: Solution,
    path: str | Path,
    *,
    frame: str = "enu",
    title: str | None = None,
    n: int = 801,
) -> Path:
    """3-D path, position, speed, acceleration, thrust and accumulated cost over time."""
    from scipy.integrate import cumulative_trapezoid

    if sol.trajectory is None:
        raise ValueError(f"no trajectory to plot: {sol.message}")
    plt = _pyplot()
    tr = sol.trajectory
    t = np.linspace(0.0, tr.duration_s, n)
    s = tr.sample(t)
    ci = tr.vehicle.time_weight
    run = 0.5 * np.einsum("ij,ij->i", s.thrust, s.thrust) + ci
    acc = cumulative_trapezoid(run, t, initial=0.0)
    labels = ("E", "N", "U") if frame == "enu" else ("N", "E", "D")

    fig = plt.figure(figsize=(13, 8))
    ax3 = fig.add_subplot(2, 3, 1, projection="3d")
    ax3.plot(s.position[:, 0], s.position[:, 1], s.position[:, 2], lw=2)
    ax3.scatter(*s.position[0], color="g", label="start")
    ax3.scatter(*s.position[-1], color="r", label="goal")
    ax3.set_xlabel(f"{labels[0]} [m]")
    ax3.set_ylabel(f"{labels[1]} [m]")
    ax3.set_zlabel(f"{labels[2]} [m]")
    if frame == "ned":
        ax3.invert_zaxis()
    ax3.legend(loc="upper left", fontsize=8)
    ax3.set_title(f"path ({frame.upper()})")

    def panel(i: int, y: np.ndarray, ylabel: str, comps: bool = True) -> None:
        ax = fig.add_subplot(2, 3, i)
        if comps:
            for k in range(3):
                ax.plot(t, y[:, k], lw=1, label=labels[k])
            ax.plot(t, np.linalg.norm(y, axis=1), "k", lw=2, label="|.|")
            ax.legend(fontsize=8)
        else:
            ax.plot(t, y, "k", lw=2)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)

    panel(2, s.position, "position [m]")
    panel(3, s.velocity, "velocity [m/s]")
    panel(4, s.acceleration, "acceleration [m/s²]")
    panel(5, s.thrust, "thrust [N]")
    panel(6, acc, "accumulated cost J(t)", comps=False)
    vmax, tv = tr.max_speed()
    fig.suptitle(
        title
        or (
            f"{sol.method} {sol.status}: tf = {sol.duration_s:.4f} s, J = {sol.cost:.6g}, "
            f"Q = {sol.characteristic_q:.4g}, peak speed {vmax:.3f} m/s at {tv:.3f} s"
        )
    )
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_pareto(
    time_weight: Sequence[float],
    duration_s: Sequence[float],
    effort: Sequence[float],
    path: str | Path,
    *,
    title: str = "Pareto trade-off of C_I",
) -> Path:
    """Control effort (J - C_I tf) against flight time, one point per time weight C_I."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    sc = ax.scatter(duration_s, effort, c=np.log10(np.asarray(time_weight)), cmap="viridis")
    ax.plot(duration_s, effort, "k-", lw=0.8, alpha=0.5)
    cb = fig.colorbar(sc, ax=ax)
    cb.set_label("log10 C_I")
    ax.set_xlabel("flight time tf [s]")
    ax.set_ylabel("control effort ∫ ½|T|² dt [N² s]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out

"""Benchmark mavtraj.solver.solve_route: speed, savings against stop-at-each, and against a
minimum-snap polynomial route with the same waypoints and leg durations.

    python benchmarks/bench_route.py [--quick] [--out FILE.md]

One core: the process pins itself to one CPU and asks BLAS for one thread. Timings are
medians of interleaved repetitions; the single-segment free-time ``solve`` and the
stop-at-each baseline (one ``solve`` per leg) are timed in the same run as references.
Targets (issue 11: 20 waypoints <= 10 ms, 100 waypoints <= 100 ms) are reported, not asserted.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT / "src", ROOT):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from mavtraj.config import load_vehicle  # noqa: E402
from mavtraj.solver import BoundaryState, Vehicle, solve, solve_route, stop_at_each  # noqa: E402
from mavtraj.solver._kernel import KERNEL  # noqa: E402

PROFILES = {
    "DJI Phantom 4 Pro": ROOT / "configs/vehicles/dji_phantom4pro.toml",
    "Sikorsky Firefly": ROOT / "configs/vehicles/sikorsky_firefly.toml",
}


def pin_one_core() -> str:
    try:
        cpu = sorted(os.sched_getaffinity(0))[-1]
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned"


# -- standard routes (NED, metres; altitude 10 m scaled with the route) ------------------------
def square(scale: float) -> np.ndarray:
    return scale * np.array([[0, 0, -0.5], [1, 0, -0.5], [1, 1, -0.5], [0, 1, -0.5], [0, 0, -0.5]])


def lawnmower(scale: float, passes: int = 6) -> np.ndarray:
    """A survey: passes of length `scale` north, spaced scale/5 east, at altitude scale/2."""
    pts = []
    for i in range(passes):
        e = i * scale / 5.0
        ns = (0.0, scale) if i % 2 == 0 else (scale, 0.0)
        pts += [[ns[0], e, -scale / 2], [ns[1], e, -scale / 2]]
    return np.array(pts)


def random_route(scale: float, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    steps = rng.uniform(-1.0, 1.0, (k, 3)) * np.array([scale, scale, scale / 4])
    steps[0] = (0.0, 0.0, -scale / 2)
    return np.cumsum(steps, axis=0)


# -- minimum-snap reference ---------------------------------------------------------------------
def min_snap(wp: np.ndarray, durations: np.ndarray) -> Callable[[np.ndarray], tuple]:
    """The classic minimum-snap route (7th-order polynomial legs; at rest with zero
    acceleration and jerk at both ends; continuous up to the 6th derivative at the
    waypoints, which is what minimising the integral of |snap|^2 gives). Returns
    ``f(t) -> (p, v, a, j)`` sampled on the route's time."""
    n = len(durations)
    size = 8 * n
    a_mat = np.zeros((size, size))
    rhs = np.zeros((size, 3))
    fact = np.array([1.0, 1, 2, 6, 24, 120, 720, 5040])

    def drow(k: int, s: float, tf: float) -> np.ndarray:
        """Row of d^k/dt^k of sum c_j s^j at s (s = t / tf)."""
        r = np.zeros(8)
        for j in range(k, 8):
            r[j] = fact[j] / fact[j - k] * s ** (j - k) / tf**k
        return r

    row = 0
    for i in range(n):
        a_mat[row, 8 * i : 8 * i + 8] = drow(0, 0.0, durations[i])
        rhs[row] = wp[i]
        row += 1
        a_mat[row, 8 * i : 8 * i + 8] = drow(0, 1.0, durations[i])
        rhs[row] = wp[i + 1]
        row += 1
    for i in range(n - 1):
        for k in range(1, 7):
            a_mat[row, 8 * i : 8 * i + 8] = drow(k, 1.0, durations[i])
            a_mat[row, 8 * (i + 1) : 8 * (i + 1) + 8] = -drow(k, 0.0, durations[i + 1])
            row += 1
    for k in range(1, 4):
        a_mat[row, 0:8] = drow(k, 0.0, durations[0])
        row += 1
        a_mat[row, 8 * (n - 1) : 8 * n] = drow(k, 1.0, durations[-1])
        row += 1
    coef = np.linalg.solve(a_mat, rhs).reshape(n, 8, 3)
    starts = np.concatenate([[0.0], np.cumsum(durations)])

    def f(t: np.ndarray) -> tuple[np.ndarray, ...]:
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, n - 1)
        out = [np.zeros((t.shape[0], 3)) for _ in range(4)]
        for i in np.unique(idx):
            sel = idx == i
            s = (t[sel] - starts[i]) / durations[i]
            for k in range(4):
                rows = np.array([drow(k, float(x), durations[i]) for x in s])
                out[k][sel] = rows @ coef[i]
        return tuple(out)

    return f


def quality(
    p: np.ndarray, v: np.ndarray, a: np.ndarray, t: np.ndarray, veh: Vehicle
) -> dict[str, float]:
    """Effort integral(1/2|T|^2) (T = m a + kd (v - wind) - m g), peaks, and integral |jerk|^2."""
    m, kd = veh.mass_kg, veh.drag_kg_s
    thrust = m * a + kd * (v - np.asarray(veh.wind_m_s)) - m * np.asarray(veh.gravity_m_s2)
    run = 0.5 * np.einsum("ij,ij->i", thrust, thrust)
    effort = float(np.trapezoid(run, t))
    jerk = np.diff(a, axis=0) / np.diff(t)[:, None]
    up = -np.asarray(veh.gravity_m_s2) / np.linalg.norm(veh.gravity_m_s2)
    tilt = np.degrees(np.arccos(np.clip(thrust @ up / np.linalg.norm(thrust, axis=1), -1, 1)))
    return {
        "effort": effort,
        "peak_speed": float(np.linalg.norm(v, axis=1).max()),
        "peak_acc": float(np.linalg.norm(a, axis=1).max()),
        "peak_tilt": float(tilt.max()),
        "jerk2": float(np.sum(np.einsum("ij,ij->i", jerk, jerk) * np.diff(t))),
    }


# -- timing -------------------------------------------------------------------------------------
def medians(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    for fn in fns.values():
        fn()
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter_ns()
            fn()
            out[k].append((time.perf_counter_ns() - t0) / 1e6)
    return {k: float(np.median(v)) for k, v in out.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--out", help="also write the markdown to this file")
    args = ap.parse_args(argv)
    pin = pin_one_core()
    repeats = 7 if args.quick else 31
    lines: list[str] = []

    def emit(s: str = "") -> None:
        print(s)
        lines.append(s)

    veh = load_vehicle(PROFILES["DJI Phantom 4 Pro"]).vehicle("ned")
    routes_t = {k: random_route(20.0, k, seed=k) for k in (5, 20, 100)}
    one = (BoundaryState((0.0, 0.0, -10.0)), BoundaryState((20.0, 5.0, -12.0)))
    fns: dict[str, Callable[[], object]] = {"solve (1 leg, free time)": lambda: solve(*one, veh)}
    for k, wp in routes_t.items():
        fns[f"solve_route, {k} waypoints"] = lambda wp=wp: solve_route(wp, veh)
        fns[f"stop-at-each ({k - 1} x solve), {k} waypoints"] = lambda wp=wp: stop_at_each(wp, veh)
    med = medians(fns, repeats)
    iters = {k: solve_route(wp, veh) for k, wp in routes_t.items()}
    emit(f"## solve_route timing ({platform.python_version()}, kernel {KERNEL}, {pin}, "
         f"{os.cpu_count()} CPUs visible, median of {repeats})")  # fmt: skip
    emit()
    emit("| benchmark | median | target |")
    emit("|---|---:|---|")
    targets = {20: "≤ 10 ms", 100: "≤ 100 ms"}
    for name, ms in med.items():
        k = int(name.split(",")[-1].split()[0]) if "waypoints" in name else 0
        tgt = targets.get(k, "—") if name.startswith("solve_route") else "—"
        extra = ""
        if name.startswith("solve_route"):
            s = iters[k]
            extra = f" ({s.iterations} iterations, {s.nfev} evaluations)"
        emit(f"| {name}{extra} | {ms:.3f} ms | {tgt} |")
    emit()

    # -- savings against stop-at-each, profile limits applied to both ------------------------
    emit("## Saving against stop-at-each (profile limits on both; effort = ∫½‖T‖² dt)")
    emit()
    emit("| vehicle | route | legs | route tf [s] | stop tf [s] | effort saving | time saving "
         "| J saving | status |")  # fmt: skip
    emit("|---|---|---:|---:|---:|---:|---:|---:|---|")
    compare: list[tuple[str, str, np.ndarray, Vehicle, object]] = []
    for vname, path in PROFILES.items():
        prof = load_vehicle(path)
        v = prof.vehicle("ned")
        lim = {"max_speed_m_s": prof.max_speed_m_s, "max_thrust_n": prof.max_thrust_n}
        scale = 20.0 if "Phantom" in vname else 400.0
        for rname, wp in (
            ("square", square(scale)),
            ("lawn-mower", lawnmower(scale * 2.5)),
            ("random (seed 3)", random_route(scale, 12, seed=3)),
        ):
            sol = solve_route(wp, v, **lim)
            base = stop_at_each(wp, v, **lim)
            bj = sum(b.cost for b in base)
            bt = sum(b.duration_s for b in base)
            be = bj - v.time_weight * bt
            e = sol.cost - v.time_weight * sol.duration_s
            emit(
                f"| {vname} | {rname} | {len(wp) - 1} | {sol.duration_s:.2f} | {bt:.2f} | "
                f"{100 * (be - e) / be:.1f} % | {100 * (bt - sol.duration_s) / bt:.1f} % | "
                f"{100 * (bj - sol.cost) / bj:.1f} % | {sol.status} |"
            )
            compare.append((vname, rname, wp, v, sol))
    emit()

    # -- against minimum snap with the same waypoints and leg durations ------------------------
    emit("## Against minimum-snap with the same waypoints and leg durations (same total time)")
    emit()
    emit(
        "| vehicle | route | tf [s] | effort mavtraj | effort min-snap | min-snap extra | "
        "peak acc [m/s²] (mavtraj / snap) | peak tilt [deg] | ∫‖jerk‖² dt (mavtraj / snap) |"
    )
    emit("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for vname, rname, wp, v, sol in compare:
        tr = sol.trajectory  # type: ignore[attr-defined]
        t = np.linspace(0.0, tr.duration_s, 40001)
        s = tr.sample(t)
        q_m = quality(s.position, s.velocity, s.acceleration, t, v)
        snap = min_snap(wp, sol.leg_durations_s)  # type: ignore[attr-defined]
        p, vv, a, _ = snap(t)
        q_s = quality(p, vv, a, t, v)
        assert np.allclose(snap(sol.arrival_times_s)[0], wp, atol=1e-6)  # type: ignore[attr-defined]
        extra = 100 * (q_s["effort"] - q_m["effort"]) / q_m["effort"]
        emit(
            f"| {vname} | {rname} | {tr.duration_s:.2f} | {q_m['effort']:.6g} | "
            f"{q_s['effort']:.6g} | +{extra:.2f} % | "
            f"{q_m['peak_acc']:.3g} / {q_s['peak_acc']:.3g} | "
            f"{q_m['peak_tilt']:.1f} / {q_s['peak_tilt']:.1f} | "
            f"{q_m['jerk2']:.4g} / {q_s['jerk2']:.4g} |"
        )
    emit()
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

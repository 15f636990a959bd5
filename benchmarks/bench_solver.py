"""Benchmark mavtraj.solver against ruckig and a scipy direct transcription, in one run.

    python benchmarks/bench_solver.py [--quick] [--out FILE.md]

Prints a markdown table of medians and of ratios to ruckig's time-optimal 3-DoF
``calculate()`` measured in the same process. One core: the process pins itself to one CPU and
asks BLAS for one thread. ``OPENBLAS_CORETYPE`` is left as set in the environment (printed).
Targets (issue 2) are reported, not asserted.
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

K = 256  # distinct pre-built problems, cycled, so no single lucky input dominates


def pin_one_core() -> str:
    try:
        cpu = sorted(os.sched_getaffinity(0))[-1]
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned"


def block_ns(fn: Callable[[int], object], n_calls: int) -> float:
    """One block of n_calls calls fn(k) (k cycles over the K problems); ns per call."""
    t0 = time.perf_counter_ns()
    for k in range(n_calls):
        fn(k % K)
    return (time.perf_counter_ns() - t0) / n_calls


def interleaved_medians(
    fns: dict[str, tuple[Callable[[int], object], int]], repeats: int
) -> dict[str, float]:
    """Median ns per call of each fn, timing one block of each in turn per repetition, so a
    load change on the shared machine hits all of them alike (fair ratios)."""
    for fn, n_calls in fns.values():  # warm-up
        for k in range(min(n_calls, 64)):
            fn(k % K)
    out: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, (fn, n_calls) in fns.items():
            out[name].append(block_ns(fn, n_calls))
    return {name: float(np.median(v)) for name, v in out.items()}


def random_problems(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Case-1-like flights: 5-40 m, boundary speeds up to 3 m/s, durations 2-8 s."""
    p0 = rng.uniform(-10, 10, (K, 3))
    d = rng.normal(size=(K, 3))
    d *= (rng.uniform(5, 40, K) / np.linalg.norm(d, axis=1))[:, None]
    v0 = rng.uniform(-2, 2, (K, 3))
    vf = rng.uniform(-2, 2, (K, 3))
    starts = np.c_[p0, v0]
    goals = np.c_[p0 + d, vf]
    tfs = rng.uniform(2.0, 8.0, K)
    return starts, goals, tfs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, N up to 1e5")
    ap.add_argument("--out", type=Path, help="also write the table to this file")
    args = ap.parse_args(argv)
    pin = pin_one_core()
    reps = 9 if args.quick else 41

    import ruckig
    import scipy

    from mavtraj.solver import BoundaryState, Limits, Vehicle, solve, solve_many
    from tests._reference.transcription import solve_transcription

    rng = np.random.default_rng(20261213)
    starts, goals, tfs = random_problems(rng)
    veh = Vehicle(mass_kg=1.388, drag_kg_s=0.08, time_weight=10.0, gravity_m_s2=(0.0, 0.0, -9.81))
    bs = [
        (
            BoundaryState(position_m=tuple(s[:3]), velocity_m_s=tuple(s[3:])),
            BoundaryState(position_m=tuple(g[:3]), velocity_m_s=tuple(g[3:])),
        )
        for s, g in zip(starts, goals, strict=True)
    ]
    tf_list = [float(t) for t in tfs]

    # ruckig: time-optimal, jerk-limited, 3 DoF, same boundary states (zero end accelerations)
    otg = ruckig.Ruckig(3, 0.01)
    traj = ruckig.Trajectory(3)
    inps = []
    for s, g in zip(starts, goals, strict=True):
        inp = ruckig.InputParameter(3)
        inp.current_position, inp.current_velocity = list(s[:3]), list(s[3:])
        inp.current_acceleration = [0.0, 0.0, 0.0]
        inp.target_position, inp.target_velocity = list(g[:3]), list(g[3:])
        inp.target_acceleration = [0.0, 0.0, 0.0]
        inp.max_velocity = [8.0, 8.0, 5.0]
        inp.max_acceleration = [6.0, 6.0, 4.0]
        inp.max_jerk = [30.0, 30.0, 20.0]
        inps.append(inp)

    def ruckig_calc(k: int) -> object:
        return otg.calculate(inps[k], traj)

    def fixed(k: int) -> object:
        return solve(bs[k][0], bs[k][1], veh, duration_s=tf_list[k])

    def free(k: int) -> object:
        return solve(bs[k][0], bs[k][1], veh)

    # The envelope (issue 8): ruckig's own limits as horizontal / vertical ones (ruckig's are
    # per axis: |vx|, |vy| <= 8, |vz| <= 5 m/s; |ax|, |ay| <= 6, |az| <= 4 m/s^2); on these
    # flights they bind on every problem. "loose": ten times wider, never binding (the cost
    # of checking the optimum against them).
    env = Limits(
        max_horizontal_speed_m_s=8.0,
        max_climb_speed_m_s=5.0,
        max_descent_speed_m_s=5.0,
        max_horizontal_acceleration_m_s2=6.0,
        max_up_acceleration_m_s2=4.0,
        max_down_acceleration_m_s2=4.0,
    )
    loose = Limits(**{k: 10.0 * v for k, v in env.items()})

    def free_env(k: int) -> object:
        return solve(bs[k][0], bs[k][1], veh, limits=env)

    def free_loose(k: int) -> object:
        return solve(bs[k][0], bs[k][1], veh, limits=loose)

    statuses = [free_env(k).status for k in range(K)]  # type: ignore[attr-defined]
    n_binding = statuses.count("limit_binding")

    sol = solve(bs[0][0], bs[0][1], veh, duration_s=tf_list[0])
    t1000 = np.linspace(0.0, sol.duration_s, 1000)
    samp = sol.trajectory.sample

    med = interleaved_medians(
        {
            "ruckig": (ruckig_calc, 2000),
            "fixed": (fixed, 1000),
            "free": (free, 300),
            "sample": (lambda _k: samp(t1000), 300),
            "free_env": (free_env, 20),
            "free_loose": (free_loose, 50),
        },
        reps,
    )
    t_ruckig, t_fixed, t_free, t_samp, t_env, t_loose = (
        med[k] / 1e3 for k in ("ruckig", "fixed", "free", "sample", "free_env", "free_loose")
    )
    rows: list[tuple[str, float, str, str]] = [  # (what, median, unit, target)
        ("ruckig `calculate()` (3 DoF, time-optimal)", t_ruckig, "µs", "baseline"),
        ("mavtraj `solve`, fixed duration", t_fixed, "µs", "≤ 1.0× ruckig"),
        ("mavtraj `solve`, free time", t_free, "µs", "≤ 5× ruckig"),
        ("`trajectory.sample`, 1000 points", t_samp, "µs", "≤ 50 µs"),
        (
            f"mavtraj `solve`, free time, envelope = ruckig's limits (binding on {n_binding}/{K})",
            t_env,
            "µs",
            "≤ 5× ruckig",
        ),
        ("mavtraj `solve`, free time, envelope 10× wider (not binding)", t_loose, "µs", "—"),
    ]

    n_tr = 200

    def transcription(k: int) -> object:
        return solve_transcription(
            list(starts[k]), list(goals[k]), 1.388, 0.08, 10.0, (0.0, 0.0, -9.81), tf_list[k], n_tr
        )

    transcription(0)  # warm-up
    t_tr = float(np.median([block_ns(transcription, 5) for _ in range(max(3, reps // 5))])) / 1e3
    rows.append((f"scipy direct transcription QP (N = {n_tr}, sparse KKT)", t_tr, "µs", "—"))

    sizes = [10**5] if args.quick else [10**5, 10**6]
    many_rates: list[tuple[str, float]] = []
    for n in sizes:
        idx = rng.integers(0, K, n)
        s_n, g_n, tf_n = starts[idx], goals[idx], tfs[idx] * rng.uniform(0.9, 1.1, n)
        solve_many(s_n[:1000], g_n[:1000], veh, duration_s=tf_n[:1000])  # warm-up
        times = []
        for _ in range(3 if n >= 10**6 else 5):
            t0 = time.perf_counter_ns()
            solve_many(s_n, g_n, veh, duration_s=tf_n)
            times.append(time.perf_counter_ns() - t0)
        many_rates.append(
            (f"`solve_many` fixed duration, N = {n:.0e}", n / (np.median(times) / 1e9))
        )
    n_free = 10**5 if not args.quick else 2 * 10**4
    idx = rng.integers(0, K, n_free)
    t0 = time.perf_counter_ns()
    solve_many(starts[idx], goals[idx], veh, duration_s=None)
    rate_free = n_free / ((time.perf_counter_ns() - t0) / 1e9)

    lines = [
        "| benchmark | median | vs ruckig | target |",
        "|---|---:|---:|---|",
    ]
    for what, val, unit, target in rows:
        ratio = val / t_ruckig
        lines.append(f"| {what} | {val:,.2f} {unit} | {ratio:,.2f}× | {target} |")
    for what, rate in many_rates:
        per = 1e6 / rate
        lines.append(
            f"| {what} | {rate:,.0f} solves/s ({per:.3f} µs each) "
            f"| {per / t_ruckig:.3f}× | ≥ 2,000,000/s |"
        )
    lines.append(
        f"| `solve_many` free time, N = {n_free:.0e} | {rate_free:,.0f} solves/s | "
        f"{1e6 / rate_free / t_ruckig:.3f}× | — |"
    )
    verdict = [
        f"- fixed `solve` / ruckig = {t_fixed / t_ruckig:.2f} (target ≤ 1.0): "
        + ("met" if t_fixed <= t_ruckig else "NOT met"),
        f"- free-time `solve` / ruckig = {t_free / t_ruckig:.2f} (target ≤ 5): "
        + ("met" if t_free <= 5 * t_ruckig else "NOT met"),
        f"- free-time `solve` with the envelope / ruckig = {t_env / t_ruckig:.0f} (target ≤ 5): "
        + ("met" if t_env <= 5 * t_ruckig else "NOT met"),
        f"- `solve_many` best rate {max(r for _, r in many_rates):,.0f}/s (target ≥ 2e6/s): "
        + ("met" if max(r for _, r in many_rates) >= 2e6 else "NOT met"),
        f"- sample 1000 points {t_samp:.1f} µs (target ≤ 50 µs): "
        + ("met" if t_samp <= 50 else "NOT met"),
    ]
    env = (
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"ruckig {getattr(ruckig, '__version__', '?')}; {platform.machine()} "
        f"({os.cpu_count()} CPUs visible, {pin}); OPENBLAS_CORETYPE="
        f"{os.environ.get('OPENBLAS_CORETYPE', '(unset)')} (left as set); "
        f"{'quick' if args.quick else 'full'} run, {reps} interleaved repetitions of blocks, "
        "medians; "
        f"{K} distinct pre-built problems cycled."
    )
    text = "\n".join([env, "", *lines, "", *verdict])
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

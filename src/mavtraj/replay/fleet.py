"""Fleet archives: many logs replayed in parallel, one table row per log and segment.

The same worker function runs on a local process pool (``--workers N``) or on a Dask cluster
(``--dask ADDRESS``, ``dask.distributed``, the optional ``fleet`` extra). A log that fails is a
row with its error, never the end of the run. Rows are sorted by file and segment, so both
back ends give the same table.
"""

from __future__ import annotations

import csv
import glob
import math
import multiprocessing
import statistics
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from mavtraj.errors import InvalidInputError
from mavtraj.replay.engine import ReplayOptions, replay_file

__all__ = ["COLUMNS", "aggregate", "expand_inputs", "replay_fleet", "replay_one", "write_table"]

COLUMNS = (
    "file",
    "format",
    "log_duration_s",
    "log_state_samples",
    "segment",
    "mode",
    "start_s",
    "end_s",
    "duration_s",
    "state_samples",
    "tracking_p50_m",
    "tracking_p95_m",
    "tracking_max_m",
    "optimum_duration_s",
    "effort_ratio",
    "watchdog_outcome",
    "watchdog_replans",
    "drag_kd_over_m_per_s",
    "warnings",
    "error",
)
_SUFFIXES = {".tlog", ".ulg", ".bin", ".log", ".csv"}


def expand_inputs(spec: str) -> list[Path]:
    """A folder (its log files, recursively), a glob, or one file -> sorted paths."""
    p = Path(spec)
    if p.is_dir():
        files = [q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in _SUFFIXES]
    elif any(c in spec for c in "*?["):
        files = [Path(q) for q in glob.glob(spec, recursive=True) if Path(q).is_file()]
    else:
        files = [p]
    if not files:
        raise InvalidInputError(f"no log files found for {spec!r}")
    return sorted(files)


def _r(x: Any, nd: int = 6) -> Any:
    return round(x, nd) if isinstance(x, float) and math.isfinite(x) else x


def replay_one(path: str, options: ReplayOptions) -> list[dict[str, Any]]:
    """Rows for one log; never raises (an error is a row)."""
    base: dict[str, Any] = dict.fromkeys(COLUMNS)
    base["file"] = path
    try:
        res = replay_file(path, options)
    except Exception as exc:  # the row says what went wrong; the fleet run goes on
        base["error"] = f"{type(exc).__name__}: {exc}"
        return [base]
    base.update(
        format=res["format"],
        log_duration_s=_r(res["duration_s"]),
        log_state_samples=res["state_samples"],
        warnings=len(res["warnings"]),
        drag_kd_over_m_per_s=_r((res.get("drag") or {}).get("kd_over_m_per_s")),
    )
    rows = []
    for i, seg in enumerate(res["segments"]):
        row = dict(base)
        trk = (seg.get("tracking") or {}).get("position_error_m") or {}
        wi = seg.get("what_if") or {}
        wd = seg.get("watchdog") or {}
        row.update(
            segment=i,
            mode=seg["mode"],
            start_s=_r(seg["start_s"]),
            end_s=_r(seg["end_s"]),
            duration_s=_r(seg["duration_s"]),
            state_samples=seg["state_samples"],
            tracking_p50_m=_r(trk.get("p50")),
            tracking_p95_m=_r(trk.get("p95")),
            tracking_max_m=_r(trk.get("max")),
            optimum_duration_s=_r(wi.get("optimum_duration_s")),
            effort_ratio=_r(wi.get("effort_ratio_flown_to_same_duration")),
            watchdog_outcome=wd.get("outcome"),
            watchdog_replans=wd.get("replans"),
        )
        rows.append(row)
    return rows or [base]


def _sorted(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return sorted(rows, key=lambda r: (r["file"], -1 if r["segment"] is None else r["segment"]))


def replay_fleet(
    paths: Sequence[Path],
    options: ReplayOptions,
    workers: int = 1,
    dask_address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    files = [str(p) for p in paths]
    rows: list[dict[str, Any]] = []
    if dask_address is not None:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise InvalidInputError(
                "--dask needs dask.distributed: pip install 'mavtraj[fleet]'"
            ) from None
        with Client(dask_address) as client:  # type: ignore[no-untyped-call]
            futures = client.map(replay_one, files, options=options, pure=False)
            for k, fut in enumerate(as_completed(futures), 1):  # type: ignore[no-untyped-call]
                rows.extend(fut.result())
                if progress is not None:
                    progress(k, len(files))
        return _sorted(rows)
    if workers < 1:
        raise InvalidInputError(f"--workers must be >= 1, got {workers}")
    if workers == 1:
        for k, f in enumerate(files, 1):
            rows.extend(replay_one(f, options))
            if progress is not None:
                progress(k, len(files))
        return _sorted(rows)
    ctx = multiprocessing.get_context(
        "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    )
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futs = [pool.submit(replay_one, f, options) for f in files]
        for k, fut in enumerate(futs, 1):
            rows.extend(fut.result())
            if progress is not None:
                progress(k, len(files))
    return _sorted(rows)


def write_table(rows: Sequence[dict[str, Any]], path: str | Path) -> None:
    try:
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(COLUMNS))
            w.writeheader()
            for r in rows:
                w.writerow({k: "" if r.get(k) is None else r[k] for k in COLUMNS})
    except OSError as exc:
        raise InvalidInputError(
            f"cannot write the fleet table {str(path)!r}: {exc.strerror}"
        ) from None


def aggregate(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    logs = sorted({r["file"] for r in rows})
    failed = sorted({r["file"] for r in rows if r["error"]})
    seg_rows = [r for r in rows if r["segment"] is not None]
    per_log: dict[str, float] = {}
    for r in rows:
        if r["log_duration_s"] is not None:
            per_log[r["file"]] = r["log_duration_s"]
    modes: dict[str, dict[str, Any]] = {}
    for r in seg_rows:
        m = modes.setdefault(r["mode"], {"segments": 0, "duration_s": 0.0, "_p95": []})
        m["segments"] += 1
        m["duration_s"] += r["duration_s"] or 0.0
        if r["tracking_p95_m"] is not None:
            m["_p95"].append(r["tracking_p95_m"])
    for m in modes.values():
        p = m.pop("_p95")
        m["duration_s"] = round(m["duration_s"], 6)
        m["median_tracking_p95_m"] = statistics.median(p) if p else None
    return {
        "logs": len(logs),
        "failed": len(failed),
        "failed_files": failed,
        "segments": len(seg_rows),
        "flight_time_s": round(sum(per_log.values()), 6),
        "modes": dict(sorted(modes.items())),
        "watchdog_outcomes": {
            k: sum(1 for r in seg_rows if r["watchdog_outcome"] == k)
            for k in sorted({str(r["watchdog_outcome"]) for r in seg_rows if r["watchdog_outcome"]})
        },
    }

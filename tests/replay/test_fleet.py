"""Fleet mode: a folder of mixed logs (one corrupt, one empty) on the process pool and on a Dask
LocalCluster gives the same table; a failing log is a row with its error."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from mavtraj.cli import main
from mavtraj.replay import ReplayOptions
from mavtraj.replay.fleet import COLUMNS, aggregate, expand_inputs, replay_fleet
from tests.replay.conftest import shared_log
from tests.replay.test_robustness import CSV_TEXT


@pytest.fixture
def archive(tmp_path: Path) -> Path:
    d = tmp_path / "archive"
    (d / "day2").mkdir(parents=True)
    shutil.copy(shared_log("pyulog_sample_ulg"), d / "px4_sample.ulg")
    shutil.copy(shared_log("dronekit_tlog"), d / "day2" / "copter.tlog")
    (d / "bench.csv").write_text(CSV_TEXT)
    (d / "broken.ulg").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))  # a PNG renamed .ulg
    (d / "day2" / "empty.tlog").write_bytes(b"")
    (d / "notes.txt").write_text("not a log, and not picked up by its suffix")
    return d


def test_expand_inputs(archive: Path) -> None:
    files = expand_inputs(str(archive))
    assert [f.name for f in files] == [
        "bench.csv",
        "broken.ulg",
        "copter.tlog",
        "empty.tlog",
        "px4_sample.ulg",
    ]
    assert [f.name for f in expand_inputs(str(archive / "*.ulg"))] == [
        "broken.ulg",
        "px4_sample.ulg",
    ]


def test_process_pool_and_dask_give_the_same_table(archive: Path) -> None:
    files = expand_inputs(str(archive))
    opts = ReplayOptions()
    serial = replay_fleet(files, opts, workers=1)
    pool = replay_fleet(files, opts, workers=2)
    assert pool == serial
    by_file: dict[str, list[dict[str, object]]] = {}
    for r in pool:
        by_file.setdefault(Path(str(r["file"])).name, []).append(r)
    assert "PNG image" in str(by_file["broken.ulg"][0]["error"])
    assert "empty file" in str(by_file["empty.tlog"][0]["error"])
    assert [r["mode"] for r in by_file["px4_sample.ulg"]] == [
        "AUTO.LOITER",
        "AUTO.TAKEOFF",
        "AUTO.LOITER",
        "AUTO.RTL",
        "AUTO.LOITER",
    ]
    assert all(r["error"] is None for r in by_file["copter.tlog"])
    agg = aggregate(pool)
    assert agg["logs"] == 5 and agg["failed"] == 2

    distributed = pytest.importorskip("distributed", reason="the 'fleet' extra is not installed")
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        dashboard_address=None,
        scheduler_port=0,
    ) as cluster:
        on_dask = replay_fleet(files, opts, dask_address=cluster.scheduler_address)
    assert on_dask == pool


def test_cli_fleet_writes_the_table(archive: Path, tmp_path: Path) -> None:
    table = tmp_path / "table.csv"
    report = tmp_path / "agg.json"
    rc = main(
        [
            "replay",
            str(archive),
            "--workers",
            "2",
            "--table",
            str(table),
            "--report",
            str(report),
            "--no-progress",
        ]
    )
    assert rc == 1  # two logs failed; the others are in the table
    with open(table, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(COLUMNS)
    errors = {Path(r["file"]).name: r["error"] for r in rows if r["error"]}
    assert sorted(errors) == ["broken.ulg", "empty.tlog"]
    assert sum(1 for r in rows if Path(r["file"]).name == "copter.tlog") == 5
    assert report.read_text().startswith("{")


def test_bad_worker_count_is_a_clear_error(
    archive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["replay", str(archive), "--workers", "0", "--no-progress"])
    assert rc == 2
    assert "--workers must be >= 1, got 0" in capsys.readouterr().err


def test_one_log_flags_are_refused_for_a_fleet(
    archive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["replay", str(archive), "--plot", "x.png", "--no-progress"])
    assert rc == 2
    assert "--plot applies to one log" in capsys.readouterr().err

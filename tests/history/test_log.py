"""The execution log: round trips, summaries, versions, and crash safety under kill -9."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from graspd.errors import InputError
from graspd.history.log import ExecutionLog, default_path
from graspd.history.schema import SCHEMA_VERSION


def row(verdict: str = "held", obj: str = "box", source: str = "trials", **extra: object
        ) -> dict[str, object]:
    r: dict[str, object] = {
        "source": source, "frame_id": 7, "object": obj, "rank": 1, "kind": "triplet",
        "source_index": 3, "thumb": 2, "spread_deg": 41.5, "extensions": [101.0, 99.5, 100.2],
        "fl": 0.1, "fe": 2.0, "cd": 3.5, "q": 0.42, "epsilon": 0.12, "tolerance_mm": 4.0,
        "features": {"Q": 0.42}, "planned_contacts": [[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]],
        "actual_contacts": [{"finger": 1, "point_mm": [0.1, 1.0], "normal": [1.0, 0.0],
                             "normal_n": 6.0, "tangential_n": 0.5}],
        "mu": 0.5, "pose_error": {"x_mm": 1.0, "y_mm": -0.5, "theta_deg": 0.2},
        "timings": {"CLOSING": 812.0}, "positions": {"F1": 60.0}, "strains": {"F1": 90},
        "verdict": verdict, "reason": None if verdict == "held" else "grip lost", "seed": 11}
    r.update(extra)
    return r


def test_a_row_round_trips_with_its_json_columns(tmp_path: Path) -> None:
    with ExecutionLog(tmp_path / "h.sqlite3") as log:
        written = row()
        rid = log.record(written)
        (back,) = log.rows()
    assert back["id"] == rid
    assert back["time_utc"].endswith("+00:00")
    for key, value in written.items():
        assert back[key] == value, key


def test_summary_by_object_source_and_verdict(tmp_path: Path) -> None:
    with ExecutionLog(tmp_path / "h.sqlite3") as log:
        for v, o, s in [("held", "box", "trials"), ("dropped", "box", "trials"),
                        ("held", "nut", "daemon"), ("failed", "nut", "demo")]:
            log.record(row(v, o, s))
        summary = log.summary()
        assert [r["verdict"] for r in log.rows(last=2)] == ["held", "failed"]
        assert [r["object"] for r in log.rows(source="trials")] == ["box", "box"]
    assert summary["executions"] == 4
    assert summary["by_verdict"] == {"held": 2, "dropped": 1, "failed": 1}
    assert summary["by_object"]["box"] == {"executions": 2, "held": 1, "success": 0.5}
    assert summary["by_source"]["daemon"]["success"] == 1.0


def test_a_bad_verdict_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    with ExecutionLog(tmp_path / "h.sqlite3") as log:
        with pytest.raises(ValueError, match="verdict"):
            log.record(row("maybe"))
        assert log.count() == 0


def test_a_newer_schema_or_a_foreign_file_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "h.sqlite3"
    ExecutionLog(path).close()
    with sqlite3.connect(path) as db:
        db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'",
                   (str(SCHEMA_VERSION + 1),))
    with pytest.raises(InputError, match="schema version"):
        ExecutionLog(path)
    junk = tmp_path / "junk.sqlite3"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(InputError, match="not a graspd log"):
        ExecutionLog(junk)
    with pytest.raises(InputError, match="no log"):
        ExecutionLog(tmp_path / "missing.sqlite3", create=False)


def test_default_path_follows_the_state_directory(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("STATE_DIRECTORY", "/var/lib/graspd")
    assert default_path() == Path("/var/lib/graspd/history.sqlite3")
    monkeypatch.delenv("STATE_DIRECTORY")
    monkeypatch.setenv("XDG_STATE_HOME", "/home/u/.state")
    assert default_path() == Path("/home/u/.state/graspd/history.sqlite3")


WRITER = """
import sys
from graspd.history.log import ExecutionLog
sys.path.insert(0, sys.argv[2])
from test_log import row
log = ExecutionLog(sys.argv[1])
n = 0
while True:
    log.record(row("held" if n % 2 else "dropped", obj=f"object {n}"))
    n += 1
    print(n, flush=True)
"""


@pytest.mark.subprocess
def test_kill_9_during_writes_loses_at_most_the_row_in_flight(tmp_path: Path) -> None:
    """A writer inserting as fast as it can is killed with SIGKILL after it has reported
    200 commits; the file then passes integrity_check and holds every reported row (and at
    most the one in flight besides), each complete."""
    path = tmp_path / "h.sqlite3"
    env = dict(os.environ)
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path),
                             str(Path(__file__).parent)], stdout=subprocess.PIPE, text=True,
                            env=env)
    assert proc.stdout is not None
    reported = 0
    for line in proc.stdout:
        reported = int(line)
        if reported >= 200:
            proc.send_signal(signal.SIGKILL)
            break
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    for line in proc.stdout:  # lines already in the pipe when it died
        reported = int(line)
    with ExecutionLog(path, create=False) as log:
        assert log.integrity() == "ok"
        rows = log.rows()
    assert reported <= len(rows) <= reported + 1
    assert [r["object"] for r in rows] == [f"object {n}" for n in range(len(rows))]
    assert all(r["actual_contacts"][0]["normal_n"] == 6.0 for r in rows)


def test_every_column_is_documented() -> None:
    from graspd.history.schema import COLUMNS

    doc = (Path(__file__).parents[2] / "docs" / "history.md").read_text()
    assert f"schema version {SCHEMA_VERSION}" in doc
    for name, _, _ in COLUMNS:
        assert f"| `{name}` |" in doc, name


@pytest.mark.parametrize(("durable", "level"), [(True, 2), (False, 1)])  # FULL 2, NORMAL 1
def test_the_log_syncs_every_commit_unless_told_it_can_be_made_again(
        tmp_path: Path, durable: bool, level: int) -> None:
    with ExecutionLog(tmp_path / "h.sqlite3", durable=durable) as log:
        assert log._db.execute("PRAGMA synchronous").fetchone()[0] == level
        assert log._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"

"""Trials: deterministic under a seed, the same executor verdicts, the log filled, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from graspd.cli.main import main
from graspd.config import load_config
from graspd.history.log import ExecutionLog
from graspd.trials.pool import plan_of_work, run_trials, summary
from graspd.trials.run import TrialSpec, run_trial


def without_time(row: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in row.items() if k != "time_utc"}


def test_a_trial_is_a_pure_function_of_its_spec() -> None:
    cfg = load_config(None)
    spec = TrialSpec("rectangle", 1, 2.0, 2.0, 1234)
    a, b = run_trial(cfg, spec), run_trial(cfg, spec)
    assert a is not None and b is not None
    assert without_time(a) == without_time(b)
    assert a["verdict"] == "held" and a["source"] == "trials" and a["seed"] == 1234
    # Simulated durations: the arm's 1.3 s approach is there, though no step slept.
    assert a["timings"]["APPROACHING"] > 1000.0
    assert len(a["actual_contacts"]) == 3 and a["mu"] == 0.5
    assert run_trial(cfg, TrialSpec("rectangle", 99, 0.0, 0.0, 1)) is None  # no such rank


def test_far_off_the_plan_the_executor_says_why() -> None:
    """With the palm over 100 mm off (sd 150 mm), the fingers do not find the 110 x 60 mm
    rectangle where the plan put it: the executor's contact check fails the grasp."""
    cfg = load_config(None)
    row = run_trial(cfg, TrialSpec("rectangle", 1, 150.0, 0.0, 8))
    assert row is not None
    e = row["pose_error"]
    assert (e["x_mm"] ** 2 + e["y_mm"] ** 2) ** 0.5 > 100.0
    assert row["verdict"] == "failed" and "contacts do not match the plan" in row["reason"]


def test_seeds_follow_the_plan_of_work_not_the_order_of_execution() -> None:
    a = plan_of_work(["rectangle", "nut"], 2, 3, [(0.0, 0.0), (2.0, 2.0)], 5)
    b = plan_of_work(["rectangle"], 2, 3, [(0.0, 0.0), (2.0, 2.0)], 5)
    assert len(a) == 2 * 2 * 2 * 3 and a[: len(b)] == b
    assert len({s.seed for s in a}) == len(a)


@pytest.mark.subprocess
def test_a_pool_run_matches_the_serial_one_and_fills_the_log(tmp_path: Path) -> None:
    cfg = load_config(None)
    specs = plan_of_work(["rectangle"], 1, 3, [(1.0, 1.0)], 3)
    serial = run_trials(cfg, specs, jobs=1)
    with ExecutionLog(tmp_path / "h.sqlite3") as log:
        pooled = run_trials(cfg, specs, jobs=2, log=log)
        assert log.count() == 3
    key = lambda r: r["seed"]  # noqa: E731
    assert [without_time(r) for r in sorted(serial.rows, key=key)] == [
        without_time(r) for r in sorted(pooled.rows, key=key)]
    s = summary(cfg, serial)
    assert s["trials"] == 3 and s["success_by_noise_rank"]["1 mm / 1 deg"]["1"] == pytest.approx(
        sum(r["verdict"] == "held" for r in serial.rows) / 3)


def test_the_command_prints_tables_and_writes_json(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["trials", "--samples", "rectangle", "--ranks", "1", "--n", "2",
                 "--pose-noise-mm", "0,1", "--jobs", "1", "--db", str(tmp_path / "t.sqlite3"),
                 "--json", str(tmp_path / "t.json")])
    out, err = capsys.readouterr()
    assert code == 0
    assert "success by noise" in out and "rank-1 success if ranked by" in out
    assert "trials/s" in err
    figures = json.loads((tmp_path / "t.json").read_text())
    assert figures["trials"] == 4 and set(figures["success_by_noise_rank"]) == {
        "0 mm / 0 deg", "1 mm / 1 deg"}
    assert main(["trials", "--samples", "nope"]) == 1
    assert "unknown sample" in capsys.readouterr().err

"""``graspd history`` and ``graspd learn`` on a log with known contents; the learned policy
then ranks and annotates a real plan."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers.learn_helpers import synthetic_log

from graspd.cli.main import main
from graspd.config import load_config
from graspd.history.log import ExecutionLog
from graspd.samples import load_sample


def fill(path: Path) -> int:
    with ExecutionLog(path) as log:
        rows = synthetic_log()
        for r in rows:
            log.record({**r, "source": "trials", "rank": r["source_index"]})
    return len(rows)


def test_history_summarises_by_object_source_and_verdict(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    n = fill(tmp_path / "h.sqlite3")
    assert main(["history", "--db", str(tmp_path / "h.sqlite3"), "--json", "--last", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    s = out["summary"]
    assert s["executions"] == n == sum(s["by_verdict"].values())
    assert sorted(s["by_object"]) == ["o0", "o1", "o2", "o3"]
    assert s["by_source"]["trials"]["executions"] == n
    assert [r["id"] for r in out["rows"]] == [n - 2, n - 1, n]
    assert main(["history", "--db", str(tmp_path / "h.sqlite3")]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"{n} executions: ") and "by object:" in text


def test_history_of_a_missing_log_is_a_one_line_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["history", "--db", str(tmp_path / "none.sqlite3")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("graspd: error: history: no log") and err.count("\n") == 1


def test_learn_writes_a_model_the_planner_uses(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    fill(tmp_path / "h.sqlite3")
    cfg_path = tmp_path / "graspd.toml"
    cfg_path.write_text("# my settings\n[planner]\nbeta_deg = 15.0  # keep\n")
    assert main(["learn", "--db", str(tmp_path / "h.sqlite3"), "--write", str(cfg_path),
                 "--json", str(tmp_path / "learn.json")]) == 0
    out = capsys.readouterr().out
    assert "leave-objects-out log-loss" in out and "tolerance_mm" in out
    text = cfg_path.read_text()
    assert "# my settings" in text and "# keep" in text
    cfg = load_config(cfg_path)
    assert cfg.ranking.policy == "learned"
    figures = json.loads((tmp_path / "learn.json").read_text())
    assert figures["model"]["weights"] == pytest.approx(cfg.ranking.weights, abs=1e-6)

    from graspd.planner.pipeline import plan_image

    grey, mm_per_px = load_sample("rectangle")
    cfg = load_config(cfg_path, {"calibration.mm_per_px": mm_per_px})
    plan = plan_image(grey, cfg).to_json()
    usable = [c for c in plan["configurations"] if c["rank"] >= 1]
    assert usable and all(0.0 <= c["predicted_success"] <= 1.0 for c in usable)
    p = [c["predicted_success"] for c in usable]
    assert p == sorted(p, reverse=True)  # the learned policy ranks by it

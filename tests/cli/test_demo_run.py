"""``graspd demo``: every step printed, the verdict, the picture, the exit status."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import cv2
import pytest
from helpers.daemon_helpers import oracle_plan

from graspd import logs
from graspd.cli.commands.demo import DEMO_OVERRIDES, demo
from graspd.config import load_config

STEP = re.compile(r"^\[ *\d+ ms\]   (PRESHAPING|APPROACHING|CLOSING|HOLDING|LIFTING|RELEASING) ")


@pytest.mark.pty
@pytest.mark.slow
@pytest.mark.parametrize("model", ["bh8-262", "bh8-280"])
async def test_demo_holds_the_object_and_says_so(model: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    cfg = load_config(None, {**DEMO_OVERRIDES, "hand.model": model, "hand.sim.speed": 25.0,
                             "hand.can.wake_time_s": 0.1, "hand.serial.baud": 115200,
                             "scene.sample": "rectangle", "arm.speed_mm_s": 3000.0,
                             "executor.settle_s": 0.05})
    out = tmp_path / "demo.png"
    logs.setup("info", json_lines=True, stream=sys.__stderr__)
    assert await demo(cfg, out=str(out), plan_function=oracle_plan) == 0
    lines = capsys.readouterr().out.splitlines()
    steps = [m.group(1) for ln in lines if (m := STEP.match(ln))]
    assert steps == ["PRESHAPING", "APPROACHING", "CLOSING", "HOLDING", "LIFTING", "RELEASING"]
    assert any(re.search(rf"\] hand: {model} fake initialised in \d+ ms$", ln) for ln in lines)
    fingers = [ln for ln in lines if re.search(r"    F[123]: (contact|stall) at ", ln)]
    assert len(fingers) == 3
    assert re.search(r"verdict: held \(rectangle lifted 60 mm off the table\)$", lines[-1])
    picture = cv2.imread(str(out))
    assert picture is not None and picture.shape == (480, 640, 3)


@pytest.mark.slow
@pytest.mark.subprocess
def test_demo_command_exit_status_matches_its_verdict(tmp_path: Path) -> None:
    """The real command with the real planner: whatever it finds, status and verdict agree."""
    out = tmp_path / "d.png"
    fast = tmp_path / "fast.toml"  # a quick arm and line: the same job in a fifth of the time
    fast.write_text("[arm]\nspeed_mm_s = 3000.0\nturn_speed_deg_s = 3600.0\n"
                    "[executor]\nsettle_s = 0.05\n[hand.serial]\nbaud = 115200\n")
    proc = subprocess.run([sys.executable, "-m", "graspd", "demo", "--hand", "bh8-262",
                           "--speed", "20", "--out", str(out), "--config", str(fast)],
                          capture_output=True, text=True, timeout=120)
    last = proc.stdout.strip().splitlines()[-1]
    assert re.match(r"^\[ *\d+ ms\] verdict: (held|dropped|failed)", last), proc.stdout
    assert (proc.returncode == 0) == (" verdict: held" in last)
    assert "Traceback" not in proc.stderr
    assert out.exists()


def test_demo_rejects_an_unknown_sample(capsys: pytest.CaptureFixture[str]) -> None:
    from graspd.cli.main import main

    with pytest.raises(SystemExit) as e:
        main(["demo", "--sample", "teapot"])
    assert e.value.code == 2
    assert "invalid choice: 'teapot'" in capsys.readouterr().err

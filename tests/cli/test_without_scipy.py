"""graspd runs without scipy (only the tests use it: it is in the ``dev`` extra, not a dependency).

Each command runs in a fresh interpreter whose import system refuses scipy, as an install
without it would: a meta-path finder first in line raises ModuleNotFoundError for it.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.subprocess

WITHOUT_SCIPY = """
import sys

class NoScipy:
    def find_spec(self, name, path=None, target=None):
        if name == "scipy" or name.startswith("scipy."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, NoScipy())
if sys.argv[1:] == ["--import-scipy"]:
    import scipy  # noqa: F401
from graspd.cli.main import main
status = main(sys.argv[1:])
assert not any(m == "scipy" or m.startswith("scipy.") for m in sys.modules)
sys.exit(status)
"""


def graspd(*args: str, blocked: bool = True) -> subprocess.CompletedProcess[str]:
    command = ["-c", WITHOUT_SCIPY] if blocked else ["-m", "graspd"]
    return subprocess.run([sys.executable, *command, *args], capture_output=True, text=True,
                          timeout=120)


def test_the_blocker_refuses_scipy() -> None:
    proc = graspd("--import-scipy")
    assert proc.returncode == 1
    assert "ModuleNotFoundError: No module named 'scipy'" in proc.stderr


def _plan(proc: subprocess.CompletedProcess[str]) -> dict[str, object]:
    assert proc.returncode == 0, proc.stderr
    plan: dict[str, object] = json.loads(proc.stdout)
    plan.pop("timings_ms", None)
    return plan


def test_plan_without_scipy_is_the_plan_with_it() -> None:
    plan = _plan(graspd("plan", "--sample", "nut", "--json"))
    assert plan["configurations"]
    assert plan == _plan(graspd("plan", "--sample", "nut", "--json", blocked=False))


@pytest.mark.slow
def test_demo_without_scipy_runs_to_a_verdict(tmp_path: Path) -> None:
    fast = tmp_path / "fast.toml"  # a quick arm: the same job in a fraction of the time
    fast.write_text("[arm]\nspeed_mm_s = 3000.0\nturn_speed_deg_s = 3600.0\n"
                    "[executor]\nsettle_s = 0.05\n")
    out = tmp_path / "demo.png"
    proc = graspd("demo", "--hand", "bh8-280", "--sample", "rectangle", "--speed", "20",
                  "--config", str(fast), "--out", str(out))
    last = proc.stdout.strip().splitlines()[-1]
    assert re.match(r"^\[ *\d+ ms\] verdict: (held|dropped|failed)", last), proc.stdout
    assert (proc.returncode == 0) == (" verdict: held" in last), proc.stderr
    assert "Traceback" not in proc.stderr
    assert out.exists()

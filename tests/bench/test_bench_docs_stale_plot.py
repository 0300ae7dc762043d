"""scripts/bench_docs.py refuses to renew the tables and leave the scaling plot stale."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_docs.py"


# The script run with matplotlib hidden (whether or not this venv has it): find_spec is None.
WITHOUT_MATPLOTLIB = ("import runpy, sys; sys.modules['matplotlib'] = None; "
                      f"runpy.run_path({str(SCRIPT)!r}, run_name='__main__')")


@pytest.mark.subprocess
def test_without_matplotlib_the_script_refuses_before_measuring() -> None:
    docs = SCRIPT.parent.parent / "docs"
    before = {p.name: p.stat().st_mtime_ns for p in docs.glob("bench*")}
    proc = subprocess.run([sys.executable, "-c", WITHOUT_MATPLOTLIB], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        f"bench_docs: matplotlib is missing, so {docs / 'bench-scaling.png'} cannot be renewed "
        "with the tables; pip install 'graspd[plot]' and run again"]
    assert {p.name: p.stat().st_mtime_ns for p in docs.glob("bench*")} == before

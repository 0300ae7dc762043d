"""The marker check of tests/conftest.py: an unmarked test that opens a pty or a process fails."""

from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.subprocess

INNER = '''
import os
import subprocess
import sys

import pytest


def _pty():
    for fd in os.openpty():
        os.close(fd)


def test_unmarked_pty():
    _pty()


@pytest.mark.pty
def test_marked_pty():
    _pty()


def test_unmarked_process():
    subprocess.run([sys.executable, "-c", "pass"], check=True)


def test_nothing():
    pass
'''


def test_an_unmarked_pty_or_process_fails_and_a_marked_one_passes(
        pytester: pytest.Pytester) -> None:
    pytester.makeconftest((Path(__file__).parent / "conftest.py").read_text(encoding="utf-8"))
    pytester.makeini("[pytest]\nmarkers =\n    pty: x\n    subprocess: x\n    slow: x\n")
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--strict-markers")
    result.assert_outcomes(passed=2, failed=2)
    result.stdout.fnmatch_lines([
        "*test_unmarked_pty uses pty but is not marked @pytest.mark.pty*",
        "*test_unmarked_process uses subprocess but is not marked @pytest.mark.subprocess*",
    ])

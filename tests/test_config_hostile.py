"""Hostile and careless config files: one-line ConfigErrors naming the key, never a traceback,
never a hang on a FIFO or a read without end."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from graspd.config import load_config
from graspd.errors import ConfigError


@pytest.mark.parametrize(("text", "message"), [
    ("[vision]\nmax_image_px = " + "9" * 5000, "a number is too long"),
    ("x = " + "[" * 3000 + "]" * 3000, "nested too deeply"),
    ("[executor]\nsettle_s = " + "9" * 400, "executor.settle_s is too large for a number"),
    ("[vision]\nmax_image_px = " + "9" * 400, "vision.max_image_px = 99999"),
    ("[calibration]\norigin_px = []", "calibration.origin_px must have 2 elements, not 0"),
    ("[scene]\nplace_mm = [10.0]", "scene.place_mm must have 0 or 2 elements, not 1"),
    ("[arm]\nhome_mm = [1.0, 2.0, 3.0, 4.0, 5.0]", "arm.home_mm must have 3 elements, not 5"),
    ("[calibration]\nhomography = [[1.0, 0.0, 0.0], [0.0, 1.0]]",
     "calibration.homography must have 0 or 3 elements, not 2"),
    ("[calibration]\nhomography = [[1.0, 0.0, 0.0], [0.0, 1.0], [0.0, 0.0, 1.0]]",
     "calibration.homography must be 3 rows of 3 numbers, not rows of 3, 2, 3"),
    ("[calibration]\nhomography = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, inf]]",
     r"calibration.homography\[2\]\[2\] must be finite"),
    ('[daemon]\nsocket = "/tmp/a\\u0000b"', "daemon.socket must not contain a NUL"),
])
def test_bad_values_are_one_line_errors_naming_the_key(tmp_path: Path, text: str,
                                                       message: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as err:
        load_config(path)
    assert "\n" not in str(err.value) and len(str(err.value)) < 200


def test_a_fifo_is_refused_not_waited_on(tmp_path: Path) -> None:
    fifo = tmp_path / "c.toml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        load_config(fifo)


def test_a_config_over_the_size_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("# padding\n" * 200_000)
    with pytest.raises(ConfigError, match="over the 1048576-byte limit"):
        load_config(path)


@pytest.mark.subprocess
def test_config_dev_zero_under_a_memory_limit_is_a_one_line_error() -> None:
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (3 << 29, 3 << 29));"
            "from graspd.cli.main import main; sys.exit(main(['plan', '--sample', 'disk', "
            "'--config', '/dev/zero']))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode != 0
    assert "Traceback" not in run.stderr
    assert run.stderr.strip().splitlines() == [
        "graspd: error: config: /dev/zero is not a regular file (a FIFO, socket or device)"]

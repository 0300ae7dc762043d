"""Durable replaces: fsync'd file and directory, old contents kept when anything fails."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from graspd.calibration import Calibration
from graspd.config import files
from graspd.config.files import write_atomic
from graspd.draw.plan import write_annotated
from graspd.errors import InputError
from graspd.plan import Plan


def test_a_replace_fsyncs_the_file_and_then_its_directory(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    target = tmp_path / "cfg.toml"
    target.write_text("old")
    target.chmod(0o600)
    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append("dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        real_fsync(fd)

    monkeypatch.setattr(files.os, "fsync", fsync)
    write_atomic(target, "new", "test")
    assert target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    assert synced == ["file", "dir"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    target = tmp_path / "plan.png"
    target.write_bytes(b"old picture")

    def fsync(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", fsync)
    with pytest.raises(InputError, match=r"annotate: cannot write .*No space left on device"):
        write_annotated(target, np.zeros((8, 8), np.uint8),
                        Plan(Calibration(np.eye(3), 1.0), 8, 8))
    assert target.read_bytes() == b"old picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.png"]


def test_writing_into_a_missing_directory_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"bench: cannot write .*No such file or directory"):
        write_atomic(tmp_path / "nope" / "b.json", "{}", "bench")

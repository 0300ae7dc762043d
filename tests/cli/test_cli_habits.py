"""Command-line habits: NO_COLOR, --version, quiet closed pipes, help texts, config check."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest

from graspd import __version__
from graspd.cli import ctl
from graspd.cli.main import build_parser, main
from graspd.errors import did_you_mean
from graspd.logs import use_colour


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_no_color_turns_colours_off() -> None:
    assert use_colour(Tty(), {}) is True
    assert use_colour(Tty(), {"NO_COLOR": "1"}) is False
    assert use_colour(io.StringIO(), {}) is False


def test_graspctl_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        ctl.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out == f"graspctl {__version__}\n"


@pytest.mark.subprocess
def test_output_into_a_closed_pipe_ends_quietly() -> None:
    """``graspd plan --json | head -c 1``: the reader leaves; no traceback, status 141."""
    proc = subprocess.Popen([sys.executable, "-m", "graspd", "plan", "--sample", "ring",
                             "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.read(1) == b"{"
    proc.stdout.close()  # the plan JSON is far larger than a pipe's buffer
    err = proc.stderr.read().decode()
    assert proc.wait(60) == 141 and "Traceback" not in err and "BrokenPipe" not in err


def test_every_help_has_a_description_exit_status_and_examples() -> None:
    parser = build_parser()
    helps = {"graspd": parser.format_help()}
    sub = next(a for a in parser._actions if hasattr(a, "choices") and a.choices)
    for name, p in sub.choices.items():  # type: ignore[union-attr]
        helps[name] = p.format_help()
        assert p.description, name
    helps["graspctl"] = ctl.build_parser().format_help()
    for name, text in helps.items():
        assert "exit status:" in text and "examples:" in text, name


def test_config_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = Path(__file__).resolve().parents[2] / "config" / "demo.toml"
    assert main(["config", "check", str(good)]) == 0
    assert capsys.readouterr().out == f"{good}: valid\n"
    bad = tmp_path / "bad.toml"
    bad.write_text('[camera]\nsource = "scene"\nrate_hz = -1\n')
    assert main(["config", "check", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("graspd: error: ") and "rate_hz" in err and err.count("\n") == 1


def test_did_you_mean() -> None:
    assert did_you_mean("scisors", ["nut", "scissors"]) == " (did you mean 'scissors'?)"
    assert did_you_mean("zzz", ["nut", "scissors"]) == ""

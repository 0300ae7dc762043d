"""The ``graspd`` command line: sub-commands, and one-line errors instead of tracebacks."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from graspd import __version__
from graspd.errors import GraspdError

# Sub-command modules under graspd.cli.commands, in the order ``graspd --help`` lists them.
COMMANDS = ("plan", "demo", "run", "fake_hand", "calibrate", "bench", "history", "learn",
            "trials")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspd",
        description="Vision-guided grasp planning and execution for the Barrett Hand.")
    parser.add_argument("--version", action="version", version=f"graspd {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:  # each module imports its heavy dependencies only when it runs
        importlib.import_module(f"graspd.cli.commands.{name}").add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GraspdError as err:
        print(f"graspd: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

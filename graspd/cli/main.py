"""The ``graspd`` command line: sub-commands, and one-line errors instead of tracebacks."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from graspd import __version__
from graspd.cli import helptext, pipes
from graspd.errors import GraspdError

# Sub-command modules under graspd.cli.commands, in the order ``graspd --help`` lists them.
COMMANDS = ("plan", "demo", "run", "view", "metrics", "ros_bridge", "config", "fake_hand",
            "calibrate", "bench", "history", "learn", "trials")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspd",
        description="Vision-guided grasp planning and execution for the Barrett Hand.",
        epilog=helptext.MAIN, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"graspd {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:  # each module imports its heavy dependencies only when it runs
        importlib.import_module(f"graspd.cli.commands.{name}").add_parser(sub)
    for name, p in sub.choices.items():
        if p.epilog is None and name in helptext.EPILOGS:
            p.epilog = helptext.EPILOGS[name]
            p.formatter_class = argparse.RawDescriptionHelpFormatter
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
    except BrokenPipeError:
        return pipes.stdout_closed()


if __name__ == "__main__":
    sys.exit(main())

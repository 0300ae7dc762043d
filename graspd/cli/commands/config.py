"""``graspd config check FILE`` / ``graspd config show``: validate or print a configuration."""

from __future__ import annotations

import argparse
from typing import Any

from graspd.config import load_config, render_toml


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "config", help="check a configuration file, or print every key",
        description="check FILE: load FILE as graspd does (strictly: unknown keys, wrong types "
                    "and values out of range are errors) and say whether it is valid. show: "
                    "print every key with its value, default, unit and range.")
    what = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    c = what.add_parser("check", help="validate a config file")
    c.add_argument("file", metavar="FILE", help="TOML config file")
    s = what.add_parser("show", help="print the whole configuration as TOML")
    s.add_argument("--config", metavar="F", help="apply this file over the defaults")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.action == "check":
        load_config(args.file)  # a ConfigError is the one-line answer
        print(f"{args.file}: valid")
        return 0
    cfg: Any = load_config(args.config)
    print(render_toml(cfg), end="")
    return 0

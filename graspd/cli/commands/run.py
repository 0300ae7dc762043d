"""``graspd run [--config F] [--socket PATH]``: the daemon (what the systemd unit starts)."""

from __future__ import annotations

import argparse
import asyncio
from typing import Any

from graspd import logs
from graspd.config import load_config
from graspd.daemon.service import Service


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "run", help="run the daemon (control socket, planner, hand)",
        description="Serve the control socket, plan on the camera's frames and execute grasps. "
                    "Stops cleanly (hand stopped) on SIGTERM or SIGINT.")
    add_config_args(p, "default: built-in defaults")
    p.set_defaults(func=run)


def add_config_args(p: argparse.ArgumentParser, config_help: str) -> None:
    """--config, --socket and --log-level, as the daemon and the bridge take them."""
    p.add_argument("--config", help=f"TOML config ({config_help})")
    p.add_argument("--socket", help="control socket path (overrides daemon.socket)")
    p.add_argument("--log-level", choices=("debug", "info", "warning", "error"),
                   help="overrides daemon.log_level")


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    logs.setup(args.log_level or cfg.daemon.log_level)
    return asyncio.run(Service(cfg, socket_override=args.socket).run())

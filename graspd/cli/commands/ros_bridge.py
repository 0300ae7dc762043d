"""``graspd ros-bridge [--config F] [--socket P]``: the daemon as a ROS 2 node.

A separate process and a client of the control socket (the daemon stays ROS-free); its
topics, services and QoS are listed in :mod:`graspd.ros.node`. Needs rclpy: the
``graspd[ros]`` extra or a sourced ROS 2 installation; without it, one line says how to get it.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from graspd import logs
from graspd.cli.commands.run import add_config_args
from graspd.config import load_config


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "ros-bridge", help="publish the daemon to ROS 2 (joint_states, services, markers)",
        description="Connect to the daemon's control socket and serve it as a ROS 2 node: "
                    "joint_states, diagnostics, plan markers, the annotated image, state and "
                    "action topics; Trigger services initialize, open, stop, estop, reset, "
                    "plan, execute_best, execute_rank_N. Reconnects by itself and never "
                    "replays a command.")
    add_config_args(p, "[ros], daemon.socket, [calibration]")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from graspd.ros.node import Bridge  # imports rclpy only when run

    cfg = load_config(args.config)
    socket = args.socket or os.path.expandvars(os.path.expanduser(cfg.daemon.socket))
    bridge = Bridge(cfg, socket)  # says how to install rclpy when it is missing
    logs.setup(args.log_level or cfg.daemon.log_level)
    return bridge.run()

"""``graspd view``: the live page (a client of the control socket, on 127.0.0.1)."""

from __future__ import annotations

import argparse
import asyncio
import os
from pathlib import Path
from typing import Any

from graspd import logs
from graspd.config import load_config
from graspd.daemon.service import socket_path

EPILOG = """\
access: motion (execute, open, reset) needs the token the view writes to --token-file (mode
0640, so the operator group can read it); stop and E-stop do not. Every POST must come from
the page itself (same origin). Open the page with the token in the fragment, e.g.
  xdg-open "http://127.0.0.1:8470/#token=$(cat ~/.graspd/view.token)"

exit status: 0 stopped by SIGTERM/SIGINT, 1 bad config or the port is taken.

examples:
  graspd run --config config/demo.toml &      # the daemon on the fake hand
  graspd view --config config/demo.toml       # then open http://127.0.0.1:8470/
  graspd view --socket /run/graspd/graspd.sock --port 9000
"""


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "view", help="serve a live page of the daemon (frame, plan, hand, buttons)",
        description="Serve one live page on 127.0.0.1: the camera frame with the plan drawn, "
                    "the executor state and action timeline, the ranked configurations, the "
                    "hand's joints and strain, and buttons (plan, execute, open, stop, reset, "
                    "E-stop). A client of the daemon's control socket.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_server_args(p, "view")
    p.add_argument("--token-file", help="where to write the operator token (view.token_file, "
                                        "default ~/.graspd/view.token)")
    p.set_defaults(func=run)


def add_server_args(p: argparse.ArgumentParser, section: str) -> None:
    """The options every socket client that serves HTTP has (view, metrics); each overrides
    its key of the config's ``[section]``."""
    p.add_argument("--config", help="TOML config (daemon.socket and [" + section + "])")
    p.add_argument("--socket", help="control socket path (overrides daemon.socket)")
    p.add_argument("--host", help=f"address to bind ({section}.host, default 127.0.0.1; others "
                                  f"need --allow-remote)")
    p.add_argument("--allow-remote", action="store_true", default=None,
                   help=f"allow a non-loopback --host ({section}.allow_remote)")
    p.add_argument("--port", type=int, help=f"TCP port ({section}.port; 0 picks a free one)")


def server_settings(args: argparse.Namespace, section: Any) -> tuple[str, int]:
    """Host and port from the flags, else the config section; loopback unless allowed."""
    from graspd.view.serve import check_host

    host = args.host or section.host
    allow = section.allow_remote if args.allow_remote is None else args.allow_remote
    check_host("--host" if args.host else "host", host, allow)
    return host, section.port if args.port is None else args.port


def run(args: argparse.Namespace) -> int:
    from graspd.view.access import write_token
    from graspd.view.app import ViewSettings, host_names, make_app
    from graspd.view.backend import DaemonLink
    from graspd.view.serve import serve

    cfg = load_config(args.config)
    logs.setup(cfg.daemon.log_level)
    host, port = server_settings(args, cfg.view)
    token_file = Path(os.path.expanduser(args.token_file or cfg.view.token_file))
    sock = socket_path(cfg, args.socket)

    async def main() -> int:
        token = write_token(token_file)
        app = make_app(DaemonLink(sock), ViewSettings(token, host_names(host)))

        def started(bound: int) -> None:
            print(f"graspd view: http://{host}:{bound}/ (daemon {sock}; operator token "
                  f"in {token_file})", flush=True)

        return await serve(app, host, port, started)

    return asyncio.run(main())

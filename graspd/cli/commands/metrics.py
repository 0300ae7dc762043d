"""``graspd metrics``: a Prometheus exporter of the daemon (a client of the control socket)."""

from __future__ import annotations

import argparse
import asyncio
import os
from pathlib import Path
from typing import Any

from graspd import logs
from graspd.cli.commands.view import add_server_args, server_settings
from graspd.config import load_config
from graspd.daemon.service import socket_path
from graspd.errors import InputError

EPILOG = """\
metrics: graspd_up, graspd_state{state}, graspd_plan_seconds (histogram),
graspd_event_loop_lag_seconds{which}, graspd_frames_total, graspd_frame_age_seconds,
graspd_camera_fault, graspd_actions_total{kind,verdict}, graspd_faults_total{kind},
graspd_hand_exchange_timeouts_total, graspd_estops_total, graspd_clients, graspd_uptime_seconds.

exit status: 0 stopped by SIGTERM/SIGINT, 1 bad config or the port is taken.

examples:
  graspd metrics --config config/demo.toml                 # http://127.0.0.1:9847/metrics
  graspd metrics --no-http --textfile /var/lib/node_exporter/textfile/graspd.prom
"""


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "metrics", help="export the daemon's metrics for Prometheus",
        description="Serve the daemon's metrics in the Prometheus exposition format on "
                    "/metrics (127.0.0.1 by default), and/or write them to a textfile for "
                    "the node exporter. A client of the daemon's control socket.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_server_args(p, "metrics")
    p.add_argument("--no-http", action="store_true", help="no HTTP exporter (textfile only)")
    p.add_argument("--textfile", help="also write the metrics to this .prom file "
                                      "(metrics.textfile)")
    p.add_argument("--interval", type=float,
                   help="seconds between textfile writes (metrics.interval_s, default 15)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from graspd.view.backend import DaemonLink
    from graspd.view.metrics import Exporter, make_app, textfile_loop
    from graspd.view.serve import serve, stop_on_signals

    cfg = load_config(args.config)
    logs.setup(cfg.daemon.log_level)
    host, port = server_settings(args, cfg.metrics)
    textfile_name = args.textfile or cfg.metrics.textfile
    interval = cfg.metrics.interval_s if args.interval is None else args.interval
    if args.no_http and not textfile_name:
        raise InputError("--no-http needs --textfile or metrics.textfile (nothing would be "
                         "exported)")
    if interval <= 0:
        raise InputError("--interval must be > 0 seconds")
    sock = socket_path(cfg, args.socket)
    textfile = Path(os.path.expanduser(textfile_name)) if textfile_name else None

    async def main() -> int:
        exporter = Exporter(DaemonLink(sock, topics=("plan",)))
        app = make_app(exporter)

        async def also() -> None:
            if textfile is not None:
                await textfile_loop(exporter, textfile, interval)

        if args.no_http:
            stop = stop_on_signals()
            exporter.link.start()
            tasks = [asyncio.create_task(exporter.follow()), asyncio.create_task(also())]
            print(f"graspd metrics: writing {textfile} every {interval:g} s "
                  f"(daemon {sock})", flush=True)
            try:
                await stop.wait()
            finally:
                for t in tasks:
                    t.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)
                await exporter.link.close()
            return 0

        def started(bound: int) -> None:
            print(f"graspd metrics: http://{host}:{bound}/metrics (daemon {sock})"
                  + (f"; writing {textfile}" if textfile else ""), flush=True)

        return await serve(app, host, port, started, also)

    return asyncio.run(main())

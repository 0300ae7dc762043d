"""``graspd history``: what the execution log says, by object, by source and by verdict."""

from __future__ import annotations

import argparse
import json
from typing import Any

from graspd.history.log import ExecutionLog, default_path, log_path
from graspd.history.schema import Row


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "history", help="summarise the execution log",
        description="Success by object, by source and by verdict, then the last executions.")
    p.add_argument("--db", help=f"the log database (default: [history] path of --config, else "
                   f"{default_path()})")
    p.add_argument("--config", help="take the log's path from this config")
    p.add_argument("--last", type=int, default=10, help="list this many executions (default 10)")
    p.add_argument("--json", action="store_true", help="print the summary and rows as JSON")
    p.set_defaults(func=run)


def db_path(args: argparse.Namespace) -> str:
    if args.db:
        return str(args.db)
    from graspd.config import load_config

    cfg = load_config(args.config)
    return log_path(cfg.history.path)


def run(args: argparse.Namespace) -> int:
    with ExecutionLog(db_path(args), create=False) as log:
        summary = log.summary()
        rows = log.rows(last=max(0, args.last)) if args.last > 0 else []
    if args.json:
        print(json.dumps({"summary": summary, "rows": rows}, indent=1))
        return 0
    print(render_summary(summary))
    if rows:
        print()
        print(render_rows(rows))
    return 0


def render_summary(s: dict[str, Any]) -> str:
    lines = [f"{s['executions']} executions: " + ", ".join(
        f"{n} {v}" for v, n in sorted(s["by_verdict"].items()))]
    for key in ("object", "source"):
        lines.append(f"by {key}:")
        for name, g in s[f"by_{key}"].items():
            lines.append(f"  {name:<16} {g['held']:>6}/{g['executions']:<6} held "
                         f"({100 * g['success']:.1f} %)")
    return "\n".join(lines)


def render_rows(rows: list[Row]) -> str:
    lines = [f"{'id':>6}  {'time (UTC)':<23}  {'source':<7} {'object':<12} {'rank':>4}  "
             f"{'verdict':<8} reason"]
    for r in rows:
        lines.append(f"{r['id']:>6}  {str(r['time_utc'])[:23]:<23}  {r['source']:<7} "
                     f"{str(r['object'])[:12]:<12} {r['rank'] if r['rank'] is not None else '-':>4}"
                     f"  {r['verdict']:<8} {r['reason'] or ''}")
    return "\n".join(lines)

"""``graspd learn``: fit P(held) from the execution log, judge it on unseen objects, store it.

Prints the weights (of the model fitted on every row), the leave-objects-out log-loss against
predicting the base rate, and the rank-1 success of each ranking policy per noise level;
``--write CONFIG`` stores the model and ``policy = "learned"`` in that config's ``[ranking]``
table (tomlkit: comments and order kept).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from graspd.cli.commands.calibrate import write_values
from graspd.config.files import write_atomic
from graspd.history.learn import Evaluation, evaluate
from graspd.history.log import ExecutionLog, default_path
from graspd.planner.learned import LearnedModel


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "learn", help="fit the learned ranking from the execution log",
        description="Logistic regression of P(held) on configuration features, evaluated by "
                    "leave-objects-out cross-validation.")
    p.add_argument("--db", help=f"the log database (default {default_path()})")
    p.add_argument("--write", metavar="CONFIG",
                   help='store the model and policy = "learned" in this config file')
    p.add_argument("--json", metavar="OUT", help="write the figures as JSON here")
    p.add_argument("--l2", type=float, default=30.0,
                   help="L2 penalty on the standardised weights (default 30: on the bundled "
                        "samples' trials it beat 1 in held-out log-loss, docs/trials.md)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    with ExecutionLog(args.db or default_path(), create=False) as log:
        rows = log.rows()
    ev = evaluate(rows, l2=args.l2)
    print(render(ev))
    if args.json:
        write_atomic(args.json, json.dumps(ev.to_json(), indent=1) + "\n", "learn")
    if args.write:
        write_model(args.write, ev.model)
        print(f'model written to {args.write} ([ranking] policy = "learned")')
    return 0


def render(ev: Evaluation) -> str:
    lines = [f"{ev.rows} executions of {len(ev.objects)} objects ({', '.join(ev.objects)})",
             "weights (standardised features; bias first):",
             f"  {'bias':<14} {ev.model.bias:+.4f}"]
    for name, w, m, s in zip(ev.model.names, ev.model.weights, ev.model.mean, ev.model.scale,
                             strict=True):
        lines.append(f"  {name:<14} {w:+.4f}   (mean {m:.4g}, scale {s:.4g})")
    lines.append(f"leave-objects-out log-loss {ev.cv_log_loss:.4f} (base rate: "
                 f"{ev.base_log_loss:.4f})")
    policies = ("q", "epsilon", "tolerance", "learned")
    lines.append("rank-1 success on held-out objects:")
    lines.append(f"  {'noise':<18}" + "".join(f"{p:>11}" for p in policies))
    for noise, row in ev.rank1.items():
        lines.append(f"  {noise:<18}" + "".join(
            f"{100 * row[p]:>10.1f}%" if p in row else f"{'-':>11}" for p in policies))
    return "\n".join(lines)


def write_model(path: str, model: LearnedModel) -> None:
    """Set ``[ranking]`` policy and model in the TOML file at ``path`` (created if missing),
    keeping the rest; the result must load and read back (calibrate's writer)."""
    m = model.to_json()
    write_values(Path(path), "ranking", {
        "policy": "learned", "features": m["features"],
        "weights": [round(v, 6) for v in m["weights"]], "bias": round(m["bias"], 6),
        "mean": [round(v, 6) for v in m["mean"]], "scale": [round(v, 6) for v in m["scale"]]},
        who="learn")

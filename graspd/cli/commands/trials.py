"""``graspd trials``: success rates of the planner's top configurations under pose error.

For each sample and each of its top-K configurations, N executions per noise level through
the daemon's executor and the real BH8-280 driver on the fake hand and the physical table, in
simulated time, over a process pool; every execution is a row in the execution log. Prints a
progress bar while it runs, then success by noise and rank, rank-1 success per ranking policy
and per sample; ``--json`` writes the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from graspd import logs
from graspd.config import load_config
from graspd.errors import InputError
from graspd.history.log import ExecutionLog, default_path, log_path
from graspd.samples import SAMPLES


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "trials", help="execute the top configurations many times under pose error",
        description="Grasp trials in simulated time: success by rank, noise and policy.")
    p.add_argument("--samples", default="all",
                   help="comma-separated bundled samples, or all (default)")
    p.add_argument("--ranks", type=int, default=3, help="top K configurations (default 3)")
    p.add_argument("--n", type=int, default=20, help="executions per configuration and noise "
                   "level (default 20)")
    p.add_argument("--pose-noise-mm", default="2",
                   help="palm x/y error sd, one value or a list (0,1,2,3); default 2")
    p.add_argument("--angle-noise-deg", default=None,
                   help="wrist angle error sd, one value or a list as long as --pose-noise-mm "
                        "(default: the same numbers as --pose-noise-mm)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--db", help="execution log (default: [history] path, else "
                   f"{default_path()})")
    p.add_argument("--json", metavar="OUT", help="write the figures as JSON here")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--config", help="start from this config")
    p.set_defaults(func=run)


def numbers(text: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"trials: {what} must be numbers separated by commas, not {text!r}"
                         ) from None
    if not values or any(v < 0 or v != v for v in values):
        raise InputError(f"trials: {what} must be non-negative numbers, not {text!r}")
    return values


def run(args: argparse.Namespace) -> int:
    from graspd.trials.pool import plan_of_work, render, run_trials, summary, usable_samples

    if args.ranks < 1 or args.n < 1 or args.jobs < 1:
        raise InputError("trials: --ranks, --n and --jobs must be at least 1")
    names = sorted(SAMPLES) if args.samples == "all" else [
        s.strip() for s in args.samples.split(",") if s.strip()]
    unknown = [s for s in names if s not in SAMPLES]
    if unknown or not names:
        raise InputError(f"trials: unknown sample(s) {', '.join(unknown) or '(none)'} "
                         f"(choose from {', '.join(sorted(SAMPLES))})")
    pose = numbers(args.pose_noise_mm, "--pose-noise-mm")
    angle = pose if args.angle_noise_deg is None else numbers(args.angle_noise_deg,
                                                              "--angle-noise-deg")
    if len(angle) == 1:
        angle = angle * len(pose)
    if len(angle) != len(pose):
        raise InputError("trials: --angle-noise-deg needs one value or as many as "
                         "--pose-noise-mm")
    cfg = load_config(args.config)
    logs.setup("error")
    samples, skipped = usable_samples(cfg, names)
    for name, why in skipped.items():
        print(f"{name}: skipped, {why}", file=sys.stderr)
    if not samples:
        raise InputError("trials: none of the samples has a usable configuration")
    specs = plan_of_work(samples, args.ranks, args.n, list(zip(pose, angle, strict=True)),
                         args.seed)
    db = args.db or log_path(cfg.history.path)
    with ExecutionLog(db, durable=False) as log:  # a trials log can be made again
        result = run_trials(cfg, specs, jobs=args.jobs, log=log, progress=progress_bar)
    print(file=sys.stderr)
    s = summary(cfg, result)
    s["db"] = db
    s["samples"] = samples
    print(render(s))
    print(f"log: {db}")
    if args.json:
        try:
            Path(args.json).write_text(json.dumps(s, indent=1) + "\n")
        except OSError as err:
            raise InputError(f"trials: cannot write {args.json}: {err.strerror or err}"
                             ) from None
    return 0


def progress_bar(done: int, total: int, seconds: float) -> None:
    """``[#####.....]  123/400  45.2 trials/s`` on stderr, rewritten in place."""
    width = 30
    filled = round(width * done / max(total, 1))
    rate = done / seconds if seconds > 0 else 0.0
    print(f"\r[{'#' * filled}{'.' * (width - filled)}] {done:>6}/{total:<6} {rate:6.1f} "
          f"trials/s", end="", file=sys.stderr, flush=True)

"""``graspd bench``: stage times as the paper's Tables 1 and 2, a brute-force baseline, scaling."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from graspd.config import load_config
from graspd.config.files import write_atomic
from graspd.errors import InputError


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "bench", help="benchmark the pipeline on the bundled samples",
        description="Run the pipeline over the bundled samples (warm-up, then several runs "
                    "each) and print the stage times in the form of the paper's Tables 1 and 2, "
                    "a brute-force baseline on the same contours, and how the time scales "
                    "with the number of regions and the image size.")
    p.add_argument("--runs", type=int, default=20, metavar="N", help="timed runs per frame")
    p.add_argument("--warmup", type=int, default=3, metavar="N",
                   help="untimed runs per frame first")
    p.add_argument("--quick", action="store_true",
                   help="one run, one small sample, a tiny baseline and sweep (for tests)")
    p.add_argument("--sample", nargs="+", metavar="NAME", help="only these bundled samples")
    p.add_argument("--config", metavar="F", help="configuration file (TOML)")
    p.add_argument("--kernels", choices=("auto", "numpy", "numba"),
                   help="planner.kernels for this run (auto: numba when installed)")
    p.add_argument("--no-baseline", action="store_true", help="skip the brute-force baseline")
    p.add_argument("--no-scaling", action="store_true", help="skip the scaling sweeps")
    p.add_argument("--json", metavar="FILE", help="write every figure as JSON to FILE")
    p.add_argument("--markdown", metavar="FILE", help="write the printed tables to FILE too")
    p.add_argument("--plot", metavar="PNG", help="plot the scaling sweeps (needs matplotlib)")
    p.add_argument("--profile", type=int, default=0, metavar="N",
                   help="print the N top cProfile entries of the pipeline on each sample")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from graspd.bench import plot
    from graspd.bench import report as output
    from graspd.bench import run as bench

    if args.runs < 1 or args.warmup < 0 or args.profile < 0:
        raise InputError("bench: --runs must be >= 1, --warmup and --profile >= 0")
    if args.plot and not plot.plot_available():
        raise InputError("bench: --plot needs matplotlib, which is not installed "
                         "(pip install 'graspd[plot]')")
    cfg = load_config(args.config)
    if args.kernels:
        cfg = dataclasses.replace(cfg, planner=dataclasses.replace(cfg.planner,
                                                                   kernels=args.kernels))
    report = bench.run_bench(
        cfg, args.sample, runs=args.runs, warmup=args.warmup, quick=args.quick,
        baseline=not args.no_baseline, scaling=not args.no_scaling,
        progress=lambda msg: print(f"bench: {msg} ...", file=sys.stderr, flush=True))
    if args.plot:
        plot.plot_scaling(report, args.plot)
        report.notes.append(f"scaling plot written to {args.plot}")
    text = output.format_report(report)
    print(text, end="")
    if args.markdown:
        _write(args.markdown, text)
    if args.json:
        _write(args.json, json.dumps(output.report_json(report), indent=2) + "\n")
    for f in report.samples if args.profile else []:
        image, scfg = bench.sample_image(f.name, cfg)
        print(f"\ncProfile, {f.name}, top {args.profile} by own time:")
        print(bench.profile_image(image, scfg, top=args.profile))
    return 0


def _write(path: str, text: str) -> None:
    write_atomic(path, text, "bench")

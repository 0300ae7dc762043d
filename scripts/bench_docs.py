"""Run the full ``graspd bench`` and put its tables into docs/bench.md (and its JSON and plot).

Only the part between the ``<!-- bench:begin -->`` and ``<!-- bench:end -->`` markers is
replaced, so the hand-written analysis around it stays. Usage:

    python scripts/bench_docs.py [--runs N] [--warmup N]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from graspd.bench import run as bench
from graspd.config import load_config

DOCS = Path(__file__).resolve().parent.parent / "docs"
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    args = ap.parse_args()
    plot = DOCS / "bench-scaling.png"
    if plot.exists() and not bench.plot_available():
        # The tables would be renewed and the plot not: refuse rather than leave it stale.
        print(f"bench_docs: matplotlib is missing, so {plot} cannot be renewed with the "
              "tables; pip install 'graspd[plot]' and run again", file=sys.stderr)
        return 1
    report = bench.run_bench(load_config(None), runs=args.runs, warmup=args.warmup,
                             progress=lambda m: print(f"bench: {m} ...", file=sys.stderr))
    DOCS.mkdir(exist_ok=True)
    if bench.plot_available():
        bench.plot_scaling(report, plot)
        report.notes.append("scaling plot: docs/bench-scaling.png")
    (DOCS / "bench.json").write_text(json.dumps(bench.report_json(report), indent=2) + "\n")
    block = f"{BEGIN}\n{bench.format_report(report)}{END}"
    md = DOCS / "bench.md"
    old = md.read_text() if md.exists() else f"# Benchmark\n\n{BEGIN}\n{END}\n"
    if BEGIN in old and END in old:
        new = old[:old.index(BEGIN)] + block + old[old.index(END) + len(END):]
    else:
        new = old.rstrip("\n") + "\n\n" + block + "\n"
    md.write_text(new)
    print(f"wrote {md}, {DOCS / 'bench.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Run the full ``graspd bench`` and put its tables into docs/bench.md (and its JSON and plot),
and its summary into the README.

Only the parts between the ``<!-- bench:begin -->`` and ``<!-- bench:end -->`` markers (the
README's ``readme-bench`` ones) are replaced, so the hand-written text around them stays.
Usage:

    python scripts/bench_docs.py [--runs N] [--warmup N]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from graspd.bench import plot
from graspd.bench import report as output
from graspd.bench import run as bench
from graspd.config import load_config

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"
README_BEGIN, README_END = "<!-- readme-bench:begin -->", "<!-- readme-bench:end -->"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    args = ap.parse_args()
    scaling = DOCS / "bench-scaling.png"
    if scaling.exists() and not plot.plot_available():
        # The tables would be renewed and the plot not: refuse rather than leave it stale.
        print(f"bench_docs: matplotlib is missing, so {scaling} cannot be renewed with the "
              "tables; pip install 'graspd[plot]' and run again", file=sys.stderr)
        return 1
    report = bench.run_bench(load_config(None), runs=args.runs, warmup=args.warmup,
                             progress=lambda m: print(f"bench: {m} ...", file=sys.stderr))
    DOCS.mkdir(exist_ok=True)
    if plot.plot_available():
        plot.plot_scaling(report, scaling)
        report.notes.append("scaling plot: docs/bench-scaling.png")
    (DOCS / "bench.json").write_text(json.dumps(output.report_json(report), indent=2) + "\n")
    md = DOCS / "bench.md"
    _replace(md, BEGIN, END, output.format_report(report), "# Benchmark\n")
    _replace(ROOT / "README.md", README_BEGIN, README_END, output.format_summary(report),
             "# graspd\n")
    print(f"wrote {md}, {DOCS / 'bench.json'}, README.md", file=sys.stderr)
    return 0


def _replace(path: Path, begin: str, end: str, text: str, title: str) -> None:
    """Put ``text`` between the markers of ``path`` (appended with them when missing)."""
    block = f"{begin}\n{text}{end}"
    old = path.read_text() if path.exists() else f"{title}\n{begin}\n{end}\n"
    if begin in old and end in old:
        new = old[:old.index(begin)] + block + old[old.index(end) + len(end):]
    else:
        new = old.rstrip("\n") + "\n\n" + block + "\n"
    path.write_text(new)


if __name__ == "__main__":
    sys.exit(main())

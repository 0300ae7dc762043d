"""Two ``graspd bench --json`` runs side by side: per sample the image processing, the hand
step, the synthesis and the whole pipeline of each, and the ratio of the synthesis times.

Usage: python scripts/bench_compare.py A.json B.json [--names "numpy" "kernels"]

For example the compiled kernels against numpy, interleaved on one machine:

    graspd bench --no-baseline --no-scaling --kernels numpy --json a.json
    graspd bench --no-baseline --no-scaling --kernels numba --json b.json
    python scripts/bench_compare.py a.json b.json --names numpy kernels
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def load(path: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(Path(path).read_text())
    return data


def table(a: dict[str, Any], b: dict[str, Any], name_a: str, name_b: str) -> str:
    head = ["object", "regions", f"image processing {name_b}", f"hand {name_a}",
            f"hand {name_b}", f"synthesis {name_a}", f"synthesis {name_b}",
            f"{name_a} / {name_b}", f"total {name_a}", f"total {name_b}"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, x in a["samples"].items():
        y = b["samples"].get(name)
        if y is None:
            continue
        lines.append("| " + " | ".join([
            name, str(y["regions"]), f"{y['vision_ms']:.2f}", f"{x['hand_ms']:.2f}",
            f"{y['hand_ms']:.2f}", f"{x['synthesis_ms']:.2f}", f"{y['synthesis_ms']:.2f}",
            f"{x['synthesis_ms'] / y['synthesis_ms']:.1f}", f"{x['total_ms']:.2f}",
            f"{y['total_ms']:.2f}"]) + " |")
    machines = "; ".join(f"{n}: load {'/'.join(str(v) for v in d['machine']['load_avg'])}, "
                         f"{d['machine'].get('kernels', 'numpy')}"
                         for n, d in ((name_a, a), (name_b, b)))
    return "\n".join(lines) + f"\n\nms, medians of {b['runs']} runs ({machines})\n"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--names", nargs=2, default=("A", "B"))
    args = ap.parse_args(argv)
    print(table(load(args.a), load(args.b), *args.names), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

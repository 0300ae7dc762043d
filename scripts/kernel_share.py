"""How much of each bundled sample's synthesis is compiled arithmetic, and how much is the
Python and numpy between the kernels: per stage (regions, pairs, triplets, hand) its time
and the time spent inside the numba kernels' entry calls, against the image processing.

The kernels' own time is what the synthesis would still cost with no glue at all, for the
same results: where it alone exceeds the image processing, the target "synthesis <= image
processing" is out of reach of glue work (docs/bench.md). Needs numba (the ``fast`` extra).

Usage: python scripts/kernel_share.py [SAMPLE ...] [--runs N]
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import graspd.planner
import graspd.planner.hands
from graspd.bench.run import sample_image
from graspd.config import Config
from graspd.planner import kernels, pipeline
from graspd.samples import SAMPLES

STAGES = ("regions", "pairs", "triplets", "hand")


def _kernel_modules() -> list[Any]:
    return [importlib.import_module(f"{pkg.__name__}.{m.name}")
            for pkg in (graspd.planner, graspd.planner.hands)
            for m in pkgutil.iter_modules(pkg.__path__) if m.name.endswith("_kernel")]


@contextmanager
def timed_kernels(spent: defaultdict[str, float], stage: list[str]) -> Iterator[None]:
    """Every kernel entry point, wherever graspd imported it by name, timed into
    ``spent[stage[0]]`` while the block runs (calls between kernels are not double
    counted: calls from one kernel to another are machine code, not these names)."""
    from numba.core.registry import CPUDispatcher

    dispatchers = {id(obj) for mod in _kernel_modules() for obj in vars(mod).values()
                   if isinstance(obj, CPUDispatcher)}

    def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return f(*args, **kw)
            finally:
                spent[stage[0]] += time.perf_counter() - t0
        return timed

    saved: list[tuple[Any, str, Any]] = []
    for name, mod in list(sys.modules.items()):
        if name.startswith("graspd"):
            for attr, obj in list(vars(mod).items()):
                if id(obj) in dispatchers:
                    saved.append((mod, attr, obj))
                    setattr(mod, attr, wrap(obj))
    stage_fns = [(s, getattr(pipeline, f"{s}_stage")) for s in STAGES]

    def in_stage(s: str, f: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any, **kw: Any) -> Any:
            stage[0] = s
            try:
                return f(*args, **kw)
            finally:
                stage[0] = "-"
        return run

    for s, f in stage_fns:
        setattr(pipeline, f"{s}_stage", in_stage(s, f))
    try:
        yield
    finally:
        for mod, attr, obj in saved:
            setattr(mod, attr, obj)
        for s, f in stage_fns:
            setattr(pipeline, f"{s}_stage", f)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("samples", nargs="*", default=list(SAMPLES))
    ap.add_argument("--runs", type=int, default=20)
    args = ap.parse_args(argv)
    got = kernels.load()
    if not got.loaded:
        print(got.describe(), file=sys.stderr)
        return 1
    cfg = Config()
    spent: defaultdict[str, float] = defaultdict(float)
    stage = ["-"]
    print("| sample | image processing | " + " | ".join(f"{s} / in kernels" for s in STAGES)
          + " | synthesis | in kernels | between kernels |")
    print("|" + "---|" * (len(STAGES) + 5))
    with timed_kernels(spent, stage):
        for name in args.samples:
            image, scfg = sample_image(name, cfg)
            for _ in range(3):
                pipeline.plan_image(image, scfg)
            spent.clear()
            times: dict[str, list[float]] = {s: [] for s in ("vision", *STAGES)}
            for _ in range(args.runs):
                plan = pipeline.plan_image(image, scfg)
                for s in times:
                    times[s].append(plan.timings_ms[s])
            med = {s: statistics.median(v) for s, v in times.items()}
            inside = {s: spent[s] / args.runs * 1e3 for s in STAGES}
            synth = sum(med[s] for s in STAGES)
            compiled = sum(inside.values())
            print(f"| {name} | {med['vision']:.2f} | "
                  + " | ".join(f"{med[s]:.2f} / {inside[s]:.2f}" for s in STAGES)
                  + f" | {synth:.2f} | {compiled:.2f} | {synth - compiled:.2f} |")
    print(f"\nms per plan, medians of {args.runs} runs (kernel time: the mean inside the "
          f"kernels' entry calls); {got.describe()}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

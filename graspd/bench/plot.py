"""``graspd bench --plot``: the two scaling sweeps as a PNG (needs the optional extra ``plot``)."""

from __future__ import annotations

from pathlib import Path

from graspd.bench.metrics import SYNTHESIS_STAGES, BenchReport
from graspd.errors import InputError


def plot_available() -> bool:
    """Whether matplotlib (the optional extra ``plot``) can be imported."""
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


def plot_scaling(report: BenchReport, path: str | Path) -> None:
    """Plot the two sweeps to a PNG; InputError when matplotlib (extra ``plot``) is missing."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise InputError("bench: --plot needs matplotlib (pip install 'graspd[plot]')") from err
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, sweep, x, label in (
            (axes[0], report.scaling_regions, [f.regions for f in report.scaling_regions],
             "grasp regions (stars, 640x480)"),
            (axes[1], report.scaling_size, [f.width * f.height / 1e6 for f in report.scaling_size],
             "image size (megapixels)")):
        for stages, name in ((("vision",), "image processing"), (("regions",), "regions"),
                             (("pairs",), "pairs"), (("triplets",), "triplets"),
                             (("hand",), "hand"), (SYNTHESIS_STAGES, "synthesis"),
                             (("total",), "total")):
            y = [f.timings.median(*stages) for f in sweep]
            if any(v > 0 for v in y):  # a stage not run (all 0) has no place on a log axis
                ax.plot(x, y, marker="o", label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("median time (ms)")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"graspd bench {report.date} — {report.machine['cpu']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
    plt.close(fig)

"""``graspd bench``: the paper's Tables 1 and 2 on today's machine, a brute-force baseline, scaling.

Measuring only: run the pipeline and the baseline and collect :mod:`graspd.bench.metrics`
(``run_bench`` -> ``BenchReport``); :mod:`graspd.bench.report` formats it, :mod:`graspd.bench.plot`
plots it. What is timed and how: docs/bench-method.md.
"""

from __future__ import annotations

import cProfile
import dataclasses
import io
import os
import platform
import pstats
import statistics
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.bench.hand_baseline import hand_best
from graspd.bench.metrics import (
    METHOD_STAGES,
    STAGES,
    SYNTHESIS_STAGES,
    BaselineFigures,
    BenchReport,
    SampleFigures,
    Timings,
    configuration_epsilons,
    figures,
)
from graspd.calibration import Calibration
from graspd.config import Config
from graspd.errors import InputError
from graspd.plan import Plan
from graspd.planner import kernels
from graspd.planner.baseline import BaselineResult, baseline_objects
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES, get_sample, load_sample
from graspd.vision.render import render_polygons

STAR_POINTS = (4, 6, 9, 13, 18, 24, 30)  # 2 regions a point: 8 to 60 regions
IMAGE_SIZES = ((320, 240), (640, 480), (800, 600), (1024, 768), (1280, 720), (1920, 1080))
SCALING_FOV_MM = 240.0  # the image height covers this much table at every size
SCALING_STAR_MM = (100.0, 50.0)  # outer and inner radius of the scaling stars
SIZE_SAMPLE = "ponce"  # the object of the image-size sweep: the paper's synthetic figure
# The baseline samples contacts every min_region_mm * BASELINE_SPACING: half the shortest
# region, so every region holds at least two samples (at min_region_mm, the coarsest spacing
# allowed, a short region may hold one, which favours the baseline's time, not its quality).
BASELINE_SPACING = 0.5
SPACING_FRACTIONS = (1.0, 0.5, 0.25)  # baseline spacings swept, as fractions of min_region_mm

QUICK_SAMPLE = "nut"  # the sample of --quick: small, with a hole


Grey = NDArray[np.uint8]


def machine_info() -> dict[str, Any]:
    """The machine the bench ran on: CPU, cores, load, Python and library versions, BLAS env."""
    # Neither platform.processor() nor platform.platform(): on Linux both run `uname -p`.
    u = os.uname()
    cpu = u.machine
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count() or 1
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = []
    lib, lib_version = platform.libc_ver()
    system = f"{u.sysname}-{u.release}-{u.machine}" + (f"-with-{lib}{lib_version}" if lib else "")
    env = {k: os.environ.get(k, "unset") for k in
           ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    return {
        "cpu": cpu, "cores": os.cpu_count() or 1, "usable_cores": usable, "load_avg": load,
        "os": system, "python": platform.python_version(),
        "numpy": np.__version__, "opencv": cv2.__version__,
        "opencv_threads": cv2.getNumThreads(), "env": env,
    }


def with_scale(cfg: Config, mm_per_px: float) -> Config:
    """``cfg`` with a uniform calibration of ``mm_per_px`` (origin at the top-left corner)."""
    cal = dataclasses.replace(cfg.calibration, mm_per_px=mm_per_px, homography=[])
    return dataclasses.replace(cfg, calibration=cal)


def time_plan(image: Grey, cfg: Config, runs: int, warmup: int) -> tuple[Plan, Timings]:
    """Plan ``image`` warmup + runs times; the last plan and the timed runs' stage times."""
    if runs < 1 or warmup < 0:
        raise InputError(f"bench: runs must be >= 1 and warmup >= 0, got {runs}, {warmup}")
    plan: Plan | None = None
    timed: list[dict[str, float]] = []
    for i in range(warmup + runs):
        plan = plan_image(image, cfg)
        if i >= warmup:
            timed.append({s: float(plan.timings_ms.get(s, 0.0)) for s in STAGES})
    assert plan is not None
    return plan, Timings(timed)



def baseline_figures(plan: Plan, cfg: Config, timings: Timings, runs: int,
                     spacing_mm: float | None = None) -> BaselineFigures:
    """Run the brute-force baseline on the plan's objects and set it beside the plan
    (contacts every ``spacing_mm``, by default ``BASELINE_SPACING`` of min_region_mm)."""
    if spacing_mm is None:
        spacing_mm = cfg.planner.min_region_mm * BASELINE_SPACING
    results: list[BaselineResult] = []
    times = []
    # With the pipeline's kernels: the baseline's force-closure tests compiled as well.
    with kernels.scope(cfg.planner.kernels):
        for _ in range(max(1, runs)):
            t0 = time.perf_counter()
            results = baseline_objects(plan.objects, cfg.planner, spacing_mm)
            times.append((time.perf_counter() - t0) * 1e3)
        # Untimed: the force-closure triplets again, kept, for the hand's share of them.
        made = [hand_best(r, plan.objects, cfg) for r in baseline_objects(
            plan.objects, cfg.planner, spacing_mm, keep_triplets=True)]

    def best(values: Sequence[float]) -> float:
        return max(values, default=0.0)

    return BaselineFigures(
        spacing_mm=spacing_mm,
        points=sum(r.points for r in results),
        dropped=sum(r.samples.dropped for r in results),
        pairs_tested=sum(r.pairs_tested for r in results),
        pairs_fc=sum(r.pairs_fc for r in results),
        triplets_possible=sum(r.triplets_possible for r in results),
        triplets_pruned=sum(r.triplets_pruned for r in results),
        triplets_fc=sum(r.triplets_fc for r in results),
        baseline_ms=statistics.median(times),
        method_ms=timings.median(*METHOD_STAGES),
        synthesis_ms=timings.median(*SYNTHESIS_STAGES),
        best_pair=best([r.best_pair.epsilon for r in results if r.best_pair]),
        best_triplet=best([r.best_triplet.epsilon for r in results if r.best_triplet]),
        best_spanning_triplet=best([r.best_spanning_triplet.epsilon for r in results
                                    if r.best_spanning_triplet]),
        region_best_pair=best([p.epsilon for p in plan.pairs]),
        region_best_triplet=best([t.epsilon for t in plan.triplets]),
        region_best_configuration=max(configuration_epsilons(plan, cfg), default=None),
        best_hand_triplet=max((g.epsilon for g in made if g), default=None),
    )


def bench_image(name: str, image: Grey, cfg: Config, runs: int, warmup: int,
                baseline_runs: int = 0, spacing_mm: float | None = None) -> SampleFigures:
    """Benchmark one frame; with ``baseline_runs`` > 0 the baseline too."""
    plan, timings = time_plan(image, cfg, runs, warmup)
    fig = figures(name, plan, timings)
    if baseline_runs > 0:
        fig = dataclasses.replace(fig, baseline=baseline_figures(plan, cfg, timings,
                                                                 baseline_runs, spacing_mm))
    return fig


def star_polygon(points: int, outer_mm: float, inner_mm: float,
                 center_mm: tuple[float, float]) -> NDArray[np.float64]:
    """A star of ``points`` spikes (2 * points sides), material on the left (graspd.plan)."""
    k = np.arange(2 * points)
    r = np.where(k % 2 == 0, outer_mm, inner_mm)
    a = np.pi * k / points
    return np.column_stack([center_mm[0] + r * np.cos(a), center_mm[1] + r * np.sin(a)])


def render_star(points: int, width: int, height: int) -> tuple[Grey, float]:
    """The scaling object at ``width`` x ``height``: a star filling the same share of the height."""
    mm_per_px = SCALING_FOV_MM / height
    center = (width * mm_per_px / 2, height * mm_per_px / 2)
    star = star_polygon(points, *SCALING_STAR_MM, center)
    cal = Calibration.from_scale(mm_per_px)
    return render_polygons([[star]], cal, width, height), mm_per_px


def scaling_by_regions(cfg: Config, runs: int, warmup: int,
                       star_points: Sequence[int] = STAR_POINTS) -> list[SampleFigures]:
    """Stage times against the number of regions: stars of more and more spikes, 640x480."""
    out = []
    for n in star_points:
        img, s = render_star(n, 640, 480)
        out.append(bench_image(f"star{n}", img, with_scale(cfg, s), runs, warmup))
    return out


def scaling_by_size(cfg: Config, runs: int, warmup: int,
                    sizes: Sequence[tuple[int, int]] = IMAGE_SIZES,
                    sample: str = SIZE_SAMPLE) -> list[SampleFigures]:
    """Stage times against the image size: one sample, rescaled to fill each frame alike."""
    base = get_sample(sample)
    out = []
    for w, h in sizes:
        scaled = dataclasses.replace(base, width=w, height=h,
                                     mm_per_px=base.mm_per_px * base.height / h)
        out.append(bench_image(f"{sample} {w}x{h}", scaled.render(),
                               with_scale(cfg, scaled.mm_per_px), runs, warmup))
    return out


def baseline_by_spacing(cfg: Config, runs: int, warmup: int, sample: str = SIZE_SAMPLE,
                        fractions: Sequence[float] = SPACING_FRACTIONS) -> list[SampleFigures]:
    """The baseline on one sample at finer and finer spacings (fractions of min_region_mm)."""
    image, scfg = sample_image(sample, cfg)
    out = []
    for f in fractions:
        s = scfg.planner.min_region_mm * f
        out.append(bench_image(f"{sample} s={s:g}", image, scfg, runs, warmup, 1, s))
    return out


def sample_image(name: str, cfg: Config) -> tuple[Grey, Config]:
    """A bundled sample's image and ``cfg`` with the sample's calibration."""
    image, mm_per_px = load_sample(name)
    return image, with_scale(cfg, mm_per_px)


def run_bench(cfg: Config, samples: Sequence[str] | None = None, runs: int = 20,
              warmup: int = 3, quick: bool = False, baseline: bool = True,
              scaling: bool = True,
              progress: Callable[[str], None] | None = None) -> BenchReport:
    """The whole benchmark. ``quick``: one run, no warm-up, one small sample, a small sweep."""
    say = progress or (lambda _msg: None)
    names = list(samples) if samples else ([QUICK_SAMPLE] if quick else list(SAMPLES))
    unknown = [n for n in names if n not in SAMPLES]
    if unknown:
        raise InputError(f"bench: no sample {unknown[0]!r} (samples: {', '.join(SAMPLES)})")
    if quick:
        runs, warmup = 1, 0
    report = BenchReport(datetime.now(UTC).isoformat(timespec="seconds"), machine_info(),
                         runs, warmup, quick)
    report.notes.append(f"planner.contacts = {cfg.planner.contacts}")
    # Kernels loaded at start, as the daemon's worker does (the load's time is not a run's).
    k = kernels.load() if cfg.planner.kernels != "numpy" else kernels.status()
    report.machine["kernels"] = k.describe()
    report.notes.append(f"planner.kernels = {cfg.planner.kernels}: {k.describe()}")
    baseline_runs = (1 if quick else min(3, runs)) if baseline else 0
    for name in names:
        say(f"sample {name}")
        image, scfg = sample_image(name, cfg)
        report.samples.append(bench_image(name, image, scfg, runs, warmup, baseline_runs))
    if scaling:
        say("scaling by regions")
        report.scaling_regions = scaling_by_regions(
            cfg, runs, warmup, STAR_POINTS[:2] if quick else STAR_POINTS)
        say("scaling by image size")
        report.scaling_size = scaling_by_size(
            cfg, runs, warmup, IMAGE_SIZES[:2] if quick else IMAGE_SIZES)
        if baseline and not quick:
            say("baseline by spacing")
            report.baseline_spacing = baseline_by_spacing(cfg, runs, warmup)
    return report


def profile_image(image: Grey, cfg: Config, runs: int = 20, top: int = 15) -> str:
    """cProfile of ``runs`` pipeline runs on one frame: the ``top`` entries by own time."""
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(runs):
        plan_image(image, cfg)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()

"""``graspd bench``: the paper's Tables 1 and 2 on today's machine, a brute-force baseline, scaling.

Pure functions that run the pipeline and return figures (``run_bench`` -> :class:`BenchReport`),
a JSON form for comparison across commits (``report_json``) and a markdown formatter
(``format_report``); plotting is optional and imports matplotlib lazily.

What is timed and how:

* Stage times are the pipeline's own ``Plan.timings_ms`` (vision, regions, pairs, triplets,
  hand, total), over ``runs`` runs after ``warmup`` discarded ones; medians and 90th
  percentiles. The *synthesis* time is regions + pairs + triplets + hand of the same run.
* The region method, for the baseline ratio, is regions + pairs + triplets (per run, then the
  median): the work that, like the baseline, turns contours into scored force-closure pairs
  and triplets. The ratio with the hand step included is reported beside it.
* The baseline (``graspd.planner.baseline``) runs on the very objects (contours) the pipeline's
  vision found, and is timed with ``time.perf_counter`` (median of ``baseline_runs``). Both
  methods score grasps by the same epsilon (mu = tan beta, the object's centroid and mean
  semi-axis); ``epsilon_ratio`` = best epsilon of any region-method grasp / best epsilon of any
  baseline grasp, and the finer ratios of ``BaselineFigures.ratios`` (pairs, triplets, triplets
  of the same spanning class, hand configurations at their own finger contacts).
* Scaling: stars of 4 to 30 spikes (8 to 60 regions) at 640x480, and one sample rendered at
  320x240 to 1920x1080 with the calibration scaled so the object fills the same share.
"""

from __future__ import annotations

import cProfile
import dataclasses
import io
import math
import os
import platform
import pstats
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.errors import InputError
from graspd.plan import Plan, Source
from graspd.planner.baseline import BaselineResult, baseline_objects
from graspd.planner.forceclosure import epsilon
from graspd.planner.geometry import closure_scale, point_segment_distance
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES, get_sample, load_sample
from graspd.vision.render import render_polygons

STAGES = ("vision", "regions", "pairs", "triplets", "hand", "total")
METHOD_STAGES = ("regions", "pairs", "triplets")  # the region method, against the baseline
SYNTHESIS_STAGES = ("regions", "pairs", "triplets", "hand")
BENCH_VERSION = 1

STAR_POINTS = (4, 6, 9, 13, 18, 24, 30)  # 2 regions a point: 8 to 60 regions
IMAGE_SIZES = ((320, 240), (640, 480), (800, 600), (1024, 768), (1280, 720), (1920, 1080))
SCALING_FOV_MM = 240.0  # the image height covers this much table at every size
SCALING_STAR_MM = (100.0, 50.0)  # outer and inner radius of the scaling stars
SIZE_SAMPLE = "ponce"  # the object of the image-size sweep: the paper's synthetic figure
SPACING_FRACTIONS = (1.0, 0.5)  # baseline spacings swept, as fractions of min_region_mm

QUICK_SAMPLE = "nut"  # the sample of --quick: small, with a hole

TARGET_SYNTHESIS_MAX_REGIONS = 26
TARGET_TOTAL_MS = 10.0
TARGET_BASELINE_RATIO = 100.0
TARGET_EPSILON_RATIO = 0.8

Grey = NDArray[np.uint8]

# The paper's Tables 1 and 2 (C++, Celeron 800 MHz, seconds converted to ms), keyed by the
# bundled sample of the same kind: (image ms, regions, region ms, found, out of, search ms).
PAPER_TABLE1 = {"scissors": (30.0, 19, 4.4, 20, 171, 0.7), "nut": (9.0, 8, 2.4, 6, 28, 0.1),
                "salamander": (38.0, 16, 5.0, 5, 120, 0.5), "ponce": (20.0, 26, 5.6, 26, 325, 0.6)}
PAPER_TABLE2 = {"nut": (20.0, 12, 3.5, 32, 70, 23.6), "ponce": (20.0, 26, 5.6, 26, 690, 182.5),
                "pincers": (19.0, 22, 3.0, 24, 430, 129.5),
                "rabbit": (22.0, 26, 5.6, 28, 696, 209.2)}


@dataclass(frozen=True)
class Timings:
    """Per-stage times of several runs, in ms."""

    runs: list[dict[str, float]]

    def values(self, stages: Sequence[str]) -> list[float]:
        """Per run, the sum of ``stages``."""
        return [sum(r.get(s, 0.0) for s in stages) for r in self.runs]

    def median(self, *stages: str) -> float:
        return statistics.median(self.values(stages))

    def p90(self, *stages: str) -> float:
        return float(np.percentile(self.values(stages), 90))


@dataclass(frozen=True)
class BaselineFigures:
    """The baseline on one sample, next to the region method."""

    spacing_mm: float
    points: int
    dropped: int  # samples not locally flat
    pairs_tested: int
    pairs_fc: int
    triplets_possible: int
    triplets_pruned: int
    triplets_fc: int
    baseline_ms: float
    method_ms: float
    synthesis_ms: float
    best_pair: float
    best_triplet: float
    best_spanning_triplet: float  # normals positively spanning: the region triplets' class
    region_best_pair: float
    region_best_triplet: float
    region_best_configuration: float | None  # at the hand's own contacts; None: no config

    def ratios(self) -> dict[str, float | None]:
        """Time ratios (baseline / region method) and epsilon ratios (region / baseline).

        ``epsilon_ratio``: best of any grasp, pairs and triplets; ``_pairs``, ``_triplets``:
        the same kind on both sides; ``_spanning_triplets``: against the baseline's triplets
        of the region triplets' class; ``_configurations``: the best hand configuration's own
        finger contacts against the baseline's best grasp.
        """
        best = max(self.best_pair, self.best_triplet)
        return {
            "baseline_ratio": _ratio(self.baseline_ms, self.method_ms),
            "baseline_ratio_with_hand": _ratio(self.baseline_ms, self.synthesis_ms),
            "epsilon_ratio": _ratio(max(self.region_best_pair, self.region_best_triplet), best),
            "epsilon_ratio_pairs": _ratio(self.region_best_pair, self.best_pair),
            "epsilon_ratio_triplets": _ratio(self.region_best_triplet, self.best_triplet),
            "epsilon_ratio_spanning_triplets": _ratio(self.region_best_triplet,
                                                      self.best_spanning_triplet),
            "epsilon_ratio_configurations": None if self.region_best_configuration is None
            else _ratio(self.region_best_configuration, best),
        }


@dataclass(frozen=True)
class SampleFigures:
    """One frame benchmarked: stage times, counts, and the baseline when run."""

    name: str
    width: int
    height: int
    mm_per_px: float
    timings: Timings
    regions: int
    possible_pairs: int
    pairs: int
    possible_triplets: int
    triplets: int
    configurations: int
    baseline: BaselineFigures | None = None


@dataclass
class BenchReport:
    """Everything one ``graspd bench`` run measured."""

    date: str
    machine: dict[str, Any]
    runs: int
    warmup: int
    quick: bool
    samples: list[SampleFigures] = field(default_factory=list)
    scaling_regions: list[SampleFigures] = field(default_factory=list)
    scaling_size: list[SampleFigures] = field(default_factory=list)
    baseline_spacing: list[SampleFigures] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _ratio(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def machine_info() -> dict[str, Any]:
    """The machine the bench ran on: CPU, cores, load, Python and library versions, BLAS env."""
    cpu = platform.processor() or platform.machine()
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
    env = {k: os.environ.get(k, "unset") for k in
           ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    return {
        "cpu": cpu, "cores": os.cpu_count() or 1, "usable_cores": usable, "load_avg": load,
        "os": platform.platform(), "python": platform.python_version(),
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


def possible_counts(plan: Plan) -> tuple[int, int]:
    """C(n, 2) and C(n, 3) summed over objects, n = regions of the object."""
    per: dict[int, int] = {}
    for r in plan.regions:
        per[r.object] = per.get(r.object, 0) + 1
    return (sum(math.comb(n, 2) for n in per.values()),
            sum(math.comb(n, 3) for n in per.values()))


def figures(name: str, plan: Plan, timings: Timings) -> SampleFigures:
    """The counts of one plan with its timings."""
    pp, pt = possible_counts(plan)
    return SampleFigures(name, plan.width, plan.height, plan.calibration.mm_per_px, timings,
                         len(plan.regions), pp, len(plan.pairs), pt, len(plan.triplets),
                         len(plan.configurations))


def configuration_epsilons(plan: Plan, cfg: Config) -> list[float]:
    """Epsilon of each feasible, reachable hand configuration at its own finger contacts.

    A pair's configuration puts F1 and F2 side by side on one region (the virtual finger),
    so its three contacts differ from the pair's two. Each finger contact takes the normal
    of the nearest region of the configuration's source grasp; epsilon as for grasps.
    """
    regions = {r.id: r for r in plan.regions}
    objects = {o.id: o for o in plan.objects}
    mu = math.tan(math.radians(cfg.planner.beta_deg))
    out = []
    for c in plan.configurations:
        if not (c.feasible and c.reachable) or c.object not in objects:
            continue
        source = (plan.pairs if c.source == Source.PAIR else plan.triplets)[c.index]
        regs = [regions[i] for i in source.regions]
        contacts = np.asarray(c.contacts_mm, dtype=float).reshape(-1, 2)
        normals = np.array([min(regs, key=lambda r: float(point_segment_distance(
            p, np.asarray(r.start_mm), np.asarray(r.end_mm)))).normal for p in contacts])
        center, scale = closure_scale(objects[c.object])
        out.append(float(epsilon(contacts[None], normals[None], mu, center, scale)[0]))
    return out


def baseline_figures(plan: Plan, cfg: Config, timings: Timings, runs: int,
                     spacing_mm: float | None = None) -> BaselineFigures:
    """Run the brute-force baseline on the plan's objects and set it beside the plan."""
    results: list[BaselineResult] = []
    times = []
    for _ in range(max(1, runs)):
        t0 = time.perf_counter()
        results = baseline_objects(plan.objects, cfg.planner, spacing_mm)
        times.append((time.perf_counter() - t0) * 1e3)

    def best(values: Sequence[float]) -> float:
        return max(values, default=0.0)

    return BaselineFigures(
        spacing_mm=cfg.planner.min_region_mm if spacing_mm is None else spacing_mm,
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


# -- JSON --------------------------------------------------------------------------------------

def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def figures_json(f: SampleFigures) -> dict[str, Any]:
    """Every figure of one frame: medians, p90s, counts, and the baseline's."""
    t = f.timings
    out: dict[str, Any] = {"width": f.width, "height": f.height,
                           "mm_per_px": round(f.mm_per_px, 6), "runs": len(t.runs)}
    for s in STAGES:
        out[f"{s}_ms"] = _r(t.median(s))
    out["synthesis_ms"] = _r(t.median(*SYNTHESIS_STAGES))
    for s in STAGES:
        out[f"{s}_ms_p90"] = _r(t.p90(s))
    out["synthesis_ms_p90"] = _r(t.p90(*SYNTHESIS_STAGES))
    out.update(regions=f.regions, pairs=f.pairs, possible_pairs=f.possible_pairs,
               triplets=f.triplets, possible_triplets=f.possible_triplets,
               configurations=f.configurations)
    b = f.baseline
    ratios = b.ratios() if b else {}
    out["baseline_ms"] = _r(b.baseline_ms) if b else None
    for key in ("baseline_ratio", "baseline_ratio_with_hand", "epsilon_ratio"):
        out[key] = _r(ratios.get(key))
    if b:
        out["baseline"] = {
            "spacing_mm": b.spacing_mm, "points": b.points, "dropped_not_flat": b.dropped,
            "pairs_tested": b.pairs_tested, "pairs_fc": b.pairs_fc,
            "triplets_possible": b.triplets_possible, "triplets_pruned": b.triplets_pruned,
            "triplets_fc": b.triplets_fc, "method_ms": _r(b.method_ms),
            "best_pair_epsilon": _r(b.best_pair, 6), "best_triplet_epsilon": _r(b.best_triplet, 6),
            "best_spanning_triplet_epsilon": _r(b.best_spanning_triplet, 6),
            "region_best_pair_epsilon": _r(b.region_best_pair, 6),
            "region_best_triplet_epsilon": _r(b.region_best_triplet, 6),
            "region_best_configuration_epsilon": _r(b.region_best_configuration, 6),
            **{k: _r(v) for k, v in ratios.items() if k.startswith("epsilon_ratio_")},
        }
    return out


def targets(report: BenchReport) -> dict[str, Any]:
    """The issue's targets: met (True), missed (False) or not measured (None), and where missed.

    Synthesis vs image processing is judged on every sample and star of up to 26 regions, the
    10 ms on the bundled samples at 640x480, the ratios on the samples' baselines.
    """
    small = [f for f in report.samples + report.scaling_regions
             if f.regions <= TARGET_SYNTHESIS_MAX_REGIONS]
    at_vga = [f for f in report.samples if (f.width, f.height) == (640, 480)]
    based = [(f.name, f.baseline.ratios()) for f in report.samples if f.baseline]

    def judged(items: list[tuple[str, float | None]], ok: Callable[[float], bool]
               ) -> tuple[bool | None, list[str]]:
        known = [(n, v) for n, v in items if v is not None]
        return (all(ok(v) for _, v in known) if known else None,
                [n for n, v in known if not ok(v)])

    syn, syn_miss = judged([(f.name, f.timings.median(*SYNTHESIS_STAGES)
                             - f.timings.median("vision")) for f in small], lambda d: d <= 0)
    tot, tot_miss = judged([(f.name, f.timings.median("total")) for f in at_vga],
                           lambda t: t <= TARGET_TOTAL_MS)
    rat, rat_miss = judged([(n, q["baseline_ratio"]) for n, q in based],
                           lambda r: r >= TARGET_BASELINE_RATIO)
    eps, eps_miss = judged([(n, q["epsilon_ratio"]) for n, q in based],
                           lambda e: e >= TARGET_EPSILON_RATIO)
    ratios = [q["baseline_ratio"] for _, q in based if q["baseline_ratio"] is not None]
    epss = [q["epsilon_ratio"] for _, q in based if q["epsilon_ratio"] is not None]
    return {
        "synthesis_le_vision_up_to_26_regions": syn, "synthesis_misses": syn_miss,
        "total_640x480_ms_max": _r(max((f.timings.median("total") for f in at_vga),
                                       default=None)),
        "total_640x480_within_10ms": tot, "total_misses": tot_miss,
        "baseline_ratio_min": _r(min(ratios) if ratios else None, 2),
        "baseline_ratio_ge_100": rat, "baseline_ratio_misses": rat_miss,
        "epsilon_ratio_min": _r(min(epss) if epss else None),
        "epsilon_ratio_ge_0_8": eps, "epsilon_ratio_misses": eps_miss,
    }


def report_json(report: BenchReport) -> dict[str, Any]:
    """The whole report as JSON-ready data (``graspd bench --json``)."""
    return {
        "version": BENCH_VERSION, "date": report.date, "machine": report.machine,
        "runs": report.runs, "warmup": report.warmup, "quick": report.quick,
        "samples": {f.name: figures_json(f) for f in report.samples},
        "scaling": {"regions": [{"name": f.name, **figures_json(f)}
                                for f in report.scaling_regions],
                    "image_size": [{"name": f.name, **figures_json(f)}
                                   for f in report.scaling_size],
                    "baseline_spacing": [{"name": f.name, **figures_json(f)}
                                         for f in report.baseline_spacing]},
        "targets": targets(report),
        "notes": list(report.notes),
    }


# -- markdown ----------------------------------------------------------------------------------

def _ms(t: Timings, *stages: str) -> str:
    return f"{t.median(*stages):.2f} ({t.p90(*stages):.2f})"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _num(x: float | None, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


BASELINE_HEAD = ["object", "s mm", "points", "FC pairs", "FC triplets", "baseline ms",
                 "method ms", "ratio", "ratio incl. hand", "ε region", "ε baseline", "ε ratio",
                 "pairs", "triplets", "spanning triplets", "hand"]


def _baseline_row(f: SampleFigures) -> list[str]:
    b = f.baseline
    assert b is not None
    q = b.ratios()
    return [f.name, f"{b.spacing_mm:g}", str(b.points), f"{b.pairs_fc}/{b.pairs_tested}",
            f"{b.triplets_fc}/{b.triplets_possible} ({b.triplets_pruned} pruned)",
            f"{b.baseline_ms:.1f}", f"{b.method_ms:.2f}", _num(q["baseline_ratio"], ".0f"),
            _num(q["baseline_ratio_with_hand"], ".0f"),
            f"{max(b.region_best_pair, b.region_best_triplet):.4f}",
            f"{max(b.best_pair, b.best_triplet):.4f}",
            *(_num(q[k], ".3f") for k in ("epsilon_ratio", "epsilon_ratio_pairs",
                                          "epsilon_ratio_triplets",
                                          "epsilon_ratio_spanning_triplets",
                                          "epsilon_ratio_configurations"))]


def machine_line(m: dict[str, Any]) -> str:
    env = ", ".join(f"{k}={v}" for k, v in m["env"].items())
    load = "/".join(str(x) for x in m["load_avg"]) or "n/a"
    return (f"{m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable, load {load}), "
            f"{m['os']}, Python {m['python']}, numpy {m['numpy']}, OpenCV {m['opencv']} "
            f"({m['opencv_threads']} threads); {env}")


def format_report(report: BenchReport) -> str:
    """The report as markdown: the paper's two tables, the baseline, the sweeps, the targets."""
    L = [f"### graspd bench — {report.date}", "",
         f"Machine: {machine_line(report.machine)}", "",
         f"Times in ms, median (p90) of {report.runs} runs after {report.warmup} warm-up; "
         "image processing = segmentation + contours."]
    if report.samples:
        L += ["", "Table 1 — pairs (as the paper's Table 1)", ""]
        L += _table(["object", "image", "image processing", "regions", "time", "pairs", "time"],
                    [[f.name, f"{f.width}x{f.height}", _ms(f.timings, "vision"), str(f.regions),
                      _ms(f.timings, "regions"), f"{f.pairs} out of {f.possible_pairs}",
                      _ms(f.timings, "pairs")] for f in report.samples])
        L += ["", "Table 2 — triplets (as the paper's Table 2), and the hand step", ""]
        L += _table(["object", "image processing", "regions", "time", "triplets", "time",
                     "hand", "configurations", "synthesis", "total"],
                    [[f.name, _ms(f.timings, "vision"), str(f.regions), _ms(f.timings, "regions"),
                      f"{f.triplets} out of {f.possible_triplets}", _ms(f.timings, "triplets"),
                      _ms(f.timings, "hand"), str(f.configurations),
                      _ms(f.timings, *SYNTHESIS_STAGES), _ms(f.timings, "total")]
                     for f in report.samples])
    if report.samples:
        L += ["", "The paper's figures for the same kinds of object (C++ on a Celeron 800 MHz; "
              "its triplet counts are out of its own candidate count, not C(n, 3))", ""]
        L += _table(["table", "object", "image processing", "regions", "time", "found",
                     "time"],
                    [[t, name, f"{v[0]:g}", str(v[1]), f"{v[2]:g}", f"{v[3]} out of {v[4]}",
                      f"{v[5]:g}"] for t, table in (("1 pairs", PAPER_TABLE1),
                                                   ("2 triplets", PAPER_TABLE2))
                     for name, v in table.items()])
    based = [f for f in report.samples if f.baseline]
    if based:
        L += ["", "Brute-force baseline (every pair and triplet of contour samples; region "
              "method = regions + pairs + triplets)", ""]
        L += _table(BASELINE_HEAD, [_baseline_row(f) for f in based])
        L += ["", "ε ratio = best ε of any region-method grasp / best of any baseline grasp; "
              "then pairs / pairs, triplets / triplets, and triplets / the baseline's "
              "triplets whose normals positively span the plane (the class the paper's "
              "three-finger algorithm searches; the other triplets press two fingers on one "
              "face, which the hand step gets from pairs via the virtual finger); hand = the "
              "best configuration's own three finger contacts / the baseline's best."]
    if report.baseline_spacing:
        L += ["", "The baseline at finer sample spacings (same frame)", ""]
        L += _table(BASELINE_HEAD, [_baseline_row(f) for f in report.baseline_spacing])
    for title, sweep in (("Scaling with the number of regions (stars, 640x480)",
                          report.scaling_regions),
                         ("Scaling with the image size (one sample, rescaled to fill the "
                          "same share of each frame)", report.scaling_size)):
        if not sweep:
            continue
        L += ["", title, ""]
        L += _table(["frame", "size", "regions", "pairs", "triplets", "vision", "regions",
                     "pairs", "triplets", "hand", "synthesis", "total"],
                    [[f.name, f"{f.width}x{f.height}", str(f.regions), str(f.pairs),
                      str(f.triplets)] + [f"{f.timings.median(s):.2f}" for s in STAGES[:5]]
                     + [f"{f.timings.median(*SYNTHESIS_STAGES):.2f}",
                        f"{f.timings.median('total'):.2f}"] for f in sweep])
    t = targets(report)
    L += ["", "Targets", "",
          f"- synthesis <= image processing up to {TARGET_SYNTHESIS_MAX_REGIONS} regions: "
          f"{_verdict(t['synthesis_le_vision_up_to_26_regions'], t['synthesis_misses'])}",
          f"- whole pipeline at 640x480 <= {TARGET_TOTAL_MS:g} ms: "
          f"{_verdict(t['total_640x480_within_10ms'], t['total_misses'])} (worst "
          f"{_num(t['total_640x480_ms_max'], '.2f')} ms)",
          f"- baseline >= {TARGET_BASELINE_RATIO:g}x slower: "
          f"{_verdict(t['baseline_ratio_ge_100'], t['baseline_ratio_misses'])}"
          f" (least {_num(t['baseline_ratio_min'], '.0f')}x)",
          f"- region best ε >= {TARGET_EPSILON_RATIO:g} of the baseline's: "
          f"{_verdict(t['epsilon_ratio_ge_0_8'], t['epsilon_ratio_misses'])}"
          f" (least {_num(t['epsilon_ratio_min'], '.3f')})"]
    L += [f"- note: {n}" for n in report.notes]
    return "\n".join(L) + "\n"


def _verdict(ok: bool | None, misses: Sequence[str]) -> str:
    if ok is None:
        return "not measured"
    return "met" if ok else f"missed on {', '.join(misses)}"


# -- plot --------------------------------------------------------------------------------------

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

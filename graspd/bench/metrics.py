"""The figures of ``graspd bench``: stage timings, counts, the baseline beside the region method.

Plain data and pure functions over plans (no timing here): what one frame measured
(:class:`SampleFigures`), the ratios against the baseline, the targets judged. How each figure
is obtained: docs/bench-method.md.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspd.config import Config
from graspd.plan import Plan, Source
from graspd.planner.forceclosure import epsilon
from graspd.planner.geometry import closure_scale, point_segment_distance

STAGES = ("vision", "regions", "pairs", "triplets", "hand", "total")
METHOD_STAGES = ("regions", "pairs", "triplets")  # the region method, against the baseline
SYNTHESIS_STAGES = ("regions", "pairs", "triplets", "hand")

TARGET_SYNTHESIS_MAX_REGIONS = 26
TARGET_TOTAL_MS = 5.0
TARGET_BASELINE_RATIO = 100.0  # baseline time / synthesis time including the hand step
TARGET_EPSILON_RATIO = 0.9  # best epsilon at the hand's own contacts / the baseline's best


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
    # the baseline's best triplet the hand makes and reaches (bench.hand_baseline); None: none
    best_hand_triplet: float | None = None

    def ratios(self) -> dict[str, float | None]:
        """Time ratios (baseline / region method) and epsilon ratios (region / baseline).

        ``epsilon_ratio``: best of any grasp, pairs and triplets; ``_pairs``, ``_triplets``:
        the same kind on both sides; ``_spanning_triplets``: against the baseline's triplets
        of the region triplets' class; ``_configurations``: the best hand configuration's own
        finger contacts against the baseline's best grasp; ``_hand_baseline``: against the
        baseline's best grasp the hand can make (what the planner misses of the hand's
        grasps, not what the hand cannot do).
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
            "epsilon_ratio_hand_baseline": None if self.best_hand_triplet is None
            else _ratio(self.region_best_configuration or 0.0, self.best_hand_triplet),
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


def rounded(x: float | None, nd: int = 4) -> float | None:
    """``x`` rounded to ``nd`` digits for the JSON; None stays None."""
    return None if x is None else round(float(x), nd)


def targets(report: BenchReport) -> dict[str, Any]:
    """The issue's targets: met (True), missed (False) or not measured (None), and where missed.

    Synthesis vs image processing is judged on every sample and star of up to 26 regions, the
    total time on the bundled samples at 640x480, the ratios on the samples' baselines: the
    time ratio with the hand step included, the epsilon ratio at the contacts the hand makes
    (a sample with no usable configuration misses it).
    """
    small = [f for f in report.samples + report.scaling_regions
             if f.regions <= TARGET_SYNTHESIS_MAX_REGIONS]
    at_vga = [f for f in report.samples if (f.width, f.height) == (640, 480)]
    based = [(f.name, f.baseline.ratios()) for f in report.samples if f.baseline]

    def judged(items: Sequence[tuple[str, float | None]], ok: Callable[[float], bool]
               ) -> tuple[bool | None, list[str]]:
        known = [(n, v) for n, v in items if v is not None]
        return (all(ok(v) for _, v in known) if known else None,
                [n for n, v in known if not ok(v)])

    syn, syn_miss = judged([(f.name, f.timings.median(*SYNTHESIS_STAGES)
                             - f.timings.median("vision")) for f in small], lambda d: d <= 0)
    tot, tot_miss = judged([(f.name, f.timings.median("total")) for f in at_vga],
                           lambda t: t <= TARGET_TOTAL_MS)
    rat, rat_miss = judged([(n, q["baseline_ratio_with_hand"]) for n, q in based],
                           lambda r: r >= TARGET_BASELINE_RATIO)
    hand = [(n, q["epsilon_ratio_configurations"] or 0.0) for n, q in based]
    eps, eps_miss = judged(hand, lambda e: e >= TARGET_EPSILON_RATIO)
    ratios = [q["baseline_ratio_with_hand"] for _, q in based
              if q["baseline_ratio_with_hand"] is not None]
    epss = [e for _, e in hand]
    return {
        "synthesis_le_vision_up_to_26_regions": syn, "synthesis_misses": syn_miss,
        "total_640x480_ms_max": rounded(max((f.timings.median("total") for f in at_vga),
                                       default=None)),
        "total_640x480_within_5ms": tot, "total_misses": tot_miss,
        "baseline_ratio_min": rounded(min(ratios) if ratios else None, 2),
        "baseline_ratio_ge_100": rat, "baseline_ratio_misses": rat_miss,
        "epsilon_ratio_min": rounded(min(epss) if epss else None),
        "epsilon_ratio_ge_0_9": eps, "epsilon_ratio_misses": eps_miss,
    }

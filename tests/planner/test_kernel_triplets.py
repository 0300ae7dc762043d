"""The compiled triplet candidates (triplets_kernel) against the numpy code: the same
triplets in the same order, the same foci, contacts and arc lengths bit for bit, the same
rejection counts, and the half-plane table (``halfplanes.LineTable``) under them bit for bit;
on every bundled sample's regions, on random and regular polygons and on random region sets
with exactly parallel lines; and when the kernel is used."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import Any

import numpy as np
import pytest
from helpers.kernels import sample_config, spy_on, with_kernels
from helpers.random_polygons import polygons
from helpers.shapes import make_object, ngon, rectangle
from hypothesis import HealthCheck, given, settings

from graspd.config import Config, PlannerConfig
from graspd.plan import Region, SceneObject
from graspd.planner import halfplanes, kernels, pipeline, triplets
from graspd.planner.geometry import RegionArrays, region_arrays
from graspd.planner.regions import find_regions
from graspd.planner.triplets import _candidates, find_triplets, interior_projections
from graspd.samples import SAMPLES

pytest.importorskip("numba")

from graspd.planner import triplets_kernel

REASONS = ("not positively spanning", "empty intersection", "not force closure")


def assert_same_triplets(regions: list[Region], obj: SceneObject, cfg: PlannerConfig,
                         arrays: RegionArrays | None = None) -> Counter[str]:
    """Both ways: the candidates bit for bit, then the same triplets and rejections; returns
    the rejections, with the candidates and triplets found counted as "candidates" and
    "found"."""
    g = arrays if arrays is not None else region_arrays(regions)
    origin = np.asarray(obj.centroid_mm, dtype=float)
    want = _candidates(g, origin, cfg)
    with kernels.scope("numba"):
        got = _candidates(g, origin, cfg)
    assert got[4] == want[4]
    for x, y in zip(want[:4], got[:4], strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype
        assert x.tobytes() == y.tobytes()
    rej_numpy: Counter[str] = Counter()
    rej_kernel: Counter[str] = Counter()
    found = find_triplets(regions, obj, cfg, rej_numpy, arrays)
    with kernels.scope("numba"):
        compiled = find_triplets(regions, obj, cfg, rej_kernel, arrays)
    assert rej_kernel == rej_numpy
    assert [(t.regions, t.contacts_mm.tobytes(), t.focus_mm.tobytes(), t.epsilon)
            for t in compiled] == [(t.regions, t.contacts_mm.tobytes(), t.focus_mm.tobytes(),
                                    t.epsilon) for t in found]
    return rej_numpy + Counter({"candidates": len(want[0]), "found": len(found)})


def assert_same_table(g: RegionArrays, origin: np.ndarray, beta_deg: float) -> int:
    """The kernel's lines, table and pairwise pre-filter are LineTable's bit for bit; returns
    how many (line, group) bounds are blocked (a parallel line that cuts the other off)."""
    start, end = g.start - origin, g.end - origin
    a, b = interior_projections(start, end, g.direction, g.normal, beta_deg)
    beta = math.radians(beta_deg)
    ka, kb = triplets_kernel._lines(start, end, np.ascontiguousarray(g.direction),
                                    np.ascontiguousarray(g.normal), math.cos(beta),
                                    math.sin(beta))
    assert ka.tobytes() == a.reshape(-1, 2).tobytes() and kb.tobytes() == b.reshape(-1).tobytes()
    table = halfplanes.LineTable(ka, kb, group_size=3)
    upper, lower, blocked = triplets_kernel._table(ka, kb)
    assert upper.tobytes() == table.upper.tobytes() and lower.tobytes() == table.lower.tobytes()
    assert np.array_equal(blocked, table.blocked)
    meets = triplets_kernel._pair_meets(upper, lower, blocked)
    assert np.array_equal(meets, table.pair_meets())
    return int(blocked.sum())


def test_every_samples_triplets_are_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    caught: list[tuple[Any, ...]] = []
    real = pipeline.find_triplets

    def spy(*args: Any, arrays: RegionArrays | None = None) -> Any:
        caught.append((*args, arrays))
        return real(*args, arrays=arrays)

    monkeypatch.setattr(pipeline, "find_triplets", spy)
    seen: Counter[str] = Counter()
    for name in SAMPLES:
        image, cfg = sample_config(name, Config())
        caught.clear()
        pipeline.plan_image(image, with_kernels(cfg, "numpy"))
        assert caught, name
        for regions, obj, pcfg, _, arrays in caught:
            seen += assert_same_triplets(regions, obj, pcfg, arrays)
            g = arrays if arrays is not None else region_arrays(regions)
            assert_same_table(g, np.asarray(obj.centroid_mm, dtype=float), pcfg.beta_deg)
    # The premise: triplets found, and rejected for each reason.
    assert seen["found"] > 400 and min(seen[r] for r in REASONS) > 100, seen


def test_random_polygons_give_the_same_triplets() -> None:
    cfg = PlannerConfig()
    seen: Counter[str] = Counter()

    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
              database=None)
    @given(polygons())
    def each(poly: np.ndarray) -> None:
        obj = make_object(poly, step_mm=0.2)
        seen.update(assert_same_triplets(find_regions(obj, cfg), obj, cfg))

    each()
    assert seen["found"] > 20 and seen["not positively spanning"] > 20, seen
    assert seen["empty intersection"] > 0, seen


@pytest.mark.parametrize("sides", [3, 4, 5, 6, 7, 8, 12])
def test_regular_polygons_give_the_same_triplets(sides: int) -> None:
    cfg = PlannerConfig()
    obj = make_object(ngon(sides, 40, rot_deg=7.0 * sides), step_mm=0.2)
    regions = find_regions(obj, cfg)
    assert len(regions) == sides
    seen = assert_same_triplets(regions, obj, cfg)
    # A regular polygon's spanning triplets all meet (at its centre); a square's triplets
    # hold two opposite faces: none spans with the margin.
    assert (seen["found"] > 0) == (sides != 4) and seen["empty intersection"] == 0
    assert seen["not positively spanning"] == math.comb(sides, 3) - seen["candidates"]


def random_regions(rng: np.random.Generator, n: int) -> tuple[list[Region], SceneObject]:
    """n segments round a centre, their normals roughly inward; some repeat an earlier one's
    normal exactly, reversed or not (parallel lines: the blocked bounds), some are short."""
    angle = rng.uniform(0, 2 * np.pi, n)
    spread = rng.uniform(-0.6, 0.6, n)
    for r in range(1, n):
        if rng.random() < 0.3:
            s = int(rng.integers(r))
            angle[r] = angle[s] + (np.pi if rng.random() < 0.5 else 0.0)
            spread[r] = spread[s]
    centre = np.array([150.0, 120.0])
    radius = rng.uniform(10, 50, n)
    normal = -np.stack([np.cos(angle + spread), np.sin(angle + spread)], axis=1)
    mid = centre + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    direction = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
    half = np.where(rng.random(n) < 0.2, rng.uniform(0.01, 0.5, n), rng.uniform(2, 20, n))
    regions = [Region(id=2 * r, object=0, contour=0,
                      start_mm=mid[r] - half[r] * direction[r],
                      end_mm=mid[r] + half[r] * direction[r], normal=normal[r],
                      length_mm=float(2 * half[r]), normal_error_deg=(1.0,) * 4)
               for r in range(n)]
    obj = make_object(rectangle(100, 100) + centre - 50.0)
    return regions, obj


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_random_region_sets_give_the_same_triplets(seed: int) -> None:
    rng = np.random.default_rng(seed)
    seen: Counter[str] = Counter()
    blocked = 0
    for _ in range(15):
        regions, obj = random_regions(rng, int(rng.integers(3, 25)))
        cfg = dataclasses.replace(PlannerConfig(), beta_deg=float(rng.uniform(5, 30)),
                                  span_margin_deg=float(rng.uniform(0, 10)))
        seen += assert_same_triplets(regions, obj, cfg)
        blocked += assert_same_table(region_arrays(regions),
                                     np.asarray(obj.centroid_mm, dtype=float), cfg.beta_deg)
    assert blocked > 0  # the premise: exactly parallel lines that cut each other off
    assert seen["found"] > 0 and min(seen[r] for r in REASONS[:2]) > 0, seen


def test_the_kernel_runs_only_inside_a_kernels_scope(monkeypatch: pytest.MonkeyPatch) -> None:
    used: list[int] = []
    spy_on(monkeypatch, triplets_kernel, "candidates", used)
    cfg = PlannerConfig()
    obj = make_object(ngon(6, 40), step_mm=0.2)
    regions = find_regions(obj, cfg)
    want = find_triplets(regions, obj, cfg)
    assert used == [] and len(want) == 2
    image, config = sample_config("triangle", Config())
    pipeline.plan_image(image, with_kernels(config, "numpy"))
    assert used == []
    pipeline.plan_image(image, with_kernels(config, "numba"))
    assert used == [3]
    with kernels.scope("numba"):
        assert len(find_triplets(regions, obj, cfg)) == 2
    assert used == [3, 6]
    assert triplets.MIN_AREA_MM2 == triplets_kernel.MIN_AREA_MM2

"""The compiled pair candidates (``triplets_kernel.pair_candidates``) against the numpy code
(``pairs._candidates``): the same pairs in the same order, the same arc lengths bit for bit
and the same rejection counts, on every bundled sample's regions and on random segments
(opposed and not, overlapping and not, parallel and tilted); and when the kernel is used."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from helpers.kernels import sample_config, spy_on, with_kernels

from graspd.config import Config, PlannerConfig
from graspd.planner import kernels, pairs
from graspd.planner.geometry import RegionArrays, region_arrays
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES

pytest.importorskip("numba")

from graspd.planner import triplets_kernel


def assert_same_candidates(g: RegionArrays, cfg: PlannerConfig) -> Counter[str]:
    """Both ways bit for bit; returns the rejections, the candidates counted as "found"."""
    rej_numpy: Counter[str] = Counter()
    want = pairs._candidates(g, cfg, rej_numpy)
    rej_kernel: Counter[str] = Counter()
    with kernels.scope("numba"):
        got = pairs._candidates(g, cfg, rej_kernel)
    for x, y in zip(want, got, strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype
        assert np.ascontiguousarray(x).tobytes() == y.tobytes()
    assert +rej_kernel == +rej_numpy
    return rej_numpy + Counter(found=len(want[0]))


def test_every_sample_gets_the_numpy_pair_candidates() -> None:
    seen: Counter[str] = Counter()
    for name in SAMPLES:
        image, cfg = sample_config(name, Config())
        plan = plan_image(image, with_kernels(cfg, "numpy"))
        for obj in plan.objects:
            mine = [r for r in plan.regions if r.object == obj.id]
            if len(mine) >= 2:
                seen += assert_same_candidates(region_arrays(mine), cfg.planner)
    assert min(seen["found"], seen["normals not opposed"], seen["no mutual projection"]) > 0


def _random_segments(rng: np.random.Generator, n: int) -> RegionArrays:
    """n segments, some exactly antiparallel to others, in a small box (many overlap)."""
    angle = rng.uniform(0.0, 2 * np.pi, n)
    angle[n // 2:] = angle[:n - n // 2] + np.pi + rng.choice([0.0, 0.0, 0.05], n - n // 2)
    d = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    start = rng.uniform(0.0, 40.0, (n, 2))
    length = rng.uniform(2.0, 30.0, n)
    end = start + length[:, None] * d
    normal = np.stack([-d[:, 1], d[:, 0]], axis=1)
    return RegionArrays(start, end, d, normal, length, np.zeros((n, 0)))


def test_random_segments_get_the_numpy_pair_candidates() -> None:
    rng = np.random.default_rng(8)
    cfg = Config().planner
    seen: Counter[str] = Counter()
    for _ in range(40):
        seen += assert_same_candidates(_random_segments(rng, int(rng.integers(2, 30))), cfg)
    assert min(seen["found"], seen["normals not opposed"], seen["no mutual projection"]) > 50


def test_the_pair_kernel_runs_only_in_a_kernels_scope(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    spy_on(monkeypatch, triplets_kernel, "pair_candidates", calls)
    g = _random_segments(np.random.default_rng(9), 10)
    pairs._candidates(g, Config().planner, Counter())
    assert calls == []
    with kernels.scope("numba"):
        pairs._candidates(g, Config().planner, Counter())
    assert calls == [10]

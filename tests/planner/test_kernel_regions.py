"""The compiled regions stage (``regions_kernel``) against the numpy one, bit for bit: the
segments, normals, error and offset bins and rejection counts of every bundled sample's
contours and of shapes that take every branch (circles: one cyclic run; small circles: no
flat stretch; S-bends: pieces cut again; holes, degenerate rings, repeated points), the
resampled rings and their bending, and numpy's sums and searches the kernel reproduces."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from helpers.kernels import spy_on
from helpers.random_polygons import polygons
from helpers.shapes import dense, ngon, rectangle
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspd.calibration import Calibration
from graspd.config import Config, PlannerConfig
from graspd.planner import curvature, kernels, regions
from graspd.samples import SAMPLES, load_sample
from graspd.vision.contours import find_objects

pytest.importorskip("numba")

from graspd.planner import regions_kernel

CFG = PlannerConfig()
Contours = list[np.ndarray]


def sample_contours(name: str) -> list[Contours]:
    """The contours of each object of a bundled sample that the planner plans on."""
    image, mm_per_px = load_sample(name)
    cfg = Config()
    cal = dataclasses.replace(cfg.calibration, mm_per_px=mm_per_px, homography=[])
    found = find_objects(image, cfg.vision, Calibration.from_config(cal))
    return [[c.points_mm for c in o.contours] for o in found.objects if not o.touches_border]


def identical(a: np.ndarray, b: np.ndarray) -> bool:
    """The same dtype, shape and bytes (so signed zeros and nan payloads too)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def both(contours: Sequence[np.ndarray], cfg: PlannerConfig = CFG
         ) -> tuple[regions.Segments, Counter[str]]:
    """The kernel's segments and rejections, asserted identical to numpy's."""
    want_rej: Counter[str] = Counter()
    want = regions.contour_segments(contours, cfg, want_rej)
    got_rej: Counter[str] = Counter()
    with kernels.scope("numba"):
        got = regions.contour_segments(contours, cfg, got_rej)
    for field in dataclasses.fields(regions.Segments):
        assert identical(getattr(got, field.name), getattr(want, field.name)), field.name
    assert got_rej == want_rej and list(got_rej) == list(want_rej)
    assert_same_rings(contours, cfg)
    return got, got_rej


def assert_same_rings(contours: Sequence[np.ndarray], cfg: PlannerConfig = CFG) -> None:
    want = curvature.curvature_rings(contours, cfg.k_mm, cfg.resample_mm)
    want_resampled = curvature.resample_rings(contours, cfg.resample_mm)
    with kernels.scope("numba"):
        got = curvature.curvature_rings(contours, cfg.k_mm, cfg.resample_mm)
        got_resampled = curvature.resample_rings(contours, cfg.resample_mm)
    for field in dataclasses.fields(curvature.Rings):
        assert identical(getattr(got, field.name), getattr(want, field.name)), field.name
    for g, w in zip(got_resampled, want_resampled, strict=True):
        assert identical(g, w)


class Premises:
    """What the numpy path did on the inputs compared (spied on): that the tests take the
    branches they are meant to."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.seen: Counter[str] = Counter()
        real_unwrap = regions._unwrap
        real_split_runs, real_split = regions._split_runs, regions._split

        def unwrap(p: np.ndarray) -> np.ndarray:
            wraps = bool((np.abs(np.diff(p)) >= np.pi).any())
            self.seen["tangent wraps" if wraps else "tangent never wraps"] += 1
            return real_unwrap(p)

        def split_runs(phi: np.ndarray, *args: Any) -> tuple[np.ndarray, np.ndarray]:
            lo, hi = real_split_runs(phi, *args)
            self.seen["runs cut"] += int(len(lo) > len(args[0]))
            return lo, hi

        def split(phi: np.ndarray, lo: int, hi: int, max_turn_deg: float,
                  out: list[tuple[int, int]], offset: int) -> None:
            before = len(out)
            real_split(phi, lo, hi, max_turn_deg, out, offset)
            self.seen["cut again"] += 1
            self.seen["cut again into 3 or more"] += int(len(out) - before >= 3)

        monkeypatch.setattr(regions, "_unwrap", unwrap)
        monkeypatch.setattr(regions, "_split_runs", split_runs)
        monkeypatch.setattr(regions, "_split", split)


@pytest.fixture
def premises(monkeypatch: pytest.MonkeyPatch) -> Premises:
    return Premises(monkeypatch)


def test_every_sample_gives_the_same_segments_bit_for_bit(premises: Premises) -> None:
    n_segments = 0
    for name in SAMPLES:
        objects = sample_contours(name)
        assert objects, name
        for contours in objects:
            n_segments += len(both(contours)[0].length)
        both([c for contours in objects for c in contours])  # all objects as one batch
    assert n_segments > 100 and premises.seen["runs cut"] > 0  # the premise


def test_circles_are_one_cyclic_run_or_no_flat_stretch(premises: Premises) -> None:
    for radius_mm in (40.0, 25.0, 12.0):
        circle = ngon(720, radius_mm)
        bending = curvature.curvature_rings([circle], CFG.k_mm, CFG.resample_mm).bending_deg
        assert np.abs(bending).max() < CFG.alpha_deg  # the premise: flat all round
        seg, _ = both([circle])
        assert len(seg.length) >= 2
    assert premises.seen["runs cut"] == 3
    for radius_mm in (4.0, 2.0):
        seg, rej = both([ngon(360, radius_mm)])
        assert len(seg.length) == 0 and rej["contour has no flat stretch"] == 1
    # A flat square with a tiny round hole: one ring without a flat stretch among others.
    seg, rej = both([dense(rectangle(60, 40), 0.3), ngon(360, 3.0)[::-1]])
    assert len(seg.length) == 4 and rej["contour has no flat stretch"] == 1


def wavy_slab(periods: float, amplitude_mm: float, length_mm: float = 120.0) -> np.ndarray:
    """A slab whose top is a sine: flat by the bending threshold, but its tangent swings
    back and forth (S-bends)."""
    x = np.linspace(0.0, length_mm, int(length_mm * 5))
    top = np.stack([x[::-1] + 40, 100 - amplitude_mm * np.sin(
        2 * np.pi * periods * x[::-1] / length_mm)], axis=1)
    return np.vstack([[[40.0, 140.0], [40.0 + length_mm, 140.0]], top])


def test_s_bends_are_cut_again_the_same_way(premises: Premises) -> None:
    for periods, amplitude_mm in ((2, 4.0), (3, 3.0), (1.5, 6.0), (4, 2.5), (2.5, 5.0)):
        both([wavy_slab(periods, amplitude_mm)])
        both([wavy_slab(periods, amplitude_mm)], dataclasses.replace(CFG, max_turn_deg=12.0))
    assert premises.seen["cut again"] > 5 and premises.seen["cut again into 3 or more"] > 0


def test_degenerate_and_repeated_points_give_the_same_segments() -> None:
    sq = rectangle(30, 20)
    both([sq[:1]])  # one point: eight samples in one place
    both([sq[:2]])  # a needle
    both([sq[:3]])
    both([np.repeat(sq, 3, axis=0)])  # every corner three times: zero-length steps
    both([sq, sq[:1] + 50.0, np.repeat(dense(sq[::-1] * 0.5 + 50.0), 2, axis=0)])


def test_a_ring_without_points_is_numpys_error_either_way() -> None:
    contours = [rectangle(30, 20), np.zeros((0, 2))]
    with pytest.raises(IndexError) as numpy_error:
        regions.contour_segments(contours, CFG)
    with kernels.scope("numba"), pytest.raises(IndexError) as kernel_error:
        regions.contour_segments(contours, CFG)
    assert str(kernel_error.value) == str(numpy_error.value)


planner_configs = st.builds(
    PlannerConfig, alpha_deg=st.floats(5.0, 40.0), k_mm=st.floats(0.5, 4.0),
    resample_mm=st.floats(0.2, 1.5), min_region_mm=st.floats(1.0, 12.0),
    max_turn_deg=st.floats(8.0, 90.0))


@settings(max_examples=60, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(polygons(), st.booleans(), st.floats(0.0, 0.3), planner_configs)
def test_random_polygons_give_the_same_segments(poly: np.ndarray, traced: bool,
                                                jitter_mm: float, cfg: PlannerConfig) -> None:
    rng = np.random.default_rng(len(poly))
    outline = dense(poly, 0.25) if traced else poly
    outline = outline + rng.uniform(-jitter_mm, jitter_mm, outline.shape)
    centre = poly.mean(axis=0)  # a hole about there (it may cross the outline: no matter)
    hole = ngon(48, 6.0, (float(centre[0]), float(centre[1])))[::-1]
    both([outline], cfg)
    both([outline, hole], cfg)


def test_random_shapes_take_every_branch(premises: Premises) -> None:
    """Polygons with wavy sides and random settings."""
    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(3, 9))
        base = ngon(n, float(rng.uniform(15, 50)), rot_deg=float(rng.uniform(0, 360)))
        outline = dense(base, 0.3)
        centre = base.mean(axis=0)
        radial = outline - centre
        angle = np.arctan2(radial[:, 1], radial[:, 0])
        outline = centre + radial * (1 + float(rng.uniform(0, 0.08)) * np.sin(
            float(rng.integers(2, 9)) * angle))[:, None]
        cfg = dataclasses.replace(CFG, max_turn_deg=float(rng.uniform(8, 60)),
                                  alpha_deg=float(rng.uniform(8, 30)))
        both([outline], cfg)
    seen = premises.seen
    assert min(seen["tangent wraps"], seen["tangent never wraps"], seen["runs cut"],
               seen["cut again"]) > 0, seen


def test_numpys_sums_and_searches_are_reproduced() -> None:
    rng = np.random.default_rng(5)
    for n in [*range(1, 300), 511, 1000, 1562, 4097, 20000]:
        a = rng.normal(0.0, 1.0, n + 3) * 10.0 ** rng.uniform(-3, 3)
        lo = int(rng.integers(0, 3))
        want = np.add.reduceat(a[lo:lo + n], [0])[0]
        got = a[lo] + regions_kernel.pairwise_sum(a, lo + 1, n - 1)
        assert identical(np.float64(got), want), n
    for _ in range(200):
        arr = np.sort(np.round(rng.uniform(0, 10, int(rng.integers(1, 60))), 1))
        keys = np.round(rng.uniform(-1, 11, int(rng.integers(0, 40))), 1)
        if rng.random() < 0.5:
            keys.sort()
        if rng.random() < 0.2:
            arr[-1], keys[: len(keys) // 3] = np.nan, np.nan
        assert identical(regions_kernel.searchsorted_left(arr, keys),
                         np.searchsorted(arr, keys, side="left"))
    x = np.concatenate([rng.normal(0, 20, 2000), np.arange(-6, 7) * math.pi, [0.0, -0.0]])
    got_mod = [regions_kernel._mod(v, 2 * math.pi) for v in x]
    assert identical(np.array(got_mod), np.mod(x, 2 * math.pi))
    assert identical(x * regions_kernel._DEG, np.degrees(x))


def spy(monkeypatch: pytest.MonkeyPatch, name: str) -> list[int]:
    calls: list[int] = []
    spy_on(monkeypatch, regions_kernel, name, calls, lambda args: 1)
    return calls


def test_the_kernel_runs_only_inside_a_kernels_scope(monkeypatch: pytest.MonkeyPatch) -> None:
    segments, bend = spy(monkeypatch, "contour_segments"), spy(monkeypatch, "resample_bend")
    resample = spy(monkeypatch, "resample")
    contours = [ngon(6, 30)]
    regions.contour_segments(contours, CFG)
    curvature.curvature_rings(contours, CFG.k_mm, CFG.resample_mm)
    curvature.resample_rings(contours, CFG.resample_mm)
    assert segments == bend == resample == []
    with kernels.scope("numba"):
        regions.contour_segments(contours, CFG)
        curvature.curvature_rings(contours, CFG.k_mm, CFG.resample_mm)
        curvature.resample_rings(contours, CFG.resample_mm)
    assert segments == resample == [1] and bend == [1, 1]  # contour_segments's, curvature's
    with kernels.scope("numpy"):
        regions.contour_segments(contours, CFG)
    assert segments == [1]

"""The bundled samples: images equal a fresh render, shapes are sane, vision finds them."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers.vision_helpers import distance_to_polygon

from graspd.config import VisionConfig
from graspd.errors import InputError
from graspd.samples import SAMPLES, get_sample, load_sample, sample_image_path
from graspd.vision.contours import find_objects
from graspd.vision.render import signed_area

PAPER_OBJECTS = ["nut", "allen_key", "scissors", "pincers", "rabbit", "salamander", "ponce"]
HOLES = {"nut": 1, "scissors": 2, "ring": 1}
ROOT = Path(__file__).resolve().parents[1]


def _crossing_edges(ring: np.ndarray, block: int = 256) -> int:
    """How many pairs of non-adjacent edges of a closed polygon properly cross (all pairs,
    in blocks of rows so that a traced outline of 1400 points stays small in memory)."""
    a, b = ring, np.roll(ring, -1, axis=0)
    d = b - a
    n = len(ring)

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.asarray(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0])

    hits = 0
    for lo in range(0, n, block):
        rows = np.arange(lo, min(n, lo + block))
        den = cross(d[rows, None], d[None, :])
        w = a[None, :] - a[rows, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = cross(w, d[None, :]) / den
            u = cross(w, d[rows, None]) / den
        i, j = np.meshgrid(rows, np.arange(n), indexing="ij")
        adjacent = (np.abs(i - j) <= 1) | (np.abs(i - j) == n - 1)
        hit = (t > 0) & (t < 1) & (u > 0) & (u < 1) & ~adjacent & (np.abs(den) > 1e-12)
        hits += int(hit.sum())
    return hits // 2


def test_crossing_count_finds_a_bow_tie() -> None:
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    assert _crossing_edges(square) == 0
    assert _crossing_edges(square[[0, 1, 3, 2]]) == 1  # edges 1-2 and 3-0 cross
    assert _crossing_edges(square[[0, 1, 3, 2]], block=1) == 1


def test_bundled_images_equal_a_fresh_render() -> None:
    for name, sample in SAMPLES.items():
        bundled = cv2.imread(str(sample_image_path(name)), cv2.IMREAD_UNCHANGED)
        assert bundled is not None, name
        fresh = sample.render()
        assert bundled.shape == fresh.shape == (sample.height, sample.width)
        assert np.abs(bundled.astype(int) - fresh.astype(int)).max() <= 1, name


def test_make_samples_check_passes() -> None:
    spec = importlib.util.spec_from_file_location("make_samples", ROOT / "scripts/make_samples.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--check"]) == 0


@pytest.mark.parametrize("name", list(SAMPLES))
def test_sample_shapes_are_simple_oriented_and_hand_sized(name: str) -> None:
    sample = SAMPLES[name]
    for obj in sample.polygons:
        assert signed_area(obj[0]) > 0
        assert all(signed_area(h) < 0 for h in obj[1:])
        for ring in obj:
            assert _crossing_edges(ring) == 0
        span = obj[0].max(axis=0) - obj[0].min(axis=0)
        if name in PAPER_OBJECTS:
            assert 60.0 <= span.max() <= 160.0
        # The whole object is inside the frame, with a margin.
        placed = np.vstack(sample.placed()[0]) / sample.mm_per_px
        assert placed.min() > 5 and placed[:, 0].max() < sample.width - 5
        assert placed[:, 1].max() < sample.height - 5
    if name == "ponce":
        assert 20 <= len(sample.polygons[0][0]) <= 26


@pytest.mark.parametrize("name", list(SAMPLES))
def test_vision_finds_each_sample(name: str) -> None:
    sample = SAMPLES[name]
    image, mm_per_px = load_sample(name)
    assert image.shape == (480, 640) and image.dtype == np.uint8
    assert mm_per_px == sample.mm_per_px
    res = find_objects(image, VisionConfig(), sample.calibration())
    assert len(res.objects) == 1 and not res.objects[0].touches_border
    obj = res.objects[0]
    truth = sample.placed()[0]
    assert len(obj.contours) == 1 + HOLES.get(name, 0)
    true_area = sum(signed_area(r) for r in truth)
    assert obj.area_mm2 == pytest.approx(true_area, rel=5e-3)
    for c, ring in zip(obj.contours, truth, strict=True):
        assert distance_to_polygon(c.points_mm, ring).max() < 0.5 * mm_per_px


def test_unknown_sample_is_an_input_error() -> None:
    with pytest.raises(InputError, match="no sample 'teapot'; one of nut"):
        get_sample("teapot")
    with pytest.raises(InputError, match="no sample 'teapot'"):
        load_sample("teapot")

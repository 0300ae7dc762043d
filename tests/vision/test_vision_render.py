"""The renderer's pixel coverage against exact area arithmetic."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from graspd.calibration import Calibration
from graspd.samples.shapes import disk, regular_polygon, ring
from graspd.vision.render import coverage, render_polygons, signed_area


def _overlap(lo: float, hi: float, n: int) -> np.ndarray:
    """Length of [lo, hi] inside each unit cell [i, i+1]."""
    i = np.arange(n)
    return np.clip(np.minimum(hi, i + 1) - np.maximum(lo, i), 0.0, 1.0)


def test_rectangle_coverage_is_exact_per_pixel() -> None:
    x0, x1, y0, y1 = 3.3, 11.75, 2.6, 7.1
    rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    cov = coverage([[rect]], 16, 10)
    truth = np.outer(_overlap(y0, y1, 10), _overlap(x0, x1, 16))
    assert np.abs(cov - truth).max() < 1e-12


def test_orientation_of_rings_does_not_matter() -> None:
    star = regular_polygon(7, 30.0, 5.0) + 40.0
    a = coverage([[star]], 80, 80)
    b = coverage([[star[::-1]]], 80, 80)
    assert np.array_equal(a, b)


def test_total_coverage_is_area_with_holes_subtracted() -> None:
    rings = [r + 50.0 for r in ring(40.0, 15.0)]
    cov = coverage([rings], 100, 100)
    area = signed_area(rings[0]) + signed_area(rings[1])  # hole is negative
    assert cov.sum() == pytest.approx(area, rel=1e-12)
    assert cov[50, 50] == 0.0 and cov[50, 20] == 1.0


def test_polygon_larger_than_the_image_is_clipped() -> None:
    big = np.array([[-50.0, -20.0], [100.3, -20.0], [100.3, 500.0], [-50.0, 500.0]])
    cov = coverage([[big]], 120, 40)
    assert np.all(cov[:, :100] == 1.0)
    assert np.allclose(cov[:, 100], 0.3)
    assert np.all(cov[:, 101:] == 0.0)


def test_matches_heavy_supersampling() -> None:
    tri = np.array([[10.3, 5.7], [50.9, 12.2], [22.1, 44.4]])
    s = 32
    m = np.zeros((64 * s, 64 * s), np.uint8)
    cv2.fillPoly(m, [np.round((tri * s - 0.5) * 256).astype(np.int32)], 1, shift=8)
    ref = m.reshape(64, s, 64, s).mean(axis=(1, 3))
    assert np.abs(coverage([[tri]], 64, 64) - ref).max() < 2.0 / s


def test_render_grey_levels_noise_and_light() -> None:
    cal = Calibration.from_scale(0.5)
    objs = [[disk(30.0) + np.array([160.0, 120.0])]]
    img = render_polygons(objs, cal, 640, 480, object_grey=40, background_grey=200)
    assert img.dtype == np.uint8 and img.shape == (480, 640)
    assert img[240, 320] == 40 and img[5, 5] == 200
    hard = render_polygons(objs, cal, 640, 480, antialias=False)
    assert set(np.unique(hard)) == {40, 200}
    assert set(np.unique(img)) > {40, 200}  # edge pixels in between
    n1 = render_polygons(objs, cal, 640, 480, noise_sigma=3.0, seed=7)
    n2 = render_polygons(objs, cal, 640, 480, noise_sigma=3.0, seed=7)
    n3 = render_polygons(objs, cal, 640, 480, noise_sigma=3.0, seed=8)
    assert np.array_equal(n1, n2) and not np.array_equal(n1, n3)
    assert abs(float(n1[:100, :100].astype(float).std()) - 3.0) < 0.3
    lit = render_polygons(objs, cal, 640, 480, background_grey=200, light_gradient=0.4)
    assert lit[0, 0] == round(200 * (1 + 0.4 * (0.5 / 640 - 0.5)))
    assert lit[0, 639] == round(200 * (1 + 0.4 * (639.5 / 640 - 0.5)))


def test_render_through_a_homography_keeps_pixel_area() -> None:
    M = np.array([[2.0, 0.3, 100.0], [-0.2, 2.1, 80.0], [3e-4, 1e-4, 1.0]])  # mm -> px
    H = np.linalg.inv(M)
    cal = Calibration(H / H[2, 2], 0.5)
    square = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 60.0], [0.0, 60.0]])
    img = render_polygons([[square]], cal, 640, 480, object_grey=255, background_grey=0)
    px_area = signed_area(cal.mm_to_px(square))
    assert img.astype(float).sum() / 255.0 == pytest.approx(px_area, rel=2e-3)

"""k-angular bending on uniformly resampled contours: known angles, signs and batching."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.shapes import dense, ngon, rectangle

from graspd.planner.curvature import curvature, curvature_rings, resample_closed


def test_resampling_is_uniform_and_keeps_the_perimeter() -> None:
    square = rectangle(40, 40)
    q = resample_closed(square, 0.5)
    steps = np.hypot(*(np.roll(q, -1, axis=0) - q).T)
    assert len(q) == 320  # perimeter 160 / 0.5
    # Chords equal the step except where they cut a corner.
    assert np.count_nonzero(np.abs(steps - 0.5) > 1e-9) <= 4
    np.testing.assert_allclose(q[0], square[0])


def test_square_corners_bend_90_and_edges_0() -> None:
    q, bend, k = curvature(rectangle(40, 40), k_mm=2.0, step_mm=0.5)
    assert k == 4
    corner = np.min(np.hypot(*(q[:, None, :] - rectangle(40, 40)[None]).transpose(2, 0, 1)),
                    axis=1)
    assert np.all(np.abs(bend[corner > 2.0 + 1e-6]) < 1e-9)  # farther than k from any corner
    at_corner = bend[corner < 1e-6]
    np.testing.assert_allclose(at_corner, 90.0, atol=1e-6)


def test_circle_bending_is_k_over_r_and_a_hole_is_negative() -> None:
    r, k_mm = 30.0, 2.0
    outer = ngon(720, r)
    _, bend, _ = curvature(outer, k_mm, 0.5)
    assert np.median(bend) == pytest.approx(math.degrees(k_mm / r), rel=0.02)
    _, hole_bend, _ = curvature(outer[::-1], k_mm, 0.5)  # a hole: material outside
    assert np.median(hole_bend) == pytest.approx(-math.degrees(k_mm / r), rel=0.02)


def test_concave_corner_is_negative() -> None:
    # An L shape: five convex corners (+90) and one concave (-90).
    ell = np.array([[0, 0], [60, 0], [60, 20], [20, 20], [20, 60], [0, 60]], float)
    q, bend, _ = curvature(dense(ell), 2.0, 0.5)
    near = np.hypot(*(q - [20, 20]).T) < 0.26
    assert bend[near].min() == pytest.approx(-90.0, abs=1e-6)
    assert bend.max() == pytest.approx(90.0, abs=1e-6)


def test_batch_of_rings_equals_one_by_one() -> None:
    contours = [ngon(6, 30), ngon(200, 10)[::-1], rectangle(20, 8)]
    rings = curvature_rings(contours, 1.5, 0.5)
    for i, c in enumerate(contours):
        q, bend, k = curvature(c, 1.5, 0.5)
        sl = slice(int(rings.start[i]), int(rings.start[i] + rings.size[i]))
        np.testing.assert_allclose(rings.points[sl], q, atol=1e-9)
        np.testing.assert_allclose(rings.bending_deg[sl], bend, atol=1e-9)
        assert int(rings.k[i]) == k


def test_bending_is_independent_of_the_image_scale() -> None:
    # k and the step are in mm: the same shape at another size bends the same at the corners.
    small, large = ngon(3, 20), ngon(3, 20) * 3
    _, b1, _ = curvature(small, 1.0, 0.25)
    _, b2, _ = curvature(large, 3.0, 0.75)
    np.testing.assert_allclose(np.sort(b1), np.sort(b2), atol=1e-6)

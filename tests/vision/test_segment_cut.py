"""Shortcuts of background segmentation give what they shortcut, exactly.

* The grey cut (segment._grey_cut) decides every pixel as comparing it with the level
  (table + object grey) / 2 in float32 does: on random windows, on steep and flat tables, at
  the ends of the grey range, and on pixels placed at the level itself.
* The opening within the material's box (segment._open) is OpenCV's opening of the whole
  frame: material anywhere, at the frame's edges too.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from graspd.vision.segment import _grey_cut, _open


@pytest.mark.parametrize("seed", range(6))
def test_the_grey_cut_is_the_per_pixel_comparison(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for trial in range(200):
        h, w = (int(v) for v in rng.integers(1, 30, 2))
        kind = trial % 4
        if kind == 0:  # anything
            mean = rng.random((h, w)) * 255.0
        elif kind == 1:  # flat, including the ends of the range and half levels
            mean = np.full((h, w), rng.choice([0.0, 255.0, 127.5, 254.5, rng.random() * 255]))
        else:  # a gentle gradient, on half levels for kind 3
            mean = np.clip(rng.random() * 255 + rng.random() * 10 * rng.random((h, w)), 0, 255)
            if kind == 3:
                mean = np.round(mean * 2.0) / 2.0
        mean32 = mean.astype(np.float32)
        grey = np.float32(rng.choice([0.0, 255.0, float(rng.integers(0, 256)),
                                      rng.random() * 255]))
        mid = (mean32 + grey) * np.float32(0.5)
        if trial % 2:  # frame values at and around the level
            frame = np.clip(np.round(mid) + rng.integers(-2, 3, (h, w)), 0, 255)
        else:
            frame = rng.integers(0, 256, (h, w))
        blurred = frame.astype(np.uint8)
        near = (rng.random((h, w)) < 0.7).astype(np.uint8)
        for dark in (False, True):
            side = (blurred < mid) if dark else (blurred > mid)
            want = np.where(side & (near > 0), 255, 0)
            # Windows of larger arrays, as segmentation passes them.
            big_b = np.zeros((h + 4, w + 6), np.uint8)
            big_m = np.zeros((h + 4, w + 6), np.float32)
            big_b[2:2 + h, 3:3 + w], big_m[2:2 + h, 3:3 + w] = blurred, mean32
            got = _grey_cut(big_b[2:2 + h, 3:3 + w], big_m[2:2 + h, 3:3 + w], grey, dark, near)
            assert got.dtype == np.uint8 and np.array_equal(got, want), (seed, trial, dark)


@pytest.mark.parametrize("r", [1, 2, 3])
def test_the_boxed_opening_is_the_whole_frame_opening(r: int) -> None:
    rng = np.random.default_rng(r)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    for trial in range(300):
        h, w = (int(v) for v in rng.integers(1, 50, 2))
        mask = np.zeros((h, w), np.uint8)
        bh, bw = (int(v) for v in rng.integers(1, 20, 2))
        y, x = int(rng.integers(0, h)), int(rng.integers(0, w))  # a patch, maybe cut by an edge
        patch = rng.random(mask[y:y + bh, x:x + bw].shape) < rng.random()
        mask[y:y + bh, x:x + bw] = np.where(patch, 255, 0)
        if trial % 3 == 0:  # blobs with speckle and thin bridges
            mask = np.asarray(cv2.dilate(mask, np.ones((2, 2), np.uint8)), np.uint8)
        want = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        got = mask.copy()
        _open(got, r)
        assert np.array_equal(got, want), (r, trial)

"""Shortcuts of background segmentation give what they shortcut, exactly.

* The grey cut (segment._grey_cut) decides every pixel as comparing it with the level
  (table + object grey) / 2 in float32 does: on random windows, on steep and flat tables, at
  the ends of the grey range, and on pixels placed at the level itself.
* The opening within the material's box (segment._open) is OpenCV's opening of the whole
  frame: material anywhere, at the frame's edges too, and so is it within a window known to
  hold all the material.
* Tracing the window outside which the mask is 0 (contours.find_objects) traces the frame,
  and OpenCV's signed area of a traced ring is its Green's-theorem sum.
* The small copy's pixels read block by block (workspace.block_mean) are OpenCV's area
  reduction of the whole frame, at every rounding tie, grey and colour; other sizes are
  read from the whole copy.
* background.median is np.median, to the bit, in every type segmentation takes it of.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from graspd.vision.background import median
from graspd.vision.contours import _area_bound_px
from graspd.vision.moments import cyclic, ring_sums
from graspd.vision.segment import _grey_cut, _open
from graspd.vision.workspace import block_index, block_mean, small_copy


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
        # Told a window outside which the mask is 0 (the patch's, grown by up to 3 px).
        g = [int(v) for v in rng.integers(0, 4, 4)]
        within = (slice(max(0, y - g[0]), min(h, y + bh + g[1])),
                  slice(max(0, x - g[2]), min(w, x + bw + g[3])))
        got = mask.copy()
        _open(got, r, within)
        assert np.array_equal(got, want), (r, trial, within)


@pytest.mark.parametrize("seed", range(3))
def test_tracing_a_window_is_tracing_the_frame(seed: int) -> None:
    """find_objects traces only the window outside which the mask is 0 (with its offset):
    the same boundaries and hierarchy in the same order, blobs at the frame's edges too."""
    rng = np.random.default_rng(seed)
    for trial in range(200):
        h, w = (int(v) for v in rng.integers(1, 60, 2))
        mask = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(1, 4))):
            bh, bw = (int(v) for v in rng.integers(1, 25, 2))
            y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
            patch = rng.random(mask[y:y + bh, x:x + bw].shape) < 0.6
            mask[y:y + bh, x:x + bw] |= np.where(patch, 255, 0).astype(np.uint8)
        if trial % 2:
            mask = np.asarray(cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3))), np.uint8)
        want, want_links = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
        x, y, bw, bh = cv2.boundingRect(mask)
        g = [int(v) for v in rng.integers(0, 3, 4)]
        ys = slice(max(0, y - g[0]), min(h, y + bh + g[1]))
        xs = slice(max(0, x - g[2]), min(w, x + bw + g[3]))
        got, got_links = cv2.findContours(mask[ys, xs], cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE,
                                          offset=(xs.start, ys.start))
        assert len(got) == len(want), (seed, trial)
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True)), (seed, trial)
        assert (got_links is None) == (want_links is None)
        assert got_links is None or np.array_equal(got_links, want_links), (seed, trial)
        # The traced rings' signed area, from which refinement takes their turn: OpenCV's is
        # the Green's-theorem sum of graspd.vision.moments, exactly (degenerate rings: 0).
        for c in got:
            chain = c.reshape(-1, 2)
            starts, nxt, _ = cyclic(np.array([len(chain)], np.intp))
            green = ring_sums(chain.astype(float), nxt, starts)[0, 0]
            assert _area_bound_px(c)[0] == green, (seed, trial)


@pytest.mark.parametrize("channels", [1, 3])
def test_block_means_are_the_small_copy(channels: int) -> None:
    rng = np.random.default_rng(channels)
    shape = (480, 640) if channels == 1 else (480, 640, 3)
    # Every block sum 0..4080 (each tie of the rounding), then random and two-level frames.
    k = np.arange(120 * 160 * channels).reshape(-1, channels) % 4081
    q, r = k // 16, k % 16
    blocks = q[:, None, :] + (np.arange(16)[None, :, None] < r[:, None, :])  # (n, 16, c)
    ties = blocks.reshape(120, 160, 4, 4, channels).transpose(0, 2, 1, 3, 4).reshape(shape)
    frames = [ties.astype(np.uint8), rng.integers(0, 256, shape, dtype=np.uint8),
              rng.choice(np.array([0, 1, 254, 255], np.uint8), shape)]
    idx = np.concatenate([np.arange(0, 19200, 7), [19199]])
    at = block_index(shape, idx)
    assert at is not None
    for frame in frames:
        small = small_copy(frame)[0].reshape(19200, channels).astype(np.float32)
        got = block_mean(frame, at)
        assert got.dtype == np.float32 and np.array_equal(got, small[idx])
    for other in ((600, 800), (240, 320), (960, 1280), (100, 100)):
        assert block_index(other, idx[:5]) is None  # not a quarter each way: the whole copy


@pytest.mark.parametrize("dtype", [np.uint8, np.int64, np.float16, np.float32, np.float64])
def test_the_median_is_numpys(dtype: type[np.generic]) -> None:
    rng = np.random.default_rng(7)
    for trial in range(400):
        n = int(rng.integers(1, 700))
        if trial % 3 == 0:  # many ties
            v = rng.integers(0, 4, n).astype(dtype)
        elif dtype == np.uint8:
            v = rng.integers(0, 256, n).astype(dtype)
        else:  # odd magnitudes: the middle pair's mean rounds in the values' type
            v = (rng.random(n) * 10.0 ** float(rng.integers(-3, 4))).astype(dtype)
        if trial % 7 == 0 and dtype != np.uint8:  # signed zeros
            v = rng.choice(np.array([0.0, -0.0, 1.0], dtype), n)
        got, want = median(v), float(np.median(v))
        assert type(got) is float, (dtype, trial)
        assert np.float64(got).tobytes() == np.float64(want).tobytes(), (dtype, trial)

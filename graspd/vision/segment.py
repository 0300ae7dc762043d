"""Binarisation: which pixels are material, decided without being told the polarity.

The frame is blurred (``vision.blur_px``) and thresholded; the class that dominates the image
border is the background, so dark-on-light and light-on-dark scenes both work
(``vision.polarity`` overrides). The output is the material mask after a morphological opening
that removes speckle, plus what the contour stage refines edges on: the *unblurred* frame as a
signal in which material is high (blur would round corners off by half a pixel), and the edge
level in it, the midpoint of the two class means, where an edge's grey profile crosses half-way.

Thresholds (``vision.threshold``):

* ``otsu``: Otsu's level on the blurred frame, then the class-means midpoint.
* ``fixed``: ``vision.fixed_level`` as given.
* ``adaptive``: for uneven light. A low-order polynomial illumination surface is fitted
  robustly to the background (first to the border, then to what Otsu on the residuals calls
  background, so the objects do not pull it) and divided out (light multiplies reflectance, so
  contrast becomes the same everywhere), scaling back to the median background grey; then as
  ``otsu``. The background must cover most of the frame, as the border rule already assumes.

A frame whose class means differ by less than ``vision.min_contrast_grey`` is blank: no
material, and a note says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.config import VisionConfig
from graspd.vision.io import Grey, border_pixels


@dataclass(frozen=True)
class Binarisation:
    """Material mask, and the signal and level that contour refinement interpolates."""

    mask: Grey  # 255 = material (thresholded on the blurred frame), after the opening
    frame: Grey  # the grey frame segmented (after any flattening), *not* blurred
    level: float  # the edge level in signal units (material is above it)
    polarity: str  # "dark" or "light": the objects' shade
    contrast: float  # difference of the class means, grey levels
    notes: tuple[str, ...] = ()

    @property
    def inverted(self) -> bool:
        """Whether the signal is the frame inverted (dark objects): 255 - grey."""
        return self.polarity == "dark"

    @cached_property
    def signal(self) -> Grey:
        """Material high, *not* blurred (edges stay sharp). Contour refinement samples the
        frame itself (``inverted`` says how), so the whole image is inverted only on demand."""
        return np.asarray(cv2.bitwise_not(self.frame), np.uint8) if self.inverted else self.frame

    @property
    def blank(self) -> bool:
        return not bool(self.mask.any())


def binarise(grey: Grey, vcfg: VisionConfig) -> Binarisation:
    """Segment a grey frame into material and background (see the module docstring)."""
    notes: list[str] = []
    raw = _flatten(grey, vcfg.adaptive_degree) if vcfg.threshold == "adaptive" else grey
    blurred = (np.asarray(cv2.GaussianBlur(raw, (0, 0), vcfg.blur_px), np.uint8)
               if vcfg.blur_px > 0 else raw)
    hist, lo, step = _histogram(blurred)
    if vcfg.threshold == "fixed":
        split = float(vcfg.fixed_level)
    else:
        split = lo + step * (_otsu_bin(hist) + 0.5)
    polarity = vcfg.polarity
    if polarity == "auto":
        light_border = float(np.mean(border_pixels(blurred) > split))
        polarity = "dark" if light_border >= 0.5 else "light"
        if 0.35 < light_border < 0.65:
            notes.append(f"vision: polarity ambiguous ({100 * light_border:.0f}% of the border "
                         f"is light); assumed {polarity} objects")
    centres = lo + step * (np.arange(len(hist)) + 0.5)
    below = centres <= split
    m_lo, m_hi = _mean(hist[below], centres[below]), _mean(hist[~below], centres[~below])
    contrast = m_hi - m_lo if np.isfinite(m_lo) and np.isfinite(m_hi) else 0.0
    level = split if vcfg.threshold == "fixed" else 0.5 * (m_lo + m_hi)
    dark = polarity == "dark"
    sig_level = 255.0 - level if dark else level  # in the signal: material high
    if contrast < vcfg.min_contrast_grey:
        notes.append(f"vision: blank frame (contrast {contrast:.1f} grey levels is below "
                     f"vision.min_contrast_grey = {vcfg.min_contrast_grey:g})")
        return Binarisation(np.zeros(grey.shape, np.uint8), raw, sig_level, polarity,
                            contrast, tuple(notes))
    # Material: v > level, or v < level (for integer v: v <= ceil(level) - 1) for dark objects.
    if dark:
        mask = cv2.threshold(blurred, math.ceil(level) - 1, 255, cv2.THRESH_BINARY_INV)[1]
    else:
        mask = cv2.threshold(blurred, math.floor(level), 255, cv2.THRESH_BINARY)[1]
    if vcfg.open_px > 0:
        r = vcfg.open_px
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return Binarisation(np.asarray(mask, np.uint8), raw, float(sig_level), polarity,
                        float(contrast), tuple(notes))


def _histogram(img: NDArray[Any]) -> tuple[NDArray[np.float64], float, float]:
    """256-bin histogram with the value of its first bin's low edge and the bin width.

    Large frames are counted on every other row and column: the statistics are the same and
    counting near-constant frames (one bin hit over and over) is slow.
    """
    if img.size >= 1 << 16:
        img = img[::2, ::2]
    if img.dtype == np.uint8:
        hist = cv2.calcHist([img], [0], None, [256], [0, 256]).ravel().astype(float)
        return hist, -0.5, 1.0
    lo, hi = float(img.min()), float(img.max())
    step = max((hi - lo) / 256.0, 1e-6)
    hist = cv2.calcHist([img], [0], None, [256], [lo, lo + 256 * step]).ravel()
    return hist.astype(float), lo, step


def _otsu_bin(hist: NDArray[np.float64]) -> int:
    """Index of the last bin of the lower class that maximises the between-class variance."""
    p = hist / max(hist.sum(), 1.0)
    i = np.arange(len(p))
    w0 = np.cumsum(p)
    mu = np.cumsum(p * i)
    w1 = 1.0 - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (mu[-1] * w0 - mu) ** 2 / (w0 * w1)
    between[~np.isfinite(between)] = -1.0
    best = np.flatnonzero(between == between.max())
    return int(best[len(best) // 2])  # the middle of a plateau (an empty gap between classes)


def _mean(weights: NDArray[np.float64], values: NDArray[Any]) -> float:
    total = float(weights.sum())
    return float(np.dot(weights, values) / total) if total > 0 else float("nan")


def _flatten(grey: Grey, degree: int) -> Grey:
    """The frame with even light: divided by a robust polynomial fit of its background
    illumination and scaled back to the median background grey.

    The first fit (at most quadratic, which the four sides determine) uses only the border,
    which is background by assumption. Then, three times: Otsu on the residuals separates the
    background (the class around the border's residual) from the objects, and the full-degree
    surface is refitted to the background samples of a coarse grid.
    """
    h, w = grey.shape
    step = max(1, round(np.sqrt(h * w / 1500.0)))
    ys, xs = np.arange(step // 2, h, step), np.arange(step // 2, w, step)
    powers = [(a, b) for b in range(degree + 1) for a in range(degree + 1 - b)]

    def design(cols: NDArray[np.float64], rows: NDArray[np.float64]) -> NDArray[np.float64]:
        u, v = 2.0 * (cols + 0.5) / w - 1.0, 2.0 * (rows + 0.5) / h - 1.0
        return np.stack([u**a * v**b for a, b in powers], axis=1)

    gy, gx = np.meshgrid(ys.astype(float), xs.astype(float), indexing="ij")
    grid = design(gx.ravel(), gy.ravel())
    g = grey[np.ix_(ys, xs)].astype(float).ravel()
    by = np.concatenate([np.zeros(len(xs)), np.full(len(xs), h - 1.0), ys, ys]).astype(float)
    bx = np.concatenate([xs, xs, np.zeros(len(ys)), np.full(len(ys), w - 1.0)]).astype(float)
    b = grey[by.astype(np.intp), bx.astype(np.intp)].astype(float)
    low = np.array([a + bb <= 2 for a, bb in powers])
    coef = np.zeros(len(powers))
    coef[low] = _lstsq(design(bx, by)[:, low], b)
    border_res = b - design(bx, by) @ coef
    centre = float(np.median(border_res))
    noise = max(1.4826 * float(np.median(np.abs(border_res - centre))), 0.5)
    for _ in range(3):
        res = g - grid @ coef
        hist, lo, hstep = _histogram(res.astype(np.float32).reshape(1, -1))
        split = lo + hstep * (_otsu_bin(hist) + 0.5)
        half = max(abs(split - centre), 3.0 * noise)
        inliers = np.abs(res - centre) < half
        if inliers.sum() < 2 * len(powers):
            break
        coef = _lstsq(grid[inliers], g[inliers])
        centre = 0.0
    u = 2.0 * (np.arange(w) + 0.5) / w - 1.0
    v = 2.0 * (np.arange(h) + 0.5) / h - 1.0
    rows = np.zeros((degree + 1, w))  # background = sum over b of v**b * rows[b](u)
    for k, (a, bb) in enumerate(powers):
        rows[bb] += coef[k] * u**a
    vpow = np.stack([v**bb for bb in range(degree + 1)], axis=1)
    background = np.maximum(vpow.astype(np.float32) @ rows.astype(np.float32), 8.0)
    # Light multiplies reflectance: dividing by the fitted background makes an object's contrast
    # the same everywhere, so one level is an edge's half-way point across the whole frame.
    mean = max(float(np.median(grid @ coef)), 8.0)
    flat = cv2.divide(grey.astype(np.float32), background, scale=mean)
    return np.asarray(cv2.convertScaleAbs(flat), np.uint8)  # rounded, saturated to 0..255

def _lstsq(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Least squares through the (tiny, well-conditioned on [-1, 1]) normal equations."""
    return np.asarray(np.linalg.lstsq(a.T @ a, a.T @ b, rcond=None)[0])

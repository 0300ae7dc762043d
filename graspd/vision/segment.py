"""Segmentation: which pixels are material.

``segment_background`` (``vision.segmentation = "background"``, the default, at the end of this
module) compares the frame with a model of the table; ``binarise`` (``"grey"``) is the single
grey threshold described here, which decides without being told the polarity.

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
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache, cached_property, lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.config import VisionConfig
from graspd.vision import polysurface
from graspd.vision.background import (
    Background,
    estimate,
    exposure_gain,
    from_frame,
    load_reference,
    median,
    surface,
    with_gain,
)
from graspd.vision.colour import L8_PER_L, chroma8, delta_e8, is_grey, lab, lab8
from graspd.vision.io import Grey, border_pixels, to_grey
from graspd.vision.necks import has_neck, split
from graspd.vision.shadows import shadow_mask
from graspd.vision.workspace import (
    Workspace,
    block_index,
    block_mean,
    find_workspace,
    small_copy,
)
from graspd.vision.workspace import configured as configured_workspace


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
    powers = polysurface.powers(degree)

    def design(cols: NDArray[np.float64], rows: NDArray[np.float64]) -> NDArray[np.float64]:
        return polysurface.design(cols, rows, w, h, powers)

    gy, gx = np.meshgrid(ys.astype(float), xs.astype(float), indexing="ij")
    grid = design(gx.ravel(), gy.ravel())
    g = grey[np.ix_(ys, xs)].astype(float).ravel()
    by = np.concatenate([np.zeros(len(xs)), np.full(len(xs), h - 1.0), ys, ys]).astype(float)
    bx = np.concatenate([xs, xs, np.zeros(len(ys)), np.full(len(ys), w - 1.0)]).astype(float)
    b = grey[by.astype(np.intp), bx.astype(np.intp)].astype(float)
    low = np.array([a + bb <= 2 for a, bb in powers])
    coef = np.zeros(len(powers))
    coef[low] = polysurface.lstsq(design(bx, by)[:, low], b)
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
        coef = polysurface.lstsq(grid[inliers], g[inliers])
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

# -- segmentation against a model of the table (vision.segmentation = "background") ----------

SPECK_PX = 9  # regions smaller than this are noise, not counted as rejected blobs
CONVEX_SOLIDITY = 0.95  # a region filling this much of its convex hull has no neck to cut

@dataclass(frozen=True)
class Segmentation:
    """Material mask, and what contour refinement interpolates: a signal and, per object, the
    level half-way between the object and the table in it.

    Grey frames are refined on the frame itself (as the grey method does), each point's level
    being its table value plus or minus half its object's contrast (``table_at``), inverted for
    dark objects; colour frames on their per-pixel distance from the table (``signal``
    float32), which is linear in the edge's coverage."""

    mask: Grey  # 255 = material, after the opening
    signal: NDArray[Any]  # grey: the frame (uint8); colour: |frame - table| (float32)
    labels: NDArray[np.integer[Any]]  # detection region of every pixel (0 = table), at label_px
    levels: NDArray[np.float64]  # per detection region: half its contrast
    dark: NDArray[np.bool_]  # per detection region: darker than the table
    object_grey: NDArray[np.float64]  # per detection region: its mean grey
    table_at: Callable[[NDArray[Any]], NDArray[np.float64]]  # grey table at (col, row) pixels
    edge: Grey | None  # 255 on the workspace's inner boundary (None: the whole frame)
    polarity: str  # "dark", "light" or "mixed": the objects' shade against the table
    notes: tuple[str, ...] = ()
    small_blobs: int = 0  # regions too small to be objects, dropped before tracing
    label_px: int = 1  # frame pixels per pixel of ``labels``
    box: tuple[slice, slice] | None = None  # the mask is 0 outside it (None: not known)

    @property
    def blank(self) -> bool:
        return not bool(self.mask[self.box or ...].any())

    @property
    def level(self) -> float:
        """The median object level (for reports)."""
        used = sorted(v for v in self.levels[1:].tolist() if math.isfinite(v))
        n = len(used)  # np.median of a few values, without its overhead (the same number)
        return 0.0 if not n else used[n // 2] if n % 2 else (used[n // 2 - 1] + used[n // 2]) / 2

    def region_at(self, chain: NDArray[Any]) -> NDArray[np.intp]:
        """The detection region of each (column, row) pixel; a full-size edge pixel may lie
        just outside its half-size region, so a miss takes its largest neighbouring label."""
        c = chain // self.label_px
        h, w = self.labels.shape
        found = np.asarray(self.labels[c[:, 1], c[:, 0]], np.intp)
        miss = found == 0
        if miss.any():  # all nine neighbours (clamped at the border) in one look-up
            yy = np.clip(c[miss, 1][None, :] + _AROUND[:, :1], 0, h - 1)
            xx = np.clip(c[miss, 0][None, :] + _AROUND[:, 1:], 0, w - 1)
            found[miss] = self.labels[yy, xx].max(axis=0)
        return found

    def refinement(self, chain: NDArray[Any], region: int
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Per point of ``chain`` (one object's rings): the level in the signal and whether the
        signal is read inverted (255 - v)."""
        lvl = float(self.levels[region])
        if self.signal.dtype != np.uint8:
            return np.full(len(chain), lvl), np.zeros(len(chain), bool)
        mid = 0.5 * (self.table_at(chain) + self.object_grey[region])
        if self.dark[region]:
            return 255.0 - mid, np.ones(len(chain), bool)
        return mid, np.zeros(len(chain), bool)


_AROUND = np.array([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], np.intp)  # (9, 2)


def segment_background(image: NDArray[Any], vcfg: VisionConfig, cal: Calibration
                       ) -> Segmentation:
    """Material = pixels of the workspace far from the table model in CIELAB (see
    graspd.vision.background, .workspace and .shadows); each detected region is then cut at
    half its own contrast, so light, dark and coloured objects all get their true edge.

    Detection runs on the frame area-averaged to half size (which is also its blur); only the
    cut of each region, inside its bounding box, and the signal edges are refined on are at
    full size.
    """
    notes: list[str] = []
    ref, frame = _reference(vcfg, frame_of(image), notes)
    h, w = frame.shape[:2]
    poly = configured_workspace(vcfg, cal)
    key = (frame.shape, vcfg.workspace, vcfg.background_degree,
           None if poly is None else poly.tobytes())
    # The small copy only when the kept estimate is not (its check reads a few pixels).
    copy = cache(lambda: small_copy(frame))
    table = None if ref is not None else _TABLES.get(key, frame, lambda: copy()[0])
    if table is None:
        small, factor = copy()
        if poly is not None:
            ws = Workspace(poly, None, "configured")
        elif vcfg.workspace == "off":
            ws = Workspace(None, None, "frame")
        else:
            ws = find_workspace(small, factor)
        ws_mask = ws.mask(w, h)
        table_small = ws.table_small
        if table_small is None and ws_mask is not None:
            table_small = np.asarray(cv2.resize(ws_mask, small.shape[1::-1],
                                                interpolation=cv2.INTER_NEAREST), np.uint8)
        grid = None if ref is not None else estimate(small, table_small, vcfg.background_degree)
        if grid is not None:
            table = _TABLES.put(key, small, ws_mask, table_small, grid)
    else:
        ws_mask, table_small, grid = table.ws_mask, table.table_small, table.grid
    half_px = 2 if min(w, h) >= 64 else 1
    w2, h2 = -(-w // half_px), -(-h // half_px)
    half = (frame if half_px == 1 else
            np.asarray(cv2.resize(frame, (w2, h2), interpolation=cv2.INTER_AREA), np.uint8))
    ws_half, edge = (table.masks(w2, h2) if table is not None
                     else _workspace_masks(ws_mask, w2, h2))
    full_mean: Callable[[tuple[slice, slice]], NDArray[np.float32]]
    if ref is not None:
        model = ref.reduced(w2, h2)
        gain = exposure_gain(half, model, ws_half)
        model = with_gain(model, gain)

        def ref_mean(win: tuple[slice, slice]) -> NDArray[np.float32]:
            assert ref is not None
            return np.asarray(ref.mean[win] * np.float32(gain), np.float32)

        full_mean = ref_mean
    else:
        assert table is not None and grid is not None
        model, full_mean = table.model(w2, h2, w, h)
    if half_px == 1 and vcfg.blur_px > 0:
        half = np.asarray(cv2.GaussianBlur(half, (0, 0), vcfg.blur_px), np.uint8)
    # Delta E on 8-bit Lab (grey: 8-bit L* by table look-up, in units of L* / 2.55).
    half8 = lab8(half)
    de: NDArray[Any] = delta_e8(half8, model.lab8)
    unit = L8_PER_L if half.ndim == 2 else 1.0
    if model.spread_de is not None:
        limit = np.maximum(np.float32(vcfg.min_delta_e),
                           np.float32(vcfg.noise_factor * 0.6745) * model.spread_de)
        material = np.asarray(de > limit * np.float32(unit), np.uint8) * np.uint8(255)
        least = float(limit.min())
    else:
        assert table is not None  # the model is the frame estimate
        least = max(vcfg.min_delta_e,
                    vcfg.noise_factor * _median_table_de(de, table) / unit)
        # The level as float32 (what a float32 delta E is compared with); on a uint8 one
        # (grey) OpenCV takes its floor, which decides whole numbers alike.
        level = float(np.float32(least * unit))
        material = np.asarray(cv2.threshold(de, level, 255, cv2.THRESH_BINARY)[1], np.uint8)
    if ws_half is not None:
        material = np.asarray(cv2.bitwise_and(material, ws_half), np.uint8)
    shadows = (_shadows(half, half8, model, material, vcfg, half_px) if material.any()
               else None)
    if shadows is not None:
        material = np.asarray(cv2.bitwise_and(material, cv2.bitwise_not(shadows)), np.uint8)
        shaded, (sy, sx) = _shaded(model.mean, half, shadows, material)
        changed: NDArray[Any] = np.asarray(shaded[sy, sx] != model.mean[sy, sx])
        if changed.ndim == 3:
            changed = np.asarray(changed.any(axis=2))
        # The shaded model at full size, only over the window the shadows changed (when
        # the half size is exact; else over the whole frame).
        if (w2 * half_px, h2 * half_px) != (w, h):
            sy, sx = slice(0, h2), slice(0, w2)
            changed = np.asarray(shaded != model.mean)
            changed = np.asarray(changed.any(axis=2)) if changed.ndim == 3 else changed
            shaded_full = surface(shaded, w, h)
            near_full = cv2.resize(changed.astype(np.uint8), (w, h),
                                   interpolation=cv2.INTER_NEAREST) > 0
        else:
            fy = slice(sy.start * half_px, sy.stop * half_px)
            fx = slice(sx.start * half_px, sx.stop * half_px)
            shaded_full = np.zeros((h, w, *shaded.shape[2:]), np.float32)
            shaded_full[fy, fx] = _upsampled(shaded, sy, sx, half_px)
            near_full = np.zeros((h, w), bool)
            near_full[fy, fx] = np.repeat(np.repeat(changed, half_px, 0), half_px, 1)
        model = Background(shaded, model.spread_de, model.source)
        unshaded = full_mean

        def shaded_mean(win: tuple[slice, slice]) -> NDArray[np.float32]:
            m = np.array(unshaded(win))
            sel = near_full[win]
            m[sel] = shaded_full[win][sel]
            return m

        full_mean = shaded_mean
    outlines, links = cv2.findContours(material, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    tops = np.flatnonzero(links[0][:, 3] < 0) if links is not None else np.zeros(0, np.intp)
    labels_half: NDArray[np.integer[Any]]
    if len(tops) <= 1:  # one region (an outer boundary each) or none: labelled by the mask
        n, labels_half = len(tops) + 1, (material > 0).view(np.uint8)
    else:
        n, labels_cv = cv2.connectedComponents(material, connectivity=8)
        labels_half = np.asarray(labels_cv, np.int32)
    interior = cv2.erode(material, np.ones((3, 3), np.uint8))
    levels = np.full(n, np.inf)
    dark_region = np.zeros(n, bool)
    object_grey = np.zeros(n)
    mask = np.zeros((h, w), np.uint8)
    colour = frame.ndim == 3
    signal = np.zeros((h, w), np.float32) if colour else frame
    min_px = 0.25 * vcfg.min_object_area_mm2 / max(cal.mm_per_px * half_px, 1e-9) ** 2
    small_blobs = 0
    darker = total = 0.0
    pad = int(np.ceil(3 * vcfg.blur_px)) + 2
    by0, bx0, by1, bx1 = h, w, 0, 0  # the union of the windows cut into the mask
    for i in tops:
        outline = outlines[int(i)]
        x, y, bw, bh = cv2.boundingRect(outline)
        if bw * bh < min_px:
            small_blobs += bw * bh * half_px**2 >= SPECK_PX
            continue
        px, py = outline[0, 0]
        k = int(labels_half[py, px])
        # Its contrast: the mean signal of its interior on the half-size frame.
        win2 = (slice(y, y + bh), slice(x, x + bw))
        mine2 = labels_half[win2] == k
        inside = mine2 & (interior[win2] > 0)
        if not inside.any():
            inside = mine2
        # On the region's own pixels only (a thin ring has a large bounding box).
        in_px, in_mean = half[win2][inside], model.mean[win2][inside]
        levels[k] = 0.5 * float(_distance(in_px[None], in_mean[None]).mean())
        colour_k = in_px.reshape(-1, 3 if colour else 1).mean(axis=0)
        object_grey[k] = float(_grey(colour_k.reshape(1, 1, -1).astype(np.float32)).ravel()[0]
                               if colour else colour_k[0])
        shade = (_grey(half[win2][mine2][None]).astype(np.float32)
                 - _grey(model.mean[win2][mine2][None]))
        n_dark, n_all = int(np.count_nonzero(shade < 0)), int(np.count_nonzero(mine2))
        darker += n_dark
        total += n_all
        dark_region[k] = 2 * n_dark >= n_all
        # The cut at full size, on the blurred frame, within one half-size pixel of the region.
        y0, x0 = y * half_px, x * half_px
        y1, x1 = min(h, (y + bh) * half_px), min(w, (x + bw) * half_px)
        win = (slice(y0, y1), slice(x0, x1))
        near2 = cv2.dilate(mine2.astype(np.uint8), np.ones((3, 3), np.uint8))
        near = np.asarray(cv2.resize(near2, (bw * half_px, bh * half_px),
                                     interpolation=cv2.INTER_NEAREST)[:y1 - y0, :x1 - x0],
                          np.uint8)
        py0, px0 = max(0, y0 - pad), max(0, x0 - pad)
        crop = frame[py0:min(h, y1 + pad), px0:min(w, x1 + pad)]
        blurred = (cv2.GaussianBlur(crop, (0, 0), vcfg.blur_px) if vcfg.blur_px > 0 else crop)
        blurred = blurred[y0 - py0:y1 - py0, x0 - px0:x1 - px0]
        mean_win = full_mean(win)
        # Material: nearer the object's own colour than the table's at that pixel (for a
        # uniform table, beyond half the object's contrast; on a patterned one, per pixel).
        # A sparse region (a thin ring along the workspace's edge has the whole workspace
        # for its box) is cut on its nearby pixels only; the signal is then kept where the
        # edge refinement can sample it (SIGNAL_REACH_PX of those pixels).
        sparse = colour and 4 * int(np.count_nonzero(near)) < near.size
        if sparse:
            reach = cv2.dilate(near, np.ones((2 * SIGNAL_REACH_PX + 1,) * 2, np.uint8)) > 0
            ny, nx = np.nonzero(near)
            b_px = np.asarray(blurred, np.uint8)[ny, nx][None]
            m_px = mean_win[ny, nx][None]
            obj_px = np.broadcast_to(colour_k.astype(np.float32), b_px.shape)
            above = np.zeros(near.shape, np.uint8)
            above[ny, nx] = np.where(_distance(b_px, m_px)[0] > _distance(b_px, obj_px)[0],
                                     np.uint8(255), np.uint8(0))
        elif colour:
            b = np.asarray(blurred, np.uint8)
            obj = np.broadcast_to(colour_k.astype(np.float32), b.shape)
            above = ((_distance(b, mean_win) > _distance(b, obj)).view(np.uint8)
                     * np.uint8(255))
        if colour:
            cut = np.asarray(cv2.bitwise_and(above, near * np.uint8(255)), np.uint8)
        else:
            cut = _grey_cut(np.asarray(blurred, np.uint8), mean_win,
                            np.float32(object_grey[k]), bool(dark_region[k]), near)
        if (vcfg.neck_ratio > 0 and cv2.contourArea(outline)
                < CONVEX_SOLIDITY * cv2.contourArea(cv2.convexHull(outline))
                and has_neck(np.ascontiguousarray(mine2).view(np.uint8) * 255,
                             vcfg.neck_ratio)):
            cut, joined = split(cut, np.asarray(blurred, np.uint8), 2.0 * levels[k],
                                vcfg.neck_ratio)
            for radius in joined:
                notes.append(f"vision: the object around ({x0 + (x1 - x0) / 2:.0f}, "
                             f"{y0 + (y1 - y0) / 2:.0f}) px may be two touching objects (a "
                             f"neck {2 * radius * cal.mm_per_px:.1f} mm wide without a seam); "
                             "not split")
        mine = mask[win]
        cv2.bitwise_or(mine, cut, dst=mine)
        by0, bx0, by1, bx1 = min(by0, y0), min(bx0, x0), max(by1, y1), max(bx1, x1)
        if sparse:
            ry, rx = np.nonzero(reach)
            sig = signal[win]
            sig[ry, rx] = np.maximum(sig[ry, rx], _distance(frame[win][ry, rx][None],
                                                            mean_win[ry, rx][None])[0])
        elif colour:
            signal[win] = cv2.max(signal[win], _distance(frame[win], mean_win))
    box = (slice(by0, max(by0, by1)), slice(bx0, max(bx0, bx1)))
    if vcfg.open_px > 0:
        _open(mask, vcfg.open_px, box)
    if not mask[box].any():
        notes.append(f"vision: blank frame (nothing differs from the table by more than "
                     f"{least:.1f} delta E)")
    share = darker / total if total else 1.0
    polarity = "dark" if share >= 0.9 else "light" if share <= 0.1 else "mixed"

    def table_at(chain: NDArray[Any]) -> NDArray[np.float64]:
        x, y = chain[:, 0], chain[:, 1]
        win = (slice(int(y.min()), int(y.max()) + 1), slice(int(x.min()), int(x.max()) + 1))
        m = full_mean(win)
        if m.ndim == 3:
            m = _grey(m)
        return np.asarray(m[y - win[0].start, x - win[1].start], np.float64)

    return Segmentation(np.asarray(mask, np.uint8), signal, labels_half, levels,
                        dark_region, object_grey, table_at, edge, polarity, tuple(notes),
                        small_blobs, half_px, box)


def _open(mask: Grey, r: int, within: tuple[slice, slice] | None = None) -> None:
    """Open ``mask`` in place with the disc of radius ``r`` (speckle goes), within the
    bounding box of its material grown by 2 r: the same as opening the whole frame (nothing
    outside the box, and the box's empty margin makes its edge act as the frame's).
    ``within``: a window outside which ``mask`` is 0, where the box is looked for."""
    x, y, bw, bh = cv2.boundingRect(mask if within is None else mask[within])
    if bw == 0:
        return
    if within is not None:
        x, y = x + within[1].start, y + within[0].start
    h, w = mask.shape
    m = 2 * r
    box = mask[max(0, y - m):min(h, y + bh + m), max(0, x - m):min(w, x + bw + m)]
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    cv2.morphologyEx(box, cv2.MORPH_OPEN, kernel, dst=box)


def _grey_cut(blurred: Grey, mean: NDArray[np.float32], grey: np.float32, dark: bool,
              near: Grey) -> Grey:
    """255 where a pixel of ``blurred`` that is ``near`` (nonzero) the region lies on the
    object's side of the level half-way between the table (``mean``) and the object's grey:
    exactly what comparing every pixel with (mean + grey) / 2 in float32 gives. The level
    spans only a few grey levels over a window, so a pixel outside that span is decided by
    one uint8 threshold, and only the few inside it (edges) are compared one by one."""
    lo, hi = cv2.minMaxLoc(mean)[:2]
    mid_lo = float((np.float32(lo) + grey) * np.float32(0.5))
    mid_hi = float((np.float32(hi) + grey) * np.float32(0.5))
    if dark:  # v < level: surely where v < mid_lo, undecided from ceil(mid_lo) to mid_hi
        first, last = math.ceil(mid_lo), math.ceil(mid_hi) - 1
        sure = cv2.threshold(blurred, first - 1, 255, cv2.THRESH_BINARY_INV)[1]
    else:  # v > level: surely where v > mid_hi, undecided from mid_lo to floor(mid_hi)
        first, last = math.floor(mid_lo) + 1, math.floor(mid_hi)
        sure = cv2.threshold(blurred, last, 255, cv2.THRESH_BINARY)[1]
    cut = np.asarray(cv2.bitwise_and(sure, sure, mask=near), np.uint8)
    if first <= last:
        ys, xs = np.nonzero(cv2.inRange(blurred, first, last))
        on = near[ys, xs] > 0
        ys, xs = ys[on], xs[on]
        v, mid = blurred[ys, xs], (mean[ys, xs] + grey) * np.float32(0.5)
        cut[ys, xs] = np.where(v < mid if dark else v > mid, np.uint8(255), np.uint8(0))
    return cut


def _workspace_masks(ws_mask: Grey | None, w2: int, h2: int) -> tuple[Grey | None, Grey | None]:
    """The workspace at the detection size, and 255 on its inner boundary at full size (both
    None for the whole frame)."""
    if ws_mask is None:
        return None, None
    half = np.asarray(cv2.resize(ws_mask, (w2, h2), interpolation=cv2.INTER_NEAREST), np.uint8)
    edge = np.asarray(cv2.bitwise_and(ws_mask, cv2.bitwise_not(
        cv2.erode(ws_mask, np.ones((3, 3), np.uint8)))), np.uint8)
    return half, edge


@dataclass
class _Table:
    """A frame estimate of the table, kept for the next frames of the same camera."""

    ws_mask: Grey | None
    table_small: Grey | None
    grid: NDArray[np.float32]  # the surface on the small copy's grid
    check: tuple[NDArray[np.intp], NDArray[np.float32], float]  # samples, values, median
    rest: tuple[NDArray[np.intp], NDArray[np.float32]]  # the other pixels and their values
    sized: dict[tuple[int, int, int, int], tuple[Background, NDArray[np.float32] | None]]
    reused: bool = False  # a later frame kept this estimate
    sized_masks: dict[tuple[int, int], tuple[Grey | None, Grey | None]] = field(
        default_factory=dict)
    # workspace.block_index of the check and rest samples (None: the frame is reduced whole),
    # made when a frame first asks whether the estimate still fits
    blocks: tuple[NDArray[np.intp] | None, NDArray[np.intp] | None] | None = None
    sized_pixels: dict[tuple[int, int], NDArray[np.bool_] | None] = field(default_factory=dict)

    def pixels_at(self, width: int, height: int) -> NDArray[np.bool_] | None:
        """The table pixels of the small copy at another size (nearest), made once per size;
        None when there are fewer than 16 (or no table mask): then every pixel counts."""
        if (width, height) not in self.sized_pixels:
            t = None
            if self.table_small is not None:
                t = cv2.resize(self.table_small, (width, height),
                               interpolation=cv2.INTER_NEAREST) > 0
                t = t if t.sum() >= 16 else None
            self.sized_pixels[(width, height)] = t
        return self.sized_pixels[(width, height)]

    def masks(self, w2: int, h2: int) -> tuple[Grey | None, Grey | None]:
        """:func:`_workspace_masks` of the kept workspace, made once per size."""
        if (w2, h2) not in self.sized_masks:
            self.sized_masks[(w2, h2)] = _workspace_masks(self.ws_mask, w2, h2)
        return self.sized_masks[(w2, h2)]

    def model(self, w2: int, h2: int, w: int, h: int
              ) -> tuple[Background, Callable[[tuple[slice, slice]], NDArray[np.float32]]]:
        """The half-size model, made once, and the full-size surface in a window. An estimate
        that later frames reused (a fixed camera) interpolates the whole surface once and
        hands out views of it, so those frames allocate and interpolate nothing; a fresh one
        interpolates each window alone when the frame is a whole multiple of the grid (the
        usual case: a refitted table may not be seen again), else the whole frame once."""
        key = (w2, h2, w, h)
        if key not in self.sized:
            self.sized[key] = (from_frame(self.grid, w2, h2), None)
        model, full = self.sized[key]
        gh, gw = self.grid.shape[:2]
        f = w // gw
        if full is None and not self.reused and f >= 1 and (gw * f, gh * f) == (w, h):
            grid = self.grid

            def window(win: tuple[slice, slice]) -> NDArray[np.float32]:
                ys, xs = win
                gy, gx = slice(ys.start // f, -(-ys.stop // f)), slice(xs.start // f,
                                                                      -(-xs.stop // f))
                up = _upsampled(grid, gy, gx, f)
                oy, ox = ys.start - gy.start * f, xs.start - gx.start * f
                return up[oy:oy + ys.stop - ys.start, ox:ox + xs.stop - xs.start]

            return model, window
        if full is None:
            full = surface(self.grid, w, h)
            self.sized[key] = (model, full)
        whole = full
        return model, lambda win: whole[win]


class _TableCache:
    """The last frame estimate of the table (workspace, table pixels, surface): a fixed camera
    sees the same table frame after frame, so they are refitted only when a new frame differs:
    when its table pixels no longer agree with the surface (their median difference grows by
    more than ``TABLE_DRIFT_GREY``; objects, a minority of them, do not move a median) or the
    rest of the small copy (objects, surroundings) changed (median beyond the same)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._entry: tuple[Any, _Table] | None = None
        self.hits = 0  # frames that reused the kept estimate

    @staticmethod
    def _samples(small: NDArray[Any], idx: NDArray[np.intp]) -> NDArray[np.float32]:
        return np.asarray(small.reshape(small.shape[0] * small.shape[1], -1)[idx], np.float32)

    def get(self, key: Any, frame: NDArray[Any], small: Callable[[], NDArray[Any]]
            ) -> _Table | None:
        """The kept estimate if ``frame`` (whose small copy ``small`` makes) still fits it."""
        with self._lock:
            entry = self._entry
        if entry is None or entry[0] != key:
            return None
        table = entry[1]

        def samples(idx: NDArray[np.intp], blocks: NDArray[np.intp] | None
                    ) -> NDArray[np.float32]:
            return (self._samples(small(), idx) if blocks is None
                    else block_mean(frame, blocks))

        idx, values, base = table.check
        ridx, rvalues = table.rest
        if table.blocks is None:
            table.blocks = (block_index(frame.shape, idx), block_index(frame.shape, ridx))
        diff = np.abs(samples(idx, table.blocks[0]) - values).max(axis=1)
        if median(diff) > base + TABLE_DRIFT_GREY:
            return None
        if len(ridx):
            moved = np.abs(samples(ridx, table.blocks[1]) - rvalues).max(axis=1)
            if median(moved) > TABLE_DRIFT_GREY:
                return None
        self.hits += 1
        table.reused = True
        return table

    def put(self, key: Any, small: NDArray[Any], ws_mask: Grey | None,
            table_small: Grey | None, grid: NDArray[np.float32]) -> _Table:
        """Keep the estimate made on a frame whose small copy is ``small``."""
        flat = (np.flatnonzero(table_small.ravel()) if table_small is not None
                else np.arange(small.shape[0] * small.shape[1]))
        idx = flat[::max(1, len(flat) // TABLE_CHECK_SAMPLES)]
        values = self._samples(grid, idx)
        base = median(np.abs(self._samples(small, idx) - values).max(axis=1))
        other = (np.flatnonzero(table_small.ravel() == 0) if table_small is not None
                 else np.zeros(0, np.intp))
        ridx = other[::max(1, len(other) // TABLE_CHECK_SAMPLES)]
        table = _Table(ws_mask, table_small, grid, (idx, values, base),
                       (ridx, self._samples(small, ridx)), {})
        with self._lock:
            self._entry = (key, table)
        return table


SIGNAL_REACH_PX = 5  # > how far edge refinement samples from a cut pixel (contours.SEARCH_PX + 1)
TABLE_DRIFT_GREY = 2.0  # the table estimate is refitted when its fit worsens by this much
TABLE_CHECK_SAMPLES = 600  # table pixels of the small copy compared with the kept estimate
_TABLES = _TableCache()


def _grey(a: NDArray[Any]) -> NDArray[Any]:
    """The grey of a grey or BGR frame or model (luma weights, as OpenCV converts)."""
    if a.ndim == 2:
        return a
    return np.asarray(cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_BGR2GRAY))


def _shadows(frame: NDArray[np.uint8], frame8: NDArray[np.uint8], model: Background,
             material: Grey, vcfg: VisionConfig, px_size: int) -> Grey | None:
    """Shadow pixels of ``material`` (graspd.vision.shadows), looked for only where a
    candidate body thicker than an edge rim shows (light ratio bounds by 8-bit L* look-up
    tables); ``frame8``: :func:`lab8` of ``frame``; ``px_size``: full-frame pixels per pixel
    of ``frame``. The bodies are looked for on every other pixel first: most frames have
    none, and then that is all it costs."""
    sub = (slice(None, None, 2), slice(None, None, 2))
    table8 = model.lab8
    if _candidate_core(frame8[sub], table8[sub], _light_bounds(model, vcfg, 2),
                       material[sub], vcfg, 3) is None:
        return None
    # Thick bodies only (5 px here, 10 at full size): thin features of sharp objects (rims,
    # spikes) blend to shadow-like greys at half size.
    core = _candidate_core(frame8, table8, _light_bounds(model, vcfg, 1), material, vcfg, 5)
    if core is None:
        return None
    x, y, bw, bh = cv2.boundingRect(core)  # core is not empty (_candidate_core)
    h, w = material.shape
    pad = 8
    win = (slice(max(0, y - pad), min(h, y + bh - 1 + pad)),
           slice(max(0, x - pad), min(w, x + bw - 1 + pad)))
    found = shadow_mask(lab(frame[win]), lab(model.mean[win]), material[win], vcfg, px_size)
    if found is None:
        return None
    out = np.zeros_like(material)
    out[win] = found
    return out


def _light_bounds(model: Background, vcfg: VisionConfig, step: int) -> tuple[Grey, Grey]:
    """Per pixel of the model's 8-bit L* (every ``step``-th row and column), the least and
    most 8-bit L* of a shadow on it (:func:`_ratio_tables`); made once per model (a kept
    table is one model frame after frame)."""
    cache = model.__dict__.setdefault("_light_bounds", {})
    key = (vcfg.shadow_min_ratio, step)
    if key not in cache:
        b8 = model.lab8[::step, ::step]
        l8b = np.ascontiguousarray(b8 if b8.ndim == 2 else b8[:, :, 0])
        lo, hi = _ratio_tables(vcfg.shadow_min_ratio)
        cache[key] = (np.asarray(cv2.LUT(l8b, lo), np.uint8),
                      np.asarray(cv2.LUT(l8b, hi), np.uint8))
    bounds: tuple[Grey, Grey] = cache[key]
    return bounds


def _candidate_core(f8: NDArray[np.uint8], b8: NDArray[np.uint8], bounds: tuple[Grey, Grey],
                    material: NDArray[Any], vcfg: VisionConfig, size_px: int) -> Grey | None:
    """Material whose light ratio to the table could be a shadow's, eroded by ``size_px``;
    ``f8``, ``b8``: the 8-bit Lab (:func:`lab8`) of the frame and of the table; ``bounds``:
    :func:`_light_bounds` of the table at their size."""
    l8f = f8 if f8.ndim == 2 else np.ascontiguousarray(f8[:, :, 0])
    lo, hi = bounds
    cand = cv2.bitwise_and(cv2.compare(l8f, lo, cv2.CMP_GE), cv2.compare(l8f, hi, cv2.CMP_LE))
    cand = cv2.bitwise_and(cand, np.ascontiguousarray(material))
    if f8.ndim == 3:  # and the table's chromaticity, on the candidates only
        ys, xs = np.nonzero(cand)
        if ys.size:
            dc = chroma8(f8[ys, xs][None]) - chroma8(b8[ys, xs][None])
            far = (dc[0, :, 0] ** 2 + dc[0, :, 1] ** 2) > np.float32(vcfg.shadow_chroma_tol**2)
            cand[ys[far], xs[far]] = 0
    core = cv2.erode(cand, np.ones((size_px, size_px), np.uint8))
    return np.asarray(core, np.uint8) if core.any() else None


@lru_cache(maxsize=8)
def _ratio_tables(min_ratio: float) -> tuple[Grey, Grey]:
    """Per 8-bit table L*, the least and most 8-bit L* of a shadow (or light patch) on it:
    (L* + 16) scales by the cube root of the light ratio (graspd.vision.colour)."""
    k = max(min_ratio, 1e-6) ** (1.0 / 3.0)
    lb = np.arange(256) / L8_PER_L
    lo = np.clip(np.floor(((lb + 16.0) * k - 16.0) * L8_PER_L), 0, 255)
    hi = np.clip(np.ceil(((lb + 16.0) / k - 16.0) * L8_PER_L), 0, 255)
    return lo.astype(np.uint8), hi.astype(np.uint8)


def frame_of(image: NDArray[Any]) -> NDArray[np.uint8]:
    """The frame to segment: grey uint8 (H, W), or BGR uint8 (H, W, 3) when it has colour."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8 and not is_grey(a):
        return a
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    return to_grey(a)


def _reference(vcfg: VisionConfig, frame: NDArray[np.uint8], notes: list[str]
               ) -> tuple[Background | None, NDArray[np.uint8]]:
    """The empty-table model and the frame to compare with it (a colour frame is compared in
    grey with a grey model, a grey frame with the grey of a colour model), or None (with a
    note) when there is no model or it does not fit the frame's size."""
    if not vcfg.background_model:
        return None, frame
    model = load_reference(vcfg.background_model)
    m = model.mean
    if m.shape[:2] != frame.shape[:2]:
        notes.append(f"vision: background model {vcfg.background_model} is "
                     f"{m.shape[1]}x{m.shape[0]}, the frame {frame.shape[1]}x{frame.shape[0]}; "
                     "estimated the table from the frame")
        return None, frame
    if frame.ndim == 3 and m.ndim == 2:
        return model, to_grey(frame)
    if frame.ndim == 2 and m.ndim == 3:
        return model.grey(), frame
    return model, frame


def _median_table_de(de: NDArray[Any], table: _Table) -> float:
    """Median delta E of the table pixels (every few pixels): the frame's noise and texture."""
    sub = de[::4, ::4]
    t = table.pixels_at(sub.shape[1], sub.shape[0])
    return median(sub.ravel() if t is None else sub[t])


def _distance(frame: NDArray[np.uint8], mean: NDArray[np.float32]) -> NDArray[np.float32]:
    """|frame - mean| per pixel, the norm over colour channels (linear in edge coverage)."""
    d = cv2.subtract(frame, mean, dtype=cv2.CV_32F)
    if frame.ndim == 2:
        return np.asarray(np.abs(d), np.float32)
    return np.asarray(cv2.sqrt(cv2.transform(cv2.multiply(d, d), _ONES3)), np.float32)


_ONES3 = np.ones((1, 3), np.float32)


def _shaded(mean: NDArray[np.float32], blurred: NDArray[np.uint8], shadows: Grey,
            material: Grey) -> tuple[NDArray[np.float32], tuple[slice, slice]]:
    """The table model with the shadows' own (blurred) values in them, carried a few pixels
    into neighbouring objects by normalised convolution, so an object's edge against its
    shadow is measured against the shadow; and the window outside which it is unchanged.
    The work is done in the shadows' bounding box grown by the reach of the dilation and
    the blur (``SHADE_PAD_PX``), where every changed pixel lies."""
    x, y, bw, bh = cv2.boundingRect(shadows)
    h, w = shadows.shape
    win = (slice(max(0, y - SHADE_PAD_PX), min(h, y + bh + SHADE_PAD_PX)),
           slice(max(0, x - SHADE_PAD_PX), min(w, x + bw + SHADE_PAD_PX)))
    out = mean.copy()
    eff = out[win]
    sh = shadows[win] > 0
    eff[sh] = blurred[win][sh]
    weight = (material[win] == 0).astype(np.float32)
    wgt = weight if eff.ndim == 2 else weight[:, :, None]
    num = cv2.GaussianBlur(eff * wgt, (0, 0), 4.0)
    den = cv2.GaussianBlur(weight, (0, 0), 4.0)
    near = ((material[win] > 0) & (cv2.dilate(shadows[win], np.ones((15, 15), np.uint8)) > 0)
            & (den > 0.05))
    d = den if eff.ndim == 2 else den[:, :, None]
    filled = num / np.maximum(d, np.float32(1e-6))
    eff[near] = filled[near]
    return np.asarray(out, np.float32), win


SHADE_PAD_PX = 7 + 4 * 4 + 2  # the 15 px dilation's reach, the blur's 4 sigma, a margin


def _upsampled(grid: NDArray[np.float32], sy: slice, sx: slice, factor: int
               ) -> NDArray[np.float32]:
    """``surface`` of ``grid`` (the whole frame's, ``factor`` times larger) cut to the window
    ``(sy, sx)`` of the grid: the same values as cutting the full-size surface, for the work
    of the window. An integer factor keeps the pixel grids aligned, and one grid pixel of
    context each side keeps the bilinear weights at the window's edges."""
    if factor == 1:
        return np.asarray(grid[sy, sx])
    gh, gw = grid.shape[:2]
    cy0, cy1 = max(0, sy.start - 1), min(gh, sy.stop + 1)
    cx0, cx1 = max(0, sx.start - 1), min(gw, sx.stop + 1)
    crop = np.ascontiguousarray(grid[cy0:cy1, cx0:cx1])
    big = cv2.resize(crop, ((cx1 - cx0) * factor, (cy1 - cy0) * factor),
                     interpolation=cv2.INTER_LINEAR)
    oy, ox = (sy.start - cy0) * factor, (sx.start - cx0) * factor
    return np.asarray(big[oy:oy + (sy.stop - sy.start) * factor,
                          ox:ox + (sx.stop - sx.start) * factor], np.float32)

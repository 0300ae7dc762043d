"""The workspace: the table or working surface in the frame, where objects are looked for.

On a small copy of the frame (longest side ``SMALL_PX``, area-averaged, so texture and noise
average out) the frame is cut into smooth regions by flood fills from a grid of seeds, each
step comparing a pixel with its neighbour (a slow illumination gradient is followed, an object's
edge is not). The table is the region that objects lie on: its own area plus the holes in it
that are smaller than half of it (objects; a panel in a frame is not a hole of the frame, since
it is most of what the frame surrounds). The workspace is the convex hull of that region, so
objects on its edge and shadows inside it stay inside (the whole frame when the region reaches
all four sides: the table fills the view). The region's pixels are also the samples
from which the background is estimated. A configured polygon (``vision.workspace_px`` or
``vision.workspace_mm``) replaces the detection.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.config import VisionConfig

SMALL_PX = 160  # longest side of the copy the workspace is found on
SEEDS = (12, 9)  # flood-fill seed grid, across and down
MAX_HOLE_FRACTION = 0.5  # a hole larger than this fraction of the region is not an object

U8 = NDArray[np.uint8]


@dataclass(frozen=True)
class Workspace:
    """Where objects are looked for, and which pixels of the small copy are table."""

    polygon_px: NDArray[np.float64] | None  # (N, 2) full-frame pixels; None = the whole frame
    table_small: U8 | None  # 255 = table pixel of the small copy (background samples)
    source: str  # "detected", "configured" or "frame"

    def mask(self, width: int, height: int) -> U8 | None:
        """255 inside the workspace at full size, None when it is the whole frame."""
        if self.polygon_px is None:
            return None
        m = np.zeros((height, width), np.uint8)
        pts = np.round((self.polygon_px - 0.5) * 16).astype(np.int32)  # centres, 4 fraction bits
        cv2.fillPoly(m, [pts], 255, cv2.LINE_8, 4)
        if m.all():
            return None
        return m


def small_copy(frame: NDArray[Any]) -> tuple[NDArray[Any], float]:
    """The frame area-averaged to at most ``SMALL_PX`` on its longest side, and the factor
    (full-frame pixels per small pixel)."""
    h, w = frame.shape[:2]
    sw, sh = _small_size(w, h)
    if (sw, sh) == (w, h):
        return frame, 1.0
    return cv2.resize(frame, (sw, sh), interpolation=cv2.INTER_AREA), w / sw


def _small_size(w: int, h: int) -> tuple[int, int]:
    """The size of :func:`small_copy` of a ``w`` x ``h`` frame (the frame's own when it is
    no larger than ``SMALL_PX``)."""
    f = max(1.0, max(w, h) / SMALL_PX)
    if f == 1.0:
        return w, h
    return max(2, round(w / f)), max(2, round(h / f))


def block_index(shape: tuple[int, ...], idx: NDArray[np.intp]) -> NDArray[np.intp] | None:
    """For pixels of :func:`small_copy` at flat indices ``idx``, the flat indices of the frame
    pixels each one averages, (n, 16), when that copy is exactly a quarter of the frame each
    way (as 640 x 480 is); else None. :func:`block_mean` then reads those pixels alone, so a
    frame whose table estimate is kept is never reduced as a whole."""
    h, w = shape[:2]
    sw, sh = _small_size(w, h)
    if (4 * sw, 4 * sh) != (w, h):
        return None
    sy, sx = np.divmod(np.asarray(idx, np.intp), sw)
    block = (np.arange(4)[:, None] * w + np.arange(4)[None, :]).ravel()
    return np.asarray((4 * sy * w + 4 * sx)[:, None] + block[None, :], np.intp)


def block_mean(frame: NDArray[Any], blocks: NDArray[np.intp]) -> NDArray[np.float32]:
    """:func:`small_copy`'s pixels over ``blocks`` (:func:`block_index`), (n, channels)
    float32: the mean of each 4 x 4 block rounded half to even, which is OpenCV's area
    reduction by a whole factor (the sum times 1/16, exact, rounded with cvRound). The sums
    are whole numbers below 2**24, so float32 holds them exactly in any order of adding."""
    c = frame.shape[2] if frame.ndim == 3 else 1
    pixels = frame.reshape(-1, c).take(blocks, axis=0).reshape(len(blocks), 16 * c)
    sums = pixels.astype(np.float32) @ _BLOCK_SUM[c - 1]  # (n, c)
    return np.asarray(np.rint(sums * np.float32(0.0625)), np.float32)


# Per channel count c: (16 c, c), summing the 16 pixels of a block channel by channel.
_BLOCK_SUM = [np.kron(np.ones((16, 1), np.float32), np.eye(c, dtype=np.float32))
              for c in (1, 2, 3, 4)]


def configured(vcfg: VisionConfig, cal: Calibration) -> NDArray[np.float64] | None:
    """The configured workspace polygon in pixels, or None."""
    if vcfg.workspace_px:
        return np.asarray(vcfg.workspace_px, dtype=float)
    if vcfg.workspace_mm:
        return cal.mm_to_px(np.asarray(vcfg.workspace_mm, dtype=float))
    return None


def find_workspace(small: NDArray[Any], factor: float) -> Workspace:
    """Detect the table on the small copy (see the module docstring)."""
    h, w = small.shape[:2]
    step = _flood_tolerance(small)
    regions = np.zeros((h + 2, w + 2), np.uint8)
    diff = (step,) * (1 if small.ndim == 2 else 3)
    label = 0
    for y, x in _seeds(w, h):
        if regions[y + 1, x + 1] or label == 255:
            continue
        label += 1
        cv2.floodFill(small, regions, (x, y), 0, diff, diff,
                      8 | cv2.FLOODFILL_MASK_ONLY | (label << 8))
    inner = regions[1:-1, 1:-1]
    counts = _histogram(inner)[:label + 1]  # labels <= label
    counts[0] = 0
    best: tuple[float, Any, U8] | None = None
    order = np.argsort(counts)[::-1]
    # A region holding half the copy outscores every other (their holes and own pixels are
    # the rest at most), so only then is one candidate enough.
    tries = 1 if 2 * counts[order[0]] >= h * w else 4
    for v in order[:tries]:
        if counts[v] == 0:
            break
        region = np.where(inner == v, np.uint8(255), np.uint8(0))
        outer, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not outer:
            continue
        if tries == 1:
            best = (0.0, cv2.convexHull(np.concatenate([c.reshape(-1, 2) for c in outer])
                                        ).reshape(-1, 2), region)
            break
        filled = np.zeros_like(region)
        cv2.drawContours(filled, outer, -1, 255, -1)
        holes = cv2.bitwise_and(filled, cv2.bitwise_not(region))
        n, _, stats, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
        limit = MAX_HOLE_FRACTION * float(np.count_nonzero(filled))
        hole_areas = stats[1:n, cv2.CC_STAT_AREA].astype(float)
        score = float(counts[v]) + float(hole_areas[hole_areas < limit].sum())
        if best is None or score > best[0]:
            pts = np.concatenate([c.reshape(-1, 2) for c in outer])
            best = (score, cv2.convexHull(pts).reshape(-1, 2), region)
    if best is None:
        return Workspace(None, None, "frame")
    _, hull, region = best
    bx, by, bw, bh = cv2.boundingRect(region)
    if bx <= 1 and by <= 1 and bx + bw >= w - 1 and by + bh >= h - 1:
        return Workspace(None, region, "frame")  # the table fills the view
    # Hull of small-pixel centres, grown by half a small pixel, in full-frame pixels.
    centre = hull.mean(axis=0)
    grown = hull + 0.5 + 0.5 * np.sign(hull - centre)
    poly = np.clip(grown * factor, 0.0, [w * factor, h * factor])
    return Workspace(poly.astype(float), region, "detected")


def _histogram(a: NDArray[Any]) -> NDArray[np.int64]:
    """np.bincount of a uint8 image (256 bins, int64), by OpenCV's faster count."""
    return np.asarray(cv2.calcHist([a], [0], None, [256], [0, 256]).ravel(), np.int64)


@lru_cache(maxsize=8)
def _seeds(w: int, h: int) -> tuple[tuple[int, int], ...]:
    """The flood-fill seeds of a ``w`` x ``h`` copy, (row, column) row by row; once per size."""
    ys = np.linspace(0, h - 1, SEEDS[1] + 2)[1:-1].astype(int)
    xs = np.linspace(0, w - 1, SEEDS[0] + 2)[1:-1].astype(int)
    return tuple((int(y), int(x)) for y in ys for x in xs)


def _flood_tolerance(small: NDArray[Any]) -> int:
    """Largest neighbour step a flood takes: above the copy's own texture, below an edge."""
    step = cv2.absdiff(small[:, 1:], small[:, :-1])
    if step.ndim == 3:
        step = step.max(axis=2)
    counts = np.cumsum(_histogram(step))
    med = float(np.searchsorted(counts, counts[-1] / 2.0))
    return int(min(12, max(3, round(3.0 * med + 1.0))))

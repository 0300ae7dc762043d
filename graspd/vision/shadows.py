"""Shadow rejection: darker (or lighter) table with the table's own chromaticity and soft edges.

A cast shadow under a broad light is the table seen in less light: its CIELAB chromaticity
(colour.chroma) stays the table's and its edge to the lit table is a penumbra a few pixels wide.
A candidate is a pixel that differs from the table yet keeps its chromaticity, with a light ratio
above ``vision.shadow_min_ratio`` (deeper darkness is an object: a black object on a grey table
is grey too). Candidates are opened by ``OPEN_PX`` (the anti-aliased rim of every grey object is
a thin candidate ring), grouped into connected regions, and a region is a shadow when less than
``vision.shadow_sharp_frac`` of its boundary with the table is a sharp edge: the steepest
lightness gradient nearby at least ``SHARP_PER_PX`` of the region's depth per pixel (a Gaussian
edge of sigma s peaks at 0.4 / s of its step, so edges softer than about 2.7 px count as soft).
A grey object of the table's own chromaticity keeps its sharp edge and stays an object. A
shadow takes with it every candidate pixel connected to it (its penumbra).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.config import VisionConfig
from graspd.vision.colour import chroma, lightness

F32 = NDArray[np.float32]
U8 = NDArray[np.uint8]
OPEN_PX = 2
SHARP_PER_PX = 0.15


def shadow_mask(frame_lab: F32, bg_lab: F32, material: U8, vcfg: VisionConfig,
                px_size: float = 1.0) -> U8 | None:
    """255 where ``material`` is a shadow (or a soft light patch); None when there is none.
    ``px_size``: frame pixels per pixel of these images (the edge test is in frame pixels)."""
    lf, lb = lightness(frame_lab), lightness(bg_lab)
    ratio = (lf + np.float32(16.0)) / (lb + np.float32(16.0))
    lo = np.float32(max(vcfg.shadow_min_ratio, 1e-6) ** (1.0 / 3.0))
    cand = (material > 0) & (ratio >= lo) & (ratio <= 1.0 / lo)
    if frame_lab.ndim == 3 and cand.any():
        dc = chroma(frame_lab) - chroma(bg_lab)
        cand &= (dc[:, :, 0] ** 2 + dc[:, :, 1] ** 2) <= np.float32(vcfg.shadow_chroma_tol**2)
    if not cand.any():
        return None
    found = None
    for side in (lf < lb, lf >= lb):  # shadows, then light patches: never joined together
        part = _regions(cand & side, material, lf, lb, vcfg, px_size)
        if part is not None:
            found = part if found is None else np.asarray(cv2.bitwise_or(found, part), np.uint8)
    return found


def _regions(cand: NDArray[np.bool_], material: U8, lf: F32, lb: F32, vcfg: VisionConfig,
             px_size: float) -> U8 | None:
    """The candidate regions (all darker, or all lighter) whose edge to the table is soft."""
    if not cand.any():
        return None
    cand_u8 = cand.astype(np.uint8) * np.uint8(255)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * OPEN_PX + 1, 2 * OPEN_PX + 1))
    core = cv2.erode(cand_u8, kernel)
    if not core.any():  # only thin rims: the anti-aliased edges of grey objects
        return None
    body = cv2.dilate(core, kernel)
    n, labels = cv2.connectedComponents(body, connectivity=8)
    if n <= 1:
        return None
    # Boundary with the table: pixels next to a region that are not material.
    grown = cv2.dilate(labels.astype(np.float32), np.ones((3, 3), np.uint8))
    ring = (material == 0) & (grown > 0)
    ring_label = grown[ring].astype(np.intp)
    gx = cv2.Sobel(lf, cv2.CV_32F, 1, 0, ksize=3) / np.float32(8.0)
    gy = cv2.Sobel(lf, cv2.CV_32F, 0, 1, ksize=3) / np.float32(8.0)
    steep = cv2.dilate(cv2.magnitude(gx, gy), np.ones((5, 5), np.uint8))
    depth = (np.bincount(labels.ravel(), weights=np.abs(lf - lb).ravel(), minlength=n)
             / np.maximum(np.bincount(labels.ravel(), minlength=n), 1))
    sharp = steep[ring] >= SHARP_PER_PX * px_size * depth[ring_label]
    total = np.bincount(ring_label, minlength=n)
    sharp_n = np.bincount(ring_label, weights=sharp, minlength=n)
    is_shadow = (total > 0) & (sharp_n < vcfg.shadow_sharp_frac * np.maximum(total, 1))
    is_shadow[0] = False
    if not is_shadow.any():
        return None
    # The whole connected candidate region of a shadow body (its penumbra included).
    n_all, whole = cv2.connectedComponents(cand_u8, connectivity=8)
    hit = np.zeros(n_all, bool)
    hit[whole[is_shadow[labels]]] = True
    hit[0] = False
    return np.asarray(hit[whole].astype(np.uint8) * np.uint8(255), np.uint8)

"""Touching objects: one region with a thin neck is cut in two where the image shows a contact.

Markers are the parts of the region deeper than ``vision.neck_ratio`` of its largest inscribed
radius (the distance transform); with two or more, ``cv2.watershed`` floods the frame from them,
so the dividing line settles where the frame changes most, which at a contact between two objects
is the dark or light seam between them. A line is kept when both holds:

* the neck is thin: along the line the inscribed radius stays below ``vision.neck_ratio`` of the
  smaller part's own largest radius;
* the image shows the contact: the two parts differ in mean colour by ``SEAM_FRACTION`` of the
  region's contrast, or the line's inner pixels (``EDGE_PX`` in from the region's edge) lie on
  an edge of the frame, its gradient (steepest channel, per pixel) on average at least that
  share of the contrast (a seam of table between them). One object of one colour with a
  narrow waist is uniform there and is never cut.

A thin neck without a seam is left joined and said in a note (two objects that touch flush are
indistinguishable from one object of that shape).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

SEAM_FRACTION = 0.15  # a contact: the frame's gradient along the cut, per px, vs the contrast
MIN_MARKER_PX = 2.0  # inscribed radius of the smallest part that can be an object of its own
EDGE_PX = 2.0  # pixels this close to the region's edge carry its edge's gradient, not a seam

U8 = NDArray[np.uint8]


def has_neck(region: U8, neck_ratio: float) -> bool:
    """Whether a region (255 inside) has two parts joined by a neck thinner than
    ``neck_ratio`` of the smaller part's inscribed radius (a cheap test, run on every region):
    the two deepest cores at ``neck_ratio`` of the largest radius must stay apart at
    ``neck_ratio`` of the second's."""
    dist = cv2.distanceTransform(region, cv2.DIST_L2, 3)
    top = float(dist.max())
    if top < MIN_MARKER_PX:
        return False
    core = (dist > neck_ratio * top).view(np.uint8)
    # Most regions have one core: counted without the (several times dearer) statistics.
    if cv2.connectedComponents(core, connectivity=8)[0] <= 2:
        return False
    n, cores, stats, _ = cv2.connectedComponentsWithStats(core, connectivity=8)
    peaks = []
    for k in range(1, n):  # each core's deepest point, inside its own box
        x, y, w, h = (int(v) for v in stats[k, :4])
        d = np.where(cores[y:y + h, x:x + w] == k, dist[y:y + h, x:x + w], -1.0)
        i = int(np.argmax(d))
        peaks.append((float(d.flat[i]), (y + i // w, x + i % w)))
    peaks.sort(reverse=True)
    (_, at1), (p2, at2) = peaks[0], peaks[1]
    if p2 < MIN_MARKER_PX:
        return False
    _, apart = cv2.connectedComponents((dist > neck_ratio * p2).view(np.uint8), connectivity=8)
    return bool(apart[at1] != apart[at2])


def split(region: U8, frame: NDArray[Any], contrast: float, neck_ratio: float
          ) -> tuple[U8, list[float]]:
    """``region`` cut along the necks that show a seam, and the radii (px) of thin necks left
    joined. ``frame``: the (blurred) frame over the region, grey or BGR uint8; ``contrast``:
    the region's distance from the table in the same units."""
    dist = cv2.distanceTransform(region, cv2.DIST_L2, 5)
    top = float(dist.max())
    core = np.asarray(dist > neck_ratio * top, np.uint8)
    n, markers = cv2.connectedComponents(core, connectivity=8)
    if n <= 2:
        return region, []
    markers = markers.astype(np.int32)
    # The table a few pixels out is a marker of its own (the lines stay near the region), so
    # the region's rim and its necks are flooded from the cores.
    far = cv2.dilate(region, np.ones((7, 7), np.uint8)) == 0
    markers[far] = n
    colour = frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    cv2.watershed(np.ascontiguousarray(colour), markers)
    peak = np.zeros(n + 1)
    inside = markers > 0
    np.maximum.at(peak, np.asarray(markers[inside], np.intp), np.asarray(dist[inside]))
    out = region.copy()
    joined: list[float] = []
    line = markers == -1
    ys, xs = np.nonzero(line)
    h, w = region.shape
    pairs: dict[tuple[int, int], list[int]] = {}
    for i, (y, x) in enumerate(zip(ys, xs, strict=True)):
        around = markers[max(0, y - 1):min(h, y + 2), max(0, x - 1):min(w, x + 2)]
        labels = sorted({int(v) for v in around.ravel() if 0 < v < n})
        if len(labels) == 2 and region[y, x]:
            pairs.setdefault((labels[0], labels[1]), []).append(i)
    deep = dist >= EDGE_PX
    for (a, b), idx in pairs.items():
        py, px = ys[idx], xs[idx]
        neck = float(dist[py, px].max())
        if neck >= neck_ratio * min(peak[a], peak[b]):
            continue  # a broad join: one object
        if _seam(frame, markers, deep, (a, b), (py, px), contrast):
            out[py, px] = 0
        else:
            joined.append(neck)
    if not (out != region).any():
        return region, joined
    # The whole dividing line near the accepted cuts (its ends may touch the table or a third
    # flood), thickened by a cross so that no diagonal step joins the sides.
    cut = np.asarray((region > 0) & (out == 0), np.uint8)
    near = np.asarray(cv2.dilate(cut, np.ones((5, 5), np.uint8))) > 0
    cut = np.asarray(cut.astype(bool) | (near & line & (region > 0)), np.uint8)
    wide = cv2.dilate(cut, cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))) > 0
    out = region.copy()
    out[wide] = 0
    return out, joined


def _seam(frame: NDArray[Any], markers: NDArray[Any], deep: NDArray[np.bool_],
          parts: tuple[int, int], line: tuple[NDArray[np.intp], NDArray[np.intp]],
          contrast: float) -> bool:
    """Whether the image shows a contact between parts ``a`` and ``b`` along the line at
    (``py``, ``px``): the parts differ in colour, or the line's inner pixels (away from the
    region's own edge, whose gradient says nothing) lie on an edge of the frame."""
    a, b = parts
    py, px = line
    f = frame.reshape(frame.shape[0], frame.shape[1], -1).astype(np.float32)
    ia, ib = (markers == a) & deep, (markers == b) & deep
    if ia.any() and ib.any():
        step = float(np.linalg.norm(f[ia].mean(axis=0) - f[ib].mean(axis=0)))
        if step >= SEAM_FRACTION * contrast:
            return True
    inner = deep[py, px]
    if not inner.any():
        return False
    g = _gradient(frame)
    return float(np.mean(g[py[inner], px[inner]])) >= SEAM_FRACTION * contrast


def _gradient(frame: NDArray[Any]) -> NDArray[np.float32]:
    """Per pixel, the steepest channel's Sobel gradient magnitude, in frame units per pixel."""
    f = frame.astype(np.float32)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3) / np.float32(8.0)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3) / np.float32(8.0)
    mag = cv2.magnitude(gx, gy)
    return np.asarray(mag if mag.ndim == 2 else mag.max(axis=2), np.float32)

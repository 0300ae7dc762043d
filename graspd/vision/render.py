"""Top-view rendering of polygonal objects: the synthetic camera.

Each pixel gets the exact fraction of its area covered by material (outer boundary minus
holes), computed analytically with the signed-area accumulation used by font rasterisers:
every polygon edge is cut where it crosses pixel rows and columns, each piece adds its signed
trapezoid area to the cell it lies in and its height to every cell right of it, and a prefix
sum along each row gives the coverage. That makes a rendered edge an independent ground truth
for the sub-pixel contour test (no supersampling quantisation) and costs a few milliseconds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspd.calibration import Calibration

Array = NDArray[np.float64]


def signed_area(points: ArrayLike) -> float:
    """Shoelace area of a closed polygon (positive: material on the left, see graspd.plan)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def coverage(objects_px: Sequence[Sequence[ArrayLike]], width: int, height: int) -> Array:
    """Exact per-pixel material coverage in [0, 1] of objects given in pixel coordinates.

    ``objects_px`` holds, per object, its outer ring then its holes; ring orientation does not
    matter (outer rings are counted positive, holes negative). Pixel (i, j) covers
    [i, i+1] x [j, j+1] (origin at the top-left pixel corner, DESIGN section 2).
    """
    x0s, y0s, x1s, y1s = [], [], [], []
    for rings in objects_px:
        for k, ring in enumerate(rings):
            p = np.asarray(ring, dtype=float).reshape(-1, 2)
            if len(p) < 3:
                continue
            area = signed_area(p)
            if (area < 0) == (k == 0):  # outer rings positive, holes negative
                p = p[::-1]
            q = np.roll(p, -1, axis=0)
            x0s.append(p[:, 0])
            y0s.append(p[:, 1])
            x1s.append(q[:, 0])
            y1s.append(q[:, 1])
    if not x0s:
        return np.zeros((height, width))
    x0, y0 = np.concatenate(x0s), np.concatenate(y0s)
    x1, y1 = np.concatenate(x1s), np.concatenate(y1s)
    acc = _accumulate(x0, y0, x1, y1, width, height)
    cov = -np.cumsum(acc, axis=1)[:, :width]
    return np.asarray(np.clip(cov, 0.0, 1.0))


def _crossings(a0: Array, a1: Array) -> tuple[NDArray[np.intp], Array]:
    """Edge indices and parameters t where edges a0->a1 cross integer coordinates."""
    lo, hi = np.minimum(a0, a1), np.maximum(a0, a1)
    first = np.ceil(lo)
    n = (np.floor(hi) - first + 1).astype(np.intp)
    n[(a1 == a0) | (n < 0)] = 0
    edge = np.repeat(np.arange(len(a0)), n)
    start = np.cumsum(n) - n
    k = first[edge] + (np.arange(len(edge)) - start[edge])
    return edge, (k - a0[edge]) / (a1 - a0)[edge]


def _accumulate(x0: Array, y0: Array, x1: Array, y1: Array, w: int, h: int) -> Array:
    """Signed area and cover contributions of every edge piece, per cell, shape (h, w+1)."""
    ex, tx = _crossings(x0, x1)
    ey, ty = _crossings(y0, y1)
    ne = len(x0)
    ids = np.arange(ne)
    edge = np.concatenate([ids, ids, ex, ey])
    t = np.clip(np.concatenate([np.zeros(ne), np.ones(ne), tx, ty]), 0.0, 1.0)
    order = np.lexsort((t, edge))
    edge, t = edge[order], t[order]
    px = x0[edge] + t * (x1 - x0)[edge]
    py = y0[edge] + t * (y1 - y0)[edge]
    same = edge[1:] == edge[:-1]
    xa, ya, xb, yb = px[:-1][same], py[:-1][same], px[1:][same], py[1:][same]
    dy = yb - ya
    keep = dy != 0
    xa, xb, ya, yb, dy = xa[keep], xb[keep], ya[keep], yb[keep], dy[keep]
    xm, ym = 0.5 * (xa + xb), 0.5 * (ya + yb)
    i, j = np.floor(xm).astype(np.intp), np.floor(ym).astype(np.intp)
    ok = (j >= 0) & (j < h) & (i < w)
    i, j, xm, dy = i[ok], j[ok], xm[ok], dy[ok]
    left = i < 0  # pieces left of the image cover every pixel of their row segment
    area = np.where(left, 0.0, dy * ((i + 1) - xm))
    ic = np.maximum(i, 0)
    stride = w + 1
    flat = np.concatenate([j * stride + ic, j * stride + np.where(left, 0, ic + 1)])
    weights = np.concatenate([area, np.where(left, dy, dy - area)])
    acc = np.bincount(flat, weights=weights, minlength=h * stride)
    return np.asarray(acc.reshape(h, stride))


def render_polygons(
    polygons_mm: Sequence[Sequence[ArrayLike]],
    cal: Calibration,
    width: int,
    height: int,
    *,
    object_grey: float = 40.0,
    background_grey: float = 200.0,
    antialias: bool = True,
    noise_sigma: float = 0.0,
    light_gradient: float = 0.0,
    seed: int = 0,
) -> NDArray[np.uint8]:
    """Render objects (per object: outer ring, then holes, in table mm) as a grey top view.

    ``light_gradient`` is the relative change of illumination across the image width (0.4:
    from 0.8 at the left edge to 1.2 at the right, multiplying every grey); ``noise_sigma`` adds
    Gaussian noise in grey levels from a generator seeded with ``seed``, so a render is
    reproducible. Without ``antialias`` a pixel is material when at least half of it is.
    """
    objects_px = [[cal.mm_to_px(np.asarray(r, dtype=float)) for r in rings]
                  for rings in polygons_mm]
    cov = coverage(objects_px, width, height)
    if not antialias:
        cov = (cov >= 0.5).astype(float)
    img = background_grey + (object_grey - background_grey) * cov
    if light_gradient:
        x = (np.arange(width) + 0.5) / width - 0.5
        img = img * (1.0 + light_gradient * x)[None, :]
    if noise_sigma > 0:
        img = img + np.random.default_rng(seed).normal(0.0, noise_sigma, img.shape)
    return np.asarray(np.clip(np.rint(img), 0, 255).astype(np.uint8))

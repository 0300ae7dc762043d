"""Area and moments of polygons by Green's theorem, vectorised over many rings at once.

Rings are stored concatenated (points of ring 0, then ring 1, ...) with each ring's start and
each point's successor within its ring, so one numpy pass serves every contour of a frame.
Signed sums follow the orientation: a ring with material on its left counts positive.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]
Index = NDArray[np.intp]


def cyclic(lengths: Index) -> tuple[Index, Index, Index]:
    """Start of each ring, and each point's next and previous index within its ring."""
    starts = np.cumsum(lengths) - lengths
    ends = starts + lengths - 1
    n = int(lengths.sum())
    nxt = np.arange(1, n + 1)
    nxt[ends] = starts
    prv = np.arange(-1, n - 1)
    prv[starts] = ends
    return starts, nxt, prv


def ring_sums(p: Array, nxt: Index, starts: Index) -> Array:
    """Per ring (R, 6): area and the integrals of x, y, x², y², xy over it (Green's theorem).

    Each term is written into its column of one (N, 6) array from contiguous x and y copies
    (the same operations as the formulas read; no stacking pass), then summed per ring."""
    x, y = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    xj, yj = x.take(nxt), y.take(nxt)
    cr = x * yj - xj * y
    terms = np.empty((len(x), 6))
    np.divide(cr, 2.0, out=terms[:, 0])
    np.divide((x + xj) * cr, 6.0, out=terms[:, 1])
    np.divide((y + yj) * cr, 6.0, out=terms[:, 2])
    np.divide((x * x + x * xj + xj * xj) * cr, 12.0, out=terms[:, 3])
    np.divide((y * y + y * yj + yj * yj) * cr, 12.0, out=terms[:, 4])
    np.divide((x * yj + 2 * x * y + 2 * xj * yj + xj * y) * cr, 24.0, out=terms[:, 5])
    return np.asarray(np.add.reduceat(terms, starts, axis=0))


def area_centroid(rings: Sequence[ArrayLike]) -> tuple[float, tuple[float, float]]:
    """Signed total area of ``rings`` (holes oriented negative) and its centroid."""
    pts = [np.asarray(r, dtype=float).reshape(-1, 2) for r in rings]
    lengths = np.array([len(p) for p in pts], dtype=np.intp)
    starts, nxt, _ = cyclic(lengths)
    total = ring_sums(np.concatenate(pts), nxt, starts).sum(axis=0)
    return float(total[0]), (float(total[1] / total[0]), float(total[2] / total[0]))

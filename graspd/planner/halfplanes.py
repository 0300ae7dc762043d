"""Intersections of half-planes drawn from one table of lines, batched without clipping loops.

The planner intersects the interior projections of every pair and triplet of an object's
regions: each projection is three half-planes a . x <= b (unit a), so every problem is a
union of a few *groups* of lines from one table of L = 3R lines.

The boundary of an intersection S is made of one edge per constraint line (possibly empty):
on line l, parametrised x = b_l a_l + s t_l with t_l = (-a_ly, a_lx) (so S lies on its left),
every other constraint m bounds s from one side, and the edge is the interval [lo_l, hi_l]
left over. A bound depends only on the two lines, so all of them are computed once, for every
ordered pair of lines of the table, and folded per group (the tightest bound a whole group
puts on line l): a problem's edges are then the min / max of a few table look-ups, with no
ordering of vertices and no sequential clipping.

From the edges, Green's theorem gives the area and centroid of S (when bounded): the edge on
line l from A to B contributes A x B = (hi_l - lo_l) b_l to twice the area and
(A + B)(A x B) / 3 to twice the area times the centroid.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

_PARALLEL = 1e-12  # |sin| below which two lines count as parallel


class LineTable:
    """Half-planes a_l . x <= b_l in groups of ``group_size`` consecutive lines (line l is in
    group l // group_size), with every group's tightest bound on every line."""

    def __init__(self, a: Array, b: Array, group_size: int) -> None:
        self.a, self.b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        self.group_size = group_size
        ax, ay, bb = self.a[:, 0], self.a[:, 1], self.b
        # den[l, m] = a_m . t_l (the rate of constraint m along line l), num = its slack at
        # s = 0: constraint m reads s * den <= num on line l.
        den = ax[:, None] * ay[None, :] - ay[:, None] * ax[None, :]
        num = bb[None, :] - bb[:, None] * (ax[:, None] * ax[None, :] + ay[:, None] * ay[None, :])
        parallel = np.abs(den) <= _PARALLEL
        ratio = num / np.where(parallel, 1.0, den)
        upper = np.where(den > _PARALLEL, ratio, np.inf)
        lower = np.where(den < -_PARALLEL, ratio, -np.inf)
        blocked = parallel & (num < -1e-9 * (1.0 + np.abs(bb))[:, None])
        np.fill_diagonal(blocked, False)  # a line does not cut itself off
        # Fold per group (strided slices: column m of group m // group_size).
        k = group_size
        self.upper, self.lower, self.blocked = upper[:, 0::k], lower[:, 0::k], blocked[:, 0::k]
        for h in range(1, k):
            self.upper = np.minimum(self.upper, upper[:, h::k])
            self.lower = np.maximum(self.lower, lower[:, h::k])
            self.blocked = self.blocked | blocked[:, h::k]

    def lines_of(self, groups: IntArray) -> IntArray:
        """The lines of each problem's groups: (T, g) -> (T, g * group_size)."""
        k = self.group_size
        return np.asarray((k * groups[:, :, None] + np.arange(k)).reshape(len(groups),
                                                                          k * groups.shape[1]))

    def edges(self, lines: IntArray, groups: IntArray) -> tuple[Array, Array, BoolArray]:
        """The edges [lo, hi] of each problem's intersection on each of its lines.

        lines: (T, n) the problem's lines (``lines_of(groups)``); groups: (T, g) its groups.
        Returns lo, hi (may be infinite when S is unbounded) and whether the edge exists.
        """
        hi = self.upper[lines, groups[:, :1]]
        lo = self.lower[lines, groups[:, :1]]
        blocked = self.blocked[lines, groups[:, :1]]
        for k in range(1, groups.shape[1]):
            g = groups[:, k:k + 1]
            hi = np.minimum(hi, self.upper[lines, g])
            lo = np.maximum(lo, self.lower[lines, g])
            blocked = blocked | self.blocked[lines, g]
        return lo, hi, ~blocked & (hi > lo)

    def has_edge(self, lines: IntArray, groups: IntArray, min_edge: float = 1e-9) -> BoolArray:
        """Whether each intersection (bounded or not) has a boundary edge of positive length.

        True whenever S has an interior (a convex set with interior, other than the plane, has
        such an edge); also for a degenerate S that is a segment, so it serves for pruning,
        and ``area_centroid`` decides.
        """
        lo, hi, ok = self.edges(lines, groups)
        return np.asarray(np.any(ok & (hi - lo > min_edge), axis=1))

    def area_centroid(self, lines: IntArray, groups: IntArray) -> tuple[Array, Array]:
        """Area (T,) and centroid (T, 2) of each bounded intersection (area 0 when empty)."""
        lo, hi, ok = self.edges(lines, groups)
        lo, hi = np.where(ok, lo, 0.0), np.where(ok, hi, 0.0)  # no inf - inf below
        length, mid = hi - lo, lo + hi
        b, a = self.b[lines], self.a[lines]
        twice = length * b  # A x B per edge
        area2 = twice.sum(axis=1)
        # A + B = 2 b a + (lo + hi) t, with t = (-a_y, a_x).
        sx = 2.0 * b * a[..., 0] - mid * a[..., 1]
        sy = 2.0 * b * a[..., 1] + mid * a[..., 0]
        safe = 3.0 * np.where(area2 > 0.0, area2, 1.0)
        centroid = np.stack([(sx * twice).sum(axis=1) / safe, (sy * twice).sum(axis=1) / safe],
                            axis=1)
        return np.maximum(area2, 0.0) / 2.0, centroid

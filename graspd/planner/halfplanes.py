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
        self.group_size = k = group_size
        ax, ay, bb = self.a[:, 0], self.a[:, 1], self.b
        n = len(bb)
        self.groups = n // k
        # The constraint lines m (columns) in the order of their place h in the group, then
        # the group g (m = k g + h): folding per group is then a reduction over a middle axis.
        cx, cy, cb = (v.reshape(self.groups, k).T.ravel() for v in (ax, ay, bb))
        # den[l, m] = a_m . t_l (the rate of constraint m along line l), num = its slack at
        # s = 0: constraint m reads s * den <= num on line l.
        den = np.multiply.outer(ax, cy)
        den -= np.multiply.outer(ay, cx)
        num = np.multiply.outer(ax, cx)
        num += np.multiply.outer(ay, cy)
        num *= bb[:, None]
        np.subtract(cb, num, out=num)
        parallel = np.abs(den) <= _PARALLEL
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = num / den  # used only where the lines are not parallel
        blocked = parallel & (num < -1e-9 * (1.0 + np.abs(bb))[:, None])
        line = np.arange(n)
        blocked[line, (line % k) * self.groups + line // k] = False  # not cut off by itself
        shape = (n, k, self.groups)
        # Per line and group (L, G): the group's tightest bounds, raveled for ``take``.
        self.upper = np.where(den > _PARALLEL, ratio, np.inf).reshape(shape).min(axis=1)
        self.lower = np.where(den < -_PARALLEL, ratio, -np.inf).reshape(shape).max(axis=1)
        self.blocked = blocked.reshape(shape).any(axis=1)
        self._flat = self.upper.ravel(), self.lower.ravel(), self.blocked.ravel()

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
        upper, lower, blocked = self._flat
        rows = lines * self.groups
        at = rows + groups[:, :1]
        hi, lo, shut = upper.take(at), lower.take(at), blocked.take(at)
        for k in range(1, groups.shape[1]):
            at = rows + groups[:, k:k + 1]
            np.minimum(hi, upper.take(at), out=hi)
            np.maximum(lo, lower.take(at), out=lo)
            shut |= blocked.take(at)
        return lo, hi, ~shut & (hi > lo)

    def has_edge(self, lines: IntArray, groups: IntArray, min_edge: float = 1e-9) -> BoolArray:
        """Whether each intersection (bounded or not) has a boundary edge of positive length.

        True whenever S has an interior (a convex set with interior, other than the plane, has
        such an edge); also for a degenerate S that is a segment, so it serves for pruning,
        and ``area_centroid`` decides.
        """
        lo, hi, ok = self.edges(lines, groups)
        return np.asarray((ok & (hi - lo > min_edge)).any(axis=1))

    def pair_meets(self, min_edge: float = 1e-9) -> BoolArray:
        """``has_edge`` of every two-group problem at once, as a symmetric (G, G) matrix.

        On line l of group g the problem {g, h} bounds the edge by g's own bound and h's,
        so one (L, G) table of edges serves all pairs (the diagonal is meaningless).
        """
        k, groups = self.group_size, self.groups
        line = np.arange(len(self.b))
        own = line * groups + line // k
        upper, lower, blocked = self._flat
        hi = np.minimum(self.upper, upper.take(own)[:, None])
        lo = np.maximum(self.lower, lower.take(own)[:, None])
        ok = ~(self.blocked | blocked.take(own)[:, None]) & (hi > lo) & (hi - lo > min_edge)
        some = ok.reshape(groups, k, groups).any(axis=1)  # (G, G): some line of g has an edge
        return np.asarray(some | some.T)

    def area_centroid(self, lines: IntArray, groups: IntArray) -> tuple[Array, Array]:
        """Area (T,) and centroid (T, 2) of each bounded intersection (area 0 when empty)."""
        lo, hi, ok = self.edges(lines, groups)
        lo, hi = np.where(ok, lo, 0.0), np.where(ok, hi, 0.0)  # no inf - inf below
        length, mid = hi - lo, lo + hi
        b, a = self.b.take(lines), self.a.take(lines, axis=0)
        twice = length * b  # A x B per edge
        area2 = twice.sum(axis=1)
        # A + B = 2 b a + (lo + hi) t, with t = (-a_y, a_x).
        sx = 2.0 * b * a[..., 0] - mid * a[..., 1]
        sy = 2.0 * b * a[..., 1] + mid * a[..., 0]
        safe = 3.0 * np.where(area2 > 0.0, area2, 1.0)
        centroid = (np.stack([sx, sy]) * twice).sum(axis=2).T / safe[:, None]
        return np.maximum(area2, 0.0) / 2.0, centroid

"""The candidate triplets of ``triplets.find_triplets``, and the candidate pairs of
``pairs.find_pairs`` (``pair_candidates``), compiled with numba (the ``fast`` extra), bit for
bit. For the triplets: the positive-spanning filter, the interior projections, the half-plane
table (``halfplanes.LineTable``: every group's tightest bound on every line, the pairwise
pre-filter, the edges, area and centroid of each triplet's nine half-planes), the area filter
and the focus projected on each region.

The numpy code spends its time (0.13-0.58 ms per object on the samples) in a few dozen calls
on small arrays; here one pass over the triplets does it (0.01-0.06 ms). Every number is the
numpy one: the same operations in the same order, ``np.minimum``/``np.maximum`` as
``nan_min``/``nan_max`` (the second argument on ties, as numpy's), and numpy's sums along a
short contiguous axis as it adds them: from 0, sequentially below 8 terms, with eight
pairwise accumulators at 9.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.halfplanes import _PARALLEL
from graspd.planner.jit import jit, jit_inline, nan_max, nan_min
from graspd.planner.triplets import MIN_AREA_MM2

_MIN_EDGE_MM = 1e-9  # LineTable.pair_meets' default min_edge


@jit_inline
def _sum9(x):  # type: ignore[no-untyped-def]
    """numpy's sum of 9 contiguous values (pairwise_sum: 8 accumulators, then the 9th)."""
    return 0.0 + ((((x[0] + x[1]) + (x[2] + x[3])) + ((x[4] + x[5]) + (x[6] + x[7]))) + x[8])


@jit
def _lines(start, end, direction, normal, cb, sb):  # type: ignore[no-untyped-def]
    """``triplets.interior_projections``, flattened to the table's lines: a (3R, 2), b (3R,)."""
    n = start.shape[0]
    a = np.empty((3 * n, 2))
    b = np.empty(3 * n)
    for r in range(n):
        dx, dy, nx, ny = direction[r, 0], direction[r, 1], normal[r, 0], normal[r, 1]
        a[3 * r, 0], a[3 * r, 1] = -nx, -ny
        a[3 * r + 1, 0] = -(dx * cb + nx * sb)
        a[3 * r + 1, 1] = -(dy * cb + ny * sb)
        a[3 * r + 2, 0] = -(-dx * cb + nx * sb)
        a[3 * r + 2, 1] = -(-dy * cb + ny * sb)
        for h in range(3):
            p = end[r] if h == 2 else start[r]
            line = 3 * r + h
            b[line] = (0.0 + a[line, 0] * p[0]) + a[line, 1] * p[1]
    return a, b


@jit
def _table(a, b):  # type: ignore[no-untyped-def]
    """``LineTable(a, b, group_size=3)``'s upper, lower and blocked (L, G)."""
    n = b.size
    groups = n // 3
    upper = np.empty((n, groups))
    lower = np.empty((n, groups))
    blocked = np.zeros((n, groups), dtype=np.bool_)
    for line in range(n):
        ax, ay, bl = a[line, 0], a[line, 1], b[line]
        tol = -1e-9 * (1.0 + abs(bl))
        for g in range(groups):
            for h in range(3):
                m = 3 * g + h
                den = ax * a[m, 1] - ay * a[m, 0]
                num = b[m] - (ax * a[m, 0] + ay * a[m, 1]) * bl
                ratio = num / den
                up = ratio if den > _PARALLEL else math.inf
                lo = ratio if den < -_PARALLEL else -math.inf
                if h == 0:
                    upper[line, g], lower[line, g] = up, lo
                else:
                    upper[line, g] = nan_min(upper[line, g], up)
                    lower[line, g] = nan_max(lower[line, g], lo)
                if abs(den) <= _PARALLEL and num < tol and m != line:
                    blocked[line, g] = True
    return upper, lower, blocked


@jit
def _pair_meets(upper, lower, blocked):  # type: ignore[no-untyped-def]
    """``LineTable.pair_meets()`` (G, G)."""
    n, groups = upper.shape
    some = np.zeros((groups, groups), dtype=np.bool_)
    for line in range(n):
        g = line // 3
        for h in range(groups):
            hi = nan_min(upper[line, h], upper[line, g])
            lo = nan_max(lower[line, h], lower[line, g])
            if (not (blocked[line, h] or blocked[line, g])) and hi > lo and hi - lo > _MIN_EDGE_MM:
                some[g, h] = True
    return some | some.T


@jit
def candidates(start, end, direction, normal, length, origin, cb, sb, floor):  # type: ignore[no-untyped-def]
    """The triplets (i < j < k, in order) whose normals span with the margin (``floor``: its
    sine) and whose interior projections (cos and sin of beta: ``cb``, ``sb``) meet in more
    than ``MIN_AREA_MM2``: their regions (T, 3), the contacts' arc lengths u (T, 3), the
    contacts (T, 3, 2) and the foci (T, 2) (back in the frame of ``origin``; ``start``,
    ``end``: in the frame centred on it), and how many triplets span."""
    n = start.shape[0]
    a, b = _lines(start, end, direction, normal, cb, sb)
    upper, lower, blocked = _table(a, b)
    meets = _pair_meets(upper, lower, blocked)
    most = n * (n - 1) * (n - 2) // 6
    idx = np.empty((most, 3), dtype=np.int64)
    focus = np.empty((most, 2))
    grp = np.empty(3, dtype=np.int64)
    twice, tx, ty = np.empty(9), np.empty(9), np.empty(9)
    n_spans = n_good = 0
    nx, ny = normal[:, 0], normal[:, 1]
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                w0 = nx[j] * ny[k] - ny[j] * nx[k]
                w1 = nx[k] * ny[i] - ny[k] * nx[i]
                w2 = nx[i] * ny[j] - ny[i] * nx[j]
                if not ((w0 >= floor and w1 >= floor and w2 >= floor)
                        or (w0 <= -floor and w1 <= -floor and w2 <= -floor)):
                    continue
                n_spans += 1
                if not (meets[j, k] and meets[k, i] and meets[i, j]):
                    continue
                grp[0], grp[1], grp[2] = i, j, k
                for p in range(9):  # LineTable.edges, then area_centroid's terms
                    line = 3 * grp[p // 3] + p % 3
                    hi, lo, shut = upper[line, i], lower[line, i], blocked[line, i]
                    for g in (j, k):
                        hi = nan_min(hi, upper[line, g])
                        lo = nan_max(lo, lower[line, g])
                        shut = shut or blocked[line, g]
                    if shut or not hi > lo:
                        lo, hi = 0.0, 0.0
                    bl, ax, ay = b[line], a[line, 0], a[line, 1]
                    mid = lo + hi
                    twice[p] = (hi - lo) * bl
                    tx[p] = (2.0 * bl * ax - mid * ay) * twice[p]
                    ty[p] = (2.0 * bl * ay + mid * ax) * twice[p]
                area2 = _sum9(twice)
                if not nan_max(area2, 0.0) / 2.0 > MIN_AREA_MM2:
                    continue
                safe = 3.0 * (area2 if area2 > 0.0 else 1.0)
                idx[n_good, 0], idx[n_good, 1], idx[n_good, 2] = i, j, k
                focus[n_good, 0] = _sum9(tx) / safe
                focus[n_good, 1] = _sum9(ty) / safe
                n_good += 1
    u = np.empty((n_good, 3))
    contacts = np.empty((n_good, 3, 2))
    foci = np.empty((n_good, 2))
    for t in range(n_good):
        fx, fy = focus[t, 0], focus[t, 1]
        for c in range(3):  # the focus projected on the region, clamped to the segment
            r = idx[t, c]
            sx, sy, dx, dy = start[r, 0], start[r, 1], direction[r, 0], direction[r, 1]
            along = (0.0 + (fx - sx) * dx) + (fy - sy) * dy
            u[t, c] = at = nan_min(nan_max(along, 0.0), length[r])
            contacts[t, c, 0] = (sx + at * dx) + origin[0]
            contacts[t, c, 1] = (sy + at * dy) + origin[1]
        foci[t, 0], foci[t, 1] = fx + origin[0], fy + origin[1]
    return idx[:n_good].copy(), u, contacts, foci, n_spans


@jit
def _overlap(start, end, direction, normal, length, s, d):  # type: ignore[no-untyped-def]
    """``pairs._projection_overlap`` of region s onto region d: the bounds lo, hi."""
    nsx, nsy, ndx, ndy = normal[s, 0], normal[s, 1], normal[d, 0], normal[d, 1]
    sdx, sdy, ddx, ddy = start[d, 0], start[d, 1], direction[d, 0], direction[d, 1]
    denom = nsx * ndx + nsy * ndy
    u0 = u1 = 0.0
    for e in range(2):
        px, py = (start[s, 0], start[s, 1]) if e == 0 else (end[s, 0], end[s, 1])
        t = ((sdx - px) * ndx + (sdy - py) * ndy) / denom
        qx, qy = px + t * nsx, py + t * nsy
        u = (qx - sdx) * ddx + (qy - sdy) * ddy
        if e == 0:
            u0 = u
        else:
            u1 = u
    return nan_max(nan_min(u0, u1), 0.0), nan_min(nan_max(u0, u1), length[d])


@jit
def pair_candidates(start, end, direction, normal, length, most_opposed):  # type: ignore[no-untyped-def]
    """``pairs._candidates``: the pairs i < j (in order) whose normals are opposed
    (n_i . n_j <= ``most_opposed``) and whose projections onto each other overlap, (P, 2),
    their contacts' arc lengths, the centres of the overlaps (P, 2), and how many pairs
    are opposed."""
    n = start.shape[0]
    most = n * (n - 1) // 2
    ij = np.empty((most, 2), dtype=np.int64)
    u = np.empty((most, 2))
    n_opposed = n_good = 0
    for i in range(n):
        for j in range(i + 1, n):
            if not normal[i, 0] * normal[j, 0] + normal[i, 1] * normal[j, 1] <= most_opposed:
                continue
            n_opposed += 1
            lo_j, hi_j = _overlap(start, end, direction, normal, length, i, j)
            lo_i, hi_i = _overlap(start, end, direction, normal, length, j, i)
            if hi_j > lo_j and hi_i > lo_i:
                ij[n_good, 0], ij[n_good, 1] = i, j
                u[n_good, 0], u[n_good, 1] = 0.5 * (lo_i + hi_i), 0.5 * (lo_j + hi_j)
                n_good += 1
    return ij[:n_good].copy(), u[:n_good].copy(), n_opposed


def warm_up() -> None:
    """Compile (or load) the kernels for the dtypes and layouts ``find_triplets`` and
    ``find_pairs`` pass."""
    empty = np.zeros((0, 2))
    candidates(empty, empty, empty, empty, np.zeros(0), np.zeros(2), 1.0, 0.0, 1e-12)
    pair_candidates(empty, empty, empty, empty, np.zeros(0), -0.9)

"""The grasp-regions stage compiled with numba (the ``fast`` extra), bit for bit the numpy one:
``regions.contour_segments`` and what it calls in ``curvature`` (the resampling at uniform arc
length and the k-angular bending).

Loops over the rings, runs and pieces instead of dozens of small array calls. Every
floating-point operation is numpy's, in numpy's order: ``np.interp``'s search and slopes, the
pairwise summation of ``np.add.reduceat`` (the perimeters), the sequential ``cumsum`` (the
mean and the fits' prefix sums), ``np.searchsorted``'s bisection, ``np.mod``'s remainder,
``np.degrees`` as x * (180 / pi). The four ``arctan2`` calls stay numpy's (its SIMD routine
differs from libm's ``atan2`` in the last bit for ~7% of arguments, and those bits move cuts
and normals), so the stage is five kernels with a numpy ``arctan2`` between each two.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.planner.curvature import MIN_SAMPLES
from graspd.planner.jit import jit, jit_inline, nan_max, nan_min
from graspd.planner.regions import ERROR_BINS, Segments

_DEG = 180.0 / math.pi  # np.degrees(x) is x * (180 / pi)
_TWO_PI = 2 * math.pi
_INT_RANGE = 2.0 ** 63


def contour_segments(contours: Sequence[NDArray[np.float64]], cfg: PlannerConfig,
                     rej: Counter[str]) -> Segments:
    """``regions.contour_segments`` (every contour with at least one point)."""
    xy, counts = stacked(contours)
    pts, size, _, start, k, cross, dot = resample_bend(xy, counts, cfg.resample_mm, cfg.k_mm)
    q, a, b, run_ring, chord_y, chord_x, no_flat = runs(
        pts, start, size, k, np.arctan2(cross, dot), cfg.alpha_deg)
    rej["contour has no flat stretch"] += no_flat
    if len(a) == 0:
        return Segments.empty()
    pa, pb, ring, cxy2, cxx_cyy, centre, c0 = pieces(
        q, a, b, run_ring, np.arctan2(chord_y, chord_x), cfg.max_turn_deg)
    seg_start, seg_end, d, length, dev_y, dev_x, offset, key = segments(
        q, pa, pb, ring, k, np.arctan2(cxy2, cxx_cyy), centre, c0)
    start_mm, end_mm, normal, length, error, offset, ring, dropped = normal_errors(
        seg_start, seg_end, d, length, offset, key, np.arctan2(dev_y, dev_x), pa, pb, ring,
        cfg.min_region_mm)
    rej["shorter than min_region_mm"] += dropped
    return Segments(start_mm, end_mm, normal, length, error, offset, ring)


def stacked(contours: Sequence[NDArray[np.float64]]) -> tuple[NDArray[np.float64],
                                                              NDArray[np.intp]]:
    """The contours' points, concatenated (P, 2), and the number of points of each."""
    rings = [np.asarray(c, dtype=float).reshape(-1, 2) for c in contours]
    return np.ascontiguousarray(np.concatenate(rings)), np.array([len(r) for r in rings],
                                                                 dtype=np.intp)


@jit
def _block_sum(a, lo, n):  # type: ignore[no-untyped-def]
    """numpy's pairwise sum of a[lo:lo + n], n <= 128: in order below 8, else eight
    accumulators, combined as a tree, then the rest in order."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@jit
def pairwise_sum(a, lo, n):  # type: ignore[no-untyped-def]
    """numpy's pairwise summation of a[lo:lo + n]: above 128, the sum of the halves (the
    first a multiple of 8 long). Iterative (numba's cache mishandles recursion): a stack of
    ranges to sum (count > 0) or to combine (count < 0), and one of partial sums."""
    if n <= 128:
        return _block_sum(a, lo, n)
    todo_lo, todo_n = np.empty(256, np.intp), np.empty(256, np.intp)
    sums = np.empty(128)
    todo_lo[0], todo_n[0] = lo, n
    tasks = 1
    done = 0
    while tasks > 0:
        tasks -= 1
        at, m = todo_lo[tasks], todo_n[tasks]
        if m < 0:  # both halves summed: combine them, first + second
            sums[done - 2] = sums[done - 2] + sums[done - 1]
            done -= 1
        elif m <= 128:
            sums[done] = _block_sum(a, at, m)
            done += 1
        else:
            half = m // 2
            half -= half % 8
            todo_lo[tasks], todo_n[tasks] = at, -1
            todo_lo[tasks + 1], todo_n[tasks + 1] = at + half, m - half
            todo_lo[tasks + 2], todo_n[tasks + 2] = at, half
            tasks += 3
    return sums[0]


@jit_inline
def _lerp(x, x0, x1, f0, f1):  # type: ignore[no-untyped-def]
    """np.interp's value at x0 < x < x1 (nan one way: it tries the other)."""
    slope = (f1 - f0) / (x1 - x0)
    res = slope * (x - x0) + f0
    if res != res:
        res = slope * (x - x1) + f1
        if res != res and f0 == f1:
            res = f0
    return res


@jit
def _interp(t, xp, fx, fy, out):  # type: ignore[no-untyped-def]
    """``np.interp(t, xp, fx)`` and ``np.interp(t, xp, fy)`` into the columns of ``out``:
    numpy's search (``binary_search_with_guess``, from the previous sample's interval) and
    formula, written out in the loop (a helper taking arrays would cost more than the rest)."""
    n = xp.size
    j = 0
    for i in range(t.size):
        x = t[i]
        if x != x:
            out[i, 0] = out[i, 1] = x
            continue
        # j with xp[j] <= x < xp[j + 1]; -1 below the range, n above it
        if x > xp[n - 1]:
            j = n
        elif x < xp[0]:
            j = -1
        elif n <= 4:
            j = 1
            while j < n and x >= xp[j]:
                j += 1
            j -= 1
        else:
            guess = max(1, min(j, n - 3))
            imin, imax = 0, n
            j = -2  # not found around the guess
            if x < xp[guess]:
                if x >= xp[guess - 1]:
                    j = guess - 1
                else:
                    imax = guess - 1
                    if guess > 8 and x >= xp[guess - 8]:
                        imin = guess - 8
            elif x < xp[guess + 1]:
                j = guess
            elif x < xp[guess + 2]:
                j = guess + 1
            else:
                imin = guess + 2
                if guess < n - 8 - 1 and x < xp[guess + 8]:
                    imax = guess + 8
            if j == -2:
                while imin < imax:
                    imid = imin + ((imax - imin) >> 1)
                    if x >= xp[imid]:
                        imin = imid + 1
                    else:
                        imax = imid
                j = imin - 1
        if j == -1:
            out[i, 0], out[i, 1] = fx[0], fy[0]
        elif j >= n - 1:
            out[i, 0], out[i, 1] = fx[n - 1], fy[n - 1]
        elif xp[j] == x:
            out[i, 0], out[i, 1] = fx[j], fy[j]
        else:
            out[i, 0] = _lerp(x, xp[j], xp[j + 1], fx[j], fx[j + 1])
            out[i, 1] = _lerp(x, xp[j], xp[j + 1], fy[j], fy[j + 1])


@jit
def resample(xy, counts, step_mm):  # type: ignore[no-untyped-def]
    """``curvature.resample_rings`` of the rings ``xy`` (P, 2), ``counts`` points each (at
    least one): (samples (N, 2), samples per ring, each ring's step)."""
    C = counts.size
    if C == 0:
        return np.empty((0, 2)), np.empty(0, np.intp), np.empty(0)
    P = xy.shape[0] + C  # each ring closed
    cx, cy = np.empty(P), np.empty(P)
    firsts, ends = np.empty(C, np.intp), np.empty(C, np.intp)
    p = src = 0
    for r in range(C):
        firsts[r] = p
        for i in range(counts[r]):
            cx[p], cy[p] = xy[src + i, 0], xy[src + i, 1]
            p += 1
        cx[p], cy[p] = xy[src, 0], xy[src, 1]
        ends[r] = p
        p += 1
        src += counts[r]
    seg = np.empty(P)  # the hops, then 0.0 (numpy's seg0)
    for i in range(P - 1):
        dx, dy = cx[i + 1] - cx[i], cy[i + 1] - cy[i]
        seg[i] = math.sqrt(dx * dx + dy * dy)
    seg[P - 1] = 0.0
    perimeter, step = np.empty(C), np.empty(C)
    size = np.empty(C, np.intp)
    for r in range(C):
        lo = firsts[r]
        hi = firsts[r + 1] if r + 1 < C else P
        # np.add.reduceat: the slice's first element plus the pairwise sum of the rest
        perimeter[r] = (seg[lo] + pairwise_sum(seg, lo + 1, hi - lo - 1)) - seg[ends[r]]
        size[r] = int(max(float(MIN_SAMPLES), np.rint(perimeter[r] / step_mm)))
        step[r] = perimeter[r] / size[r] if perimeter[r] > 0 else 0.0
    for r in range(C - 1):
        seg[ends[r]] = 1.0  # a gap between rings that no target falls in
    s = np.empty(P)  # the arc length at each point: 0, then the hops' cumsum (in order)
    s[0], s[1] = 0.0, seg[0]
    for i in range(2, P):
        s[i] = s[i - 1] + seg[i - 1]
    t = np.empty(size.sum())
    at = 0
    for r in range(C):
        f, h = s[firsts[r]], step[r]
        for i in range(size[r]):
            t[at] = f + float(i) * h
            at += 1
    pts = np.empty((t.size, 2))
    _interp(t, s, cx, cy, pts)
    return pts, size, step


@jit_inline
def _wrap(i, s, m):  # type: ignore[no-untyped-def]
    """Sample i (less than m away from the ring [s, s + m)) taken back into the ring:
    s + (i - s) % m without the division."""
    if i >= s + m:
        return i - m
    if i < s:
        return i + m
    return i


@jit
def resample_bend(xy, counts, step_mm, k_mm):  # type: ignore[no-untyped-def]
    """``resample`` and what ``curvature.curvature_rings`` computes before its ``arctan2``:
    (samples, size, step, start and k per ring, then the cross and dot products of the
    backward and forward k-vectors of every sample)."""
    pts, size, step = resample(xy, counts, step_mm)
    C = size.size
    start, k = np.empty(C, np.intp), np.empty(C, np.intp)
    at = 0
    for r in range(C):
        start[r] = at
        at += size[r]
        kr = int(max(1.0, np.rint(k_mm / (step[r] if step[r] > 0 else step_mm))))
        k[r] = max(1, min(kr, (size[r] - 1) // 2))
    N = pts.shape[0]
    cross, dot = np.empty(N), np.empty(N)
    for r in range(C):
        s, m, kr = start[r], size[r], k[r]
        for i in range(s, s + m):
            back, ahead = _wrap(i - kr, s, m), _wrap(i + kr, s, m)
            a0, a1 = pts[i, 0] - pts[back, 0], pts[i, 1] - pts[back, 1]
            b0, b1 = pts[ahead, 0] - pts[i, 0], pts[ahead, 1] - pts[i, 1]
            cross[i] = a0 * b1 - a1 * b0
            dot[i] = a0 * b0 + a1 * b1
    return pts, size, step, start, k, cross, dot


@jit
def runs(pts, start, size, k, ang, alpha_deg):  # type: ignore[no-untyped-def]
    """Step 2 of ``contour_segments`` from the bending's radians ``ang``: the samples with
    each ring rotated to start at a non-flat one (q), the runs [a, b) of flat samples and
    their rings, the (y, x) tangent chords of the run samples, the rings with no flat one."""
    N, C = pts.shape[0], start.size
    flat = np.empty(N, np.bool_)
    for i in range(N):
        flat[i] = abs(ang[i] * _DEG) < alpha_deg
    q, qflat = np.empty((N, 2)), np.empty(N, np.bool_)
    cyclic = np.zeros(C, np.bool_)
    no_flat = 0
    for r in range(C):
        s, m = start[r], size[r]
        n_flat, first_bent = 0, -1
        for i in range(s, s + m):
            if flat[i]:
                n_flat += 1
            elif first_bent < 0:
                first_bent = i
        no_flat += n_flat == 0
        cyclic[r] = n_flat == m
        o = 0 if cyclic[r] else first_bent - s
        for j in range(m):
            i = _wrap(s + j + o, s, m)
            q[s + j, 0], q[s + j, 1] = pts[i, 0], pts[i, 1]
            qflat[s + j] = flat[i]
    a, b = np.empty(N, np.intp), np.empty(N, np.intp)
    run_ring = np.empty(N, np.intp)
    n_runs = total = 0
    for r in range(C):
        s, m = start[r], size[r]
        for i in range(s, s + m):
            if qflat[i] and (i == s or not qflat[i - 1]):
                a[n_runs], run_ring[n_runs] = i, r
            if qflat[i] and (i == s + m - 1 or not qflat[i + 1]):
                b[n_runs] = i + 1
                total += b[n_runs] - a[n_runs]
                n_runs += 1
    chord_y, chord_x = np.empty(total), np.empty(total)
    at = 0
    for j in range(n_runs):
        r = run_ring[j]
        s, m, kr = start[r], size[r], k[r]
        for i in range(a[j], b[j]):
            if cyclic[r]:
                ahead, back = _wrap(i + kr, s, m), _wrap(i - kr, s, m)
            else:
                ahead, back = min(i + kr, b[j] - 1), max(i - kr, a[j])
            chord_x[at] = q[ahead, 0] - q[back, 0]
            chord_y[at] = q[ahead, 1] - q[back, 1]
            at += 1
    return q, a[:n_runs], b[:n_runs], run_ring[:n_runs], chord_y, chord_x, no_flat


@jit_inline
def _less(a, b):  # type: ignore[no-untyped-def]
    """numpy's sort order of floats: nan last."""
    return a < b or (b != b and a == a)


@jit
def searchsorted_left(arr, keys):  # type: ignore[no-untyped-def]
    """``np.searchsorted(arr, keys, side="left")`` with numpy's bisection (which keeps the
    lower bound of the previous key while the keys rise)."""
    n = arr.size
    out = np.empty(keys.size, np.intp)
    lo, hi = 0, n
    last = keys[0] if keys.size else 0.0
    for i in range(keys.size):
        key = keys[i]
        if _less(last, key):
            hi = n
        else:
            lo = 0
            hi = hi + 1 if hi < n else n
        last = key
        while lo < hi:
            mid = lo + ((hi - lo) >> 1)
            if _less(arr[mid], key):
                lo = mid + 1
            else:
                hi = mid
        out[i] = lo
    return out


@jit_inline
def _mod(x, y):  # type: ignore[no-untyped-def]
    """``np.mod(x, y)`` of floats, y > 0 (the remainder takes the sign of y)."""
    m = np.fmod(x, y)
    if m != 0:
        if (y < 0) != (m < 0):
            m += y
    else:
        m = math.copysign(0.0, y)
    return m


@jit_inline
def _spread(phi, lo, hi):  # type: ignore[no-untyped-def]
    """max - min of phi[lo:hi] (np.maximum / np.minimum.reduceat)."""
    top = bottom = phi[lo]
    for i in range(lo + 1, hi):
        top, bottom = nan_max(phi[i], top), nan_min(phi[i], bottom)
    return top - bottom


@jit
def _split(phi, lo0, hi0, max_turn_deg, out):  # type: ignore[no-untyped-def]
    """``regions._split``: the pieces of phi[lo0:hi0] spreading at most max_turn_deg,
    appended to ``out`` as (lo, hi) (in another order than numpy's; callers sort)."""
    todo = [(lo0, hi0)]
    while len(todo) > 0:
        lo, hi = todo.pop()
        m = hi - lo
        progress = np.empty(m)
        top = bottom = phi[lo]
        for i in range(m):
            top, bottom = nan_max(phi[lo + i], top), nan_min(phi[lo + i], bottom)
            progress[i] = top - bottom
        spread = progress[m - 1]
        if spread <= max_turn_deg or m < 2:
            out.append((lo, hi))
            continue
        n = math.ceil(spread / max_turn_deg)
        targets = np.empty(n - 1)
        for i in range(1, n):
            targets[i - 1] = spread * i / n
        bounds = [0]
        for cut in searchsorted_left(progress, targets):
            if cut > bounds[-1]:
                bounds.append(cut)
        if m > bounds[-1]:
            bounds.append(m)
        if len(bounds) <= 2:  # no progress: cut where the spread first exceeds the limit
            first_over = 0
            for i in range(m):
                if progress[i] > max_turn_deg:
                    first_over = i
                    break
            bounds = [0, first_over, m]
        for p in range(len(bounds) - 1):
            s, e = lo + bounds[p], lo + bounds[p + 1]
            if _spread(phi, s, e) <= max_turn_deg or e - s < 2:
                out.append((s, e))
            else:
                todo.append((s, e))


@jit
def split_runs(phi, first, count, max_turn_deg):  # type: ignore[no-untyped-def]
    """``regions._split_runs``: the pieces [lo, hi) (positions in phi) of the runs
    phi[first:first + count], in order."""
    R, n = first.size, phi.size
    spread = np.empty(R)
    over = False
    for j in range(R):
        spread[j] = _spread(phi, first[j], first[j] + count[j])
        over = over or spread[j] > max_turn_deg
    if not over:
        return first.copy(), first + count
    run_of = np.empty(n, np.intp)
    top = bottom = phi[0]
    for j in range(R):
        run_of[first[j]:first[j] + count[j]] = j
    for i in range(n):
        top, bottom = nan_max(phi[i], top), nan_min(phi[i], bottom)
    big = (top - bottom) + 1.0
    # The tangent progress of every run from one running max / min, runs lifted apart.
    progress = np.empty(n)
    for i in range(n):
        lift = run_of[i] * big
        if i == 0:
            top, bottom = phi[i] + lift, phi[i] - lift
        else:
            top, bottom = nan_max(phi[i] + lift, top), nan_min(phi[i] - lift, bottom)
        progress[i] = (top - bottom) - 2.0 * lift
    parts = np.empty(R, np.intp)
    rise = spread[0]
    for j in range(R):
        parts[j] = int(max(1.0, np.ceil(spread[j] / max_turn_deg - 1e-12)))
        rise = nan_max(spread[j], rise)
    rise = rise + 1.0
    targets = np.empty(parts.sum() - R)
    at = 0
    for j in range(R):
        for step in range(1, parts[j]):
            targets[at] = spread[j] * step / parts[j] + j * rise
            at += 1
    key = np.empty(n)
    for i in range(n):
        key[i] = progress[i] + run_of[i] * rise
    starts = np.unique(np.concatenate((first, searchsorted_left(key, targets))))
    ends = np.empty_like(starts)
    ends[:-1] = starts[1:]
    ends[-1] = n
    again = []
    for p in range(starts.size):
        if _spread(phi, starts[p], ends[p]) > max_turn_deg and ends[p] - starts[p] >= 2:
            again.append(p)
    if len(again) == 0:
        return starts, ends
    extra = [(0, 0)]
    extra.pop()
    for p in again:
        _split(phi, starts[p], ends[p], max_turn_deg, extra)
    lo = np.empty(starts.size - len(again) + len(extra), np.intp)
    hi = np.empty_like(lo)
    at = 0
    skip = 0
    for p in range(starts.size):
        if skip < len(again) and again[skip] == p:
            skip += 1
            continue
        lo[at], hi[at] = starts[p], ends[p]
        at += 1
    for e in extra:
        lo[at], hi[at] = e
        at += 1
    order = np.argsort(lo, kind="mergesort")
    return lo[order], hi[order]


@jit
def pieces(q, a, b, run_ring, th, max_turn_deg):  # type: ignore[no-untyped-def]
    """Steps 3 and the fits' moments from the chords' angles ``th``: the pieces' sample
    ranges [pa, pb) and rings, 2 c_xy and c_xx - c_yy of each (for its arctan2), the pieces'
    centroids (R, 2) about the mean c0 of all samples, and c0."""
    n, R = th.size, a.size
    phi = np.empty(n)  # np.degrees(regions._unwrap(th))
    correction = 0.0
    for i in range(n):
        if i > 0:
            d = th[i] - th[i - 1]
            if abs(d) >= math.pi:
                dmod = _mod(d + math.pi, _TWO_PI) - math.pi
                if dmod == -math.pi and d > 0:
                    dmod = math.pi
                correction += dmod - d
            phi[i] = (th[i] + correction) * _DEG
        else:
            phi[i] = th[i] * _DEG
    count = b - a
    first = np.empty(R, np.intp)
    at = 0
    for j in range(R):
        first[j] = at
        at += count[j]
    lo, hi = split_runs(phi, first, count, max_turn_deg)
    P = lo.size
    pa, pb, ring = np.empty(P, np.intp), np.empty(P, np.intp), np.empty(P, np.intp)
    j = 0
    for p in range(P):
        while j + 1 < R and first[j + 1] <= lo[p]:
            j += 1
        pa[p], pb[p], ring[p] = lo[p] + a[j] - first[j], hi[p] + a[j] - first[j], run_ring[j]
    # regions._fit_segments: the mean, then prefix sums of the centred moments, in order.
    N = q.shape[0]
    c0 = np.empty(2)
    for c in range(2):
        total = q[0, c]
        for i in range(1, N):
            total += q[i, c]
        c0[c] = total / N
    sums = np.zeros((5, N + 1))
    for i in range(N):
        x, y = q[i, 0] - c0[0], q[i, 1] - c0[1]
        terms = (x, y, x * x, y * y, x * y)
        for m in range(5):
            sums[m, i + 1] = terms[m] if i == 0 else sums[m, i] + terms[m]
    cxy2, cxx_cyy = np.empty(P), np.empty(P)
    centre = np.empty((P, 2))
    for p in range(P):
        s, e = pa[p], pb[p]
        cnt = float(e - s)
        mx, my = (sums[0, e] - sums[0, s]) / cnt, (sums[1, e] - sums[1, s]) / cnt
        cxx = (sums[2, e] - sums[2, s]) / cnt - mx * mx
        cyy = (sums[3, e] - sums[3, s]) / cnt - my * my
        cxy = (sums[4, e] - sums[4, s]) / cnt - mx * my
        cxy2[p], cxx_cyy[p] = 2.0 * cxy, cxx - cyy
        centre[p, 0], centre[p, 1] = mx, my
    return pa, pb, ring, cxy2, cxx_cyy, centre, c0


@jit
def segments(q, pa, pb, ring, k, twice_theta, centre, c0):  # type: ignore[no-untyped-def]
    """The rest of ``regions._fit_segments`` from the pieces' 2 theta, and what
    ``regions._normal_error`` computes before its arctan2: (start, end, direction, length,
    the (y, x) of each piece sample's two one-sided chords against its direction, all those
    ahead then all those back, 0 where the piece has no sample that way, the offsets' bins,
    and each sample's flat bin key)."""
    P = pa.size
    start, end, d = np.empty((P, 2)), np.empty((P, 2)), np.empty((P, 2))
    length = np.empty(P)
    total = 0
    for p in range(P):
        total += pb[p] - pa[p]
    dev_y, dev_x = np.zeros(2 * total), np.zeros(2 * total)  # ahead, then back (0: none)
    key = np.empty(total, np.intp)
    offset = np.full((P, ERROR_BINS), -1.0)
    at = 0
    for p in range(P):
        theta = 0.5 * twice_theta[p]
        d0, d1 = math.cos(theta), math.sin(theta)
        s, e = pa[p], pb[p]
        f0, f1 = q[s, 0] - c0[0], q[s, 1] - c0[1]
        l0, l1 = q[e - 1, 0] - c0[0], q[e - 1, 1] - c0[1]
        if (l0 - f0) * d0 + (l1 - f1) * d1 < 0:
            d0, d1 = d0 * -1.0, d1 * -1.0
        mx, my = centre[p, 0], centre[p, 1]
        u0 = (f0 - mx) * d0 + (f1 - my) * d1
        u1 = (l0 - mx) * d0 + (l1 - my) * d1
        sx, sy = (c0[0] + mx) + u0 * d0, (c0[1] + my) + u0 * d1
        ex, ey = (c0[0] + mx) + u1 * d0, (c0[1] + my) + u1 * d1
        start[p, 0], start[p, 1], end[p, 0], end[p, 1] = sx, sy, ex, ey
        d[p, 0], d[p, 1] = d0, d1
        length[p] = (ex - sx) * d0 + (ey - sy) * d1
        scale = nan_max(length[p], 1e-12)
        kp = k[ring[p]]
        for i in range(s, e):
            ahead, back = min(i + kp, e - 1), max(i - kp, s)
            if ahead > i:
                ch0, ch1 = q[ahead, 0] - q[i, 0], q[ahead, 1] - q[i, 1]
                dev_y[at] = d0 * ch1 - d1 * ch0
                dev_x[at] = d0 * ch0 + d1 * ch1
            if back < i:
                ch0, ch1 = q[i, 0] - q[back, 0], q[i, 1] - q[back, 1]
                dev_y[total + at] = d0 * ch1 - d1 * ch0
                dev_x[total + at] = d0 * ch0 + d1 * ch1
            r0, r1 = q[i, 0] - sx, q[i, 1] - sy
            u = r0 * d0 + r1 * d1
            off = abs(d0 * r1 - d1 * r0)
            at_bin = u / scale * ERROR_BINS
            # astype(intp) as x86 does it: nan and |x| >= 2**63 become the lowest int (0 here)
            b = int(at_bin) if -_INT_RANGE <= at_bin < _INT_RANGE else 0
            b = min(max(b, 0), ERROR_BINS - 1)
            key[at] = b
            offset[p, b] = nan_max(off, offset[p, b])
            at += 1
    _fill_empty_bins(offset)
    return start, end, d, length, dev_y, dev_x, offset, key


@jit
def _fill_empty_bins(per_bin):  # type: ignore[no-untyped-def]
    """An empty bin (still -1) takes its row's maximum (at least 0)."""
    for p in range(per_bin.shape[0]):
        whole = per_bin[p, 0]
        for j in range(1, per_bin.shape[1]):
            whole = nan_max(per_bin[p, j], whole)
        for j in range(per_bin.shape[1]):
            if per_bin[p, j] < 0:
                per_bin[p, j] = nan_max(whole, 0.0)


@jit
def normal_errors(start, end, d, length, offset, key, dev, pa, pb, ring, min_region_mm):  # type: ignore[no-untyped-def]
    """The normal error bins from the deviations' radians ``dev`` (the samples of the pieces
    [pa, pb), in order, those ahead then those back: the larger counts), then the pieces at
    least ``min_region_mm`` long: (start, end, normal, length, normal_error_deg, offset_mm,
    ring, how many were dropped)."""
    P = start.shape[0]
    total = key.size
    error = np.full((P, ERROR_BINS), -1.0)
    at = 0
    for p in range(P):
        for _ in range(pa[p], pb[p]):
            v = nan_max(nan_max(0.0, abs(dev[at] * _DEG)), abs(dev[total + at] * _DEG))
            error[p, key[at]] = nan_max(v, error[p, key[at]])
            at += 1
    _fill_empty_bins(error)
    kept = 0
    for p in range(P):
        kept += length[p] >= min_region_mm
    out_start, out_end, normal = np.empty((kept, 2)), np.empty((kept, 2)), np.empty((kept, 2))
    out_length, out_ring = np.empty(kept), np.empty(kept, np.intp)
    out_error, out_offset = np.empty((kept, ERROR_BINS)), np.empty((kept, ERROR_BINS))
    at = 0
    for p in range(P):
        if not length[p] >= min_region_mm:
            continue
        out_start[at], out_end[at] = start[p], end[p]
        normal[at, 0], normal[at, 1] = d[p, 1] * -1.0, d[p, 0] * 1.0  # (-d_y, d_x)
        out_length[at], out_ring[at] = length[p], ring[p]
        out_error[at], out_offset[at] = error[p], offset[p]
        at += 1
    return out_start, out_end, normal, out_length, out_error, out_offset, out_ring, P - kept


def warm_up() -> None:
    """Compile, or read from numba's cache, every kernel (calls on empty inputs of the
    production dtypes)."""
    f2, f1, i1 = np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.intp)
    resample(f2, i1, 0.5)
    resample_bend(f2, i1, 0.5, 1.5)
    runs(f2, i1, i1, i1, f1, 5.0)
    pieces(np.zeros((1, 2)), i1, i1, i1, f1, 30.0)
    segments(f2, i1, i1, i1, i1, f1, f2, np.zeros(2))
    normal_errors(f2, f2, f2, f1, np.zeros((0, ERROR_BINS)), i1, f1, i1, i1, i1, 5.0)

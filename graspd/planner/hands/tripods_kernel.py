"""The numpy code around the Barrett Hand's wrist search compiled with numba (optional): the
sample runs (``tripods.orientation_runs``) and the rejection reasons (``tripods.diagnose``).

Both run on every plan next to the compiled search (``tripod_kernel``), ~0.5 ms each in
numpy, bound by the calls. Same results, bit for bit: the same operations in the same order,
numpy's floored ``np.mod`` and half-to-even ``np.round``, a stable sort. The one thing not
repeated here is numpy's ``arctan2`` and ``arccos``: its own vector routines differ from the C
library's in the last bit in ~7% and ~10% of points, which moves the windows' ends and the pole
samples by as much (on the bundled samples' rows, 387 of 3362 window ends and 1780 of 50546
samples' t or t_eval, though no run gains or loses a sample; diagnose's reasons and
orientations stay the same there with the C library's spreads). So those angles are numpy's,
computed between two kernels.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.hands.base import Reason
from graspd.planner.hands.tripod_kernel import (
    HB_CONE_COS,
    HB_CONE_ON,
    HB_D_HI,
    HB_D_LO,
    HB_ETA,
    HB_PHI_HI,
    HB_PHI_LO,
    HB_W,
    bounds_array,
    cone_cos_min,
    cos_sin,
)
from graspd.planner.hands.tripods import (
    TWO_PI,
    WINDOW_MARGIN_RAD,
    HandBounds,
    TripodEvaluator,
    TripodRows,
    _finite,
    _pole_offsets,
)
from graspd.planner.jit import jit, jit_inline, nan_max, nan_min
from graspd.planner.optimize import IntArray, Segments
from graspd.planner.quality import Array

# The diagnosis's reason codes, in the order diagnose tries the bounds (1 + the reach slack's
# row for the reach bounds).
REASONS = (Reason.SAME_SIDE, Reason.SPREAD, Reason.EXTENSION_LOW, Reason.EXTENSION_HIGH,
           Reason.CONE)
BIG = float(np.finfo(float).max)
# The angles orientation_runs takes from numpy: atan2 rows, then arccos rows (``_angle_args``).
ANG_A, ANG_B, ANG_POLE, ANG_POLE_DZ, ANG_THUMB = range(5)
ACOS_A, ACOS_B, ACOS_THUMB, ACOS_FINGERS = range(4)


@jit_inline
def _npmod(a: float, b: float) -> float:
    """np.mod of floats (npy_divmod): the remainder with the sign of b."""
    if b > 0 and abs(a) < b:  # fmod, exactly, where it is a or a - b (both exact)
        mod = a
    elif 0 < b <= a < 2 * b:
        mod = a - b
    else:
        mod = np.fmod(a, b)
    if b == 0.0:
        return mod
    if mod != 0.0:
        if (b < 0) != (mod < 0):
            mod += b
    else:
        mod = math.copysign(0.0, b)
    return mod


@jit_inline
def _clip1(x: float) -> float:
    """np.clip(x, -1, 1), nan kept."""
    return nan_min(nan_max(x, -1.0), 1.0)


@jit_inline
def _fin(x: float) -> float:
    """``tripods._finite`` of one value."""
    return -math.inf if x != x else min(max(x, -BIG), BIG)


@jit_inline
def _argmax(x) -> int:  # type: ignore[no-untyped-def]
    """np.argmax: the first maximum, or the first nan."""
    best = 0
    for j in range(x.size):
        if x[j] != x[j]:
            return j
        if x[j] > x[best]:
            best = j
    return best


# -- orientation_runs ---------------------------------------------------------------------


@jit
def _angle_args(rel, c3, ca, cb, nrm, half, cone_cos):  # type: ignore[no-untyped-def]
    """The arguments of orientation_runs's atan2s (Y, X: finger contacts a and b, the pole as
    pole_samples and as _pole_dead_zone compute it, the thumb's normal) and arccos (the arcs
    of a and b, the thumb's cone, the fingers' cones), per row."""
    P = rel.shape[1]
    Y, X, A = np.empty((5, P)), np.empty((5, P)), np.empty((4, P))
    ct = np.empty(P)
    for i in range(P):
        rax, ray, rbx, rby = rel[0, i], rel[1, i], rel[2, i], rel[3, i]
        Y[ANG_A, i], X[ANG_A, i] = ray, rax
        Y[ANG_B, i], X[ANG_B, i] = rby, rbx
        X[ANG_POLE, i] = (ca[i, 0] + cb[i, 0]) / 2 - c3[i, 0]
        Y[ANG_POLE, i] = (ca[i, 1] + cb[i, 1]) / 2 - c3[i, 1]
        X[ANG_POLE_DZ, i], Y[ANG_POLE_DZ, i] = 0.5 * (rax + rbx), 0.5 * (ray + rby)
        Y[ANG_THUMB, i], X[ANG_THUMB, i] = nrm[5, i], nrm[4, i]
        A[ACOS_A, i] = nan_min(half / math.hypot(rax, ray), 1.0)
        A[ACOS_B, i] = nan_min(half / math.hypot(rbx, rby), 1.0)
        ct[i] = cone_cos / math.hypot(nrm[4, i], nrm[5, i])
        A[ACOS_THUMB, i] = _clip1(ct[i])
        na, nb = math.hypot(nrm[0, i], nrm[1, i]), math.hypot(nrm[2, i], nrm[3, i])
        A[ACOS_FINGERS, i] = _clip1(cone_cos / nan_max(na, nb))
    return Y, X, A, ct


@jit
def _arc_meet(lo1: float, len1: float, lo2: float, len2: float) -> tuple[float, float, bool]:
    """``tripods._arc_meet`` of one pair of arcs."""
    s = lo1 + _npmod(lo2 - lo1, TWO_PI)
    e1 = lo1 + len1
    a_hi = nan_min(e1, s + len2)
    a_ok = s < a_hi
    b_hi = nan_min(e1, s + len2 - TWO_PI)
    b_ok = lo1 < b_hi
    return (lo1 if b_ok else s), (a_hi if a_ok else b_hi), (a_ok or b_ok)


@jit
def _pole_dead_zone(rel, i, which, pole_dz, w, d_hi):  # type: ignore[no-untyped-def]
    """``tripods._pole_dead_zone`` of row ``i``'s pole ``which``."""
    rax, ray, rbx, rby = rel[0, i], rel[1, i], rel[2, i], rel[3, i]
    mx, my = 0.5 * (rax + rbx), 0.5 * (ray + rby)
    pole = pole_dz[i] + math.pi * which
    c, s = math.cos(pole), math.sin(pole)
    A = abs(ray * c - rax * s) - w / 2
    hp = abs((rax - rbx) * c + (ray - rby) * s)
    L = nan_max(math.hypot(rax, ray), math.hypot(rbx, rby))
    Lh = math.hypot(rax - rbx, ray - rby)
    Ld = 2.0 * math.hypot(mx, my)
    B = A * Lh + L * hp + d_hi * Ld
    qa = L * Lh
    disc = math.sqrt(nan_max(B * B - 4.0 * qa * A * hp, 0.0))
    root = 2.0 * A * hp / (B + disc)
    ok = (A > 0) and (hp > 0) and math.isfinite(root)
    return root * (1.0 - 1e-6) if ok else 0.0


@jit
def _grid(N):  # type: ignore[no-untyped-def]
    """The periodic grid -pi + 2 pi i / N, as numpy computes it."""
    tg = np.empty(N)
    for i in range(N):
        tg[i] = -math.pi + TWO_PI * i / N
    return tg


@jit
def _runs(rel, pole, pole_dz, prob, lo, hi, w, d_hi, off, N, h):  # type: ignore[no-untyped-def]
    """``tripods._runs``: (start, stop, t, t_eval, dead) of the open runs over [lo, hi]."""
    G = prob.size
    tg = _grid(N)
    i0, i1 = np.empty(G, dtype=np.int64), np.empty(G, dtype=np.int64)
    r0, r1 = np.empty(G), np.empty(G)
    n_grid = np.zeros(G, dtype=np.int64)
    for g in range(G):
        i0[g] = math.floor((lo[g] - 2 * h + math.pi) / h)
        i1[g] = math.ceil((hi[g] + 2 * h + math.pi) / h)
        n_grid[g] = max(i1[g] - i0[g] + 1, 0)
        r0[g] = tg[i0[g] % N] + TWO_PI * (i0[g] // N)
        r1[g] = tg[i1[g] % N] + TWO_PI * (i1[g] // N)
    # The pole offsets' ranks by size, and the one two steps farther out.
    K = off.size
    mag = np.abs(off)
    inner = np.unique(mag)
    rank = np.searchsorted(inner, mag)
    n_in = inner.size
    outer2 = np.empty(K)
    for j in range(K):
        outer2[j] = inner[min(rank[j] + 2, n_in - 1)]
    reach = mag.max()
    poles, near = np.empty((G, 2)), np.empty((G, 2))
    zone = np.zeros((G, 2))
    pair = np.zeros((G, 2), dtype=np.bool_)
    n_pairs = 0
    for g in range(G):
        poles[g, 0] = pole[prob[g]]
        poles[g, 1] = pole[prob[g]] + math.pi
        centre = 0.5 * (r0[g] + r1[g])
        for q in range(2):
            near[g, q] = poles[g, q] + TWO_PI * np.rint((centre - poles[g, q]) / TWO_PI)
            if near[g, q] + reach >= r0[g] and near[g, q] - reach <= r1[g]:
                pair[g, q] = True
                n_pairs += 1
                zone[g, q] = _pole_dead_zone(rel, prob[g], q, pole_dz, w, d_hi)
    # The samples in numpy's order (every run's grid, then the pole samples pair by pair),
    # then each run's stably sorted by numpy's key.
    cap = n_grid.sum() + n_pairs * K
    seg_of = np.empty(cap, dtype=np.int64)
    t, t_eval = np.empty(cap), np.empty(cap)
    at = 0
    for g in range(G):
        gi, turn = i0[g] % N, i0[g] // N  # grid point i0 + col is tg[gi] + 2 pi turn
        for _ in range(n_grid[g]):
            seg_of[at] = g
            t_eval[at] = tg[gi]
            t[at] = t_eval[at] + TWO_PI * turn
            at += 1
            gi += 1
            if gi == N:
                gi, turn = 0, turn + 1
    pole_at = np.zeros(G + 1, dtype=np.int64)  # run g's pole samples: [pole_at[g], [g + 1])
    for g in range(G):
        pole_at[g] = at
        for q in range(2):
            if not pair[g, q]:
                continue
            shift = near[g, q] - poles[g, q]
            for j in range(K):
                if outer2[j] <= zone[g, q] and rank[j] + 2 < n_in:
                    continue  # deep in the dead zone
                ex = poles[g, q] + off[j]
                pt = ex + shift
                if pt >= r0[g] and pt <= r1[g]:
                    seg_of[at] = g
                    t[at] = pt
                    t_eval[at] = -math.pi + _npmod(ex + math.pi, TWO_PI)
                    at += 1
    pole_at[G] = at
    T = at
    key = np.empty(T)
    for k in range(T):
        key[k] = seg_of[k] * 8.0 + (t[k] - r0[seg_of[k]])
    order = _run_order(key, n_grid, pole_at)
    t, t_eval, seg_of = t[order], t_eval[order], seg_of[order]
    counts = np.zeros(G, dtype=np.int64)
    for k in range(T):
        counts[seg_of[k]] += 1
    stop = np.cumsum(counts)
    start = stop - counts
    in_zone = np.zeros(T, dtype=np.bool_)
    for k in range(T):
        s = seg_of[k]
        in_zone[k] = (abs(t[k] - near[s, 0]) <= zone[s, 0]) or (abs(t[k] - near[s, 1])
                                                                 <= zone[s, 1])
    last = np.zeros(T, dtype=np.bool_)
    for g in range(G):
        if counts[g] > 0:
            last[stop[g] - 1] = True
    dead = np.zeros(T, dtype=np.bool_)
    for k in range(T - 1):
        dead[k] = in_zone[k] and in_zone[k + 1] and not last[k]
    return start, stop, t, t_eval, dead


@jit
def _run_order(key, n_grid, pole_at):  # type: ignore[no-untyped-def]
    """np.argsort(key, kind="stable") of the samples of ``_runs``, run by run when the runs'
    keys do not overlap (as the keys make them), else over all of them.

    A run's samples, in order of index, are its grid samples (sorted, or all of the run is
    sorted by insertion) and then its pole samples (sorted by insertion), merged with the
    grid sample first of equal keys."""
    T = key.size
    order = np.empty(T, dtype=np.int64)
    pk, po = np.empty(T), np.empty(T, dtype=np.int64)  # one run's pole samples, sorted
    at, g_at = 0, 0
    prev_max = -math.inf
    for g in range(n_grid.size):
        lo, n_g, p0, n_p = at, n_grid[g], pole_at[g], pole_at[g + 1] - pole_at[g]
        g_sorted = True
        for c in range(1, n_g):
            if not key[g_at + c - 1] <= key[g_at + c]:
                g_sorted = False
        if g_sorted:
            for c in range(n_p):
                pk[c], po[c] = key[p0 + c], p0 + c
            _insertion(pk, po, 0, n_p)
            i, j = 0, 0
            while i < n_g or j < n_p:
                if j == n_p or (i < n_g and key[g_at + i] <= pk[j]):
                    order[at] = g_at + i
                    i += 1
                else:
                    order[at] = po[j]
                    j += 1
                at += 1
        else:
            for c in range(n_g):
                order[at + c] = g_at + c
            for c in range(n_p):
                order[at + n_g + c] = p0 + c
            at += n_g + n_p
            lk = key[order[lo:at]]
            _insertion(lk, order, lo, at)  # lk is indexed from lo
        g_at += n_g
        if at > lo:
            if not key[order[lo]] > prev_max:
                return np.argsort(key, kind="mergesort")
            prev_max = key[order[at - 1]]
    return order


@jit
def _insertion(keys, idx, lo, hi):  # type: ignore[no-untyped-def]
    """Stable insertion sort of idx[lo:hi] by keys (keys[0] belongs to idx[lo])."""
    for u in range(lo + 1, hi):
        v, kv, ov = u, keys[u - lo], idx[u]
        while v > lo and keys[v - 1 - lo] > kv:
            keys[v - lo], idx[v] = keys[v - 1 - lo], idx[v - 1]
            v -= 1
        keys[v - lo], idx[v] = kv, ov


@jit
def _full_runs(pole, full, off, N):  # type: ignore[no-untyped-def]
    """``optimize.full_segments`` over the whole circle with ``pole_samples`` of rows
    ``full``: their samples, row after row."""
    lo, hi = -math.pi, math.pi
    span = hi - lo
    tg = np.empty(N)
    for i in range(N):
        tg[i] = lo + span * i / N
    K = off.size
    n = N + 2 * K
    t = np.empty(full.size * n)
    row = np.empty(n)
    for f in range(full.size):
        row[:N] = tg
        for q in range(2):
            base = pole[full[f]] if q == 0 else pole[full[f]] + math.pi
            for j in range(K):
                row[N + q * K + j] = lo + _npmod(base + off[j] - lo, span)
        t[f * n:(f + 1) * n] = np.sort(row)
    return t, n


@jit
def runs_kernel(rel, alpha, ang, acs, ct, off, w, d_hi, cone_cos, cone_on, step, N, h):  # type: ignore[no-untyped-def]
    """``tripods.orientation_runs`` from the numpy angles ``ang`` (atan2) and ``acs``
    (arccos, of ``_angle_args``): the Segments' fields."""
    P = rel.shape[1]
    m = WINDOW_MARGIN_RAD
    xlo, xhi = np.empty(P), np.empty(P)
    x_ok = np.empty(P, dtype=np.bool_)
    for i in range(P):
        ha, hb = acs[ACOS_A, i], acs[ACOS_B, i]
        xlo[i], xhi[i], x_ok[i] = _arc_meet(ang[ANG_A, i] - math.pi / 2 - ha - m, 2 * ha + 2 * m,
                                            ang[ANG_B, i] + math.pi / 2 - hb - m, 2 * hb + 2 * m)
        x_ok[i] = x_ok[i] and ha > 0 and hb > 0
    pole, pole_dz = ang[ANG_POLE], ang[ANG_POLE_DZ]
    wide = np.zeros(P, dtype=np.bool_)  # no cone bound: rows whose runs are the whole circle
    if cone_on:
        lo, hi = np.empty(P), np.empty(P)
        ok = np.zeros(P, dtype=np.bool_)
        for i in range(P):
            ht = acs[ACOS_THUMB, i]
            tlo, tlen = ang[ANG_THUMB, i] - ht - m, 2 * ht + 2 * m
            lo1, hi1, ok1 = _arc_meet(tlo, tlen, xlo[i], xhi[i] - xlo[i])
            lo2, hi2, ok2 = _arc_meet(tlo, tlen, xlo[i] + math.pi, xhi[i] - xlo[i])
            lo_i = lo1 if ok1 else lo2
            hi_i = hi2 if ok2 else hi1
            if ok1 and ok2:
                lo_i, hi_i = nan_min(lo1, lo2), nan_max(hi1, hi2)
            hf = acs[ACOS_FINGERS, i] + m
            bis = 0.5 * (alpha[0, i] + alpha[1, i])
            bis += math.pi * np.rint((tlo + 0.5 * tlen - bis) / math.pi)
            lo[i], hi[i] = nan_max(lo_i, bis - hf), nan_min(hi_i, bis + hf)
            ok[i] = x_ok[i] and ct[i] < 1 and (ok1 or ok2) and lo[i] < hi[i]
        keep = np.nonzero(ok)[0]
        prob, win_lo, win_hi = keep, lo[keep], hi[keep]
    else:
        for i in range(P):
            wide[i] = x_ok[i] and xhi[i] - xlo[i] + 6 * h >= math.pi
        two = np.nonzero(x_ok & ~wide)[0]
        prob = np.concatenate((two, two))
        win_lo = np.concatenate((xlo[two], xlo[two] + math.pi))
        win_hi = np.concatenate((xhi[two], xhi[two] + math.pi))
    G = prob.size
    start, stop, t, t_eval, dead = _runs(rel, pole, pole_dz, prob, win_lo, win_hi, w, d_hi,
                                         off, N, h)
    inf = np.full(G, math.inf)
    periodic = np.zeros(G, dtype=np.bool_)
    if cone_on:
        return prob, start, stop, periodic, win_lo, win_hi, -inf, inf, t, t_eval, dead
    full = np.nonzero(wide)[0]
    if full.size == 0:
        return prob, start, stop, periodic, win_lo, win_hi, -inf, inf, t, t_eval, dead
    # The whole-circle runs after the open ones (optimize.join_segments).
    ft, n = _full_runs(pole, full, off, N)
    F = full.size
    fstart = t.size + np.arange(F) * n
    finf = np.full(F, math.inf)
    return (np.concatenate((prob, full)), np.concatenate((start, fstart)),
            np.concatenate((stop, fstart + n)),
            np.concatenate((periodic, np.ones(F, dtype=np.bool_))),
            np.concatenate((win_lo, -finf)), np.concatenate((win_hi, finf)),
            np.concatenate((-inf, -finf)), np.concatenate((inf, finf)),
            np.concatenate((t, ft)), np.concatenate((t_eval, ft)),
            np.concatenate((dead, np.zeros(ft.size, dtype=np.bool_))))


def orientation_runs(rows: TripodRows, bounds: HandBounds, step: float
                     ) -> tuple[Segments, float]:
    """``tripods.orientation_runs``, compiled (its atan2s and arccoss by numpy)."""
    N = max(3, math.ceil(TWO_PI / step))
    h = TWO_PI / N
    cone_cos = rows.cone_cos
    Y, X, A, ct = _angle_args(rows.rel, np.ascontiguousarray(rows.c3),
                              np.ascontiguousarray(rows.ca), np.ascontiguousarray(rows.cb),
                              rows.nrm, bounds.w / 2, 0.0 if cone_cos is None else cone_cos)
    with np.errstate(invalid="ignore"):
        ang, acs = np.arctan2(Y, X), np.arccos(A)
    f = runs_kernel(rows.rel, np.ascontiguousarray(rows.alpha), ang, acs, ct,
                    _pole_offsets(step), bounds.w, bounds.d_hi,
                    0.0 if cone_cos is None else cone_cos, cone_cos is not None, step, N, h)
    return Segments(problem=f[0], start=f[1], stop=f[2], periodic=f[3], win_lo=f[4],
                    win_hi=f[5], clip_lo=f[6], clip_hi=f[7], t=f[8], t_eval=f[9],
                    dead=f[10]), h


# -- diagnose -------------------------------------------------------------------------------


@jit_inline
def _offsets(rel, i, c, s):  # type: ignore[no-untyped-def]
    """The finger contacts' offsets (c - c3) . v and positions (c - c3) . u."""
    rax, ray, rbx, rby = rel[0, i], rel[1, i], rel[2, i], rel[3, i]
    return ray * c - rax * s, rby * c - rbx * s, rax * c + ray * s, rbx * c + rby * s


@jit_inline
def _sides(aa: float, ab: float) -> bool:
    return nan_max(aa, ab) > 0 and nan_min(aa, ab) < 0


@jit_inline
def _fingers(aa, ab, pa, pb):  # type: ignore[no-untyped-def]
    """``TripodEvaluator.solved``'s finger assignment: f1, a1, a2, p1, h."""
    if aa >= ab:
        return True, aa, -ab, pa, pa - pb
    return False, ab, -aa, pb, pb - pa


@jit
def _grid_cos_sin(N):  # type: ignore[no-untyped-def]
    tg = _grid(N)
    cs, sn = np.empty(N), np.empty(N)
    for j in range(N):
        cs[j], sn[j] = math.cos(tg[j]), math.sin(tg[j])
    return cs, sn


@jit
def diagnose_spreads(rel, ids, N):  # type: ignore[no-untyped-def]
    """The spread's sine and cosine at every (row, grid point) where the finger contacts lie
    on opposite sides of the thumb axis, row-major (for numpy's atan2)."""
    cs, sn = _grid_cos_sin(N)
    sp, cp = np.empty(ids.size * N), np.empty(ids.size * N)
    k = 0
    for r in range(ids.size):
        for j in range(N):
            aa, ab, pa, pb = _offsets(rel, ids[r], cs[j], sn[j])
            if _sides(aa, ab):
                _, a1, a2, _, h = _fingers(aa, ab, pa, pb)
                diff = a1 - a2
                hyp = math.hypot(diff, h)
                sp[k], cp[k] = abs(diff) / hyp, (h if diff >= 0 else -h) / hyp
                k += 1
    return sp[:k], cp[:k]


@jit
def diagnose_kernel(rel, ncs, hb, ids, N, sp, cp, phi, where):  # type: ignore[no-untyped-def]
    """``tripods._diagnose`` from ``diagnose_spreads`` and the spreads ``phi`` (numpy's atan2):
    per row the reason's code (into REASONS), the closest orientation (nan unless ``where``)
    and, where the reach came closest at a point with no solve (every reach slack nan), that
    grid point (-1 elsewhere: the reach's worst bound there is numpy's to find)."""
    n = ids.size
    tg = _grid(N)
    cs, sn = _grid_cos_sin(N)
    half, eta = hb[HB_W] / 2, hb[HB_ETA]
    code = np.empty(n, dtype=np.int64)
    near = np.full(n, np.nan)
    fresh = np.full(n, -1, dtype=np.int64)
    side_v, cone_v, reach_v = np.empty(N), np.empty(N), np.empty(N)
    reach_at = np.empty((3, N))
    side_ok = np.empty(N, dtype=np.bool_)
    k = 0
    for r in range(n):
        i = ids[r]
        any_side, any_reach = False, False
        for j in range(N):
            c, s = cs[j], sn[j]
            aa, ab, pa, pb = _offsets(rel, i, c, s)
            if where:
                side_v[j] = nan_min(nan_max(aa, ab), -nan_min(aa, ab)) / eta
            reach_v[j], cone_v[j] = -math.inf, -math.inf
            side_ok[j] = _sides(aa, ab)
            if not side_ok[j]:
                continue
            any_side = True
            f1, a1, a2, p1, _ = _fingers(aa, ab, pa, pb)
            ph = phi[k]
            d0 = (a1 - half) / sp[k]
            d1 = (a2 - half) / sp[k]
            d2 = p1 - d0 * cp[k]
            k += 1
            s0 = _fin(nan_min(ph - hb[HB_PHI_LO], hb[HB_PHI_HI] - ph))
            s1 = _fin((nan_min(nan_min(d0, d1), d2) - hb[HB_D_LO]) / eta)
            s2 = _fin((hb[HB_D_HI] - nan_max(nan_max(d0, d1), d2)) / eta)
            reach_at[0, j], reach_at[1, j], reach_at[2, j] = s0, s1, s2
            reach_v[j] = min(min(s0, s1), s2)
            if reach_v[j] >= 0:
                any_reach = True
                if not where:
                    continue
                if hb[HB_CONE_ON] != 0.0:
                    cone_v[j] = _fin(cone_cos_min(ncs, i, f1, c, s, cp[k - 1], sp[k - 1])
                                     - hb[HB_CONE_COS])
                else:
                    cone_v[j] = 1.0
        b_reach = _argmax(reach_v)
        if not any_side:
            code[r] = 0
        elif not any_reach:
            if side_ok[b_reach]:  # the reach bound worst there (the first of equals)
                w = 0
                for q in range(1, 3):
                    if reach_at[q, b_reach] < reach_at[w, b_reach]:
                        w = q
                code[r] = 1 + w
            else:
                code[r] = 1
                fresh[r] = b_reach
        else:
            code[r] = 4
        if where:
            best = (_argmax(side_v) if not any_side else b_reach if not any_reach
                    else _argmax(cone_v))
            near[r] = tg[best]
    return code, near, fresh


def diagnose(ev: TripodEvaluator, ids: IntArray, step: float, where: bool
             ) -> tuple[Array, list[str]]:
    """``tripods._diagnose``, compiled (the spreads' atan2 by numpy). Call it with numpy's
    divide and invalid warnings off."""
    n = ids.size
    if n == 0:
        return np.zeros(0), []
    N = max(3, math.ceil(TWO_PI / step))
    sel = np.ascontiguousarray(ids, dtype=np.int64)
    sp, cp = diagnose_spreads(ev.rows.rel, sel, N)
    code, near, fresh = diagnose_kernel(ev.rows.rel, cos_sin(ev.rows.alpha),
                                        bounds_array(ev), sel, N, sp, cp, np.arctan2(sp, cp), where)
    redo = np.nonzero(fresh >= 0)[0]
    if redo.size:  # the numpy code's fresh solve where the reach came closest
        theta = -math.pi + TWO_PI * fresh[redo] / N
        at = _finite(ev.reach_slacks(ev.solution(ids[redo], theta)))
        code[redo] = 1 + np.argmin(at, axis=0)
    return near, [REASONS[c] for c in code.tolist()]


def warm_up() -> None:
    """Compile, or read from numba's cache, every kernel (a call on empty inputs)."""
    z, zi = np.zeros(0), np.zeros(0, dtype=np.int64)
    rows = np.zeros((6, 0))
    pts = np.zeros((0, 2))
    _angle_args(rows[:4], pts, pts, pts, rows, 1.0, 0.9)
    runs_kernel(rows[:4], rows[:3], rows[:5], rows[:4], z, np.zeros(3), 1.0, 1.0, 0.9, True,
                0.1, 63, 0.1)
    hb = np.zeros(9)
    sp, cp = diagnose_spreads(rows[:4], zi, 3)
    diagnose_kernel(rows[:4], rows[:6], hb, zi, 3, sp, cp, np.arctan2(sp, cp), True)

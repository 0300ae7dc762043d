"""Vectorised 1-D constrained minimisation: the wrist-orientation search of paper section 5.2.

Many independent problems (one per triplet and thumb choice) are solved together; each is
"minimise f(t) subject to s_c(t) > 0 for every constraint c" over an interval of t (periodic
for an orientation). ``slacks(ids, t)`` returns the (M, C) slacks and ``objective(ids, t)`` f
for problem ``ids[i]`` at ``t[i]``, for whole arrays, so every step below is one numpy call
over all problems at once (f is only asked for where every slack is > 0). The margin g is the
smallest slack.

1. A coarse grid of step ``step``.
2. Feasibility boundaries by root finding, constraint by constraint: wherever one slack
   changes sign between neighbouring grid points, that root is bisected and its feasible side
   kept (so bounds hold exactly). A feasible interval narrower than a grid cell whose two ends
   are roots of two different constraints (typical near the poles of the hand's solution,
   where the extensions sweep through their whole range within a fraction of a degree) shows
   up as such a root with every other slack positive there.
3. A feasible interval made by one slack bulging above zero between two grid points has no
   sign change on the grid: at every grid local maximum of g that is still <= 0, g is
   maximised by golden-section search on each of ``_RESCUE_SPLIT`` parts of the two
   neighbouring cells; a maximum > 0 is such an interval.
4. f is compared over all feasible grid points, roots and rescued points; the best is refined
   by golden-section search on each side of it up to its nearest grid sample or feasibility
   boundary (the extra samples keep a sliver resolved), infeasible points penalised.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
Function = Callable[[IntArray, Array], Array]

_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0
_RESCUE_SPLIT = 2  # sub-brackets searched around each grid peak of the margin
_RESCUE_TOL = 1e-7  # a bulge narrower than this (in t) is not looked for
_PENALTY_CAP = 1e6  # how far below feasibility the refinement's penalty still grades
_T_TOL = 1e-11  # absolute precision in t of boundaries and minima


@dataclass(frozen=True)
class SearchResult:
    """Per problem: whether a feasible t exists, the best one and its f (nan, inf if none)."""

    found: NDArray[np.bool_]
    t: Array
    f: Array


class _Problem:
    """Slacks with non-finite values as -inf, their minimum g, and f only where g > 0."""

    def __init__(self, slacks: Function, objective: Function) -> None:
        self._slacks, self._objective = slacks, objective

    def slacks(self, ids: IntArray, t: Array) -> Array:
        s = np.asarray(self._slacks(ids, t), dtype=float)
        return np.where(np.isfinite(s), s, -np.inf)

    def g(self, ids: IntArray, t: Array) -> Array:
        return np.asarray(np.min(self.slacks(ids, t), axis=-1))

    def f_where(self, ids: IntArray, t: Array, g: Array) -> Array:
        f = np.full(len(ids), np.inf)
        ok = np.nonzero(g > 0)[0]
        if ok.size:
            fo = self._objective(ids[ok], t[ok])
            f[ok] = np.where(np.isfinite(fo), fo, np.inf)
        return f

    def gf(self, ids: IntArray, t: Array) -> tuple[Array, Array]:
        g = self.g(ids, t)
        return g, self.f_where(ids, t, g)


def _golden_min(fun: Function, ids: IntArray, a: Array, b: Array, tol: float = _T_TOL
                ) -> Array:
    """Golden-section minimisation of fun on [a, b] for each problem; returns the argmin."""
    if ids.size == 0:
        return a.copy()
    width = float(np.max(b - a))
    iters = max(1, math.ceil(math.log(max(width, tol) / tol) / -math.log(_INV_PHI)))
    c = b - _INV_PHI * (b - a)
    d = a + _INV_PHI * (b - a)
    fc, fd = fun(ids, c), fun(ids, d)
    for _ in range(iters):
        left = fc < fd  # the minimum is in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        new = np.where(left, b - _INV_PHI * (b - a), a + _INV_PHI * (b - a))
        fn = fun(ids, new)
        d, fd, c, fc = (np.where(left, c, new), np.where(left, fc, fn),
                        np.where(left, new, d), np.where(left, fn, fd))
    return np.asarray(np.where(fc < fd, c, d))


def _bisect(value: Function, ids: IntArray, t_in: Array, t_out: Array) -> Array:
    """Root of ``value`` between ``t_in`` (value > 0) and ``t_out``; the > 0 side of it."""
    if ids.size == 0:
        return t_in.copy()
    width = float(np.max(np.abs(t_out - t_in)))
    for _ in range(max(1, math.ceil(math.log2(max(width, _T_TOL) / _T_TOL)))):
        mid = 0.5 * (t_in + t_out)
        ok = value(ids, mid) > 0
        t_in = np.where(ok, mid, t_in)
        t_out = np.where(ok, t_out, mid)
    return t_in


def minimise_feasible(slacks: Function, objective: Function, n_problems: int, lo: float,
                      hi: float, step: float, periodic: bool, extra: Array | None = None
                      ) -> SearchResult:
    """Minimise f subject to every slack > 0 over t in [lo, hi], ``n_problems`` at once.

    ``extra`` (P, K): more samples per problem, added to the grid (where the caller knows the
    slacks change fast, e.g. around a singularity).
    """
    pb = _Problem(slacks, objective)
    P = n_problems
    if P == 0:
        empty = np.zeros(0)
        return SearchResult(found=np.zeros(0, dtype=bool), t=empty, f=empty)
    span = hi - lo
    if periodic:
        N = max(3, math.ceil(span / step))
        tg = lo + span * np.arange(N) / N
        h = span / N
    else:
        N = max(1, math.ceil(span / step)) + 1
        tg = np.linspace(lo, hi, N)
        h = span / max(N - 1, 1)
    t_grid = np.broadcast_to(tg, (P, N))
    if extra is not None and extra.size:
        ex = np.asarray(extra, dtype=float).reshape(P, -1)
        ex = lo + np.mod(ex - lo, span) if periodic else np.clip(ex, lo, hi)
        t_grid = np.sort(np.concatenate([t_grid, ex], axis=1), axis=1)
    N = t_grid.shape[1]
    col = np.arange(N)
    if periodic:
        nxt, prv = np.roll(col, -1), np.roll(col, 1)
        t_next = np.concatenate([t_grid[:, 1:], t_grid[:, :1] + span], axis=1)
        t_prev = np.concatenate([t_grid[:, -1:] - span, t_grid[:, :-1]], axis=1)
    else:
        nxt, prv = np.minimum(col + 1, N - 1), np.maximum(col - 1, 0)
        t_next, t_prev = t_grid[:, nxt], t_grid[:, prv]
    ids_g = np.repeat(np.arange(P), N)
    S = pb.slacks(ids_g, t_grid.ravel()).reshape(P, N, -1)  # (P, N, C)
    g_grid = np.min(S, axis=-1)
    f_grid = pb.f_where(ids_g, t_grid.ravel(), g_grid.ravel()).reshape(P, N)

    # 2. Roots of every slack between neighbouring grid points.
    pos = S > 0
    rp, ri, rc = np.nonzero(pos != pos[:, nxt])
    inside = pos[rp, ri, rc]
    r_in = np.where(inside, t_grid[rp, ri], t_next[rp, ri])
    r_out = np.where(inside, t_next[rp, ri], t_grid[rp, ri])
    rows = np.arange(rp.size)
    t_root = _bisect(lambda i, t: pb.slacks(i, t)[rows, rc], rp, r_in, r_out)
    _, f_root = pb.gf(rp, t_root)

    # 3. Rescue intervals where one slack bulges above zero between grid points.
    gl, gr = g_grid[:, prv], g_grid[:, nxt]
    peak = (g_grid <= 0) & np.isfinite(g_grid) & (g_grid >= gl) & (g_grid >= gr)
    pp, pi = np.nonzero(peak)
    left, right = t_prev[pp, pi], t_next[pp, pi]
    edges = left[:, None] + (right - left)[:, None] * np.linspace(0.0, 1.0, _RESCUE_SPLIT + 1)
    pp = np.repeat(pp, _RESCUE_SPLIT)
    sub_lo, sub_hi = edges[:, :-1].ravel(), edges[:, 1:].ravel()
    t_peak = _golden_min(lambda i, t: -pb.g(i, t), pp, sub_lo, sub_hi, _RESCUE_TOL)
    g_peak, f_peak = pb.gf(pp, t_peak)
    # ... and the two ends of each rescued interval, where f is often least.
    res = np.nonzero(g_peak > 0)[0]
    e_ids = np.concatenate([pp[res], pp[res]])
    t_end = _bisect(pb.g, e_ids, np.concatenate([t_peak[res], t_peak[res]]),
                    np.concatenate([sub_lo[res], sub_hi[res]]))
    _, f_end = pb.gf(e_ids, t_end)

    # 4. Best over all feasible samples, then refine it.
    fp, fi = np.nonzero(g_grid > 0)
    cand_ids = np.concatenate([fp, rp, pp, e_ids])
    cand_t = np.concatenate([t_grid[fp, fi], t_root, t_peak, t_end])
    cand_f = np.concatenate([f_grid[fp, fi], f_root, f_peak, f_end])
    best_t, best_f = _best_per_problem(P, cand_ids, cand_t, cand_f)
    found = np.isfinite(best_f)
    fid = np.nonzero(found)[0]
    # Bracket: up to the nearest grid sample or feasibility boundary on each side.
    a, b = _neighbours(best_t[fid], fid, np.concatenate([ids_g, rp, e_ids]),
                       np.concatenate([t_grid.ravel(), t_root, t_end]), h)
    if not periodic:
        a, b = np.maximum(a, lo), np.minimum(b, hi)

    # An infeasible point scores above the best feasible one, more so the more infeasible it
    # is (relative to the best f, not a huge constant that would swamp -g in round-off).
    base = np.full(P, np.inf)
    base[fid] = np.abs(best_f[fid]) + 1.0

    def penalised(i: IntArray, t: Array) -> Array:
        g, f = pb.gf(i, t)
        return np.asarray(np.where(g > 0, f, base[i] + np.minimum(-g, _PENALTY_CAP)))

    # Each side of the best sample separately: f need not be unimodal across it.
    both = np.concatenate([fid, fid])
    t_ref = _golden_min(penalised, both, np.concatenate([a, best_t[fid]]),
                        np.concatenate([best_t[fid], b]))
    g_ref, f_ref = pb.gf(both, t_ref)
    f_ref = np.where(g_ref > 0, f_ref, np.inf)
    ref_t, ref_f = _best_per_problem(P, both, t_ref, f_ref)
    better = ref_f < best_f
    best_t[better], best_f[better] = ref_t[better], ref_f[better]
    return SearchResult(found=found, t=best_t, f=best_f)


def _neighbours(t: Array, ids: IntArray, all_ids: IntArray, all_t: Array, h: float
                ) -> tuple[Array, Array]:
    """The nearest sample below and above each ``t`` of problem ``ids`` (at most h away)."""
    order = np.lexsort((all_t, all_ids))
    key_ids, key_t = all_ids[order], all_t[order]
    # Position of (id, t) in the sorted samples: ids first, t within an id.
    start = np.searchsorted(key_ids, ids, side="left")
    stop = np.searchsorted(key_ids, ids, side="right")
    lo = np.full(t.size, -np.inf)
    hi = np.full(t.size, np.inf)
    for k in range(t.size):  # one searchsorted per found problem, on its own samples
        row = key_t[start[k]:stop[k]]
        j = np.searchsorted(row, t[k])
        below, above = row[:j][row[:j] < t[k]], row[j:][row[j:] > t[k]]
        lo[k] = below[-1] if below.size else -np.inf
        hi[k] = above[0] if above.size else np.inf
    return np.maximum(lo, t - h), np.minimum(hi, t + h)


def _best_per_problem(P: int, ids: IntArray, t: Array, f: Array) -> tuple[Array, Array]:
    """For each problem the t of its smallest f (nan, inf when it has no sample)."""
    best_t = np.full(P, np.nan)
    best_f = np.full(P, np.inf)
    if ids.size:
        order = np.lexsort((f, ids))
        first = order[np.r_[True, ids[order][1:] != ids[order][:-1]]]
        best_t[ids[first]] = t[first]
        best_f[ids[first]] = f[first]
    return best_t, best_f

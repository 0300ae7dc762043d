"""Vectorised 1-D constrained minimisation: the wrist-orientation search of paper section 5.2.

Many independent problems (one per triplet and thumb choice) are solved together; each is
"minimise f(t) subject to s_c(t) > 0 for every constraint c" over an interval of t (periodic
for an orientation). An ``Evaluate`` function returns the (C, M) slacks (non-finite ones as
-inf) and, when asked, f where every slack is > 0 (inf elsewhere) for problem ``ids[i]`` at
``t[i]``, for whole arrays, so every step below is one call over all problems at once; the
solvers below advance all of their rows by one step per call, and the roots and the rescues
share their calls, so the calls (each costs more than its arithmetic) stay few. The margin g
is the smallest slack.

Each problem is searched on one or more *segments*: runs of sorted samples (a coarse grid,
plus extra samples where the caller knows the slacks change fast), either periodic (the whole
circle) or open, with a *window* outside which the caller guarantees g <= 0 and *dead* cells
that hold no feasible point (from the caller's exact bounds, and its ``prune`` of cells from
the slacks at their ends), where no root or margin peak is looked for.

1. Slacks at every sample.
2. Feasibility boundaries by root finding, constraint by constraint: wherever one slack
   changes sign across a live cell, that root is found (bracketed, to ``_T_TOL``) and its
   feasible side kept (so bounds hold exactly). A feasible interval narrower than a cell
   whose two ends are roots of two different constraints (typical near the poles of the
   hand's solution, where the extensions sweep through their whole range within a fraction
   of a degree) shows up as such a root with every other slack positive there.
3. A feasible interval made by one slack bulging above zero inside a cell has no sign change
   there: around every sample local maximum of g that is still <= 0, g is maximised over its
   two cells (k-section, stopping at the first feasible point, or when every cell left is
   dead); a feasible point found is such an interval, and its two ends are roots of g.
4. f is compared over all feasible samples, roots and rescued points; the best is refined on
   each side of it up to its nearest sample or feasibility boundary (the extra samples keep
   a sliver resolved): wherever f drops below the best inside such a side, Brent's method
   finds that side's minimum (to the precision f can resolve, and to ``_T_TOL`` in a sharp
   valley), infeasible points penalised.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
Function = Callable[[IntArray, Array], Array]
Evaluate = Callable[[IntArray, Array, bool], tuple[Array, Array]]
# (problem, t at the start and the end of each cell, its width, slacks (C, n) at both ends)
# -> whether the cell provably holds no feasible point.
Prune = Callable[[IntArray, Array, Array, Array, Array, Array], BoolArray]

_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0
_RESCUE_TOL = 1e-7  # a bulge narrower than this (in t) is not looked for
_PENALTY_CAP = 1e6  # how far below feasibility the refinement's penalty still grades
_T_TOL = 1e-11  # absolute precision in t of feasibility boundaries
_BRENT_STEPS = 8  # Brent steps before a minimisation that still runs goes k-section
_PROBE_REL = 1e-6  # first look for descent this far (relative to the side) from the best


@dataclass(frozen=True)
class SearchResult:
    """Per problem: whether a feasible t exists, the best one and its f (nan, inf if none)."""

    found: NDArray[np.bool_]
    t: Array
    f: Array


@dataclass(frozen=True)
class Segments:
    """Runs of samples, ``t[start[s]:stop[s]]`` increasing, each searched for one problem.

    A periodic run covers the whole period (its last cell wraps to its first sample); an open
    one only its own samples. Roots and margin peaks are only looked for in cells that meet
    the run's window (win_lo, win_hi) and are not ``dead`` (the cell from a sample to the
    next is known to hold no feasible point); the refinement never leaves (clip_lo,
    clip_hi). ``t_eval`` is where each sample is evaluated (``t`` itself, or the same angle in
    the caller's canonical range).
    """

    problem: IntArray
    start: IntArray
    stop: IntArray
    periodic: BoolArray
    win_lo: Array
    win_hi: Array
    clip_lo: Array
    clip_hi: Array
    t: Array
    t_eval: Array
    dead: BoolArray


class _Roots:
    """Where a slack (or the margin, column -1) changes sign between t_in (> 0) and t_out
    (<= 0), for many rows at once, one step per round.

    The Anderson-Bjorck regula falsi: a secant step in the bracket, the end that stays
    scaled down so it cannot go stale, a bisection whenever a step is not below half the
    one before last (as in Brent's zeroin: never much slower than bisection, superlinear on
    smooth slacks), and a step of half the tolerance across when a secant step lands that
    close to the last point (so the bracket closes; each step also goes a quarter of the
    tolerance past the secant point, so a secant that is already that close closes it at
    once). Each row ends with a point where the value is > 0 within ``tol`` of one where it
    is <= 0 (its feasible side kept). Rows can join at any round; a row whose y_out is
    unknown (nan) first checks t_out itself and ends there when its value is > 0 there too.
    """

    def __init__(self, tol: float = _T_TOL) -> None:
        self.tol = tol
        z, zi = np.zeros(0), np.zeros(0, dtype=np.intp)
        self.prob, self.col = zi, zi
        self.a, self.b, self.fa, self.fb = z, z, z, z
        self.w1, self.w2 = z, z  # the last two step lengths
        self.live = np.zeros(0, dtype=bool)
        self._step: tuple[IntArray, Array] = (zi, z)

    def add(self, prob: IntArray, col: IntArray, t_in: Array, t_out: Array, y_in: Array,
            y_out: Array) -> IntArray:
        """New rows; returns their row numbers."""
        start = self.a.size
        inf = np.full(prob.size, np.inf)
        self.prob, self.col = np.concatenate([self.prob, prob]), np.concatenate([self.col, col])
        # b is the latest point, a the other end; only the signs of fa, fb stay true.
        self.a, self.b = np.concatenate([self.a, t_in]), np.concatenate([self.b, t_out])
        self.fa, self.fb = np.concatenate([self.fa, y_in]), np.concatenate([self.fb, y_out])
        self.w1, self.w2 = np.concatenate([self.w1, inf]), np.concatenate([self.w2, inf])
        self.live = np.concatenate([self.live, (np.abs(t_out - t_in) > self.tol)
                                    | np.isnan(y_out)])
        return np.arange(start, self.a.size)

    @property
    def active(self) -> bool:
        return bool(self.live.any())

    def propose(self) -> tuple[IntArray, Array]:
        act = np.nonzero(self.live)[0]
        a, b, fa, fb = self.a[act], self.b[act], self.fa[act], self.fb[act]
        tol = self.tol
        c = (a * fb - b * fa) / (fb - fa)
        mid = 0.5 * (a + b)
        c = np.where(np.isfinite(c) & ~(np.abs(c - b) > 0.5 * self.w2[act]), c, mid)
        # A little past the secant point, toward a: a secant step that already lands within
        # that of the root then closes the bracket.
        c = c + np.copysign(0.25 * tol, a - b)
        c = np.clip(c, np.minimum(a, b) + 0.25 * tol, np.maximum(a, b) - 0.25 * tol)
        c = np.where(np.abs(c - b) < 0.5 * tol, b + np.copysign(0.5 * tol, a - b), c)
        c = np.where(np.isnan(fb), b, c)  # an unknown far end is checked first
        self._step = (act, c)
        return self.prob[act], c

    def update(self, S: Array) -> None:
        act, c = self._step
        col = self.col[act]
        y = np.where(col >= 0, S[np.maximum(col, 0), np.arange(act.size)], S.min(axis=0))
        a, b, fa, fb = self.a[act], self.b[act], self.fa[act], self.fb[act]
        check = np.isnan(fb)
        inside = y > 0
        # A checked far end: known now (and the row's answer when it is inside too).
        flip = inside != (fb > 0)
        m = 1.0 - y / fb
        m = np.where(m > 0, m, 0.5)
        na = np.where(check, a, np.where(flip, b, a))
        nfa = np.where(check, fa, np.where(flip, fb, fa * m))
        nb, nfb = np.where(check & inside, a, c), y
        na = np.where(check & inside, c, na)
        nfa = np.where(check & inside, y, nfa)
        self.a[act], self.fa[act], self.b[act], self.fb[act] = na, nfa, nb, nfb
        step = ~check
        self.w2[act] = np.where(step, self.w1[act], self.w2[act])
        self.w1[act] = np.where(step, np.abs(c - b), self.w1[act])
        self.live[act] = ~((np.abs(nb - na) <= self.tol) | (check & inside))

    def result(self, rows: IntArray) -> Array:
        """The feasible side of each row's bracket."""
        return np.asarray(np.where(self.fa[rows] > 0, self.a[rows], self.b[rows]))


class _Rescue:
    """Where the margin g bulges above zero inside [lo, hi] (no sample there is feasible):
    k-section maximisation of g, for many rows at once, one round per call.

    Each round samples k points inside each row's bracket and keeps the cells around the
    best one; a row stops at its first point with g > 0 (the bulge is found: its two ends
    join ``roots`` as roots of g, bracketed by the nearest infeasible samples), when every
    cell of its bracket is provably infeasible (``prune``), or when the bracket is narrower
    than ``tol`` (no bulge that wide).
    """

    def __init__(self, prob: IntArray, lo: Array, hi: Array, S_lo: Array, S_hi: Array,
                 roots: _Roots, prune: Prune | None, tol: float = _RESCUE_TOL,
                 points: int = 256) -> None:
        self.prob, self.lo, self.hi = prob, lo.copy(), hi.copy()
        self.S_lo, self.S_hi = S_lo.copy(), S_hi.copy()
        self.roots, self.prune, self.tol, self.points = roots, prune, tol, points
        self.live = np.ones(prob.size, dtype=bool)
        self.t = np.full(prob.size, np.nan)  # the feasible point found
        self.ends = np.full((prob.size, 2), -1, dtype=np.intp)  # its two ends' root rows
        self._step: tuple[IntArray, Array] = (np.zeros(0, dtype=np.intp), np.zeros((0, 0)))

    @property
    def active(self) -> bool:
        return bool(self.live.any())

    def propose(self) -> tuple[IntArray, Array]:
        act = np.nonzero(self.live)[0]
        k = min(32, max(3, self.points // max(act.size, 1)))
        frac = np.arange(1, k + 1) / (k + 1)
        lo, hi = self.lo[act], self.hi[act]
        grid = lo[:, None] + (hi - lo)[:, None] * frac[None, :]
        self._step = (act, grid)
        return np.repeat(self.prob[act], k), grid.ravel()

    def update(self, S: Array) -> None:
        act, grid = self._step
        n, k = grid.shape
        SS = S.reshape(S.shape[0], n, k)
        g = SS.min(axis=0)
        j = np.argmax(g, axis=1)
        rows = np.arange(n)
        found = g[rows, j] > 0
        if found.any():
            self._found(act, grid, g, j, found)
        # Every other row: is any cell of its bracket still possibly feasible?
        pts = np.concatenate([self.lo[act, None], grid, self.hi[act, None]], axis=1)
        Sp = np.concatenate([self.S_lo[:, act, None], SS, self.S_hi[:, act, None]], axis=2)
        live = ~found
        if self.prune is not None:
            c0 = Sp[:, :, :-1].reshape(S.shape[0], -1)
            c1 = Sp[:, :, 1:].reshape(S.shape[0], -1)
            t0, t1 = pts[:, :-1].ravel(), pts[:, 1:].ravel()
            dead = self.prune(np.repeat(self.prob[act], k + 1), t0, t1, t1 - t0, c0, c1)
            live &= ~dead.reshape(n, k + 1).all(axis=1)
        # Keep the cells either side of the best sample.
        lo_i, hi_i = j, j + 2  # in pts, which starts with lo
        self.lo[act] = pts[rows, lo_i]
        self.hi[act] = pts[rows, hi_i]
        self.S_lo[:, act] = Sp[:, rows, lo_i]
        self.S_hi[:, act] = Sp[:, rows, hi_i]
        live &= self.hi[act] - self.lo[act] > self.tol
        self.live[act] = live

    def _found(self, act: IntArray, grid: Array, g: Array, j: IntArray, found: BoolArray
               ) -> None:
        """Rows ``act[found]`` are feasible at their grid[j]: each bulge's ends are roots of g
        either side, between the last sample with g > 0 and the first with g <= 0 (or the
        bracket's end)."""
        i = np.nonzero(found)[0]
        rows, gi, G, ji = act[i], grid[i], g[i], j[i]
        n, k = G.shape
        self.t[rows] = gi[np.arange(n), ji]
        col = np.arange(k)
        out = G <= 0
        left = out & (col < ji[:, None])
        right = out & (col > ji[:, None])
        has_l, has_r = left.any(axis=1), right.any(axis=1)
        lo_i = np.where(has_l, k - 1 - np.argmax(left[:, ::-1], axis=1), -1)  # last out left
        hi_i = np.where(has_r, np.argmax(right, axis=1), k)  # first out right
        r = np.arange(n)
        t_in = np.concatenate([gi[r, lo_i + 1], gi[r, hi_i - 1]])
        y_in = np.concatenate([G[r, lo_i + 1], G[r, hi_i - 1]])
        t_out = np.concatenate([np.where(has_l, gi[r, np.maximum(lo_i, 0)], self.lo[rows]),
                                np.where(has_r, gi[r, np.minimum(hi_i, k - 1)], self.hi[rows])])
        y_out = np.concatenate([np.where(has_l, G[r, np.maximum(lo_i, 0)],
                                         self.S_lo[:, rows].min(axis=0)),
                                np.where(has_r, G[r, np.minimum(hi_i, k - 1)],
                                         self.S_hi[:, rows].min(axis=0))])
        added = self.roots.add(np.concatenate([self.prob[rows]] * 2), np.full(2 * n, -1),
                               t_in, t_out, y_in, y_out)
        self.ends[rows] = added.reshape(2, n).T


def _drive(evaluate: Evaluate, solvers: Sequence[_Roots | _Rescue]) -> None:
    """Run the solvers to the end, all of their points of a round in one evaluation."""
    while True:
        live = [s for s in solvers if s.active]
        if not live:
            return
        steps = [s.propose() for s in live]
        S, _ = evaluate(np.concatenate([p for p, _ in steps]),
                        np.concatenate([t for _, t in steps]), False)
        at = 0
        for s, (p, _) in zip(live, steps, strict=True):
            s.update(S[:, at:at + p.size])
            at += p.size


def _brent_min(fun: Function, a: Array, b: Array, pts: Array, vals: Array, tol: float,
               max_iter: int) -> tuple[Array, Array, Array, Array, BoolArray]:
    """Brent's minimisation on [a, b] per row, from three points already known in it
    (``pts``, ``vals`` (3, n), best first), so its first step can be parabolic.

    Parabolic steps through the three best points where they are safe, golden-section steps
    where not. A row stops when its bracket is about 4 tol wide, or about as wide as the
    parabola says f can still be told apart from round-off (a flat minimum cannot be located
    better than that, and f hardly changes within it), or when the parabola's vertex is
    within that of its best point; else after ``max_iter`` steps. Returns the best points,
    their values, the final brackets and which rows converged.
    """
    n = a.size
    out_x, out_f = pts[0].copy(), vals[0].copy()
    out_a, out_b = a.copy(), b.copy()
    done = np.zeros(n, dtype=bool)
    # The state of the rows still running, compacted as rows stop.
    rows = np.arange(n)
    A, B = a.copy(), b.copy()
    X, W, V = pts[0].copy(), pts[1].copy(), pts[2].copy()
    FX, FW, FV = vals[0].copy(), vals[1].copy(), vals[2].copy()
    D, E = np.zeros(n), B - A  # as if the last steps were long: a parabolic first step
    T = np.full(n, tol)
    cgold = 1.0 - _INV_PHI
    for it in range(max_iter + 1):
        xm = 0.5 * (A + B)
        r = (X - W) * (FX - FV)
        q = (X - V) * (FX - FW)
        p = (X - V) * q - (X - W) * r
        q = 2.0 * (q - r)
        p = np.where(q > 0, -p, p)
        q = np.abs(q)
        golden_e = np.where(xm <= X, A - X, B - X)
        para = ((np.abs(E) > T) & (np.abs(p) < np.abs(0.5 * q * E)) & (p > q * (A - X))
                & (p < q * (B - X)) & (q > 0))
        step = np.where(para, p / q, cgold * golden_e)
        stop = ((np.abs(X - xm) <= 2 * T - 0.5 * (B - A)) | (para & (np.abs(step) <= T)))
        if it == max_iter:
            stop[:] = True
        if stop.any():
            out_x[rows], out_f[rows], out_a[rows], out_b[rows] = X, FX, A, B
            done[rows[stop]] = it < max_iter
            k = np.nonzero(~stop)[0]
            if k.size == 0:
                break
            rows, para = rows[k], para[k]
            A, B, X, W, V, FX, FW, FV, D, T, xm, step, golden_e = (
                v[k] for v in (A, B, X, W, V, FX, FW, FV, D, T, xm, step, golden_e))
        E = np.where(para, D, golden_e)
        u = X + step
        near_end = para & ((u - A < 2 * T) | (B - u < 2 * T))
        step = np.where(near_end, np.copysign(T, xm - X), step)
        step = np.where(np.abs(step) >= T, step, np.copysign(T, step))
        U = X + step
        FU = fun(rows, U)
        better = FU <= FX
        up = U >= X
        A = np.where(better, np.where(up, X, A), np.where(up, A, U))
        B = np.where(better, np.where(up, B, X), np.where(up, U, B))
        shift_w = ~better & ((FU <= FW) | (W == X))
        shift_v = ~better & ~shift_w & ((FU <= FV) | (V == X) | (V == W))
        V, FV = (np.where(better | shift_w, W, np.where(shift_v, U, V)),
                 np.where(better | shift_w, FW, np.where(shift_v, FU, FV)))
        W, FW = np.where(better, X, np.where(shift_w, U, W)), np.where(better, FX,
                                                                       np.where(shift_w, FU, FW))
        X, FX = np.where(better, U, X), np.where(better, FU, FX)
        D = step
        # The curvature of the parabola through the three best points: where f is flat,
        # round-off (about 1e-16 |f|) hides the minimum within sqrt(2e-16 |f| / f'').
        curv = 2.0 * ((FV - FX) / (V - X) - (FW - FX) / (W - X)) / (V - W)
        noise = 4.0 * np.sqrt(2e-16 * np.abs(FX) / curv)
        T = np.where(np.isfinite(noise) & (curv > 0), np.maximum(noise, tol), tol)
    return out_x, out_f, out_a, out_b, done


def _ksection_min(fun: Function, a: Array, b: Array, x: Array, fx: Array, tol: float,
                  points: int = 256) -> tuple[Array, Array]:
    """Minimisation on [a, b] (x inside, value fx) by sampling k points per row and round and
    keeping the cell around the best: for the few rows a golden-section or Brent search would
    keep for many rounds (a sharp valley), with k chosen so that a round has ``points``."""
    a, b, x, fx = a.copy(), b.copy(), x.copy(), fx.copy()
    active = np.nonzero(b - a > 4 * tol)[0]
    while active.size:
        k = max(4, points // active.size)
        frac = np.arange(1, k + 1) / (k + 1)
        A, B = a[active], b[active]
        grid = A[:, None] + (B - A)[:, None] * frac[None, :]  # (n, k)
        fg = fun(np.repeat(active, k), grid.ravel()).reshape(active.size, k)
        j = np.argmin(fg, axis=1)
        rows = np.arange(active.size)
        take = fg[rows, j] < fx[active]
        x[active] = np.where(take, grid[rows, j], x[active])
        fx[active] = np.where(take, fg[rows, j], fx[active])
        # The new bracket: the nearest sampled points either side of the best one.
        below = np.sum(grid < x[active][:, None], axis=1)  # grid points left of it
        lo_i = np.where(take, j - 1, below - 1)
        hi_i = np.where(take, j + 1, below)
        ext = np.concatenate([A[:, None], grid, B[:, None]], axis=1)
        a[active], b[active] = ext[rows, lo_i + 1], ext[rows, hi_i + 1]
        active = active[b[active] - a[active] > 4 * tol]
    return x, fx


def _next_prev(seg: Segments, span: float) -> tuple[IntArray, IntArray, Array, Array, IntArray]:
    """Each sample's neighbours in its run: indices and positions (wrapped by ``span`` for a
    periodic run; an open run's ends are their own outer neighbours), and its run."""
    K = seg.t.size
    counts = seg.stop - seg.start
    sid = np.repeat(np.arange(seg.problem.size), counts)
    nxt = np.arange(1, K + 1, dtype=np.intp)
    prv = np.arange(-1, K - 1, dtype=np.intp)
    last = seg.stop - 1
    nxt[last] = np.where(seg.periodic, seg.start, last)
    prv[seg.start] = np.where(seg.periodic, last, seg.start)
    t_next, t_prev = seg.t[nxt].copy(), seg.t[prv].copy()
    t_next[last[seg.periodic]] += span
    t_prev[seg.start[seg.periodic]] -= span
    return nxt, prv, t_next, t_prev, sid


def search(evaluate: Evaluate, n_problems: int, seg: Segments, h: float, span: float,
           prune: Prune | None = None) -> SearchResult:
    """Minimise f subject to every slack > 0 on the runs ``seg``, ``n_problems`` at once.

    ``h`` is the nominal sample spacing (the refinement stays within it of the best sample),
    ``span`` the period of a periodic run. ``prune``, when given, marks more cells dead from
    the slacks at their ends (the caller's bounds on how fast they can change). Runs with
    numpy's divide, invalid and overflow warnings off (degenerate points are inf and nan,
    and judged as such).
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _search(evaluate, n_problems, seg, h, span, prune)


def _search(evaluate: Evaluate, n_problems: int, seg: Segments, h: float, span: float,
            prune: Prune | None) -> SearchResult:
    P = n_problems
    best_t = np.full(P, np.nan)
    best_f = np.full(P, np.inf)
    if seg.t.size == 0:
        return SearchResult(found=np.zeros(P, dtype=bool), t=best_t, f=best_f)
    nxt, prv, t_next, t_prev, sid = _next_prev(seg, span)
    prob = seg.problem[sid]
    S, f_grid = evaluate(prob, seg.t_eval, True)  # (C, K)
    g_grid = S.min(axis=0)
    # Live cells: in the window, not dead, and not pruned.
    cell_ok = (t_next > seg.win_lo[sid]) & (seg.t < seg.win_hi[sid]) & ~seg.dead
    if prune is not None:
        k = np.nonzero(cell_ok)[0]
        gone = prune(prob[k], seg.t_eval[k], seg.t_eval[nxt[k]], t_next[k] - seg.t[k],
                     S[:, k], S[:, nxt[k]])
        cell_ok[k[gone]] = False

    # 2. Roots of every slack between neighbouring samples, and 3. rescues of intervals
    # where one slack bulges above zero between samples, run together.
    pos = S > 0
    rk, rc = np.nonzero(((pos != pos[:, nxt]) & cell_ok[None, :]).T)  # sample-major
    inside = pos[rc, rk]
    y_here, y_next = S[rc, rk], S[rc, nxt[rk]]
    roots = _Roots()
    roots.add(prob[rk], rc, np.where(inside, seg.t[rk], t_next[rk]),
              np.where(inside, t_next[rk], seg.t[rk]), np.where(inside, y_here, y_next),
              np.where(inside, y_next, y_here))
    peak = ((g_grid <= 0) & np.isfinite(g_grid) & (g_grid >= g_grid[prv])
            & (g_grid >= g_grid[nxt]) & (cell_ok | cell_ok[prv]))
    pk = np.nonzero(peak)[0]
    rescue = _Rescue(prob[pk], t_prev[pk], t_next[pk], S[:, prv[pk]], S[:, nxt[pk]], roots,
                     prune)
    _drive(evaluate, [roots, rescue])
    t_root = roots.result(np.arange(rk.size))
    res = np.nonzero(np.isfinite(rescue.t))[0]
    t_peak = rescue.t[res]
    e_rows = rescue.ends[res].T.ravel()  # left ends, then right ends
    t_end = roots.result(e_rows)
    p_samp, e_samp = pk[res], np.concatenate([pk[res], pk[res]])
    cand = np.concatenate([t_root, t_peak, t_end])
    _, f_cand = evaluate(prob[np.concatenate([rk, p_samp, e_samp])], cand, True)

    # 4. Best over all feasible samples, then refine it.
    fs = np.nonzero(g_grid > 0)[0]
    cand_seg = np.concatenate([sid[fs], sid[rk], sid[p_samp], sid[e_samp]])
    cand_t = np.concatenate([seg.t[fs], cand])
    cand_f = np.concatenate([f_grid[fs], f_cand])
    best_t, best_f, best_seg = _best_per_problem(P, seg.problem[cand_seg], cand_t, cand_f,
                                                 cand_seg)
    fid = np.nonzero(np.isfinite(best_f))[0]
    if fid.size == 0:
        return SearchResult(found=np.zeros(P, dtype=bool), t=best_t, f=best_f)
    bseg = best_seg[fid]
    # Bracket: up to the nearest sample or feasibility boundary on each side.
    a, b = _neighbours(best_t[fid], bseg, np.concatenate([sid, sid[rk], sid[e_samp]]),
                       np.concatenate([seg.t, t_root, t_end]), h)
    a, b = np.maximum(a, seg.clip_lo[bseg]), np.minimum(b, seg.clip_hi[bseg])
    ref_t, ref_f = _refine(evaluate, fid, best_t[fid], best_f[fid], a, b)
    better = ref_f < best_f[fid]
    best_t[fid[better]], best_f[fid[better]] = ref_t[better], ref_f[better]
    return SearchResult(found=np.isfinite(best_f), t=best_t, f=best_f)


def _refine(evaluate: Evaluate, ids: IntArray, t: Array, f: Array, a: Array, b: Array
            ) -> tuple[Array, Array]:
    """The least f on [a, t] and [t, b] around each best point t (value f), per problem.

    An infeasible point scores above the best feasible one, more so the more infeasible it
    is (relative to the best f, not a huge constant that would swamp -g in round-off). Each
    side is probed near t and at its golden-section points; only a side where a probe beats
    f is searched (Brent), from its three best points.
    """
    base = np.abs(f) + 1.0
    both = np.concatenate([ids, ids])
    lo, hi = np.concatenate([a, t]), np.concatenate([t, b])
    base2 = np.concatenate([base, base])
    width = hi - lo
    near = np.concatenate([t - _PROBE_REL * width[:t.size], t + _PROBE_REL * width[t.size:]])

    def penalised(rows: IntArray, x: Array) -> Array:
        S, fx = evaluate(both[rows], x, True)
        g = S.min(axis=0)
        return np.asarray(np.where(g > 0, fx, base2[rows] + np.minimum(-g, _PENALTY_CAP)))

    n = both.size
    f_best = np.concatenate([f, f])
    pts = np.stack([np.concatenate([t, t]), hi - _INV_PHI * width, lo + _INV_PHI * width,
                    near])  # (4, 2B): the best point, the golden points, near it
    vals = np.concatenate([f_best[None, :],
                           penalised(np.tile(np.arange(n), 3), pts[1:].ravel()).reshape(3, n)])
    # The three best points of each side, best first (Brent's first three).
    order = np.argsort(vals, axis=0, kind="stable")[:3]
    pts, vals = np.take_along_axis(pts, order, 0), np.take_along_axis(vals, order, 0)
    go = np.nonzero((vals[0] < f_best) & (width > 0))[0]
    out_t, out_f = np.full(n, np.nan), np.full(n, np.inf)
    if go.size:
        fun: Function = lambda rows, x: penalised(go[rows], x)  # noqa: E731
        xb, fb, ab, bb, conv = _brent_min(fun, lo[go], hi[go], pts[:, go], vals[:, go], _T_TOL,
                                          _BRENT_STEPS)
        tail = np.nonzero(~conv)[0]  # sharp valleys: finish them by k-section
        if tail.size:
            xb[tail], fb[tail] = _ksection_min(lambda rows, x: fun(tail[rows], x), ab[tail],
                                               bb[tail], xb[tail], fb[tail], _T_TOL)
        # A value below the side's best is feasible (the penalty of an infeasible point is
        # above it).
        out_t[go], out_f[go] = xb, np.where(fb < f_best[go], fb, np.inf)
    # The better side of each problem.
    B = t.size
    right = out_f[B:] < out_f[:B]
    return np.where(right, out_t[B:], out_t[:B]), np.where(right, out_f[B:], out_f[:B])


def _neighbours(t: Array, seg_q: IntArray, pts_seg: IntArray, pts_t: Array, h: float
                ) -> tuple[Array, Array]:
    """The nearest point of its run below and above each ``t`` (at most h away)."""
    has = np.zeros(int(max(pts_seg.max(initial=0), seg_q.max(initial=0))) + 1, dtype=bool)
    has[seg_q] = True
    keep = has[pts_seg]
    ps, pt = pts_seg[keep], pts_t[keep]
    n_p, n_q = ps.size, t.size
    segs = np.concatenate([ps, seg_q])
    ts = np.concatenate([pt, t])
    is_pt = np.concatenate([np.ones(n_p, dtype=bool), np.zeros(n_q, dtype=bool)])
    lo = np.full(n_q, -np.inf)
    hi = np.full(n_q, np.inf)
    idx = np.arange(n_p + n_q)
    # Below: a query sorts before points of its own t, so the last point before it is < t.
    order = np.lexsort((is_pt, ts, segs))
    last = np.maximum.accumulate(np.where(is_pt[order], idx, -1))
    q_at = np.nonzero(~is_pt[order])[0]
    j = last[q_at]
    ok = j >= 0
    src = order[np.where(ok, j, 0)]
    same = ok & (segs[src] == segs[order[q_at]])
    qi = order[q_at] - n_p
    lo[qi[same]] = ts[src[same]]
    # Above: a query sorts after points of its own t, so the next point after it is > t.
    order = np.lexsort((~is_pt, ts, segs))
    first = np.minimum.accumulate(np.where(is_pt[order], idx, n_p + n_q)[::-1])[::-1]
    q_at = np.nonzero(~is_pt[order])[0]
    j = first[q_at]
    ok = j < n_p + n_q
    src = order[np.where(ok, j, 0)]
    same = ok & (segs[src] == segs[order[q_at]])
    qi = order[q_at] - n_p
    hi[qi[same]] = ts[src[same]]
    return np.maximum(lo, t - h), np.minimum(hi, t + h)


def _best_per_problem(P: int, ids: IntArray, t: Array, f: Array, tag: IntArray
                      ) -> tuple[Array, Array, IntArray]:
    """For each problem the t of its smallest f (nan, inf when it has no sample), and the
    ``tag`` of that candidate (-1 when none); ties go to the earlier candidate."""
    best_t = np.full(P, np.nan)
    best_f = np.full(P, np.inf)
    best_tag = np.full(P, -1, dtype=np.intp)
    if ids.size:
        order = np.lexsort((f, ids))
        first = order[np.r_[True, ids[order][1:] != ids[order][:-1]]]
        best_t[ids[first]] = t[first]
        best_f[ids[first]] = f[first]
        best_tag[ids[first]] = tag[first]
    return best_t, best_f, best_tag


def full_segments(n_problems: int, lo: float, hi: float, step: float, periodic: bool,
                  extra: Array | None = None) -> tuple[Segments, float]:
    """One run per problem over all of [lo, hi]: a grid of about ``step`` plus ``extra``
    (P, K) samples per problem; returns the runs and the grid spacing."""
    P = n_problems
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
    n = t_grid.shape[1]
    t = np.ascontiguousarray(t_grid).ravel()
    inf = np.full(P, np.inf)
    clip_lo, clip_hi = (-inf, inf) if periodic else (np.full(P, lo), np.full(P, hi))
    return Segments(problem=np.arange(P), start=np.arange(P) * n, stop=np.arange(1, P + 1) * n,
                    periodic=np.full(P, periodic), win_lo=-inf, win_hi=inf, clip_lo=clip_lo,
                    clip_hi=clip_hi, t=t, t_eval=t, dead=np.zeros(t.size, dtype=bool)), h


def join_segments(parts: Sequence[Segments]) -> Segments:
    """The runs of several ``Segments`` as one."""
    offsets = np.cumsum([0] + [p.t.size for p in parts[:-1]])
    return Segments(
        problem=np.concatenate([p.problem for p in parts]),
        start=np.concatenate([p.start + o for p, o in zip(parts, offsets, strict=True)]),
        stop=np.concatenate([p.stop + o for p, o in zip(parts, offsets, strict=True)]),
        periodic=np.concatenate([p.periodic for p in parts]),
        win_lo=np.concatenate([p.win_lo for p in parts]),
        win_hi=np.concatenate([p.win_hi for p in parts]),
        clip_lo=np.concatenate([p.clip_lo for p in parts]),
        clip_hi=np.concatenate([p.clip_hi for p in parts]),
        t=np.concatenate([p.t for p in parts]), t_eval=np.concatenate([p.t_eval for p in parts]),
        dead=np.concatenate([p.dead for p in parts]))


def minimise_feasible(slacks: Function, objective: Function, n_problems: int, lo: float,
                      hi: float, step: float, periodic: bool, extra: Array | None = None
                      ) -> SearchResult:
    """Minimise f subject to every slack > 0 over t in [lo, hi], ``n_problems`` at once.

    ``slacks(ids, t)`` returns the (M, C) slacks, ``objective(ids, t)`` f (only asked where
    every slack is > 0). ``extra`` (P, K): more samples per problem, added to the grid (where
    the caller knows the slacks change fast, e.g. around a singularity).
    """
    if n_problems == 0:
        empty = np.zeros(0)
        return SearchResult(found=np.zeros(0, dtype=bool), t=empty, f=empty)
    seg, h = full_segments(n_problems, lo, hi, step, periodic, extra)
    return search(evaluator(slacks, objective), n_problems, seg, h, hi - lo)


def evaluator(slacks: Function, objective: Function) -> Evaluate:
    """An ``Evaluate`` from separate slack (M, C) and objective functions."""

    def evaluate(ids: IntArray, t: Array, want_f: bool) -> tuple[Array, Array]:
        S = np.asarray(slacks(ids, t), dtype=float).T
        S = np.where(np.isfinite(S), S, -np.inf)
        if not want_f:
            return S, np.zeros(0)
        return S, objective_where(objective, ids, t, S.min(axis=0))

    return evaluate


def objective_where(objective: Function, ids: IntArray, t: Array, g: Array) -> Array:
    """f where the margin g is > 0 (non-finite values as inf), inf elsewhere."""
    f = np.full(len(ids), np.inf)
    ok = np.nonzero(g > 0)[0]
    if ok.size:
        fo = objective(ids[ok], t[ok])
        f[ok] = np.where(np.isfinite(fo), fo, np.inf)
    return f

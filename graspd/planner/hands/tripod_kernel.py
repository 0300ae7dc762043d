"""The Barrett Hand's triplet wrist search compiled with numba (an optional dependency).

The same search as ``optimize.search`` with ``tripods.TripodEvaluator`` and its ``prune``,
step for step, in machine code: the numpy version advances all of its rows by one step per
call, so its cost is a few dozen rounds of small array calls (~4-9 ms on the bundled
samples, whatever their size); here each row runs its own loop. Rows only interact where
the numpy version's k-sections size a round by the number of rows still running (the
rescues and the refinement's tail); those run round by round here too, so every row sees
the same points. The slacks and Q are the evaluator's expressions in the same order of
operations; only ``atan2`` (numpy's own vector routine vs the C library's) differs, in the
last bit.

Compiled once per machine and cached on disk (numba's cache, next to this file or in
``NUMBA_CACHE_DIR``); ``graspd.planner.kernels`` decides when it is used.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.hands.tripods import TripodEvaluator
from graspd.planner.jit import jit, jit_inline, nan_max, nan_min
from graspd.planner.optimize import SearchResult, Segments
from graspd.planner.quality import Array

C = 5  # slacks: side, spread, low, high, cone
TWO_PI = 2.0 * math.pi
INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0
# As in graspd.planner.optimize (the tests check they agree).
RESCUE_TOL = 1e-7
PENALTY_CAP = 1e6
T_TOL = 1e-11
BRENT_STEPS = 8
PROBE_REL = 1e-6
POINTS = 256  # points per k-section round
ROOT_STEPS_MAX = 100_000  # a bracket halves at least every other step: never reached
# The hand's numbers, in one array (``bounds``).
HB_W, HB_ETA, HB_ETA2, HB_PHI_LO, HB_PHI_HI, HB_D_LO, HB_D_HI, HB_CONE_COS, HB_CONE_ON = range(9)


@jit_inline
def _finite_or(x: float, other: float) -> float:
    return x if math.isfinite(x) else other


@jit_inline
def _slacks(g8, cs, hb, i, t, S):  # type: ignore[no-untyped-def]
    """The five slacks of row ``i`` at ``t`` into ``S`` (non-finite ones -inf); returns the
    solution's parts that Q needs."""
    c, s = math.cos(t), math.sin(t)
    aa = g8[0, i] * c + g8[4, i] * s
    ab = g8[1, i] * c + g8[5, i] * s
    pa = g8[2, i] * c + g8[6, i] * s
    pb = g8[3, i] * c + g8[7, i] * s
    f1 = aa >= ab
    if f1:
        a1, a2, p1, h = aa, -ab, pa, pa - pb
    else:
        a1, a2, p1, h = ab, -aa, pb, pb - pa
    diff = a1 - a2
    r = math.hypot(diff, h)
    sp = abs(diff) / r
    cp = (h if diff >= 0 else -h) / r
    half = hb[HB_W] / 2
    d0 = (a1 - half) / sp
    d1 = (a2 - half) / sp
    d2 = p1 - d0 * cp
    phi = math.atan2(sp, cp)
    eta = hb[HB_ETA]
    S[0] = nan_min(a1, a2) / eta
    S[1] = nan_min(phi - hb[HB_PHI_LO], hb[HB_PHI_HI] - phi)
    S[2] = (nan_min(nan_min(d0, d1), d2) - hb[HB_D_LO]) / eta
    S[3] = (hb[HB_D_HI] - nan_max(nan_max(d0, d1), d2)) / eta
    if hb[HB_CONE_ON] != 0.0:
        S[4] = cone_cos_min(cs, i, f1, c, s, cp, sp) - hb[HB_CONE_COS]
    else:
        S[4] = 1.0
    for k in range(C):
        S[k] = _finite_or(S[k], -math.inf)
    return c, s, f1, a1, p1, sp, cp, phi, d0, d1, d2


@jit_inline
def cone_cos_min(cs, i, f1, c, s, cp, sp):  # type: ignore[no-untyped-def]
    """The least cos(push, normal) of row i's fingers at theta (cos c, sin s) and spread
    (cos cp, sin sp), pushing along -k1, -k2 and u: each cos(angle - A) as cos(angle) cos(A) +
    sin(angle) sin(A), with ``cs`` (``cos_sin``) holding cos A (rows 0-2) and sin A (3-5) of
    the normals' directions (``TripodEvaluator.slacks``, operation for operation)."""
    j0, j1 = (0, 1) if f1 else (1, 0)
    x0 = -((c * cp - s * sp) * cs[j0, i] + (s * cp + c * sp) * cs[j0 + 3, i])  # theta + phi
    x1 = -((c * cp + s * sp) * cs[j1, i] + (s * cp - c * sp) * cs[j1 + 3, i])  # theta - phi
    x2 = c * cs[2, i] + s * cs[5, i]
    return nan_min(nan_min(x0, x1), x2)


def cos_sin(alpha: Array) -> Array:
    """(6, P): cos and sin of the normals' directions ``alpha`` (3, P), by numpy (as
    ``TripodEvaluator.slacks`` takes them)."""
    return np.ascontiguousarray(np.concatenate([np.cos(alpha), np.sin(alpha)]))


@jit_inline
def _wrap(x: float) -> float:
    return x - TWO_PI * np.rint(x / TWO_PI)


@jit_inline
def _evaluate(g8, cs, qr, hb, i, t, want_f, S):  # type: ignore[no-untyped-def]
    """The slacks into ``S`` and, when ``want_f``, Q where every slack is > 0 (inf
    elsewhere; inf when not asked)."""
    c, s, f1, a1, p1, sp, cp, phi, d0, d1, d2 = _slacks(g8, cs, hb, i, t, S)
    if not want_f:
        return math.inf
    g = S[0]
    for k in range(1, C):
        g = min(g, S[k])
    if not g > 0:
        return math.inf
    D0, D1 = (qr[0, i], qr[1, i]) if f1 else (qr[1, i], qr[0, i])
    on0, on1 = (qr[3, i], qr[4, i]) if f1 else (qr[4, i], qr[3, i])
    x0 = _wrap((t + phi + math.pi) - D0) * on0
    x1 = _wrap((t - phi + math.pi) - D1) * on1
    x2 = _wrap(t - qr[2, i]) * qr[5, i]
    fl = x0 * x0 + x1 * x1 + x2 * x2
    e0, e1, e2 = d0 - d1, d0 - d2, d1 - d2
    fe = e0 * e0 + e1 * e1 + e2 * e2
    x = p1 - a1 * cp / sp
    cd = math.hypot(qr[6, i] + x * c, qr[7, i] + x * s)
    q = fl / qr[8, i] + fe / hb[HB_ETA2] + cd / qr[9, i]
    return _finite_or(q, math.inf)


@jit_inline
def _margin(S) -> float:  # type: ignore[no-untyped-def]
    g = S[0]
    for k in range(1, C):
        g = min(g, S[k])
    return float(g)


@jit_inline
def _penalised(g8, cs, qr, hb, i, x, base, S):  # type: ignore[no-untyped-def]
    """``optimize._refine``'s objective: Q where feasible, else above ``base``."""
    fx = _evaluate(g8, cs, qr, hb, i, x, True, S)
    g = _margin(S)
    if g > 0:
        return fx
    return base + min(-g, PENALTY_CAP)


@jit
def _prune_cell(pr, hb, i, t0, t1, width, S0, S1):  # type: ignore[no-untyped-def]
    """``TripodEvaluator.prune`` of one cell."""
    eta = hb[HB_ETA]
    side = 0.5 * (S0[0] + S1[0] + pr[4, i] * width)
    dead = side < (hb[HB_W] / 2) / eta - 1e-9
    if hb[HB_CONE_ON] == 0.0:
        return dead
    rax, ray, rbx, rby = pr[0, i], pr[1, i], pr[2, i], pr[3, i]
    c, s = math.cos(t0), math.sin(t0)
    fa = (ray * c - rax * s) >= (rby * c - rbx * s)
    diff = pr[6, i] * c - pr[5, i] * s
    h = pr[7, i] * c + pr[8, i] * s
    pa, ra = diff >= 0, math.hypot(diff, h)
    c, s = math.cos(t1), math.sin(t1)
    fb = (ray * c - rax * s) >= (rby * c - rbx * s)
    diff = pr[6, i] * c - pr[5, i] * s
    h = pr[7, i] * c + pr[8, i] * s
    pb, rb = diff >= 0, math.hypot(diff, h)
    r_lo = 0.5 * (ra + rb - pr[11, i] * width)
    M = pr[12, i] * (1.0 + (pr[9, i] + pr[10, i]) / r_lo)
    cone = 0.5 * (S0[4] + S1[4] + M * width)
    smooth = (fa == fb) and (pa == pb) and (r_lo > 0) and math.isfinite(cone)
    return dead or (smooth and cone < -1e-9)


@jit
def _root(g8, cs, qr, hb, i, col, t_in, t_out, y_in, y_out, S):  # type: ignore[no-untyped-def]
    """``optimize._Roots`` for one row, to the end: the feasible side of the bracket."""
    tol = T_TOL
    a, b, fa, fb = t_in, t_out, y_in, y_out
    w1, w2 = math.inf, math.inf
    live = abs(t_out - t_in) > tol or math.isnan(y_out)
    steps = 0
    while live and steps < ROOT_STEPS_MAX:
        steps += 1
        c = (a * fb - b * fa) / (fb - fa)
        if not (math.isfinite(c) and not (abs(c - b) > 0.5 * w2)):
            c = 0.5 * (a + b)
        c = c + math.copysign(0.25 * tol, a - b)
        c = min(max(c, min(a, b) + 0.25 * tol), max(a, b) - 0.25 * tol)
        if abs(c - b) < 0.5 * tol:
            c = b + math.copysign(0.5 * tol, a - b)
        if math.isnan(fb):
            c = b
        _evaluate(g8, cs, qr, hb, i, c, False, S)
        y = S[col] if col >= 0 else _margin(S)
        check = math.isnan(fb)
        inside = y > 0
        flip = inside != (fb > 0)
        m = 1.0 - y / fb
        if not m > 0:
            m = 0.5
        if check:
            na, nfa = a, fa
        elif flip:
            na, nfa = b, fb
        else:
            na, nfa = a, fa * m
        nb = a if (check and inside) else c
        if check and inside:
            na, nfa = c, y
        if not check:
            w2 = w1
            w1 = abs(c - b)
        a, fa, b, fb = na, nfa, nb, y
        live = not (abs(nb - na) <= tol or (check and inside))
    return a if fa > 0 else b


@jit
def _rescue(g8, cs, qr, pr, hb, use_prune, prob, lo, hi, S_lo, S_hi):  # type: ignore[no-untyped-def]
    """``optimize._Rescue``, round by round: per row the feasible point found (nan if none)
    and the feasible ends of its bulge (the roots of g either side)."""
    n = prob.size
    lo, hi, S_lo, S_hi = lo.copy(), hi.copy(), S_lo.copy(), S_hi.copy()
    live = np.ones(n, dtype=np.bool_)
    t_found = np.full(n, np.nan)
    ends = np.full((2, n), np.nan)
    S = np.empty(C)
    n_live = n
    while n_live > 0:
        k = min(32, max(3, POINTS // n_live))
        grid = np.empty(k)
        pts = np.empty(k + 2)
        Sp = np.empty((C, k + 2))
        G = np.empty(k)
        for r in range(n):
            if not live[r]:
                continue
            i = prob[r]
            for j in range(k):
                grid[j] = lo[r] + (hi[r] - lo[r]) * ((j + 1) / (k + 1))
                _evaluate(g8, cs, qr, hb, i, grid[j], False, S)
                Sp[:, j + 1] = S
                G[j] = _margin(S)
            jb = 0
            for j in range(1, k):
                if G[j] > G[jb]:
                    jb = j
            pts[0], pts[k + 1] = lo[r], hi[r]
            pts[1:k + 1] = grid
            Sp[:, 0], Sp[:, k + 1] = S_lo[:, r], S_hi[:, r]
            if G[jb] > 0:
                t_found[r] = grid[jb]
                li = -1
                for j in range(jb):
                    if G[j] <= 0:
                        li = j
                hi_i = k
                for j in range(k - 1, jb, -1):
                    if G[j] <= 0:
                        hi_i = j
                if li >= 0:
                    t_out, y_out = grid[li], G[li]
                else:
                    t_out, y_out = lo[r], _margin(S_lo[:, r])
                ends[0, r] = _root(g8, cs, qr, hb, i, -1, grid[li + 1], t_out, G[li + 1],
                                   y_out, S)
                if hi_i < k:
                    t_out, y_out = grid[hi_i], G[hi_i]
                else:
                    t_out, y_out = hi[r], _margin(S_hi[:, r])
                ends[1, r] = _root(g8, cs, qr, hb, i, -1, grid[hi_i - 1], t_out,
                                   G[hi_i - 1], y_out, S)
                live[r] = False
            else:
                still = True
                if use_prune:
                    all_dead = True
                    for m in range(k + 1):
                        if not _prune_cell(pr, hb, i, pts[m], pts[m + 1], pts[m + 1] - pts[m],
                                           Sp[:, m], Sp[:, m + 1]):
                            all_dead = False
                            break
                    still = not all_dead
                lo[r], hi[r] = pts[jb], pts[jb + 2]
                S_lo[:, r], S_hi[:, r] = Sp[:, jb], Sp[:, jb + 2]
                live[r] = still and hi[r] - lo[r] > RESCUE_TOL
        n_live = 0
        for r in range(n):
            if live[r]:
                n_live += 1
    return t_found, ends


@jit
def _brent(g8, cs, qr, hb, i, base, a, b, x, w, v, fx, fw, fv, S):  # type: ignore[no-untyped-def]
    """``optimize._brent_min`` for one row: best point, value, bracket, converged."""
    tol, cgold = T_TOL, 1.0 - INV_PHI
    A, B, X, W, V, FX, FW, FV = a, b, x, w, v, fx, fw, fv
    D, E, T = 0.0, B - A, tol
    for it in range(BRENT_STEPS + 1):
        xm = 0.5 * (A + B)
        r = (X - W) * (FX - FV)
        q = (X - V) * (FX - FW)
        p = (X - V) * q - (X - W) * r
        q = 2.0 * (q - r)
        if q > 0:
            p = -p
        q = abs(q)
        golden_e = A - X if xm <= X else B - X
        para = ((abs(E) > T) and (abs(p) < abs(0.5 * q * E)) and (p > q * (A - X))
                and (p < q * (B - X)) and (q > 0))
        step = p / q if para else cgold * golden_e
        stop = (abs(X - xm) <= 2 * T - 0.5 * (B - A)) or (para and abs(step) <= T)
        if stop or it == BRENT_STEPS:
            return X, FX, A, B, it < BRENT_STEPS
        E = D if para else golden_e
        u = X + step
        if para and ((u - A < 2 * T) or (B - u < 2 * T)):
            step = math.copysign(T, xm - X)
        if not abs(step) >= T:
            step = math.copysign(T, step)
        U = X + step
        FU = _penalised(g8, cs, qr, hb, i, U, base, S)
        better = FU <= FX
        up = U >= X
        if better:
            A, B = (X, B) if up else (A, X)
        else:
            A, B = (A, U) if up else (U, B)
        shift_w = not better and (FU <= FW or W == X)
        shift_v = not better and not shift_w and (FU <= FV or V == X or V == W)  # noqa: SIM109
        if better or shift_w:
            V, FV = W, FW
        elif shift_v:
            V, FV = U, FU
        if better:
            W, FW = X, FX
        elif shift_w:
            W, FW = U, FU
        if better:
            X, FX = U, FU
        D = step
        curv = 2.0 * ((FV - FX) / (V - X) - (FW - FX) / (W - X)) / (V - W)
        noise = 4.0 * np.sqrt(2e-16 * abs(FX) / curv)
        T = max(noise, tol) if (math.isfinite(noise) and curv > 0) else tol
    return X, FX, A, B, False


@jit
def _ksection(g8, cs, qr, hb, ids, base, a, b, x, fx):  # type: ignore[no-untyped-def]
    """``optimize._ksection_min``, round by round, on rows (problem ``ids``, penalty
    ``base``)."""
    tol = T_TOL
    n = ids.size
    a, b, x, fx = a.copy(), b.copy(), x.copy(), fx.copy()
    S = np.empty(C)
    active = np.array([r for r in range(n) if b[r] - a[r] > 4 * tol], dtype=np.int64)
    while active.size:
        k = max(4, POINTS // active.size)
        grid = np.empty(k)
        ext = np.empty(k + 2)
        keep = np.zeros(active.size, dtype=np.bool_)
        for q in range(active.size):
            r = active[q]
            jb, fb = 0, math.inf
            for j in range(k):
                grid[j] = a[r] + (b[r] - a[r]) * ((j + 1) / (k + 1))
                fg = _penalised(g8, cs, qr, hb, ids[r], grid[j], base[r], S)
                if j == 0 or fg < fb:
                    jb, fb = j, fg
            take = fb < fx[r]
            if take:
                x[r], fx[r] = grid[jb], fb
                lo_i, hi_i = jb - 1, jb + 1
            else:
                below = 0
                for j in range(k):
                    if grid[j] < x[r]:
                        below += 1
                lo_i, hi_i = below - 1, below
            ext[0], ext[k + 1] = a[r], b[r]
            ext[1:k + 1] = grid
            a[r], b[r] = ext[lo_i + 1], ext[hi_i + 1]
            keep[q] = b[r] - a[r] > 4 * tol
        active = active[keep]
    return x, fx


@jit
def _refine(g8, cs, qr, hb, ids, t, f, a, b):  # type: ignore[no-untyped-def]
    """``optimize._refine``: the least f on [a, t] and [t, b] around each best point."""
    n = ids.size
    S = np.empty(C)
    out_t, out_f = np.full(2 * n, np.nan), np.full(2 * n, np.inf)
    go: list[int] = []
    rows_base = np.empty(2 * n)
    lo_all, hi_all = np.empty(2 * n), np.empty(2 * n)
    P3 = np.empty((3, 2 * n))
    V3 = np.empty((3, 2 * n))
    for r in range(2 * n):
        m = r % n
        i = ids[m]
        base = abs(f[m]) + 1.0
        lo, hi = (a[m], t[m]) if r < n else (t[m], b[m])
        width = hi - lo
        near = t[m] - PROBE_REL * width if r < n else t[m] + PROBE_REL * width
        pts = (t[m], hi - INV_PHI * width, lo + INV_PHI * width, near)
        vals = (f[m], _penalised(g8, cs, qr, hb, i, pts[1], base, S),
                _penalised(g8, cs, qr, hb, i, pts[2], base, S),
                _penalised(g8, cs, qr, hb, i, pts[3], base, S))
        order = [0, 1, 2, 3]  # a stable sort of the four by value
        for u in range(1, 4):
            v = u
            while v > 0 and vals[order[v]] < vals[order[v - 1]]:
                order[v], order[v - 1] = order[v - 1], order[v]
                v -= 1
        for u in range(3):
            P3[u, r], V3[u, r] = pts[order[u]], vals[order[u]]
        rows_base[r], lo_all[r], hi_all[r] = base, lo, hi
        if V3[0, r] < f[m] and width > 0:
            go.append(r)
    xs, fs = np.full(2 * n, np.nan), np.full(2 * n, np.inf)
    As, Bs = np.empty(2 * n), np.empty(2 * n)
    tail: list[int] = []
    for r in go:
        xs[r], fs[r], As[r], Bs[r], conv = _brent(
            g8, cs, qr, hb, ids[r % n], rows_base[r], lo_all[r], hi_all[r], P3[0, r],
            P3[1, r], P3[2, r], V3[0, r], V3[1, r], V3[2, r], S)
        if not conv:
            tail.append(r)
    if tail:
        tr = np.array(tail, dtype=np.int64)
        kx, kf = _ksection(g8, cs, qr, hb, ids[tr % n], rows_base[tr], As[tr], Bs[tr],
                           xs[tr], fs[tr])
        xs[tr], fs[tr] = kx, kf
    for r in go:
        out_t[r] = xs[r]
        out_f[r] = fs[r] if fs[r] < f[r % n] else math.inf
    rt, rf = np.empty(n), np.empty(n)
    for m in range(n):
        right = out_f[n + m] < out_f[m]
        rt[m] = out_t[n + m] if right else out_t[m]
        rf[m] = out_f[n + m] if right else out_f[m]
    return rt, rf


@jit
def search(g8, cs, qr, pr, hb, use_prune, n_problems, problem, start, stop, periodic,  # type: ignore[no-untyped-def]
           win_lo, win_hi, clip_lo, clip_hi, t, t_eval, dead, h, span):
    """``optimize.search`` with the tripod evaluator: (found, t, f) per problem."""
    P = n_problems
    best_t = np.full(P, np.nan)
    best_f = np.full(P, np.inf)
    K = t.size
    if K == 0:
        return np.zeros(P, dtype=np.bool_), best_t, best_f
    nseg = problem.size
    sid = np.empty(K, dtype=np.int64)
    at = 0
    for s in range(nseg):
        for _ in range(stop[s] - start[s]):
            sid[at] = s
            at += 1
    nxt = np.arange(1, K + 1)
    prv = np.arange(-1, K - 1)
    for s in range(nseg):
        last = stop[s] - 1
        nxt[last] = start[s] if periodic[s] else last
    for s in range(nseg):
        last = stop[s] - 1
        prv[start[s]] = last if periodic[s] else start[s]
    t_next, t_prev = t[nxt].copy(), t[prv].copy()
    for s in range(nseg):
        if periodic[s]:
            t_next[stop[s] - 1] += span
            t_prev[start[s]] -= span
    prob = problem[sid]
    S = np.empty((C, K))
    f_grid = np.empty(K)
    g_grid = np.empty(K)
    for k in range(K):
        f_grid[k] = _evaluate(g8, cs, qr, hb, prob[k], t_eval[k], True, S[:, k])
        g_grid[k] = _margin(S[:, k])
    cell_ok = np.empty(K, dtype=np.bool_)
    for k in range(K):
        cell_ok[k] = (t_next[k] > win_lo[sid[k]]) and (t[k] < win_hi[sid[k]]) and not dead[k]
        if cell_ok[k] and use_prune and _prune_cell(pr, hb, prob[k], t_eval[k], t_eval[nxt[k]],
                                                    t_next[k] - t[k], S[:, k], S[:, nxt[k]]):
            cell_ok[k] = False
    # Roots of every slack across each live cell (sample-major), then the rescues.
    Sr = np.empty(C)
    rk_l: list[int] = []
    tr_l: list[float] = []
    for k in range(K):
        if not cell_ok[k]:
            continue
        for c in range(C):
            here, there = S[c, k], S[c, nxt[k]]
            if (here > 0) != (there > 0):
                if here > 0:
                    tr = _root(g8, cs, qr, hb, prob[k], c, t[k], t_next[k], here, there, Sr)
                else:
                    tr = _root(g8, cs, qr, hb, prob[k], c, t_next[k], t[k], there, here, Sr)
                rk_l.append(k)
                tr_l.append(tr)
    pk_l: list[int] = []
    for k in range(K):
        g = g_grid[k]
        if (g <= 0 and math.isfinite(g) and g >= g_grid[prv[k]] and g >= g_grid[nxt[k]]
                and (cell_ok[k] or cell_ok[prv[k]])):
            pk_l.append(k)
    pk = np.array(pk_l, dtype=np.int64)
    t_found, ends = _rescue(g8, cs, qr, pr, hb, use_prune, prob[pk], t_prev[pk], t_next[pk],
                            S[:, prv[pk]], S[:, nxt[pk]])
    # Candidates, in the numpy version's order: feasible samples, roots, peaks, ends.
    cand_seg: list[int] = []
    cand_t: list[float] = []
    cand_f: list[float] = []
    for k in range(K):
        if g_grid[k] > 0:
            cand_seg.append(sid[k])
            cand_t.append(t[k])
            cand_f.append(f_grid[k])
    res = [r for r in range(pk.size) if math.isfinite(t_found[r])]
    for q in range(len(rk_l)):
        k = rk_l[q]
        cand_seg.append(sid[k])
        cand_t.append(tr_l[q])
        cand_f.append(_evaluate(g8, cs, qr, hb, prob[k], tr_l[q], True, Sr))
    for r in res:
        k = pk[r]
        cand_seg.append(sid[k])
        cand_t.append(t_found[r])
        cand_f.append(_evaluate(g8, cs, qr, hb, prob[k], t_found[r], True, Sr))
    for side in range(2):
        for r in res:
            k = pk[r]
            cand_seg.append(sid[k])
            cand_t.append(ends[side, r])
            cand_f.append(_evaluate(g8, cs, qr, hb, prob[k], ends[side, r], True, Sr))
    best_seg = np.full(P, -1, dtype=np.int64)
    for q in range(len(cand_t)):  # the least f, ties to the earlier
        p = problem[cand_seg[q]]
        if best_seg[p] < 0 or cand_f[q] < best_f[p]:
            best_t[p], best_f[p], best_seg[p] = cand_t[q], cand_f[q], cand_seg[q]
    fid = np.array([p for p in range(P) if math.isfinite(best_f[p])], dtype=np.int64)
    if fid.size == 0:
        return np.zeros(P, dtype=np.bool_), best_t, best_f
    # Bracket: up to the nearest sample, root or end of the run on each side, within h.
    extra_seg: list[int] = [sid[k] for k in rk_l]
    extra_t: list[float] = list(tr_l)
    for side in range(2):
        for r in res:
            extra_seg.append(sid[pk[r]])
            extra_t.append(ends[side, r])
    n = fid.size
    a, b = np.empty(n), np.empty(n)
    for m in range(n):
        p = fid[m]
        s, x = best_seg[p], best_t[p]
        lo, hi = -math.inf, math.inf
        for k in range(start[s], stop[s]):
            if t[k] < x and t[k] > lo:
                lo = t[k]
            if t[k] > x and t[k] < hi:
                hi = t[k]
        for q in range(len(extra_t)):
            if extra_seg[q] == s:
                if extra_t[q] < x and extra_t[q] > lo:
                    lo = extra_t[q]
                if extra_t[q] > x and extra_t[q] < hi:
                    hi = extra_t[q]
        a[m] = max(max(lo, x - h), clip_lo[s])
        b[m] = min(min(hi, x + h), clip_hi[s])
    ref_t, ref_f = _refine(g8, cs, qr, hb, fid, best_t[fid], best_f[fid], a, b)
    for m in range(n):
        if ref_f[m] < best_f[fid[m]]:
            best_t[fid[m]], best_f[fid[m]] = ref_t[m], ref_f[m]
    found = np.empty(P, dtype=np.bool_)
    for p in range(P):
        found[p] = math.isfinite(best_f[p])
    return found, best_t, best_f


def bounds_array(ev: TripodEvaluator) -> Array:
    """The hand's numbers of ``ev`` as the kernels read them."""
    b, cone = ev.b, ev.rows.cone_cos
    return np.array([b.w, b.eta, b.eta ** 2, b.phi_lo, b.phi_hi, b.d_lo, b.d_hi,
                     0.0 if cone is None else cone, 0.0 if cone is None else 1.0])


def search_rows(ev: TripodEvaluator, n_problems: int, seg: Segments, h: float, span: float,
                prune: bool = True) -> SearchResult:
    """``optimize.search(ev, n_problems, seg, h, span, ev.prune if prune else None)``,
    compiled."""
    rows = ev.rows
    found, t, f = search(
        np.ascontiguousarray(rows.g8), cos_sin(rows.alpha),
        np.ascontiguousarray(ev._q_rows), np.ascontiguousarray(ev._prune_rows),
        bounds_array(ev), prune, n_problems, seg.problem.astype(np.int64),
        seg.start.astype(np.int64), seg.stop.astype(np.int64), seg.periodic, seg.win_lo,
        seg.win_hi, seg.clip_lo, seg.clip_hi, seg.t, seg.t_eval, seg.dead, float(h),
        float(span))
    return SearchResult(found=found, t=t, f=f)


def warm_up() -> None:
    """Compile, or read from numba's cache, every kernel (a call on empty inputs)."""
    z, zi, zb = np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.bool_)
    rows = np.zeros((13, 0))
    search(rows[:8], rows[:6], rows[:10], rows, np.zeros(9), True, 0, zi, zi, zi, zb, z, z, z,
           z, z, z, zb, 0.1, TWO_PI)

"""``refine.search_contacts`` compiled with numba (the ``fast`` extra), same results.

The numpy search runs its rounds (the coarse grid, then up to ``MAX_ROUNDS`` zooms or pattern
steps) over all grasps at once, each round a dozen array calls around one hull test; here each
grasp runs its own rounds (they never interact) with the same candidates in the same order,
and the robust and nominal hull tests of a candidate are ``hull_kernel.hull_epsilon``. The
wrenches come from the same per-grasp tables (``refine._Tables``), so every epsilon is the
numpy one bit for bit. Both parametrisations are here: the contacts' own arc lengths (pairs,
triplets), and the Barrett Hand's face tripods (the thumb's arc length and the fingers'
separation, ``BarrettHand._face_tripods``).
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.forceclosure import MIN_EPSILON
from graspd.planner.hull_kernel import hull_epsilon
from graspd.planner.jit import jit


@jit
def _epsilon(robust, nominal, cone, lengths, n_bins, bins, r, u, w):  # type: ignore[no-untyped-def]
    """``_Tables.epsilon`` of grasp ``r`` with contacts at arc lengths ``u`` (n,): the
    nominal epsilon where the narrowed cones are in force closure, else 0 (``w``: a (3, 2n)
    buffer)."""
    n = u.size
    ok = True
    for j in range(n):
        b = 0
        if n_bins > 0:
            at = u[j] / max(lengths[r, j], 1e-12) * n_bins
            b = min(max(int(at), 0), n_bins - 1)
        flat = (r * n + j) * bins + b
        ok = ok and cone[flat]
        for e in range(2):
            w[0, e * n + j] = robust[flat, 0, e]
            w[1, e * n + j] = robust[flat, 1, e]
            w[2, e * n + j] = robust[flat, 2, e] + u[j] * robust[flat, 3, e]
    if not ok or not hull_epsilon(w) > MIN_EPSILON:
        return 0.0
    for j in range(n):
        at = r * n + j
        for e in range(2):
            w[0, e * n + j] = nominal[at, 0, e]
            w[1, e * n + j] = nominal[at, 1, e]
            w[2, e * n + j] = nominal[at, 2, e] + u[j] * nominal[at, 3, e]
    return hull_epsilon(w)


@jit
def _score(robust, nominal, cone, lengths, n_bins, bins, face, r, x, u, w):  # type: ignore[no-untyped-def]
    """The search's objective at ``x``: its contacts' epsilon; with ``face`` (rows foot0,
    foot1, face length, p0, p1 per grasp, then fingertip radius, wrist width, reach) x is
    (thumb arc length, separation), 0 where that places no face tripod."""
    if face.shape[1] == 0:
        for j in range(x.size):
            u[j] = x[j]
        return _epsilon(robust, nominal, cone, lengths, n_bins, bins, r, u, w)
    ut, sep = x[0], x[1]
    f = face[0, r] + face[1, r] * ut
    u[0], u[1], u[2] = f - sep / 2, f + sep / 2, ut
    radius, wrist, reach = face[5, 0], face[6, 0], face[7, 0]
    fits = ((u[0] >= radius) and (u[1] <= face[2, r] - radius)
            and (sep <= wrist + 2 * (face[3, r] + face[4, r] * ut) * reach))
    if not fits:
        return 0.0
    return _epsilon(robust, nominal, cone, lengths, n_bins, bins, r, u, w)


@jit
def search(robust, nominal, cone, lengths, n_bins, bins, face, lo, hi, frac, offsets,  # type: ignore[no-untyped-def]
           spacing_div, shrink, always, step_tol, max_rounds):
    """The best point x (B, k) and its epsilon (B,) per grasp: the coarse grid ``frac``,
    then rounds of ``offsets`` around the best (``refine._descend``)."""
    B, k = lo.shape
    n = lengths.shape[1]
    x_out, e_out = np.zeros((B, k)), np.zeros(B)
    w = np.empty((3, 2 * n))
    u = np.empty(n)
    xg = np.empty(k)
    cand = np.empty(k)
    step = np.empty(k)
    for r in range(B):
        best_e = -math.inf
        for g in range(frac.shape[0]):
            for d in range(k):
                xg[d] = lo[r, d] + frac[g, d] * (hi[r, d] - lo[r, d])
            eg = _score(robust, nominal, cone, lengths, n_bins, bins, face, r, xg, u, w)
            if eg > best_e:
                best_e = eg
                x_out[r] = xg
        e_out[r] = best_e
        for d in range(k):
            step[d] = (hi[r, d] - lo[r, d]) / spacing_div / 2
        if not e_out[r] > 0:
            continue
        for _ in range(max_rounds):
            if not step.max() > step_tol:
                break
            best_c, best_o = -math.inf, 0
            for o in range(offsets.shape[0]):
                for d in range(k):
                    cand[d] = min(max(x_out[r, d] + offsets[o, d] * step[d], lo[r, d]),
                                  hi[r, d])
                ec = _score(robust, nominal, cone, lengths, n_bins, bins, face, r, cand, u, w)
                if ec > best_c:
                    best_c, best_o = ec, o
            better = best_c > e_out[r]
            if better:
                for d in range(k):
                    x_out[r, d] = min(max(x_out[r, d] + offsets[best_o, d] * step[d],
                                          lo[r, d]), hi[r, d])
                e_out[r] = best_c
            if always or not better:
                for d in range(k):
                    step[d] /= shrink
    return x_out, e_out


def warm_up() -> None:
    """Compile, or read from numba's cache, the kernel (calls on empty inputs)."""
    z3 = np.zeros((0, 4, 2))
    for k, n in ((2, 2), (3, 3), (2, 3)):
        face = np.zeros((8, 1 if k < n else 0))
        search(z3, z3, np.zeros(0, dtype=np.bool_), np.zeros((0, n)), 0, 1, face,
               np.zeros((0, k)), np.zeros((0, k)), np.zeros((1, k)), np.zeros((1, k)), 1.0, 2.0,
               True, 0.5, 12)

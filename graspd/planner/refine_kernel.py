"""``refine.search_contacts`` compiled with numba (the ``fast`` extra), same results.

The numpy search runs its rounds (the coarse grid, then up to ``MAX_ROUNDS`` zooms or pattern
steps) over all grasps at once, each round a dozen array calls around one hull test; here each
grasp runs its own rounds (they never interact) with the same candidates in the same order,
and the robust and nominal hull tests of a candidate are ``hull_kernel.hull_epsilon``. The
wrenches come from the same numbers as ``refine._Tables``' (the cones of each region and error
bin, ``refine._region_tables``, looked up by each contact), so every epsilon is the numpy one
bit for bit: each grasp's cone edges (force and the two torque terms, per contact,
error bin and edge) are computed once, before its search; a candidate only adds u times the
torque's slope. Both parametrisations are here: the contacts' own arc lengths (pairs,
triplets), and the Barrett Hand's face tripods (the thumb's arc length and the fingers'
separation, ``BarrettHand._face_tripods``).
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.forceclosure import MIN_EPSILON
from graspd.planner.hull_kernel import error_bin, grasp_cones, hull_epsilon, verified_one
from graspd.planner.jit import jit, jit_inline


@jit
def _edge(start, direction, normal, mu, center, scale, r, e, out):  # type: ignore[no-untyped-def]
    """Cone edge ``e`` (0: n + mu t, 1: n - mu t) of a contact on region r, as
    ``refine._Tables._edges`` computes it: ``out`` = fx, fy, tau0, tau1 (its torque at arc
    length u is tau0 + u tau1)."""
    nx, ny = normal[r, 0], normal[r, 1]
    unit = 1.0 / np.sqrt(1.0 + mu * mu)
    smu = mu if e == 0 else -mu
    fx = (nx + smu * -ny) * unit
    fy = (ny + smu * nx) * unit
    rx, ry = start[r, 0] - center[0], start[r, 1] - center[1]
    out[0], out[1] = fx, fy
    out[2] = (rx * fy - ry * fx) / scale
    out[3] = (direction[r, 0] * fy - direction[r, 1] * fx) / scale


@jit
def _grasp_edges(start, direction, normal, mu_robust, mu_nominal, center, scale, regions,  # type: ignore[no-untyped-def]
                 robust, nominal):
    """Every cone edge of a grasp on ``regions`` (n,), once per grasp (they do not depend on
    the arc lengths): ``robust`` (n, bins, 2, 4) per contact, error bin and edge,
    ``nominal`` (n, 2, 4)."""
    for j in range(robust.shape[0]):
        r = regions[j]
        for e in range(2):
            for b in range(robust.shape[1]):
                _edge(start, direction, normal, mu_robust[r, b], center, scale, r, e,
                      robust[j, b, e])
            _edge(start, direction, normal, mu_nominal, center, scale, r, e, nominal[j, e])


@jit_inline
def _epsilon(robust, nominal, cone, lengths, n_bins, regions, u, w):  # type: ignore[no-untyped-def]
    """``_Tables.epsilon`` of a grasp on ``regions`` (its edges ``robust``, ``nominal``) with
    contacts at arc lengths ``u`` (n,): the nominal epsilon where the narrowed cones are in
    force closure, else 0 (``w``: a (3, 2n) buffer)."""
    n = u.size
    ok = True
    for j in range(n):
        r = regions[j]
        b = error_bin(u[j], lengths[r], n_bins)
        ok = ok and cone[r, b]
        for e in range(2):
            t = robust[j, b, e]
            p = e * n + j
            w[0, p], w[1, p], w[2, p] = t[0], t[1], t[2] + u[j] * t[3]
    if not ok or not hull_epsilon(w) > MIN_EPSILON:
        return 0.0
    for j in range(n):
        for e in range(2):
            t = nominal[j, e]
            p = e * n + j
            w[0, p], w[1, p], w[2, p] = t[0], t[1], t[2] + u[j] * t[3]
    return hull_epsilon(w)


@jit_inline
def _score(robust, nominal, cone, lengths, n_bins, face, r, regions, x, u, w):  # type: ignore[no-untyped-def]
    """The search's objective at ``x`` for grasp r (on ``regions``): its contacts' epsilon;
    with ``face`` (rows foot0, foot1, face length, p0, p1 per grasp, then fingertip radius,
    wrist width, reach) x is (thumb arc length, separation), 0 where that places no face
    tripod."""
    if face.shape[1] == 0:
        for j in range(x.size):
            u[j] = x[j]
        return _epsilon(robust, nominal, cone, lengths, n_bins, regions, u, w)
    ut, sep = x[0], x[1]
    f = face[0, r] + face[1, r] * ut
    u[0], u[1], u[2] = f - sep / 2, f + sep / 2, ut
    radius, wrist, reach = face[5, 0], face[6, 0], face[7, 0]
    fits = ((u[0] >= radius) and (u[1] <= face[2, r] - radius)
            and (sep <= wrist + 2 * (face[3, r] + face[4, r] * ut) * reach))
    if not fits:
        return 0.0
    return _epsilon(robust, nominal, cone, lengths, n_bins, regions, u, w)


@jit
def search(start, direction, normal, idx, mu_robust, mu_nominal, center, scale, cone,  # type: ignore[no-untyped-def]
           lengths, n_bins, face, lo, hi, frac, offsets, spacing_div, shrink, always, step_tol,
           max_rounds):
    """The best point x (B, k) and its epsilon (B,) per grasp on regions ``idx`` (B, n): the
    coarse grid ``frac``, then rounds of ``offsets`` around the best (``refine._descend``).
    Per region (R, ...): the segments, the narrowed cones' friction and where a contact may
    go per error bin (R, bins); the nominal friction ``mu_nominal``."""
    B, k = lo.shape
    n = idx.shape[1]
    robust = np.empty((n, mu_robust.shape[1], 2, 4))
    nominal = np.empty((n, 2, 4))
    x_out, e_out = np.zeros((B, k)), np.zeros(B)
    w = np.empty((3, 2 * n))
    u = np.empty(n)
    xg = np.empty(k)
    cand = np.empty(k)
    step = np.empty(k)
    for r in range(B):
        regions = idx[r]
        _grasp_edges(start, direction, normal, mu_robust, mu_nominal, center, scale, regions,
                     robust, nominal)
        best_e = -math.inf
        for g in range(frac.shape[0]):
            for d in range(k):
                xg[d] = lo[r, d] + frac[g, d] * (hi[r, d] - lo[r, d])
            eg = _score(robust, nominal, cone, lengths, n_bins, face, r, regions, xg, u, w)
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
                ec = _score(robust, nominal, cone, lengths, n_bins, face, r, regions, cand, u,
                            w)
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


@jit
def adopt(start, direction, normal, length, n_bins, robust_deg, cos_robust, tan_robust, idx,  # type: ignore[no-untyped-def]
          rows, u, e, mu, cx, cy, scale, focus, use_focus, contacts, eps):
    """``refine.refine``'s end: each searched grasp ``rows[t]`` that found a point (e > 0)
    scored at its arc lengths ``u[t]`` (``verified_at``, as the numpy path's
    ``verified_epsilon_at``), and those contacts and that epsilon written to ``contacts``,
    ``eps`` where it beats theirs."""
    n = idx.shape[1]
    w = np.empty((3, 2 * n))
    mu_row = np.full(n, mu)
    c, nrm = np.empty((n, 2)), np.empty((n, 2))
    half, lim, tan = np.empty(n), np.empty(n), np.empty(n)
    for t in range(rows.size):
        if not e[t] > 0:
            continue
        b = rows[t]
        grasp_cones(start, direction, normal, length, n_bins, robust_deg, cos_robust,
                    tan_robust, idx[b], u[t], True, c, nrm, half, lim, tan)
        nominal = verified_one(c, nrm, half, lim, tan, mu_row, cx, cy, scale, focus, b,
                               use_focus, w)
        if nominal > eps[b]:
            contacts[b] = c
            eps[b] = nominal


def warm_up() -> None:
    """Compile, or read from numba's cache, the kernel (calls on empty inputs)."""
    z2, z1 = np.zeros((0, 2)), np.zeros(0)
    for k, n in ((2, 2), (3, 3), (2, 3)):
        face = np.zeros((8, 1 if k < n else 0))
        search(z2, z2, z2, np.zeros((0, n), dtype=np.int64), np.zeros((0, 1)), 0.3,
               np.zeros(2), 1.0, np.zeros((0, 1), dtype=np.bool_), z1, 0, face,
               np.zeros((0, k)), np.zeros((0, k)), np.zeros((1, k)), np.zeros((1, k)), 1.0,
               2.0, True, 0.5, 12)
        if k == n:
            t, h = np.zeros((0, 1)), np.zeros((0, n))
            adopt(z2, z2, z2, z1, 0, t, t, t, np.zeros((0, n), dtype=np.int64),
                  np.zeros(0, dtype=np.int64), h, z1, 0.3, 0.0, 0.0, 1.0, z2, True,
                  np.zeros((0, n, 2)), z1)

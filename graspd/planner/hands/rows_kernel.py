"""The numpy glue around the Barrett Hand's compiled wrist search, compiled with numba
(optional): the per-row tables of ``tripods.tripod_rows`` and ``TripodEvaluator``, and the
solutions ``BarrettHand._build`` makes of the chosen rows (``solve_tripod`` and
``solve_isosceles``, the GraspSet's columns). Each was ~0.1-0.3 ms of small numpy calls per
plan.

Same results, bit for bit: the same operations in the same order (``np.linalg.norm`` of a
2-vector is sqrt(x*x + y*y); ``einsum("mk,mk->m")`` of 2-vectors accumulates from zero,
(0 + a0 b0) + a1 b1, which differs from a0 b0 + a1 b1 only in the sign of a zero). numpy's
trigonometry stays numpy's, between the kernels: the angles of the normals and desired
pushes (``np.arctan2``, on arrays of the same layout as the numpy code's), the cos and sin of
the chosen orientations and spreads, the spreads' and orientations' angles and degrees.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.jit import jit, nan_max


@jit
def tripod_rows(contacts, focus, desired, override, normals, centroid, n_fl, n_cd, thumbs):  # type: ignore[no-untyped-def]
    """``tripods.tripod_rows`` from the triplets' contacts, foci, (K, 3, 2) desired
    overrides (used where ``override`` and not nan), normals, centroids (K, 2), norms (K,)
    and thumbs (K,: < 0 for all three). Returns the row tables (index arrays, then the
    (P, ...) gathers, then the (rows, P) tables) and the normals and desired pushes as
    (P, 6): the layout whose transpose the numpy code takes np.arctan2 of."""
    K = contacts.shape[0]
    P = 0
    for k in range(K):
        P += 3 if thumbs[k] < 0 else 1
    des_k = np.empty((K, 3, 2))
    for k in range(K):
        for i in range(3):
            vx, vy = focus[k, 0] - contacts[k, i, 0], focus[k, 1] - contacts[k, i, 1]
            n = math.sqrt(vx * vx + vy * vy)
            div = n if n > 0 else 1.0
            ux, uy = vx / div, vy / div
            if override:
                ox, oy = desired[k, i, 0], desired[k, i, 1]
                ux = ux if ox != ox else ox
                uy = uy if oy != oy else oy
            des_k[k, i, 0], des_k[k, i, 1] = ux, uy
    tri = np.empty(P, dtype=np.int64)
    thumb = np.empty(P, dtype=np.int64)
    ia = np.empty(P, dtype=np.int64)
    ib = np.empty(P, dtype=np.int64)
    c3 = np.empty((P, 2))
    ca = np.empty((P, 2))
    cb = np.empty((P, 2))
    des_p = np.empty((P, 3, 2))
    nrm_p = np.empty((P, 3, 2))
    cent = np.empty((P, 2))
    fl = np.empty(P)
    cd = np.empty(P)
    rel = np.empty((4, P))
    g8 = np.empty((8, P))
    nrm = np.empty((6, P))
    nrm_t = np.empty((P, 6))
    des_t = np.empty((P, 6))
    on = np.empty((3, P))
    focus_rel = np.empty((2, P))
    first = (1, 0, 0)
    second = (2, 2, 1)
    p = 0
    for k in range(K):
        lo, hi = (0, 3) if thumbs[k] < 0 else (thumbs[k], thumbs[k] + 1)
        for j in range(lo, hi):
            a, b = first[j], second[j]
            tri[p], thumb[p], ia[p], ib[p] = k, j, a, b
            for x in range(2):
                c3[p, x] = contacts[k, j, x]
                ca[p, x] = contacts[k, a, x]
                cb[p, x] = contacts[k, b, x]
                cent[p, x] = centroid[k, x]
                for i in range(3):
                    des_p[p, i, x] = des_k[k, i, x]
                    nrm_p[p, i, x] = normals[k, i, x]
            fl[p], cd[p] = n_fl[k], n_cd[k]
            rax, ray = ca[p, 0] - c3[p, 0], ca[p, 1] - c3[p, 1]
            rbx, rby = cb[p, 0] - c3[p, 0], cb[p, 1] - c3[p, 1]
            rel[0, p], rel[1, p], rel[2, p], rel[3, p] = rax, ray, rbx, rby
            g8[0, p], g8[1, p], g8[2, p], g8[3, p] = ray, rby, rax, rbx
            g8[4, p], g8[5, p], g8[6, p], g8[7, p] = -rax, -rbx, ray, rby
            for q, i in enumerate((a, b, j)):
                nx, ny = normals[k, i, 0], normals[k, i, 1]
                dx, dy = des_k[k, i, 0], des_k[k, i, 1]
                nrm[2 * q, p], nrm[2 * q + 1, p] = nx, ny
                nrm_t[p, 2 * q], nrm_t[p, 2 * q + 1] = nx, ny
                des_t[p, 2 * q], des_t[p, 2 * q + 1] = dx, dy
                on[q, p] = 1.0 if (dx != 0 or dy != 0) else 0.0
            focus_rel[0, p] = c3[p, 0] - centroid[k, 0]
            focus_rel[1, p] = c3[p, 1] - centroid[k, 1]
            p += 1
    return (tri, thumb, ia, ib, c3, ca, cb, des_p, nrm_p, cent, fl, cd, rel, g8, nrm, on,
            focus_rel, nrm_t, des_t)


@jit
def evaluator_rows(g8, alpha, delta, delta_on, focus_rel, n_fl, n_cd, rel, nrm, eta):  # type: ignore[no-untyped-def]
    """``TripodEvaluator``'s per-row tables: the slacks' (11, P), Q's (10, P) and prune's
    (13, P)."""
    P = g8.shape[1]
    slack = np.empty((11, P))
    q = np.empty((10, P))
    prune = np.empty((13, P))
    for p in range(P):
        for i in range(8):
            slack[i, p] = g8[i, p]
        for i in range(3):
            slack[8 + i, p] = alpha[i, p]
            q[i, p] = delta[i, p]
            q[3 + i, p] = delta_on[i, p]
        q[6, p], q[7, p], q[8, p], q[9, p] = focus_rel[0, p], focus_rel[1, p], n_fl[p], n_cd[p]
        rax, ray, rbx, rby = rel[0, p], rel[1, p], rel[2, p], rel[3, p]
        sx, sy, dx, dy = rax + rbx, ray + rby, rax - rbx, ray - rby
        Ld, Lh = math.hypot(sx, sy), math.hypot(dx, dy)
        n_max = nrm[0, p] ** 2 + nrm[1, p] ** 2
        for i in range(1, 3):
            n_max = nan_max(n_max, nrm[2 * i, p] ** 2 + nrm[2 * i + 1, p] ** 2)
        row = (rax, ray, rbx, rby, nan_max(math.hypot(rax, ray), math.hypot(rbx, rby)) / eta,
               sx, sy, dx, dy, Ld, Lh, math.hypot(Ld, Lh), math.sqrt(n_max))
        for i in range(13):
            prune[i, p] = row[i]
    return slack, q, prune


@jit
def built_tripods(c3, ca, cb, ia, ib, thumb, triplet, contacts, desired, built, cos_t, sin_t,  # type: ignore[no-untyped-def]
                  sin_p, cos_p, spread, w):
    """``BarrettHand._build``'s solutions of rows ``built`` at orientations of cos and sin
    ``cos_t``, ``sin_t`` (numpy's), isosceles where ``spread`` (per built row) is finite,
    at spreads of sin and cos ``sin_p``, ``cos_p``: of those with finite extensions and
    focus, the rows kept, the spread's sin and cos, extensions,
    wrist, focus, u's components, closing directions, finger sources and contacts, and the
    kept rows' triplets, thumbs and desired pushes (of ``desired`` (P, 3, 2)) per finger."""
    M = built.size
    ok = np.zeros(M, dtype=np.bool_)
    sp_all = np.empty(M)
    cp_all = np.empty(M)
    d_all = np.empty((M, 3))
    x_all = np.empty(M)
    f1_all = np.empty(M, dtype=np.bool_)
    hw = w / 2
    n = 0
    for m in range(M):
        r = built[m]
        c, s = cos_t[m], sin_t[m]
        vx, vy = -s, c
        rax, ray = ca[r, 0] - c3[r, 0], ca[r, 1] - c3[r, 1]
        aa = (0.0 + rax * vx) + ray * vy
        pa = (0.0 + rax * c) + ray * s
        if math.isfinite(spread[m]):  # solve_isosceles
            f1 = aa >= 0
            a1 = abs(aa)
            a2 = a1
            p1 = pa
            sp, cp = sin_p[m], cos_p[m]
        else:  # solve_tripod
            rbx, rby = cb[r, 0] - c3[r, 0], cb[r, 1] - c3[r, 1]
            ab = (0.0 + rbx * vx) + rby * vy
            pb = (0.0 + rbx * c) + rby * s
            f1 = aa >= ab
            a1 = aa if f1 else ab
            a2 = -(ab if f1 else aa)
            p1 = pa if f1 else pb
            h = p1 - (pb if f1 else pa)
            diff = a1 - a2
            rr = math.hypot(diff, h)
            sp = abs(diff) / rr
            cp = (h if diff >= 0 else -h) / rr
        d1 = (a1 - hw) / sp
        d2 = (a2 - hw) / sp
        d3 = p1 - d1 * cp
        x = p1 - a1 * cp / sp
        sp_all[m], cp_all[m], x_all[m], f1_all[m] = sp, cp, x, f1
        d_all[m, 0], d_all[m, 1], d_all[m, 2] = d1, d2, d3
        good = math.isfinite(d1) and math.isfinite(d2) and math.isfinite(d3)
        good = good and math.isfinite(c3[r, 0] + x * c) and math.isfinite(c3[r, 1] + x * s)
        ok[m] = good
        if good:
            n += 1
    kept = np.empty(n, dtype=np.int64)
    sin_phi = np.empty(n)
    cos_phi = np.empty(n)
    d = np.empty((n, 3))
    wrist = np.empty((n, 2))
    focus = np.empty((n, 2))
    ux = np.empty(n)
    uy = np.empty(n)
    closing = np.empty((n, 3, 2))
    src = np.empty((n, 3), dtype=np.int64)
    cont = np.empty((n, 3, 2))
    tri = np.empty(n, dtype=np.int64)
    thumb_k = np.empty(n, dtype=np.int64)
    des = np.empty((n, 3, 2))
    i = 0
    for m in range(M):
        if not ok[m]:
            continue
        r = built[m]
        c, s = cos_t[m], sin_t[m]
        sp, cp, x = sp_all[m], cp_all[m], x_all[m]
        kept[i], sin_phi[i], cos_phi[i] = r, sp, cp
        for f in range(3):
            d[i, f] = d_all[m, f]
        wrist[i, 0], wrist[i, 1] = c3[r, 0] + d_all[m, 2] * c, c3[r, 1] + d_all[m, 2] * s
        focus[i, 0], focus[i, 1] = c3[r, 0] + x * c, c3[r, 1] + x * s
        ux[i], uy[i] = c, s
        cux, cuy = cp * c, cp * s
        svx, svy = sp * -s, sp * c
        closing[i, 0, 0], closing[i, 0, 1] = cux + svx, cuy + svy
        closing[i, 1, 0], closing[i, 1, 1] = cux - svx, cuy - svy
        closing[i, 2, 0], closing[i, 2, 1] = -c, -s
        if f1_all[m]:
            src[i, 0], src[i, 1] = ia[r], ib[r]
        else:
            src[i, 0], src[i, 1] = ib[r], ia[r]
        src[i, 2] = thumb[r]
        t = triplet[r]
        tri[i], thumb_k[i] = t, thumb[r]
        for f in range(3):
            cont[i, f, 0], cont[i, f, 1] = contacts[t, src[i, f], 0], contacts[t, src[i, f], 1]
            des[i, f, 0], des[i, f, 1] = desired[r, src[i, f], 0], desired[r, src[i, f], 1]
        i += 1
    return kept, sin_phi, cos_phi, d, wrist, focus, ux, uy, closing, src, cont, tri, thumb_k, des


def warm_up() -> None:
    """Compile, or read from numba's cache, every kernel (a call on empty inputs)."""
    z, zi = np.zeros(0), np.zeros(0, dtype=np.int64)
    k3, k2 = np.zeros((0, 3, 2)), np.zeros((0, 2))
    tripod_rows(k3, k2, k3, False, k3, k2, z, z, zi)
    evaluator_rows(np.zeros((8, 0)), np.zeros((3, 0)), np.zeros((3, 0)), np.zeros((3, 0)),
                   np.zeros((2, 0)), z, z, np.zeros((4, 0)), np.zeros((6, 0)), 1.0)
    built_tripods(k2, k2, k2, zi, zi, zi, zi, k3, k3, zi, z, z, z, z, z, 1.0)

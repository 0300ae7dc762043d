"""The Barrett Hand's pair path compiled with numba (optional): the virtual finger
(``BarrettHand._virtual_finger``, ~0.2 ms of numpy calls on every plan) and the face tripods'
spread search (``BarrettHand._face_grid``, three grids per plan with face tripods, ~0.25 ms
each).

Same results, bit for bit: the same operations in the same order (``np.linalg.norm`` of a
2-vector is sqrt(x*x + y*y), not hypot; a sum over 3 is sequential, numpy's sum of the 3 x 3
extension differences is its pairwise sum: 8 in a tree, then the 9th; argmin and argmax take
the first index). The one thing not repeated here is numpy's ``arctan2`` (its own vector
routine differs from the C library's in the last bit), and with it numpy's sin and cos:

* the virtual finger: the wrist orientations stay numpy's (the caller takes them from ``u``),
  and a finger's cone verdict (angle > beta) is decided here only where the C library's angle
  is farther than ``CONE_UNSURE_RAD`` from beta, far beyond any last-bit difference; a grasp
  whose verdict hangs on such a finger comes back as ``UNSURE`` and the caller decides it
  with numpy's ``pushes_outside_cones``;
* the spread search runs in two halves, ``face_geometry`` (the isosceles solutions, the cone
  slack, each push against its desired direction) and ``face_choose`` (the slacks, Q, the
  choices), with numpy's sin, cos and arctan2 of the spreads and arctan2 of the pushes'
  angles between them.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.jit import jit, nan_max, nan_min

# Reason codes, in the numpy path's order of precedence (NONE: feasible, or no geometry).
NONE, NO_ROOM, SPREAD, EXTENSION_LOW, EXTENSION_HIGH, CONE, UNSURE = range(7)
CONE_UNSURE_RAD = 1e-9  # atan2 and np.arctan2 agree to a few 1e-16 rad here


@jit
def virtual_finger(c, regs, ids, start, end, normal, length, w, tip_r_mm, room_tol_mm,  # type: ignore[no-untyped-def]
                   phi_lo, phi_hi, d_lo, d_hi, cones, beta_rad):
    """Squeeze pairs' contacts ``c`` (B, 2, 2) and region ids ``regs`` (B, 2) on the region
    table (``ids`` sorted; ``start``, ``end``, ``normal`` (T, 2), ``length`` (T,)): per grasp
    (row 2b + thumb: pair b, its contact ``thumb`` the thumb's) has (the finger lines meet the
    other region), the reason code, u, the wrist, extensions (R, 3), contacts (R, 3, 2)."""
    B = c.shape[0]
    R = 2 * B
    has = np.zeros(R, dtype=np.bool_)
    code = np.zeros(R, dtype=np.int64)
    u = np.zeros((R, 2))
    wrist = np.zeros((R, 2))
    d = np.zeros((R, 3))
    contacts = np.zeros((R, 3, 2))
    hw = w / 2
    lo_room = tip_r_mm - room_tol_mm
    for r in range(R):
        b, th = r // 2, r % 2
        ot = 1 - th
        ro = np.searchsorted(ids, regs[b, ot])
        rt = np.searchsorted(ids, regs[b, th])
        ctx, cty = c[b, th, 0], c[b, th, 1]
        cvx, cvy = c[b, ot, 0], c[b, ot, 1]
        dx, dy = cvx - ctx, cvy - cty
        nrm = math.sqrt(dx * dx + dy * dy)
        half = nrm / 2
        div = nrm if nrm > 0 else 1.0
        ux, uy = dx / div, dy / div
        vx, vy = -uy, ux
        wx, wy = (ctx + cvx) / 2, (cty + cvy) / 2
        sx, sy = end[ro, 0] - start[ro, 0], end[ro, 1] - start[ro, 1]
        slen = math.sqrt(sx * sx + sy * sy)
        sdiv = slen if slen > 0 else 1.0
        tx, ty = sx / sdiv, sy / sdiv
        den = tx * uy - ty * ux
        ok = abs(den) > 1e-12
        if not ok:
            den = 1.0
        hw_v_x, hw_v_y = hw * vx, hw * vy
        room = True
        finite = True
        mus = np.empty(2)
        for f in range(2):
            if f == 0:
                px, py = wx + hw_v_x, wy + hw_v_y
            else:
                px, py = wx - hw_v_x, wy - hw_v_y
            relx, rely = px - start[ro, 0], py - start[ro, 1]
            if ok:
                lam = (relx * uy - rely * ux) / den
                mu = (relx * ty - rely * tx) / den
            else:
                lam = np.nan
                mu = np.nan
            mus[f] = mu
            if not np.isfinite(lam):
                finite = False
            if not (lam >= lo_room and lam <= (length[ro] - tip_r_mm) + room_tol_mm):
                room = False
            contacts[r, f, 0] = px + mu * ux
            contacts[r, f, 1] = py + mu * uy
        contacts[r, 2, 0], contacts[r, 2, 1] = ctx, cty
        d[r, 0], d[r, 1], d[r, 2] = mus[0], mus[1], half
        u[r, 0], u[r, 1] = ux, uy
        wrist[r, 0], wrist[r, 1] = wx, wy
        has[r] = finite
        if not finite:
            continue
        if not room:
            code[r] = NO_ROOM
            continue
        if phi_lo > 0.0 or phi_hi < 0.0:
            code[r] = SPREAD
            continue
        low = high = False
        for f in range(3):
            if d[r, f] < d_lo:
                low = True
            if d[r, f] > d_hi:
                high = True
        if low:
            code[r] = EXTENSION_LOW
            continue
        if high:
            code[r] = EXTENSION_HIGH
            continue
        if not cones:
            continue
        outside = unsure = False
        for f in range(3):  # pushes -closing: -u, -u, u against normals[ro], [ro], [rt]
            row = rt if f == 2 else ro
            ax, ay = (ux, uy) if f == 2 else (-ux, -uy)
            bx, by = normal[row, 0], normal[row, 1]
            ang = math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by)
            if abs(ang - beta_rad) <= CONE_UNSURE_RAD:
                unsure = True
            elif ang > beta_rad:
                outside = True
        if outside:
            code[r] = CONE
        elif unsure:
            code[r] = UNSURE
    return has, code, u, wrist, d, contacts


@jit
def virtual_grasps(has, code, u, wrist, d, contacts, meta, infeasible):  # type: ignore[no-untyped-def]
    """The grasps ``_virtual_finger`` returns, from ``virtual_finger``'s (its UNSURE codes
    decided): those with a geometry (``infeasible``) or only the feasible ones, as the
    GraspSet's columns (``meta`` (B, 4): each pair's region ids, object and index); and the
    rejection counts' parts: how many grasps have no geometry, and the codes of those with
    a geometry and a reason, in grasp order. u's components come back for numpy's arctan2;
    the desired pushes (each contact's toward the other: -u, -u, u) for the quality."""
    R = has.size
    K = 0
    n_none = 0
    n_why = 0
    for r in range(R):
        if not has[r]:
            n_none += 1
            continue
        if code[r] != NONE:
            n_why += 1
        if infeasible or code[r] == NONE:
            K += 1
    why = np.empty(n_why, dtype=np.int64)
    kept_code = np.empty(K, dtype=np.int64)
    obj = np.empty(K, dtype=np.int64)
    index = np.empty(K, dtype=np.int64)
    thumb = np.empty(K, dtype=np.int64)
    ux = np.empty(K)
    uy = np.empty(K)
    ext = np.empty((K, 3))
    wrist_k = np.empty((K, 2))
    focus = np.empty((K, 2))
    con = np.empty((K, 3, 2))
    closing = np.empty((K, 3, 2))
    desired = np.empty((K, 3, 2))
    regions = np.empty((K, 3), dtype=np.int64)
    source = np.empty((K, 3), dtype=np.int64)
    feasible = np.empty(K, dtype=np.bool_)
    k = 0
    j = 0
    for r in range(R):
        if not has[r]:
            continue
        if code[r] != NONE:
            why[j] = code[r]
            j += 1
        if not (infeasible or code[r] == NONE):
            continue
        b, th = r // 2, r % 2
        ot = 1 - th
        kept_code[k] = code[r]
        obj[k], index[k], thumb[k] = meta[b, 2], meta[b, 3], th
        ux[k], uy[k] = u[r, 0], u[r, 1]
        for f in range(3):
            ext[k, f] = d[r, f]
            con[k, f, 0], con[k, f, 1] = contacts[r, f, 0], contacts[r, f, 1]
        for f in range(2):
            closing[k, f, 0], closing[k, f, 1] = u[r, 0], u[r, 1]
            desired[k, f, 0], desired[k, f, 1] = -u[r, 0], -u[r, 1]
            regions[k, f], source[k, f] = meta[b, ot], ot
        closing[k, 2, 0], closing[k, 2, 1] = -u[r, 0], -u[r, 1]
        desired[k, 2, 0], desired[k, 2, 1] = u[r, 0], u[r, 1]
        regions[k, 2], source[k, 2] = meta[b, th], th
        wrist_k[k, 0], wrist_k[k, 1] = wrist[r, 0], wrist[r, 1]
        focus[k, 0], focus[k, 1] = wrist[r, 0], wrist[r, 1]
        feasible[k] = code[r] == NONE
        k += 1
    return (n_none, why, kept_code, obj, index, thumb, ux, uy, ext, wrist_k, focus, con,
            closing, desired, regions, source, feasible)


@jit
def face_geometry(c3, ca, cb, ia, ib, thumb, normals, desired, cos_t, sin_t, sin_p, cos_p,  # type: ignore[no-untyped-def]
                  m, w, cone_cos):
    """``solve_isosceles`` and the parts of ``_slack_matrix`` and ``_score`` before numpy's
    arctan2, for the face tripods' rows (P) at m spreads each (grid row r: row r // m; wrist
    orientation cos_t, sin_t, spread sin_p, cos_p (M,)): extensions (M, 3), focus (M, 2), the
    side slack's a, the least push-normal cos minus ``cone_cos`` (nan: cones off, then 1),
    and cross and dot (M, 3) of each push with its desired direction."""
    M = cos_t.shape[0]
    d = np.empty((M, 3))
    focus = np.empty((M, 2))
    side = np.empty(M)
    cone = np.empty(M)
    cross = np.empty((M, 3))
    dot = np.empty((M, 3))
    hw = w / 2
    push = np.empty((3, 2))
    for r in range(M):
        i = r // m
        ux, uy = cos_t[r], sin_t[r]
        vx, vy = -sin_t[r], cos_t[r]
        rax, ray = ca[i, 0] - c3[i, 0], ca[i, 1] - c3[i, 1]
        aa = rax * vx + ray * vy
        f1 = aa >= 0
        a = abs(aa)
        p = rax * ux + ray * uy
        sp, cp = sin_p[r], cos_p[r]
        d1 = (a - hw) / sp
        d3 = p - d1 * cp
        x = p - a * cp / sp
        d[r, 0], d[r, 1], d[r, 2] = d1, d1, d3
        focus[r, 0], focus[r, 1] = c3[i, 0] + x * ux, c3[i, 1] + x * uy
        side[r] = a
        cux, cuy, svx, svy = cp * ux, cp * uy, sp * vx, sp * vy
        push[0, 0], push[0, 1] = -(cux + svx), -(cuy + svy)
        push[1, 0], push[1, 1] = -(cux - svx), -(cuy - svy)
        push[2, 0], push[2, 1] = ux, uy  # -(-u)
        src0 = ia[i] if f1 else ib[i]
        src1 = ib[i] if f1 else ia[i]
        least = 0.0
        for f in range(3):
            s = src0 if f == 0 else src1 if f == 1 else thumb[i]
            px, py = push[f, 0], push[f, 1]
            c_n = px * normals[i, s, 0] + py * normals[i, s, 1]
            least = c_n if f == 0 else nan_min(least, c_n)
            bx, by = desired[i, s, 0], desired[i, s, 1]
            cross[r, f] = px * by - py * bx
            dot[r, f] = (0.0 + px * bx) + py * by  # einsum's: from +0 (a zero desired push)
        cone[r] = 1.0 if cone_cos != cone_cos else least - cone_cos
    return d, focus, side, cone, cross, dot


@jit
def _finite_or_neg_inf(x):  # type: ignore[no-untyped-def]
    return x if np.isfinite(x) else -np.inf


@jit
def face_choose(d, focus, side, cone, phi_a, ang, phi, centroid, n_fl, n_cd, eta, n_fe,  # type: ignore[no-untyped-def]
                phi_lo, phi_hi, d_lo, d_hi):
    """The rest of ``BarrettHand._face_grid`` from ``face_geometry``'s columns, numpy's spreads
    ``phi_a`` (arctan2 of sin, cos) and push angles ``ang`` (M, 3), at the spreads ``phi``
    (P, m): per row the best spread, its Q, whether the reach bounds fail at every spread
    and the worst reach bound where they came closest."""
    P, m = phi.shape
    best_phi = np.empty(P)
    best_q = np.empty(P)
    lack = np.empty(P, dtype=np.bool_)
    worst = np.empty(P, dtype=np.int64)
    S = np.empty((m, 5))
    q = np.empty(m)
    sq = np.empty(9)
    for i in range(P):
        for j in range(m):
            r = i * m + j
            lo = min_hi = 0.0
            for f in range(3):
                a_lo = d[r, f] - d_lo
                a_hi = d_hi - d[r, f]
                lo = a_lo if f == 0 else nan_min(lo, a_lo)
                min_hi = a_hi if f == 0 else nan_min(min_hi, a_hi)
            S[j, 0] = _finite_or_neg_inf(side[r] / eta)
            S[j, 1] = _finite_or_neg_inf(nan_min(phi_a[r] - phi_lo, phi_hi - phi_a[r]))
            S[j, 2] = _finite_or_neg_inf(lo / eta)
            S[j, 3] = _finite_or_neg_inf(min_hi / eta)
            S[j, 4] = _finite_or_neg_inf(cone[r])
            ok = S[j, 0] > 0 and S[j, 1] > 0 and S[j, 2] > 0 and S[j, 3] > 0 and S[j, 4] > 0
            fl = 0.0
            for f in range(3):
                fl += ang[r, f] ** 2
            for a in range(3):  # numpy's pairwise sum of the 9 squares: 8, then the last
                for b in range(3):
                    e = d[r, a] - d[r, b]
                    sq[3 * a + b] = e * e
            fe = 0.5 * ((((sq[0] + sq[1]) + (sq[2] + sq[3])) + ((sq[4] + sq[5])
                                                                + (sq[6] + sq[7]))) + sq[8])
            dx, dy = focus[r, 0] - centroid[i, 0], focus[r, 1] - centroid[i, 1]
            cd = math.sqrt(dx * dx + dy * dy)
            qq = fl / n_fl[i] + fe / n_fe + cd / n_cd[i]
            q[j] = qq if ok and np.isfinite(qq) else np.inf
        k = 0
        for j in range(1, m):
            if q[j] < q[k]:
                k = j
        jb = 0
        best_close = -np.inf
        for j in range(m):
            close = min(S[j, 1], min(S[j, 2], S[j, 3]))
            if j == 0 or close > best_close:
                jb, best_close = j, close
        no_reach = best_close < 0
        if no_reach:
            fallback = jb
        else:
            fallback = 0
            best_cone = -np.inf
            for j in range(m):
                close = min(S[j, 1], min(S[j, 2], S[j, 3]))
                c = S[j, 4] if close >= 0 else -np.inf
                if j == 0 or c > best_cone:
                    fallback, best_cone = j, c
        w = 0
        for b in range(1, 3):
            if S[jb, 1 + b] < S[jb, 1 + w]:
                w = b
        best_q[i] = q[k]
        best_phi[i] = phi[i, k if np.isfinite(q[k]) else fallback]
        lack[i] = no_reach
        worst[i] = w
    return best_phi, best_q, lack, worst


@jit
def face_bounds(face, thumb, start, direction, normal, length, margin, w, min_spread, reach,  # type: ignore[no-untyped-def]
                r):
    """``BarrettHand._face_bounds``: per face tripod candidate (rows ``face`` and ``thumb``
    of the region arrays) the search box of (u_t, s) and the placement's parameters, for the
    candidates whose box is not empty (returned first, as indices). The dot products as
    np.einsum's (0 + a0 b0) + a1 b1, the bounds as np.minimum / np.maximum (nan_min, nan_max)."""
    K = face.size
    ok = np.empty(K, dtype=np.int64)
    foot0 = np.empty(K)
    foot1 = np.empty(K)
    lf = np.empty(K)
    p0 = np.empty(K)
    p1 = np.empty(K)
    lo = np.empty((K, 2))
    hi = np.empty((K, 2))
    two_r = 2 * r
    n = 0
    for k in range(K):
        f, t = face[k], thumb[k]
        lt = length[t]
        m = nan_min(margin, lt / 2)
        rx, ry = start[t, 0] - start[f, 0], start[t, 1] - start[f, 1]
        dfx, dfy, nfx, nfy = direction[f, 0], direction[f, 1], normal[f, 0], normal[f, 1]
        dtx, dty = direction[t, 0], direction[t, 1]
        a0 = (0.0 + rx * dfx) + ry * dfy
        a1 = (0.0 + dtx * dfx) + dty * dfy
        b0 = (0.0 + rx * nfx) + ry * nfy
        b1 = (0.0 + dtx * nfx) + dty * nfy
        p_max = nan_max(b0 + b1 * m, b0 + b1 * (lt - m))
        s_hi = nan_min(w + 2 * p_max * reach, length[f] - two_r)
        if not s_hi > min_spread:
            continue
        ok[n] = k
        foot0[n], foot1[n], lf[n], p0[n], p1[n] = a0, a1, length[f], b0, b1
        lo[n, 0], lo[n, 1] = m, min_spread
        hi[n, 0], hi[n, 1] = lt - m, s_hi
        n += 1
    return ok[:n], foot0[:n], foot1[:n], lf[:n], p0[:n], p1[:n], lo[:n], hi[:n]


@jit
def isosceles(rel, rel_tol):  # type: ignore[no-untyped-def]
    """The tripod rows (``rel`` (4, P): the components of ca - c3 and cb - c3) whose finger
    contacts are equally far from the thumb contact to ``rel_tol``: |la - lb| <= rel_tol *
    max(la, lb), la and lb as ``quality.norm``'s sqrt(x*x + y*y) (nan: not)."""
    P = rel.shape[1]
    out = np.empty(P, dtype=np.int64)
    n = 0
    for p in range(P):
        la = math.sqrt(rel[0, p] * rel[0, p] + rel[1, p] * rel[1, p])
        lb = math.sqrt(rel[2, p] * rel[2, p] + rel[3, p] * rel[3, p])
        if abs(la - lb) <= rel_tol * (la if la >= lb else lb):
            out[n] = p
            n += 1
    return out[:n]


def warm_up() -> None:
    """Compile, or read from numba's cache, every kernel (a call on empty inputs)."""
    isosceles(np.zeros((4, 0)), 1e-9)
    pts = np.zeros((0, 2))
    face_bounds(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), pts, pts, pts,
                np.zeros(0), 1.0, 1.0, 2.0, 0.5, 1.0)
    virtual_finger(np.zeros((0, 2, 2)), np.zeros((0, 2), dtype=np.int64),
                   np.zeros(0, dtype=np.int64), pts, pts, pts, np.zeros(0), 1.0, 1.0, 1e-9,
                   0.0, 1.0, 0.0, 1.0, True, 0.5)
    virtual_grasps(np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.int64), pts, pts,
                   np.zeros((0, 3)), np.zeros((0, 3, 2)), np.zeros((0, 4), dtype=np.int64), True)
    z, zi = np.zeros(0), np.zeros(0, dtype=np.int64)
    rows = np.zeros((0, 3, 2))
    d, focus, side, cone, cross, _ = face_geometry(
        pts, pts, pts, zi, zi, zi, rows, rows, z, z, z, z, 1, 1.0, 0.9)
    face_choose(d, focus, side, cone, z, cross, np.zeros((0, 1)), pts, z, z, 1.0, 1.0, 0.0,
                1.0, 0.0, 1.0)

"""The Barrett Hand's virtual finger (``BarrettHand._virtual_finger``) compiled with numba
(optional): ~0.2 ms of numpy calls on every plan for a handful of squeeze pairs.

Same results, bit for bit: the same operations in the same order (``np.linalg.norm`` of a
2-vector is sqrt(x*x + y*y), not hypot; ``line_meets_region``, ``fits_on_region`` and
``_check`` as written). The one thing not repeated here is numpy's ``arctan2`` (its own vector
routine differs from the C library's in the last bit): the wrist orientations stay numpy's
(the caller takes them from ``u``), and a finger's cone verdict (angle > beta) is decided here
only where the C library's angle is farther than ``CONE_UNSURE_RAD`` from beta, far beyond
any last-bit difference; a grasp whose verdict hangs on such a finger comes back as
``UNSURE`` and the caller decides it with numpy's ``pushes_outside_cones``.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.jit import jit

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


def warm_up() -> None:
    """Compile, or read from numba's cache, every kernel (a call on empty inputs)."""
    pts = np.zeros((0, 2))
    virtual_finger(np.zeros((0, 2, 2)), np.zeros((0, 2), dtype=np.int64),
                   np.zeros(0, dtype=np.int64), pts, pts, pts, np.zeros(0), 1.0, 1.0, 1e-9,
                   0.0, 1.0, 0.0, 1.0, True, 0.5)

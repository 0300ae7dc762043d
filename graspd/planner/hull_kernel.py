"""``forceclosure.hull_epsilon_columns`` and ``forceclosure.epsilon`` compiled with numba (the
``fast`` extra).

The same facet test, triple by triple, with the same operations in the same order, so the
results are bit for bit the numpy version's; one loop per grasp instead of a few dozen array
calls per chunk (the refinement and the tolerance search call it hundreds of times per plan,
mostly on small batches), and ``geometry.verified_epsilon`` whole: the robust test and the
nominal epsilon of every grasp in one call. ``graspd.planner.kernels`` decides when it is used.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.forceclosure import MIN_EPSILON, REL_TOL
from graspd.planner.jit import jit, jit_inline, nan_max, nan_min

_SIDE_TOL = REL_TOL * 10  # as forceclosure's (REL_TOL * 10)
@jit
def hull_epsilon_columns(w):  # type: ignore[no-untyped-def]
    """Signed distance from the origin to the nearest facet of each hull of wrenches
    ``w`` (3, m, B); 0 for a flat hull (``forceclosure.hull_epsilon_columns``)."""
    B = w.shape[2]
    out = np.zeros(B)
    if w.shape[1] < 4:
        return out
    for b in range(B):
        out[b] = hull_epsilon(w[:, :, b])
    return out


@jit
def hull_epsilon(w):  # type: ignore[no-untyped-def]
    """The hull test of one grasp's wrenches ``w`` (3, m), m >= 4."""
    m = w.shape[1]
    big = -math.inf
    for p in range(m):
        q = w[0, p] * w[0, p] + w[1, p] * w[1, p] + w[2, p] * w[2, p]
        big = q if p == 0 else nan_max(q, big)
    mag = math.sqrt(big)
    floor = nan_max(mag, 1e-300)
    valid_min = REL_TOL * (floor * floor)
    flat = False
    eps = math.inf
    for i in range(m - 2):
        a0, a1, a2 = w[0, i], w[1, i], w[2, i]
        for j in range(i + 1, m - 1):
            u0, u1, u2 = w[0, j] - a0, w[1, j] - a1, w[2, j] - a2
            for k in range(j + 1, m):
                v0, v1, v2 = w[0, k] - a0, w[1, k] - a1, w[2, k] - a2
                nx = u1 * v2 - u2 * v1
                ny = u2 * v0 - u0 * v2
                nz = u0 * v1 - u1 * v0
                norm = math.sqrt(nx * nx + ny * ny + nz * nz)
                offset = nx * a0 + ny * a1 + nz * a2
                s_max, s_min = -math.inf, math.inf
                first = True
                for p in range(m):
                    if p == i or p == j or p == k:  # noqa: SIM109 (plain compares for numba)
                        continue
                    side = nx * w[0, p] + ny * w[1, p] + nz * w[2, p] - offset
                    if first:
                        s_max = s_min = side
                        first = False
                    else:
                        s_max, s_min = nan_max(side, s_max), nan_min(side, s_min)
                valid = norm > valid_min
                tol = _SIDE_TOL * mag * norm
                below = s_max <= tol
                above = s_min >= -tol
                if valid and below and above:
                    flat = True
                if valid and (below or above):
                    eps = nan_min(eps, (offset if below else -offset) / norm)
    return 0.0 if (flat or not math.isfinite(eps)) else eps

@jit
def near_tables(error, offset):  # type: ignore[no-untyped-def]
    """``RegionArrays.error_table`` and ``offset_table`` of the bins ``error`` (R, bins) and
    ``offset`` (R, bins, else no offsets): per bin the largest of it and its two neighbours
    (np.maximum with the left one, then with the right one), one bin of 0 without bins, 0
    without offsets."""
    rows, bins = error.shape
    near = np.zeros((rows, max(bins, 1)))
    off = np.zeros((rows, max(bins, 1)))
    with_offset = bins > 0 and offset.shape[0] == rows and offset.shape[1] == bins
    for k in range(2 if with_offset else 1):
        x, out = (error, near) if k == 0 else (offset, off)
        for r in range(rows):
            for b in range(bins):
                v = x[r, b]
                if b > 0:
                    v = nan_max(v, x[r, b - 1])
                if b < bins - 1:
                    v = nan_max(v, x[r, b + 1])
                out[r, b] = v
    return near, off


@jit
def narrowed(error, beta_deg, tolerance_deg):  # type: ignore[no-untyped-def]
    """``RegionArrays.cones``' half-angles: min(max(beta - error - tolerance, 0), 89)."""
    out = np.empty(error.shape)
    for r in range(error.shape[0]):
        for b in range(error.shape[1]):
            out[r, b] = nan_min(nan_max((beta_deg - error[r, b]) - tolerance_deg, 0.0), 89.0)
    return out


def warm_up() -> None:
    """Compile, or read from numba's cache, the kernel (a call on empty inputs)."""
    hull_epsilon_columns(np.zeros((3, 6, 0)))
    z = np.zeros((0, 3, 2))
    contact_epsilon(z, z, np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0))
    near_tables(np.zeros((0, 16)), np.zeros((0, 0)))
    narrowed(np.zeros((0, 1)), 15.0, 1.0)
    for n in (2, 3):
        z, h = np.zeros((0, n, 2)), np.zeros((0, n))
        verified(z, z, h, h, h, 0.3, 0.0, 0.0, 1.0, np.zeros((0, 2)), True)
        z2, t = np.zeros((0, 2)), np.zeros((0, 1))
        verified_at(z2, z2, z2, np.zeros(0), 0, t, t, t, np.zeros((0, n), dtype=np.int64), h,
                    z, True, 0.3, 0.0, 0.0, 1.0, np.zeros((0, 2)), True)


@jit
def contact_epsilon(contacts, normals, mu, center, scale):  # type: ignore[no-untyped-def]
    """``forceclosure.epsilon`` of each grasp: contacts, normals (B, n, 2), mu (B, n), center
    (B, 2), scale (B,); the wrenches as ``wrench_columns`` makes them, operation for
    operation."""
    B, n = contacts.shape[0], contacts.shape[1]
    out = np.zeros(B)
    if 2 * n < 4:
        return out
    w = np.empty((3, 2 * n))
    for b in range(B):
        out[b] = _epsilon(contacts[b], normals[b], mu[b], center[b, 0], center[b, 1],
                          scale[b], w)
    return out


@jit_inline
def _epsilon(c, normals, mu, cx, cy, scale, w):  # type: ignore[no-untyped-def]
    """One grasp's epsilon (contacts, normals (n, 2), mu (n,)), its wrenches written to
    ``w`` (3, 2n)."""
    n = c.shape[0]
    for j in range(n):
        nx, ny = normals[j, 0], normals[j, 1]
        length = np.sqrt(nx * nx + ny * ny)
        nx, ny = nx / length, ny / length
        m = mu[j]
        unit = 1.0 / np.sqrt(1.0 + m * m)
        mnx, mny = m * nx, m * ny
        rx, ry = c[j, 0] - cx, c[j, 1] - cy
        for e in range(2):
            ex, ey = (nx - mny, ny + mnx) if e == 0 else (nx + mny, ny - mnx)
            fx, fy = ex * unit, ey * unit
            w[0, e * n + j], w[1, e * n + j] = fx, fy
            w[2, e * n + j] = (rx * fy - ry * fx) / scale
    return hull_epsilon(w)


@jit
def verified(contacts, normals, robust_deg, cos_robust, tan_robust, mu, cx, cy, scale,  # type: ignore[no-untyped-def]
             focus, use_focus):
    """``geometry.verified_epsilon`` of each grasp (B, n = 2 or 3): the robust test with the
    narrowed cones (half-angles ``robust_deg``, their cosines and tangents from numpy) -
    Nguyen's for a pair; for a triplet ``focus_closure`` when ``use_focus``, else the exact
    test - then the nominal epsilon (friction ``mu``) of those that pass, 0 for the others."""
    B, n = contacts.shape[0], contacts.shape[1]
    out = np.zeros(B)
    w = np.empty((3, 2 * n))
    mu_row = np.full(n, mu)
    for b in range(B):
        out[b] = verified_one(contacts[b], normals[b], robust_deg[b], cos_robust[b],
                           tan_robust[b], mu_row, cx, cy, scale, focus, b, use_focus, w)
    return out


@jit
def verified_at(start, direction, normal, length, n_bins, robust_deg, cos_robust, tan_robust,  # type: ignore[no-untyped-def]
                idx, u, contacts, make, mu, cx, cy, scale, focus, use_focus):
    """``verified`` of grasps on regions ``idx`` (B, n) with contacts at arc lengths ``u``,
    their cones looked up per region and error bin (R, bins: ``RegionArrays.cones``) at the
    bin ``RegionArrays.error_bin`` gives; the contacts ``contacts`` (B, n, 2), or, when
    ``make``, start + u direction of each region. Returns the contacts and the epsilons."""
    B, n = idx.shape
    out = np.zeros(B)
    made = np.empty((B, n, 2)) if make else contacts
    w = np.empty((3, 2 * n))
    mu_row = np.full(n, mu)
    nrm = np.empty((n, 2))
    half, lim, tan = np.empty(n), np.empty(n), np.empty(n)
    for b in range(B):
        grasp_cones(start, direction, normal, length, n_bins, robust_deg, cos_robust,
                    tan_robust, idx[b], u[b], make, made[b], nrm, half, lim, tan)
        out[b] = verified_one(made[b], nrm, half, lim, tan, mu_row, cx, cy, scale, focus, b,
                           use_focus, w)
    return made, out


@jit_inline
def error_bin(u, length, n_bins):  # type: ignore[no-untyped-def]
    """``RegionArrays.error_bin`` of arc length u along a region of that length (0 when
    there are no bins)."""
    if n_bins == 0:
        return 0
    return min(max(int(u / max(length, 1e-12) * n_bins), 0), n_bins - 1)


@jit
def grasp_cones(start, direction, normal, length, n_bins, robust_deg, cos_robust, tan_robust,  # type: ignore[no-untyped-def]
                regions, u, make, c, nrm, half, lim, tan):
    """One grasp's normals ``nrm`` and narrowed cones (``half``, ``lim``, ``tan``) looked up
    at arc lengths ``u`` along ``regions`` (n,), and, when ``make``, its contacts ``c``
    (start + u direction)."""
    for j in range(regions.size):
        r = regions[j]
        if make:
            c[j, 0] = start[r, 0] + u[j] * direction[r, 0]
            c[j, 1] = start[r, 1] + u[j] * direction[r, 1]
        nrm[j, 0], nrm[j, 1] = normal[r, 0], normal[r, 1]
        at = error_bin(u[j], length[r], n_bins)
        half[j], lim[j], tan[j] = robust_deg[r, at], cos_robust[r, at], tan_robust[r, at]


@jit_inline
def verified_one(c, nrm, half, lim, tan, mu_row, cx, cy, scale, focus, b, use_focus, w):  # type: ignore[no-untyped-def]
    """``verified`` of one grasp (its contacts, normals, cones: half-angles, cosines,
    tangents), grasp ``b`` of ``focus``."""
    n = c.shape[0]
    if n == 2:
        robust = _pair_closure(c, nrm, half, lim)
    else:
        robust = use_focus and _focus_closure(c, nrm, focus[b], half, lim)
        if not robust:
            sure = True  # every cone keeps a width: the exact test may certify it
            for j in range(n):
                sure = sure and half[j] > 0
            robust = sure and _epsilon(c, nrm, tan, cx, cy, scale, w) > MIN_EPSILON
    if robust:
        return _epsilon(c, nrm, mu_row, cx, cy, scale, w)
    return 0.0


@jit_inline
def _pair_closure(c, nrm, half, lim):  # type: ignore[no-untyped-def]
    """``geometry.pair_closure`` of one pair."""
    lx, ly = c[1, 0] - c[0, 0], c[1, 1] - c[0, 1]
    length = np.sqrt(lx * lx + ly * ly)
    safe = length if length > 0 else 1.0
    cos0 = (lx * nrm[0, 0] + ly * nrm[0, 1]) / safe
    cos1 = -(lx * nrm[1, 0] + ly * nrm[1, 1]) / safe
    ok = length > 0 and half[0] > 0 and half[1] > 0
    squeeze = cos0 > lim[0] and cos1 > lim[1]
    expand = -cos0 > lim[0] and -cos1 > lim[1]
    return ok and (squeeze or expand)


@jit_inline
def _focus_closure(c, nrm, focus, half, lim):  # type: ignore[no-untyped-def]
    """``geometry.focus_closure`` of one triplet."""
    s = np.empty(3)
    for j in range(3):
        dx, dy = focus[0] - c[j, 0], focus[1] - c[j, 1]
        length = np.sqrt(dx * dx + dy * dy)
        cos = (dx * nrm[j, 0] + dy * nrm[j, 1]) / (length if length > 0 else 1.0)
        if not (length > 0 and half[j] > 0 and cos > lim[j]):
            return False
        k = (j + 1) % 3
        ex, ey = c[k, 0] - c[j, 0], c[k, 1] - c[j, 1]
        s[j] = ex * dy - ey * dx
    return (s[0] > 0 and s[1] > 0 and s[2] > 0) or (s[0] < 0 and s[1] < 0 and s[2] < 0)

"""``tolerance._tolerance`` compiled with numba (the ``fast`` extra).

The same search, grasp by grasp and direction by direction, in machine code: the numpy
version's cost is its rounds of small array calls (0.7-2 ms per plan on the bundled
samples), each round one batch of epsilon checks. Here each direction checks its samples in
order, skipping those an earlier check certifies, and stops at the first failure: the numpy
version's schedule (a speculative first round, all uncertain samples at once when few) only
checks more samples, which the certificates say hold, so the first failing sample is the
same. The one coupling, the bisection's step count from the widest bracket of the group, is
kept (a first pass over every grasp, then the bisections). Landing points, wrenches
(``forceclosure.wrench_columns``) and the hull test (``hull_kernel``) are the numpy
expressions in the same order: the tolerances are bit for bit the numpy version's.
``graspd.planner.kernels`` decides when it is used.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.forceclosure import MIN_EPSILON
from graspd.planner.hull_kernel import hull_epsilon
from graspd.planner.jit import jit, jit_inline, nan_max, nan_min
from graspd.planner.tolerance import _CERT_MARGIN, _FC_SAMPLES


@jit_inline
def _certified(eps: float, m: float, speed: float) -> float:
    """``tolerance._certified`` of one check."""
    reach = (eps - MIN_EPSILON - _CERT_MARGIN) / speed
    if eps > MIN_EPSILON + _CERT_MARGIN:
        return m + (reach if speed > 0 else math.inf)
    return -math.inf


@jit_inline
def _epsilon(b, d, m, lam0, rate, starts, t, fx, fy, centre, scale, w):  # type: ignore[no-untyped-def]
    """Epsilon of grasp ``b`` shifted by ``m`` along direction ``d`` (``eps_at``), with
    ``w`` (3, 2F) as scratch."""
    F = lam0.shape[1]
    for f in range(F):
        lam = lam0[b, f] + m * rate[b, d, f]
        rx = (starts[b, f, 0] + lam * t[b, f, 0]) - centre[b, 0]
        ry = (starts[b, f, 1] + lam * t[b, f, 1]) - centre[b, 1]
        for p in (f, F + f):  # the contact's two friction-cone edges
            w[0, p] = fx[b, p]
            w[1, p] = fy[b, p]
            w[2, p] = (rx * fy[b, p] - ry * fx[b, p]) / scale[b]
    return hull_epsilon(w)


@jit
def tolerances(contacts, closing, starts, ends, lengths, normals, centre, scale, mu,  # type: ignore[no-untyped-def]
               dirs, max_mm, resolution_mm):
    """``tolerance_mm`` of each grasp of a group (B,), and each direction's first failing
    sample (B, D; -1 for none), from ``_tolerance``'s arrays: contacts, closing, starts,
    ends, normals (B, F, 2), lengths (B, F), centre (B, 2), scale (B,), dirs (D, 2)."""
    B, F, D, S = contacts.shape[0], contacts.shape[1], dirs.shape[0], _FC_SAMPLES
    # The per-grasp quantities, as _tolerance computes them.
    t = np.empty((B, F, 2))
    lam0 = np.empty((B, F))
    on = np.empty((B, F), dtype=np.bool_)
    rate = np.empty((B, D, F))
    m_land = np.empty((B, D))
    speed = np.empty((B, D))
    fx, fy = np.empty((B, 2 * F)), np.empty((B, 2 * F))
    unit = 1.0 / math.sqrt(1.0 + mu * mu)
    den = np.empty(F)
    for b in range(B):
        for f in range(F):
            length = lengths[b, f] if lengths[b, f] > 0 else 1.0
            t[b, f, 0] = (ends[b, f, 0] - starts[b, f, 0]) / length
            t[b, f, 1] = (ends[b, f, 1] - starts[b, f, 1]) / length
            dn = t[b, f, 0] * closing[b, f, 1] - t[b, f, 1] * closing[b, f, 0]
            parallel = abs(dn) < 1e-12
            den[f] = 1.0 if parallel else dn
            lam0[b, f] = ((contacts[b, f, 0] - starts[b, f, 0]) * closing[b, f, 1]
                          - (contacts[b, f, 1] - starts[b, f, 1]) * closing[b, f, 0]) / den[f]
            on[b, f] = lam0[b, f] >= 0 and lam0[b, f] <= lengths[b, f] and not parallel
            nn = math.sqrt(normals[b, f, 0] * normals[b, f, 0]
                           + normals[b, f, 1] * normals[b, f, 1])
            nx, ny = normals[b, f, 0] / nn, normals[b, f, 1] / nn
            mnx, mny = mu * nx, mu * ny
            fx[b, f], fy[b, f] = (nx - mny) * unit, (ny + mnx) * unit  # n + mu t
            fx[b, F + f], fy[b, F + f] = (nx + mny) * unit, (ny - mnx) * unit  # n - mu t
        for d in range(D):
            low, fast = math.inf, -math.inf
            for f in range(F):
                r = (dirs[d, 0] * closing[b, f, 1] - dirs[d, 1] * closing[b, f, 0]) / den[f]
                rate[b, d, f] = r
                if r > 0:
                    room = (lengths[b, f] - lam0[b, f]) / r
                elif r < 0:
                    room = lam0[b, f] / -r
                else:
                    room = math.inf
                room = nan_max(room, 0.0) if on[b, f] else 0.0
                low = room if f == 0 else nan_min(room, low)
                fast = abs(r) if f == 0 else nan_max(abs(r), fast)
            m_land[b, d] = nan_min(low, max_mm)
            speed[b, d] = fast / scale[b]
    frac = np.arange(S + 1) / S
    w = np.empty((3, 2 * F))
    # Each direction's first failing sample: sample 0 (the unshifted grasp) is shared; a
    # sample within an earlier check's certificate holds without a check.
    first = np.full((B, D), -1, dtype=np.int64)
    for b in range(B):
        eps0 = _epsilon(b, 0, 0.0, lam0, rate, starts, t, fx, fy, centre, scale, w)
        if eps0 <= MIN_EPSILON:
            first[b] = 0
            continue
        for d in range(D):
            cert = _certified(eps0, 0.0, speed[b, d])
            for j in range(1, S + 1):
                m = m_land[b, d] * frac[j]
                if not m > cert:
                    continue
                e = _epsilon(b, d, m, lam0, rate, starts, t, fx, fy, centre, scale, w)
                if e <= MIN_EPSILON:
                    first[b, d] = j
                    break
                cert = nan_max(cert, _certified(e, m, speed[b, d]))
    # The brackets, and the bisection steps from the widest one of the whole group.
    lo, hi = np.empty((B, D)), np.empty((B, D))
    width = 0.0
    for b in range(B):
        for d in range(D):
            j = max(first[b, d], 0)
            lo[b, d] = m_land[b, d] * frac[max(j - 1, 0)]
            hi[b, d] = m_land[b, d] * frac[j]
            width = nan_max(width, hi[b, d] - lo[b, d])
    steps = max(0, math.ceil(math.log2(max(width, resolution_mm) / resolution_mm)))
    out = np.empty(B)
    for b in range(B):
        bound = math.inf
        for d in range(D):
            j = first[b, d]
            x = m_land[b, d] if j < 0 else (0.0 if j == 0 else hi[b, d])
            bound = x if d == 0 else nan_min(x, bound)
        for d in range(D):
            if first[b, d] > 0 and lo[b, d] < bound:  # its failure may set the minimum
                a_lo, a_hi = lo[b, d], hi[b, d]
                for _ in range(steps):
                    mid = 0.5 * (a_lo + a_hi)
                    e = _epsilon(b, d, mid, lam0, rate, starts, t, fx, fy, centre, scale, w)
                    if e > MIN_EPSILON:
                        a_lo = mid
                    else:
                        a_hi = mid
                lo[b, d] = a_lo
        tol = math.inf
        for d in range(D):
            j = first[b, d]
            x = m_land[b, d] if j < 0 else (0.0 if j == 0 else lo[b, d])
            tol = x if d == 0 else nan_min(x, tol)
        out[b] = tol
    return out, first


def warm_up() -> None:
    """Compile, or read from numba's cache, the kernel (a call on empty inputs)."""
    v, s = np.zeros((0, 2, 2)), np.zeros((0, 2))
    tolerances(v, v, v, v, s, v, np.zeros((0, 2)), np.zeros(0), 0.3, np.zeros((4, 2)), 30.0,
               0.01)

"""``forceclosure.hull_epsilon_columns`` compiled with numba (the ``fast`` extra).

The same facet test, triple by triple, with the same operations in the same order, so the
results are bit for bit the numpy version's; one loop per grasp instead of a few dozen array
calls per chunk (the refinement and the tolerance search call it hundreds of times per plan,
mostly on small batches). ``graspd.planner.kernels`` decides when it is used.
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.forceclosure import REL_TOL
from graspd.planner.jit import jit, nan_max, nan_min

_SIDE_TOL = REL_TOL * 10  # as forceclosure's (REL_TOL * 10)


@jit
def hull_epsilon_columns(w):  # type: ignore[no-untyped-def]
    """Signed distance from the origin to the nearest facet of each hull of wrenches
    ``w`` (3, m, B); 0 for a flat hull (``forceclosure.hull_epsilon_columns``)."""
    out = np.zeros(w.shape[2])
    for b in range(w.shape[2]):
        out[b] = hull_epsilon_column(w, b)
    return out


@jit
def hull_epsilon_column(w, b):  # type: ignore[no-untyped-def]
    """``hull_epsilon_columns`` of the one hull ``w[:, :, b]`` (other kernels call it)."""
    m = w.shape[1]
    if m < 4:
        return 0.0
    big = -math.inf
    for p in range(m):
        q = w[0, p, b] * w[0, p, b] + w[1, p, b] * w[1, p, b] + w[2, p, b] * w[2, p, b]
        big = q if p == 0 else nan_max(q, big)
    mag = math.sqrt(big)
    floor = nan_max(mag, 1e-300)
    valid_min = REL_TOL * (floor * floor)
    flat = False
    eps = math.inf
    for i in range(m - 2):
        a0, a1, a2 = w[0, i, b], w[1, i, b], w[2, i, b]
        for j in range(i + 1, m - 1):
            u0, u1, u2 = w[0, j, b] - a0, w[1, j, b] - a1, w[2, j, b] - a2
            for k in range(j + 1, m):
                v0, v1, v2 = w[0, k, b] - a0, w[1, k, b] - a1, w[2, k, b] - a2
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
                    side = nx * w[0, p, b] + ny * w[1, p, b] + nz * w[2, p, b] - offset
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


def warm_up() -> None:
    """Compile, or read from numba's cache, the kernel (a call on empty inputs)."""
    hull_epsilon_columns(np.zeros((3, 6, 0)))

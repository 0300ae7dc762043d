"""Exact planar force-closure test and the Ferrari–Canny epsilon, vectorised over many grasps.

Each point contact with Coulomb friction (mu = tan beta) contributes the two edges of its
friction cone as primitive wrenches w = (f_x, f_y, tau / scale), with tau the moment of f
about ``center_mm`` and ``scale_mm`` a length that makes torque and force commensurable (the
object's mean semi-axis, so epsilon does not depend on the object's size). A grasp is in force
closure exactly when the origin lies strictly inside the convex hull of its primitive wrenches
(Mishra, Schwartz and Sharir); the distance from the origin to the nearest hull facet is the
Ferrari–Canny epsilon (the L1 / "sum of magnitudes" metric: unit total normal force).

The hull of n contacts has 2n points in R^3 (4 for a pair, 6 for a triplet), so instead of a
general hull algorithm every triple of points is tried as a facet: a triple is a facet when all
the other points lie on one side of its plane. This is exact, branch-free and runs as a few
array operations over a whole batch of grasps.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from graspd.planner import kernels

Array = NDArray[np.float64]

REL_TOL = 1e-9  # relative tolerance of the side tests, against the wrench magnitudes
MIN_EPSILON = 1e-9  # epsilon at or below this is not force closure (boundary, round-off)
# Values per (triples x grasps) block of the hull test: a batch is cut into chunks of
# _BLOCK // T grasps (204 for six wrenches), so that its temporaries (tens of kB) stay in
# the cache and are reused by the allocator; chunks of thousands are about twice as slow per
# grasp (cache misses, fresh pages faulted in), much smaller ones pay the per-call overhead.
_BLOCK = 4096


def contact_wrenches(contacts_mm: Array, normals: Array, mu: float | Array, center_mm: Array,
                     scale_mm: float | Array) -> Array:
    """Primitive wrenches of point contacts with friction.

    contacts_mm, normals: (B, n, 2) contact points and inward unit normals.
    mu: friction coefficient, a scalar or one per contact (broadcastable to (B, n)).
    center_mm: (2,) or (B, 2) torque reference; scale_mm: scalar or (B,) torque length scale.
    Returns (B, 2n, 3): for each contact the two friction-cone edges (f_x, f_y, tau / scale).
    """
    return np.ascontiguousarray(np.transpose(
        wrench_columns(contacts_mm, normals, mu, center_mm, scale_mm), (2, 1, 0)))


def wrench_columns(contacts_mm: Array, normals: Array, mu: float | Array, center_mm: Array,
                   scale_mm: float | Array) -> Array:
    """``contact_wrenches`` in the hull test's component-major layout (3, 2n, B), for
    ``hull_epsilon_columns`` (a batch is then a slice or ``take`` along the last axis).

    Point p < n is the edge n + mu t of contact p, point n + p its edge n - mu t, with the
    tangent t = (-n_y, n_x) and both edges of unit length.
    """
    c = np.asarray(contacts_mm, dtype=float)
    nrm = np.asarray(normals, dtype=float)
    batch, n = nrm.shape[:2]
    cx, cy = np.ascontiguousarray(c.transpose(2, 1, 0))  # (n, B) each
    nx, ny = np.ascontiguousarray(nrm.transpose(2, 1, 0))
    length = np.sqrt(nx * nx + ny * ny)
    nx, ny = nx / length, ny / length
    m = np.asarray(mu, dtype=float)
    m = m.reshape((1,) * (2 - m.ndim) + m.shape).T  # broadcasts against (n, B)
    unit = 1.0 / np.sqrt(1.0 + m * m)  # |n +- m t| = sqrt(1 + m^2): n and t are orthonormal
    mnx, mny = m * nx, m * ny
    center = np.asarray(center_mm, dtype=float).reshape(-1, 2)
    rx, ry = cx - center[:, 0], cy - center[:, 1]
    scale = np.asarray(scale_mm, dtype=float).reshape(-1)
    out = np.empty((3, 2 * n, batch))
    for edge, (ex, ey) in enumerate(((nx - mny, ny + mnx), (nx + mny, ny - mnx))):  # n +- m t
        fx, fy = out[0, edge * n:(edge + 1) * n], out[1, edge * n:(edge + 1) * n]
        np.multiply(ex, unit, out=fx)
        np.multiply(ey, unit, out=fy)
        np.divide(rx * fy - ry * fx, scale, out=out[2, edge * n:(edge + 1) * n])
    return out


def hull_epsilon(wrenches: Array) -> Array:
    """Signed distance from the origin to the nearest facet of each wrench hull.

    wrenches: (B, m, 3). Returns (B,): > 0 when the origin is strictly inside (force closure;
    the value is epsilon), <= 0 when it is outside or on the boundary, and 0 for a degenerate
    (flat) hull, which can never contain a neighbourhood of the origin.
    """
    w = np.asarray(wrenches, dtype=float)
    return hull_epsilon_columns(np.transpose(w, (2, 1, 0)))


def hull_epsilon_columns(w: Array) -> Array:
    """``hull_epsilon`` of wrenches laid out component-major, (3, m, B), chunk by chunk."""
    _, m, batch = w.shape
    if m < 4:  # fewer than four points never enclose a neighbourhood of the origin in R^3
        return np.zeros(batch)
    if kernels.on():
        from graspd.planner.hull_kernel import hull_epsilon_columns as compiled

        return np.asarray(compiled(np.ascontiguousarray(w, dtype=float)))
    triples, others = _triples(m)
    chunk = max(1, _BLOCK // len(others))
    if batch <= chunk:
        return _hull_epsilon_chunk(np.ascontiguousarray(w), triples, others)
    out = np.empty(batch)
    for s in range(0, batch, chunk):
        out[s:s + chunk] = _hull_epsilon_chunk(np.ascontiguousarray(w[:, :, s:s + chunk]),
                                               triples, others)
    return out


@lru_cache(maxsize=16)
def _triples(m: int) -> tuple[tuple[NDArray[np.intp], ...], NDArray[np.intp]]:
    """Every index triple of m points (the candidate facets) as three contiguous index
    arrays, and for each triple the other points, (T, m - 3)."""
    triples = np.array(list(itertools.combinations(range(m), 3)), dtype=np.intp).reshape(-1, 3)
    others = [[p for p in range(m) if p not in t] for t in triples.tolist()]
    return (tuple(np.ascontiguousarray(triples[:, i]) for i in range(3)),
            np.array(others, dtype=np.intp).reshape(len(triples), m - 3))


def _hull_epsilon_chunk(w: Array, triples: tuple[NDArray[np.intp], ...],
                        others: NDArray[np.intp]) -> Array:
    # Component-major layout (3, m, B): each component of a gathered triple is one contiguous
    # (T, B) block, so every operation below is one flat loop over T * B values. The points
    # off each triple are taken one at a time, so no temporary outgrows (3, T, B) (larger
    # ones are slower per grasp: cache misses and fresh pages). Plane normals are left
    # unnormalised (tolerances scale with their length) until the distances at the end.
    a = w.take(triples[0], axis=1)  # (3, T, B)
    u, v = w.take(triples[1], axis=1) - a, w.take(triples[2], axis=1) - a
    nx = u[1] * v[2] - u[2] * v[1]
    ny = u[2] * v[0] - u[0] * v[2]
    nz = u[0] * v[1] - u[1] * v[0]  # (T, B)
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    offset = nx * a[0] + ny * a[1] + nz * a[2]  # plane: normal . x = offset
    # Each point off the triple (its own three are on the plane): its side of the plane.
    sides = [nx * p[0] + ny * p[1] + nz * p[2] - offset
             for p in (w.take(col, axis=1) for col in others.T)]
    side_max = side_min = sides[0]
    for side in sides[1:]:
        side_max, side_min = np.maximum(side_max, side), np.minimum(side_min, side)
    mag = np.sqrt((w * w).sum(axis=0).max(axis=0))  # (B,) largest wrench
    valid = norm > REL_TOL * np.maximum(mag, 1e-300) ** 2
    tol = (REL_TOL * 10) * mag * norm
    below = side_max <= tol
    above = side_min >= -tol
    flat = (valid & below & above).any(axis=0)  # every point on one plane
    # Orient each facet outward: the other points lie on its negative side.
    facet = valid & (below | above)
    dist = np.where(below, offset, -offset) / np.where(valid, norm, 1.0)  # > 0: origin inside
    eps = np.where(facet, dist, np.inf).min(axis=0)
    return np.where(flat | ~np.isfinite(eps), 0.0, eps)


def epsilon(contacts_mm: Array, normals: Array, mu: float | Array, center_mm: Array,
            scale_mm: float | Array) -> Array:
    """Ferrari–Canny epsilon of each grasp; <= 0 means not force closure. Shapes as above."""
    if kernels.on():
        from graspd.planner.hull_kernel import contact_epsilon

        c = np.ascontiguousarray(contacts_mm, dtype=float)
        B, n = c.shape[:2]
        if B == 0:
            return np.zeros(0)
        return np.asarray(contact_epsilon(
            c, np.ascontiguousarray(normals, dtype=float), _filled(mu, (B, n)),
            _filled(center_mm, (B, 2)), _filled(scale_mm, (B,))))
    return hull_epsilon_columns(wrench_columns(contacts_mm, normals, mu, center_mm, scale_mm))


def _filled(x: float | Array, shape: tuple[int, ...]) -> Array:
    """``x`` broadcast to a new contiguous float array of ``shape`` (one assignment: cheaper
    than np.broadcast_to and a copy)."""
    out = np.empty(shape)
    out[...] = x
    return out


def is_force_closure(contacts_mm: Array, normals: Array, mu: float | Array, center_mm: Array,
                     scale_mm: float | Array,
                     min_epsilon: float = MIN_EPSILON) -> NDArray[np.bool_]:
    """Exact force-closure verdict for each grasp of a batch (B, n, 2)."""
    return epsilon(contacts_mm, normals, mu, center_mm, scale_mm) > min_epsilon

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

Array = NDArray[np.float64]

_REL_TOL = 1e-9  # relative tolerance of the side tests, against the wrench magnitudes
MIN_EPSILON = 1e-9  # epsilon at or below this is not force closure (boundary, round-off)
_CHUNK = 32768  # grasps per chunk: bounds the temporary arrays to a few tens of MB


def contact_wrenches(contacts_mm: Array, normals: Array, mu: float | Array, center_mm: Array,
                     scale_mm: float | Array) -> Array:
    """Primitive wrenches of point contacts with friction.

    contacts_mm, normals: (B, n, 2) contact points and inward unit normals.
    mu: friction coefficient, a scalar or one per contact (broadcastable to (B, n)).
    center_mm: (2,) or (B, 2) torque reference; scale_mm: scalar or (B,) torque length scale.
    Returns (B, 2n, 3): for each contact the two friction-cone edges (f_x, f_y, tau / scale).
    """
    c = np.asarray(contacts_mm, dtype=float)
    n = np.asarray(normals, dtype=float)
    n = n / np.sqrt((n * n).sum(axis=-1, keepdims=True))
    t = n[..., ::-1] * np.array([-1.0, 1.0])  # tangent (-n_y, n_x)
    m = np.broadcast_to(np.asarray(mu, dtype=float), n.shape[:-1])[..., None]
    unit = 1.0 / np.sqrt(1.0 + m * m)  # |n +- m t| = sqrt(1 + m^2): n and t are orthonormal
    edges = np.concatenate([(n + m * t) * unit, (n - m * t) * unit], axis=1)  # (B, 2n, 2)
    r = c - np.asarray(center_mm, dtype=float).reshape(-1, 1, 2)
    r = np.concatenate([r, r], axis=1)
    out = np.empty((*edges.shape[:-1], 3))
    out[..., :2] = edges
    out[..., 2] = (r[..., 0] * edges[..., 1] - r[..., 1] * edges[..., 0]) / np.asarray(
        scale_mm, dtype=float).reshape(-1, 1)
    return out


def hull_epsilon(wrenches: Array) -> Array:
    """Signed distance from the origin to the nearest facet of each wrench hull.

    wrenches: (B, m, 3). Returns (B,): > 0 when the origin is strictly inside (force closure;
    the value is epsilon), <= 0 when it is outside or on the boundary, and 0 for a degenerate
    (flat) hull, which can never contain a neighbourhood of the origin.
    """
    w = np.asarray(wrenches, dtype=float)
    B, m, _ = w.shape
    out = np.empty(B)
    if m < 4:  # fewer than four points never enclose a neighbourhood of the origin in R^3
        return np.zeros(B)
    triples, others = _triples(m)
    for s in range(0, B, _CHUNK):
        out[s:s + _CHUNK] = _hull_epsilon_chunk(w[s:s + _CHUNK], triples, others)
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
    # Component-major layout (m, 3, B): every operation below runs over the batch axis, which
    # is contiguous, instead of reducing along tiny trailing axes. Plane normals are left
    # unnormalised (tolerances scale with their length) until the distances at the end.
    W = np.ascontiguousarray(np.transpose(w, (1, 2, 0)))
    a = W[triples[0]]  # (T, 3, B)
    u, v = W[triples[1]] - a, W[triples[2]] - a
    nx = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    ny = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    nz = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]  # (T, B)
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    offset = nx * a[:, 0] + ny * a[:, 1] + nz * a[:, 2]  # plane: normal . x = offset
    rest = W[others]  # (T, m - 3, 3, B): the points off the triple (its own are on the plane)
    side = (nx[:, None] * rest[:, :, 0] + ny[:, None] * rest[:, :, 1]
            + nz[:, None] * rest[:, :, 2]) - offset[:, None]  # (T, m - 3, B)
    mag = np.sqrt((W * W).sum(axis=1).max(axis=0))  # (B,) largest wrench
    valid = norm > _REL_TOL * np.maximum(mag, 1e-300) ** 2
    tol = (_REL_TOL * 10) * mag * norm
    below = side.max(axis=1) <= tol
    above = side.min(axis=1) >= -tol
    flat = (valid & below & above).any(axis=0)  # every point on one plane
    # Orient each facet outward: the other points lie on its negative side.
    facet = valid & (below | above)
    dist = np.where(below, offset, -offset) / np.where(valid, norm, 1.0)  # > 0: origin inside
    eps = np.where(facet, dist, np.inf).min(axis=0)
    return np.where(flat | ~np.isfinite(eps), 0.0, eps)


def epsilon(contacts_mm: Array, normals: Array, mu: float | Array, center_mm: Array,
            scale_mm: float | Array) -> Array:
    """Ferrari–Canny epsilon of each grasp; <= 0 means not force closure. Shapes as above."""
    return hull_epsilon(contact_wrenches(contacts_mm, normals, mu, center_mm, scale_mm))


def is_force_closure(contacts_mm: Array, normals: Array, mu: float | Array, center_mm: Array,
                     scale_mm: float | Array,
                     min_epsilon: float = MIN_EPSILON) -> NDArray[np.bool_]:
    """Exact force-closure verdict for each grasp of a batch (B, n, 2)."""
    return epsilon(contacts_mm, normals, mu, center_mm, scale_mm) > min_epsilon

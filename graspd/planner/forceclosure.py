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

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_REL_TOL = 1e-9  # relative tolerance of the side tests, against the wrench magnitudes
_CHUNK = 32768  # grasps per chunk: bounds the temporary arrays to a few tens of MB


def contact_wrenches(contacts_mm: Array, normals: Array, mu: float, center_mm: Array,
                     scale_mm: float | Array) -> Array:
    """Primitive wrenches of point contacts with friction.

    contacts_mm, normals: (B, n, 2) contact points and inward unit normals.
    center_mm: (2,) or (B, 2) torque reference; scale_mm: scalar or (B,) torque length scale.
    Returns (B, 2n, 3): for each contact the two friction-cone edges (f_x, f_y, tau / scale).
    """
    c = np.asarray(contacts_mm, dtype=float)
    n = np.asarray(normals, dtype=float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    t = np.stack([-n[..., 1], n[..., 0]], axis=-1)
    edges = np.concatenate([n + mu * t, n - mu * t], axis=1)  # (B, 2n, 2)
    edges /= np.linalg.norm(edges, axis=-1, keepdims=True)
    points = np.concatenate([c, c], axis=1)
    center = np.asarray(center_mm, dtype=float).reshape(-1, 1, 2)
    r = points - center
    scale = np.asarray(scale_mm, dtype=float).reshape(-1, 1)
    tau = (r[..., 0] * edges[..., 1] - r[..., 1] * edges[..., 0]) / scale
    return np.concatenate([edges, tau[..., None]], axis=-1)


def hull_epsilon(wrenches: Array) -> Array:
    """Signed distance from the origin to the nearest facet of each wrench hull.

    wrenches: (B, m, 3). Returns (B,): > 0 when the origin is strictly inside (force closure;
    the value is epsilon), <= 0 when it is outside or on the boundary, and 0 for a degenerate
    (flat) hull, which can never contain a neighbourhood of the origin.
    """
    w = np.asarray(wrenches, dtype=float)
    B, m, _ = w.shape
    out = np.empty(B)
    triples = np.array(list(itertools.combinations(range(m), 3)))
    for s in range(0, B, _CHUNK):
        out[s:s + _CHUNK] = _hull_epsilon_chunk(w[s:s + _CHUNK], triples)
    return out


def _hull_epsilon_chunk(w: Array, triples: NDArray[np.int_]) -> Array:
    a, b, c = w[:, triples[:, 0]], w[:, triples[:, 1]], w[:, triples[:, 2]]  # (B, T, 3)
    normal = np.cross(b - a, c - a)
    norm = np.linalg.norm(normal, axis=-1)  # (B, T)
    mag = np.max(np.linalg.norm(w, axis=-1), axis=-1)[:, None]  # (B, 1)
    valid = norm > _REL_TOL * np.maximum(mag, 1e-300) ** 2
    unit = normal / np.where(valid, norm, 1.0)[..., None]
    offset = np.einsum("btk,btk->bt", unit, a)  # plane: unit . x = offset
    side = np.einsum("btk,bmk->btm", unit, w) - offset[..., None]  # (B, T, m)
    tol = _REL_TOL * 10 * mag[..., None]
    below = np.all(side <= tol, axis=-1)
    above = np.all(side >= -tol, axis=-1)
    flat = np.any(valid & below & above, axis=-1)  # every point on one plane
    # Orient each facet outward: the other points lie on its negative side.
    facet = valid & (below | above)
    dist = np.where(below, offset, -offset)  # distance origin -> facet, > 0 if origin inside
    dist = np.where(facet, dist, np.inf)
    eps = np.min(dist, axis=-1)
    eps = np.where(np.isfinite(eps), eps, 0.0)
    return np.where(flat, 0.0, eps)


def epsilon(contacts_mm: Array, normals: Array, mu: float, center_mm: Array,
            scale_mm: float | Array) -> Array:
    """Ferrari–Canny epsilon of each grasp; <= 0 means not force closure. Shapes as above."""
    return hull_epsilon(contact_wrenches(contacts_mm, normals, mu, center_mm, scale_mm))


def is_force_closure(contacts_mm: Array, normals: Array, mu: float, center_mm: Array,
                     scale_mm: float | Array, min_epsilon: float = 1e-9) -> NDArray[np.bool_]:
    """Exact force-closure verdict for each grasp of a batch (B, n, 2)."""
    return epsilon(contacts_mm, normals, mu, center_mm, scale_mm) > min_epsilon

"""Two-finger grasps (paper section 4.1), vectorised over every pair of regions of an object.

Compatible regions i, j:

1. their normals are at 180 ± 2β degrees: n_i · n_j <= -cos(2β);
2. each region, projected along its own normal onto the other's line, overlaps the other:
   those overlaps are the *feasible regions* (one on each region), and the contacts are their
   centres.

Regions of different contours of one object are paired too. The kind follows from where the
normals point: toward each other (the contacts squeeze the material between them: two outer
faces, or a hole face and the outer face behind it, pinching the wall) or away from each
other (expansion: two faces of a hole or of a slot, pushed apart from inside).

Every compatible pair is then verified by the exact force-closure test (``forceclosure``) with
μ = tan β and the region normals, robustly: each contact's friction cone is narrowed by the
bound on its region's normal error at that point (``Region.normal_error_deg``) plus
``normal_tolerance_deg``, so the grasp stays in force closure for any true surface normal
within that angle of the region's (``geometry.verified_epsilon``). The reported ε is the
nominal one. With ``contacts = "refined"`` the contacts then move within their regions to the
largest ε that passes the same test (``refine``).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Pair, PairKind, Region, SceneObject, from_fields
from graspd.planner import forceclosure, kernels
from graspd.planner.geometry import (
    RegionArrays,
    dot2,
    pair_indices,
    region_arrays,
    verified_epsilon_at,
)
from graspd.planner.refine import refine

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


def find_pairs(regions: Sequence[Region], obj: SceneObject, cfg: PlannerConfig,
               rejections: Counter[str] | None = None,
               arrays: RegionArrays | None = None) -> list[Pair]:
    """The force-closure two-finger grasps on the regions of one object.

    ``arrays``: the regions already stacked (``region_arrays(regions)``), if the caller has
    them.
    """
    rej = rejections if rejections is not None else Counter()
    n_reg = len(regions)
    if n_reg < 2:
        return []
    g = arrays if arrays is not None else region_arrays(regions)
    ij, u = _candidates(g, cfg, rej)
    contacts, eps = verified_epsilon_at(g, ij, u, obj, cfg)
    normals = g.normal.take(ij, axis=0)
    closed = eps > forceclosure.MIN_EPSILON
    rej["not force closure"] += len(closed) - int(np.count_nonzero(closed))
    if cfg.contacts == "refined":
        contacts, eps = refine(contacts, eps, ij, closed.nonzero()[0], g, obj, cfg)

    toward = dot2(contacts[:, 1] - contacts[:, 0], normals[:, 0] - normals[:, 1])
    ids = np.array([r.id for r in regions])
    oid, squeeze, expand = obj.id, PairKind.SQUEEZE, PairKind.EXPAND
    return [from_fields(Pair, object=oid, regions=(a, b), contacts_mm=c,
                        kind=squeeze if t > 0 else expand, epsilon=e)
            for (a, b), c, t, e in zip(ids.take(ij.compress(closed, axis=0)).tolist(),
                                       list(contacts.compress(closed, axis=0)),
                                       toward.compress(closed).tolist(),
                                       eps.compress(closed).tolist(), strict=True)]


def _candidates(g: RegionArrays, cfg: PlannerConfig, rej: Counter[str]
                ) -> tuple[IntArray, Array]:
    """The compatible pairs i < j (in ``pair_indices`` order), (P, 2), and the arc lengths
    of their contacts, the centres of the feasible regions (P, 2); the others counted in
    ``rej``. With the kernels on, ``triplets_kernel.pair_candidates``, bit for bit."""
    n_reg = len(g.length)
    beta = math.radians(cfg.beta_deg)
    if kernels.on():
        from graspd.planner.triplets_kernel import pair_candidates

        start, end, direction, normal, length = g.contiguous
        ij, u, n_opposed = pair_candidates(start, end, direction, normal, length,
                                           -math.cos(2 * beta))
        rej["normals not opposed"] += n_reg * (n_reg - 1) // 2 - n_opposed
        rej["no mutual projection"] += n_opposed - len(ij)
        return ij, u
    i, j = pair_indices(n_reg)
    nx, ny = g.normal[:, 0], g.normal[:, 1]
    dots = np.multiply.outer(nx, nx) + np.multiply.outer(ny, ny)  # n_i . n_j, (R, R)
    opposed = dots.take(i * n_reg + j) <= -math.cos(2 * beta)
    rej["normals not opposed"] += len(opposed) - int(np.count_nonzero(opposed))
    i, j = i.compress(opposed), j.compress(opposed)

    # Region i projected onto region j and j onto i, in one batch.
    lo, hi = _projection_overlap(g, np.concatenate([i, j]), np.concatenate([j, i]))
    n = len(i)
    lo_j, lo_i, hi_j, hi_i = lo[:n], lo[n:], hi[:n], hi[n:]
    facing = (hi_j > lo_j) & (hi_i > lo_i)
    rej["no mutual projection"] += n - int(np.count_nonzero(facing))
    ij = np.array([i.compress(facing), j.compress(facing)]).T  # (P, 2)
    u = np.array([(0.5 * (lo_i + hi_i)).compress(facing), (0.5 * (lo_j + hi_j)).compress(facing)]).T
    return ij, u


def _projection_overlap(g: RegionArrays, src: IntArray, dst: IntArray) -> tuple[Array, Array]:
    """Project each src region along its normal onto dst's line; clip to dst's extent.

    Returns the feasible region on dst as arc-length bounds [lo, hi] from dst's start
    (hi <= lo when the projection misses dst). Requires n_src · n_dst < 0.
    """
    n_s, n_d = g.normal.take(src, axis=0), g.normal.take(dst, axis=0)
    s_d, d_d = g.start.take(dst, axis=0), g.direction.take(dst, axis=0)
    denom = dot2(n_s, n_d)
    u = []
    for p in (g.start.take(src, axis=0), g.end.take(src, axis=0)):
        t = dot2(s_d - p, n_d) / denom
        q = p + t[:, None] * n_s
        u.append(dot2(q - s_d, d_d))
    lo = np.maximum(np.minimum(u[0], u[1]), 0.0)
    hi = np.minimum(np.maximum(u[0], u[1]), g.length.take(dst))
    return lo, hi

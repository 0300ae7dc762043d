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
nominal one.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Pair, Region, SceneObject
from graspd.planner import forceclosure
from graspd.planner.geometry import (
    RegionArrays,
    dot2,
    pair_indices,
    region_arrays,
    verified_epsilon,
)

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


def find_pairs(regions: Sequence[Region], obj: SceneObject, cfg: PlannerConfig,
               rejections: Counter[str] | None = None) -> list[Pair]:
    """The force-closure two-finger grasps on the regions of one object."""
    rej = rejections if rejections is not None else Counter()
    if len(regions) < 2:
        return []
    g = region_arrays(regions)
    i, j = pair_indices(len(regions))
    beta = math.radians(cfg.beta_deg)

    opposed = dot2(g.normal[i], g.normal[j]) <= -math.cos(2 * beta)
    rej["normals not opposed"] += int(np.count_nonzero(~opposed))
    i, j = i[opposed], j[opposed]

    lo_j, hi_j = _projection_overlap(g, i, j)  # region i projected onto region j
    lo_i, hi_i = _projection_overlap(g, j, i)
    facing = (hi_j > lo_j) & (hi_i > lo_i)
    rej["no mutual projection"] += int(np.count_nonzero(~facing))
    i, j = i[facing], j[facing]
    ui, uj = 0.5 * (lo_i + hi_i)[facing], 0.5 * (lo_j + hi_j)[facing]
    ci = g.start[i] + ui[:, None] * g.direction[i]
    cj = g.start[j] + uj[:, None] * g.direction[j]

    contacts = np.stack([ci, cj], axis=1)
    normals = np.stack([g.normal[i], g.normal[j]], axis=1)
    error = np.stack([g.normal_error_at(i, ui), g.normal_error_at(j, uj)], axis=1)
    eps = verified_epsilon(contacts, normals, error, obj, cfg)
    closed = eps > forceclosure.MIN_EPSILON
    rej["not force closure"] += int(np.count_nonzero(~closed))

    toward = dot2(cj - ci, g.normal[i] - g.normal[j])
    ids = [r.id for r in regions]
    return [Pair(obj.id, (ids[a], ids[b]), c, "squeeze" if t > 0 else "expand", e)
            for a, b, c, t, e in zip(i[closed].tolist(), j[closed].tolist(),
                                     list(contacts[closed]), toward[closed].tolist(),
                                     eps[closed].tolist(), strict=True)]


def _projection_overlap(g: RegionArrays, src: IntArray, dst: IntArray) -> tuple[Array, Array]:
    """Project each src region along its normal onto dst's line; clip to dst's extent.

    Returns the feasible region on dst as arc-length bounds [lo, hi] from dst's start
    (hi <= lo when the projection misses dst). Requires n_src · n_dst < 0.
    """
    n_s, n_d, s_d, d_d = g.normal[src], g.normal[dst], g.start[dst], g.direction[dst]
    denom = dot2(n_s, n_d)
    u = []
    for p in (g.start[src], g.end[src]):
        t = dot2(s_d - p, n_d) / denom
        q = p + t[:, None] * n_s
        u.append(dot2(q - s_d, d_d))
    lo = np.maximum(np.minimum(u[0], u[1]), 0.0)
    hi = np.minimum(np.maximum(u[0], u[1]), g.length[dst])
    return lo, hi

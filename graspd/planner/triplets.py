"""Three-finger grasps (paper section 4.2), vectorised over every triplet of regions.

A triplet of regions is suitable when

1. its normals positively span the plane: going round the circle the three normals leave
   gaps that are all below 180 degrees. To keep a near-degenerate triplet (two opposite faces
   plus a third, whose gaps are 180 degrees give or take the noise) from flickering in and
   out, every gap must lie within [span_margin_deg, 180 - span_margin_deg]; equivalently the
   three cross products n_i x n_j (taken round the circle) are at least sin(margin);
2. the interior projections of the three regions intersect. The interior projection of a
   region (the union of the interior halves of the friction cones of its points) is the
   intersection of three half-planes: the region's line (interior side) and, at each end
   point, the outer edge of the friction cone, tilted by β away from the segment.

With positively spanning normals the nine half-planes bound a polygon (its recession cone
{v : n_i . v >= 0 for all i} is {0}), so no bounding box is needed. The polygon's area and
centroid come straight from its edges (``halfplanes.LineTable``: the bounds every line puts on
every other are computed once per object), for all triplets at once. As a cheap exact
pre-filter, the interior projections of every *pair* of regions are intersected first
(R^2 / 2 problems instead of R^3 / 6): a triplet with a disjoint pair is empty.

The focus is the centroid of the polygon, and each contact is the focus projected on its
region, clamped to the segment: since the focus lies in the region's interior projection, the
clamped point still sees it within β of the normal. Survivors are verified by the exact
force-closure test, as for pairs (``geometry.verified_epsilon``). With ``contacts =
"refined"`` the contacts of the best ``refine.MAX_TRIPLETS`` then move within their regions to
the largest ε that passes the same test (``refine``); the focus stays the polygon's centroid.
With the kernels on (``kernels.on()``) the candidates up to the verification (steps 1-2, the
foci and contacts) come from ``triplets_kernel``, bit for bit.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Region, SceneObject, Triplet, from_fields
from graspd.planner import forceclosure, halfplanes, kernels
from graspd.planner.geometry import RegionArrays, region_arrays, verified_epsilon_at
from graspd.planner.refine import MAX_TRIPLETS, best_rows, refine

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

MIN_AREA_MM2 = 1e-9  # an intersection of smaller area is a point or a segment: empty


@lru_cache(maxsize=64)
def triplet_indices(n: int) -> tuple[IntArray, IntArray, IntArray]:
    """All index triples i < j < k of n items, as three arrays (no Python loop)."""
    i, j = np.triu_indices(n, 1)
    per_pair = n - 1 - j  # how many k > j
    total = int(per_pair.sum())
    first = np.cumsum(per_pair) - per_pair
    ii, jj = np.repeat(i, per_pair), np.repeat(j, per_pair)
    kk = np.arange(total) - np.repeat(first, per_pair) + jj + 1
    return ii.astype(np.intp), jj.astype(np.intp), kk.astype(np.intp)


@lru_cache(maxsize=64)
def _triplet_tables(n: int) -> tuple[IntArray, IntArray]:
    """The triples i < j < k of ``triplet_indices`` as rows (C, 3), and the flat indices
    into an (n, n) matrix of their pairs (j, k), (k, i), (i, j), as rows (3, C)."""
    i, j, k = triplet_indices(n)
    return np.stack([i, j, k], axis=1), np.stack([j * n + k, k * n + i, i * n + j])


def interior_projections(start: Array, end: Array, direction: Array, normal: Array,
                         beta_deg: float) -> tuple[Array, Array]:
    """Each region's interior projection as three half-planes a . x <= b: (R, 3, 2), (R, 3)."""
    beta = math.radians(beta_deg)
    cb, sb = math.cos(beta), math.sin(beta)
    a = np.empty((len(start), 3, 2))
    np.negative(normal, out=a[:, 0])
    a[:, 1] = -(direction * cb + normal * sb)  # inward normal of the cone edge at the start
    a[:, 2] = -(-direction * cb + normal * sb)  # and at the end
    through = np.array([start, start, end]).transpose(1, 0, 2)
    return a, np.add.reduce(a * through, axis=2)


def _candidates(g: RegionArrays, origin: Array, cfg: PlannerConfig
                ) -> tuple[IntArray, Array, Array, Array, int]:
    """The triplets (in ``triplet_indices`` order) that span positively and whose interior
    projections meet: their regions (T, 3), the contacts' arc lengths (T, 3), the contacts
    (T, 3, 2), the foci (T, 2), and how many triplets span."""
    start = g.start - origin  # local frame: well-conditioned areas
    end = g.end - origin
    floor = max(math.sin(math.radians(cfg.span_margin_deg)), 1e-12)
    if kernels.on():
        from graspd.planner.triplets_kernel import candidates

        beta = math.radians(cfg.beta_deg)
        _, _, direction, normal, length = g.contiguous
        return candidates(start, end, direction, normal, length, origin, math.cos(beta),
                          math.sin(beta), floor)
    rows, pairs = _triplet_tables(len(start))

    # 1. Positive spanning with the margin: w_i = n_j x n_k (sum_i w_i n_i = 0) all of one
    # sign and at least sin(margin) in size.
    nx, ny = g.normal[:, 0], g.normal[:, 1]
    cross = np.multiply.outer(nx, ny) - np.multiply.outer(ny, nx)  # (R, R)
    w = cross.take(pairs)  # (3, C): w0, w1, w2
    spans = (w.min(axis=0) >= floor) | (w.max(axis=0) <= -floor)

    # 2. Interior projections: pairwise pre-filter, then the nine half-planes of each triplet,
    # all from one table of the 3R lines (``halfplanes.LineTable``).
    a, b = interior_projections(start, end, g.direction, g.normal, cfg.beta_deg)
    table = halfplanes.LineTable(a.reshape(-1, 2), b.reshape(-1), group_size=3)
    meets = table.pair_meets().take(pairs)  # symmetric
    pairwise = spans & meets[0] & meets[1] & meets[2]
    idx = rows.compress(pairwise, axis=0)
    area, focus = table.area_centroid(table.lines_of(idx), idx)
    good = area > MIN_AREA_MM2
    idx, focus = idx.compress(good, axis=0), focus.compress(good, axis=0)

    # Contacts: the focus projected on each region, clamped to the segment.
    sd, dd = start.take(idx, axis=0), g.direction.take(idx, axis=0)
    rel = focus[:, None, :] - sd
    u = np.minimum(np.maximum((rel * dd).sum(axis=2), 0.0), g.length.take(idx))
    return idx, u, sd + u[..., None] * dd + origin, focus + origin, int(np.count_nonzero(spans))


def find_triplets(regions: Sequence[Region], obj: SceneObject, cfg: PlannerConfig,
                  rejections: Counter[str] | None = None,
                  arrays: RegionArrays | None = None) -> list[Triplet]:
    """The force-closure three-finger grasps on the regions of one object.

    ``arrays``: the regions already stacked (``region_arrays(regions)``), if the caller has
    them.
    """
    rej = rejections if rejections is not None else Counter()
    n_reg = len(regions)
    if n_reg < 3:
        return []
    g = arrays if arrays is not None else region_arrays(regions)
    origin = np.asarray(obj.centroid_mm, dtype=float)
    idx, u, contacts, focus, n_spans = _candidates(g, origin, cfg)
    rej["not positively spanning"] += math.comb(n_reg, 3) - n_spans
    rej["empty intersection"] += n_spans - len(idx)
    _, eps = verified_epsilon_at(g, idx, u, obj, cfg, contacts=contacts, focus=focus)
    closed = eps > forceclosure.MIN_EPSILON
    rej["not force closure"] += len(closed) - int(np.count_nonzero(closed))
    if cfg.contacts == "refined":
        contacts, eps = refine(contacts, eps, idx,
                               best_rows(eps, closed.nonzero()[0], MAX_TRIPLETS), g, obj, cfg,
                               focus)

    ids = np.array([r.id for r in regions])
    oid = obj.id
    return [from_fields(Triplet, object=oid, regions=(r0, r1, r2), contacts_mm=c, focus_mm=f,
                        epsilon=e) for (r0, r1, r2), c, f, e in zip(
        ids.take(idx.compress(closed, axis=0)).tolist(), list(contacts.compress(closed, axis=0)),
        list(focus.compress(closed, axis=0)), eps.compress(closed).tolist(), strict=True)]


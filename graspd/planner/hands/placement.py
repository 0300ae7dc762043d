"""Barrett tripods whose contacts are placed for epsilon within the hand's reach
(``planner.contacts = "refined"``).

The triplet stage places each triplet's contacts for the largest robust epsilon without
knowing the hand, and only for the few best triplets of an object. On small or ring-shaped
objects that optimum is often a tripod the Barrett Hand cannot make (a finger contact within
half a wrist width of the thumb axis, a push outside its cone), while other points of the same
regions, or of another triplet's, are nearly as good and reachable. Here the contacts of
(finger region, finger region, thumb region) rows are searched as ``refine.search_contacts``
searches them (same objective and robust test), scoring 0 wherever no wrist orientation on a
grid across the thumb's friction cone solves the tripod (paper eq. 2-4, ``TripodEvaluator``)
within every bound of the hand; the wrist search then chooses the orientation of the
placements found. Two finger regions may be one face (two fingers on one face, the thumb
opposite): then the fingertips must also keep two radii apart.

Cost: the kinematic check (a few array operations per orientation) runs before any hull test,
on every candidate point, and only rows whose normals admit the cone conditions at all
(``directions_admit``) are searched.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Triplet
from graspd.planner.geometry import region_arrays
from graspd.planner.hands.base import Scene
from graspd.planner.hands.tripods import HandBounds, TripodEvaluator, tripod_rows
from graspd.planner.quality import Array
from graspd.planner.refine import scored, search_contacts

IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

THETA_POINTS = 9  # wrist orientations tried across the thumb's cone per candidate point
GRID_POINTS = 5  # coarse grid points per contact


def _wrap(x: Array) -> Array:
    return np.asarray(np.mod(x + math.pi, 2 * math.pi) - math.pi)


def directions_admit(alpha: Array, beta: float, phi_lo: float, phi_hi: float) -> BoolArray:
    """Rows (P, 3) of normal directions (rad; finger a, finger b, thumb) for which some
    orientation theta within beta of the thumb's normal and some spread phi put every push
    within beta of its normal: the thumb along theta, F1 and F2 along theta + pi +- phi
    (either finger contact taking F1). A necessary condition, from the normals alone."""
    theta = alpha[:, 2:3] + np.linspace(-beta, beta, 4 * THETA_POINTS)[None, :]  # (P, T)
    ok = np.zeros(len(alpha), dtype=bool)
    for f1, f2 in ((0, 1), (1, 0)):
        # phi within beta of both centres c1 = a1 - theta - pi and c2 = theta + pi - a2
        c1 = alpha[:, f1:f1 + 1] - theta - math.pi
        c2 = theta + math.pi - alpha[:, f2:f2 + 1]
        gap = _wrap(c2 - c1)
        mid = _wrap(c1 + gap / 2)
        half = beta - np.abs(gap) / 2
        near = np.maximum(phi_lo - mid, mid - phi_hi)  # distance of mid from [lo, hi]
        ok |= np.any((half > 0) & (near < half), axis=1)
    return ok


def straddle(start: Array, end: Array, theta: Array, half_wrist_mm: float) -> BoolArray:
    """Rows (P, 3) of segments (finger a, finger b, thumb) where, at some orientation of
    ``theta`` (P, T), some point of one finger segment lies half a wrist width or more on the
    +v side of the thumb axis through some thumb point and some point of the other on the -v
    side: the extensions' lower bound (d = (a - w/2) / sin phi >= 0) needs both. Necessary,
    from the segments' end points (the farthest points of a difference of segments)."""
    v = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)  # (P, T, 2)
    ends = np.stack([start, end], axis=2)  # (P, 3, 2 ends, 2)
    rel = ends[:, :2, :, None, :] - ends[:, 2:3, None, :, :]  # (P, 2, 2, 2, 2)
    side = np.einsum("pfijk,ptk->pfijt", rel, v).reshape(len(v), 2, 4, -1)  # (P, 2, 4, T)
    hi, lo = side.max(axis=2), side.min(axis=2)  # (P, 2, T)
    ok = (((hi[:, 0] >= half_wrist_mm) & (lo[:, 1] <= -half_wrist_mm))
          | ((hi[:, 1] >= half_wrist_mm) & (lo[:, 0] <= -half_wrist_mm)))
    return np.asarray(ok.any(axis=1))


def place_tripods(regions: IntArray, objects: IntArray, scene: Scene, cfg: PlannerConfig,
                  bounds: HandBounds, tip_radius_mm: float
                  ) -> tuple[IntArray, Array, Array]:
    """Searched contacts of rows ``regions`` (P, 3) of region ids (finger a, finger b, thumb)
    on ``objects`` (P,): the rows placed (indices), their contacts (M, 3, 2) in the same
    order and their verified epsilon (M,), all > MIN_EPSILON."""
    P = len(regions)
    empty = (np.zeros(0, dtype=np.intp), np.zeros((0, 3, 2)), np.zeros(0))
    if P == 0:
        return empty
    ids = np.unique(regions)
    g = region_arrays([scene.regions[int(i)] for i in ids])
    idx = np.searchsorted(ids, regions).astype(np.intp)
    alpha = np.arctan2(g.normal[idx][..., 1], g.normal[idx][..., 0])
    beta = math.radians(scene.beta_deg)
    offsets = np.linspace(-beta, beta, THETA_POINTS + 2)[1:-1]  # strictly inside the cone
    admit = directions_admit(alpha, beta, bounds.phi_lo, bounds.phi_hi)
    live = np.nonzero(admit & straddle(g.start[idx], g.end[idx], alpha[:, 2:3] + offsets[None, :],
                                       bounds.w / 2))[0]
    if live.size == 0:
        return empty
    mid = g.start[idx] + (g.length[idx] / 2)[..., None] * g.direction[idx]
    # The evaluator's rows (row k: row live[k]) only lend it their normals and objects.
    ev = TripodEvaluator(tripod_rows(
        [(k, Triplet(int(objects[p]), (int(regions[p, 0]), int(regions[p, 1]),
                                      int(regions[p, 2])), mid[p], mid[p, 2], 0.0))
         for k, p in enumerate(live.tolist())], scene, bounds.eta,
        thumbs=np.full(live.size, 2)), bounds)
    row_of = np.full(P, -1, dtype=np.intp)
    row_of[live] = np.arange(live.size)
    same = regions[:, 0] == regions[:, 1]
    placed, contacts, eps = [], [], []
    for obj_id in np.unique(objects[live]).tolist():
        mine = live[objects[live] == obj_id]
        length = g.length[idx[mine]]
        margin = np.minimum(cfg.refine_margin_mm, length / 2)

        def to_u(r: IntArray, x: Array, mine: IntArray = mine) -> Array:
            p = mine[r]
            c = g.start[idx[p]] + x[..., None] * g.direction[idx[p]]  # (N, 3, 2)
            ok = ~same[p] | (np.abs(x[:, 0] - x[:, 1]) >= 2 * tip_radius_mm)
            ok &= _reachable(ev, row_of[p], c, alpha[p, 2], offsets)
            return np.where(ok[:, None], x, np.nan)

        obj = scene.objects[obj_id]
        x, e = search_contacts(idx[mine], margin, length - margin, g, obj, cfg, to_u=to_u,
                               grid_points=GRID_POINTS)
        found = np.nonzero(e > 0)[0]
        c, ep = scored(idx[mine[found]], x[found], g, obj, cfg)
        good = ep > 0
        placed.append(mine[found[good]])
        contacts.append(c[good])
        eps.append(ep[good])
    if not placed:
        return empty
    return np.concatenate(placed), np.concatenate(contacts), np.concatenate(eps)


def _reachable(ev: TripodEvaluator, p: IntArray, c: Array, thumb_alpha: Array,
               offsets: Array) -> BoolArray:
    """Whether some orientation thumb_alpha + offsets solves each tripod c (N, 3, 2) of rows
    p within every bound (side, spread, extensions, cones)."""
    N, T = len(p), len(offsets)
    theta = (thumb_alpha[:, None] + offsets[None, :]).ravel()
    cs, sn = np.cos(theta), np.sin(theta)
    rel = np.repeat(c[:, :2] - c[:, 2:3], T, axis=0)  # (N T, 2, 2): a and b from the thumb
    along = rel[..., 0] * cs[:, None] + rel[..., 1] * sn[:, None]  # . u
    side = rel[..., 1] * cs[:, None] - rel[..., 0] * sn[:, None]  # . v
    with np.errstate(divide="ignore", invalid="ignore"):
        sol = ev.solved(theta, cs, sn, side[:, 0], side[:, 1], along[:, 0], along[:, 1])
        S = ev.slacks(np.repeat(p, T), sol)
        ok = np.all(S > 0, axis=0)  # nan compares False
    return np.asarray(ok.reshape(N, T).any(axis=1))

"""Reachability (paper section 5.3): can every finger get to its contact without hitting material?

The hand comes down from above with its fingers opened to the preshape extension (contact
extension plus the hand's clearance), then each finger closes along its line until it touches.
Seen from above a fingertip is a segment across its closing line thickened by a radius (a disc
for the Barrett Hand, a pad for a parallel jaw). So, for each finger:

1. preshape: the tip at its preshape position lies outside all material (of every object:
   other objects are obstacles too) and clear of it by the radius;
2. closing: the tip swept along its line from there to where it touches its contact stays
   clear of material; the last ``contact_margin_mm`` before touching is the contact itself
   (the region is a fitted segment, the real contour wanders around it by a little);
3. the fingertips at their contacts do not overlap each other.

A finger whose contact lies in a concavity too narrow for it (paper figure 14c) fails 1 or 2.
The touching position is exact for a tip on a flat region: a tip of radius r and half-width
b pushing along p onto a surface of inward normal n touches when its centre is
(r + b |p x n|) / (p . n) before the contact along its line.

With the kernels on (``planner.kernels``), ``reachability_kernel`` makes the same checks grasp
by grasp, with the same verdicts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.plan import Region, SceneObject
from graspd.planner import kernels
from graspd.planner.geometry import cross2, segment_distance, segment_distance_xy
from graspd.planner.hands.base import (
    Grasp,
    GraspSet,
    Reason,
    RegionTable,
    TipShape,
    by_fingers,
)
from graspd.planner.quality import Array

_CLEAR_TOL_MM = 1e-6
_SIMPLIFY_MM = 0.05  # contours are simplified this finely for the checks (<< contact margin)


@dataclass(frozen=True)
class Obstacles:
    """All objects' contours as edges, object after object (for the inside test, which
    counts crossings per object): object g's edges are rows ``starts[g]:starts[g + 1]``."""

    edges: Array  # (E, 2, 2)
    lo: Array  # (E, 2) edge bounding boxes
    hi: Array
    group_lo: Array  # (G, 2) per object: the bounding box of its edges
    group_hi: Array
    starts: NDArray[np.int64]  # (G + 1,)

    @classmethod
    def of(cls, objects: Sequence[SceneObject]) -> Obstacles:
        all_edges = []
        for obj in objects:
            es = []
            for c in obj.contours:
                p = _simplified(np.asarray(c.points_mm, dtype=float))
                if len(p) >= 2:
                    e = np.empty((len(p), 2, 2))  # each vertex and the next (np.roll's)
                    e[:, 0], e[:-1, 1], e[-1, 1] = p, p[1:], p[0]
                    es.append(e)
            if es:
                all_edges.append(np.concatenate(es) if len(es) > 1 else es[0])
        edges = np.concatenate(all_edges) if all_edges else np.zeros((0, 2, 2))
        # np.minimum of the two ends: a reduction over an axis of 2 costs 4x as much.
        lo, hi = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
        starts = np.cumsum([0] + [len(e) for e in all_edges], dtype=np.int64)
        if not all_edges:
            return cls(edges, lo, hi, np.zeros((0, 2)), np.zeros((0, 2)), starts)
        return cls(edges, lo, hi, np.minimum.reduceat(lo, starts[:-1], axis=0),
                   np.maximum.reduceat(hi, starts[:-1], axis=0), starts)


def _simplified(points: Array) -> Array:
    """The closed polyline with vertices dropped while it moves less than _SIMPLIFY_MM."""
    if len(points) < 4:
        return points
    approx = cv2.approxPolyDP(points.astype(np.float32).reshape(-1, 1, 2), _SIMPLIFY_MM, True)
    return np.asarray(approx.reshape(-1, 2), dtype=float) if len(approx) >= 3 else points


def inside_material(points: Array, obs: Obstacles) -> NDArray[np.bool_]:
    """Whether each point (K, 2) lies inside some object's material (even-odd over contours)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    inside = np.zeros(len(pts), dtype=bool)
    for g in range(len(obs.group_lo)):
        lo, hi, e = obs.group_lo[g], obs.group_hi[g], obs.edges[obs.starts[g]:obs.starts[g + 1]]
        sel = np.nonzero(np.all((pts >= lo) & (pts <= hi), axis=1))[0]
        if not sel.size:
            continue
        p = pts[sel][:, None, :]
        a, b = e[None, :, 0], e[None, :, 1]
        straddle = (a[..., 1] > p[..., 1]) != (b[..., 1] > p[..., 1])
        dy = np.where(straddle, b[..., 1] - a[..., 1], 1.0)
        x_cross = a[..., 0] + (p[..., 1] - a[..., 1]) * (b[..., 0] - a[..., 0]) / dy
        odd = np.sum(straddle & (p[..., 0] < x_cross), axis=1) % 2 == 1
        inside[sel] |= odd
    return inside


def sweep_clearance(starts: Array, ends: Array, sides: Array, half_width_mm: float,
                    reach_mm: float, obs: Obstacles) -> Array:
    """Distance from material boundaries to swept tip footprints, (K,).

    Footprint k: the segment ``starts[k] -> ends[k]`` widened by +-half_width_mm along
    ``sides[k]`` (a parallelogram, or a segment when half_width_mm is 0). Only edges within
    ``reach_mm`` of a footprint's bounding box are measured; farther ones count as inf.
    """
    K = len(starts)
    out = np.full(K, np.inf)
    if K == 0 or len(obs.edges) == 0:
        return out
    off = half_width_mm * sides
    if half_width_mm > 0:  # the parallelogram's four sides
        corners = np.stack([starts - off, ends - off, ends + off, starts + off], axis=1)
    else:  # a disc's sweep: the one segment
        corners = np.stack([starts, ends], axis=1)
    lo = corners.min(axis=1) - reach_mm
    hi = corners.max(axis=1) + reach_mm
    near = ((obs.hi[:, 0][None, :] >= lo[:, 0:1]) & (obs.lo[:, 0][None, :] <= hi[:, 0:1])
            & (obs.hi[:, 1][None, :] >= lo[:, 1:2]) & (obs.lo[:, 1][None, :] <= hi[:, 1:2]))
    kk, ee = np.nonzero(near)
    if not kk.size:
        return out
    q = obs.edges[ee]
    q0x, q0y, q1x, q1y = q[:, 0, 0], q[:, 0, 1], q[:, 1, 0], q[:, 1, 1]
    c = corners[kk]
    n = corners.shape[1]
    dist = segment_distance_xy(c[:, 0, 0], c[:, 0, 1], c[:, 1, 0], c[:, 1, 1], q0x, q0y, q1x, q1y)
    for i in range(1, n if n > 2 else 1):  # the parallelogram's other sides
        j = (i + 1) % n
        dist = np.minimum(dist, segment_distance_xy(c[:, i, 0], c[:, i, 1], c[:, j, 0],
                                                    c[:, j, 1], q0x, q0y, q1x, q1y))
    if half_width_mm > 0:  # an edge wholly inside the parallelogram is at distance 0
        o, a, b = c[:, 0], c[:, 1] - c[:, 0], c[:, 3] - c[:, 0]
        det = cross2(a, b)
        ok = np.abs(det) > 1e-12
        det = np.where(ok, det, 1.0)
        rel = q[:, 0] - o
        alpha, beta = cross2(rel, b) / det, cross2(a, rel) / det
        inside = ok & (alpha > 0) & (alpha < 1) & (beta > 0) & (beta < 1)
        dist = np.where(inside, 0.0, dist)
    first = np.r_[True, kk[1:] != kk[:-1]]  # kk is sorted: one run per footprint
    out[kk[first]] = np.minimum.reduceat(dist, np.nonzero(first)[0])
    return out


@dataclass(frozen=True)
class FingerPaths:
    """Per finger of a batch of grasps (B, F): preshape, touching position, closing sweep."""

    start: Array  # (B, F, 2) tip centre at the preshape
    end: Array  # (B, F, 2) tip centre where the closing check stops (touch + margin)
    touch: Array  # (B, F, 2) tip centre touching the contact
    side: Array  # (B, F, 2) unit across the closing line


def finger_paths(grasps: GraspSet, regions: RegionTable, tip: TipShape, clearance_mm: float,
                 margin_mm: float) -> FingerPaths:
    """The preshape, closing and touching positions of every finger of ``grasps``."""
    c, k = grasps.contacts_mm, grasps.closing
    n = regions.normal[regions.rows(grasps.finger_regions)]
    push = -k
    cos_g = np.maximum(push[..., 0] * n[..., 0] + push[..., 1] * n[..., 1], 1e-6)
    sin_g = np.abs(cross2(push, n))
    s_touch = ((tip.radius_mm + tip.half_width_mm * sin_g) / cos_g)[..., None]
    side = np.stack([-k[..., 1], k[..., 0]], axis=-1)
    return FingerPaths(start=c + (s_touch + clearance_mm) * k, end=c + (s_touch + margin_mm) * k,
                       touch=c + s_touch * k, side=side)


def reachability(grasps: Sequence[Grasp], regions: Mapping[int, Region] | RegionTable,
                 tip: TipShape, clearance_mm: float, margin_mm: float, obs: Obstacles
                 ) -> list[str | None]:
    """For each grasp None when reachable, else the first failing check's reason."""
    table = regions if isinstance(regions, RegionTable) else RegionTable.of(regions)
    out: list[str | None] = [None] * len(grasps)
    for pos, group in by_fingers(grasps):
        for p, why in zip(pos.tolist(), _reach(group, table, tip, clearance_mm, margin_mm, obs),
                          strict=True):
            out[p] = why
    return out


_REASONS = (None, Reason.PRESHAPE, Reason.CLOSING, Reason.TIPS)  # by reachability_kernel's codes


def _reach(grasps: GraspSet, regions: RegionTable, tip: TipShape, clearance_mm: float,
           margin_mm: float, obs: Obstacles) -> list[str | None]:
    if kernels.on():
        from graspd.planner.reachability_kernel import reach

        codes = reach(np.ascontiguousarray(grasps.contacts_mm, dtype=float),
                      np.ascontiguousarray(grasps.closing, dtype=float),
                      regions.normal[regions.rows(grasps.finger_regions)],
                      float(tip.radius_mm), float(tip.half_width_mm), float(clearance_mm),
                      float(margin_mm),
                      obs.edges, obs.lo, obs.hi, obs.group_lo, obs.group_hi, obs.starts)
        return [_REASONS[c] for c in codes.tolist()]
    fp = finger_paths(grasps, regions, tip, clearance_mm, margin_mm)
    B, F = grasps.extensions_mm.shape
    r, b = tip.radius_mm, tip.half_width_mm
    need = r - _CLEAR_TOL_MM
    start, end, side = (x.reshape(-1, 2) for x in (fp.start, fp.end, fp.side))
    # The preshape (a footprint that does not move) and the closing sweep in one call.
    clear = sweep_clearance(np.concatenate([start, start]), np.concatenate([start, end]),
                            np.concatenate([side, side]), b, r, obs) < need
    pre = clear[:start.shape[0]] | inside_material(start, obs)
    path = clear[start.shape[0]:]
    tips = _tips_overlap(fp.touch, fp.side, b, r)
    pre_any: list[bool] = np.any(pre.reshape(B, F), axis=1).tolist()
    path_any: list[bool] = np.any(path.reshape(B, F), axis=1).tolist()
    return [Reason.PRESHAPE if p else Reason.CLOSING if q else Reason.TIPS if t else None
            for p, q, t in zip(pre_any, path_any, tips.tolist(), strict=True)]


def _tips_overlap(touch: Array, side: Array, half_width_mm: float, radius_mm: float
                  ) -> NDArray[np.bool_]:
    """Per grasp (touch, side (B, F, 2)): whether two fingertips at their contacts overlap."""
    i, j = np.triu_indices(touch.shape[1], 1)
    if half_width_mm == 0:  # discs: the distance between their centres
        d = touch[:, i] - touch[:, j]
        return np.asarray(np.any(np.hypot(d[..., 0], d[..., 1])
                                 < 2 * radius_mm - _CLEAR_TOL_MM, axis=1))
    a0, a1 = touch[:, i] - half_width_mm * side[:, i], touch[:, i] + half_width_mm * side[:, i]
    b0, b1 = touch[:, j] - half_width_mm * side[:, j], touch[:, j] + half_width_mm * side[:, j]
    return np.asarray(np.any(segment_distance(a0, a1, b0, b1) < 2 * radius_mm - _CLEAR_TOL_MM,
                             axis=1))

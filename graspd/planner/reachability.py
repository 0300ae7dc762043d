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
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.plan import Region, SceneObject
from graspd.planner.hands.base import Grasp, Reason, TipShape, cross2
from graspd.planner.quality import Array

_CLEAR_TOL_MM = 1e-6
_SIMPLIFY_MM = 0.05  # contours are simplified this finely for the checks (<< contact margin)


@dataclass(frozen=True)
class Obstacles:
    """All objects' contours as edges, grouped by object for the inside test."""

    edges: Array  # (E, 2, 2)
    lo: Array  # (E, 2) edge bounding boxes
    hi: Array
    groups: tuple[tuple[Array, Array, Array], ...]  # per object: bbox lo, bbox hi, edges

    @classmethod
    def of(cls, objects: Sequence[SceneObject]) -> Obstacles:
        groups = []
        all_edges = []
        for obj in objects:
            es = []
            for c in obj.contours:
                p = _simplified(np.asarray(c.points_mm, dtype=float))
                if len(p) >= 2:
                    es.append(np.stack([p, np.roll(p, -1, axis=0)], axis=1))
            if not es:
                continue
            e = np.concatenate(es).astype(float)
            all_edges.append(e)
            pts = e.reshape(-1, 2)
            groups.append((pts.min(axis=0), pts.max(axis=0), e))
        edges = np.concatenate(all_edges) if all_edges else np.zeros((0, 2, 2))
        return cls(edges=edges, lo=edges.min(axis=1), hi=edges.max(axis=1), groups=tuple(groups))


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
    for lo, hi, e in obs.groups:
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


def point_segment_distance(p: Array, a: Array, b: Array) -> Array:
    """Distance from points to segments [a, b]; all (..., 2), broadcast."""
    ab = b - a
    den = np.einsum("...k,...k->...", ab, ab)
    t = np.clip(np.einsum("...k,...k->...", p - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.asarray(np.linalg.norm(p - (a + t[..., None] * ab), axis=-1))


def segment_distance(p0: Array, p1: Array, q0: Array, q1: Array) -> Array:
    """Distance between segments [p0, p1] and [q0, q1] (0 when they cross); broadcast."""
    d = np.minimum(
        np.minimum(point_segment_distance(p0, q0, q1), point_segment_distance(p1, q0, q1)),
        np.minimum(point_segment_distance(q0, p0, p1), point_segment_distance(q1, p0, p1)))
    o1, o2 = cross2(p1 - p0, q0 - p0), cross2(p1 - p0, q1 - p0)
    o3, o4 = cross2(q1 - q0, p0 - q0), cross2(q1 - q0, p1 - q0)
    return np.asarray(np.where((o1 * o2 < 0) & (o3 * o4 < 0), 0.0, d))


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
    near = np.all((obs.hi[None] >= lo[:, None]) & (obs.lo[None] <= hi[:, None]), axis=-1)
    kk, ee = np.nonzero(near)
    if not kk.size:
        return out
    q0, q1 = obs.edges[ee, 0], obs.edges[ee, 1]
    c = corners[kk]
    n = corners.shape[1]
    dist = np.min(np.stack([segment_distance(c[:, i], c[:, (i + 1) % n], q0, q1)
                            for i in range(n - 1 if n == 2 else n)]), axis=0)
    if half_width_mm > 0:  # an edge wholly inside the parallelogram is at distance 0
        o, a, b = c[:, 0], c[:, 1] - c[:, 0], c[:, 3] - c[:, 0]
        det = cross2(a, b)
        ok = np.abs(det) > 1e-12
        det = np.where(ok, det, 1.0)
        rel = q0 - o
        alpha, beta = cross2(rel, b) / det, cross2(a, rel) / det
        inside = ok & (alpha > 0) & (alpha < 1) & (beta > 0) & (beta < 1)
        dist = np.where(inside, 0.0, dist)
    np.minimum.at(out, kk, dist)
    return out


@dataclass(frozen=True)
class FingerPaths:
    """Per finger of a batch of grasps: preshape, touching position and the closing sweep."""

    grasp: Array  # (K,) index of the grasp each finger belongs to
    start: Array  # (K, 2) tip centre at the preshape
    end: Array  # (K, 2) tip centre where the closing check stops (touch + margin)
    touch: Array  # (K, 2) tip centre touching the contact
    side: Array  # (K, 2) unit across the closing line


def finger_paths(grasps: Sequence[Grasp], regions: Mapping[int, Region], tip: TipShape,
                 clearance_mm: float, margin_mm: float) -> FingerPaths:
    """The preshape, closing and touching positions of every finger of ``grasps``."""
    if not grasps:
        z = np.zeros((0, 2))
        return FingerPaths(np.zeros(0, dtype=np.intp), z, z, z, z)
    gi = np.concatenate([np.full(len(g.contacts_mm), i) for i, g in enumerate(grasps)])
    c = np.concatenate([g.contacts_mm for g in grasps])
    k = np.concatenate([g.closing for g in grasps])
    n = np.array([regions[r].normal for g in grasps for r in g.finger_regions], dtype=float)
    push = -k
    cos_g = np.maximum(np.einsum("kd,kd->k", push, n), 1e-6)
    sin_g = np.abs(cross2(push, n))
    s_touch = (tip.radius_mm + tip.half_width_mm * sin_g) / cos_g
    side = np.stack([-k[:, 1], k[:, 0]], axis=1)
    return FingerPaths(grasp=gi, start=c + (s_touch + clearance_mm)[:, None] * k,
                       end=c + (s_touch + margin_mm)[:, None] * k,
                       touch=c + s_touch[:, None] * k, side=side)


def reachability(grasps: Sequence[Grasp], regions: Mapping[int, Region], tip: TipShape,
                 clearance_mm: float, margin_mm: float, obs: Obstacles) -> list[str | None]:
    """For each grasp None when reachable, else the first failing check's reason."""
    fp = finger_paths(grasps, regions, tip, clearance_mm, margin_mm)
    r, b = tip.radius_mm, tip.half_width_mm
    need = r - _CLEAR_TOL_MM
    pre = (sweep_clearance(fp.start, fp.start, fp.side, b, r, obs) < need) | inside_material(
        fp.start, obs)
    path = sweep_clearance(fp.start, fp.end, fp.side, b, r, obs) < need
    out: list[str | None] = []
    for i in range(len(grasps)):
        sel = np.nonzero(fp.grasp == i)[0]
        if np.any(pre[sel]):
            out.append(Reason.PRESHAPE)
        elif np.any(path[sel]):
            out.append(Reason.CLOSING)
        elif _tips_overlap(fp.touch[sel], fp.side[sel], b, r):
            out.append(Reason.TIPS)
        else:
            out.append(None)
    return out


def _tips_overlap(touch: Array, side: Array, half_width_mm: float, radius_mm: float) -> bool:
    i, j = np.triu_indices(len(touch), 1)
    a0, a1 = touch[i] - half_width_mm * side[i], touch[i] + half_width_mm * side[i]
    b0, b1 = touch[j] - half_width_mm * side[j], touch[j] + half_width_mm * side[j]
    return bool(np.any(segment_distance(a0, a1, b0, b1) < 2 * radius_mm - _CLEAR_TOL_MM))

"""Contour curvature by k-angular bending (Rosenfeld and Johnston), in degrees.

The contour is first resampled at uniform arc length (``resample_closed``), so a support of
``k`` samples is the same arc length everywhere and ``k`` can be given in millimetres.

Definition used throughout the planner: the *k-angular bending* at sample i is the signed
turning angle, in degrees, from the backward k-vector a = p[i] - p[i-k] to the forward k-vector
b = p[i+k] - p[i] (Rosenfeld–Johnston's k-cosine measures the angle between p[i-k] - p[i] and
p[i+k] - p[i]; the bending is 180 degrees minus that angle). It is 0 on a straight stretch, the
full exterior angle at a polygon corner whose neighbouring edges are longer than k, and about
k/R radians on a circle of radius R (the chords lie along the tangents k/2 before and after
i). With the material on the left of the direction of travel (inward normal
n = (-t_y, t_x), see ``graspd.plan``), turning toward the material is positive: convexities
are positive, concavities (and the boundary of a hole) negative.

Several contours (an object's outside and holes, or a whole frame's) are processed as one
batch of *rings*: their samples concatenated, with per-ring cyclic indexing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspd.planner import kernels

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

MIN_SAMPLES = 8  # a resampled contour has at least this many points


@dataclass(frozen=True)
class Rings:
    """Closed contours resampled at uniform arc length, concatenated, with their bending."""

    points: Array  # (N, 2) every ring's samples, ring after ring
    start: IntArray  # (C,) index of each ring's first sample
    size: IntArray  # (C,) samples per ring
    k: IntArray  # (C,) bending support per ring, in samples
    bending_deg: Array  # (N,) signed k-angular bending of every sample
    ring: IntArray  # (N,) the ring of each sample

    def cyclic(self, idx: IntArray, offset: IntArray | int) -> IntArray:
        """Index of the sample ``offset`` steps after sample ``idx`` within its own ring."""
        r = self.ring.take(idx)
        s, m = self.start.take(r), self.size.take(r)
        return np.asarray(s + (idx - s + offset) % m, dtype=np.intp)

    def rolled(self, values: NDArray[Any], offset: Sequence[int]) -> NDArray[Any]:
        """``values`` (one row per sample) with each ring's rows rotated so that row i holds
        the value ``offset[ring]`` samples after sample i: ``values[cyclic(i, offset)]``.

        A few slice copies per ring instead of index arithmetic over every sample.
        """
        out = np.empty_like(values)
        for s, m, o in zip(self.start.tolist(), self.size.tolist(), offset, strict=True):
            o %= m
            out[s:s + m - o] = values[s + o:s + m]
            out[s + m - o:s + m] = values[s:s + o]
        return out


def resample_rings(contours: Sequence[Array], step_mm: float) -> tuple[Array, IntArray, Array]:
    """Resample closed polylines at uniform arc length, about ``step_mm`` apart.

    Each ring's perimeter is divided into round(perimeter / step_mm) equal steps (at least
    ``MIN_SAMPLES``); each ring's first output point is its first input point. Returns the
    concatenated samples (N, 2), the sample count per ring and each ring's actual step.
    """
    if kernels.on() and all(len(c) for c in contours):  # (a ring without points: numpy's error)
        from graspd.planner.regions_kernel import resample, stacked

        pts, size, step = resample(*stacked(contours), step_mm)
        return pts, size, step
    rings = [np.asarray(c, dtype=float).reshape(-1, 2) for c in contours]
    xy = np.concatenate([x for r in rings for x in (r, r[:1])])  # each ring closed
    d = xy[1:] - xy[:-1]
    seg = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    ends = np.array([len(r) + 1 for r in rings]).cumsum() - 1  # each ring's closing point
    firsts = np.concatenate([[0], ends[:-1] + 1])
    seg0 = np.concatenate([seg, [0.0]])
    perimeter = np.add.reduceat(seg0, firsts)
    perimeter -= seg0[ends]  # drop the hop from one ring to the next
    seg[ends[:-1]] = 1.0  # a gap between rings that no target falls in
    s = np.concatenate([[0.0], seg.cumsum()])
    size = np.maximum(MIN_SAMPLES, (perimeter / step_mm).round()).astype(np.intp)
    step = np.where(perimeter > 0, perimeter / size, 0.0)
    # Arc-length targets, ring by ring: its start plus a whole number of its steps.
    t = np.concatenate([f + np.arange(n) * h for f, n, h in zip(
        s.take(firsts).tolist(), size.tolist(), step.tolist(), strict=True)])
    pts = np.empty((len(t), 2))
    pts[:, 0], pts[:, 1] = np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])
    return pts, size, step


def curvature_rings(contours: Sequence[Array], k_mm: float, step_mm: float) -> Rings:
    """Resample every contour and compute the k-angular bending of all their samples."""
    if kernels.on() and all(len(c) for c in contours):
        from graspd.planner.regions_kernel import resample_bend, stacked

        pts, size, _, start, k, cross, dot = resample_bend(*stacked(contours), step_mm, k_mm)
        ring = np.arange(len(size), dtype=np.intp).repeat(size)
        return Rings(pts, start, size, k, np.degrees(np.arctan2(cross, dot)), ring)
    pts, size, step = resample_rings(contours, step_mm)
    start = (size.cumsum() - size).astype(np.intp)
    k = np.maximum(1, (k_mm / np.where(step > 0, step, step_mm)).round()).astype(np.intp)
    k = np.maximum(1, np.minimum(k, (size - 1) // 2)).astype(np.intp)
    ring = np.arange(len(size), dtype=np.intp).repeat(size)
    bending = np.empty(len(pts))
    rings = Rings(pts, start, size.astype(np.intp), k, bending, ring)
    kk = k.tolist()
    a = pts - rings.rolled(pts, [-x for x in kk])  # p[i] - p[i-k]
    b = rings.rolled(pts, kk) - pts  # p[i+k] - p[i]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    np.degrees(np.arctan2(cross, dot), out=bending)
    return rings


def resample_closed(points_mm: Array, step_mm: float) -> Array:
    """One closed polyline (N, 2) resampled at uniform arc length (see ``resample_rings``)."""
    return resample_rings([points_mm], step_mm)[0]


def curvature(points_mm: Array, k_mm: float, step_mm: float) -> tuple[Array, Array, int]:
    """Resample one contour and compute its bending: (samples (M, 2), bending_deg (M,), k)."""
    rings = curvature_rings([points_mm], k_mm, step_mm)
    return rings.points, rings.bending_deg, int(rings.k[0])

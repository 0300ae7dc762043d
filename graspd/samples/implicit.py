"""Smooth organic outlines (toy animals, scissors, pincers) from implicit fields.

A shape is a field f(p) over the plane, negative inside, built from primitives (circles,
ellipses, capsules) joined by a smooth minimum so limbs blend into bodies the way moulded
objects do; holes are cut with a sharp difference. :func:`trace` turns a field into polygons:
the sign of f on a coarse grid gives the topology (OpenCV traces outer boundaries and their
holes), the traced chain is resampled at a fixed arc length, and every vertex is projected onto
the zero level by Newton steps, so the vertices lie on the analytic outline itself, not on a
pixel staircase.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Field = Callable[[Array], Array]  # (N, 2) points in mm -> (N,) values, negative inside


def circle(cx: float, cy: float, r: float) -> Field:
    def f(p: Array) -> Array:
        return np.asarray(np.hypot(p[:, 0] - cx, p[:, 1] - cy) - r)
    return f


def ellipse(cx: float, cy: float, a: float, b: float, angle_deg: float = 0.0) -> Field:
    """An ellipse with semi-axes a (along angle_deg) and b; distance-like near its boundary."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))

    def f(p: Array) -> Array:
        dx, dy = p[:, 0] - cx, p[:, 1] - cy
        u, v = (c * dx + s * dy) / a, (-s * dx + c * dy) / b
        return np.asarray((np.hypot(u, v) - 1.0) * min(a, b))
    return f


def capsule(x0: float, y0: float, x1: float, y1: float, r: float) -> Field:
    """The points within r of the segment (x0, y0)-(x1, y1)."""
    d = np.array([x1 - x0, y1 - y0])
    dd = float(d @ d)

    def f(p: Array) -> Array:
        q = p - np.array([x0, y0])
        t = np.clip((q @ d) / dd, 0.0, 1.0)
        return np.asarray(np.hypot(q[:, 0] - t * d[0], q[:, 1] - t * d[1]) - r)
    return f


def smooth_union(fields: list[Field], k_mm: float) -> Field:
    """Union whose creases are rounded over about ``k_mm`` (polynomial smooth minimum)."""
    def f(p: Array) -> Array:
        acc = fields[0](p)
        for g in fields[1:]:
            b = g(p)
            h = np.clip(0.5 + 0.5 * (b - acc) / k_mm, 0.0, 1.0)
            acc = b + (acc - b) * h - k_mm * h * (1.0 - h)
        return np.asarray(acc)
    return f


def subtract(f: Field, holes: list[Field]) -> Field:
    """``f`` with the insides of ``holes`` removed (sharp edges)."""
    def g(p: Array) -> Array:
        out = f(p)
        for h in holes:
            out = np.maximum(out, -h(p))
        return np.asarray(out)
    return g


def scaled(f: Field, s: float) -> Field:
    """``f`` enlarged by the factor s about the origin."""
    def g(p: Array) -> Array:
        return np.asarray(f(p / s) * s)
    return g


def trace(f: Field, bbox: tuple[float, float, float, float], grid_mm: float = 0.25,
          spacing_mm: float = 0.4) -> list[list[Array]]:
    """Polygons (per object: outer ring, then holes) of the region where ``f`` < 0."""
    x0, y0, x1, y1 = bbox
    pad = 3 * grid_mm
    xs = np.arange(x0 - pad, x1 + pad, grid_mm)
    ys = np.arange(y0 - pad, y1 + pad, grid_mm)
    gx, gy = np.meshgrid(xs, ys)
    inside = f(np.stack([gx.ravel(), gy.ravel()], axis=1)).reshape(gx.shape) < 0
    traced, hierarchy = cv2.findContours(inside.astype(np.uint8), cv2.RETR_CCOMP,
                                         cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []
    links = hierarchy[0]

    def ring(i: int) -> Array:
        idx = traced[i].reshape(-1, 2).astype(float)
        pts = np.stack([xs[0] + idx[:, 0] * grid_mm, ys[0] + idx[:, 1] * grid_mm], axis=1)
        return _project(f, _resample(pts, spacing_mm))

    objects = []
    for i in np.flatnonzero(links[:, 3] < 0):
        rings = [ring(int(i))]
        child = links[i, 2]
        while child >= 0:
            rings.append(ring(int(child)))
            child = links[child, 0]
        objects.append(rings)
    return objects


def _resample(pts: Array, spacing: float) -> Array:
    """A closed polyline resampled at (nearly) uniform arc length."""
    closed = np.vstack([pts, pts[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(8, round(s[-1] / spacing))
    t = np.arange(n) * (s[-1] / n)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)


def _project(f: Field, p: Array, steps: int = 6, h: float = 1e-5) -> Array:
    """Newton steps along the field's gradient onto its zero level."""
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    for _ in range(steps):
        v = f(p)
        g = np.stack([f(p + ex) - f(p - ex), f(p + ey) - f(p - ey)], axis=1) / (2 * h)
        gg = np.maximum((g * g).sum(axis=1), 1e-12)
        p = p - (v / gg)[:, None] * g
    return p

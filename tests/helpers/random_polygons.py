"""Random polygons for the planner's hypothesis tests, and the true normals at contacts."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from graspd.vision.render import signed_area

CENTER = np.array([96.0, 72.0])  # the middle of a 640 x 480 frame at 0.3 mm/px


@st.composite
def polygons(draw: st.DrawFn) -> np.ndarray:
    """A star-shaped polygon (simple by construction), or the convex hull of one."""
    n = draw(st.integers(3, 12))
    gaps = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    angles = np.cumsum(gaps) / gaps.sum() * 2 * math.pi + draw(st.floats(0, 2 * math.pi))
    radii = np.array(draw(st.lists(st.floats(15.0, 60.0), min_size=n, max_size=n)))
    poly = CENTER + np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    if draw(st.booleans()):
        poly = poly[ConvexHull(poly).vertices]
    return poly if signed_area(poly) > 0 else poly[::-1]


def true_normals(poly: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """Inward unit normal of the polygon edge nearest each contact (material on the left)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("cej,ej->ce", contacts[:, None, :] - a[None], d)
                / np.einsum("ej,ej->e", d, d), 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    edge = np.argmin(np.linalg.norm(foot - contacts[:, None, :], axis=2), axis=1)
    u = d[edge] / np.linalg.norm(d[edge], axis=1, keepdims=True)
    return np.stack([-u[:, 1], u[:, 0]], axis=1)

"""Random polygons for the planner's hypothesis tests, the true normals at contacts and where
planned contacts touch the polygon."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from graspd.plan import Region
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


TOUCH_SLACK_MM = 0.5  # how much farther than its region's offset a contact may be from the
# polygon (the rendered and traced contour is within a pixel or so of it)


def touching(poly: np.ndarray, contacts: np.ndarray,
             regions: Sequence[Region]) -> tuple[np.ndarray, np.ndarray]:
    """Where fingertips pressing along the ``regions``' inward normals through the planned
    ``contacts`` meet the polygon, and its inward unit normals there (material on the left):
    the crossing of each contact's normal line with the polygon nearest to it.

    A planned contact lies on its region's segment, which strays from the contour by up to
    the region's ``offset_mm``; beside a concave corner the polygon edge nearest to it can
    be the corner's other face, which the fingertip does not touch. A contact whose normal
    line meets the polygon no nearer than that (plus ``TOUCH_SLACK_MM``) fails here.
    """
    a, d = poly, np.roll(poly, -1, axis=0) - poly
    points, out = np.empty_like(contacts, dtype=float), np.empty_like(contacts, dtype=float)
    for i, (c, r) in enumerate(zip(contacts, regions, strict=True)):
        n = np.asarray(r.normal)
        # c + t n = a + s d for every edge: t along the normal, s along the edge.
        det = n[1] * d[:, 0] - n[0] * d[:, 1]
        rel = a - c
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rel[:, 1] * d[:, 0] - rel[:, 0] * d[:, 1]) / det
            s = (rel[:, 1] * n[0] - rel[:, 0] * n[1]) / det
        t = np.where((np.abs(det) > 1e-12) & (s >= 0) & (s <= 1), t, np.inf)
        e = int(np.argmin(np.abs(t)))
        reach_mm = max(r.offset_mm, default=0.0) + TOUCH_SLACK_MM
        assert abs(t[e]) <= reach_mm, (
            f"contact {c.tolist()} on region {r.id}: its normal line meets the polygon "
            f"{abs(t[e]):.2f} mm away, more than {reach_mm:.2f} mm")
        points[i] = c + t[e] * n
        u = d[e] / np.linalg.norm(d[e])
        out[i] = (-u[1], u[0])
    return points, out

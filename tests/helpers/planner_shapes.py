"""Known shapes for the planner tests, as objects built straight from mm polygons."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from graspd.plan import Contour, SceneObject
from graspd.vision.render import signed_area

Array = NDArray[np.float64]
CENTER = np.array([96.0, 72.0])  # the middle of a 640 x 480 frame at 0.3 mm/px


def ngon(n: int, radius_mm: float, center: tuple[float, float] = (100.0, 100.0),
         rot_deg: float = 0.0) -> Array:
    """A regular n-gon, counter-clockwise in x-right/y-down terms (positive shoelace)."""
    a = np.radians(rot_deg) + 2 * np.pi * np.arange(n) / n
    return np.stack([center[0] + radius_mm * np.cos(a), center[1] + radius_mm * np.sin(a)], 1)


def rectangle(w_mm: float, h_mm: float, center: tuple[float, float] = (100.0, 100.0)) -> Array:
    cx, cy = center
    return np.array([[cx - w_mm / 2, cy - h_mm / 2], [cx + w_mm / 2, cy - h_mm / 2],
                     [cx + w_mm / 2, cy + h_mm / 2], [cx - w_mm / 2, cy + h_mm / 2]])


def shoelace2(poly: Array) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def dense(poly: Array, step_mm: float = 0.2) -> Array:
    """Points every ~step_mm along the closed polygon's edges."""
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step_mm)))
        out.append(a + (np.arange(n) / n)[:, None] * (b - a))
    return np.vstack(out)


def transform(poly: Array, angle_deg: float = 0.0, shift: tuple[float, float] = (0.0, 0.0),
              scale: float = 1.0, about: tuple[float, float] = (100.0, 100.0)) -> Array:
    """Rotate by angle_deg and scale about ``about``, then shift."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    rot = np.array([[c, -s], [s, c]])
    return (poly - about) @ rot.T * scale + np.asarray(about) + np.asarray(shift)


def make_object(outer: Array, holes: tuple[Array, ...] = (), oid: int = 0,
                step_mm: float = 0.2) -> SceneObject:
    """A SceneObject (mm_per_px = 1) from an outer polygon and hole polygons, any orientation."""
    outer = outer if shoelace2(outer) > 0 else outer[::-1]
    holes = tuple(h if shoelace2(h) < 0 else h[::-1] for h in holes)
    contours = tuple(Contour(id=i, hole=i > 0, points_px=dense(p, step_mm),
                             points_mm=dense(p, step_mm))
                     for i, p in enumerate((outer, *holes)))
    # Area moments of the polygon with holes (Green's theorem, signed areas add up).
    m00 = m10 = m01 = m20 = m02 = m11 = 0.0
    for p in (outer, *holes):
        x, y = p[:, 0], p[:, 1]
        x1, y1 = np.roll(x, -1), np.roll(y, -1)
        cr = x * y1 - x1 * y
        m00 += cr.sum() / 2
        m10 += ((x + x1) * cr).sum() / 6
        m01 += ((y + y1) * cr).sum() / 6
        m20 += ((x * x + x * x1 + x1 * x1) * cr).sum() / 12
        m02 += ((y * y + y * y1 + y1 * y1) * cr).sum() / 12
        m11 += ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cr).sum() / 24
    cx, cy = m10 / m00, m01 / m00
    cov = np.array([[m20 / m00 - cx * cx, m11 / m00 - cx * cy],
                    [m11 / m00 - cx * cy, m02 / m00 - cy * cy]])
    ev, vec = np.linalg.eigh(cov)
    a, b = 2 * np.sqrt(max(ev[1], 0.0)), 2 * np.sqrt(max(ev[0], 0.0))
    return SceneObject(id=oid, contours=contours, centroid_px=(cx, cy), centroid_mm=(cx, cy),
                       area_mm2=float(m00), semi_axes_mm=(float(a), float(b)),
                       axis_deg=float(np.degrees(np.arctan2(vec[1, 1], vec[0, 1]))))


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

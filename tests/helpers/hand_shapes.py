"""Known geometry for the hand-stage tests: polygons as objects, edges as regions, grasps."""

from __future__ import annotations

import math

import numpy as np

from graspd.plan import Contour, Pair, Region, SceneObject, Triplet
from graspd.planner.forceclosure import epsilon

Array = np.ndarray


def polygon_moments(pts: Array) -> tuple[float, Array, Array]:
    """Area, centroid and central second-moment matrix of a simple polygon (shoelace)."""
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = cr.sum() / 2
    cx = ((x + xn) * cr).sum() / (6 * area)
    cy = ((y + yn) * cr).sum() / (6 * area)
    ixx = ((y * y + y * yn + yn * yn) * cr).sum() / 12 - area * cy * cy
    iyy = ((x * x + x * xn + xn * xn) * cr).sum() / 12 - area * cx * cx
    ixy = ((x * yn + 2 * x * y + 2 * xn * yn + xn * y) * cr).sum() / 24 - area * cx * cy
    return float(area), np.array([cx, cy]), np.array([[iyy, ixy], [ixy, ixx]])


def make_object(outer: Array, holes: tuple[Array, ...] = (), object_id: int = 0,
                first_contour_id: int = 0) -> SceneObject:
    """A SceneObject from an outer polygon (positive shoelace area) and hole polygons."""
    outer = np.asarray(outer, dtype=float)
    # Holes have negative shoelace areas: summing signed parts subtracts them (parallel axes).
    parts = [polygon_moments(outer)] + [polygon_moments(np.asarray(h, dtype=float))
                                        for h in holes]
    assert parts[0][0] > 0 and all(a < 0 for a, _, _ in parts[1:])
    a_tot = sum(a for a, _, _ in parts)
    cen = np.sum([a * c for a, c, _ in parts], axis=0) / a_tot
    m = np.sum([mm + a * np.outer(c - cen, c - cen) for a, c, mm in parts], axis=0)
    lam = np.sort(np.linalg.eigvalsh(m))[::-1]
    semi = tuple(float(2 * math.sqrt(max(v, 0) / a_tot)) for v in lam)
    contours = [Contour(first_contour_id, False, outer.copy(), outer.copy())]
    contours += [Contour(first_contour_id + 1 + i, True, np.asarray(h, float),
                         np.asarray(h, float)) for i, h in enumerate(holes)]
    return SceneObject(id=object_id, contours=tuple(contours), centroid_px=(cen[0], cen[1]),
                       centroid_mm=(float(cen[0]), float(cen[1])), area_mm2=float(a_tot),
                       semi_axes_mm=(semi[0], semi[1]), axis_deg=0.0)


def edge_regions(obj: SceneObject, first_id: int = 0) -> list[Region]:
    """One region per polygon edge of every contour, inward normal n = (-t_y, t_x)."""
    out = []
    rid = first_id
    for c in obj.contours:
        p = c.points_mm
        for i in range(len(p)):
            a, b = p[i], p[(i + 1) % len(p)]
            t = (b - a) / np.linalg.norm(b - a)
            out.append(Region(rid, obj.id, c.id, a.copy(), b.copy(), np.array([-t[1], t[0]]),
                              float(np.linalg.norm(b - a))))
            rid += 1
    return out


def regular_polygon(n: int, apothem: float, centre: tuple[float, float] = (0.0, 0.0),
                    phase_deg: float = 0.0) -> Array:
    """Vertices of a regular n-gon with the given apothem, positive shoelace area."""
    r = apothem / math.cos(math.pi / n)
    ang = np.radians(phase_deg) + 2 * math.pi * (np.arange(n) + 0.5) / n
    return np.stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)], axis=1)


def centre_of(r: Region) -> Array:
    return (r.start_mm + r.end_mm) / 2


def pair_on(obj: SceneObject, ra: Region, rb: Region, ca: Array | None = None,
            cb: Array | None = None) -> Pair:
    c = np.stack([centre_of(ra) if ca is None else ca, centre_of(rb) if cb is None else cb])
    eps = float(epsilon(c[None], np.stack([ra.normal, rb.normal])[None], math.tan(math.radians(15)),
                        np.asarray(obj.centroid_mm), float(np.mean(obj.semi_axes_mm)))[0])
    return Pair(obj.id, (ra.id, rb.id), c, "squeeze", eps)


def triplet_on(obj: SceneObject, regions: tuple[Region, Region, Region], contacts: Array,
               focus: Array) -> Triplet:
    n = np.stack([r.normal for r in regions])
    eps = float(epsilon(np.asarray(contacts)[None], n[None], math.tan(math.radians(15)),
                        np.asarray(obj.centroid_mm), float(np.mean(obj.semi_axes_mm)))[0])
    ids = (regions[0].id, regions[1].id, regions[2].id)
    return Triplet(obj.id, ids, np.asarray(contacts, float),
                   np.asarray(focus, float), eps)

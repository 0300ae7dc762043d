"""Known geometry for the planner tests: polygons, objects built from them, edges as regions.

``make_object`` is the one way the tests turn mm polygons into a SceneObject: its area,
centroid and equivalent ellipse come from ``graspd.vision.moments`` (Green's theorem, the sums
vision measures with), its contours are the polygons' vertices or, with ``step_mm``, points
sampled along the edges as a traced contour would be.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from graspd.plan import Contour, Pair, PairKind, Region, SceneObject, Triplet
from graspd.planner.forceclosure import epsilon
from graspd.vision.moments import cyclic, ring_sums

Array = NDArray[np.float64]


def ngon(n: int, radius_mm: float, center: tuple[float, float] = (100.0, 100.0),
         rot_deg: float = 0.0) -> Array:
    """A regular n-gon, counter-clockwise in x-right/y-down terms (positive shoelace)."""
    a = np.radians(rot_deg) + 2 * np.pi * np.arange(n) / n
    return np.stack([center[0] + radius_mm * np.cos(a), center[1] + radius_mm * np.sin(a)], 1)


def regular_polygon(n: int, apothem: float, centre: tuple[float, float] = (0.0, 0.0),
                    phase_deg: float = 0.0) -> Array:
    """Vertices of a regular n-gon with the given apothem, positive shoelace area."""
    r = apothem / math.cos(math.pi / n)
    ang = np.radians(phase_deg) + 2 * math.pi * (np.arange(n) + 0.5) / n
    return np.stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)], axis=1)


def rectangle(w_mm: float, h_mm: float, center: tuple[float, float] = (100.0, 100.0)) -> Array:
    cx, cy = center
    return np.array([[cx - w_mm / 2, cy - h_mm / 2], [cx + w_mm / 2, cy - h_mm / 2],
                     [cx + w_mm / 2, cy + h_mm / 2], [cx - w_mm / 2, cy + h_mm / 2]])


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


def _sums(rings: list[Array], ref: Array) -> Array:
    """Per ring (R, 6): signed area and the integrals of x, y, x², y², xy about ``ref``."""
    starts, nxt, _ = cyclic(np.array([len(r) for r in rings], dtype=np.intp))
    return ring_sums(np.concatenate(rings) - ref, nxt, starts)


def make_object(outer: Array, holes: tuple[Array, ...] = (), object_id: int = 0,
                first_contour_id: int = 0, step_mm: float | None = None) -> SceneObject:
    """A SceneObject (mm_per_px = 1) from an outer polygon and hole polygons.

    Any orientation: the outer ring is made positive and the holes negative. The contours are
    the vertices (one ``edge_regions`` region per edge) or, with ``step_mm``, points that far
    apart along the edges.
    """
    rings = [np.asarray(p, dtype=float) for p in (outer, *holes)]
    ref = rings[0].mean(axis=0)
    sums = _sums(rings, ref)
    flip = (sums[:, 0] > 0) != (np.arange(len(rings)) == 0)
    sums[flip] *= -1.0  # a reversed ring negates all its integrals
    rings = [r[::-1].copy() if f else r for r, f in zip(rings, flip, strict=True)]
    total = sums.sum(axis=0)  # holes subtract: their areas are negative now
    area = total[0]
    c = total[1:3] / area
    cov = np.array([[total[3] / area - c[0] ** 2, total[5] / area - c[0] * c[1]],
                    [total[5] / area - c[0] * c[1], total[4] / area - c[1] ** 2]])
    ev, vec = np.linalg.eigh(cov)
    semi = 2 * np.sqrt(np.maximum(ev[::-1], 0.0))
    cx, cy = (float(v) for v in c + ref)
    points = [r if step_mm is None else dense(r, step_mm) for r in rings]
    contours = tuple(Contour(first_contour_id + i, i > 0, p.copy(), p.copy())
                     for i, p in enumerate(points))
    return SceneObject(id=object_id, contours=contours, centroid_px=(cx, cy),
                       centroid_mm=(cx, cy), area_mm2=float(area),
                       semi_axes_mm=(float(semi[0]), float(semi[1])),
                       axis_deg=float(np.degrees(np.arctan2(vec[1, 1], vec[0, 1]))))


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


def centre_of(r: Region) -> Array:
    return np.asarray((r.start_mm + r.end_mm) / 2)


def pair_on(obj: SceneObject, ra: Region, rb: Region, ca: Array | None = None,
            cb: Array | None = None) -> Pair:
    c = np.stack([centre_of(ra) if ca is None else ca, centre_of(rb) if cb is None else cb])
    eps = float(epsilon(c[None], np.stack([ra.normal, rb.normal])[None], math.tan(math.radians(15)),
                        np.asarray(obj.centroid_mm), float(np.mean(obj.semi_axes_mm)))[0])
    return Pair(obj.id, (ra.id, rb.id), c, PairKind.SQUEEZE, eps)


def triplet_on(obj: SceneObject, regions: tuple[Region, Region, Region], contacts: Array,
               focus: Array) -> Triplet:
    n = np.stack([r.normal for r in regions])
    eps = float(epsilon(np.asarray(contacts)[None], n[None], math.tan(math.radians(15)),
                        np.asarray(obj.centroid_mm), float(np.mean(obj.semi_axes_mm)))[0])
    ids = (regions[0].id, regions[1].id, regions[2].id)
    return Triplet(obj.id, ids, np.asarray(contacts, float),
                   np.asarray(focus, float), eps)

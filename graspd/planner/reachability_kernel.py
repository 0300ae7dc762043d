"""``reachability._reach`` compiled with numba (the ``fast`` extra), same verdicts.

The numpy stage measures every finger's preshape footprint and closing sweep against every
nearby edge in a few dozen array calls (0.1-0.9 ms per plan on the samples, mostly call
overhead); here each grasp runs its checks in turn, in the numpy order of precedence
(preshape, closing, fingertips), and stops at the first that fails. Each clearance is the
numpy one bit for bit: the same footprint corners, the same near-edge boxes, the same
``segment_distance_xy`` operations in the same order, minima taken in edge order with
``np.minimum``'s nan semantics. ``sweep_clearance`` and ``inside_material`` are the numpy
functions of the same names on the same arrays (``Obstacles``' fields).
"""

from __future__ import annotations

import math

import numpy as np

from graspd.planner.jit import jit, jit_inline, nan_max, nan_min
from graspd.planner.reachability import _CLEAR_TOL_MM

PRESHAPE, CLOSING, TIPS = 1, 2, 3  # reach's codes (0: reachable)


@jit_inline
def _point_segment(px, py, ax, ay, bx, by):  # type: ignore[no-untyped-def]
    """``geometry._point_segment`` of one point and segment (np.clip: max, then min)."""
    abx, aby = bx - ax, by - ay
    den = abx * abx + aby * aby
    t = nan_min(nan_max(((px - ax) * abx + (py - ay) * aby) / (den if den > 0 else 1.0),
                        0.0), 1.0)
    return math.hypot(px - (ax + t * abx), py - (ay + t * aby))


@jit
def segment_distance(p0x, p0y, p1x, p1y, q0x, q0y, q1x, q1y):  # type: ignore[no-untyped-def]
    """``geometry.segment_distance_xy`` of one pair of segments."""
    d = nan_min(nan_min(_point_segment(p0x, p0y, q0x, q0y, q1x, q1y),
                        _point_segment(p1x, p1y, q0x, q0y, q1x, q1y)),
                nan_min(_point_segment(q0x, q0y, p0x, p0y, p1x, p1y),
                        _point_segment(q1x, q1y, p0x, p0y, p1x, p1y)))
    px, py, qx, qy = p1x - p0x, p1y - p0y, q1x - q0x, q1y - q0y
    o1 = px * (q0y - p0y) - py * (q0x - p0x)
    o2 = px * (q1y - p0y) - py * (q1x - p0x)
    o3 = qx * (p0y - q0y) - qy * (p0x - q0x)
    o4 = qx * (p1y - q0y) - qy * (p1x - q0x)
    return 0.0 if (o1 * o2 < 0 and o3 * o4 < 0) else d


@jit
def _clearance(sx, sy, ex, ey, dx, dy, half_width, reach_mm, edges, box, c, near):  # type: ignore[no-untyped-def]
    """One footprint of ``reachability.sweep_clearance`` (``box``: ``_boxes``; buffers ``c``
    (4, 2) for the corners, ``near`` (E,) for the near-edge test)."""
    ox, oy = half_width * dx, half_width * dy
    if half_width > 0:  # the parallelogram's four corners
        n = 4
        c[0, 0], c[0, 1] = sx - ox, sy - oy
        c[1, 0], c[1, 1] = ex - ox, ey - oy
        c[2, 0], c[2, 1] = ex + ox, ey + oy
        c[3, 0], c[3, 1] = sx + ox, sy + oy
    else:  # a disc's sweep: the one segment
        n = 2
        c[0, 0], c[0, 1] = sx, sy
        c[1, 0], c[1, 1] = ex, ey
    lox, loy, hix, hiy = c[0, 0], c[0, 1], c[0, 0], c[0, 1]
    for i in range(1, n):
        lox, loy = nan_min(lox, c[i, 0]), nan_min(loy, c[i, 1])
        hix, hiy = nan_max(hix, c[i, 0]), nan_max(hiy, c[i, 1])
    lox, loy, hix, hiy = lox - reach_mm, loy - reach_mm, hix + reach_mm, hiy + reach_mm
    ax = ay = bx = by = 0.0  # for the test of an edge wholly inside the parallelogram
    det, ok = 1.0, False
    if n > 2:
        ax, ay = c[1, 0] - c[0, 0], c[1, 1] - c[0, 1]
        bx, by = c[3, 0] - c[0, 0], c[3, 1] - c[0, 1]
        det = ax * by - ay * bx
        ok = abs(det) > 1e-12
        if not ok:
            det = 1.0
    out = math.inf
    first = True
    hi_x, lo_x, hi_y, lo_y = box[0], box[1], box[2], box[3]
    for e in range(edges.shape[0]):  # a loop of its own, without branches: 10-40% faster
        near[e] = (hi_x[e] >= lox) & (lo_x[e] <= hix) & (hi_y[e] >= loy) & (lo_y[e] <= hiy)
    for e in range(edges.shape[0]):
        if not near[e]:
            continue
        q0x, q0y, q1x, q1y = edges[e, 0, 0], edges[e, 0, 1], edges[e, 1, 0], edges[e, 1, 1]
        dist = segment_distance(c[0, 0], c[0, 1], c[1, 0], c[1, 1], q0x, q0y, q1x, q1y)
        if n > 2:
            for i in range(1, n):
                j = (i + 1) % n
                dist = nan_min(dist, segment_distance(c[i, 0], c[i, 1], c[j, 0], c[j, 1],
                                                      q0x, q0y, q1x, q1y))
            rx, ry = q0x - c[0, 0], q0y - c[0, 1]
            alpha, beta = (rx * by - ry * bx) / det, (ax * ry - ay * rx) / det
            if ok and alpha > 0 and alpha < 1 and beta > 0 and beta < 1:
                dist = 0.0
        out = dist if first else nan_min(out, dist)
        first = False
    return out


@jit
def _boxes(elo, ehi):  # type: ignore[no-untyped-def]
    """The edges' bounding boxes as rows (4, E): hi x, lo x, hi y, lo y."""
    box = np.empty((4, elo.shape[0]))
    for e in range(elo.shape[0]):
        box[0, e], box[1, e], box[2, e], box[3, e] = ehi[e, 0], elo[e, 0], ehi[e, 1], elo[e, 1]
    return box


@jit
def _inside(px, py, edges, group_lo, group_hi, starts):  # type: ignore[no-untyped-def]
    """One point of ``reachability.inside_material``."""
    inside = False
    for g in range(group_lo.shape[0]):
        if not (px >= group_lo[g, 0] and py >= group_lo[g, 1] and px <= group_hi[g, 0]
                and py <= group_hi[g, 1]):
            continue
        odd = False
        for e in range(starts[g], starts[g + 1]):
            ax, ay, bx, by = edges[e, 0, 0], edges[e, 0, 1], edges[e, 1, 0], edges[e, 1, 1]
            if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (by - ay):
                odd = not odd
        inside = inside or odd
    return inside


@jit
def sweep_clearance(starts, ends, sides, half_width, reach_mm, edges, elo, ehi):  # type: ignore[no-untyped-def]
    """``reachability.sweep_clearance`` (K,) of footprints (K, 2) against ``edges``."""
    out = np.empty(starts.shape[0])
    box, c, near = _boxes(elo, ehi), np.empty((4, 2)), np.empty(edges.shape[0], np.bool_)
    for k in range(starts.shape[0]):
        out[k] = _clearance(starts[k, 0], starts[k, 1], ends[k, 0], ends[k, 1], sides[k, 0],
                            sides[k, 1], half_width, reach_mm, edges, box, c, near)
    return out


@jit
def inside_material(points, edges, group_lo, group_hi, starts):  # type: ignore[no-untyped-def]
    """``reachability.inside_material`` (K,) of points (K, 2)."""
    out = np.empty(points.shape[0], dtype=np.bool_)
    for k in range(points.shape[0]):
        out[k] = _inside(points[k, 0], points[k, 1], edges, group_lo, group_hi, starts)
    return out


@jit
def _tips_overlap(touch, side, half_width, radius):  # type: ignore[no-untyped-def]
    """``reachability._tips_overlap`` of one grasp (touch, side (F, 2))."""
    lim = 2 * radius - _CLEAR_TOL_MM
    F = touch.shape[0]
    for i in range(F - 1):
        for j in range(i + 1, F):
            if half_width == 0:
                d = math.hypot(touch[i, 0] - touch[j, 0], touch[i, 1] - touch[j, 1])
            else:
                ox, oy = half_width * side[i, 0], half_width * side[i, 1]
                px, py = half_width * side[j, 0], half_width * side[j, 1]
                d = segment_distance(touch[i, 0] - ox, touch[i, 1] - oy, touch[i, 0] + ox,
                                     touch[i, 1] + oy, touch[j, 0] - px, touch[j, 1] - py,
                                     touch[j, 0] + px, touch[j, 1] + py)
            if d < lim:
                return True
    return False


@jit
def reach(contacts, closing, normals, radius, half_width, clearance, margin, edges, elo, ehi,  # type: ignore[no-untyped-def]
          group_lo, group_hi, starts):
    """Per grasp (contacts, closing, the fingers' region normals (B, F, 2)) the first failing
    check of ``reachability._reach``: 0 reachable, else PRESHAPE, CLOSING or TIPS."""
    B, F = contacts.shape[0], contacts.shape[1]
    need = radius - _CLEAR_TOL_MM
    out = np.zeros(B, dtype=np.int64)
    start, end = np.empty((F, 2)), np.empty((F, 2))
    touch, side = np.empty((F, 2)), np.empty((F, 2))
    box, c, near = _boxes(elo, ehi), np.empty((4, 2)), np.empty(edges.shape[0], np.bool_)
    for g in range(B):
        for f in range(F):  # reachability.finger_paths
            kx, ky = closing[g, f, 0], closing[g, f, 1]
            nx, ny = normals[g, f, 0], normals[g, f, 1]
            px, py = -kx, -ky  # the push
            cos_g = nan_max(px * nx + py * ny, 1e-6)
            sin_g = abs(px * ny - py * nx)
            s = (radius + half_width * sin_g) / cos_g
            cx, cy = contacts[g, f, 0], contacts[g, f, 1]
            start[f, 0], start[f, 1] = cx + (s + clearance) * kx, cy + (s + clearance) * ky
            end[f, 0], end[f, 1] = cx + (s + margin) * kx, cy + (s + margin) * ky
            touch[f, 0], touch[f, 1] = cx + s * kx, cy + s * ky
            side[f, 0], side[f, 1] = -ky, kx
        for f in range(F):
            if (_inside(start[f, 0], start[f, 1], edges, group_lo, group_hi, starts)
                    or _clearance(start[f, 0], start[f, 1], start[f, 0], start[f, 1],
                                  side[f, 0], side[f, 1], half_width, radius, edges, box, c,
                                  near) < need):  # the cheaper test first
                out[g] = PRESHAPE
                break
        if out[g]:
            continue
        for f in range(F):
            if _clearance(start[f, 0], start[f, 1], end[f, 0], end[f, 1], side[f, 0],
                          side[f, 1], half_width, radius, edges, box, c, near) < need:
                out[g] = CLOSING
                break
        if not out[g] and _tips_overlap(touch, side, half_width, radius):
            out[g] = TIPS
    return out


def warm_up() -> None:
    """Compile, or read from numba's cache, every kernel (a call on empty inputs)."""
    p, e, b = np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros((0, 3, 2))
    starts = np.zeros(1, dtype=np.int64)
    reach(b, b, b, 8.0, 0.0, 10.0, 1.0, e, p, p, p, p, starts)
    sweep_clearance(p, p, p, 0.0, 8.0, e, p, p)
    inside_material(p, e, p, p, starts)

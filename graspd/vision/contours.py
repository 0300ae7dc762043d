"""Contours per object, refined to the sub-pixel edge, with the object's area and moments.

OpenCV traces the material mask (``RETR_CCOMP``: outer boundaries, each with its holes, so
the holes come grouped with their object). Every traced boundary pixel is then moved along the
local grey gradient to where the unblurred frame crosses the segmentation level (the two class
means' midpoint), sampled bilinearly every half pixel along the gradient and interpolated
linearly between samples: on a clean anti-aliased edge that is the true edge to about a tenth
of a pixel, corners included (tests/test_vision_contours.py measures it). All of it is
vectorised over the points of every kept contour at once.

Points are mapped to table millimetres through the calibration before anything is measured, so
a homography is honoured: area, centroid and the equivalent ellipse (semi-axes 2*sqrt of the
eigenvalues of the area covariance, which gives a and b back for an a-by-b ellipse) come from
Green's-theorem sums over the millimetre polygons, holes subtracting. Orientation follows
graspd.plan: material on the left, so outer contours have positive and holes negative area.

Blobs below ``vision.min_object_area_mm2`` are dropped and holes below
``vision.min_hole_area_mm2`` filled (counted in ``rejections``); objects cut by the image
border are kept, flagged ``touches_border`` and counted, for the planner to skip.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.config import VisionConfig
from graspd.plan import Contour, SceneObject
from graspd.vision.io import Grey, to_grey
from graspd.vision.moments import cyclic, ring_sums
from graspd.vision.segment import Binarisation, Segmentation, binarise, segment_background

Array = NDArray[np.float64]
Index = NDArray[np.intp]

SEARCH_PX = 2.0  # how far along the normal an edge is looked for, each side of a boundary pixel
STEP_PX = 0.5  # sample spacing along the normal
EXPECTED_PX = -0.5  # the edge lies half a pixel outside the traced boundary pixel's centre


@dataclass
class VisionResult:
    """What the vision stage found in one frame."""

    objects: list[SceneObject]
    notes: list[str] = field(default_factory=list)
    rejections: Counter[str] = field(default_factory=Counter)
    mask: Grey | None = None  # 255 = material, before small blobs and holes were dropped
    polarity: str = "dark"
    level: float = 0.0


@dataclass
class _Ring:
    obj: int
    hole: bool
    chain: NDArray[Any]  # (N, 2) int32 traced boundary pixels (column, row)
    turn: float  # the sign of its traced area (+1: material on its left; 0: no area)


def find_objects(image: NDArray[np.generic], vcfg: VisionConfig, cal: Calibration) -> VisionResult:
    """Segment ``image`` and return its objects, each with its outer contour and its holes."""
    seg: Binarisation | Segmentation
    if vcfg.segmentation == "grey":
        seg = binarise(to_grey(image), vcfg)
    else:
        seg = segment_background(image, vcfg, cal)
    result = VisionResult([], list(seg.notes), Counter(), seg.mask, seg.polarity, seg.level)
    if isinstance(seg, Segmentation) and seg.small_blobs:
        result.rejections["small blob"] += seg.small_blobs
    if seg.blank:
        return result
    h, w = seg.mask.shape
    # Traced within the window outside which the mask is 0 (OpenCV pads the image with 0s,
    # so the window's edge acts as the frame's): the same boundaries, in the same order.
    ys, xs = (seg.box if isinstance(seg, Segmentation) and seg.box is not None
              else (slice(0, h), slice(0, w)))
    traced, hierarchy = cv2.findContours(seg.mask[ys, xs], cv2.RETR_CCOMP,
                                         cv2.CHAIN_APPROX_NONE, offset=(xs.start, ys.start))
    if hierarchy is None:
        return result
    links = hierarchy[0]
    scale = _max_scale(cal, w, h)
    min_obj_px = 0.5 * vcfg.min_object_area_mm2 / scale**2
    min_hole_px = 0.5 * vcfg.min_hole_area_mm2 / scale**2
    rings: list[_Ring] = []
    n_obj = 0
    for i in np.flatnonzero(links[:, 3] < 0):
        area, bound = _area_bound_px(traced[int(i)])
        if bound < min_obj_px:
            result.rejections["small blob"] += 1
            continue
        rings.append(_Ring(n_obj, False, traced[int(i)].reshape(-1, 2), _sign(area)))
        child = links[i, 2]
        while child >= 0:
            area, bound = _area_bound_px(traced[child])
            if bound < min_hole_px:
                result.rejections["small hole"] += 1
            else:
                rings.append(_Ring(n_obj, True, traced[child].reshape(-1, 2), _sign(area)))
            child = links[child, 0]
        n_obj += 1
    if not rings:
        return result
    if isinstance(seg, Segmentation):
        # Each object's edge is half-way between it and the table: its region's level, read
        # at its outer ring, for all its rings.
        region = {r.obj: int(np.bincount(seg.region_at(r.chain)).argmax())
                  for r in rings if not r.hole}
        parts = [seg.refinement(r.chain, region[r.obj]) for r in rings]
        level: float | Array = np.concatenate([p[0] for p in parts])
        per_point = np.concatenate([p[1] for p in parts])
        # One polarity (the usual case) takes the cheaper scalar path.
        inverted: bool | NDArray[np.bool_] = (bool(per_point[0]) if per_point.all()
                                              or not per_point.any() else per_point)
        result.objects = _build_objects(rings, seg.signal, inverted, level, vcfg, cal, w, h,
                                        result.rejections, seg.edge)
    else:
        result.objects = _build_objects(rings, seg.frame, seg.inverted, seg.level, vcfg, cal,
                                        w, h, result.rejections)
    return result


def _area_bound_px(chain: NDArray[Any]) -> tuple[float, float]:
    """The signed area of a traced boundary (its pixel centres' polygon: exact, whole pixels
    and halves) and an upper bound of the area inside it (its pixels count half)."""
    area = float(cv2.contourArea(chain, True))
    return area, abs(area) + 0.5 * float(cv2.arcLength(chain, True)) + 1.0


def _sign(v: float) -> float:
    """np.sign of one number."""
    return 1.0 if v > 0 else -1.0 if v < 0 else 0.0


def _max_scale(cal: Calibration, w: int, h: int) -> float:
    """The largest local mm-per-pixel over the image corners and centre."""
    return _max_scale_of(np.asarray(cal.H, np.float64).tobytes(), w, h)


@lru_cache(maxsize=16)
def _max_scale_of(homography: bytes, w: int, h: int) -> float:
    """:func:`_max_scale` for a calibration's homography (its bytes): once per camera."""
    cal = Calibration(np.frombuffer(homography, np.float64).reshape(3, 3), 1.0)
    base = np.array([[0, 0], [w, 0], [0, h], [w, h], [w / 2, h / 2]], dtype=float)
    p, px, py = cal.px_to_mm(np.concatenate([base, base + (1, 0), base + (0, 1)])).reshape(3, 5, 2)
    jx, jy = px - p, py - p
    return float(np.sqrt(np.abs(jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0])).max())


# Sample offsets along the normal, (S, 1): the search runs over the first axis so that every
# array below is (samples, points), each row contiguous.
_OFFSETS = np.arange(-SEARCH_PX, SEARCH_PX + STEP_PX / 2, STEP_PX)[:, None]


def _sample(flat: NDArray[Any], at: Index, inverted: bool | NDArray[np.bool_],
            dtype: type[np.floating[Any]] = np.float32) -> NDArray[Any]:
    """Values of the raveled frame at flat indices, as float32 (the signal's grey levels);
    ``inverted``: of the inverted frame (255 - v for uint8), for all points or per point
    (the last axis of ``at``). ``dtype`` float64 only for a uint8 frame, whose whole
    numbers either type holds exactly."""
    v = flat.take(at)
    if isinstance(inverted, np.ndarray):
        return np.asarray(np.where(inverted, np.float32(255.0) - v, v), dtype=dtype)
    return np.asarray(np.bitwise_not(v) if inverted else v, dtype=dtype)


def _bilinear(flat: NDArray[Any], w: int, h: int, qx: Array, qy: Array,
              inverted: bool | NDArray[np.bool_] = False) -> Array:
    """Bilinear samples of a raveled (h, w) image at array coordinates (centres at integers).

    A uint8 image is sampled straight to float64: its corner values and their differences
    are whole numbers, the same in float32, so all that follows is float64 as it was, without
    mixed-type passes. ``qx`` and ``qy`` are overwritten (scratch)."""
    np.clip(qx, 0.0, w - 1.0, out=qx)
    np.clip(qy, 0.0, h - 1.0, out=qy)
    x0 = qx.astype(np.intp)
    np.minimum(x0, w - 2, out=x0)
    i = qy.astype(np.intp)
    np.minimum(i, h - 2, out=i)  # y0
    fx, fy = np.subtract(qx, x0, out=qx), np.subtract(qy, i, out=qy)
    i *= w
    i += x0
    dtype = np.float64 if flat.dtype == np.uint8 else np.float32
    v00 = _sample(flat, i, inverted, dtype)
    i += 1
    v01 = _sample(flat, i, inverted, dtype)
    i += w - 1
    v10 = _sample(flat, i, inverted, dtype)
    i += 1
    v11 = _sample(flat, i, inverted, dtype)
    # (v00 + (v01 - v00) * fx) * (1 - fy) + (v10 + (v11 - v10) * fx) * fy, operation by
    # operation as written (float32 differences of a float32 image, then float64), in place.
    v01 -= v00
    top = np.multiply(v01, fx, out=v01 if dtype == np.float64 else None)
    top += v00
    v11 -= v10
    bottom = np.multiply(v11, fx, out=v11 if dtype == np.float64 else None)
    bottom += v10
    bottom *= fy
    top *= np.subtract(1.0, fy, out=fy)
    top += bottom
    return top


def refine_edges(signal: NDArray[np.generic], level: float | Array, chain: Index, nxt: Index,
                 prv: Index, inward: Array, inverted: bool | NDArray[np.bool_] = False
                 ) -> Array:
    """Move traced boundary pixels onto the ``level`` crossing of ``signal`` (material high).

    ``level`` is one value or one per point. ``chain`` holds (column, row) pixel indices,
    ``inward`` a per-point sign (+1 when the
    material is left of the traced direction) used where the grey gradient is unusable.
    ``inverted``: the signal is ``signal`` inverted (dark objects on a uint8 frame), which is
    sampled where needed instead of inverting the whole frame. Returns points in the image
    frame (origin at the top-left pixel *corner*). Vectors are kept as contiguous x and y
    arrays (strided columns and mixed types cost numpy passes several times dearer).
    """
    h, w = signal.shape
    flat = np.asarray(signal).ravel()
    x, y = chain[:, 0], chain[:, 1]
    c = y * w + x
    left = np.where(x > 0, -1, 0)
    right = np.where(x < w - 1, 1, 0)
    up = c + np.where(y > 0, -w, 0)
    down = c + np.where(y < h - 1, w, 0)
    # The 3 x 3 neighbourhood (clamped at the border) for the Sobel gradient, in one look-up.
    ur, r, dr, ul, lf, dl, d_, u_ = _sample(flat, np.stack(
        [up + right, c + right, down + right, up + left, c + left, down + left, down, up]),
        inverted)
    gx = (ur + 2 * r + dr - ul - 2 * lf - dl).astype(float)
    gy = (dl + 2 * d_ + dr - ul - 2 * u_ - ur).astype(float)
    tan = chain.take(nxt, axis=0) - chain.take(prv, axis=0)
    geo_x = inward * -tan[:, 1].astype(float)
    geo_y = inward * tan[:, 0].astype(float)
    norm = np.maximum(np.hypot(geo_x, geo_y), 1e-12)
    geo_x /= norm
    geo_y /= norm
    gn = np.hypot(gx, gy)
    # gx geo_x + gy geo_y: what einsum("ij,ij->i") of the stacked vectors sums, bit for bit.
    use_grad = (gn > 1e-9) & (gx * geo_x + gy * geo_y > 0)
    gn = np.maximum(gn, 1e-12)
    nx = np.where(use_grad, gx / gn, geo_x)
    ny = np.where(use_grad, gy / gn, geo_y)
    xf, yf = x.astype(float), y.astype(float)
    qx = _OFFSETS * nx  # (S, N)
    qx += xf
    qy = _OFFSETS * ny
    qy += yf
    d = _bilinear(flat, w, h, qx, qy, inverted)
    d -= level
    a, b = d[:-1], d[1:]
    rising = (a <= 0) & (b > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = a - b
        np.divide(a, tc, out=tc)
    tc *= STEP_PX
    tc += _OFFSETS[:-1]
    off = tc - EXPECTED_PX
    cost = np.where(rising, np.abs(off, out=off), np.inf)
    best = np.argmin(cost, axis=0) * len(chain) + np.arange(len(chain))
    t = np.where(np.isfinite(cost.take(best)), tc.take(best), 0.0)
    px = t * nx
    px += xf
    px += 0.5
    py = t * ny
    py += yf
    py += 0.5
    return np.stack([px, py], axis=1)


def _build_objects(rings: list[_Ring], frame: NDArray[np.generic],
                   inverted: bool | NDArray[np.bool_],
                   level: float | Array, vcfg: VisionConfig, cal: Calibration, w: int, h: int,
                   rejections: Counter[str], edge: NDArray[np.uint8] | None = None
                   ) -> list[SceneObject]:
    """Refine every ring at once, measure in millimetres, and assemble the objects."""
    chain = np.concatenate([r.chain for r in rings]).astype(np.intp)
    lengths = np.array([len(r.chain) for r in rings], dtype=np.intp)
    starts, nxt, prv = cyclic(lengths)
    if vcfg.subpixel and w >= 2 and h >= 2:
        want = np.array([r.turn * (-1.0 if r.hole else 1.0) for r in rings])
        inward = np.repeat(want, lengths)
        px = refine_edges(frame, level, chain, nxt, prv, inward, inverted)
        # Drop points that refinement made coincide with their predecessor.
        step = px - px.take(prv, axis=0)
        keep = np.hypot(step[:, 0], step[:, 1]) > 1e-3
        keep[starts] = True
        px = px.compress(keep, axis=0)
        lengths = np.add.reduceat(keep.astype(np.intp), starts)
        starts, nxt, prv = cyclic(lengths)
    else:
        px = chain.astype(float) + 0.5
    mm = cal.px_to_mm(px)
    # The mean as mm.mean(axis=0) sums it (in order), faster.
    ref = np.array([np.cumsum(mm[:, 0])[-1], np.cumsum(mm[:, 1])[-1]]) / len(mm)
    sums = ring_sums(mm - ref, nxt, starts)
    want_positive = np.array([not r.hole for r in rings])
    flip = (sums[:, 0] > 0) != want_positive
    sums[flip] *= -1.0

    by_obj: dict[int, list[int]] = {}
    for k, r in enumerate(rings):
        if r.hole and -sums[k, 0] < max(vcfg.min_hole_area_mm2, 1e-9):
            rejections["small hole"] += 1
            continue
        by_obj.setdefault(r.obj, []).append(k)
    found = []
    for ks in by_obj.values():
        total = sums[ks].sum(axis=0)
        if total[0] < max(vcfg.min_object_area_mm2, 1e-9):
            rejections["small blob"] += 1
            continue
        rings_out = []
        for cid, k in enumerate([ks[0], *sorted(ks[1:], key=lambda j: sums[j, 0])]):
            sl = slice(int(starts[k]), int(starts[k] + lengths[k]))
            p, q = px[sl], mm[sl]
            if flip[k]:
                p, q = p[::-1].copy(), q[::-1].copy()
            rings_out.append(Contour(cid, bool(rings[k].hole), p, q))
        chain0 = rings[ks[0]].chain
        bx, by, bw, bh = cv2.boundingRect(chain0)
        border = bx <= 0 or by <= 0 or bx + bw >= w or by + bh >= h
        if edge is not None and not border:  # cut by the workspace's edge
            border = bool(edge[chain0[:, 1], chain0[:, 0]].any())
        found.append((total, tuple(rings_out), border))
    found.sort(key=lambda f: -f[0][0])
    objects = []
    for oid, (total, contours, border) in enumerate(found):
        centroid, semi, axis_deg = _equivalent_ellipse(total)
        centroid_mm = centroid + ref
        cpx = cal.mm_to_px(centroid_mm.reshape(1, 2))[0]
        if border:
            rejections["border"] += 1
        objects.append(SceneObject(
            id=oid, contours=contours,
            centroid_px=(float(cpx[0]), float(cpx[1])),
            centroid_mm=(float(centroid_mm[0]), float(centroid_mm[1])),
            area_mm2=float(total[0]), semi_axes_mm=(float(semi[0]), float(semi[1])),
            axis_deg=axis_deg, touches_border=border))
    return objects


def _equivalent_ellipse(total: Array) -> tuple[Array, Array, float]:
    """Centroid, semi-axes (major, minor) and major-axis angle from the area sums.

    The ellipse with the same area covariance: an a-by-b ellipse has variances a²/4 and b²/4
    along its axes, so each semi-axis is twice the square root of an eigenvalue.
    """
    area = total[0]
    c = total[1:3] / area
    cov = np.array([[total[3] / area - c[0] ** 2, total[5] / area - c[0] * c[1]],
                    [total[5] / area - c[0] * c[1], total[4] / area - c[1] ** 2]])
    evals, evecs = np.linalg.eigh(cov)
    major = evecs[:, 1]
    axis_deg = (math.degrees(math.atan2(major[1], major[0])) + 90.0) % 180.0 - 90.0
    return c, 2.0 * np.sqrt(np.maximum(evals[::-1], 0.0)), float(axis_deg)

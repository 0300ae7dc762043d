"""Plane geometry for every layer, and the shared pieces of the pair and triplet stages.

The one home of the 2-D primitives (``dot2``, ``cross2``, point-to-segment and
segment-to-segment distances): the planner's stages, the fake world and the benchmark all
use these. Then regions as arrays and the robust closure check of the pair and triplet stages.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import Region, SceneObject
from graspd.planner import forceclosure, kernels
from graspd.planner.quality import mean_semi_axis_mm

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


def dot2(u: Array, v: Array) -> Array:
    """Row-wise dot products of (N, 2) arrays."""
    return np.asarray(u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1])


def cross2(a: Array, b: Array) -> Array:
    """z of the cross product of 2-vectors along the last axis."""
    return np.asarray(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])


def point_segment_distance(p: Array, a: Array, b: Array) -> Array:
    """Distance from points to segments [a, b]; all (..., 2), broadcast."""
    return _point_segment(p[..., 0], p[..., 1], a[..., 0], a[..., 1], b[..., 0], b[..., 1])


def _point_segment(px: Array, py: Array, ax: Array, ay: Array, bx: Array, by: Array
                   ) -> Array:
    abx, aby = bx - ax, by - ay
    den = abx * abx + aby * aby
    t = np.clip(((px - ax) * abx + (py - ay) * aby) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.asarray(np.hypot(px - (ax + t * abx), py - (ay + t * aby)))


def segment_distance(p0: Array, p1: Array, q0: Array, q1: Array) -> Array:
    """Distance between segments [p0, p1] and [q0, q1] (0 when they cross); broadcast."""
    return segment_distance_xy(p0[..., 0], p0[..., 1], p1[..., 0], p1[..., 1],
                               q0[..., 0], q0[..., 1], q1[..., 0], q1[..., 1])


def segment_distance_xy(p0x: Array, p0y: Array, p1x: Array, p1y: Array, q0x: Array,
                        q0y: Array, q1x: Array, q1y: Array) -> Array:
    """``segment_distance`` on coordinate arrays (no stacking in the hot loops)."""
    d = np.minimum(
        np.minimum(_point_segment(p0x, p0y, q0x, q0y, q1x, q1y),
                   _point_segment(p1x, p1y, q0x, q0y, q1x, q1y)),
        np.minimum(_point_segment(q0x, q0y, p0x, p0y, p1x, p1y),
                   _point_segment(q1x, q1y, p0x, p0y, p1x, p1y)))
    px, py, qx, qy = p1x - p0x, p1y - p0y, q1x - q0x, q1y - q0y
    o1 = px * (q0y - p0y) - py * (q0x - p0x)
    o2 = px * (q1y - p0y) - py * (q1x - p0x)
    o3 = qx * (p0y - q0y) - qy * (p0x - q0x)
    o4 = qx * (p1y - q0y) - qy * (p1x - q0x)
    return np.asarray(np.where((o1 * o2 < 0) & (o3 * o4 < 0), 0.0, d))


@lru_cache(maxsize=64)
def pair_indices(n: int) -> tuple[IntArray, IntArray]:
    """All index pairs i < j of n items, as two arrays."""
    i, j = np.triu_indices(n, 1)
    return i.astype(np.intp), j.astype(np.intp)


_FLIP = np.array([1.0, -1.0])


@dataclass(frozen=True)
class RegionArrays:
    """R regions as stacked arrays, for vectorised tests over all their combinations."""

    start: Array  # (R, 2)
    end: Array  # (R, 2)
    direction: Array  # (R, 2) unit, start -> end
    normal: Array  # (R, 2) inward unit normal
    length: Array  # (R,)
    normal_error_deg: Array  # (R, ERROR_BINS), see Region.normal_error_deg
    offset_mm: Array | None = None  # (R, ERROR_BINS), see Region.offset_mm (None: all 0)

    def error_bin(self, regions: IntArray, u_mm: Array) -> IntArray:
        """The error bin of arc length u along each region (0 when there are no bins)."""
        bins = self.normal_error_deg.shape[1]
        if bins == 0:
            return np.zeros(np.shape(u_mm), dtype=np.intp)
        at = (u_mm / np.maximum(self.length[regions], 1e-12) * bins).astype(np.intp)
        return np.minimum(np.maximum(at, 0, out=at), bins - 1, out=at)

    @cached_property
    def _near(self) -> tuple[Array, Array]:
        """``error_table`` and ``offset_table`` (the kernels make both in one call)."""
        e, off = self.normal_error_deg, self.offset_mm
        if kernels.on():
            from graspd.planner.hull_kernel import near_tables

            return near_tables(np.ascontiguousarray(e, dtype=float), _NO_BINS if off is None
                               else np.ascontiguousarray(off, dtype=float))
        error = _neighbour_max(e) if e.shape[1] else np.zeros((len(self.length), 1))
        if off is None or off.shape[1] == 0 or off.shape[1] != e.shape[1]:
            return error, np.zeros(error.shape)
        return error, _neighbour_max(off)

    @property
    def error_table(self) -> Array:
        """Per region and bin, the largest normal error in the bin and its two neighbours,
        (R, bins), as ``normal_error_at`` reads it; one bin of 0 when there are none."""
        return self._near[0]

    @property
    def offset_table(self) -> Array:
        """Per region and bin, the largest line offset in the bin and its neighbours,
        (R, bins) as ``error_table``; 0 where the regions have none."""
        return self._near[1]

    def offset_near(self, regions: IntArray) -> Array:
        """Per region (...,) and bin, the largest line offset in the bin and its neighbours,
        (..., bins) as ``error_near``; 0 where the regions have none."""
        return np.asarray(self.offset_table[regions])

    def error_near(self, regions: IntArray) -> Array:
        """Per region (...,) the bound of each bin, as ``normal_error_at`` reads it, (..., bins);
        one bin of 0 when the regions have none."""
        return np.asarray(self.error_table[regions])

    def cones(self, beta_deg: float, tolerance_deg: float) -> tuple[Array, Array, Array]:
        """Per region and bin (``error_table``), the robust test's narrowed cone half-angle
        (degrees, as ``verified_epsilon`` narrows it), its cosine and its tangent (numpy's),
        (R, bins) each; computed once per object and configuration, for the kernels, which
        look up a contact's bin where the numpy code computes the cone of every contact
        (the same numbers: numpy's cos and tan give the same bits wherever an argument
        stands in its array)."""
        key = ("cones", beta_deg, tolerance_deg)
        got = self.memo.get(key)
        if got is None:
            if kernels.on():
                from graspd.planner.hull_kernel import narrowed

                robust = narrowed(self.error_table, beta_deg, tolerance_deg)
            else:
                robust = np.minimum(np.maximum(beta_deg - self.error_table - tolerance_deg,
                                               0.0), 89.0)
            rad = np.radians(robust)
            got = self.memo[key] = (robust, np.cos(rad), np.tan(rad))
        return got  # type: ignore[return-value]

    @cached_property
    def contiguous(self) -> tuple[Array, Array, Array, Array, Array]:
        """start, end, direction, normal, length as contiguous float arrays (the kernels')."""
        return tuple(np.ascontiguousarray(a, dtype=float)  # type: ignore[return-value]
                     for a in (self.start, self.end, self.direction, self.normal, self.length))

    @cached_property
    def memo(self) -> dict[tuple[object, ...], object]:
        """Per-object quantities the stages compute once (keyed by what they depend on)."""
        return {}

    def normal_error_at(self, regions: IntArray, u_mm: Array) -> Array:
        """Bound (degrees) on the true normal's deviation at arc length u along each region.

        The largest deviation in u's bin and in its two neighbours, so a contact a little off
        its bin (the projection of a contour point on the segment) is still covered.
        """
        bins = self.normal_error_deg.shape[1]
        if bins == 0:
            return np.zeros(np.shape(u_mm))
        at = self.error_bin(regions, u_mm)
        return np.asarray(self.error_table.take(np.asarray(regions) * bins + at))


def _neighbour_max(x: Array) -> Array:
    """Per row and bin of x (R, bins), the largest of the bin and its two neighbours."""
    near = x.copy()
    np.maximum(near[:, 1:], x[:, :-1], out=near[:, 1:])
    np.maximum(near[:, :-1], x[:, 1:], out=near[:, :-1])
    return near


_NO_BINS = np.zeros((0, 0))


def region_arrays(regions: Sequence[Region]) -> RegionArrays:
    """Stack the regions' segments, normals and error bins (missing bins count as 0)."""
    start = np.array([r.start_mm for r in regions], dtype=float).reshape(-1, 2)
    end = np.array([r.end_mm for r in regions], dtype=float).reshape(-1, 2)
    normal = np.array([r.normal for r in regions], dtype=float).reshape(-1, 2)
    direction = normal[:, ::-1] * _FLIP  # n = (-d_y, d_x)
    length = np.array([r.length_mm for r in regions], dtype=float)
    return RegionArrays(start, end, direction, normal, length,
                        _bins([r.normal_error_deg for r in regions]),
                        _bins([r.offset_mm for r in regions]))


def _bins(rows: Sequence[tuple[float, ...]]) -> Array:
    """Per-region bins as one array (R, bins); missing bins count as 0."""
    sizes = {len(r) for r in rows}
    bins = max(sizes, default=0)
    if len(sizes) == 1:
        return np.array(rows, dtype=float).reshape(len(rows), bins)
    out = np.zeros((len(rows), bins))
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


def closure_scale(obj: SceneObject) -> tuple[Array, float]:
    """Torque reference and length scale for ε: the centroid and the mean semi-axis."""
    scale = mean_semi_axis_mm(obj)
    return np.asarray(obj.centroid_mm, dtype=float), scale if scale > 0 else 1.0


def closure_floats(obj: SceneObject) -> tuple[float, float, float]:
    """``closure_scale`` as three floats (centroid x, y, scale), for the kernels."""
    center, scale = closure_scale(obj)
    return float(center[0]), float(center[1]), float(scale)


def kernel_focus(focus: Array | None) -> tuple[Array, bool]:
    """A kernel's ``focus`` argument and whether there is one: the foci (B, 2) as a
    contiguous float array, or an empty one."""
    if focus is None:
        return _NO_FOCUS, False
    return np.ascontiguousarray(focus, dtype=float), True


def verified_epsilon(contacts: Array, normals: Array, error_deg: Array, obj: SceneObject,
                     cfg: PlannerConfig, focus: Array | None = None) -> Array:
    """Nominal ε (μ = tan β) of each grasp that passes the robust test; 0 for the others.

    A grasp is reported when the result exceeds ``forceclosure.MIN_EPSILON``.

    contacts, normals, error_deg: (B, n, 2), (B, n, 2), (B, n). The robust test narrows each
    contact's friction cone by the bound on its normal's error (``normal_error_at``) plus
    ``normal_tolerance_deg``: a grasp in force closure with those cones is in force closure for
    every true normal within that angle of the region normal (the true cone contains the
    narrowed one, and force closure only grows with the cones). For two contacts the robust
    test is Nguyen's condition, which is exact; for three, a grasp whose ``focus`` (B, 2) is
    certified by ``focus_closure`` skips the exact test with the narrowed cones, the others
    take it. The nominal ε always comes from the exact wrench-space test.
    """
    if len(contacts) == 0:
        return np.zeros(0)
    center, scale = closure_scale(obj)
    robust_deg = np.minimum(np.maximum(
        cfg.beta_deg - error_deg - cfg.normal_tolerance_deg, 0.0), 89.0)
    mu = math.tan(math.radians(cfg.beta_deg))
    if kernels.on():  # one compiled call: both tests, both epsilons (numpy's cos and tan)
        from graspd.planner.hull_kernel import verified

        rad = np.radians(robust_deg)
        return np.asarray(verified(
            np.ascontiguousarray(contacts, dtype=float), np.ascontiguousarray(normals,
                                                                                dtype=float),
            robust_deg, np.cos(rad), np.tan(rad), mu, float(center[0]), float(center[1]),
            float(scale), *kernel_focus(focus)))
    if contacts.shape[1] == 2:
        robust = pair_closure(contacts, normals, robust_deg)
        out = np.zeros(len(contacts))
        out[robust] = forceclosure.epsilon(contacts.compress(robust, axis=0),
                                           normals.compress(robust, axis=0), mu, center, scale)
        return out
    robust = (focus_closure(contacts, normals, focus, robust_deg) if focus is not None
              else np.zeros(len(contacts), dtype=bool))
    # A contact whose normal may stray by beta - normal_tolerance_deg or more keeps no cone
    # inside the true one (not even the force along the region normal): no certificate.
    unsure = (~robust & np.all(robust_deg > 0, axis=1)).nonzero()[0]
    # The wrenches of both questions at once: the uncertified grasps with the narrowed cones,
    # then every grasp with the nominal ones; the hull test takes each set it needs.
    wrenches = forceclosure.wrench_columns(
        np.concatenate([contacts.take(unsure, axis=0), contacts]),
        np.concatenate([normals.take(unsure, axis=0), normals]),
        np.concatenate([np.tan(np.radians(robust_deg.take(unsure, axis=0))),
                        np.full(robust_deg.shape, mu)]), center, scale)
    if len(unsure):
        robust[unsure] = forceclosure.hull_epsilon_columns(
            wrenches[:, :, :len(unsure)]) > forceclosure.MIN_EPSILON
    keep = robust.nonzero()[0]
    out = np.zeros(len(contacts))
    out[keep] = forceclosure.hull_epsilon_columns(wrenches.take(keep + len(unsure), axis=2))
    return out


def verified_epsilon_at(g: RegionArrays, idx: IntArray, u: Array, obj: SceneObject,
                        cfg: PlannerConfig, contacts: Array | None = None,
                        focus: Array | None = None) -> tuple[Array, Array]:
    """``verified_epsilon`` of grasps on regions ``idx`` (B, n), rows of ``g``, with contacts
    at arc lengths ``u`` (B, n): the contacts (B, n, 2) - ``contacts``, else each region's
    start + u direction - and their epsilons (B,).

    With the kernels on, one compiled call that looks each contact's cone up in the object's
    ``RegionArrays.cones``.
    """
    if not kernels.on():
        if contacts is None:
            contacts = g.start[idx] + u[..., None] * g.direction[idx]
        return contacts, verified_epsilon(contacts, g.normal[idx], g.normal_error_at(idx, u),
                                          obj, cfg, focus=focus)
    from graspd.planner.hull_kernel import verified_at

    robust, cos, tan = g.cones(cfg.beta_deg, cfg.normal_tolerance_deg)
    cx, cy, scale = closure_floats(obj)
    start, _, direction, normal, length = g.contiguous
    made, eps = verified_at(
        start, direction, normal, length, g.normal_error_deg.shape[1], robust, cos, tan,
        np.ascontiguousarray(idx, dtype=np.int64), np.ascontiguousarray(u, dtype=float),
        _NO_CONTACTS if contacts is None else np.ascontiguousarray(contacts, dtype=float),
        contacts is None, math.tan(math.radians(cfg.beta_deg)), cx, cy, scale,
        *kernel_focus(focus))
    return np.asarray(made), np.asarray(eps)


_NO_CONTACTS = np.zeros((0, 0, 2))
_NO_FOCUS = np.zeros((0, 2))


def _within(direction: Array, normal: Array, half_angle_deg: Array) -> BoolArray:
    """Whether each direction lies strictly inside the cone of that half-angle about normal."""
    dx, dy = direction[..., 0], direction[..., 1]
    length = np.sqrt(dx * dx + dy * dy)
    cos = (dx * normal[..., 0] + dy * normal[..., 1]) / np.where(length > 0, length, 1.0)
    return np.asarray((length > 0) & (half_angle_deg > 0)
                      & (cos > np.cos(np.radians(half_angle_deg))))


def pair_closure(contacts: Array, normals: Array, half_angle_deg: Array) -> BoolArray:
    """Nguyen's exact test for two frictional contacts: the grasp line strictly inside both
    cones (B, 2) of the given half-angles, pointing into the object at both (squeeze) or out
    of the gap at both (expansion)."""
    line = contacts[:, 1] - contacts[:, 0]
    length = np.sqrt(dot2(line, line))
    safe = np.where(length > 0, length, 1.0)
    cos0 = dot2(line, normals[:, 0]) / safe
    cos1 = -dot2(line, normals[:, 1]) / safe
    lim = np.cos(np.radians(half_angle_deg))
    ok = (length > 0) & (half_angle_deg[:, 0] > 0) & (half_angle_deg[:, 1] > 0)
    squeeze = (cos0 > lim[:, 0]) & (cos1 > lim[:, 1])
    expand = (-cos0 > lim[:, 0]) & (-cos1 > lim[:, 1])
    return np.asarray(ok & (squeeze | expand))


_NEXT = np.array([1, 2, 0], dtype=np.intp)


def focus_closure(contacts: Array, normals: Array, focus: Array,
                  half_angle_deg: Array) -> BoolArray:
    """A sufficient test for three contacts (Ponce and Faverjon, Park and Starr): the forces
    from each contact toward ``focus`` lie strictly inside the cones (B, 3) and positively span
    the plane (the focus strictly inside the contacts' triangle). They are then concurrent,
    balance with positive weights, and with distinct contacts their cone edges span the
    wrench space, so the origin is interior to the primitive wrenches' hull."""
    toward = focus[:, None, :] - contacts  # (B, 3, 2)
    w = _within(toward, normals, half_angle_deg)
    e = contacts.take(_NEXT, axis=1) - contacts
    s = e[..., 0] * toward[..., 1] - e[..., 1] * toward[..., 0]  # (B, 3)
    s0, s1, s2 = s[:, 0], s[:, 1], s[:, 2]
    strictly = (((s0 > 0) & (s1 > 0) & (s2 > 0)) | ((s0 < 0) & (s1 < 0) & (s2 < 0)))
    return np.asarray(w[:, 0] & w[:, 1] & w[:, 2] & strictly)

"""Contact refinement: each grasp's contacts moved within their regions to the largest epsilon
that stays robustly force closure (``planner.contacts = "refined"``).

The paper puts the contacts at the centres of the feasible regions (pairs) or at the
projections of the grasp focus (triplets): robust, but on long or concave shapes far from the
best grasp the same regions allow. Here each contact slides along its region (arc length u in
[margin, length - margin], ``refine_margin_mm`` inside the region's ends, and only where the
contour lies within ``MAX_OFFSET_MM`` of the region's line, ``Region.offset_mm``, so the point
is on the surface: a region bent over a shallow vertex or ending in a thin spike's rounded tip
strays from its line by a millimetre or more). The objective is the
nominal Ferrari-Canny epsilon (mu = tan beta), constrained to the grasps that pass the robust
test of ``geometry.verified_epsilon``: force closure with every friction cone narrowed by the
bound on its region's normal error at the contact plus ``normal_tolerance_deg``, i.e. force
closure for every true normal within those bounds. So a refined grasp is exactly as certain as
a focus one, only of larger epsilon. Why this objective (and not the robust epsilon itself,
or the worst epsilon under palm error): docs/contacts.md.

With the normals fixed per region and the narrowing per error bin, sliding a contact by u
changes only the torques of its two cone edges, linearly in u, so every candidate's wrenches
are a look-up and a multiply-add away from per-grasp tables; the hull test
(``forceclosure.hull_epsilon_columns``) takes the narrowed and the nominal cones in one call.
The search, batched over all grasps of an object (each round is one call of the checker,
whose fixed cost dominates small batches, so rounds are few): a coarse grid over the box of
arc lengths, then for two parameters zooms (a 5 x 5 grid over the best point's half-cells,
a quarter of the spacing each time) and for three a pattern search (u +- h along each axis,
moving to the best, halving h when none is better), down to ``STEP_TOL_MM``. Triplets cost
~6x a pair per point, so only the ``MAX_TRIPLETS`` of largest focus epsilon per object are
refined.

The chosen contacts are then scored exactly as focus contacts are (``verified_epsilon``), and
a grasp keeps its focus contacts unless that epsilon beats theirs: refinement never lowers it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.plan import SceneObject
from graspd.planner import kernels
from graspd.planner.forceclosure import MIN_EPSILON, hull_epsilon_columns
from graspd.planner.geometry import (
    RegionArrays,
    closure_floats,
    closure_scale,
    kernel_focus,
    verified_epsilon_at,
)

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

GRID = {2: 7, 3: 3}  # coarse grid points per axis, by the number of parameters searched
ZOOM = 5  # two parameters (pairs, face tripods): zoom grid points per axis
STEP_TOL_MM = 0.5  # the searches stop when their steps are this small
MAX_ROUNDS = 12  # and after this many rounds in any case
MAX_TRIPLETS = 4  # triplets refined per object, those of largest focus epsilon first
MAX_OFFSET_MM = 0.5  # refined contacts only where the contour is this close to the line


@lru_cache(maxsize=4)
def _grid(n: int, points: int) -> Array:
    """The coarse grid's fractions of each contact's range, (points^n, n)."""
    f = np.linspace(0.0, 1.0, points)
    return np.array(list(itertools.product(f, repeat=n)))


@lru_cache(maxsize=4)
def _moves(n: int) -> Array:
    """Pattern-search moves: +-1 along each of n axes, (2n, n)."""
    return np.vstack([np.eye(n), -np.eye(n)])


class _Tables:
    """Per grasp, contact, error bin and cone edge: the edge's force and its torque
    tau0 + u * tau1 (over the closure scale) at arc length u, for the nominal cone (one bin)
    and for the cone narrowed by that bin's normal-error bound. (The compiled search makes
    the edges itself from ``mu_robust`` and ``mu_nominal``: only the numpy path builds them.)"""

    def __init__(self, idx: IntArray, g: RegionArrays, obj: SceneObject,
                 cfg: PlannerConfig) -> None:
        self.idx, self.g, self.n, self.obj, self.cfg = idx, g, idx.shape[1], obj, cfg

    @cached_property
    def robust_deg(self) -> Array:
        """(B, n, bins): the cones as ``verified_epsilon`` narrows them."""
        cfg = self.cfg
        return np.clip(cfg.beta_deg - self.g.error_near(self.idx) - cfg.normal_tolerance_deg,
                       0.0, 89.0)

    @cached_property
    def cone(self) -> BoolArray:
        """(B, n, bins): where a contact may go. Where the contour strays from the region's
        line, a point on the line is not on the surface (a region bent over a shallow
        vertex, a thin spike's rounded tip): no contact goes there."""
        return (self.robust_deg > 0) & (self.g.offset_near(self.idx) <= MAX_OFFSET_MM)

    @cached_property
    def cone_flat(self) -> BoolArray:
        return self.cone.reshape(-1)

    @property
    def bins(self) -> int:
        return int(self.g.error_table.shape[1])

    @cached_property
    def nominal_deg(self) -> Array:
        return np.full(self.idx.shape + (1,), self.cfg.beta_deg)

    @cached_property
    def robust(self) -> Array:
        return self._edges(self.robust_deg, self.obj).reshape(-1, 4, 2)  # (B n bins, 4, 2)

    @cached_property
    def nominal(self) -> Array:
        return self._edges(self.nominal_deg, self.obj).reshape(-1, 4, 2)  # (B n, 4, 2)

    @staticmethod
    def mu(half_angle_deg: Array) -> Array:
        """The friction coefficient of each cone half-angle (as ``_edges`` computes it)."""
        return np.asarray(np.tan(np.radians(half_angle_deg)))

    def _edges(self, half_angle_deg: Array, obj: SceneObject) -> Array:
        """(B, n, bins, 4, 2): fx, fy, tau0, tau1 of each cone edge (+, -) per bin."""
        g, idx = self.g, self.idx
        start, d, nrm = (x[:, :, None, :] for x in (g.start[idx], g.direction[idx],
                                                     g.normal[idx]))  # (B, n, 1, 2)
        mu = self.mu(half_angle_deg)[..., None]
        unit = 1.0 / np.sqrt(1.0 + mu * mu)
        t = np.stack([-nrm[..., 1], nrm[..., 0]], axis=-1)
        center, scale = closure_scale(obj)
        rel = start - center
        out = []
        for sign in (1.0, -1.0):
            f = (nrm + sign * mu * t) * unit  # (B, n, bins, 2)
            out.append(np.stack([f[..., 0], f[..., 1],
                                 (rel[..., 0] * f[..., 1] - rel[..., 1] * f[..., 0]) / scale,
                                 (d[..., 0] * f[..., 1] - d[..., 1] * f[..., 0]) / scale],
                                axis=-1))
        return np.stack(out, axis=-1)

    def epsilon(self, rows: IntArray, u: Array) -> Array:
        """Nominal epsilon of grasps ``rows`` with contacts at arc lengths u (N, n) where they
        pass the robust test (the narrowed cones in force closure), 0 elsewhere."""
        n, N = self.n, len(rows)
        at = rows[:, None] * n + np.arange(n)[None, :]  # (N, n) grasp-contact rows
        b = self.g.error_bin(self.idx[rows], u)
        flat = at * self.bins + b
        w = np.empty((3, 2 * n, 2 * N))  # the narrowed cones, then the nominal ones
        for part, table in ((slice(0, N), self.robust[flat]), (slice(N, 2 * N),
                                                                self.nominal[at])):
            # table (N, n, 4, 2) -> points (edge, contact) in the hull test's layout
            w[0:2, :, part] = table[:, :, 0:2, :].transpose(2, 3, 1, 0).reshape(2, 2 * n, N)
            tau = table[:, :, 2, :] + u[..., None] * table[:, :, 3, :]  # (N, n, 2)
            w[2, :, part] = tau.transpose(2, 1, 0).reshape(2 * n, N)
        eps = hull_epsilon_columns(w)
        ok = np.all(self.cone_flat[flat], axis=1) & (eps[:N] > MIN_EPSILON)
        return np.where(ok, eps[N:], 0.0)


@dataclass(frozen=True)
class FacePlacement:
    """The Barrett Hand's face tripods (``BarrettHand._face_tripods``) as a search space:
    x = (the thumb's arc length u_t, the fingers' separation s) -> arc lengths of F1 and F2
    (symmetric about the thumb's foot on the face line) and of the thumb, nan where a
    fingertip leaves the face or the spread would need the palm beyond the thumb contact.
    Per grasp: the foot's position along the face, foot0 + foot1 u_t, the face's length, and
    the thumb's distance from the face line, p0 + p1 u_t."""

    foot0: Array
    foot1: Array
    face_mm: Array
    p0: Array
    p1: Array
    radius_mm: float  # fingertip radius
    wrist_mm: float  # wrist width w: s > w
    reach: float  # s <= w + 2 p reach

    def __call__(self, rows: IntArray, x: Array) -> Array:
        ut, sep = x[:, 0], x[:, 1]
        f = self.foot0[rows] + self.foot1[rows] * ut
        u = np.stack([f - sep / 2, f + sep / 2, ut], axis=1)
        r, w = self.radius_mm, self.wrist_mm
        fits = ((u[:, 0] >= r) & (u[:, 1] <= self.face_mm[rows] - r)
                & (sep <= w + 2 * (self.p0[rows] + self.p1[rows] * ut) * self.reach))
        return np.where(fits[:, None], u, np.nan)

    def table(self) -> Array:
        """(8, B) for the kernel: the five per-grasp rows, then radius, wrist, reach."""
        B = self.foot0.size
        out = np.zeros((8, max(B, 1)))
        out[:5, :B] = np.stack([self.foot0, self.foot1, self.face_mm, self.p0, self.p1])
        out[5:, 0] = self.radius_mm, self.wrist_mm, self.reach
        return out


def search_contacts(idx: IntArray, lo: Array, hi: Array, g: RegionArrays, obj: SceneObject,
                    cfg: PlannerConfig, to_u: FacePlacement | None = None
                    ) -> tuple[Array, Array]:
    """The point x in the boxes [lo, hi] (B, k) of largest epsilon that passes the robust test,
    for grasps on regions ``idx`` (B, n), rows of ``g``, and that epsilon (B,) (0: none).

    x are the contacts' arc lengths (k = n), unless ``to_u(rows, x)`` maps them to arc
    lengths (N, n) (a hand's own parametrisation; nan where x places no grasp, which scores
    0 without a hull test).
    """
    B = idx.shape[0]
    tab = _Tables(idx, g, obj, cfg)
    if kernels.on():
        return _compiled_search(tab, lo, hi, to_u)
    every = np.arange(B)
    span = hi - lo
    k_dims = lo.shape[1]

    def score(rows: IntArray, x: Array) -> Array:
        if to_u is None:
            return tab.epsilon(rows, x)
        u = to_u(rows, x)
        ok = np.all(np.isfinite(u), axis=1).nonzero()[0]
        out = np.zeros(len(rows))
        if ok.size:
            out[ok] = tab.epsilon(rows[ok], u[ok])
        return out

    frac = _grid(k_dims, GRID[k_dims])
    rows = np.repeat(every, len(frac))
    x_grid = lo[rows] + np.tile(frac, (B, 1)) * span[rows]
    e_grid = score(rows, x_grid).reshape(B, len(frac))
    best = np.argmax(e_grid, axis=1)
    x = x_grid.reshape(B, len(frac), k_dims)[every, best]
    e = e_grid[every, best]
    # Grasps the grid found no robust point for keep e = 0 (their focus contacts, or none).
    spacing = span / (GRID[k_dims] - 1)
    if k_dims == 2:  # zooms: a ZOOM x ZOOM grid over the best point's half-cells, each time
        return _descend(score, x, e, lo, hi, spacing / 2, (_grid(2, ZOOM) - 0.5) * 2.0,
                        ZOOM - 1, always=True)
    # a pattern search: a step along one axis, the step halved when no move is better
    return _descend(score, x, e, lo, hi, spacing / 2, _moves(k_dims), 2, always=False)


def _compiled_search(tab: _Tables, lo: Array, hi: Array, to_u: FacePlacement | None
                     ) -> tuple[Array, Array]:
    """``search_contacts`` by ``refine_kernel.search``, on the same tables and grids: the
    kernel looks each contact's cone up in the object's tables (``_region_tables``)."""
    from graspd.planner import refine_kernel

    k_dims = lo.shape[1]
    g, cfg = tab.g, tab.cfg
    face = _NO_FACE if to_u is None else to_u.table()
    if k_dims == 2:
        offsets, shrink, always = _zoom_offsets(), ZOOM - 1, True
    else:
        offsets, shrink, always = _moves(k_dims), 2, False
    start, _, direction, normal, length, mu_robust, cone, mu_nominal = _region_tables(g, cfg)
    center, scale = closure_scale(tab.obj)
    x, e = refine_kernel.search(
        start, direction, normal, np.ascontiguousarray(tab.idx, dtype=np.int64), mu_robust,
        mu_nominal, center, float(scale), cone, length, g.normal_error_deg.shape[1], face,
        np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float),
        _grid(k_dims, GRID[k_dims]), offsets, float(GRID[k_dims] - 1), float(shrink), always,
        STEP_TOL_MM, MAX_ROUNDS)
    return np.asarray(x), np.asarray(e)


_NO_FACE = np.zeros((8, 0))


@lru_cache(maxsize=1)
def _zoom_offsets() -> Array:
    """The zoom grid's offsets in half-cells, (ZOOM^2, 2)."""
    return (_grid(2, ZOOM) - 0.5) * 2.0


@lru_cache(maxsize=8)
def _nominal_mu(beta_deg: float) -> float:
    """``_Tables.mu`` of the nominal cone (numpy's tan, as the numpy search computes it)."""
    return float(_Tables.mu(np.full(1, beta_deg))[0])


def _region_tables(g: RegionArrays, cfg: PlannerConfig
                   ) -> tuple[Array, Array, Array, Array, Array, Array, BoolArray, float]:
    """What the compiled search reads per region, once per object: the segments as
    contiguous arrays, the narrowed cones' friction (R, bins) and where a contact may go
    (R, bins), as ``_Tables`` computes them per contact, and the nominal friction."""
    key = ("refine", cfg.beta_deg, cfg.normal_tolerance_deg)
    got = g.memo.get(key)
    if got is None:
        robust, _, mu_robust = g.cones(cfg.beta_deg, cfg.normal_tolerance_deg)
        cone = (robust > 0) & (g.offset_table <= MAX_OFFSET_MM)
        mu_nominal = _nominal_mu(cfg.beta_deg)
        got = g.memo[key] = (*g.contiguous, mu_robust, cone, mu_nominal)
    return got  # type: ignore[return-value]


def _descend(score: Callable[[IntArray, Array], Array], x: Array, e: Array, lo: Array,
             hi: Array, step: Array, offsets: Array, shrink: float, always: bool
             ) -> tuple[Array, Array]:
    """Rounds of candidates x + offsets * step around each grasp's best point (x, e updated
    in place), the step divided by ``shrink`` every round (``always``) or where no candidate
    was better, until it is below STEP_TOL_MM (at most MAX_ROUNDS rounds); grasps with no
    robust point yet (e = 0) are not searched."""
    live = np.nonzero((e > 0) & (step.max(axis=1) > STEP_TOL_MM))[0]
    for _ in range(MAX_ROUNDS):
        if live.size == 0:
            break
        rows = np.repeat(live, len(offsets))
        cand = np.clip(x[rows] + np.tile(offsets, (live.size, 1)) * step[rows], lo[rows],
                       hi[rows])
        ec = score(rows, cand).reshape(live.size, len(offsets))
        k = np.argmax(ec, axis=1)
        here = np.arange(live.size)
        better = ec[here, k] > e[live]
        moved = live[better]
        x[moved] = cand.reshape(live.size, len(offsets), x.shape[1])[better, k[better]]
        e[moved] = ec[here, k][better]
        step[live if always else live[~better]] /= shrink
        live = live[step[live].max(axis=1) > STEP_TOL_MM]
    return x, e


def refine(contacts: Array, eps: Array, idx: IntArray, rows: IntArray, g: RegionArrays,
           obj: SceneObject, cfg: PlannerConfig, focus: Array | None = None
           ) -> tuple[Array, Array]:
    """The contacts (B, n, 2) and nominal epsilons (B,) of grasps on regions ``idx`` (B, n)
    (rows of ``g``) with grasps ``rows`` refined: copies of ``contacts``, ``eps`` (their focus
    contacts' epsilons) where a refined grasp whose epsilon beats its focus contacts' has
    its contacts and epsilon. ``focus`` (B, 2), for triplets: lets ``verified_epsilon``
    certify the result cheaply.
    """
    out_c, out_e = np.array(contacts, dtype=float, copy=True), np.array(eps, dtype=float)
    if len(rows) == 0:
        return out_c, out_e
    sub = idx[rows]
    length = g.length[sub]
    lo = np.minimum(cfg.refine_margin_mm, length / 2)
    u, e = search_contacts(sub, lo, length - lo, g, obj, cfg)
    if kernels.on():  # the scoring and the choice in one compiled call
        from graspd.planner.refine_kernel import adopt

        robust, cos, tan = g.cones(cfg.beta_deg, cfg.normal_tolerance_deg)
        cx, cy, scale = closure_floats(obj)
        start, _, direction, normal, lengths = g.contiguous
        adopt(start, direction, normal, lengths, g.normal_error_deg.shape[1], robust, cos, tan,
              np.ascontiguousarray(idx, dtype=np.int64),
              np.ascontiguousarray(rows, dtype=np.int64), u, e,
              math.tan(math.radians(cfg.beta_deg)), cx, cy, scale, *kernel_focus(focus),
              out_c, out_e)
        return out_c, out_e
    tried = np.nonzero(e > 0)[0]
    at = rows[tried]
    c, nominal = verified_epsilon_at(g, sub[tried], u[tried], obj, cfg,
                                     focus=None if focus is None else focus[at])
    won = nominal > out_e[at]
    out_c[at[won]], out_e[at[won]] = c[won], nominal[won]
    return out_c, out_e


def best_rows(eps: Array, rows: IntArray, limit: int) -> IntArray:
    """The ``limit`` of ``rows`` of largest ``eps`` (the first of equals first), in that
    order: the grasps ``refine`` takes when only some may be refined."""
    return rows.take(np.argsort(-eps.take(rows), kind="stable")[:limit])

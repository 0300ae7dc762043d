"""Brute-force grasp synthesis: every pair and every triplet of contour samples, exactly scored.

The yardstick for the region method (paper sections 3-4): it answers "does the region
abstraction lose good grasps, and what does it save?". Points are sampled along every contour
of an object every ``spacing_mm`` (no more than ``min_region_mm``, so every grasp region holds
at least one sample); each gets the inward normal of the least-squares line through the
contour within ``k_mm`` on either side (the contour resampled and bent exactly as the curvature
stage does). All C(n, 2) pairs and all C(n, 3) triplets are scored with the exact wrench-space
checker of :mod:`graspd.planner.forceclosure` (same mu = tan beta, torque centre = object
centroid, scale = mean semi-axis, as the planner), in bounded chunks.

Samples whose k-angular bending is not below ``alpha_deg`` are dropped (``flat_only``, the
default): at a corner a point contact has no defined normal, and the fitted one (the average of
the two faces) would credit the baseline with grasps no finger can make (on a square, a
diagonal corner-to-corner pair would beat the true antipodal face pair). This is the paper's
local stability condition applied point by point; the combinatorics stay brute force.

Triplets are pruned before the exact test only by conditions that are *necessary* for force
closure, so no force-closure triplet is ever lost:

* the friction-cone edges must positively span the force plane. Force closure means the origin
  is interior to the hull of the primitive wrenches (f_x, f_y, tau); the projection onto the
  force plane is a linear surjection, hence an open map, so the origin must then be interior
  to the hull of the edge directions. Those six directions are the cones [theta_i - beta,
  theta_i + beta]; they fail to span exactly when some gap between circularly consecutive
  normal angles is >= pi + 2 beta.
* some primitive wrench must have a positive torque and some a negative one: for any unit
  direction d of wrench space max_i d . w_i >= epsilon > 0 in force closure; d = +-e_tau.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from graspd.config import PlannerConfig
from graspd.errors import InputError
from graspd.plan import Contour, SceneObject
from graspd.planner.curvature import curvature
from graspd.planner.forceclosure import MIN_EPSILON, epsilon
from graspd.planner.geometry import closure_scale

Array = NDArray[np.float64]
IntArray = NDArray[np.int_]

CHUNK = 4096  # candidate grasps scored per batch: a few MB of temporaries, cache-friendly


@dataclass(frozen=True, eq=False)
class ContactSamples:
    """Candidate contacts of one object: points, inward unit normals, their contour ids."""

    points_mm: Array  # (N, 2)
    normals: Array  # (N, 2)
    contour: IntArray  # (N,)
    dropped: int  # samples dropped as not locally flat


@dataclass(frozen=True, eq=False)
class BaselineGrasp:
    """The best grasp found: indices into the samples, contacts, normals, epsilon."""

    indices: tuple[int, ...]
    contacts_mm: Array  # (n, 2)
    normals: Array  # (n, 2)
    epsilon: float


@dataclass(frozen=True, eq=False)
class BaselineResult:
    """Brute-force synthesis on one object."""

    object: int
    samples: ContactSamples
    pairs_tested: int
    pairs_fc: int
    triplets_possible: int
    triplets_pruned: int  # dropped by the necessary conditions, never force closure
    triplets_fc: int
    best_pair: BaselineGrasp | None
    best_triplet: BaselineGrasp | None
    # the best triplet whose normals positively span the plane with the triplet stage's
    # margin: the class of grasps the paper's three-finger algorithm searches (one contact on
    # each of three regions); the others press two fingers against one face, which the hand
    # step covers with pairs and the virtual finger
    best_spanning_triplet: BaselineGrasp | None = None
    # with ``keep_triplets``: every force-closure triplet (sample indices, (T, 3)) and its
    # epsilon (T,), for searches that ask more of a grasp than force closure (a hand)
    fc_triplets: IntArray = field(default_factory=lambda: np.zeros((0, 3), dtype=int))
    fc_epsilon: Array = field(default_factory=lambda: np.zeros(0))

    @property
    def points(self) -> int:
        return len(self.samples.points_mm)

    @property
    def best_epsilon(self) -> float:
        """Best epsilon of any grasp, pair or triplet (0 when there is none)."""
        return max((g.epsilon for g in (self.best_pair, self.best_triplet) if g), default=0.0)


def sample_contour(contour: Contour, spacing_mm: float, cfg: PlannerConfig,
                   flat_only: bool = True) -> tuple[Array, Array, int]:
    """Samples every <= spacing_mm along a closed contour, with local-fit inward normals.

    The contour is resampled and bent exactly as the curvature stage does (``resample_mm``,
    ``k_mm``); every ``spacing_mm // step``-th sample is kept, its normal from the
    least-squares line through the 2k + 1 samples around it. With ``flat_only`` samples whose
    |bending| is not below ``alpha_deg`` are dropped. Returns (points (N, 2), normals (N, 2),
    dropped).
    """
    q, bend, k = curvature(contour.points_mm, cfg.k_mm, cfg.resample_mm)
    m = len(q)
    step = float(np.sum(np.hypot(*(np.roll(q, -1, axis=0) - q).T))) / m
    at = np.arange(0, m, max(1, int(spacing_mm / step + 1e-9)))
    window = q[(at[:, None] + np.arange(-k, k + 1)[None, :]) % m]  # (N, 2k+1, 2)
    d = window - window.mean(axis=1, keepdims=True)
    sxx, syy = np.mean(d[..., 0] ** 2, 1), np.mean(d[..., 1] ** 2, 1)
    sxy = np.mean(d[..., 0] * d[..., 1], 1)
    phi = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    tangent = np.stack([np.cos(phi), np.sin(phi)], -1)
    chord = window[:, -1] - window[:, 0]
    tangent *= np.where(np.sum(tangent * chord, 1) < 0, -1.0, 1.0)[:, None]
    normals = np.stack([-tangent[:, 1], tangent[:, 0]], -1)
    flat = np.abs(bend[at]) < cfg.alpha_deg if flat_only else np.ones(len(at), dtype=bool)
    return q[at][flat], normals[flat], int(np.count_nonzero(~flat))


def sample_object(obj: SceneObject, spacing_mm: float, cfg: PlannerConfig,
                  flat_only: bool = True) -> ContactSamples:
    """Candidate contacts on every contour of an object (outside and holes)."""
    if not 0 < spacing_mm <= cfg.min_region_mm:
        raise InputError(f"baseline: spacing must be in (0, min_region_mm = "
                         f"{cfg.min_region_mm:g}] mm, got {spacing_mm:g}")
    pts, nrm, ids, dropped = [], [], [], 0
    for c in obj.contours:
        p, n, k = sample_contour(c, spacing_mm, cfg, flat_only)
        pts.append(p)
        nrm.append(n)
        ids.append(np.full(len(p), c.id, dtype=int))
        dropped += k
    return ContactSamples(np.concatenate(pts) if pts else np.empty((0, 2)),
                          np.concatenate(nrm) if nrm else np.empty((0, 2)),
                          np.concatenate(ids) if ids else np.empty(0, dtype=int), dropped)


def triplet_chunks(n: int, chunk: int = CHUNK) -> Iterator[IntArray]:
    """All index triplets i < j < k < n in lexicographic order, as (m, 3) arrays of <= ~chunk.

    The (j, k) pairs are listed once (sorted by j); the triplets with first index i are i with
    the suffix of pairs whose j > i, so memory stays O(n^2 + chunk) for any n.
    """
    if n < 3:
        return
    j, k = np.triu_indices(n, 1)
    start = np.searchsorted(j, np.arange(n), side="right")
    group: list[int] = []
    size = 0
    for i in range(n - 2):
        group.append(i)
        size += len(j) - int(start[i])
        if size >= chunk or i == n - 3:
            parts = [np.column_stack([np.full(len(j) - int(start[g]), g), j[start[g]:],
                                      k[start[g]:]]) for g in group]
            yield np.concatenate(parts)
            group, size = [], 0


def _gaps(theta: Array, idx: IntArray) -> tuple[Array, Array]:
    """Largest and smallest gap (rad) between circularly consecutive normal angles."""
    a = np.sort(theta[idx], axis=1)
    gaps = np.stack([a[:, 1] - a[:, 0], a[:, 2] - a[:, 1], 2 * np.pi - (a[:, 2] - a[:, 0])], 1)
    return np.asarray(np.max(gaps, axis=1)), np.asarray(np.min(gaps, axis=1))


def _necessary(max_gap: Array, tau_max: Array, tau_min: Array, idx: IntArray,
               beta: float) -> NDArray[np.bool_]:
    """Triplets that pass both necessary conditions of the module docstring."""
    spans = max_gap < np.pi + 2 * beta + 1e-9  # the slack keeps borderline ones
    torques = (np.max(tau_max[idx], axis=1) > 0) & (np.min(tau_min[idx], axis=1) < 0)
    return np.asarray(spans & torques)


def _edge_torques(samples: ContactSamples, mu: float, center: Array, scale: float
                  ) -> tuple[Array, Array]:
    """Largest and smallest torque/scale of each sample's two friction-cone edges."""
    n = samples.normals
    t = np.stack([-n[:, 1], n[:, 0]], -1)
    r = samples.points_mm - center
    taus = [(r[:, 0] * e[:, 1] - r[:, 1] * e[:, 0]) / scale for e in (n + mu * t, n - mu * t)]
    return np.maximum(*taus), np.minimum(*taus)


def _best(best: BaselineGrasp | None, eps: Array, idx: IntArray,
          samples: ContactSamples) -> BaselineGrasp | None:
    if len(eps) == 0:
        return best
    b = int(np.argmax(eps))
    if eps[b] <= MIN_EPSILON or (best is not None and eps[b] <= best.epsilon):
        return best
    sel = idx[b]
    return BaselineGrasp(tuple(int(i) for i in sel), samples.points_mm[sel].copy(),
                         samples.normals[sel].copy(), float(eps[b]))


def brute_force(obj: SceneObject, samples: ContactSamples, mu: float,
                chunk: int = CHUNK, prune: bool = True, triplets: bool = True,
                span_margin_deg: float = 0.0, keep_triplets: bool = False) -> BaselineResult:
    """Every pair and (unless not ``triplets``) every triplet of ``samples``, exactly scored.

    ``span_margin_deg`` defines the spanning class of ``best_spanning_triplet``: every gap
    between the three normals' angles within [margin, 180 - margin] degrees, as the triplet
    stage asks of region normals. ``keep_triplets`` keeps every force-closure triplet.
    """
    center, scale = closure_scale(obj)  # the planner's epsilon definition
    beta = math.atan(mu)
    margin = math.radians(span_margin_deg)
    n = len(samples.points_mm)
    P, Nrm = samples.points_mm, samples.normals
    best_pair: BaselineGrasp | None = None
    pairs_fc = 0
    if n >= 2:
        i, j = np.triu_indices(n, 1)
        pairs = np.column_stack([i, j])
        for s in range(0, len(pairs), chunk):
            idx = pairs[s:s + chunk]
            eps = epsilon(P[idx], Nrm[idx], mu, center, scale)
            pairs_fc += int(np.count_nonzero(eps > MIN_EPSILON))
            best_pair = _best(best_pair, eps, idx, samples)
    theta = np.arctan2(Nrm[:, 1], Nrm[:, 0]) if n else np.empty(0)
    tau_max, tau_min = _edge_torques(samples, mu, center, scale)
    best_triplet: BaselineGrasp | None = None
    best_spanning: BaselineGrasp | None = None
    triplets_fc = pruned = 0
    kept: list[tuple[IntArray, Array]] = []
    for idx in triplet_chunks(n if triplets else 0, chunk):
        gap, least = _gaps(theta, idx)
        if prune:
            keep = _necessary(gap, tau_max, tau_min, idx, beta)
            pruned += int(len(idx) - np.count_nonzero(keep))
            idx, gap, least = idx[keep], gap[keep], least[keep]
        if len(idx):
            eps = epsilon(P[idx], Nrm[idx], mu, center, scale)
            fc = eps > MIN_EPSILON
            triplets_fc += int(np.count_nonzero(fc))
            if keep_triplets:
                kept.append((idx[fc], eps[fc]))
            best_triplet = _best(best_triplet, eps, idx, samples)
            spanning = (gap <= np.pi - margin) & (least >= margin) & (gap < np.pi)
            best_spanning = _best(best_spanning, eps[spanning], idx[spanning], samples)
    out = BaselineResult(obj.id, samples, n * (n - 1) // 2, pairs_fc,
                         math.comb(n, 3) if triplets else 0, pruned,
                         triplets_fc, best_pair, best_triplet, best_spanning)
    if kept:
        out = dataclasses.replace(out, fc_triplets=np.concatenate([k for k, _ in kept]),
                                  fc_epsilon=np.concatenate([e for _, e in kept]))
    return out


def baseline_objects(objects: Sequence[SceneObject], cfg: PlannerConfig,
                     spacing_mm: float | None = None, flat_only: bool = True,
                     chunk: int = CHUNK, triplets: bool = True,
                     keep_triplets: bool = False) -> list[BaselineResult]:
    """The brute-force baseline on every plannable object (not cut by the image border).

    ``spacing_mm`` defaults to ``cfg.min_region_mm`` (the largest allowed); mu = tan beta.
    Without ``triplets`` only the pairs are searched (a fine spacing stays affordable).
    """
    s = cfg.min_region_mm if spacing_mm is None else spacing_mm
    mu = math.tan(math.radians(cfg.beta_deg))
    return [brute_force(o, sample_object(o, s, cfg, flat_only), mu, chunk, triplets=triplets,
                        span_margin_deg=cfg.span_margin_deg, keep_triplets=keep_triplets)
            for o in objects if not o.touches_border]

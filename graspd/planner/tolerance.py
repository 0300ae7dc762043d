"""Positioning tolerance: how far the palm may be off and the grasp still work.

The paper names robustness to positioning error as unaddressed (section 6.2.1: "the fingers
tend to land in unstable locations in the surroundings of the expected ones"). Here, for each
configuration, the palm is shifted in the table plane by an error e (orientation and finger
joints unchanged); every finger then closes along its shifted line, so it lands where that
line meets its region's line. The configuration holds under e when every finger lands on its
region segment and those landing points, with the regions' normals, are force closure by the
exact checker (``forceclosure.is_force_closure``, mu = tan beta). ``tolerance_mm`` is the
largest |e| for which that holds in every sampled direction.

Per direction, landing is linear in |e|, so the largest magnitude at which every finger still
lands on its segment is exact (a ratio). Force closure is then sampled at a few magnitudes up
to that limit and, at its first failure, bisected down to ``resolution_mm``. A sample need not
be checked when an earlier check certifies it: a shift by m moves each primitive wrench by at
most m |rate| / scale, so the Ferrari-Canny epsilon (the distance from the origin to the hull
boundary) drops by at most that much. And only directions whose failure can come before every
other direction's bound are bisected (the tolerance is the minimum over directions), with the
same steps as if all were, so the values are the same. All checks of a round go to the checker
as one batch. A force-closure failure strictly between two samples that recovers before the
next one would be missed (the contacts slide slowly along flat regions with fixed normals, so
that needs a very thin feature). With ``kernels.on()``, ``tolerance_kernel`` runs the same
search compiled (bit for bit the same tolerances).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from graspd.plan import Region, SceneObject
from graspd.planner import kernels
from graspd.planner.forceclosure import MIN_EPSILON, epsilon
from graspd.planner.geometry import cross2
from graspd.planner.hands.base import (
    Grasp,
    GraspSet,
    IntArray,
    RegionTable,
    by_fingers,
    unique_inverse,
)
from graspd.planner.quality import Array, mean_semi_axis_mm

_FC_SAMPLES = 6  # force-closure samples per direction, up to the landing limit
_CERT_MARGIN = 1e-6  # epsilon kept in hand when certifying shifts (the checker's round-off)
_SMALL_BATCH = 256  # directions x grasps up to which a first round is checked speculatively
_SMALL_REST = 64  # uncertain samples few enough to check all in one round


def positioning_tolerance(grasps: Sequence[Grasp], regions: Mapping[int, Region] | RegionTable,
                          objects: Mapping[int, SceneObject], beta_deg: float, directions: int,
                          max_mm: float, resolution_mm: float) -> Array:
    """``tolerance_mm`` of each grasp, (B,); grasps with different finger counts are fine."""
    table = regions if isinstance(regions, RegionTable) else RegionTable.of(regions)
    out = np.zeros(len(grasps))
    for pos, group in by_fingers(grasps):
        out[pos] = _tolerance(group, table, objects, beta_deg, directions, max_mm,
                              resolution_mm)
    return out


def _tolerance(grasps: GraspSet, regions: RegionTable, objects: Mapping[int, SceneObject],
               beta_deg: float, directions: int, max_mm: float, resolution_mm: float) -> Array:
    contacts, closing = grasps.contacts_mm, grasps.closing  # (B, F, 2)
    rows = regions.rows(grasps.finger_regions)
    starts, ends = regions.start_mm[rows], regions.end_mm[rows]
    lengths, normals = regions.length_mm[rows], regions.normal[rows]
    obj, which = unique_inverse(grasps.object)
    centre = np.array([objects[int(o)].centroid_mm for o in obj], dtype=float).reshape(-1, 2)
    scale = np.array([max(mean_semi_axis_mm(objects[int(o)]), 1e-9) for o in obj])
    centre, scale = centre[which], scale[which]
    mu = math.tan(math.radians(beta_deg))
    dirs = _directions(directions)
    if kernels.on():
        from graspd.planner.tolerance_kernel import tolerances

        c = _contiguous
        tol, _ = tolerances(c(contacts), c(closing), c(starts), c(ends), c(lengths), c(normals),
                            c(centre), c(scale), mu, c(dirs), float(max_mm), float(resolution_mm))
        return np.asarray(tol)
    B = contacts.shape[0]
    seg = ends - starts
    t = seg / np.where(lengths > 0, lengths, 1.0)[..., None]  # (B, F, 2) region directions
    den = cross2(t, closing)
    parallel = np.abs(den) < 1e-12
    den = np.where(parallel, 1.0, den)
    lam0 = cross2(contacts - starts, closing) / den  # (B, F) where each finger lands now
    rate = cross2(dirs[None, :, None, :], closing[:, None]) / den[:, None]  # (B, D, F) per mm
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(rate > 0, (lengths - lam0)[:, None] / rate,
                        np.where(rate < 0, lam0[:, None] / -rate, np.inf))
    on = (lam0 >= 0) & (lam0 <= lengths) & ~parallel  # (B, F)
    room = np.where(on[:, None], np.maximum(room, 0.0), 0.0)
    m_land = np.minimum(np.min(room, axis=-1), max_mm)  # (B, D)

    def eps_at(b: IntArray, d: IntArray, m: Array) -> Array:
        """Ferrari-Canny epsilon of grasp b shifted by m along direction d (flat arrays)."""
        lam = lam0[b] + m[:, None] * rate[b, d]  # (N, F)
        hit = starts[b] + lam[..., None] * t[b]
        return np.asarray(epsilon(hit, normals[b], mu, centre[b], scale[b]))

    def force_closure(b: IntArray, d: IntArray, m: Array) -> NDArray[np.bool_]:
        return eps_at(b, d, m) > MIN_EPSILON  # as is_force_closure

    frac = np.arange(_FC_SAMPLES + 1) / _FC_SAMPLES
    samples = m_land[..., None] * frac  # (B, D, S + 1)
    # The first failing sample of each direction. Sample 0 is the unshifted grasp, the same
    # in every direction. A shift by m moves each primitive wrench by at most
    # m |rate| / scale (only its torque changes), so epsilon drops at most by that much:
    # samples within that reach of a checked one hold without a check.
    # Each checker call costs much more than a grasp in it, so: a first round of one sample
    # per direction (with the unshifted grasps, when that batch is small anyway), then the
    # next uncertain sample of each direction, or all of them at once when they are few.
    speed = np.max(np.abs(rate), axis=-1) / scale[:, None]  # (B, D)
    first = np.full((B, directions), -1, dtype=np.intp)  # no failure found (yet)
    zero = np.zeros(B, dtype=np.intp)
    later = np.arange(1, _FC_SAMPLES + 1)
    if B * directions <= _SMALL_BATCH:  # sample 1 of every direction, with the checks at 0
        pb, pd = (x.ravel() for x in np.meshgrid(np.arange(B), np.arange(directions),
                                                  indexing="ij"))
        m1 = samples[..., 1]
        e = eps_at(np.concatenate([np.arange(B), pb]), np.concatenate([zero, pd]),
                   np.concatenate([np.zeros(B), m1.ravel()]))
        eps0, e1 = e[:B], e[B:].reshape(B, directions)
        first[e1 <= MIN_EPSILON] = 1
        held = np.where(e1 > MIN_EPSILON, np.maximum(_certified(e1, m1, speed), m1), -np.inf)
        cursor = np.full((B, directions), 2, dtype=np.intp)
        rounds = 1
    else:
        eps0 = eps_at(np.arange(B), zero, np.zeros(B))
        held = np.full((B, directions), -np.inf)
        cursor = np.ones((B, directions), dtype=np.intp)
        rounds = 0
    first[eps0 <= MIN_EPSILON] = 0
    cert = np.maximum(held, _certified(np.broadcast_to(eps0[:, None], speed.shape),
                                       np.zeros(speed.shape), speed))
    while True:
        todo = ((samples[..., 1:] > cert[..., None]) & (later >= cursor[..., None])
                & (first < 0)[..., None])
        if rounds and np.count_nonzero(todo) <= _SMALL_REST:  # every uncertain sample left
            pb, pd, pj = np.nonzero(todo)
            pj = pj + 1
        else:  # the first uncertain sample of each direction
            pb, pd = np.nonzero(todo.any(axis=-1))
            pj = np.argmax(todo[pb, pd], axis=-1) + 1
        if pb.size == 0:
            break
        m = samples[pb, pd, pj]
        e = eps_at(pb, pd, m)
        bad = e <= MIN_EPSILON
        worst = np.full((B, directions), _FC_SAMPLES + 1)  # the earliest failing sample
        np.minimum.at(worst, (pb[bad], pd[bad]), pj[bad])
        first = np.where((first < 0) & (worst <= _FC_SAMPLES), worst, first)
        cert[pb, pd] = np.where(bad, cert[pb, pd], _certified(e, m, speed[pb, pd]))
        cursor[pb, pd] = pj + 1
        rounds += 1
    any_fail = first >= 0
    first = np.maximum(first, 0)
    lo = np.take_along_axis(samples, np.maximum(first - 1, 0)[..., None], -1)[..., 0]
    hi = np.take_along_axis(samples, first[..., None], -1)[..., 0]
    active = any_fail & (first > 0)
    width = float(np.max(hi - lo, initial=0.0))
    # Only a direction whose failure can come before every other direction's bound can set
    # the minimum: bisect just those (the same steps, so the same values).
    bound = np.min(np.where(any_fail, np.where(first == 0, 0.0, hi), m_land), axis=1)
    ab, ad = np.nonzero(active & (lo < bound[:, None]))
    a_lo, a_hi = lo[ab, ad], hi[ab, ad]
    for _ in range(max(0, math.ceil(math.log2(max(width, resolution_mm) / resolution_mm)))):
        mid = 0.5 * (a_lo + a_hi)
        ok = force_closure(ab, ad, mid)
        a_lo = np.where(ok, mid, a_lo)
        a_hi = np.where(ok, a_hi, mid)
    lo[ab, ad] = a_lo
    per_dir = np.where(any_fail, np.where(first == 0, 0.0, lo), m_land)
    return np.asarray(np.min(per_dir, axis=1))


@lru_cache(maxsize=4)
def _directions(directions: int) -> Array:
    """The (D, 2) unit shifts, evenly spaced from +x (made once; not to be written to, and
    left writeable: a read-only array is another numba specialization)."""
    ang = 2 * math.pi * np.arange(directions) / directions
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


def _contiguous(a: Array) -> Array:
    return np.ascontiguousarray(a, dtype=float)


def _certified(eps: Array, m: Array, speed: Array) -> Array:
    """Up to which shift force closure is certain, from epsilon at shift m (margin for the
    checker's round-off)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = (eps - MIN_EPSILON - _CERT_MARGIN) / speed
    return np.asarray(np.where(eps > MIN_EPSILON + _CERT_MARGIN,
                               m + np.where(speed > 0, reach, np.inf), -np.inf))

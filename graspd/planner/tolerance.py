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
to that limit and, at its first failure, bisected down to ``resolution_mm``; all
configurations and directions go to the checker as one batch. A force-closure failure
strictly between two samples that recovers before the next one would be missed (the contacts
slide slowly along flat regions with fixed normals, so that needs a very thin feature).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from graspd.plan import Region, SceneObject
from graspd.planner.forceclosure import is_force_closure
from graspd.planner.hands.base import Grasp, cross2
from graspd.planner.quality import Array

_FC_SAMPLES = 6  # force-closure samples per direction, up to the landing limit


def positioning_tolerance(grasps: Sequence[Grasp], regions: Mapping[int, Region],
                          objects: Mapping[int, SceneObject], beta_deg: float, directions: int,
                          max_mm: float, resolution_mm: float) -> Array:
    """``tolerance_mm`` of each grasp, (B,); grasps with different finger counts are fine."""
    out = np.zeros(len(grasps))
    by_fingers: dict[int, list[int]] = {}
    for i, g in enumerate(grasps):
        by_fingers.setdefault(len(g.contacts_mm), []).append(i)
    for idx in by_fingers.values():
        out[idx] = _tolerance([grasps[i] for i in idx], regions, objects, beta_deg, directions,
                              max_mm, resolution_mm)
    return out


def _tolerance(grasps: Sequence[Grasp], regions: Mapping[int, Region],
               objects: Mapping[int, SceneObject], beta_deg: float, directions: int,
               max_mm: float, resolution_mm: float) -> Array:
    contacts = np.array([g.contacts_mm for g in grasps], dtype=float)  # (B, F, 2)
    closing = np.array([g.closing for g in grasps], dtype=float)
    regs = [[regions[r] for r in g.finger_regions] for g in grasps]
    starts = np.array([[r.start_mm for r in rs] for rs in regs], dtype=float)
    ends = np.array([[r.end_mm for r in rs] for rs in regs], dtype=float)
    lengths = np.array([[r.length_mm for r in rs] for rs in regs], dtype=float)
    normals = np.array([[r.normal for r in rs] for rs in regs], dtype=float)
    centre = np.array([objects[g.object].centroid_mm for g in grasps], dtype=float)
    scale = np.array([max(float(np.mean(objects[g.object].semi_axes_mm)), 1e-9) for g in grasps])
    mu = math.tan(math.radians(beta_deg))
    ang = 2 * math.pi * np.arange(directions) / directions
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # (D, 2)
    B, F, _ = contacts.shape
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

    def force_closure(m: Array) -> NDArray[np.bool_]:
        """m: (B, D, J) magnitudes within the landing limit -> (B, D, J) force closure."""
        lam = lam0[:, None, None] + m[..., None] * rate[:, :, None]  # (B, D, J, F)
        hit = starts[:, None, None] + lam[..., None] * t[:, None, None]
        J = m.shape[2]
        nb = np.broadcast_to(normals[:, None, None], hit.shape).reshape(-1, F, 2)
        rep = directions * J
        fc = is_force_closure(hit.reshape(-1, F, 2), nb, mu, np.repeat(centre, rep, axis=0),
                              np.repeat(scale, rep))
        return np.asarray(fc.reshape(B, directions, J))

    frac = np.arange(_FC_SAMPLES + 1) / _FC_SAMPLES
    samples = m_land[..., None] * frac  # (B, D, S + 1)
    fails = ~force_closure(samples)
    any_fail = np.any(fails, axis=-1)
    first = np.argmax(fails, axis=-1)  # (B, D) first failing sample, when any
    lo = np.take_along_axis(samples, np.maximum(first - 1, 0)[..., None], -1)[..., 0]
    hi = np.take_along_axis(samples, first[..., None], -1)[..., 0]
    active = any_fail & (first > 0)
    width = float(np.max(hi - lo, initial=0.0))
    for _ in range(max(0, math.ceil(math.log2(max(width, resolution_mm) / resolution_mm)))):
        mid = 0.5 * (lo + hi)
        ok = force_closure(mid[..., None])[..., 0]
        lo = np.where(active & ok, mid, lo)
        hi = np.where(active & ~ok, mid, hi)
    per_dir = np.where(any_fail, np.where(first == 0, 0.0, lo), m_land)
    return np.asarray(np.min(per_dir, axis=1))

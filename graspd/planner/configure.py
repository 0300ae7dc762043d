"""The hand stage: pairs and triplets -> ranked hand configurations (paper section 5).

Pure function of its inputs and the configuration. The hand model (``cfg.hand_model.kind``)
solves the kinematics; the stages here are hand-independent: quality (FL, FE, CD, Q),
reachability (discarding), positioning tolerance and ranking. Every candidate (a pair or
triplet with one thumb assignment: two per pair, three per triplet for the Barrett Hand) that
does not end up ranked is counted once in the returned Counter under its first failing reason.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from graspd.config import Config
from graspd.errors import InputError
from graspd.plan import Configuration, Pair, Region, SceneObject, Triplet
from graspd.planner.hands import Grasp, HandModel, Scene, make_hand
from graspd.planner.quality import criteria, desired_directions
from graspd.planner.ranking import rank
from graspd.planner.reachability import Obstacles, reachability
from graspd.planner.tolerance import positioning_tolerance


@dataclass
class StageCounts:
    """How many candidates survive each filter (for reports and benchmarks)."""

    candidates: int = 0
    with_geometry: int = 0
    feasible: int = 0
    reachable: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)


def configure(objects: Sequence[SceneObject], regions: Sequence[Region], pairs: Sequence[Pair],
              triplets: Sequence[Triplet], cfg: Config, keep_all: bool = False,
              counts: StageCounts | None = None) -> tuple[list[Configuration], Counter[str]]:
    """Hand configurations for ``pairs`` and ``triplets``, ranked best first.

    Returns the feasible and reachable configurations (ranks 1..n; with ``keep_all`` also the
    discarded ones after them, rank 0, with their flags and ``reason``) and the rejection
    counts by reason. ``counts``, when given, is filled with the per-filter numbers.
    """
    hand = make_hand(cfg)
    scene = Scene(regions={r.id: r for r in regions}, objects={o.id: o for o in objects},
                  beta_deg=cfg.planner.beta_deg, forces_in_cones=cfg.hand_model.forces_in_cones)
    _check_references(pairs, triplets, scene)
    counts = counts if counts is not None else StageCounts()
    t0 = time.perf_counter()
    pair_grasps, rejected = hand.from_pairs(list(enumerate(pairs)), scene)
    trip_grasps, rej_t = hand.from_triplets(list(enumerate(triplets)), scene)
    rejected.update(rej_t)
    grasps = pair_grasps + trip_grasps
    t1 = time.perf_counter()
    hm = cfg.hand_model
    feasible = [i for i, g in enumerate(grasps) if g.feasible]
    reach: list[str | None] = [g.reason for g in grasps]  # infeasible: not tried
    found = reachability([grasps[i] for i in feasible], scene.regions, hand.tip,
                         hand.preshape_clearance_mm, hm.contact_margin_mm, Obstacles.of(objects))
    for i, why in zip(feasible, found, strict=True):
        reach[i] = why
        if why is not None:
            rejected[why] += 1
    t2 = time.perf_counter()
    usable = [i for i in feasible if reach[i] is None]
    tol = np.zeros(len(grasps))
    tol[usable] = positioning_tolerance(
        [grasps[i] for i in usable], scene.regions, scene.objects, cfg.planner.beta_deg,
        hm.tolerance_directions, hm.tolerance_max_mm, hm.tolerance_resolution_mm)
    t3 = time.perf_counter()
    configs = [_configuration(g, why, float(t), hand, scene, pairs, triplets)
               for g, why, t in zip(grasps, reach, tol, strict=True)]
    ranked = rank(configs)
    counts.candidates = len(usable) + sum(rejected.values())  # each one ranked or counted
    counts.with_geometry = len(grasps)
    counts.feasible = len(feasible)
    counts.reachable = len(usable)
    counts.timings_ms.update({"kinematics": 1e3 * (t1 - t0), "reachability": 1e3 * (t2 - t1),
                              "tolerance": 1e3 * (t3 - t2),
                              "total": 1e3 * (time.perf_counter() - t0)})
    if not keep_all:
        ranked = [c for c in ranked if c.rank > 0]
    return ranked, rejected


def _check_references(pairs: Sequence[Pair], triplets: Sequence[Triplet], scene: Scene) -> None:
    sources: list[tuple[str, int, Pair | Triplet]] = [("pair", i, p) for i, p in enumerate(pairs)]
    sources += [("triplet", i, t) for i, t in enumerate(triplets)]
    for kind, i, s in sources:
        if s.object not in scene.objects:
            raise InputError(f"{kind} {i} refers to unknown object {s.object}")
        for r in s.regions:
            if r not in scene.regions:
                raise InputError(f"{kind} {i} refers to unknown region {r}")


def _configuration(g: Grasp, why: str | None, tolerance_mm: float, hand: HandModel,
                   scene: Scene, pairs: Sequence[Pair], triplets: Sequence[Triplet]
                   ) -> Configuration:
    src = pairs[g.index] if g.source == "pair" else triplets[g.index]
    desired = desired_directions(src)[list(g.finger_source)]
    fl, fe, cd = criteria(-g.closing, desired, g.extensions_mm, g.focus_mm,
                          np.asarray(scene.objects[g.object].centroid_mm))
    q = scene.norms(g.object, hand.eta_mm).q(fl, fe, cd)
    reachable = g.feasible and why is None  # an infeasible one is not tried
    return Configuration(
        object=g.object, source=g.source, index=g.index, thumb=g.thumb,
        spread_deg=float(g.spread_deg), extensions_mm=tuple(float(d) for d in g.extensions_mm),
        wrist_x_mm=float(g.wrist_mm[0]), wrist_y_mm=float(g.wrist_mm[1]),
        theta_deg=float(g.theta_deg), contacts_mm=np.asarray(g.contacts_mm, dtype=float),
        focus_mm=np.asarray(g.focus_mm, dtype=float), FL=float(fl), FE=float(fe), CD=float(cd),
        Q=float(q), feasible=g.feasible, reachable=reachable, tolerance_mm=tolerance_mm,
        hand=hand.name, reason=g.reason if not g.feasible else why)

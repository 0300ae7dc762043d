"""The hand stage: pairs and triplets -> ranked hand configurations (paper section 5).

Pure function of its inputs and the configuration. The hand model (``cfg.hand_model.kind``)
solves the kinematics; the stages here are hand-independent: quality (FL, FE, CD, Q),
reachability (discarding), positioning tolerance and ranking. Every candidate (a pair or
triplet with one thumb assignment: two per pair, three per triplet for the Barrett Hand) that
does not end up ranked is counted once in the returned Counter under its first failing reason.
The solutions travel as one ``GraspSet`` (columns, not objects), and Configurations are only
built for what is returned (the discarded ones too with ``keep_all``).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspd.config import Config
from graspd.errors import InputError
from graspd.plan import Configuration, Pair, PairKind, Region, SceneObject, Source, Triplet
from graspd.planner.hands import GraspSet, HandModel, Scene, make_hand
from graspd.planner.hands.base import unique_inverse
from graspd.planner.quality import Array, criteria, normalised_sum, unit
from graspd.planner.ranking import discarded_key, usable_key
from graspd.planner.reachability import Obstacles, reachability
from graspd.planner.tolerance import positioning_tolerance


@dataclass
class StageCounts:
    """How many candidates survive each filter (for reports and benchmarks)."""

    candidates: int = 0
    with_geometry: int = 0  # solutions built (infeasible ones with a geometry only with keep_all)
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
                  beta_deg=cfg.planner.beta_deg, forces_in_cones=cfg.hand_model.forces_in_cones,
                  refine=cfg.planner if cfg.planner.contacts == "refined" else None)
    _check_references(pairs, triplets, scene)
    counts = counts if counts is not None else StageCounts()
    t0 = time.perf_counter()
    # Infeasible solutions are only built when they are returned (keep_all).
    grasps, rejected = hand.from_grasps(list(enumerate(pairs)), list(enumerate(triplets)),
                                        scene, infeasible=keep_all)
    t1 = time.perf_counter()
    hm = cfg.hand_model
    feasible = np.nonzero(grasps.feasible)[0]
    reach: list[str | None] = list(grasps.reason)  # infeasible: not tried
    found = reachability(grasps.take(feasible), scene.table, hand.tip,
                         hand.preshape_clearance_mm, hm.contact_margin_mm,
                         Obstacles.of(objects)) if feasible.size else []
    for i, why in zip(feasible.tolist(), found, strict=True):
        reach[i] = why
        if why is not None:
            rejected[why] += 1
    t2 = time.perf_counter()
    usable = np.array([i for i in feasible.tolist() if reach[i] is None], dtype=np.intp)
    tol = np.zeros(len(grasps))
    usable_set = grasps.take(usable)
    if usable.size:
        tol[usable] = positioning_tolerance(
            usable_set, scene.table, scene.objects, cfg.planner.beta_deg,
            hm.tolerance_directions, hm.tolerance_max_mm, hm.tolerance_resolution_mm)
    t3 = time.perf_counter()
    built = np.arange(len(grasps)) if keep_all else usable
    ranked = _configurations(grasps if keep_all else usable_set,
                             [reach[i] for i in built.tolist()], tol[built], hand, scene, pairs,
                             triplets)
    counts.candidates = len(usable) + sum(rejected.values())  # each one ranked or counted
    counts.with_geometry = len(grasps)
    counts.feasible = len(feasible)
    counts.reachable = len(usable)
    counts.timings_ms.update({"kinematics": 1e3 * (t1 - t0), "reachability": 1e3 * (t2 - t1),
                              "tolerance": 1e3 * (t3 - t2),
                              "total": 1e3 * (time.perf_counter() - t0)})
    return ranked, rejected


def _check_references(pairs: Sequence[Pair], triplets: Sequence[Triplet], scene: Scene) -> None:
    both: list[Pair | Triplet] = [*pairs, *triplets]
    if ({s.object for s in both} <= scene.objects.keys()
            and {r for s in both for r in s.regions} <= scene.regions.keys()):
        return  # every reference known (the usual case): no need to find the first bad one
    sources: list[tuple[str, int, Pair | Triplet]] = [("pair", i, p) for i, p in enumerate(pairs)]
    sources += [("triplet", i, t) for i, t in enumerate(triplets)]
    for kind, i, s in sources:
        if s.object not in scene.objects:
            raise InputError(f"{kind} {i} refers to unknown object {s.object}")
        for r in s.regions:
            if r not in scene.regions:
                raise InputError(f"{kind} {i} refers to unknown region {r}")


def _configurations(g: GraspSet, reach: list[str | None], tolerance_mm: Array,
                    hand: HandModel, scene: Scene, pairs: Sequence[Pair],
                    triplets: Sequence[Triplet]) -> list[Configuration]:
    """The Configurations of grasps ``g`` (quality in one batch), ranked: usable ones 1..n by
    Q, then the discarded ones (rank 0)."""
    B = len(g)
    if B == 0:
        return []
    # The desired push at each finger's source contact (as quality.desired_directions):
    # toward the other contact (a pair; away for an expansion), toward the focus (a triplet).
    desired = np.zeros(g.contacts_mm.shape)
    rows = np.nonzero(g.pair)[0]
    if rows.size:
        used, at = np.unique(g.source_index[rows], return_inverse=True)
        ps = [pairs[i] for i in used.tolist()]
        c = np.array([p.contacts_mm for p in ps], dtype=float)
        sign = np.array([1.0 if p.kind == PairKind.SQUEEZE else -1.0 for p in ps])
        d = unit(c[:, ::-1] - c) * sign[:, None, None]
        desired[rows] = d[at[:, None], g.finger_source[rows]]
    rows = np.nonzero(~g.pair)[0]
    if rows.size:
        used, at = np.unique(g.source_index[rows], return_inverse=True)
        ts = [triplets[i] for i in used.tolist()]
        c = np.array([t.contacts_mm for t in ts], dtype=float)
        d = unit(np.array([t.focus_mm for t in ts], dtype=float)[:, None, :] - c)
        desired[rows] = d[at[:, None], g.finger_source[rows]]
    obj, which = unique_inverse(g.object)
    norms = [scene.norms(int(o), hand.eta_mm) for o in obj]
    centroid = np.array([scene.objects[int(o)].centroid_mm for o in obj],
                        dtype=float).reshape(-1, 2)[which]
    fl, fe, cd = criteria(-g.closing, desired, g.extensions_mm, g.focus_mm, centroid)
    q = normalised_sum(fl, fe, cd, np.array([n.fl_rad2 for n in norms])[which],
                       np.array([n.fe_mm2 for n in norms])[which],
                       np.array([n.cd_mm for n in norms])[which])
    feasible = g.feasible.tolist()
    usable = [f and why is None for f, why in zip(feasible, reach, strict=True)]
    source = ["pair" if p else "triplet" for p in g.pair.tolist()]
    objs, index, thumb = g.object.tolist(), g.source_index.tolist(), g.thumb.tolist()
    qs, tols = q.tolist(), tolerance_mm.tolist()
    keys = [(0,) + usable_key(qs[i], tols[i], objs[i], source[i], index[i], thumb[i])
            if usable[i] else
            (1,) + discarded_key(feasible[i], qs[i], objs[i], source[i], index[i], thumb[i])
            for i in range(B)]
    order = sorted(range(B), key=keys.__getitem__)
    ext, fls, fes, cds = g.extensions_mm.tolist(), fl.tolist(), fe.tolist(), cd.tolist()
    spread, theta, wrist = g.spread_deg.tolist(), g.theta_deg.tolist(), g.wrist_mm.tolist()
    is_pair = g.pair.tolist()
    out = []
    for r, i in enumerate(order):
        out.append(_configuration(
            object=objs[i], source=Source.PAIR if is_pair[i] else Source.TRIPLET, index=index[i],
            thumb=thumb[i], spread_deg=spread[i], extensions_mm=tuple(ext[i]),
            wrist_x_mm=wrist[i][0], wrist_y_mm=wrist[i][1], theta_deg=theta[i],
            contacts_mm=g.contacts_mm[i], focus_mm=g.focus_mm[i], FL=fls[i], FE=fes[i],
            CD=cds[i], Q=qs[i], feasible=feasible[i], reachable=usable[i],
            tolerance_mm=tols[i], rank=r + 1 if usable[i] else 0, hand=hand.name,
            reason=g.reason[i] if not feasible[i] else reach[i], predicted_success=None))
    return out


def _configuration(**values: Any) -> Configuration:
    """A Configuration of ``values`` (every field) without the frozen dataclass's __init__,
    whose object.__setattr__ per field costs ~3 us a configuration: most of
    ``_configurations`` on a plan of dozens. The same object as ``Configuration(**values)``."""
    c: Configuration = object.__new__(Configuration)
    c.__dict__.update(values)
    return c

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
from dataclasses import fields as dataclass_fields
from itertools import repeat

import numpy as np

from graspd.config import Config
from graspd.errors import InputError
from graspd.plan import (
    Configuration,
    Pair,
    PairKind,
    Region,
    SceneObject,
    Source,
    Triplet,
    from_rows,
)
from graspd.planner.hands import GraspSet, HandModel, Scene, make_hand
from graspd.planner.hands.base import unique_inverse
from graspd.planner.quality import Array, criteria, normalised_sum, unit
from graspd.planner.ranking import ranked_order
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
    obj, which = unique_inverse(g.object)
    if obj.size == 1:  # one object (the usual case): its normalisers and centroid broadcast
        o = int(obj[0])
        n = scene.norms(o, hand.eta_mm)
        centroid = np.asarray(scene.objects[o].centroid_mm, dtype=float)
        n_fl: float | Array = n.fl_rad2
        n_fe: float | Array = n.fe_mm2
        n_cd: float | Array = n.cd_mm
    else:
        norms = [scene.norms(int(o), hand.eta_mm) for o in obj]
        centroid = np.array([scene.objects[int(o)].centroid_mm for o in obj],
                            dtype=float).reshape(-1, 2)[which]
        n_fl = np.array([n.fl_rad2 for n in norms])[which]
        n_fe = np.array([n.fe_mm2 for n in norms])[which]
        n_cd = np.array([n.cd_mm for n in norms])[which]
    desired = g.desired if g.desired is not None else _desired_pushes(g, pairs, triplets)
    fl, fe, cd = criteria(-g.closing, desired, g.extensions_mm, g.focus_mm, centroid)
    q = normalised_sum(fl, fe, cd, n_fl, n_fe, n_cd)
    feasible = g.feasible.tolist()
    usable = [f and why is None for f, why in zip(feasible, reach, strict=True)]
    source = [Source.PAIR if p else Source.TRIPLET for p in g.pair.tolist()]
    objs, index, thumb = g.object.tolist(), g.source_index.tolist(), g.thumb.tolist()
    qs, tols = q.tolist(), tolerance_mm.tolist()
    order = ranked_order(usable, feasible, qs, tols, objs, source, index, thumb)
    ranks = [0] * B  # the usable ones come first in ``order``, ranked 1..n
    for r, i in enumerate(order[:sum(usable)]):
        ranks[i] = r + 1
    # Each configuration's fields, in _FIELDS order.
    fields = list(zip(
        objs, source, index, thumb, g.spread_deg.tolist(), map(tuple, g.extensions_mm.tolist()),
        g.wrist_mm[:, 0].tolist(), g.wrist_mm[:, 1].tolist(), g.theta_deg.tolist(),
        list(g.contacts_mm), list(g.focus_mm), fl.tolist(), fe.tolist(), cd.tolist(), qs,
        feasible, usable, tols, ranks, repeat(hand.name),
        [r if f else why for f, why, r in zip(feasible, g.reason, reach, strict=True)],
        repeat(None)))
    # Without the frozen dataclass's __init__ (its object.__setattr__ per field costs ~3 us a
    # configuration): the same objects as Configuration(**values).
    return from_rows(Configuration, _FIELDS, (fields[i] for i in order))


def _desired_pushes(g: GraspSet, pairs: Sequence[Pair], triplets: Sequence[Triplet]) -> Array:
    """The desired push at each finger's source contact (as quality.desired_directions),
    (B, F, 2): toward the other contact (a pair; away for an expansion), toward the focus (a
    triplet); computed per grasp (the same bits as per source)."""
    parts = []
    for rows, is_pair in ((np.nonzero(g.pair)[0], True), (np.nonzero(~g.pair)[0], False)):
        if not rows.size:
            continue
        idx = g.source_index[rows].tolist()
        if is_pair:
            ps = [pairs[i] for i in idx]
            c = np.array([p.contacts_mm for p in ps], dtype=float)
            sign = np.array([1.0 if p.kind == PairKind.SQUEEZE else -1.0 for p in ps])
            d = unit(c[:, ::-1] - c) * sign[:, None, None]
        else:
            ts = [triplets[i] for i in idx]
            c = np.array([t.contacts_mm for t in ts], dtype=float)
            d = unit(np.array([t.focus_mm for t in ts], dtype=float)[:, None, :] - c)
        parts.append((rows, d[np.arange(rows.size)[:, None], g.finger_source[rows]]))
    if len(parts) == 1:
        return parts[0][1]
    desired = np.empty(g.contacts_mm.shape)
    for rows, d in parts:
        desired[rows] = d
    return desired


_FIELDS = tuple(f.name for f in dataclass_fields(Configuration))

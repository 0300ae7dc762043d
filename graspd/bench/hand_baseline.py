"""The baseline restricted to the grasps the hand can make: the yardstick of the hand step.

``graspd bench`` sets the best hand configuration's epsilon (at its own three contacts)
beside the brute-force baseline's best grasp, which knows no hand. Where that ratio is low,
this tells the two causes apart: the planner missing grasps the hand could make, or the hand
unable to make the baseline's. The baseline's force-closure triplets of contour samples go,
best epsilon first, through the planner's own hand stage: the hand model's kinematics (each
thumb choice, the wrist search, every bound and friction-cone condition) and the reachability
check against all objects, each sample standing for a 1 mm region along its fitted tangent.
The first that passes is the best grasp the hand can make at that sample spacing (as the
planner makes it: one wrist orientation per thumb choice, the one of least Q).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from graspd.config import Config
from graspd.plan import Region, SceneObject, Triplet
from graspd.planner.baseline import BaselineGrasp, BaselineResult
from graspd.planner.hands import Scene, make_hand
from graspd.planner.reachability import Obstacles, reachability

CHUNK = 256  # triplets through the hand stage per call, best first
MAX_TRIED = 20000  # and no more than this many per object (the answer is then None)
REGION_MM = 1.0  # length of the region each sample stands for


def hand_best(result: BaselineResult, objects: Sequence[SceneObject], cfg: Config
              ) -> BaselineGrasp | None:
    """The best force-closure triplet of ``result`` (a ``brute_force`` with
    ``keep_triplets``) that the configured hand makes and reaches; None when none of the
    best ``MAX_TRIED`` is."""
    s = result.samples
    if len(result.fc_epsilon) == 0:
        return None
    obj = next(o for o in objects if o.id == result.object)
    tangent = np.stack([s.normals[:, 1], -s.normals[:, 0]], axis=1)
    half = REGION_MM / 2
    regions = {i: Region(i, obj.id, int(s.contour[i]), p - half * t, p + half * t, n,
                         REGION_MM)
               for i, (p, t, n) in enumerate(zip(s.points_mm, tangent, s.normals, strict=True))}
    scene = Scene(regions=regions, objects={o.id: o for o in objects},
                  beta_deg=cfg.planner.beta_deg, forces_in_cones=cfg.hand_model.forces_in_cones)
    hand = make_hand(cfg)
    obstacles = Obstacles.of(objects)
    order = np.argsort(-result.fc_epsilon, kind="stable")[:MAX_TRIED]
    for at in range(0, len(order), CHUNK):
        rows = order[at:at + CHUNK]
        idx = result.fc_triplets[rows]
        trips = [(k, Triplet(obj.id, (int(a), int(b), int(c)), s.points_mm[[a, b, c]],
                             s.points_mm[[a, b, c]].mean(axis=0), float(result.fc_epsilon[r])))
                 for k, ((a, b, c), r) in enumerate(zip(idx.tolist(), rows.tolist(),
                                                        strict=True))]
        grasps, _ = hand.from_grasps([], trips, scene, infeasible=False)
        if len(grasps) == 0:
            continue
        why = reachability(grasps, scene.table, hand.tip, hand.preshape_clearance_mm,
                           cfg.hand_model.contact_margin_mm, obstacles)
        ok = [int(k) for k, w in zip(grasps.source_index.tolist(), why, strict=True)
              if w is None]
        if ok:
            k = min(ok)  # the triplets are in descending epsilon
            sel = idx[k]
            return BaselineGrasp(tuple(int(i) for i in sel), s.points_mm[sel].copy(),
                                 s.normals[sel].copy(), float(result.fc_epsilon[rows[k]]))
    return None

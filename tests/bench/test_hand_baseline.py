"""The baseline restricted to the grasps the Barrett Hand makes and reaches."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from graspd.bench.hand_baseline import hand_best
from graspd.config import Config
from graspd.plan import Contour, SceneObject
from graspd.planner.baseline import baseline_objects

CFG = Config()


def polygon(ring: np.ndarray, semi_axis_mm: float) -> SceneObject:
    c = tuple(ring.mean(axis=0).tolist())
    return SceneObject(0, (Contour(0, False, ring, ring),), c, c, 1.0,
                       (semi_axis_mm, semi_axis_mm), 0.0)


def test_an_object_narrower_than_the_wrist_has_no_hand_grasp() -> None:
    # F1 and F2 touch at least w/2 = 25 mm from the thumb axis, on either side: 50 mm across,
    # more than the 30 mm square's 42 mm diagonal. The baseline still has force closure.
    side = 30.0
    ring = np.array([(0, 0), (side, 0), (side, side), (0, side)], float) + 100.0
    obj = polygon(ring, side / math.sqrt(3))
    (res,) = baseline_objects([obj], CFG.planner, 2.5, keep_triplets=True)
    assert res.triplets_fc == len(res.fc_epsilon) > 0
    assert hand_best(res, [obj], CFG) is None


def test_a_large_hexagon_has_a_hand_grasp_among_the_kept_triplets() -> None:
    t = np.radians(np.arange(6) * 60.0)
    ring = 60.0 * np.column_stack([np.cos(t), np.sin(t)]) + 150.0
    obj = polygon(ring, 2 * math.sqrt(5 / 24) * 60.0)
    (res,) = baseline_objects([obj], CFG.planner, 2.5, keep_triplets=True)
    g = hand_best(res, [obj], CFG)
    assert g is not None and res.best_triplet is not None
    assert 0 < g.epsilon <= res.best_triplet.epsilon
    k = np.nonzero(np.all(res.fc_triplets == np.array(g.indices), axis=1))[0]
    assert k.size == 1 and res.fc_epsilon[k[0]] == g.epsilon
    np.testing.assert_array_equal(g.contacts_mm, res.samples.points_mm[list(g.indices)])
    # Without the friction-cone bound the hand makes more tripods, never fewer.
    loose = dataclasses.replace(CFG, hand_model=dataclasses.replace(CFG.hand_model,
                                                                    forces_in_cones=False))
    g2 = hand_best(res, [obj], loose)
    assert g2 is not None and g2.epsilon >= g.epsilon

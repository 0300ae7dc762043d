"""Reachability: fingers in concavities they cannot enter, obstacles, other objects."""

from __future__ import annotations

import numpy as np
from helpers.shapes import edge_regions, make_object, ngon, pair_on

from graspd.config import Config, PlannerConfig, load_config
from graspd.planner.configure import configure
from graspd.planner.geometry import segment_distance
from graspd.planner.hands import Reason
from graspd.planner.reachability import (
    Obstacles,
    inside_material,
    sweep_clearance,
)

# The paper's hand step: the virtual finger only (refined contacts add two-on-one-face tripods).
FOCUS = Config(planner=PlannerConfig(contacts="focus"))


def c_shape(slot_mm: float, depth_mm: float = 60.0) -> np.ndarray:
    """A 200 mm square with a slot cut into its right side (the C's opening)."""
    lo, hi = 100 - slot_mm / 2, 100 + slot_mm / 2
    x = 200 - depth_mm
    return np.array([[0, 0], [200, 0], [200, lo], [x, lo], [x, hi], [200, hi], [200, 200],
                     [0, 200]], float)


def test_finger_inside_a_narrow_opening_is_rejected_as_figure_14c() -> None:
    results = {}
    for slot in (14.0, 40.0):
        obj = make_object(c_shape(slot))
        regions = edge_regions(obj)  # 3: the slot's back wall, 7: the left face
        pair = pair_on(obj, regions[3], regions[7])
        assert pair.epsilon > 0
        confs, rejected = configure([obj], regions, [pair], [], FOCUS, keep_all=True)
        thumb_in_slot = next(c for c in confs if c.thumb == 0)
        other = next(c for c in confs if c.thumb == 1)
        assert other.reason == Reason.NO_ROOM  # F1 and F2 cannot share the slot's wall
        results[slot] = (thumb_in_slot, rejected)
    narrow, rejected = results[14.0]
    assert narrow.feasible and not narrow.reachable and narrow.rank == 0
    assert narrow.reason == Reason.PRESHAPE  # a 16 mm fingertip in a 14 mm slot
    assert rejected[Reason.PRESHAPE] == 1
    wide, rejected = results[40.0]
    assert wide.feasible and wide.reachable and wide.rank == 1
    assert Reason.PRESHAPE not in rejected


def test_other_objects_are_obstacles_on_the_closing_path() -> None:
    box = make_object(np.array([[0, 0], [150, 0], [150, 140], [0, 140]], float))
    plate = make_object(np.array([[40, -25], [110, -25], [110, -22], [40, -22]], float),
                        object_id=1, first_contour_id=1)
    regions = edge_regions(box)
    pair = pair_on(box, regions[0], regions[2])
    cfg = load_config(overrides={"barrett.preshape_clearance_mm": 40.0,
                                     "planner.contacts": "focus"})
    confs, rejected = configure([box], regions, [pair], [], cfg)
    assert len(confs) == 2
    confs, rejected = configure([box, plate], regions, [pair], [], cfg, keep_all=True)
    assert all(c.rank == 0 and c.reason == Reason.CLOSING for c in confs)
    assert rejected == {Reason.CLOSING: 2}
    # Closer, the plate is under the preshape itself.
    cfg = load_config(overrides={"barrett.preshape_clearance_mm": 15.0,
                                     "planner.contacts": "focus"})
    confs, rejected = configure([box, plate], regions, [pair], [], cfg, keep_all=True)
    assert rejected == {Reason.PRESHAPE: 2}


def test_geometry_primitives() -> None:
    d = segment_distance(np.array([[0.0, 0.0]]), np.array([[10.0, 0.0]]),
                         np.array([[5.0, 3.0], [12.0, 4.0]]), np.array([[5.0, -3.0], [12.0, 9.0]]))
    np.testing.assert_allclose(d, [0.0, np.hypot(2, 4)])
    ring = make_object(np.array([[0, 0], [100, 0], [100, 100], [0, 100]], float),
                       holes=(np.array([[30, 30], [30, 70], [70, 70], [70, 30]], float),))
    obs = Obstacles.of([ring])
    pts = np.array([[10.0, 10.0], [50.0, 50.0], [150.0, 50.0], [99.0, 50.0]])
    assert inside_material(pts, obs).tolist() == [True, False, False, True]
    # A pad swept across the hole's middle stays 20 mm from its walls.
    clear = sweep_clearance(np.array([[40.0, 50.0]]), np.array([[60.0, 50.0]]),
                            np.array([[0.0, 1.0]]), 0.0, 50.0, obs)
    np.testing.assert_allclose(clear, [10.0])
    wide = sweep_clearance(np.array([[40.0, 50.0]]), np.array([[60.0, 50.0]]),
                           np.array([[0.0, 1.0]]), 15.0, 50.0, obs)
    np.testing.assert_allclose(wide, [5.0])


def test_obstacles_keep_each_objects_edges_together() -> None:
    tri = ngon(3, 5.0, (100.0, 50.0))
    square = make_object(np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float))
    obs = Obstacles.of([square, make_object(tri, object_id=1, first_contour_id=1)])
    assert obs.starts.tolist() == [0, 4, 7]  # the square's 4 edges, then the triangle's 3
    np.testing.assert_allclose(obs.group_lo, [[0, 0], tri.min(axis=0)], rtol=0, atol=1e-12)
    np.testing.assert_allclose(obs.group_hi, [[10, 10], tri.max(axis=0)], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(obs.lo, obs.edges.min(axis=1))
    np.testing.assert_array_equal(obs.hi, obs.edges.max(axis=1))
    pts = np.array([[5.0, 5.0], [100.0, 50.0], [50.0, 30.0], [104.0, 54.0]])
    assert inside_material(pts, obs).tolist() == [True, True, False, False]
    none = Obstacles.of([])
    assert none.edges.shape == (0, 2, 2) and none.group_lo.shape == (0, 2)
    assert none.starts.tolist() == [0]
    assert inside_material(pts, none).tolist() == [False] * 4

"""Two-finger grasps (paper 4.1) on shapes with known answers."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest
from helpers.shapes import make_object, ngon, rectangle, transform

from graspd.config import PlannerConfig
from graspd.plan import Region, SceneObject
from graspd.planner import forceclosure
from graspd.planner.pairs import find_pairs
from graspd.planner.regions import find_regions

CFG = PlannerConfig()
CENTER = np.array([100.0, 100.0])


def plan_pairs(obj: SceneObject, cfg: PlannerConfig = CFG) -> tuple[list[Region], list, Counter]:
    rej: Counter[str] = Counter()
    regions = find_regions(obj, cfg)
    return regions, find_pairs(regions, obj, cfg, rej), rej


def segment(rid: int, a: list[float], b: list[float], normal_sign: float = 1.0) -> Region:
    """A hand-made region from a to b; its normal is (-d_y, d_x) times normal_sign."""
    a_, b_ = np.array(a, float), np.array(b, float)
    d = (b_ - a_) / np.linalg.norm(b_ - a_)
    return Region(id=rid, object=0, contour=0, start_mm=a_, end_mm=b_,
                  normal=normal_sign * np.array([-d[1], d[0]]),
                  length_mm=float(np.linalg.norm(b_ - a_)))


def test_hexagon_gives_its_three_squeezing_pairs() -> None:
    regions, pairs, rej = plan_pairs(make_object(ngon(6, 40), step_mm=0.2))
    assert len(pairs) == 3
    by_id = {r.id: r for r in regions}
    for p in pairs:
        a, b = by_id[p.regions[0]], by_id[p.regions[1]]
        assert np.dot(a.normal, b.normal) == pytest.approx(-1.0, abs=1e-6)
        assert p.kind == "squeeze"
        # Opposite faces overlap entirely: the contacts are the face midpoints, through the
        # centre, and the grasp passes the exact check.
        np.testing.assert_allclose(p.contacts_mm.mean(axis=0), CENTER, atol=0.05)
        for c, r in zip(p.contacts_mm, (a, b), strict=True):
            np.testing.assert_allclose(c, (r.start_mm + r.end_mm) / 2, atol=0.3)
        assert p.epsilon > 0.1
    assert rej["normals not opposed"] == 15 - 3


def test_triangle_has_no_pair() -> None:
    _, pairs, rej = plan_pairs(make_object(ngon(3, 40), step_mm=0.2))
    assert pairs == [] and rej["normals not opposed"] == 3


def test_rectangle_has_two_pairs() -> None:
    _, pairs, _ = plan_pairs(make_object(rectangle(80, 40), step_mm=0.2))
    assert len(pairs) == 2
    widths = sorted(float(np.linalg.norm(p.contacts_mm[1] - p.contacts_mm[0])) for p in pairs)
    assert widths == pytest.approx([40.0, 80.0], abs=0.1)


def test_ring_has_expansion_pairs_on_its_hole_and_wall_pinches() -> None:
    # Faces turned so that hole regions (30-degree arcs from angle 0) face them squarely.
    obj = make_object(ngon(6, 60, rot_deg=-15.0), (ngon(720, 25),), step_mm=0.2)
    regions, pairs, _ = plan_pairs(obj)
    contour = {r.id: r.contour for r in regions}
    expand = [p for p in pairs if p.kind == "expand"]
    hole_regions = sum(r.contour == 1 for r in regions)
    assert len(expand) >= hole_regions // 2  # (at least) the opposite hole regions
    for p in expand:
        assert contour[p.regions[0]] == contour[p.regions[1]] == 1
        assert np.linalg.norm(p.contacts_mm - CENTER, axis=1) == pytest.approx([25, 25], abs=0.5)
    # A finger in the hole and one outside squeeze the wall between them.
    pinch = [p for p in pairs if {contour[p.regions[0]], contour[p.regions[1]]} == {0, 1}]
    assert pinch and all(p.kind == "squeeze" for p in pinch)
    outer = [p for p in pairs if contour[p.regions[0]] == contour[p.regions[1]] == 0]
    assert len(outer) == 3


def test_feasible_regions_centre_the_contacts_on_the_overlap() -> None:
    # Two opposed faces 30 mm apart overlapping on x in [20, 50]: contacts at x = 35.
    lower = segment(0, [0, 0], [50, 0])  # normal (0, 1): material above
    upper = segment(1, [70, 30], [20, 30])  # normal (0, -1)
    obj = make_object(rectangle(70, 30, (35, 15)), step_mm=0.2)
    pairs = find_pairs([lower, upper], obj, CFG)
    assert len(pairs) == 1
    np.testing.assert_allclose(pairs[0].contacts_mm, [[35, 0], [35, 30]], atol=1e-9)


def test_regions_that_do_not_face_each_other_are_rejected() -> None:
    lower = segment(0, [0, 0], [20, 0])
    upper = segment(1, [70, 30], [40, 30])  # opposed normals, but no overlap
    rej: Counter[str] = Counter()
    obj = make_object(rectangle(70, 30, (35, 15)), step_mm=0.2)
    assert find_pairs([lower, upper], obj, CFG, rej) == []
    assert rej["no mutual projection"] == 1


def test_tilted_faces_within_two_beta_are_paired_and_verified() -> None:
    # Normals 170 degrees apart (inside 180 +- 2 beta): a wedge. Each contact sees the other
    # at 5 degrees from its normal, inside the cone: force closure.
    lower = segment(0, [0, 0], [40, 0])
    tilt = math.radians(10)
    upper = segment(1, [40, 30 + 40 * math.tan(tilt)], [0, 30])
    obj = make_object(rectangle(40, 32, (20, 16)), step_mm=0.2)
    pairs = find_pairs([lower, upper], obj, CFG)
    assert len(pairs) == 1 and pairs[0].epsilon > 0  # in force closure, as argued above
    normals = np.array([[lower.normal, upper.normal]])
    assert forceclosure.epsilon(pairs[0].contacts_mm[None], normals,
                                math.tan(math.radians(CFG.beta_deg)),
                                np.array(obj.centroid_mm),
                                float(np.mean(obj.semi_axes_mm)))[0] == pytest.approx(
                                    pairs[0].epsilon)
    # With a narrow cone the same two faces are not even compatible.
    rej: Counter[str] = Counter()
    narrow = dataclasses.replace(CFG, beta_deg=4.0)
    assert find_pairs([lower, upper], obj, narrow, rej) == []
    assert rej["normals not opposed"] == 1


@pytest.mark.parametrize(("angle", "shift", "scale"),
                         [(30.0, (5.0, 7.0), 1.0), (-100.0, (60.0, 0.0), 2.0),
                          (77.0, (-20.0, 40.0), 0.7)])
def test_pairs_move_with_the_object(angle: float, shift: tuple[float, float],
                                    scale: float) -> None:
    poly = np.array([[60, 80], [140, 80], [140, 100], [120, 100], [120, 120], [60, 120]],
                    float)
    cfg = dataclasses.replace(CFG, k_mm=CFG.k_mm * scale, resample_mm=CFG.resample_mm * scale,
                              min_region_mm=CFG.min_region_mm * scale)
    _, p0, _ = plan_pairs(make_object(poly, step_mm=0.2))
    _, p1, _ = plan_pairs(make_object(transform(poly, angle, shift, scale),
                                      step_mm=0.2 * scale), cfg)
    assert len(p0) == len(p1) > 0
    moved = [transform(p.contacts_mm, angle, shift, scale) for p in p0]
    for p in p1:
        best = min(moved, key=lambda m: float(np.abs(np.sort(m, axis=0)
                                                     - np.sort(p.contacts_mm, axis=0)).max()))
        np.testing.assert_allclose(np.sort(best, axis=0), np.sort(p.contacts_mm, axis=0),
                                   atol=0.3 * scale)
    assert sorted(p.epsilon for p in p1) == pytest.approx(sorted(p.epsilon for p in p0),
                                                          abs=0.01)

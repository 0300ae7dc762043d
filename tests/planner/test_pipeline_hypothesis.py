"""Random simple polygons, rendered and planned: never a crash, and every grasp reported is in
force closure on the true polygon: at the points where fingertips pressing along the regions'
normals through its contacts meet the polygon, with the polygon's own edge normals there."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers.random_polygons import CENTER, polygons, touching, true_normals
from hypothesis import HealthCheck, given, settings

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.plan import Pair, Plan, Region, Triplet
from graspd.planner import forceclosure
from graspd.planner.pipeline import plan_image
from graspd.vision.render import render_polygons

MM_PER_PX = 0.3


def plan_checked(poly: np.ndarray) -> Plan:
    """The plan of ``poly`` rendered, after checking that every pair and triplet in it is in
    force closure where it touches the polygon (``touching``)."""
    cfg = Config()
    cfg = dataclasses.replace(cfg, calibration=dataclasses.replace(cfg.calibration,
                                                                   mm_per_px=MM_PER_PX))
    img = render_polygons([[poly]], Calibration.from_scale(MM_PER_PX), 640, 480)
    plan = plan_image(img, cfg)
    mu = math.tan(math.radians(cfg.planner.beta_deg))
    regions = {r.id: r for r in plan.regions}
    grasps: list[Pair | Triplet] = [*plan.pairs, *plan.triplets]
    for grasp in grasps:
        points, normals = touching(poly, grasp.contacts_mm, [regions[r] for r in grasp.regions])
        eps = forceclosure.epsilon(points[None], normals[None], mu, CENTER, 30.0)
        assert eps[0] > forceclosure.MIN_EPSILON, (grasp, poly.tolist())
    return plan


def test_every_grasp_is_force_closure_with_the_true_normals() -> None:
    checked: list[int] = []  # grasps checked per example: the loop below must not be vacuous

    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
              database=None)
    @given(polygons())
    def each(poly: np.ndarray) -> None:
        plan = plan_checked(poly)
        ids = [r.id for r in plan.regions]
        assert len(ids) == len(set(ids))
        checked.append(len(plan.pairs) + len(plan.triplets))

    each()
    # Polygons of 3 to 12 sides, 30 to 120 mm across: most have grasps (a triangle has its
    # triplet); a run where few do would check nothing and pass.
    assert sum(n > 0 for n in checked) >= len(checked) // 2, checked


# Found by the property above (1 in ~750 random polygons): a region bent over a 20-degree
# vertex bounds its normal error near the bend by 19 degrees, more than beta - the tolerance;
# the narrowed cone there was clipped to zero width and the exact test took it as a
# frictionless contact along the region normal, certifying a triplet that is not in force
# closure with the true normal there (eps -0.014).
BENT_REGION_POLYGON = np.array([
    (108.4859, 80.3127),
    (107.7605, 124.6491),
    (78.5852, 99.783),
    (70.025, 89.0433),
    (63.7532, 74.9812),
    (81.1447, 17.7545),
    (109.161, 56.6263),
    (148.0497, 47.9665),
    (110.293, 76.5507)])


def test_a_contact_whose_normal_error_exceeds_the_cone_certifies_nothing() -> None:
    plan = plan_checked(BENT_REGION_POLYGON)
    assert len(plan.triplets) >= 3  # the premise: the polygon still has grasps


# Found by the property above (1 in ~3,000 random polygons): region 5 (6.9 mm) runs over a
# 17-degree vertex; chords centred on its samples averaged the two edges and bounded the
# normal error beside the vertex by 5 degrees where the edge is 9 off, and the refined pair
# on regions 2 and 5 (contacts at 2.97 mm along region 5) did not close on the true edge.
CORNER_IN_SHORT_REGION_POLYGON = np.array([
    (106.5477, 61.3348),
    (110.6902, 68.967),
    (104.5464, 84.3272),
    (88.197, 84.8106),
    (84.9808, 82.1773),
    (81.1877, 74.3657),
    (81.0957, 70.3087),
    (82.4019, 65.6683),
    (89.3864, 58.5367),
    (103.3029, 58.8978)])


def test_a_corner_inside_a_short_region_is_in_its_normal_error() -> None:
    plan = plan_checked(CORNER_IN_SHORT_REGION_POLYGON)
    assert any(p.regions == (2, 5) for p in plan.pairs)  # the premise: that pair is planned


def test_a_contact_off_the_contour_touches_the_face_it_presses() -> None:
    # An L: the inner corner at (20, 20). A contact 1 mm into the air beside the vertical
    # inner face, pressing along -x into it, is nearest to the horizontal inner face.
    ell = np.array([(0.0, 0.0), (60.0, 0.0), (60.0, 20.0), (20.0, 20.0), (20.0, 60.0),
                    (0.0, 60.0)])
    contact = np.array([[21.0, 20.5]])
    face = Region(id=0, object=0, contour=0, start_mm=np.array([20.0, 20.0]),
                  end_mm=np.array([20.0, 60.0]), normal=np.array([-1.0, 0.0]), length_mm=40.0,
                  offset_mm=(1.0,))
    points, normals = touching(ell, contact, [face])
    assert np.allclose(points, [[20.0, 20.5]]) and np.allclose(normals, [[-1.0, 0.0]])
    assert np.allclose(true_normals(ell, contact), [[0.0, -1.0]])
    # A contact farther from the polygon than its region strays is not taken as touching.
    with pytest.raises(AssertionError, match=r"meets the polygon 3\.00 mm away"):
        touching(ell, np.array([[23.0, 30.0]]), [face])


# Found by --hypothesis-profile=explore (1 in ~12,000 random polygons), and not yet covered:
# triplet (0, 4, 5)'s contact on region 0 is the focus projected on it and clamped to its end
# (the paper's construction), where the region's line strays 0.7 mm from the contour; the
# fingertip meets the corner's next edge there, 19 degrees off where the end bin says 13.
END_CLAMPED_POLYGON = np.array([
    (86.4745, 43.4586),
    (99.5048, 21.1821),
    (109.1794, 35.6381),
    (116.4989, 50.9176),
    (119.8951, 69.7588),
    (118.5988, 87.3843),
    (111.3034, 101.7527),
    (94.2804, 118.0942),
    (54.8369, 103.1046),
    (56.0298, 73.5445),
    (75.3001, 43.2974)])


@pytest.mark.xfail(strict=True, reason="the bins do not see the contour past a region's end "
                   "(docs/contacts.md): a contact clamped there can touch the next edge")
def test_a_contact_clamped_to_a_region_end_is_covered_by_its_bound() -> None:
    plan_checked(END_CLAMPED_POLYGON)

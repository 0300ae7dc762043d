"""Three-finger grasps (paper 4.2), and the batched half-plane intersections under them."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import Counter

import numpy as np
import pytest
from helpers.shapes import make_object, ngon, rectangle, transform
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, HalfspaceIntersection

from graspd.config import PlannerConfig
from graspd.plan import Region
from graspd.planner import forceclosure, halfplanes
from graspd.planner.regions import find_regions
from graspd.planner.triplets import find_triplets, interior_projections, triplet_indices

CFG = PlannerConfig()
CENTER = np.array([100.0, 100.0])


def triplets_of(poly: np.ndarray, cfg: PlannerConfig = CFG) -> tuple[list[Region], list]:
    obj = make_object(poly, step_mm=0.2)
    regions = find_regions(obj, cfg)
    return regions, find_triplets(regions, obj, cfg)


def test_triplet_indices_are_all_combinations() -> None:
    for n in (3, 4, 9):
        got = np.stack(triplet_indices(n), axis=1).tolist()
        assert got == [list(t) for t in itertools.combinations(range(n), 3)]


def test_hexagon_gives_the_two_alternate_face_triplets() -> None:
    regions, triplets = triplets_of(ngon(6, 40))
    order = {r.id: i for i, r in enumerate(regions)}
    found = sorted(tuple(sorted(order[i] for i in t.regions)) for t in triplets)
    assert found == [(0, 2, 4), (1, 3, 5)]
    for t in triplets:
        # By symmetry the intersection is centred: focus at the centre, contacts at the
        # face midpoints.
        np.testing.assert_allclose(t.focus_mm, CENTER, atol=0.05)
        np.testing.assert_allclose(np.linalg.norm(t.contacts_mm - CENTER, axis=1),
                                   40 * math.cos(math.pi / 6), atol=0.05)
        assert t.epsilon > 0.1


def test_triangle_gives_one_triplet_at_its_centre() -> None:
    _, triplets = triplets_of(ngon(3, 40))
    assert len(triplets) == 1
    np.testing.assert_allclose(triplets[0].focus_mm, CENTER, atol=0.05)


def test_rectangle_gives_no_triplet() -> None:
    rej: Counter[str] = Counter()
    obj = make_object(rectangle(80, 40), step_mm=0.2)
    regions = find_regions(obj, CFG)
    assert find_triplets(regions, obj, CFG, rej) == []
    assert rej["not positively spanning"] == 4  # two opposite faces and a third: degenerate


def test_contacts_see_the_focus_within_beta_and_pass_the_exact_check() -> None:
    poly = np.array([[40, 60], [150, 50], [170, 120], [110, 170], [50, 140]], float)
    obj = make_object(poly, step_mm=0.2)
    regions = find_regions(obj, CFG)
    triplets = find_triplets(regions, obj, CFG)
    assert triplets
    by_id = {r.id: r for r in regions}
    mu = math.tan(math.radians(CFG.beta_deg))
    for t in triplets:
        normals = np.array([by_id[i].normal for i in t.regions])
        toward = t.focus_mm - t.contacts_mm
        cosang = np.sum(toward * normals, axis=1) / np.linalg.norm(toward, axis=1)
        assert np.all(cosang >= math.cos(math.radians(CFG.beta_deg)) - 1e-9)
        eps = forceclosure.epsilon(t.contacts_mm[None], normals[None], mu,
                                   np.array(obj.centroid_mm), float(np.mean(obj.semi_axes_mm)))
        assert eps[0] == pytest.approx(t.epsilon)
        for c, i in zip(t.contacts_mm, t.regions, strict=True):
            r = by_id[i]
            u = np.dot(c - r.start_mm, (r.end_mm - r.start_mm) / r.length_mm)
            assert -1e-9 <= u <= r.length_mm + 1e-9  # on the segment


def piece(rid: int, a: ArrayLike, b: ArrayLike) -> Region:
    """A hand-made region from a to b with the inward normal (-d_y, d_x)."""
    a_, b_ = np.array(a, float), np.array(b, float)
    d = (b_ - a_) / np.linalg.norm(b_ - a_)
    return Region(id=rid, object=0, contour=0, start_mm=a_, end_mm=b_,
                  normal=np.array([-d[1], d[0]]), length_mm=float(np.linalg.norm(b_ - a_)))


def test_regions_that_do_not_see_a_common_point_are_empty() -> None:
    # Three short pieces of a triangle's sides, each next to a different corner: normals
    # positively span, but the swept cones of the bottom-left and the right pieces never meet.
    p0, p1, p2 = np.array([0.0, 0.0]), np.array([100.0, 0.0]), np.array([50.0, 86.6])
    pieces = [piece(0, p0, p0 + 0.1 * (p1 - p0)), piece(1, p1, p1 + 0.1 * (p2 - p1)),
              piece(2, p2, p2 + 0.1 * (p0 - p2))]
    obj = make_object(np.stack([p0, p1, p2]), step_mm=0.2)
    rej: Counter[str] = Counter()
    assert find_triplets(pieces, obj, CFG, rej) == []
    assert rej["empty intersection"] == 1 and rej["not positively spanning"] == 0
    # The full sides do meet (round the incentre).
    sides = [piece(0, p0, p1), piece(1, p1, p2), piece(2, p2, p0)]
    assert len(find_triplets(sides, obj, CFG)) == 1


@pytest.mark.parametrize(("angle", "scale"), [(35.0, 1.0), (-120.0, 1.8)])
def test_triplets_move_with_the_object(angle: float, scale: float) -> None:
    poly = np.array([[40, 60], [150, 50], [170, 120], [110, 170], [50, 140]], float)
    cfg = dataclasses.replace(CFG, k_mm=CFG.k_mm * scale, resample_mm=CFG.resample_mm * scale,
                              min_region_mm=CFG.min_region_mm * scale)
    _, t0 = triplets_of(poly)
    o1 = make_object(transform(poly, angle, (25.0, -30.0), scale), step_mm=0.2 * scale)
    t1 = find_triplets(find_regions(o1, cfg), o1, cfg)
    assert len(t0) == len(t1) > 0
    foci = sorted(map(tuple, np.round([transform(t.focus_mm[None], angle, (25.0, -30.0),
                                                 scale)[0] for t in t0], 0)))
    for t, f in zip(sorted(t1, key=lambda t: tuple(np.round(t.focus_mm, 0))), foci,
                    strict=True):
        np.testing.assert_allclose(t.focus_mm, f, atol=0.6 * scale + 0.5)


def test_intersection_area_and_centroid_match_scipy() -> None:
    # One table of 40 random lines in 10 groups of 4 (the origin strictly inside each half-
    # plane), and a box of 4 more as group 10; problems are random triples of groups + box.
    rng = np.random.default_rng(3)
    ang = rng.uniform(0, 2 * np.pi, 40)
    a = np.concatenate([np.stack([np.cos(ang), np.sin(ang)], axis=1),
                        [[1, 0], [-1, 0], [0, 1], [0, -1]]])
    b = np.concatenate([rng.uniform(0.2, 3.0, 40), np.full(4, 5.0)])
    table = halfplanes.LineTable(a, b, group_size=4)
    groups = np.array([[*sorted(rng.choice(10, 3, replace=False)), 10] for _ in range(200)])
    lines = table.lines_of(groups)
    assert lines[0].tolist() == [4 * g + h for g in groups[0] for h in range(4)]
    area, centroid = table.area_centroid(lines, groups)
    for t in range(len(groups)):
        hs = HalfspaceIntersection(np.hstack([a[lines[t]], -b[lines[t]][:, None]]), np.zeros(2))
        hull = ConvexHull(hs.intersections)
        pts = hs.intersections[hull.vertices]
        x, y = pts[:, 0], pts[:, 1]
        cr = x * np.roll(y, -1) - np.roll(x, -1) * y
        want_area = cr.sum() / 2
        want_c = [((x + np.roll(x, -1)) * cr).sum() / (6 * want_area),
                  ((y + np.roll(y, -1)) * cr).sum() / (6 * want_area)]
        assert area[t] == pytest.approx(hull.volume, rel=1e-9)
        np.testing.assert_allclose(centroid[t], want_c, atol=1e-9)


def test_empty_and_unbounded_intersections() -> None:
    # Group 0: x <= -1; group 1: x >= 1 (with it: empty); group 2: y <= 1 (with 0: unbounded).
    a = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    b = np.array([-1.0, -1.0, 1.0])
    table = halfplanes.LineTable(a, b, group_size=1)
    groups = np.array([[0, 1], [0, 2]])
    np.testing.assert_array_equal(table.has_edge(groups, groups), [False, True])
    assert table.area_centroid(groups[:1], groups[:1])[0][0] == 0.0


def test_interior_projection_is_the_swept_cone() -> None:
    # Segment from (0,0) to (10,0), normal +y, beta 15: (5, 1) is inside, (-1, 1) is outside
    # (beyond the start's cone edge, which leans out by tan(15) per unit height).
    a, b = interior_projections(np.array([[0.0, 0.0]]), np.array([[10.0, 0.0]]),
                                np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]), 15.0)
    inside = lambda p: bool(np.all(a[0] @ np.array(p) <= b[0] + 1e-12))  # noqa: E731
    assert inside([5, 1]) and inside([-0.25, 1]) and inside([10.25, 1])
    assert not inside([-1, 1]) and not inside([11, 1]) and not inside([5, -0.1])

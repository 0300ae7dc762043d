"""The brute-force baseline: exact enumeration, exact pruning, known optimal grasps."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from graspd.config import PlannerConfig
from graspd.errors import InputError
from graspd.plan import Contour, SceneObject
from graspd.planner.baseline import (
    ContactSamples,
    baseline_objects,
    brute_force,
    sample_object,
    triplet_chunks,
)
from graspd.planner.forceclosure import epsilon

CFG = PlannerConfig(beta_deg=15.0, alpha_deg=12.0, k_mm=2.0, resample_mm=0.5,
                    min_region_mm=6.0)  # pinned: the tests' sample positions depend on them
MU = math.tan(math.radians(CFG.beta_deg))


def polygon_object(rings: list[np.ndarray], centroid: tuple[float, float],
                   semi_axes: tuple[float, float]) -> SceneObject:
    """An object from mm rings (outer first, material on the left) and its known moments."""
    contours = tuple(Contour(i, i > 0, r, r) for i, r in enumerate(rings))
    return SceneObject(0, contours, centroid, centroid, 1.0, semi_axes, 0.0)


def square(side_mm: float) -> SceneObject:
    ring = np.array([(0, 0), (side_mm, 0), (side_mm, side_mm), (0, side_mm)], float)
    a = side_mm / math.sqrt(3)  # equivalent ellipse: variance L^2/12 = a^2/4
    return polygon_object([ring], (side_mm / 2, side_mm / 2), (a, a))


def hexagon(circumradius_mm: float) -> SceneObject:
    t = np.radians(np.arange(6) * 60.0)
    ring = circumradius_mm * np.column_stack([np.cos(t), np.sin(t)])
    a = 2 * math.sqrt(5 / 24) * circumradius_mm  # variance of a regular hexagon: 5 R^2 / 24
    return polygon_object([ring], (0.0, 0.0), (a, a))


def test_corners_kept_without_flat_only_would_win_with_fake_normals() -> None:
    obj = square(48.0)
    kept = sample_object(obj, 6.0, CFG, flat_only=False)
    res = brute_force(obj, kept, MU)
    assert kept.dropped == 0 and len(kept.points_mm) == 32
    assert res.best_pair is not None
    # the diagonal corner pair, normals averaged to 45 degrees, beats the face pair
    corners = {(0.0, 0.0), (48.0, 0.0), (48.0, 48.0), (0.0, 48.0)}
    assert set(map(tuple, np.round(res.best_pair.contacts_mm, 9))) <= corners


def test_samples_spacing_and_normals_on_a_disk_and_its_hole() -> None:
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    outer = 30 * np.column_stack([np.cos(t), np.sin(t)])
    hole = 10 * np.column_stack([np.cos(t), -np.sin(t)])  # reversed: material on its left
    obj = polygon_object([outer, hole], (0.0, 0.0), (20.0, 20.0))
    s = sample_object(obj, 6.0, CFG)
    assert s.dropped == 0
    on_hole = s.contour == 1
    radial = s.points_mm / np.linalg.norm(s.points_mm, axis=1, keepdims=True)
    # inward = into the material: toward the centre outside, away from it on the hole
    assert np.all(np.sum(s.normals[~on_hole] * radial[~on_hole], 1) < -0.999)
    assert np.all(np.sum(s.normals[on_hole] * radial[on_hole], 1) > 0.999)
    for cid, r in ((0, 30), (1, 10)):
        pts = s.points_mm[s.contour == cid]
        gaps = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
        assert gaps.max() <= 6.0 + 1e-6
        assert len(pts) >= 2 * math.pi * r / 6.0


def test_spacing_above_min_region_is_refused() -> None:
    with pytest.raises(InputError, match="min_region_mm"):
        baseline_objects([square(40.0)], CFG, spacing_mm=CFG.min_region_mm * 1.5)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 7, 13])
def test_triplet_chunks_enumerate_every_combination_once_in_order(n: int) -> None:
    got = [tuple(r) for c in triplet_chunks(n, chunk=10) for r in c.tolist()]
    assert got == list(itertools.combinations(range(n), 3))
    assert all(len(c) <= 10 + n * n for c in triplet_chunks(n, chunk=10))


def test_pruning_never_drops_a_force_closure_triplet() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        pts = rng.uniform(-20, 20, (24, 2))
        ang = rng.uniform(0, 2 * np.pi, 24)
        samples = ContactSamples(pts, np.column_stack([np.cos(ang), np.sin(ang)]),
                                 np.zeros(24, dtype=int), 0)
        obj = polygon_object([pts[:3]], (0.0, 0.0), (15.0, 10.0))
        pruned = brute_force(obj, samples, MU, chunk=500, prune=True)
        full = brute_force(obj, samples, MU, chunk=500, prune=False)
        assert pruned.triplets_pruned > 0 and full.triplets_pruned == 0
        assert pruned.triplets_fc == full.triplets_fc > 0
        assert pruned.best_triplet is not None and full.best_triplet is not None
        assert pruned.best_triplet.indices == full.best_triplet.indices
        # and the reported best really is the maximum over all C(24, 3) triplets
        idx = np.array(list(itertools.combinations(range(24), 3)))
        eps = epsilon(pts[idx], samples.normals[idx], MU, np.zeros(2), 12.5)
        assert pruned.best_triplet.epsilon == pytest.approx(eps.max(), rel=1e-12)
        assert pruned.triplets_fc == int(np.count_nonzero(eps > 1e-9))
        # normals positively span the plane <=> the origin is inside their triangle
        n = samples.normals[idx]
        e = [n[:, (k + 1) % 3] - n[:, k] for k in range(3)]
        d = [e[k][:, 0] * -n[:, k, 1] + e[k][:, 1] * n[:, k, 0] for k in range(3)]
        inside = (np.sign(d[0]) == np.sign(d[1])) & (np.sign(d[1]) == np.sign(d[2]))
        assert pruned.best_spanning_triplet is not None
        assert pruned.best_spanning_triplet.epsilon == pytest.approx(eps[inside].max(), rel=1e-12)
        assert pruned.best_spanning_triplet.epsilon <= pruned.best_triplet.epsilon


def antipodal_epsilon(half_distance_mm: float, scale_mm: float) -> float:
    """Closed form for two contacts at +-d from the centroid, normals along the grasp line.

    The four cone edges (cos b, +-sin b, -+k sin b), (-cos b, +-sin b, +-k sin b), k = d/scale,
    form a tetrahedron whose four facets all lie at k sin b cos b / sqrt(k^2 + cos^2 b).
    """
    b = math.radians(CFG.beta_deg)
    k = half_distance_mm / scale_mm
    return k * math.sin(b) * math.cos(b) / math.sqrt(k * k + math.cos(b) ** 2)


def test_square_best_pair_is_the_antipodal_face_pair_with_the_closed_form_epsilon() -> None:
    side = 48.0  # 6 mm samples land on the face midpoints
    (res,) = baseline_objects([square(side)], CFG)
    assert res.best_pair is not None
    assert res.best_pair.epsilon == pytest.approx(
        antipodal_epsilon(side / 2, side / math.sqrt(3)), rel=1e-9)
    got = sorted(map(tuple, np.round(res.best_pair.contacts_mm, 9)))
    assert got in ([(0.0, 24.0), (48.0, 24.0)], [(24.0, 0.0), (24.0, 48.0)])
    assert res.samples.dropped == 4  # the four corners: no defined normal


def test_hexagon_best_pair_joins_two_opposite_face_centres() -> None:
    r = 30.0
    (res,) = baseline_objects([hexagon(r)], CFG, spacing_mm=3.0)  # samples on face centres
    assert res.best_pair is not None and res.best_triplet is not None
    apothem = r * math.cos(math.pi / 6)
    assert res.best_pair.epsilon == pytest.approx(
        antipodal_epsilon(apothem, 2 * math.sqrt(5 / 24) * r), rel=1e-9)
    assert np.linalg.norm(res.best_pair.contacts_mm, axis=1) == pytest.approx([apothem] * 2)
    assert res.pairs_fc < res.pairs_tested and res.triplets_fc < res.triplets_possible

"""Refined contacts (planner.contacts = "refined"): never below the focus contacts' epsilon,
always in force closure on the true polygon, and as good as an exhaustive search over the
contour on exact polygons (2 mm spacing, exact normals), the hand's own contacts included."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers.random_polygons import CENTER, polygons, touching, true_normals
from helpers.shapes import ngon
from hypothesis import HealthCheck, given, settings

from graspd.bench.metrics import configuration_epsilons
from graspd.calibration import Calibration
from graspd.config import Config
from graspd.plan import Pair, Plan, Triplet
from graspd.planner import forceclosure
from graspd.planner.baseline import ContactSamples, brute_force
from graspd.planner.geometry import closure_scale, region_arrays, verified_epsilon
from graspd.planner.pipeline import plan_image
from graspd.samples import load_sample
from graspd.vision.render import render_polygons, signed_area

MM_PER_PX = 0.3
MU = math.tan(math.radians(Config().planner.beta_deg))


def config(contacts: str, mm_per_px: float = MM_PER_PX) -> Config:
    cfg = Config()
    return dataclasses.replace(
        cfg, calibration=dataclasses.replace(cfg.calibration, mm_per_px=mm_per_px),
        planner=dataclasses.replace(cfg.planner, contacts=contacts))


def plan_polygon(poly: np.ndarray, contacts: str) -> Plan:
    img = render_polygons([[poly]], Calibration.from_scale(MM_PER_PX), 640, 480)
    return plan_image(img, config(contacts))


def closes(contacts: np.ndarray, normals: np.ndarray) -> bool:
    return bool(forceclosure.epsilon(contacts[None], normals[None], MU, CENTER, 30.0)[0]
                > forceclosure.MIN_EPSILON)


def touches_closed(poly: np.ndarray, plan: Plan, grasp: Pair | Triplet) -> bool:
    """Whether ``grasp`` is in force closure where it touches ``poly`` (``touching``)."""
    regions = {r.id: r for r in plan.regions}
    return closes(*touching(poly, grasp.contacts_mm, [regions[r] for r in grasp.regions]))


def test_refinement_never_lowers_epsilon_and_stays_force_closure() -> None:
    moved: list[int] = []  # grasps whose contacts refinement moved, per example

    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow],
              database=None)
    @given(polygons())
    def each(poly: np.ndarray) -> None:
        focus, refined = plan_polygon(poly, "focus"), plan_polygon(poly, "refined")
        # Refinement moves contacts within the same regions: the same grasps, one for one.
        assert [p.regions for p in refined.pairs] == [p.regions for p in focus.pairs]
        assert [t.regions for t in refined.triplets] == [t.regions for t in focus.triplets]
        n = 0
        for a, b in zip(focus.pairs + focus.triplets, refined.pairs + refined.triplets,
                        strict=True):
            assert b.epsilon >= a.epsilon
            assert touches_closed(poly, refined, b), (b, poly.tolist())
            n += not np.allclose(a.contacts_mm, b.contacts_mm)
        # And every usable configuration's own contacts (two fingers on one face included).
        for c in refined.configurations:
            if c.feasible and c.reachable:
                assert closes(c.contacts_mm, true_normals(poly, c.contacts_mm)), (c, poly)
        moved.append(n)

    each()
    assert sum(m > 0 for m in moved) >= len(moved) // 4, moved  # refinement did something


# -- against an exhaustive search on exact polygons -----------------------------------------

def centred(points: list[list[float]]) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    p = p - (p.min(axis=0) + p.max(axis=0)) / 2 + CENTER
    return p if signed_area(p) > 0 else p[::-1]


SHAPES = {
    "L": centred([[0, 0], [120, 0], [120, 40], [40, 40], [40, 110], [0, 110]]),
    "T": centred([[0, 0], [130, 0], [130, 35], [82, 35], [82, 115], [48, 115], [48, 35],
                  [0, 35]]),
    "cross": centred([[40, 0], [80, 0], [80, 40], [120, 40], [120, 80], [80, 80], [80, 120],
                      [40, 120], [40, 80], [0, 80], [0, 40], [40, 40]]),
    "pentagon": ngon(5, 60.0, tuple(CENTER), 17.0),
    "hexagon": ngon(6, 60.0, tuple(CENTER), 6.0),
    "rectangle": centred([[0, 0], [150, 0], [150, 60], [0, 60]]),
    "triangle": ngon(3, 65.0, tuple(CENTER), 11.0),
}
SPACING_MM = 2.0


def edge_samples(poly: np.ndarray) -> ContactSamples:
    """Points every 2 mm along each edge (from 1 mm off its vertices), the edge's normal."""
    pts, nrm = [], []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        length = float(np.hypot(*(b - a)))
        t = (b - a) / length
        s = np.arange(1.0, length - 1.0 + 1e-9, SPACING_MM)
        pts.append(a + s[:, None] * t)
        nrm.append(np.tile([-t[1], t[0]], (len(s), 1)))
    p = np.concatenate(pts)
    return ContactSamples(p, np.concatenate(nrm), np.zeros(len(p), dtype=np.intp), 0)


@pytest.mark.slow  # registered on main (pyproject markers); ~1-2 s a shape, the exhaustive part
@pytest.mark.parametrize("name", list(SHAPES))
def test_refined_grasps_reach_the_exhaustive_best_on_exact_polygons(name: str) -> None:
    poly = SHAPES[name]
    plan = plan_polygon(poly, "refined")
    cfg = config("refined")
    exhaustive = brute_force(plan.objects[0], edge_samples(poly), MU,
                             span_margin_deg=cfg.planner.span_margin_deg)
    best_pair = max((p.epsilon for p in plan.pairs), default=0.0)
    best_triplet = max((t.epsilon for t in plan.triplets), default=0.0)
    best_hand = max(configuration_epsilons(plan, cfg), default=0.0)
    # Like for like: the region pairs against every pair of points, the region triplets
    # against every triplet of points whose normals positively span the plane.
    if exhaustive.best_pair is not None:
        assert best_pair >= 0.9 * exhaustive.best_pair.epsilon
    if exhaustive.best_spanning_triplet is not None:
        assert best_triplet >= 0.9 * exhaustive.best_spanning_triplet.epsilon
    # Everything, the hand's own contacts (two fingers on one face) included.
    best = max(best_pair, best_triplet, best_hand)
    assert exhaustive.best_triplet is not None
    if name != "cross":
        assert best >= 0.9 * exhaustive.best_epsilon, (best, exhaustive.best_epsilon)
        return
    # The cross's best grasps press two fingers on one 40 mm arm end and one opposite: no
    # region triplet (its four normals never span with the margin), and a face too short
    # for the Barrett Hand's two fingertips a wrist width apart; the pairs are its best.
    b = Config().barrett
    assert max(r.length_mm for r in plan.regions) < b.wrist_width_mm + 2 * b.fingertip_radius_mm
    assert not plan.triplets and exhaustive.best_spanning_triplet is None
    assert best == best_pair < 0.9 * exhaustive.best_epsilon


def test_two_fingers_on_one_face_of_the_l_shape() -> None:
    """On the L the best configuration is a face tripod: F1 and F2 on one face more than a
    wrist width apart with a small spread, the thumb on the pair's other region, and its
    epsilon at those three contacts (true normals) above the virtual finger's."""
    poly = SHAPES["L"]
    cfg = config("refined")
    plan = plan_polygon(poly, "refined")
    eps = configuration_epsilons(plan, cfg)
    usable = [c for c in plan.configurations if c.feasible and c.reachable]
    best = usable[int(np.argmax(eps))]
    assert best.source == "pair" and best.spread_deg > 0
    f1, f2 = best.contacts_mm[:2]
    assert np.hypot(*(f1 - f2)) > cfg.barrett.wrist_width_mm
    normals = true_normals(poly, best.contacts_mm)
    assert np.allclose(normals[0], normals[1])  # one face
    pair = plan.pairs[best.index]  # the thumb slid along the pair's thumb region
    assert np.allclose(normals[2], true_normals(poly, pair.contacts_mm[best.thumb:][:1])[0])
    exact = forceclosure.epsilon(best.contacts_mm[None], normals[None], MU,
                                 *closure_scale(plan.objects[0]))[0]
    assert exact == pytest.approx(max(eps), rel=0.02)
    focus = plan_polygon(poly, "focus")
    assert max(eps) > max(configuration_epsilons(focus, config("focus"))) + 0.02


# -- each refined grasp against every point of its own regions ------------------------------

@pytest.mark.parametrize("sample", ["nut", "ponce", "rabbit", "hexagon"])
def test_refined_grasp_is_near_the_best_of_its_regions(sample: str) -> None:
    """Each refined pair, and the best refined triplet, against every placement of its
    contacts 2 mm apart on its own regions (within the margin) that passes the same robust
    test: the search space the refinement claims to cover."""
    image, mm_per_px = load_sample(sample)
    cfg = config("refined", mm_per_px)
    plan = plan_image(image, cfg)
    checked = 0
    for obj in plan.objects:
        regs = [r for r in plan.regions if r.object == obj.id]
        row = {r.id: i for i, r in enumerate(regs)}
        g = region_arrays(regs)
        grasps = [p for p in plan.pairs if p.object == obj.id]
        trips = [t for t in plan.triplets if t.object == obj.id]
        grasps += sorted(trips, key=lambda t: -t.epsilon)[:1]
        for grasp in grasps:
            idx = np.array([row[r] for r in grasp.regions])
            axes = [np.arange(cfg.planner.refine_margin_mm,
                              g.length[i] - cfg.planner.refine_margin_mm + 1e-9, SPACING_MM)
                    for i in idx]
            u = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(idx))
            rows = np.broadcast_to(idx, u.shape)
            c = g.start[rows] + u[..., None] * g.direction[rows]
            eps = verified_epsilon(c, g.normal[rows], g.normal_error_at(rows, u), obj,
                                   cfg.planner)
            assert grasp.epsilon >= 0.9 * eps.max(), (sample, grasp.regions)
            checked += 1
    assert checked > 0

"""Barrett Hand kinematics: forward/inverse round trips, virtual finger, known shapes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers.kernels import sample_config
from helpers.shapes import (
    centre_of,
    edge_regions,
    make_object,
    pair_on,
    regular_polygon,
    triplet_on,
)

from graspd.config import Config, PlannerConfig, load_config
from graspd.plan import Configuration, Triplet
from graspd.planner.configure import configure
from graspd.planner.hands import BarrettHand, Reason, Scene, make_hand
from graspd.planner.hands.barrett import configuration_focus, forward, solve_tripod
from graspd.planner.pipeline import plan_image
from graspd.planner.quality import criteria, desired_directions
from graspd.samples import SAMPLES

W = 50.0


# The paper's hand step: the virtual finger only (refined contacts add two-on-one-face tripods).
FOCUS = Config(planner=PlannerConfig(contacts="focus"))


def _angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_forward_model_matches_design_table() -> None:
    # theta = 90 deg: u = +y, v = -x (table frame, y down). phi = 90: F1, F2 face each other.
    c, k = forward(np.array([10.0, 20.0]), 90.0, 90.0, np.array([60.0, 70.0, 80.0]), W)
    np.testing.assert_allclose(c[0], [10 - 25 - 60, 20], atol=1e-12)  # F1 along +v
    np.testing.assert_allclose(c[1], [10 + 25 + 70, 20], atol=1e-12)  # F2 along -v
    np.testing.assert_allclose(c[2], [10, 20 - 80], atol=1e-12)  # thumb along -u
    np.testing.assert_allclose(k[2], [0, -1], atol=1e-12)
    # The finger lines cross the thumb axis at X = C - (w/2) cot(phi) u.
    X = configuration_focus(np.array([0.0, 0.0]), 30.0, 40.0, W)
    c, k = forward(np.zeros(2), 30.0, 40.0, np.array([90.0, 90.0, 90.0]), W)
    for f in (0, 1):
        pivot = c[f] - 90.0 * k[f]
        along = X - pivot
        assert abs(along[0] * k[f][1] - along[1] * k[f][0]) < 1e-9


def test_inverse_kinematics_round_trip() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        C = rng.uniform(-200, 200, 2)
        theta = rng.uniform(-180, 180)
        phi = rng.uniform(3, 177)
        d = rng.uniform(55, 155, 3)
        c, _ = forward(C, theta, phi, d, W)
        tp = solve_tripod(c[2:3], c[0:1], c[1:2], np.radians([theta]), W)
        assert tp.a_is_f1[0]
        assert math.degrees(tp.phi[0]) == pytest.approx(phi, abs=1e-6)
        np.testing.assert_allclose(tp.d[0], d, atol=1e-6)
        np.testing.assert_allclose(tp.wrist[0], C, atol=1e-6)
        np.testing.assert_allclose(tp.focus[0], configuration_focus(C, theta, phi, W), atol=1e-6)
        # The finger order does not matter: the +v contact takes F1.
        tp2 = solve_tripod(c[2:3], c[1:2], c[0:1], np.radians([theta]), W)
        assert not tp2.a_is_f1[0]
        np.testing.assert_allclose(tp2.d[0], d, atol=1e-6)


def test_wrist_search_recovers_the_orientation_where_q_vanishes() -> None:
    # Equal extensions, desired forces through the configuration focus, centroid there too:
    # Q = 0 only at the true orientation, so the search must find it (and CD is 0 there).
    rng = np.random.default_rng(11)
    hand = BarrettHand(Config().barrett)
    trips, truth, objects = [], [], {}
    for i in range(40):
        C = rng.uniform(-100, 100, 2)
        theta, phi, d = rng.uniform(-180, 180), rng.uniform(30, 150), rng.uniform(60, 150)
        c, _ = forward(C, theta, phi, np.array([d, d, d]), W)
        X = configuration_focus(C, theta, phi, W)
        objects[i] = make_object(regular_polygon(8, 300.0, (X[0], X[1])), object_id=i)
        perm = rng.permutation(3)
        trips.append((i, Triplet(i, (0, 1, 2), c[perm], X, 1.0)))
        truth.append((C, theta, phi, d, int(np.nonzero(perm == 2)[0][0])))
    scene = Scene({r.id: r for r in edge_regions(objects[0])}, objects, 15.0,
                  forces_in_cones=False)
    grasps, _ = hand.from_triplets(trips, scene)
    checked = 0
    for g in grasps:
        C, theta, phi, d, thumb = truth[g.index]
        if g.thumb != thumb:
            continue
        checked += 1
        assert g.feasible
        assert _angle_diff_deg(g.theta_deg, theta) < 1e-6
        assert g.spread_deg == pytest.approx(phi, abs=1e-6)
        np.testing.assert_allclose(g.extensions_mm, [d, d, d], atol=1e-6)
        np.testing.assert_allclose(g.wrist_mm, C, atol=1e-6)
        np.testing.assert_allclose(g.focus_mm, objects[g.index].centroid_mm, atol=1e-6)
    assert checked == 40


def test_box_gives_a_spread_zero_virtual_finger_grasp() -> None:
    box = make_object(np.array([[0, 0], [150, 0], [150, 140], [0, 140]], float))
    regions = edge_regions(box)  # 0: top face y=0, 2: bottom face y=140
    pair = pair_on(box, regions[0], regions[2])
    confs, rejected = configure([box], regions, [pair], [], FOCUS)
    assert len(confs) == 2 and not rejected
    for c in confs:
        assert c.spread_deg == 0.0
        np.testing.assert_allclose(c.extensions_mm, [70, 70, 70], atol=1e-9)
        assert (c.wrist_x_mm, c.wrist_y_mm) == pytest.approx((75, 70))
        assert _angle_diff_deg(abs(c.theta_deg), 90) < 1e-9
        thumb_contact = pair.contacts_mm[c.thumb]
        np.testing.assert_allclose(c.contacts_mm[2], thumb_contact)
        # F1 and F2 straddle the other contact at +-w/2 on its face.
        other = pair.contacts_mm[1 - c.thumb]
        np.testing.assert_allclose(sorted(c.contacts_mm[:2, 0]), [other[0] - 25, other[0] + 25])
        np.testing.assert_allclose(c.contacts_mm[:2, 1], [other[1]] * 2)
        assert abs(c.FL) < 1e-12 and abs(c.FE) < 1e-12
        assert abs(c.CD) < 1e-9  # the grip centre is the box centre
    assert [c.rank for c in confs] == [1, 2]


def test_virtual_finger_needs_room_on_its_region() -> None:
    # A T-ish notch: the pair's lower region is only 40 mm long, less than w + 2 tip radii.
    poly = np.array([[0, 0], [150, 0], [150, 100], [95, 100], [95, 120], [55, 120],
                     [55, 100], [0, 100]], float)
    obj = make_object(poly)
    regions = edge_regions(obj)  # 0: y=0 face (150 long), 4: y=120 face (40 long)
    pair = pair_on(obj, regions[0], regions[4], cb=np.array([75.0, 120.0]),
                   ca=np.array([75.0, 0.0]))
    confs, rejected = configure([obj], regions, [pair], [], Config(), keep_all=True)
    by_thumb = {c.thumb: c for c in confs}
    assert by_thumb[0].reason == Reason.NO_ROOM and not by_thumb[0].feasible
    assert by_thumb[1].feasible  # thumb on the short face, F1 and F2 on the long one
    assert rejected[Reason.NO_ROOM] == 1


def test_hexagon_alternate_faces_give_a_sixty_degree_tripod() -> None:
    hexagon = make_object(regular_polygon(6, 100.0, (300.0, 300.0)))
    regions = edge_regions(hexagon)
    chosen = (regions[0], regions[2], regions[4])
    contacts = np.stack([centre_of(r) for r in chosen])
    trip = triplet_on(hexagon, chosen, contacts, np.array(hexagon.centroid_mm))
    confs, _ = configure([hexagon], regions, [], [trip], Config())
    assert len(confs) == 3  # each face may take the thumb
    for c in confs:
        assert c.spread_deg == pytest.approx(60, abs=2.0)
        assert c.extensions_mm[0] == pytest.approx(c.extensions_mm[1], abs=1e-6)
        # Geometry, not error: at phi = 60 with X on the centre, d3 - d1 = (w/2) sqrt(3).
        assert c.extensions_mm[2] - c.extensions_mm[0] == pytest.approx(25 * math.sqrt(3), abs=3)
        assert c.Q < 0.5
    # With a negligible wrist width the three extensions become equal: FE ~ 0.
    narrow = load_config(overrides={"barrett.wrist_width_mm": 1.0})
    confs, _ = configure([hexagon], regions, [], [trip], narrow)
    for c in confs:
        assert c.spread_deg == pytest.approx(60, abs=0.5)
        assert c.FE / 101.0**2 < 1e-3
        assert c.CD < 1.0


def test_small_objects_get_no_configuration_and_the_reason() -> None:
    nut = make_object(regular_polygon(6, 12.0))
    regions = edge_regions(nut)
    chosen = (regions[0], regions[2], regions[4])
    trip = triplet_on(nut, chosen, np.stack([centre_of(r) for r in chosen]),
                      np.array(nut.centroid_mm))
    pair = pair_on(nut, regions[0], regions[3])
    confs, rejected = configure([nut], regions, [pair], [trip], Config())
    assert confs == []
    # The tripod's fingers cannot reach in that far; a 14 mm face cannot hold F1 and F2.
    assert rejected == {Reason.EXTENSION_LOW: 3, Reason.NO_ROOM: 2}


def test_a_narrow_feasible_orientation_interval_is_found() -> None:
    # d1 and d3 sit 0.1 mm inside their bounds, so the feasible orientations are a sliver far
    # below the 1 degree grid step, centred between two grid points: no grid point is feasible.
    cfg = load_config(overrides={"barrett.extension_min_mm": 94.9,
                                 "barrett.extension_max_mm": 105.1})
    step = math.radians(cfg.barrett.theta_step_deg)
    theta = math.degrees(-math.pi + 137.5 * step)
    C = np.array([0.0, 0.0])
    d = np.array([95.0, 100.0, 105.0])
    c, _ = forward(C, theta, 60.0, d, W)
    trip = Triplet(0, (0, 1, 2), c, configuration_focus(C, theta, 60.0, W), 1.0)
    obj = make_object(regular_polygon(8, 400.0))
    scene = Scene({r.id: r for r in edge_regions(obj)}, {0: obj}, 15.0, forces_in_cones=False)

    def feasible(thetas: np.ndarray) -> np.ndarray:
        n = thetas.size
        tp = solve_tripod(np.repeat(c[2:3], n, 0), np.repeat(c[0:1], n, 0),
                          np.repeat(c[1:2], n, 0), thetas, W)
        return np.all((tp.d >= 94.9) & (tp.d <= 105.1), axis=1)

    # The premise, checked by dense sampling: the interval is narrow and the grid misses it.
    fine = math.radians(theta) + np.radians(np.linspace(-1, 1, 20001))
    width_deg = feasible(fine).sum() * 2 / 20000
    assert 0 < width_deg < 0.5
    assert not np.any(feasible(-math.pi + step * np.arange(round(2 * math.pi / step))))
    grasps, _ = make_hand(cfg).from_triplets([(0, trip)], scene)
    g = next(g for g in grasps if g.thumb == 2)
    assert g.feasible
    assert _angle_diff_deg(g.theta_deg, theta) < width_deg
    assert np.all((g.extensions_mm >= 94.9) & (g.extensions_mm <= 105.1))


def test_wrist_search_matches_dense_brute_force() -> None:
    # Generic (not isosceles) triplets: the search's Q is the minimum over a dense grid.
    rng = np.random.default_rng(5)
    cfg = Config()
    hand = BarrettHand(cfg.barrett)
    obj = make_object(regular_polygon(7, 110.0))
    regions = edge_regions(obj)
    scene = Scene({r.id: r for r in regions}, {0: obj}, cfg.planner.beta_deg,
                  forces_in_cones=False)
    norms = scene.norms(0, cfg.barrett.eta_mm)
    dense = np.radians(np.linspace(-180, 180, 72001))
    compared = 0
    for _ in range(6):
        f1, f2, f3 = sorted(int(f) for f in rng.choice(7, 3, replace=False))
        chosen = (regions[f1], regions[f2], regions[f3])
        contacts = np.stack([r.start_mm + rng.uniform(0.2, 0.8) * (r.end_mm - r.start_mm)
                             for r in chosen])
        trip = triplet_on(obj, chosen, contacts, contacts.mean(axis=0))
        grasps, _ = hand.from_triplets([(0, trip)], scene)
        desired = desired_directions(trip)
        for thumb in range(3):
            ia, ib = (i for i in range(3) if i != thumb)
            n = dense.size
            tp = solve_tripod(np.repeat(contacts[thumb:thumb + 1], n, 0),
                              np.repeat(contacts[ia:ia + 1], n, 0),
                              np.repeat(contacts[ib:ib + 1], n, 0), dense, W)
            src = np.stack([np.where(tp.a_is_f1, ia, ib), np.where(tp.a_is_f1, ib, ia),
                            np.full(n, thumb)], axis=1)
            with np.errstate(invalid="ignore"):
                fl, fe, cd = criteria(-tp.closing(), desired[src], tp.d, tp.focus,
                                      np.array(obj.centroid_mm))
            q = norms.q(fl, fe, cd)
            lo, hi = cfg.barrett.extension_min_mm, cfg.barrett.extension_max_mm
            ok = ((tp.side_mm > 0) & np.all((tp.d >= lo) & (tp.d <= hi), axis=1)
                  & np.isfinite(q))
            g = [g for g in grasps if g.thumb == thumb and g.feasible]
            for found in g:  # whatever it finds is a true solution within the bounds
                c, _ = forward(found.wrist_mm, found.theta_deg, found.spread_deg,
                               found.extensions_mm, W)
                np.testing.assert_allclose(c, found.contacts_mm, atol=1e-6)
                assert np.all((found.extensions_mm >= lo) & (found.extensions_mm <= hi))
            if not ok.any():  # none on the dense grid: at most a sliver finer than it
                continue
            assert len(g) == 1
            gq = norms.q(*criteria(-g[0].closing, desired[list(g[0].finger_source)],
                                   g[0].extensions_mm, g[0].focus_mm,
                                   np.array(obj.centroid_mm)))
            assert gq <= q[ok].min() + 1e-9
            compared += 1
    assert compared >= 6  # of the 18 triplet-thumb cases, not all skipped as infeasible


def test_friction_cone_bound_discards_spread_out_pushes() -> None:
    # With long minimum extensions an 80 mm hexagon is only "feasible" by the paper's bounds
    # with the fingers spread near 180 degrees, all pushing one way; the cone bound drops it.
    hexagon = make_object(regular_polygon(6, 40.0, (200.0, 200.0)))
    regions = edge_regions(hexagon)
    chosen = (regions[0], regions[2], regions[4])
    trip = triplet_on(hexagon, chosen, np.stack([centre_of(r) for r in chosen]),
                      np.array(hexagon.centroid_mm))
    paper = load_config(overrides={"barrett.extension_min_mm": 55.0,
                                   "hand_model.forces_in_cones": False})
    confs, _ = configure([hexagon], regions, [], [trip], paper)
    assert confs and all(c.spread_deg > 150 and c.FL > 3 for c in confs)
    strict = load_config(overrides={"barrett.extension_min_mm": 55.0})
    confs, rejected = configure([hexagon], regions, [], [trip], strict)
    assert confs == [] and sum(rejected.values()) == 3


def test_configurations_are_the_dataclass_ones() -> None:
    """configure builds Configurations without their __init__: each holds exactly the
    fields the dataclass constructor sets (none left to a class default), on every sample,
    discarded configurations too."""
    names = [f.name for f in dataclasses.fields(Configuration)]
    seen = 0
    for sample in SAMPLES:
        image, cfg = sample_config(sample, Config())
        for c in plan_image(image, cfg, keep_all=True).configurations:
            ref = Configuration(**{n: getattr(c, n) for n in names})
            assert list(vars(c)) == list(vars(ref)) == names
            seen += 1
    assert seen > 100

"""Positioning tolerance: exact on known geometry, and checked against direct shifting."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.shapes import edge_regions, make_object, pair_on, regular_polygon, triplet_on

from graspd.config import load_config
from graspd.plan import Region, SceneObject
from graspd.planner.configure import configure
from graspd.planner.forceclosure import epsilon
from graspd.planner.hands import Grasp
from graspd.planner.hands.barrett import forward
from graspd.planner.tolerance import positioning_tolerance

JAW = {"hand_model.kind": "parallel_jaw"}


def test_tolerance_grows_with_region_length() -> None:
    # Jaws squeeze across a 50 mm wide bar at the middle of its two L long faces: sliding
    # along the faces, a jaw leaves its region after L/2; across, it just closes more or less.
    cfg = load_config(overrides=JAW)
    got = []
    for length in (20.0, 30.0, 40.0, 100.0):
        bar = make_object(np.array([[0, 0], [50, 0], [50, length], [0, length]], float))
        regions = edge_regions(bar)
        confs, _ = configure([bar], regions, [pair_on(bar, regions[1], regions[3])], [], cfg)
        got.append(confs[0].tolerance_mm)
    np.testing.assert_allclose(got, [10.0, 15.0, 20.0, cfg.hand_model.tolerance_max_mm])


def test_tolerance_is_zero_with_a_finger_at_a_region_end() -> None:
    bar = make_object(np.array([[0, 0], [50, 0], [50, 40], [0, 40]], float))
    regions = edge_regions(bar)
    by_id = {r.id: r for r in regions}
    u = np.array([-1.0, 0.0])  # from the x=50 face toward the x=0 face
    for y, expected in ((40.0, 0.0), (30.0, 10.0)):
        contacts = np.array([[50.0, y], [0.0, y]])
        g = Grasp(object=0, source="pair", index=0, thumb=0, spread_deg=0.0,
                  extensions_mm=np.array([25.0, 25.0]), wrist_mm=contacts.mean(axis=0),
                  theta_deg=180.0, contacts_mm=contacts, closing=np.stack([-u, u]),
                  focus_mm=contacts.mean(axis=0), finger_regions=(1, 3), finger_source=(0, 1))
        tol = positioning_tolerance([g], by_id, {0: bar}, 15.0, 16, 30.0, 0.01)
        assert tol[0] == pytest.approx(expected, abs=1e-9)


def _holds(conf_contacts: np.ndarray, closing: np.ndarray, regions: list[Region],
           obj: SceneObject, shift: np.ndarray) -> bool:
    """Independent check: shift the palm, land each finger on its region, test closure."""
    hits = []
    for c, k, r in zip(conf_contacts, closing, regions, strict=True):
        seg = r.end_mm - r.start_mm
        # c + shift + mu k = start + lam seg / |seg|
        A = np.column_stack([seg / np.linalg.norm(seg), -k])
        lam, _ = np.linalg.solve(A, c + shift - r.start_mm)
        if not 0 <= lam <= r.length_mm:
            return False
        hits.append(r.start_mm + lam * seg / np.linalg.norm(seg))
    n = np.stack([r.normal for r in regions])
    return bool(epsilon(np.array(hits)[None], n[None], math.tan(math.radians(15)),
                        np.asarray(obj.centroid_mm), float(np.mean(obj.semi_axes_mm)))[0] > 1e-9)


def test_force_closure_limited_tolerance_matches_direct_shifting() -> None:
    cfg = load_config(overrides={"hand_model.tolerance_max_mm": 200.0})
    hexagon = make_object(regular_polygon(6, 100.0, (300.0, 300.0)))
    regions = edge_regions(hexagon)
    chosen = (regions[0], regions[2], regions[4])
    contacts = np.stack([r.start_mm + 0.3 * (r.end_mm - r.start_mm) for r in chosen])
    trip = triplet_on(hexagon, chosen, contacts, contacts.mean(axis=0))
    assert trip.epsilon > 0
    confs, _ = configure([hexagon], regions, [], [trip], cfg)
    assert len(confs) == 3  # each face may take the thumb (200 mm across flats: it fits)
    by_id = {r.id: r for r in regions}
    for c in confs:
        tol = c.tolerance_mm
        assert 1.0 < tol < 200.0
        _, k = forward(np.array([c.wrist_x_mm, c.wrist_y_mm]), c.theta_deg, c.spread_deg,
                       np.array(c.extensions_mm), cfg.barrett.wrist_width_mm)
        src = trip.regions
        fr = [by_id[src[int(np.argmin(np.linalg.norm(contacts - p, axis=1)))]]
              for p in c.contacts_mm]
        ang = 2 * np.pi * np.arange(16) / 16
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        assert all(_holds(c.contacts_mm, k, fr, hexagon, (tol - 0.05) * d) for d in dirs)
        assert not all(_holds(c.contacts_mm, k, fr, hexagon, (tol + 0.05) * d) for d in dirs)

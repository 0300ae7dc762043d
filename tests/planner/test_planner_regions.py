"""Grasp regions on shapes with known answers."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest
from helpers.shapes import make_object, ngon, rectangle, transform

from graspd.config import PlannerConfig
from graspd.plan import Region
from graspd.planner.geometry import region_arrays
from graspd.planner.regions import find_regions, find_regions_all

CFG = PlannerConfig()
CENTER = np.array([100.0, 100.0])


def edge_of(r: Region, poly: np.ndarray) -> int:
    """The polygon edge whose line the region lies on (closest midpoint distance)."""
    mid = (r.start_mm + r.end_mm) / 2
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", mid - a, d) / np.einsum("ij,ij->i", d, d), 0, 1)
    return int(np.argmin(np.hypot(*(a + t[:, None] * d - mid).T)))


def test_hexagon_faces_are_six_regions_with_inward_normals() -> None:
    hexagon = ngon(6, 40)
    regions = find_regions(make_object(hexagon, step_mm=0.2), CFG)
    assert len(regions) == 6
    assert sorted(edge_of(r, hexagon) for r in regions) == list(range(6))
    side = 40.0
    for r in regions:
        # Corners excluded: shorter than the face, but most of it.
        assert side - 4 * CFG.k_mm < r.length_mm < side
        mid = (r.start_mm + r.end_mm) / 2
        to_center = (CENTER - mid) / np.linalg.norm(CENTER - mid)
        assert np.dot(r.normal, to_center) == pytest.approx(1.0, abs=1e-6)
        assert np.linalg.norm(r.normal) == pytest.approx(1.0)
        # Straight faces: the contour normal never strays from the region's.
        assert max(r.normal_error_deg) < 0.5


def test_region_across_the_contour_start_is_joined() -> None:
    # Start the contour in the middle of an edge: that edge must still be one region.
    sq = rectangle(40, 40)
    mid_start = np.vstack([[(sq[0] + sq[1]) / 2], sq[1:], sq[:1]])
    regions = find_regions(make_object(mid_start, step_mm=0.2), CFG)
    assert len(regions) == 4
    lengths = sorted(r.length_mm for r in regions)
    assert lengths[-1] - lengths[0] < 1.0


def test_disk_gives_many_short_regions() -> None:
    r_mm = 40.0
    regions = find_regions(make_object(ngon(720, r_mm), step_mm=0.2), CFG)
    expected = math.ceil(360 / CFG.max_turn_deg)
    assert len(regions) == expected
    arc = 2 * math.pi * r_mm / expected
    for r in regions:
        assert r.length_mm == pytest.approx(2 * r_mm * math.sin(math.pi / expected), rel=0.05)
        assert r.length_mm < arc
        # The normal error grows toward the ends, up to half the region's turn; in the
        # middle it is the arc's turn over a bin plus the one-sided chords' k / 2R.
        e = r.normal_error_deg
        assert max(e[0], e[-1]) > 0.5 * (180 / expected)
        assert min(e) < 2.0 + math.degrees(CFG.k_mm / (2 * r_mm))


def test_a_lower_turn_limit_gives_more_regions() -> None:
    cfg = dataclasses.replace(CFG, max_turn_deg=20.0)
    assert len(find_regions(make_object(ngon(720, 40.0), step_mm=0.2), cfg)) == 18


def test_small_circle_is_too_curved() -> None:
    rej: Counter[str] = Counter()
    # Bending on a circle of radius R is about k/R radians: above alpha for R = 4 mm.
    assert find_regions(make_object(ngon(360, 4.0), step_mm=0.2), CFG, rejections=rej) == []
    assert rej["contour has no flat stretch"] == 1


def test_short_faces_are_dropped_and_counted() -> None:
    rej: Counter[str] = Counter()
    regions = find_regions(make_object(rectangle(60, 6), step_mm=0.2), CFG, rejections=rej)
    assert len(regions) == 2  # the 6 mm ends lose 2 k to their corners: below 5 mm
    assert rej["shorter than min_region_mm"] == 2


def test_hole_regions_point_away_from_the_hole() -> None:
    obj = make_object(ngon(6, 60), (ngon(720, 25),), step_mm=0.2)
    regions = find_regions(obj, CFG)
    hole = [r for r in regions if r.contour == 1]
    assert len(hole) == math.ceil(360 / CFG.max_turn_deg)
    for r in hole:
        mid = (r.start_mm + r.end_mm) / 2
        assert np.dot(r.normal, mid - CENTER) > 0.99 * np.linalg.norm(mid - CENTER)


def test_ids_are_unique_and_consecutive_across_objects() -> None:
    a = make_object(ngon(6, 40), object_id=0, step_mm=0.2)
    b = make_object(rectangle(40, 20, (300, 100)), object_id=1, step_mm=0.2)
    per = find_regions_all([a, b], CFG, first_id=5)
    ids = [r.id for regions in per.values() for r in regions]
    assert ids == list(range(5, 5 + 10))
    assert {r.object for r in per[1]} == {1}


def test_max_regions_keeps_the_longest() -> None:
    rej: Counter[str] = Counter()
    cfg = dataclasses.replace(CFG, max_regions=3)
    regions = find_regions(make_object(rectangle(60, 30), step_mm=0.2), cfg, rejections=rej)
    assert len(regions) == 3
    assert rej["over max_regions"] == 1
    assert sum(r.length_mm > 40 for r in regions) == 2


@pytest.mark.parametrize(("angle", "scale"), [(23.0, 1.0), (-71.0, 2.5), (140.0, 0.6)])
def test_regions_move_with_the_object(angle: float, scale: float) -> None:
    base = ngon(5, 40)
    moved = transform(base, angle, (37.0, -12.0), scale)
    cfg = dataclasses.replace(CFG, k_mm=CFG.k_mm * scale, resample_mm=CFG.resample_mm * scale,
                              min_region_mm=CFG.min_region_mm * scale)
    r0 = find_regions(make_object(base, step_mm=0.2), CFG)
    r1 = find_regions(make_object(moved, step_mm=0.2 * scale), cfg)
    assert len(r0) == len(r1) == 5
    for a in r0:
        mid = transform(((a.start_mm + a.end_mm) / 2)[None], angle, (37.0, -12.0), scale)[0]
        b = min(r1, key=lambda r: float(np.linalg.norm((r.start_mm + r.end_mm) / 2 - mid)))
        assert np.linalg.norm((b.start_mm + b.end_mm) / 2 - mid) < 0.5 * scale
        assert b.length_mm == pytest.approx(a.length_mm * scale, abs=0.6 * scale)
        rot = math.radians(angle)
        n = [math.cos(rot) * a.normal[0] - math.sin(rot) * a.normal[1],
             math.sin(rot) * a.normal[0] + math.cos(rot) * a.normal[1]]
        assert np.dot(b.normal, n) == pytest.approx(1.0, abs=1e-4)


def test_an_s_bend_is_cut_until_every_piece_is_straight_enough() -> None:
    # A slab whose top is two periods of a gentle sine: flat everywhere by the bending
    # threshold, but the tangent swings +-23 degrees, back and forth (an S-bend).
    x = np.linspace(0.0, 120.0, 600)
    top = np.stack([x[::-1] + 40, 100 - 4 * np.sin(2 * np.pi * x[::-1] / 60)], axis=1)
    slab = np.vstack([[[40.0, 140.0], [160.0, 140.0]], top])
    regions = find_regions(make_object(slab, step_mm=0.2), CFG)
    wavy = [r for r in regions if max(r.start_mm[1], r.end_mm[1]) < 110]
    assert len(wavy) >= 4
    for r in wavy:
        # Every piece stays within the turn limit (its normals within it of the segment's).
        assert max(r.normal_error_deg) <= CFG.max_turn_deg


def test_the_normal_error_bounds_a_corner_inside_a_short_region() -> None:
    # A square with one corner cut by a chamfer 11 mm long that bends by 12 degrees at its
    # middle (below alpha_deg: one region across the bend). Near the bend a chord centred on
    # a sample averages the two edges; the bound must still cover each edge's deviation.
    bend_deg = 12.0
    p, q = np.array([50.0, 42.0]), np.array([42.0, 50.0])
    half = np.linalg.norm(q - p) / 2
    out = np.array([1.0, 1.0]) / math.sqrt(2)
    v = (p + q) / 2 + out * half * math.tan(math.radians(bend_deg / 2))
    poly = CENTER - 25 + np.array([[0.0, 0.0], [50.0, 0.0], p, v, q, [0.0, 50.0]])
    v = CENTER - 25 + v
    regions = find_regions(make_object(poly, step_mm=0.1), CFG)
    (r,) = [r for r in regions if np.linalg.norm((r.start_mm + r.end_mm) / 2 - v) < 3.0]
    arrays = region_arrays([r])
    d = (r.end_mm - r.start_mm) / r.length_mm
    for a, b in ((poly[2], v), (v, poly[4])):
        edge = (b - a) / np.linalg.norm(b - a)
        true_deg = math.degrees(math.acos(min(1.0, abs(float(edge @ d)))))
        assert true_deg > bend_deg / 2 - 1.0  # the premise: each edge is ~6 degrees off
        points = a + np.linspace(0, 1, 200)[:, None] * (b - a)
        u = (points - r.start_mm) @ d
        u = u[(u >= 0) & (u <= r.length_mm)]
        assert u.size > 50
        bound = arrays.normal_error_at(np.zeros(u.size, dtype=np.intp), u)
        assert bound.min() >= true_deg - 0.5

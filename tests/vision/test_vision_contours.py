"""Contours against known geometry: sub-pixel edges, grouping, orientation, moments."""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
import pytest
from helpers.vision_helpers import distance_to_polygon, scene

from graspd.calibration import Calibration
from graspd.config import VisionConfig
from graspd.samples.shapes import disk, ellipse, rectangle, regular_polygon, ring
from graspd.vision.contours import find_objects
from graspd.vision.render import coverage, render_polygons, signed_area

VCFG = VisionConfig()


def _edge_errors_px(objects_mm: list[list[np.ndarray]], mm_per_px: float = 0.5) -> np.ndarray:
    """Distance of every contour point to the true outline it traces, in pixels."""
    img, cal = scene(objects_mm, mm_per_px)
    found = find_objects(img, VCFG, cal)
    assert len(found.objects) == len(objects_mm)
    errs = []
    for obj in found.objects:
        truth = min(objects_mm, key=lambda o: float(np.hypot(*(o[0].mean(0) - obj.centroid_mm))))
        for c, ring_mm in zip(obj.contours, truth, strict=True):
            errs.append(distance_to_polygon(c.points_mm, ring_mm) / mm_per_px)
    return np.concatenate(errs)


def test_subpixel_edge_of_an_antialiased_disc(
        record_property: Callable[[str, object], None]) -> None:
    centre = np.array([160.37, 120.81])  # off the pixel grid
    r_mm = 61.3
    img, cal = scene([[disk(r_mm, 4096) + centre]])
    obj = find_objects(img, VCFG, cal).objects[0]
    p = obj.contours[0].points_px
    err = np.abs(np.hypot(*(p - centre / 0.5).T) - r_mm / 0.5)
    record_property("disc_edge_err_px", f"max {err.max():.3f} mean {err.mean():.3f}")
    print(f"disc edge error: max {err.max():.3f} px, mean {err.mean():.3f} px over {len(p)}")
    assert err.max() < 0.5
    assert err.mean() < 0.1
    unrefined = find_objects(img, VisionConfig(subpixel=False), cal).objects[0]
    q = unrefined.contours[0].points_px
    err_q = np.abs(np.hypot(*(q - centre / 0.5).T) - r_mm / 0.5)
    assert err_q.mean() > 3 * err.mean()  # the refinement is what puts points on the edge


@pytest.mark.parametrize("n", [3, 4, 6])
def test_subpixel_edge_of_polygons_including_corners(n: int) -> None:
    poly = regular_polygon(n, 75.0, phase_deg=17.0) + np.array([160.2, 119.7])
    err = _edge_errors_px([[poly]])
    print(f"{n}-gon edge error: max {err.max():.3f} px, mean {err.mean():.3f} px")
    assert err.max() < 0.5
    assert err.mean() < 0.1


def test_light_on_dark_and_dark_on_light_give_the_same_contours() -> None:
    objs = [ring(40.0, 15.0), [regular_polygon(5, 30.0, 10.0) + np.array([240.0, 60.0])]]
    objs[0] = [r + np.array([90.0, 120.0]) for r in objs[0]]
    dark, cal = scene(objs, object_grey=50, background_grey=210)
    light, _ = scene(objs, object_grey=210, background_grey=50)
    a = find_objects(dark, VCFG, cal)
    b = find_objects(light, VCFG, cal)
    assert (a.polarity, b.polarity) == ("dark", "light")
    assert len(a.objects) == len(b.objects) == 2
    for oa, ob in zip(a.objects, b.objects, strict=True):
        assert len(oa.contours) == len(ob.contours)
        for ca, cb in zip(oa.contours, ob.contours, strict=True):
            d = distance_to_polygon(ca.points_px, cb.points_px)
            assert d.max() < 0.1


def test_holes_are_grouped_with_their_object_and_oriented() -> None:
    washer = [r + np.array([100.0, 110.0]) for r in ring(45.0, 18.0)]
    plate = [rectangle(70.0, 50.0) + np.array([240.0, 110.0]),
             disk(8.0) + np.array([225.0, 110.0]), disk(6.0) + np.array([258.0, 110.0])]
    img, cal = scene([washer, plate])
    found = find_objects(img, VCFG, cal).objects
    assert [len(o.contours) for o in found] == [2, 3]  # larger object (washer) first
    cov = coverage([[cal.mm_to_px(r) for r in washer], [cal.mm_to_px(r) for r in plate]],
                   640, 480)
    for obj in found:
        assert [c.hole for c in obj.contours] == [False] + [True] * (len(obj.contours) - 1)
        assert [c.id for c in obj.contours] == list(range(len(obj.contours)))
        for c in obj.contours:
            area = signed_area(c.points_mm)
            assert (area > 0) == (not c.hole)
            assert (signed_area(c.points_px) > 0) == (not c.hole)
            # Material on the left: one pixel along n = (-t_y, t_x) is inside the material.
            t = np.roll(c.points_px, -1, axis=0) - np.roll(c.points_px, 1, axis=0)
            n = np.stack([-t[:, 1], t[:, 0]], axis=1) / np.hypot(*t.T)[:, None]
            probe = np.floor(c.points_px + 1.5 * n).astype(int)
            inside = cov[probe[:, 1], probe[:, 0]] > 0.5
            assert inside.mean() > 0.98


def test_two_objects_and_a_border_object() -> None:
    objs = [[disk(30.0) + np.array([80.0, 80.0])],
            [rectangle(50.0, 30.0) + np.array([220.0, 150.0])],
            [disk(25.0) + np.array([310.0, 60.0])]]  # cut by the right edge (320 mm)
    img, cal = scene(objs)
    res = find_objects(img, VCFG, cal)
    assert len(res.objects) == 3
    assert [o.id for o in res.objects] == [0, 1, 2]
    flags = {round(o.centroid_mm[0] / 10): o.touches_border for o in res.objects}
    assert flags[8] is False and flags[22] is False
    assert sum(o.touches_border for o in res.objects) == 1
    assert res.rejections["border"] == 1


def test_ellipse_moments_match_analytic_values() -> None:
    a, b, angle = 52.0, 23.0, 32.0
    centre = np.array([161.3, 118.4])
    img, cal = scene([[ellipse(a, b, angle, 2048) + centre]])
    obj = find_objects(img, VCFG, cal).objects[0]
    assert obj.area_mm2 == pytest.approx(math.pi * a * b, rel=5e-3)
    assert obj.centroid_mm == pytest.approx(tuple(centre), abs=0.05)
    assert obj.centroid_px == pytest.approx(tuple(centre / 0.5), abs=0.1)
    assert obj.semi_axes_mm == pytest.approx((a, b), rel=5e-3)
    assert obj.axis_deg == pytest.approx(angle, abs=0.3)


def test_rectangle_moments_match_analytic_values() -> None:
    w, h = 100.0, 40.0
    img, cal = scene([[rectangle(w, h) + np.array([160.0, 120.0])]])
    obj = find_objects(img, VCFG, cal).objects[0]
    assert obj.area_mm2 == pytest.approx(w * h, rel=5e-3)
    # Equivalent ellipse of a rectangle: variance w^2/12, semi-axis 2*sqrt(w^2/12) = w/sqrt(3).
    assert obj.semi_axes_mm == pytest.approx((w / math.sqrt(3), h / math.sqrt(3)), rel=5e-3)
    assert abs(obj.axis_deg) < 0.2


def test_homography_calibration_is_honoured() -> None:
    M = np.array([[2.4, 0.25, 90.0], [-0.2, 2.3, 60.0], [4e-4, 2e-4, 1.0]])  # mm -> px
    H = np.linalg.inv(M)
    cal = Calibration(H / H[2, 2], 0.4)
    centre = np.array([60.0, 50.0])
    img = render_polygons([[disk(35.0, 2048) + centre]], cal, 640, 480)
    obj = find_objects(img, VCFG, cal).objects[0]
    assert obj.area_mm2 == pytest.approx(math.pi * 35.0**2, rel=5e-3)
    assert obj.centroid_mm == pytest.approx(tuple(centre), abs=0.1)
    assert obj.semi_axes_mm == pytest.approx((35.0, 35.0), rel=5e-3)


def test_small_blobs_removed_and_small_holes_filled() -> None:
    plate = [disk(50.0) + np.array([160.0, 120.0]), disk(1.2) + np.array([150.0, 110.0])]
    specks = [[rectangle(2.0, 2.0) + np.array([x, 30.0])] for x in (40.0, 80.0, 120.0)]
    img, cal = scene([plate, *specks])
    res = find_objects(img, VCFG, cal)
    assert len(res.objects) == 1 and len(res.objects[0].contours) == 1
    assert res.rejections["small blob"] == 3
    assert res.rejections["small hole"] == 1
    keep_all = VisionConfig(min_object_area_mm2=1.0, min_hole_area_mm2=1.0)
    everything = find_objects(img, keep_all, cal)
    assert len(everything.objects) == 4 and len(everything.objects[0].contours) == 2


def test_blank_and_noise_only_frames_have_no_objects() -> None:
    cal = Calibration.from_scale(0.5)
    blank = find_objects(np.full((480, 640), 200, np.uint8), VCFG, cal)
    assert blank.objects == [] and any("blank" in n for n in blank.notes)
    rng = np.random.default_rng(0)
    noise = np.clip(128 + rng.normal(0, 10, (480, 640)), 0, 255).astype(np.uint8)
    assert find_objects(noise, VCFG, cal).objects == []


def test_colour_input_gives_the_grey_result() -> None:
    washer = [r + np.array([160.0, 120.0]) for r in ring(40.0, 15.0)]
    img, cal = scene([washer], object_grey=60, background_grey=190)
    grey = find_objects(img, VCFG, cal).objects
    colour = find_objects(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), VCFG, cal).objects
    assert len(grey) == len(colour) == 1
    assert np.array_equal(grey[0].contours[0].points_px, colour[0].contours[0].points_px)

"""Binarisation: polarity from the border, Otsu/fixed/adaptive levels, blank frames, speckle."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.vision_helpers import scene

from graspd.config import VisionConfig
from graspd.samples.shapes import disk, rectangle
from graspd.vision.contours import find_objects
from graspd.vision.segment import binarise

DISC = [[disk(50.0) + np.array([160.0, 120.0])]]
TRUE_AREA = float(np.pi * 50.0**2)


@pytest.mark.parametrize(("obj", "bg", "polarity"), [(40, 200, "dark"), (210, 30, "light")])
def test_polarity_is_decided_by_the_border(obj: int, bg: int, polarity: str) -> None:
    img, _ = scene(DISC, object_grey=obj, background_grey=bg)
    seg = binarise(img, VisionConfig())
    assert seg.polarity == polarity
    assert seg.level == pytest.approx(0.5 * (obj + bg) if polarity == "light"
                                      else 255 - 0.5 * (obj + bg), abs=1.0)
    assert seg.contrast == pytest.approx(abs(bg - obj), abs=3.0)
    assert seg.mask[240, 320] == 255 and seg.mask[2, 2] == 0
    assert not seg.notes


def test_polarity_override_takes_the_other_class() -> None:
    img, _ = scene(DISC, object_grey=40, background_grey=200)
    auto = binarise(img, VisionConfig())
    forced = binarise(img, VisionConfig(polarity="light"))
    assert forced.polarity == "light"
    assert np.array_equal(forced.mask == 255, auto.mask == 0) or \
        (np.mean((forced.mask == 255) == (auto.mask == 0)) > 0.999)


def test_fixed_level() -> None:
    img, _ = scene(DISC, object_grey=100, background_grey=140)
    seg = binarise(img, VisionConfig(threshold="fixed", fixed_level=120))
    assert seg.polarity == "dark" and seg.level == 255 - 120
    assert seg.mask[240, 320] == 255
    above = binarise(img, VisionConfig(threshold="fixed", fixed_level=90))  # nothing below 90
    assert above.blank


def test_blank_frames() -> None:
    flat = np.full((480, 640), 128, np.uint8)
    seg = binarise(flat, VisionConfig())
    assert seg.blank and "blank frame" in seg.notes[-1]
    rng = np.random.default_rng(3)
    noisy = np.clip(128 + rng.normal(0, 6, (480, 640)), 0, 255).astype(np.uint8)
    assert binarise(noisy, VisionConfig()).blank


def test_opening_removes_speckle_but_keeps_the_object() -> None:
    img, _ = scene(DISC, object_grey=40, background_grey=200)
    rng = np.random.default_rng(1)
    ys, xs = rng.integers(0, 480, 300), rng.integers(0, 640, 300)
    outside = np.hypot(xs - 320, ys - 240) > 110
    img[ys[outside], xs[outside]] = 0  # single dark pixels on the background
    kept = binarise(img, VisionConfig(blur_px=0, open_px=0)).mask
    opened = binarise(img, VisionConfig(blur_px=0, open_px=1)).mask
    assert (kept[ys[outside], xs[outside]] == 255).all()
    assert (opened[ys[outside], xs[outside]] == 0).all()
    assert opened[240, 320] == 255


def test_adaptive_threshold_handles_uneven_light() -> None:
    objs = [[disk(30.0) + np.array([60.0, 60.0])],
            [rectangle(60.0, 40.0) + np.array([250.0, 170.0])]]
    img, cal = scene(objs, object_grey=70, background_grey=170, light_gradient=0.9)
    # Global Otsu on grey mistakes the dim half of the background for material ...
    otsu = find_objects(img, VisionConfig(segmentation="grey"), cal)
    assert [o.touches_border for o in otsu.objects] != [False, False]
    # ... flattening the illumination first finds exactly the two objects, and so does the
    # background model (its polynomial table surface is the same idea, in CIELAB).
    for vcfg in (VisionConfig(segmentation="grey", threshold="adaptive"), VisionConfig()):
        ada = find_objects(img, vcfg, cal)
        assert [o.touches_border for o in ada.objects] == [False, False]
        areas = sorted(o.area_mm2 for o in ada.objects)
        assert areas == pytest.approx(sorted([np.pi * 30.0**2, 60.0 * 40.0]), rel=2e-3)


def test_adaptive_on_even_light_agrees_with_otsu() -> None:
    img, cal = scene(DISC, object_grey=60, background_grey=180, noise_sigma=2.0)
    a = find_objects(img, VisionConfig(segmentation="grey"), cal).objects
    b = find_objects(img, VisionConfig(segmentation="grey", threshold="adaptive"), cal).objects
    assert len(a) == len(b) == 1
    assert a[0].area_mm2 == pytest.approx(TRUE_AREA, rel=3e-3)
    assert b[0].area_mm2 == pytest.approx(TRUE_AREA, rel=3e-3)

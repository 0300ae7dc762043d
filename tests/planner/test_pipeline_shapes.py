"""The whole pipeline on rendered top views of shapes with known answers."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest
from helpers.shapes import make_object, ngon, rectangle, transform

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.plan import Plan
from graspd.planner.pipeline import STAGES, plan_image, plan_objects
from graspd.vision.render import render_polygons

MM_PER_PX = 0.3
CENTER = (96.0, 72.0)  # the middle of a 640 x 480 frame at 0.3 mm/px


def config(mm_per_px: float = MM_PER_PX) -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, calibration=dataclasses.replace(
        cfg.calibration, mm_per_px=mm_per_px))


def render_plan(rings: list[np.ndarray], mm_per_px: float = MM_PER_PX, *, dark: bool = True,
                size: tuple[int, int] = (640, 480)) -> Plan:
    cal = Calibration.from_scale(mm_per_px)
    grey = (40.0, 200.0) if dark else (200.0, 40.0)
    img = render_polygons([rings], cal, *size, object_grey=grey[0], background_grey=grey[1])
    return plan_image(img, config(mm_per_px))


def test_hexagon() -> None:
    plan = render_plan([ngon(6, 45, CENTER, 10)])
    assert (len(plan.regions), len(plan.pairs), len(plan.triplets)) == (6, 3, 2)
    assert all(p.kind == "squeeze" for p in plan.pairs)
    for t in plan.triplets:
        np.testing.assert_allclose(t.focus_mm, CENTER, atol=0.1)


def test_triangle() -> None:
    plan = render_plan([ngon(3, 55, CENTER, 5)])
    assert (len(plan.regions), len(plan.pairs), len(plan.triplets)) == (3, 0, 1)
    assert plan.rejections["pairs"]["normals not opposed"] == 3


def test_rectangle() -> None:
    plan = render_plan([rectangle(110, 60, CENTER)])
    assert (len(plan.regions), len(plan.pairs), len(plan.triplets)) == (4, 2, 0)
    assert plan.rejections["triplets"]["not positively spanning"] == 4


def test_disk_gives_many_short_regions() -> None:
    plan = render_plan([ngon(720, 40, CENTER)])
    assert len(plan.regions) == 12
    assert all(r.length_mm < 25 for r in plan.regions)


def test_ring_gives_expansion_pairs_on_its_hole() -> None:
    plan = render_plan([ngon(6, 50, CENTER, -15), ngon(720, 20, CENTER)[::-1]])
    hole = {r.id for r in plan.regions if r.contour == 1}
    expand = [p for p in plan.pairs if p.kind == "expand"]
    assert len(expand) >= 6
    assert all(set(p.regions) <= hole for p in expand)
    assert any(len(set(p.regions) & hole) == 1 for p in plan.pairs)  # wall pinches


def signature(plan: Plan) -> tuple[int, int, int, Counter[str]]:
    return (len(plan.regions), len(plan.pairs), len(plan.triplets),
            Counter(p.kind for p in plan.pairs))


# A house: walls, floor and a roof. No candidate lies near a threshold (normals opposed within
# 2 beta, gaps near 180 degrees, marginal force closure), so noise cannot flip any.
POLY = np.array([[60, 100], [60, 60], [97.5, 35], [135, 60], [135, 100]], float)


def test_light_on_dark_equals_dark_on_light() -> None:
    dark, light = render_plan([POLY], dark=True), render_plan([POLY], dark=False)
    assert signature(dark) == signature(light)
    assert len(dark.pairs) > 0 and len(dark.triplets) > 0
    for a, b in zip(dark.triplets, light.triplets, strict=True):
        assert a.regions == b.regions
        np.testing.assert_allclose(a.contacts_mm, b.contacts_mm, atol=0.05)


@pytest.mark.parametrize(("angle", "shift"), [(37.0, (4.0, -3.0)), (-95.0, (-8.0, 6.0))])
def test_rotated_and_translated_object_gives_the_same_grasps(
        angle: float, shift: tuple[float, float]) -> None:
    base = render_plan([POLY])
    moved = render_plan([transform(POLY, angle, shift, about=(97.5, 72.5))])
    assert signature(base)[:3] == signature(moved)[:3] == (5, 1, 3)
    expected = [transform(t.contacts_mm, angle, shift, about=(97.5, 72.5))
                for t in base.triplets]
    for t in moved.triplets:
        err = min(float(np.abs(np.sort(e, axis=0) - np.sort(t.contacts_mm, axis=0)).max())
                  for e in expected)
        assert err < 0.5


def test_the_same_object_at_another_image_scale_gives_the_same_grasps() -> None:
    fine = render_plan([POLY], 0.25)
    coarse = render_plan([POLY], 0.4)
    assert signature(fine)[:3] == signature(coarse)[:3]
    for a, b in zip(sorted(fine.pairs, key=lambda p: tuple(p.contacts_mm.ravel())),
                    sorted(coarse.pairs, key=lambda p: tuple(p.contacts_mm.ravel())),
                    strict=True):
        np.testing.assert_allclose(a.contacts_mm, b.contacts_mm, atol=0.5)


def test_object_on_the_border_is_reported_but_not_planned() -> None:
    plan = render_plan([rectangle(60, 40, (10.0, 72.0))])  # sticks out of the left edge
    assert len(plan.objects) == 1 and plan.objects[0].touches_border
    assert plan.regions == [] and plan.pairs == []
    assert plan.rejections["regions"]["object touches border"] == 1


def test_blank_frame_finds_nothing() -> None:
    plan = plan_image(np.full((480, 640), 128, np.uint8), config())
    assert plan.objects == [] and "no object found" in plan.notes
    assert set(plan.timings_ms) == {*STAGES, "total"}


def test_timings_and_json_shape() -> None:
    plan = render_plan([ngon(6, 45, CENTER, 10)])
    assert set(plan.timings_ms) == {*STAGES, "total"}
    assert all(v >= 0 for v in plan.timings_ms.values())
    assert plan.timings_ms["total"] >= sum(plan.timings_ms[s] for s in STAGES) - 1e-6
    data = plan.to_json()
    assert data["params"]["beta_deg"] == 15.0
    ids = [r["id"] for o in data["objects"] for r in o["regions"]]
    assert len(ids) == len(set(ids)) == 6
    assert {p["kind"] for p in data["pairs"]} == {"squeeze"}
    ranks = [c["rank"] for c in data["configurations"]]
    assert ranks == list(range(1, len(ranks) + 1)) and ranks  # a 90 mm hexagon fits the hand
    assert data["params"]["hand"]["hand"] == "barrett"


def test_plan_objects_matches_the_stages_and_keeps_ids_unique() -> None:
    a = make_object(ngon(6, 40), object_id=0, step_mm=0.2)
    b = make_object(ngon(3, 40, (300.0, 100.0)), object_id=1, step_mm=0.2)
    plan = plan_objects([a, b], Config())
    assert len({r.id for r in plan.regions}) == len(plan.regions) == 9
    assert {p.object for p in plan.pairs} == {0}
    assert sorted(t.object for t in plan.triplets) == [0, 0, 1]

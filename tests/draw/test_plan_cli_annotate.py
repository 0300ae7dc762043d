"""The annotated picture: each layer lands where the plan says, in its colour, and explains
itself (legend for every mark, labels clear of the drawing, Q digits, reasons, scale)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from helpers.shapes import ngon

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.draw.hand import draw_configuration, rank_colour
from graspd.draw.labels import Label, drawn_mask, place_labels
from graspd.draw.plan import (
    FOCUS,
    PAIR,
    REGION,
    TRIPLET,
    draw_plan,
    legend_lines,
    nothing_graspable,
    q_digits,
    write_annotated,
)
from graspd.plan import Plan
from graspd.planner.pipeline import plan_image
from graspd.vision.render import render_polygons

MM_PER_PX = 0.3


def hexagon_plan() -> tuple[np.ndarray, Plan]:
    cfg = Config()
    cfg = dataclasses.replace(cfg, calibration=dataclasses.replace(cfg.calibration,
                                                                   mm_per_px=MM_PER_PX))
    img = render_polygons([[ngon(6, 45, (96.0, 72.0), 10)]], Calibration.from_scale(MM_PER_PX),
                          640, 480)
    return img, plan_image(img, cfg)


def near(canvas: np.ndarray, px: np.ndarray, colour: tuple[int, int, int], r: int = 2) -> bool:
    x, y = round(float(px[0])), round(float(px[1]))
    patch = canvas[y - r:y + r + 1, x - r:x + r + 1].reshape(-1, 3).astype(int)
    return bool(np.any(np.abs(patch - np.array(colour)).sum(axis=1) < 60))


def test_layers_are_drawn_at_their_places() -> None:
    img, plan = hexagon_plan()
    # a 90 mm hexagon: six faces, three opposite pairs, two alternate-face triplets
    assert (len(plan.regions), len(plan.pairs), len(plan.triplets)) == (6, 3, 2)
    no_configs = dataclasses.replace(plan, configurations=[])
    canvas = draw_plan(img, no_configs, everything=True)
    assert canvas.shape[0] == 480 and canvas.shape[1] >= 640 and canvas.dtype == np.uint8
    cal = plan.calibration
    for r in plan.regions:
        mid = cal.mm_to_px(((r.start_mm + r.end_mm) / 2)[None])[0]
        # Region segments are thick green lines (the normal arrow starts there too).
        off = mid + 6 * (cal.mm_to_px((r.end_mm)[None])[0] - mid) / np.linalg.norm(
            cal.mm_to_px((r.end_mm)[None])[0] - mid)
        assert near(canvas, off, REGION)
    # Triplets are drawn over pairs: their contacts and their focus show.
    for t in plan.triplets:
        assert near(canvas, cal.mm_to_px(t.focus_mm[None])[0], FOCUS)
        for c in cal.mm_to_px(t.contacts_mm):
            assert near(canvas, c, TRIPLET, 3)
    # On the hexagon the triplets hide the pairs (same contacts); without them they show.
    canvas = draw_plan(img, dataclasses.replace(no_configs, triplets=[]), everything=True)
    for p in plan.pairs:
        c = cal.mm_to_px(p.contacts_mm)
        assert near(canvas, 0.3 * c[0] + 0.7 * c[1], PAIR) and near(canvas, c[0], PAIR)
    # By default candidates stay off the picture: no pair line.
    canvas = draw_plan(img, dataclasses.replace(no_configs, triplets=[]))
    for p in plan.pairs:
        c = cal.mm_to_px(p.contacts_mm)
        assert not near(canvas, 0.3 * c[0] + 0.7 * c[1], PAIR)


def test_legend_names_every_kind_of_mark() -> None:
    _, plan = hexagon_plan()
    ranked = sum(c.rank > 0 for c in plan.configurations)
    assert ranked > 1
    lines = legend_lines(plan)
    assert lines[:3] == ["object outline (1 planned)", "grasp region (6)",
                         "inward normal of a region"]
    assert lines[3] == f"hand configurations: 1 of {ranked} drawn; Q: lower is better"
    assert lines[4].startswith("#1  Q ")
    assert lines[5:] == ["palm", "finger: pivot to contact", "fingertip at its planned contact",
                         "configuration focus"]
    every = legend_lines(plan, everything=True)
    assert "2-finger grasp, contact to contact (3)" in every
    assert "3-finger grasp, contacts to focus (2)" in every
    assert "focus of a 3-finger grasp" in every
    assert sum(line.startswith("#") for line in every) == ranked


def test_q_has_the_digits_that_tell_ranks_apart() -> None:
    assert q_digits([0.3712, 0.3745, 0.3701]) == 3
    assert q_digits([0.37121, 0.37124]) == 5
    assert q_digits([0.5, 0.25]) == 2
    assert q_digits([0.4, 0.4]) == 2  # equal values may print equal


def test_nothing_graspable_names_the_dominant_reason() -> None:
    _, plan = hexagon_plan()
    assert nothing_graspable(plan) is None
    plan.configurations = []
    plan.rejections = {"pairs": {"normals not opposed": 9},
                       "hand": {"extension below minimum": 40, "no room": 2}}
    why = nothing_graspable(plan)
    assert why == "nothing graspable: hand stage rejected 40 of 42 for extension below minimum"
    assert legend_lines(plan)[-1] == why
    empty = Plan(calibration=Calibration.from_scale(0.5), width=64, height=48)
    assert nothing_graspable(empty) == "nothing graspable: no object found"


def test_labels_cover_neither_the_drawing_nor_each_other() -> None:
    img, plan = hexagon_plan()
    canvas = draw_plan(img, plan)  # noqa: F841 -- exercised through place_labels below
    base = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    drawn = base.copy()
    anchors = [draw_configuration(drawn, plan, c, rank_colour(c.rank))
               for c in plan.configurations[:3]]
    occupied = drawn_mask(drawn, base)
    # Three labels on one anchor: each still finds its own free place.
    labels = [Label(f"#{i} label", anchors[0], (255, 255, 255)) for i in range(3)]
    boxes = place_labels(drawn, labels, occupied)
    for i, (x, y, w, h) in enumerate(boxes):
        assert not occupied[y:y + h, x:x + w].any()
        for x2, y2, w2, h2 in boxes[i + 1:]:
            assert x + w <= x2 or x2 + w2 <= x or y + h <= y2 or y2 + h2 <= y


def test_scale_bar_is_as_long_as_it_says() -> None:
    plan = Plan(calibration=Calibration.from_scale(0.5), width=640, height=480)
    canvas = draw_plan(np.zeros((480, 640), np.uint8), plan)
    # 640 px / 5 * 0.5 mm/px = 64 mm: the round length nearest is 50 mm = 100 px.
    ticks = canvas[466, :200, :]  # above the bar (10 px margin) only its two end ticks show
    white = np.flatnonzero((ticks > 200).all(axis=1))
    assert len(white) and abs(white.min() - 10) <= 1 and abs(white.max() - 110) <= 1
    assert not ((ticks[14:106] > 200).all(axis=1)).any()


def test_empty_plan_and_colour_input() -> None:
    plan = Plan(calibration=Calibration.from_scale(0.5), width=64, height=48)
    bgr = np.zeros((48, 64, 3), np.uint8)
    canvas = draw_plan(bgr, plan)
    assert canvas.shape[0] == 48
    assert "nothing graspable: no object found" in legend_lines(plan)
    assert not np.shares_memory(canvas, bgr)


def test_write_annotated_round_trip(tmp_path: object) -> None:
    img, plan = hexagon_plan()
    path = f"{tmp_path}/hex.jpg"
    assert str(write_annotated(path, img, plan)) == path
    back = cv2.imread(path, cv2.IMREAD_COLOR)
    assert back is not None and back.shape[0] == 480

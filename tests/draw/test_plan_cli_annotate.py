"""The annotated picture: each layer lands where the plan says, in its colour."""

from __future__ import annotations

import dataclasses

import numpy as np
from helpers.shapes import ngon

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.draw.plan import (
    FOCUS,
    PAIR,
    REGION,
    TRIPLET,
    draw_plan,
    legend_lines,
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
    canvas = draw_plan(img, plan, max_configurations=0)
    assert canvas.shape == (480, 640, 3) and canvas.dtype == np.uint8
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
    canvas = draw_plan(img, plan, max_triplets=0, max_configurations=0)
    for p in plan.pairs:
        c = cal.mm_to_px(p.contacts_mm)
        assert near(canvas, 0.3 * c[0] + 0.7 * c[1], PAIR) and near(canvas, c[0], PAIR)


def test_legend_counts_and_limits() -> None:
    _, plan = hexagon_plan()
    ranked = sum(c.rank > 0 for c in plan.configurations)
    assert ranked > 1
    assert legend_lines(plan) == ["objects 1 (1 planned)", "regions 6", "pairs 3",
                                  "triplets 2", f"hand configurations {ranked}"
                                  + (" (best 3 drawn)" if ranked > 3 else "")]
    assert legend_lines(plan, max_triplets=1)[3] == "triplets 2 (best 1 drawn)"
    assert legend_lines(plan, max_configurations=1)[-1] == (
        f"hand configurations {ranked} (best 1 drawn)")


def test_empty_plan_and_colour_input(tmp_path: object) -> None:
    plan = Plan(calibration=Calibration.from_scale(0.5), width=64, height=48)
    bgr = np.zeros((48, 64, 3), np.uint8)
    canvas = draw_plan(bgr, plan)
    assert canvas.shape == (48, 64, 3)
    assert "no object found" in legend_lines(plan)
    assert not np.shares_memory(canvas, bgr)


def test_write_annotated_round_trip(tmp_path: object) -> None:
    import cv2

    img, plan = hexagon_plan()
    path = f"{tmp_path}/hex.jpg"
    write_annotated(path, img, plan)
    back = cv2.imread(path, cv2.IMREAD_COLOR)
    assert back is not None and back.shape == (480, 640, 3)

"""Annotated pictures of a plan, in the style of the paper's figures 12 and 13.

The plan is drawn over the input frame: contours thin, grasp regions thick with their inward
normals as short arrows, every pair as a thin line between its two contacts, the best
triplets (highest ε) as three contacts joined to their focus, and a legend with the counts.
Each layer is its own function over a BGR canvas, so another layer (hand configurations, as
in figures 14 and 15) is one more function and one more call in ``draw_plan``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.draw.hand import draw_configurations
from graspd.errors import InputError
from graspd.plan import Plan

Image = NDArray[np.uint8]
Colour = tuple[int, int, int]

SHIFT = 4  # OpenCV fixed-point bits: coordinates drawn to 1/16 pixel
CONTOUR: Colour = (200, 160, 0)
BORDER_OBJECT: Colour = (90, 90, 90)
REGION: Colour = (40, 200, 40)
NORMAL: Colour = (0, 120, 255)
PAIR: Colour = (0, 215, 255)
TRIPLET: Colour = (255, 60, 220)
FOCUS: Colour = (0, 0, 230)
TEXT: Colour = (255, 255, 255)


class _Graded(Protocol):
    @property
    def epsilon(self) -> float: ...


_G = TypeVar("_G", bound=_Graded)


def draw_plan(image: NDArray[np.generic], plan: Plan, *, max_pairs: int = 80,
              max_triplets: int = 8, max_configurations: int = 3) -> Image:
    """The frame (grey or BGR) with the plan drawn on it, as a new BGR image: the synthesis
    (figures 12-13) and the best hand configurations (figures 14-15)."""
    canvas = to_bgr(image)
    scale = _line_scale(canvas)
    draw_contours(canvas, plan, scale)
    draw_regions(canvas, plan, scale)
    draw_pairs(canvas, plan, scale, max_pairs)
    draw_triplets(canvas, plan, scale, max_triplets)
    draw_configurations(canvas, plan, max_configurations)
    draw_legend(canvas, legend_lines(plan, max_pairs, max_triplets, max_configurations), scale)
    return canvas


def write_annotated(path: str | Path, image: NDArray[np.generic], plan: Plan, **kw: int) -> None:
    """Draw the plan and write it to ``path`` (format from the extension)."""
    write_image(path, draw_plan(image, plan, **kw), "annotate")


def write_image(path: str | Path, canvas: NDArray[np.uint8], who: str) -> None:
    """Encode ``canvas`` by the extension of ``path`` and write it; a failure is a one-line
    :class:`InputError` starting with ``who``."""
    p = Path(path)
    try:
        ok, data = cv2.imencode(p.suffix or ".png", canvas)
    except cv2.error:
        ok = False
    if not ok:
        raise InputError(f"{who}: cannot encode an image as {p.suffix or '(no extension)'}"
                         f" for {p}; use .png or .jpg")
    try:
        p.write_bytes(data.tobytes())
    except OSError as err:
        raise InputError(f"{who}: cannot write {p}: {err.strerror or err}") from None


def to_bgr(image: NDArray[np.generic]) -> Image:
    """A BGR uint8 copy of a grey or BGR(A) frame."""
    a = np.asarray(image)
    if a.dtype != np.uint8:
        a = np.clip(a.astype(float), 0, 255).astype(np.uint8)
    if a.ndim == 2:
        return np.asarray(cv2.cvtColor(a, cv2.COLOR_GRAY2BGR))
    if a.shape[2] == 4:
        return np.asarray(cv2.cvtColor(a, cv2.COLOR_BGRA2BGR))
    return np.array(a[:, :, :3], dtype=np.uint8)


def _line_scale(canvas: Image) -> int:
    """Line widths grow with the picture so they stay visible on large frames."""
    return max(1, round(max(canvas.shape[:2]) / 640))


def _fixed(points_px: NDArray[np.float64]) -> NDArray[np.int32]:
    return np.asarray(np.round(np.asarray(points_px) * (1 << SHIFT)), dtype=np.int32)


def _line(canvas: Image, a: NDArray[np.float64], b: NDArray[np.float64], colour: Colour,
          width: int) -> None:
    fa, fb = _fixed(a), _fixed(b)
    cv2.line(canvas, (int(fa[0]), int(fa[1])), (int(fb[0]), int(fb[1])), colour, width,
             cv2.LINE_AA, SHIFT)


def _dot(canvas: Image, p: NDArray[np.float64], radius: int, colour: Colour) -> None:
    fp = _fixed(p)
    cv2.circle(canvas, (int(fp[0]), int(fp[1])), radius << SHIFT, colour, -1, cv2.LINE_AA,
               SHIFT)


def draw_contours(canvas: Image, plan: Plan, scale: int = 1) -> None:
    """Every contour; objects cut by the border (not planned on) in grey."""
    for obj in plan.objects:
        colour = BORDER_OBJECT if obj.touches_border else CONTOUR
        rings = [_fixed(c.points_px).reshape(-1, 1, 2) for c in obj.contours]
        cv2.polylines(canvas, rings, True, colour, scale, cv2.LINE_AA, SHIFT)


def draw_regions(canvas: Image, plan: Plan, scale: int = 1) -> None:
    """Grasp regions drawn thick, each with its inward normal as a short arrow."""
    cal = plan.calibration
    arrow_px = 10.0 * scale
    for r in plan.regions:
        ends = cal.mm_to_px(np.stack([r.start_mm, r.end_mm]))
        _line(canvas, ends[0], ends[1], REGION, 3 * scale)
        mid_mm = (r.start_mm + r.end_mm) / 2
        mid = cal.mm_to_px(mid_mm.reshape(1, 2))[0]
        n_px = cal.vec_mm_to_px(mid_mm.reshape(1, 2), r.normal.reshape(1, 2))[0]
        tip = _fixed(mid + arrow_px * n_px)
        base = _fixed(mid)
        cv2.arrowedLine(canvas, (int(base[0]), int(base[1])), (int(tip[0]), int(tip[1])),
                        NORMAL, scale, cv2.LINE_AA, SHIFT, 0.35)


def draw_pairs(canvas: Image, plan: Plan, scale: int = 1, limit: int = 80) -> None:
    """Each pair (the ``limit`` best by ε) as a thin line joining its contacts."""
    for p in _best(plan.pairs, limit):
        c = plan.calibration.mm_to_px(p.contacts_mm)
        _line(canvas, c[0], c[1], PAIR, scale)
        for q in c:
            _dot(canvas, q, 2 * scale, PAIR)


def draw_triplets(canvas: Image, plan: Plan, scale: int = 1, limit: int = 8) -> None:
    """The ``limit`` best triplets: contacts joined to their focus."""
    for t in _best(plan.triplets, limit):
        c = plan.calibration.mm_to_px(t.contacts_mm)
        f = plan.calibration.mm_to_px(t.focus_mm.reshape(1, 2))[0]
        for q in c:
            _line(canvas, q, f, TRIPLET, scale)
            _dot(canvas, q, 3 * scale, TRIPLET)
        _dot(canvas, f, 3 * scale, FOCUS)


def legend_lines(plan: Plan, max_pairs: int = 80, max_triplets: int = 8,
                 max_configurations: int = 3) -> list[str]:
    """The legend's text: counts, and how many of them are drawn."""
    planned = sum(not o.touches_border for o in plan.objects)
    lines = [f"objects {len(plan.objects)} ({planned} planned)",
             f"regions {len(plan.regions)}",
             f"pairs {len(plan.pairs)}" + _shown(len(plan.pairs), max_pairs),
             f"triplets {len(plan.triplets)}" + _shown(len(plan.triplets), max_triplets)]
    ranked = sum(c.rank > 0 for c in plan.configurations)
    lines.append(f"hand configurations {ranked}" + _shown(ranked, max_configurations))
    if not plan.objects:
        lines.append("no object found")
    return lines


def _shown(n: int, limit: int) -> str:
    return f" (best {limit} drawn)" if n > limit else ""


def draw_legend(canvas: Image, lines: Sequence[str], scale: int = 1) -> None:
    """Text lines in a dark box in the top-left corner, each with the colour it refers to."""
    font, size, thick = cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, scale
    keys: dict[str, Colour] = {"regions": REGION, "pairs": PAIR, "triplets": TRIPLET,
                               "objects": CONTOUR}
    height = int(18 * scale)
    width = max((cv2.getTextSize(t, font, size, thick)[0][0] for t in lines), default=0)
    box_w = min(canvas.shape[1], width + 30 * scale)
    box_h = min(canvas.shape[0], height * len(lines) + 8 * scale)
    roi = canvas[:box_h, :box_w]
    roi[:] = (roi.astype(np.float32) * 0.35).astype(np.uint8)
    for i, text in enumerate(lines):
        y = int(height * (i + 1))
        colour = keys.get(text.split(" ", 1)[0], TEXT)
        cv2.rectangle(canvas, (6 * scale, y - 9 * scale), (14 * scale, y - 1 * scale), colour, -1)
        cv2.putText(canvas, text, (20 * scale, y), font, size, TEXT, thick, cv2.LINE_AA)


def _best(grasps: Sequence[_G], limit: int) -> list[_G]:
    return sorted(grasps, key=lambda g: -g.epsilon)[:max(0, limit)]

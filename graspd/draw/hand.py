"""Drawing hand configurations on an image, as the paper's figures 14 and 15.

For each of the best configurations: the palm (a rectangle across the wrist axis spanning the
spread pivots), each finger from its pivot along its closing line to its contact (the
fingertip drawn at its contact), the lines on to the configuration focus (a cross). The rank
label is placed by the caller (:mod:`graspd.draw.labels`), so labels never overlap.
Everything is derived from the configuration itself (palm centre, orientation, spread,
extensions, contacts), so the drawing needs no hand config.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.plan import Configuration, Plan
from graspd.planner.hands.barrett import finger_directions
from graspd.planner.hands.parallel_jaw import jaw_directions

_SHIFT = 4  # cv2 fixed-point bits: sub-pixel drawing
_PALETTE = [(0, 0, 255), (0, 160, 0), (255, 0, 0), (0, 140, 255), (200, 0, 200), (160, 160, 0),
            (0, 200, 200), (128, 0, 255)]  # BGR, by rank
_TIP_MM = 8.0  # fingertip radius drawn when the plan's params do not say
_PALM_MARGIN_MM = 8.0  # the palm drawn this far around the pivots


def _pt(p: NDArray[np.float64]) -> tuple[int, int]:
    return round(float(p[0]) * (1 << _SHIFT)), round(float(p[1]) * (1 << _SHIFT))


def closing_directions(c: Configuration) -> NDArray[np.float64]:
    """Each finger's k (contact = pivot + d k), from the configuration's own parameters."""
    if c.hand == "parallel_jaw":
        return jaw_directions(c.theta_deg)
    return finger_directions(c.theta_deg, c.spread_deg)


def _tip_radius_mm(plan: Plan) -> float:
    hand = plan.params.get("hand")
    if not isinstance(hand, dict):
        return _TIP_MM
    if "fingertip_radius_mm" in hand:
        return float(hand["fingertip_radius_mm"])
    return float(hand.get("pad_thickness_mm", 2 * _TIP_MM)) / 2


def draw_configuration(canvas_bgr: NDArray[np.uint8], plan: Plan, c: Configuration,
                       colour: tuple[int, int, int]) -> tuple[float, float]:
    """Draw one configuration onto ``canvas_bgr`` in place; where its label belongs (px)."""
    cal = plan.calibration
    k = closing_directions(c)
    contacts = np.asarray(c.contacts_mm, dtype=float)
    pivots = contacts - np.asarray(c.extensions_mm)[:, None] * k
    wrist = np.array([c.wrist_x_mm, c.wrist_y_mm])
    tip_mm = _tip_radius_mm(plan)
    px_per_mm = 1.0 / cal.mm_per_px
    thick = max(1, round(canvas_bgr.shape[1] / 500))
    th = np.radians(c.theta_deg)
    u = np.array([np.cos(th), np.sin(th)])
    v = np.array([-u[1], u[0]])
    half_w = float(np.max(np.abs((pivots - wrist) @ v))) + _PALM_MARGIN_MM
    palm = np.array([wrist + a * _PALM_MARGIN_MM * u + b * half_w * v
                     for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    cv2.polylines(canvas_bgr, [np.array([_pt(q) for q in cal.mm_to_px(palm)], dtype=np.int32)],
                  True, colour, thick, cv2.LINE_AA, _SHIFT)
    P = cal.mm_to_px(pivots)
    X = cal.mm_to_px(np.asarray(c.focus_mm, dtype=float).reshape(1, 2))[0]
    K = cal.mm_to_px(contacts)
    for p, q in zip(P, K, strict=True):
        cv2.line(canvas_bgr, _pt(p), _pt(q), colour, 2 * thick, cv2.LINE_AA, _SHIFT)
        cv2.line(canvas_bgr, _pt(p), _pt(X), colour, max(1, thick // 2), cv2.LINE_AA, _SHIFT)
        cv2.circle(canvas_bgr, _pt(p), int(3 * thick * (1 << _SHIFT)), colour, -1, cv2.LINE_AA,
                   _SHIFT)
        cv2.circle(canvas_bgr, _pt(q), int(max(2.0, tip_mm * px_per_mm) * (1 << _SHIFT)), colour,
                   thick, cv2.LINE_AA, _SHIFT)
    arm = 4 * thick
    for arm_vec in (np.array([arm, arm]), np.array([arm, -arm])):
        cv2.line(canvas_bgr, _pt(X - arm_vec), _pt(X + arm_vec), colour, thick, cv2.LINE_AA,
                 _SHIFT)
    corner = cal.mm_to_px((wrist + _PALM_MARGIN_MM * u + half_w * v).reshape(1, 2))[0]
    return float(corner[0]), float(corner[1])


def rank_colour(rank: int) -> tuple[int, int, int]:
    return _PALETTE[(rank - 1) % len(_PALETTE)]


def ranked(plan: Plan, top_n: int) -> list[Configuration]:
    """The ``top_n`` best ranked configurations, best first."""
    return sorted((c for c in plan.configurations if c.rank > 0),
                  key=lambda c: c.rank)[:max(0, top_n)]


def draw_configurations(canvas_bgr: NDArray[np.uint8], plan: Plan, top_n: int = 3
                        ) -> NDArray[np.uint8]:
    """Draw the ``top_n`` best ranked configurations of ``plan`` onto the canvas (in place)."""
    for c in reversed(ranked(plan, top_n)):  # the best is drawn last, on top
        draw_configuration(canvas_bgr, plan, c, rank_colour(c.rank))
    return canvas_bgr

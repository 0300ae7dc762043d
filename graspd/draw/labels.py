"""Text labels placed where they cover neither the drawing nor each other.

Each label has an anchor (the thing it names). Candidate positions ring the anchor at growing
distances; the first whose box covers no drawn pixel and no earlier label wins, else the one
that covers the fewest. A label moved away from its anchor gets a thin leader line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.draw.legend import FONT, Colour, Image

RADII_PX = (6, 14, 26, 42, 64, 96, 140)
ANGLES = 16


@dataclass(frozen=True)
class Label:
    text: str
    anchor_px: tuple[float, float]
    colour: Colour


def drawn_mask(canvas: Image, base: Image, grow_px: int = 2) -> NDArray[np.bool_]:
    """Pixels the layers changed (grown a little, so labels keep clear of lines)."""
    mask = np.any(canvas != base, axis=2).astype(np.uint8)
    if grow_px:
        mask = cv2.dilate(mask, np.ones((2 * grow_px + 1, 2 * grow_px + 1), np.uint8))
    return mask.astype(bool)


def place_labels(canvas: Image, labels: Sequence[Label], occupied: NDArray[np.bool_],
                 scale: int = 1) -> list[tuple[int, int, int, int]]:
    """Draw each label at its best free place; the boxes (x, y, w, h) it used."""
    size, thick = 0.45 * scale, scale
    H, W = occupied.shape
    taken = occupied.copy()
    boxes = []
    for lab in labels:
        (tw, th), base = cv2.getTextSize(lab.text, FONT, size, thick)
        bw, bh = tw + 4, th + base + 4
        ax, ay = lab.anchor_px
        best: tuple[int, int, int] | None = None
        for r in RADII_PX:
            for k in range(ANGLES):
                a = 2 * math.pi * k / ANGLES
                # The box beside the ring point on the anchor's far side, clamped inside.
                ca, sa = math.cos(a), math.sin(a)
                cx = ax + r * ca + (math.copysign(bw / 2, ca) if abs(ca) > 0.3 else 0.0)
                cy = ay - r * sa - (math.copysign(bh / 2, sa) if abs(sa) > 0.3 else 0.0)
                x, y = round(cx - bw / 2), round(cy - bh / 2)
                x, y = min(max(0, x), max(0, W - bw)), min(max(0, y), max(0, H - bh))
                cost = int(taken[y:y + bh, x:x + bw].sum())
                if best is None or cost < best[2]:
                    best = (x, y, cost)
                if cost == 0:
                    break
            if best is not None and best[2] == 0:
                break
        assert best is not None
        x, y, _ = best
        cx, cy = x + bw / 2, y + bh / 2
        if math.hypot(cx - ax, cy - ay) > max(bw, bh):
            ex = min(max(ax, x), x + bw)
            ey = min(max(ay, y), y + bh)
            cv2.line(canvas, (round(ax), round(ay)), (round(ex), round(ey)), lab.colour, 1,
                     cv2.LINE_AA)
        org = (x + 2, y + 2 + th)
        roi = canvas[y:y + bh, x:x + bw]
        roi[:] = (roi.astype(np.float32) * 0.25).astype(np.uint8)  # a dark plate under the text
        cv2.putText(canvas, lab.text, org, FONT, size, lab.colour, thick, cv2.LINE_AA)
        taken[y:y + bh, x:x + bw] = True
        boxes.append((x, y, bw, bh))
    return boxes

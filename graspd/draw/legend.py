"""The legend: one line per kind of mark, drawn with the very glyph and colour of the mark.

Layers return :class:`Mark` entries as they draw, so nothing is on the picture that the legend
does not explain, and nothing is in the legend that is not drawn. The box goes in the corner
where it hides the least of what was drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

Image = NDArray[np.uint8]
Colour = tuple[int, int, int]
Glyph = Literal["line", "thick", "arrow", "dot", "ring", "cross", "box", "swatch", "text"]

TEXT: Colour = (255, 255, 255)
FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class Mark:
    glyph: Glyph
    colour: Colour
    text: str


def _glyph(canvas: Image, m: Mark, x: int, y: int, s: int) -> None:
    """The glyph in a 14*s x 10*s cell whose lower-left corner is (x, y)."""
    w, h = 14 * s, 8 * s
    mid = y - h // 2
    c = m.colour
    if m.glyph == "line":
        cv2.line(canvas, (x, mid), (x + w, mid), c, s, cv2.LINE_AA)
    elif m.glyph == "thick":
        cv2.line(canvas, (x, mid), (x + w, mid), c, 3 * s, cv2.LINE_AA)
    elif m.glyph == "arrow":
        cv2.arrowedLine(canvas, (x, mid), (x + w, mid), c, s, cv2.LINE_AA, 0, 0.4)
    elif m.glyph == "dot":
        cv2.circle(canvas, (x + w // 2, mid), 3 * s, c, -1, cv2.LINE_AA)
    elif m.glyph == "ring":
        cv2.circle(canvas, (x + w // 2, mid), 4 * s, c, s, cv2.LINE_AA)
    elif m.glyph == "cross":
        cv2.drawMarker(canvas, (x + w // 2, mid), c, cv2.MARKER_TILTED_CROSS, 8 * s, s,
                       cv2.LINE_AA)
    elif m.glyph == "box":
        cv2.rectangle(canvas, (x + 1, y - h), (x + w - 1, y), c, s, cv2.LINE_AA)
    elif m.glyph == "swatch":
        cv2.rectangle(canvas, (x, y - h), (x + w, y), c, -1)


def legend_size(marks: Sequence[Mark], scale: int) -> tuple[int, int]:
    size, thick = 0.42 * scale, scale
    width = max((cv2.getTextSize(m.text, FONT, size, thick)[0][0] for m in marks), default=0)
    return width + 30 * scale, int(17 * scale) * len(marks) + 8 * scale


def best_corner(occupied: NDArray[np.bool_], w: int, h: int) -> tuple[int, int]:
    """The top-left of the w x h corner box that covers the fewest drawn pixels."""
    H, W = occupied.shape
    w, h = min(w, W), min(h, H)
    corners = [(0, 0), (W - w, 0), (0, H - h), (W - w, H - h)]
    return min(corners, key=lambda p: int(occupied[p[1]:p[1] + h, p[0]:p[0] + w].sum()))


def draw_legend(canvas: Image, marks: Sequence[Mark], scale: int,
                occupied: NDArray[np.bool_] | None = None) -> tuple[Image, int, int, int, int]:
    """The legend in a darkened corner box, or in a panel added on the right when every corner
    would hide part of the drawing; the (maybe wider) picture and the box's (x, y, w, h)."""
    if not marks:
        return canvas, 0, 0, 0, 0
    w, h = legend_size(marks, scale)
    if occupied is None:
        occupied = np.zeros(canvas.shape[:2], bool)
    x0, y0 = best_corner(occupied, w, h)
    if occupied[y0:y0 + h, x0:x0 + w].any() or h > canvas.shape[0]:
        panel = np.full((max(canvas.shape[0], h), canvas.shape[1] + w, 3), 24, np.uint8)
        panel[:canvas.shape[0], :canvas.shape[1]] = canvas
        canvas, x0, y0 = panel, canvas.shape[1], 0
    w, h = min(w, canvas.shape[1] - x0), min(h, canvas.shape[0] - y0)
    roi = canvas[y0:y0 + h, x0:x0 + w]
    roi[:] = (roi.astype(np.float32) * 0.3).astype(np.uint8)
    line_h = int(17 * scale)
    for i, m in enumerate(marks):
        y = y0 + line_h * (i + 1)
        if m.glyph != "text":
            _glyph(canvas, m, x0 + 6 * scale, y - 2 * scale, scale)
        cv2.putText(canvas, m.text, (x0 + 24 * scale, y - 3 * scale), FONT, 0.42 * scale,
                    TEXT if m.glyph != "text" else m.colour, scale, cv2.LINE_AA)
    return canvas, x0, y0, w, h

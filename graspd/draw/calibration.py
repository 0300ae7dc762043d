"""``graspd calibrate --out PIC.png``: the board view with what the fit found and how well.

On the view lying on the table (raw pixels, as the camera saw it): every detected inner corner
(green circle), the table frame's axes from its origin (x red, y blue, three squares long, drawn
through the lens when there is one), and each corner's residual, from its true board position to
where the fit puts it, magnified by a power of ten (yellow); the legend says by how much.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
SHIFT = 4  # fractional bits of the drawn coordinates


def _pt(p: Array) -> tuple[int, int]:
    return round(float(p[0] - 0.5) * (1 << SHIFT)), round(float(p[1] - 0.5) * (1 << SHIFT))


def draw_calibration(grey: NDArray[np.uint8], corners_px: Array, fitted_mm: Array,
                     true_mm: Array, mm_to_raw_px: Callable[[Array], Array],
                     square_mm: float) -> NDArray[np.uint8]:
    """The annotated view (BGR). ``corners_px``: detected corners (raw pixels); ``fitted_mm``:
    where the fit puts them on the table; ``true_mm``: where they are on the board;
    ``mm_to_raw_px``: the fitted table-to-image map (through the lens, if any)."""
    canvas = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    h, w = grey.shape
    r = max(2, round(min(w, h) / 160))
    for p in corners_px:
        cv2.circle(canvas, _pt(p), r << SHIFT, (0, 200, 0), 1, cv2.LINE_AA, SHIFT)
    axes = mm_to_raw_px(np.array([[0.0, 0.0], [3 * square_mm, 0.0], [0.0, 3 * square_mm]]))
    for end, colour, name in ((axes[1], (0, 0, 230), "x"), (axes[2], (230, 80, 0), "y")):
        cv2.arrowedLine(canvas, _pt(axes[0]), _pt(end), colour, 2, cv2.LINE_AA, SHIFT, 0.08)
        cv2.putText(canvas, name, (int(end[0]) + 4, int(end[1]) + 4),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    residual = fitted_mm - true_mm
    dist = np.hypot(residual[:, 0], residual[:, 1])
    rms = float(np.sqrt(np.mean(dist**2))) if dist.size else 0.0
    # Magnified so the largest residual is drawn about half a square long (a power of 10).
    gain = float(10 ** np.floor(np.log10(max(0.5 * square_mm / max(dist.max(), 1e-6), 1.0))))
    tips = mm_to_raw_px(true_mm + gain * residual)
    for p, q in zip(mm_to_raw_px(true_mm), tips, strict=True):
        cv2.line(canvas, _pt(p), _pt(q), (0, 220, 255), 1, cv2.LINE_AA, SHIFT)
    legend = (f"{len(corners_px)} corners, residual rms {rms:.3f} mm, max {dist.max():.3f} mm,"
              f" drawn x{gain:g}")
    for thick, colour in ((3, (0, 0, 0)), (1, (0, 220, 255))):
        cv2.putText(canvas, legend, (8, h - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, thick,
                    cv2.LINE_AA)
    return np.asarray(canvas, np.uint8)

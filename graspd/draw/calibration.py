"""The picture of a chessboard calibration (``graspd calibrate --out``): what was found.

Each detected inner corner as a ring, its fit residual as a line magnified ``RESIDUAL_GAIN``
times (from where the homography puts the board's corner to where it was seen), the table
axes from the origin (x red, y green, ``AXIS_MM`` long each), and a legend with the fit's rms
and maximum residual. Everything comes from the fit itself, so the picture shows exactly what
``--write`` would store.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.draw.legend import Image, Mark, draw_legend
from graspd.draw.plan import to_bgr
from graspd.vision.calibrate import BoardCalibration

CORNER = (0, 215, 255)
RESIDUAL = (255, 60, 220)
X_AXIS = (0, 0, 255)
Y_AXIS = (0, 200, 0)
TEXT = (255, 255, 255)
RESIDUAL_GAIN = 20.0
AXIS_MM = 50.0


def draw_calibration(image: NDArray[np.generic], fit: BoardCalibration) -> Image:
    """The frame the board was found in, with corners, residuals, axes and a legend."""
    canvas = to_bgr(image)
    base = canvas.copy()
    scale = max(1, round(max(canvas.shape[:2]) / 640))
    cal = Calibration(fit.H, fit.mm_per_px)
    seen = np.asarray(fit.corners_px, dtype=float)
    fitted = cal.mm_to_px(np.asarray(fit.corners_mm, dtype=float))
    for p, q in zip(seen, fitted, strict=True):
        tip = q + RESIDUAL_GAIN * (p - q)
        cv2.line(canvas, _pt(q), _pt(tip), RESIDUAL, scale, cv2.LINE_AA)
        cv2.circle(canvas, _pt(p), 4 * scale, CORNER, scale, cv2.LINE_AA)
    origin = cal.mm_to_px(np.zeros((1, 2)))[0]
    for axis, colour, name in ((np.array([AXIS_MM, 0.0]), X_AXIS, "x"),
                               (np.array([0.0, AXIS_MM]), Y_AXIS, "y")):
        end = cal.mm_to_px(axis.reshape(1, 2))[0]
        cv2.arrowedLine(canvas, _pt(origin), _pt(end), colour, 2 * scale, cv2.LINE_AA, 0, 0.15)
        cv2.putText(canvas, name, _pt(end + 6 * scale * (end - origin) / max(
            1e-9, float(np.hypot(*(end - origin))))), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale,
                    colour, 2 * scale, cv2.LINE_AA)
    marks = [Mark("ring", CORNER, f"inner corner found ({len(seen)})"),
             Mark("line", RESIDUAL, f"fit residual x{RESIDUAL_GAIN:g} (rms {fit.rms_mm:.3f} mm,"
                                    f" max {fit.max_mm:.3f} mm)"),
             Mark("arrow", X_AXIS, f"table x, {AXIS_MM:g} mm from the origin"),
             Mark("arrow", Y_AXIS, f"table y, {AXIS_MM:g} mm"),
             Mark("text", TEXT, f"{fit.mm_per_px:.4g} mm/px at the image centre")]
    occupied = np.any(canvas != base, axis=2)
    canvas, *_ = draw_legend(canvas, marks, scale, occupied)
    return canvas


def _pt(p: NDArray[np.float64]) -> tuple[int, int]:
    return round(float(p[0])), round(float(p[1]))

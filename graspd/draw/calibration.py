"""The picture of a chessboard calibration (``graspd calibrate --out``): what was found.

Drawn on the view lying on the table, in its raw pixels as the camera saw it: each detected
inner corner as a ring, its fit residual as a line magnified ``RESIDUAL_GAIN`` times (from
where the fit puts the board's corner to where it was seen), the table axes from the origin (x
red, y green, ``AXIS_MM`` long each), and a legend with the fit's rms and maximum residual.
With a lens model the fitted positions and the axes go through the lens (the homography is
for undistorted frames), so straight table lines may be drawn curved, as the camera sees them.
Everything comes from the fit itself, so the picture shows exactly what ``--write`` would store.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.draw.labels import drawn_mask
from graspd.draw.legend import TEXT, Image, Mark, draw_legend
from graspd.draw.plan import line_scale, to_bgr
from graspd.vision.calibrate import BoardCalibration
from graspd.vision.lens import Lens

Array = NDArray[np.float64]
CORNER = (0, 215, 255)
RESIDUAL = (255, 60, 220)
X_AXIS = (0, 0, 255)
Y_AXIS = (0, 200, 0)
RESIDUAL_GAIN = 20.0
AXIS_MM = 50.0
AXIS_STEPS = 16  # segments of a drawn axis (curved through a lens); a multiple of 4


def draw_calibration(image: NDArray[np.generic], fit: BoardCalibration, lens: Lens | None = None,
                     seen_px: Array | None = None) -> Image:
    """The frame the board was found in, with corners, residuals, axes and a legend.

    ``fit`` is the table view's homography; with ``lens`` (a multi-view fit) it maps
    undistorted pixels and ``seen_px`` are that view's raw corners in ``fit.corners_mm``
    order (default: ``fit.corners_px``, the corners the homography was fitted on)."""
    canvas = to_bgr(image)
    base = canvas.copy()
    scale = line_scale(canvas)
    cal = Calibration(fit.H, fit.mm_per_px)

    def to_raw(mm: Array) -> Array:
        px = cal.mm_to_px(mm)
        return lens.distort_points(px) if lens is not None else px

    seen = np.asarray(fit.corners_px if seen_px is None else seen_px, dtype=float)
    fitted = to_raw(np.asarray(fit.corners_mm, dtype=float))
    for p, q in zip(seen, fitted, strict=True):
        tip = q + RESIDUAL_GAIN * (p - q)
        cv2.line(canvas, _pt(q), _pt(tip), RESIDUAL, scale, cv2.LINE_AA)
        cv2.circle(canvas, _pt(p), 4 * scale, CORNER, scale, cv2.LINE_AA)
    t = np.linspace(0.0, AXIS_MM, AXIS_STEPS + 1)[:, None]
    for direction, colour, name in ((np.array([1.0, 0.0]), X_AXIS, "x"),
                                    (np.array([0.0, 1.0]), Y_AXIS, "y")):
        path = to_raw(t * direction)
        pts = [_pt(p) for p in path]
        cv2.polylines(canvas, [np.array(pts, np.int32)], False, colour, 2 * scale, cv2.LINE_AA)
        # The head: 0.15 of the axis long, on its last quarter.
        cv2.arrowedLine(canvas, pts[-1 - AXIS_STEPS // 4], pts[-1], colour, 2 * scale,
                        cv2.LINE_AA, 0, 0.6)
        end, before = path[-1], path[0]
        away = (end - before) / max(1e-9, float(np.hypot(*(end - before))))
        cv2.putText(canvas, name, _pt(end + 6 * scale * away), cv2.FONT_HERSHEY_SIMPLEX,
                    0.6 * scale, colour, 2 * scale, cv2.LINE_AA)
    lens_note = ", through the lens" if lens is not None else ""
    marks = [Mark("ring", CORNER, f"inner corner found ({len(seen)})"),
             Mark("line", RESIDUAL, f"fit residual x{RESIDUAL_GAIN:g} (rms {fit.rms_mm:.3f} mm,"
                                    f" max {fit.max_mm:.3f} mm)"),
             Mark("arrow", X_AXIS, f"table x, {AXIS_MM:g} mm from the origin{lens_note}"),
             Mark("arrow", Y_AXIS, f"table y, {AXIS_MM:g} mm"),
             Mark("text", TEXT, f"{fit.mm_per_px:.4g} mm/px at the image centre")]
    occupied = drawn_mask(canvas, base, grow_px=0)
    canvas, *_ = draw_legend(canvas, marks, scale, occupied)
    return canvas


def _pt(p: NDArray[np.float64]) -> tuple[int, int]:
    return round(float(p[0])), round(float(p[1]))

"""Camera-to-table calibration from one top view of a chessboard lying on the table.

OpenCV finds the board's inner corners (``findChessboardCorners``, refined by
``cornerSubPix``); a least-squares homography (``findHomography``) maps them to their
positions on the board in millimetres. The table frame this defines:

* origin at the inner corner nearest the image's top-left corner,
* x along the board's rows, the way closest to the image's +x, y along its columns,
* the same handedness as the image (DESIGN section 2), whichever way OpenCV listed the corners.

``--board COLSxROWS`` counts *inner* corners (a board of 9 x 7 squares has 8 x 6), as OpenCV
does. Pixel coordinates follow graspd: the origin is the top-left pixel's corner, so OpenCV's
centre-based corner positions are shifted by half a pixel.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.errors import InputError
from graspd.vision.io import Grey

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BoardCalibration:
    """The fitted image-to-table homography and how well it fits the board."""

    H: Array  # 3x3, table_mm ~ H @ [x_px, y_px, 1], H[2, 2] = 1
    mm_per_px: float  # local scale at the image centre
    corners_px: Array  # (rows*cols, 2) detected inner corners, row by row in the table frame
    corners_mm: Array  # their board positions
    rms_mm: float  # fit residual over the corners
    max_mm: float

    @property
    def calibration(self) -> Calibration:
        return Calibration(self.H, self.mm_per_px)


def parse_board(spec: str) -> tuple[int, int]:
    """``"8x6"`` -> (8, 6) inner corners; anything else is an :class:`InputError`."""
    m = re.fullmatch(r"\s*(\d{1,6})\s*[xX]\s*(\d{1,6})\s*", spec)  # int() of 5000 digits fails
    shown = spec if len(spec) <= 24 else spec[:21] + "..."
    if not m:
        raise InputError(f"calibrate: --board {shown!r} is not COLSxROWS (inner corners, e.g. "
                         "8x6)")
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 2 or rows < 2 or cols > 100 or rows > 100:
        raise InputError(f"calibrate: --board {shown!r} needs 2 to 100 inner corners each way")
    return cols, rows


def local_scale(H: Array, at_px: tuple[float, float]) -> float:
    """mm per pixel of the homography at a pixel: sqrt of its Jacobian determinant there."""
    x, y = at_px
    w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    p = (H[:2, :2] @ np.array([x, y]) + H[:2, 2]) / w
    J = (H[:2, :2] - np.outer(p, H[2, :2])) / w
    return float(np.sqrt(abs(np.linalg.det(J))))


def _oriented_grid(grid: Array) -> Array:
    """The corner grid (rows, cols, 2) re-listed so the table frame is as the docstring says."""
    rows, cols = grid.shape[:2]
    candidates = []
    for flip in (False, True):
        g0 = np.swapaxes(grid, 0, 1) if flip else grid
        for k in range(4):
            g = np.rot90(g0, k, axes=(0, 1))
            if g.shape[:2] != (rows, cols):
                continue
            along = (g[:, -1] - g[:, 0]).mean(axis=0)  # +x of the table: along a row
            down = (g[-1, :] - g[0, :]).mean(axis=0)  # +y: down a column
            if along[0] * down[1] - along[1] * down[0] <= 0:
                continue  # mirrored: not the image's handedness
            candidates.append((float(np.hypot(*g[0, 0])), -along[0] / np.hypot(*along), g))
    candidates.sort(key=lambda c: (round(c[0], 6), c[1]))
    return np.ascontiguousarray(candidates[0][2])


MIN_SQUARE_PX = 4  # a chessboard square smaller than this cannot be found


def calibrate_board(grey: Grey, cols: int, rows: int, square_mm: float) -> BoardCalibration:
    """Find a ``cols`` x ``rows`` (inner corners) chessboard and fit the homography."""
    if not (square_mm > 0 and math.isfinite(square_mm)):
        raise InputError(f"calibrate: --square-mm must be positive, not {square_mm:g}")
    h, w = grey.shape
    need = [MIN_SQUARE_PX * (n + 1) for n in sorted((cols, rows))]
    small, large = sorted((w, h))
    if small < need[0] or large < need[1]:
        raise InputError(f"calibrate: a {w}x{h} image cannot show a board of {cols}x{rows} inner "
                         f"corners (at least {need[0]}x{need[1]} px: {MIN_SQUARE_PX} px a square)")
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    try:
        found, corners = cv2.findChessboardCorners(grey, (cols, rows), flags=flags)
    except cv2.error:  # OpenCV's own asserts on degenerate images: no board to be found
        found = False
    if not found:
        raise InputError(f"calibrate: no chessboard with {cols}x{rows} inner corners found "
                         f"(check --board counts inner corners and the whole board is visible)")
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    corners = cv2.cornerSubPix(grey, corners.astype(np.float32), (5, 5), (-1, -1), criteria)
    grid = _oriented_grid(corners.reshape(rows, cols, 2).astype(float) + 0.5)
    px = grid.reshape(-1, 2)
    r, c = np.mgrid[0:rows, 0:cols]
    mm = np.stack([c.ravel(), r.ravel()], axis=1).astype(float) * square_mm
    H, _ = cv2.findHomography(px, mm, 0)
    if H is None or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
        raise InputError("calibrate: the board corners do not determine a homography")
    H = H / H[2, 2]
    residual = np.hypot(*(Calibration(H, 1.0).px_to_mm(px) - mm).T)
    return BoardCalibration(H, local_scale(H, (w / 2, h / 2)), px, mm,
                            float(np.sqrt(np.mean(residual**2))), float(residual.max()))

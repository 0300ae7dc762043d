"""Camera-to-table calibration from top views of a chessboard: the homography, and the lens.

With one view, the homography alone (below). With several (``calibrate_lens``), OpenCV's
``calibrateCamera`` fits the intrinsics and distortion on all of them, and the homography is
fitted on the undistorted corners of the view lying on the table (the first, unless told).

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
from graspd.vision.lens import Lens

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


def find_corners(grey: Grey, cols: int, rows: int) -> Array:
    """The board's inner corners, sub-pixel, in OpenCV's order and centre-based pixels."""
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
    return np.asarray(corners.reshape(-1, 2), float)


def fit_homography(corners_px: Array, cols: int, rows: int, square_mm: float,
                   size: tuple[int, int]) -> BoardCalibration:
    """The homography from corners (graspd pixels, OpenCV's order) to the board's mm."""
    grid = _oriented_grid(corners_px.reshape(rows, cols, 2))
    px = grid.reshape(-1, 2)
    r, c = np.mgrid[0:rows, 0:cols]
    mm = np.stack([c.ravel(), r.ravel()], axis=1).astype(float) * square_mm
    H, _ = cv2.findHomography(px, mm, 0)
    if H is None or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
        raise InputError("calibrate: the board corners do not determine a homography")
    H = H / H[2, 2]
    residual = np.hypot(*(Calibration(H, 1.0).px_to_mm(px) - mm).T)
    w, h = size
    return BoardCalibration(H, local_scale(H, (w / 2, h / 2)), px, mm,
                            float(np.sqrt(np.mean(residual**2))), float(residual.max()))


def _check_square(square_mm: float) -> None:
    if not (square_mm > 0 and math.isfinite(square_mm)):
        raise InputError(f"calibrate: --square-mm must be positive, not {square_mm:g}")


def calibrate_board(grey: Grey, cols: int, rows: int, square_mm: float) -> BoardCalibration:
    """Find a ``cols`` x ``rows`` (inner corners) chessboard and fit the homography."""
    _check_square(square_mm)
    corners = find_corners(grey, cols, rows) + 0.5
    h, w = grey.shape
    return fit_homography(corners, cols, rows, square_mm, (w, h))


@dataclass(frozen=True)
class LensCalibration:
    """The lens fitted on several views, and the table homography of the view on the table."""

    lens: Lens
    rms_px: float  # calibrateCamera's reprojection rms over all views
    view_rms_px: tuple[float, ...]  # per view
    table_view: int  # index of the view lying on the table
    board: BoardCalibration  # homography fitted on that view's undistorted corners
    raw_corners_px: Array  # that view's detected corners (raw frame), in board.corners order

    @property
    def views(self) -> int:
        return len(self.view_rms_px)


def calibrate_lens(greys: list[Grey], cols: int, rows: int, square_mm: float,
                   table_view: int = 0) -> LensCalibration:
    """Fit intrinsics and distortion on every view (``cv2.calibrateCamera``), then the
    homography on the undistorted corners of ``greys[table_view]``."""
    _check_square(square_mm)
    if len(greys) < 2:
        raise InputError("calibrate: a lens fit needs 2 or more views of the board")
    if not 0 <= table_view < len(greys):
        raise InputError(f"calibrate: --table-view {table_view + 1} is not one of the "
                         f"{len(greys)} images")
    h, w = greys[0].shape
    for g in greys:
        if g.shape != (h, w):
            raise InputError("calibrate: all views must have the same size")
    corners = [find_corners(g, cols, rows) for g in greys]
    r, c = np.mgrid[0:rows, 0:cols]
    obj = np.stack([c.ravel(), r.ravel(), np.zeros(rows * cols)], axis=1) * square_mm
    objs = [obj.astype(np.float32)] * len(greys)
    imgs = [p.astype(np.float32).reshape(-1, 1, 2) for p in corners]
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(objs, imgs, (w, h), None, None)
    view_rms = []
    for o, im, rv, tv in zip(objs, imgs, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(o, rv, tv, K, dist)
        view_rms.append(float(np.sqrt(np.mean(np.sum((proj - im) ** 2, axis=2)))))
    lens = Lens(np.asarray(K, float), np.asarray(dist, float).ravel(), (w, h))
    raw = corners[table_view] + 0.5
    board = fit_homography(lens.undistort_points(raw), cols, rows, square_mm, (w, h))
    # The raw corners in the order the homography listed them (its oriented grid).
    order = _grid_order(lens.undistort_points(raw), board.corners_px)
    return LensCalibration(lens, float(rms), tuple(view_rms), table_view, board, raw[order])


def _grid_order(points: Array, listed: Array) -> NDArray[np.intp]:
    """Index into ``points`` of each of ``listed`` (the same points, re-ordered)."""
    d = np.hypot(*(listed[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    return np.asarray(np.argmin(d, axis=1), np.intp)

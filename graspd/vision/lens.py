"""The camera's lens: intrinsics and distortion (OpenCV's model), points and frames undistorted.

``graspd calibrate`` with several views of a chessboard fits the lens
(``calibration.camera_matrix``, ``dist_coeffs``, ``lens_size_px``) and fits the table homography
on the *undistorted* corners of the view lying on the table, so with a lens model the pipeline
works on undistorted frames: the daemon's frame sources undistort every frame with one remap
table per frame size, computed once (:class:`Undistorter`), and the undistorted image keeps the
camera matrix (``newCameraMatrix = K``), so pixel scale and centre stay where they were.

Pixels follow graspd (origin at the top-left pixel's corner); OpenCV's centre-based
coordinates are shifted by half a pixel at this boundary only.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.config import CalibrationConfig
from graspd.errors import ConfigError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Lens:
    """Camera matrix (OpenCV convention), distortion coefficients, and the frame size fitted."""

    K: Array
    dist: Array
    size: tuple[int, int]  # (width, height)

    @classmethod
    def from_config(cls, cfg: CalibrationConfig) -> Lens | None:
        """The configured lens, or None when the config has no camera matrix."""
        if not cfg.camera_matrix:
            return None
        K = np.asarray(cfg.camera_matrix, float)
        if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ConfigError("config: calibration.camera_matrix needs positive fx and fy")
        w, h = (int(v) for v in cfg.lens_size_px)
        return cls(K, np.asarray(cfg.dist_coeffs, float), (w, h))

    def for_size(self, width: int, height: int) -> Lens:
        """The lens for frames of another size (the same view, scaled)."""
        if (width, height) == self.size:
            return self
        sx, sy = width / self.size[0], height / self.size[1]
        if abs(sx - sy) > 0.01 * max(sx, sy):
            raise ConfigError(f"calibration: the lens was fitted on {self.size[0]}x"
                              f"{self.size[1]} frames, not {width}x{height} (another aspect)")
        S = np.diag([sx, sy, 1.0])
        S[:2, 2] = [0.5 * sx - 0.5, 0.5 * sy - 0.5]  # pixel centres move with the scale
        return Lens(S @ self.K, self.dist, (width, height))

    def undistort_points(self, px: Array) -> Array:
        """Raw image points (N, 2) -> where they are in the undistorted image."""
        p = np.asarray(px, float).reshape(-1, 1, 2) - 0.5
        out = cv2.undistortPoints(p, self.K, self.dist, None, None, self.K,
                                  (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10))
        return np.asarray(out.reshape(-1, 2) + 0.5)

    def distort_points(self, px: Array) -> Array:
        """Undistorted image points (N, 2) -> where the camera sees them in its raw frames."""
        p = np.asarray(px, float).reshape(-1, 2) - 0.5
        ray = np.linalg.solve(self.K, np.vstack([p.T, np.ones(len(p))])).T
        out, _ = cv2.projectPoints(ray.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K,
                                   self.dist)
        return np.asarray(out.reshape(-1, 2) + 0.5)


@dataclass
class Undistorter:
    """Undistorts frames: the remap table for a frame size is computed on its first frame and
    reused for every later one (a frame costs one ``cv2.remap``)."""

    lens: Lens
    _maps: dict[tuple[int, int], tuple[Any, Any]] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    tables_built: int = 0

    def __call__(self, frame: NDArray[Any]) -> NDArray[Any]:
        h, w = frame.shape[:2]
        with self._lock:
            maps = self._maps.get((w, h))
            if maps is None:
                lens = self.lens.for_size(w, h)
                maps = cv2.initUndistortRectifyMap(lens.K, lens.dist, None, lens.K, (w, h),
                                                   cv2.CV_16SC2)
                self._maps[(w, h)] = maps
                self.tables_built += 1
        return np.asarray(cv2.remap(frame, maps[0], maps[1], cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_REPLICATE))

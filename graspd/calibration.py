"""Image pixels <-> table millimetres (DESIGN section 2).

Either a uniform scale and an origin pixel, or a full 3x3 homography from the config. Both
frames have x right and y down, seen from the camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from graspd.config import CalibrationConfig
from graspd.errors import ConfigError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Calibration:
    """A homography H with table_mm ~ H @ [x_px, y_px, 1]."""

    H: Array
    mm_per_px: float

    @classmethod
    def from_scale(cls, mm_per_px: float,
                   origin_px: tuple[float, float] = (0.0, 0.0)) -> Calibration:
        s = float(mm_per_px)
        H = np.array([[s, 0.0, -s * origin_px[0]], [0.0, s, -s * origin_px[1]], [0.0, 0.0, 1.0]])
        return cls(H, s)

    @classmethod
    def from_config(cls, cfg: CalibrationConfig) -> Calibration:
        if not cfg.homography:
            ox, oy = [*cfg.origin_px, 0.0, 0.0][:2]
            return cls.from_scale(cfg.mm_per_px, (ox, oy))
        H = np.asarray(cfg.homography, dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-12:
            raise ConfigError("config: calibration.homography must be an invertible 3x3 matrix")
        H = np.asarray(H / H[2, 2] if H[2, 2] != 0 else H, dtype=np.float64)
        # Local scale at the image origin: sqrt of the Jacobian determinant.
        return cls(H, float(np.sqrt(abs(np.linalg.det(H[:2, :2])))))

    def px_to_mm(self, pts: Array) -> Array:
        """Map (N, 2) pixel points to table millimetres."""
        return _apply(self.H, pts)

    def mm_to_px(self, pts: Array) -> Array:
        """Map (N, 2) table millimetre points back to pixels."""
        return _apply(self.H_inv, pts)

    @cached_property
    def H_inv(self) -> Array:
        """The table-to-image homography, computed once."""
        return np.asarray(np.linalg.inv(self.H), dtype=np.float64)

    def vec_mm_to_px(self, at_mm: Array, vecs: Array) -> Array:
        """Unit directions at points, mapped from the table frame to the image frame."""
        a = self.mm_to_px(at_mm)
        b = self.mm_to_px(at_mm + 1e-3 * vecs)
        d = b - a
        return np.asarray(d / np.linalg.norm(d, axis=-1, keepdims=True))


def _apply(H: Array, pts: Array) -> Array:
    p = np.asarray(pts, dtype=float).reshape(-1, 2)
    q = p @ H[:2, :2].T + H[:2, 2]
    w = p @ H[2, :2] + H[2, 2]
    return np.asarray(q / w[:, None])

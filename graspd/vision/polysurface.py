"""Low-order polynomial surfaces over an image, for slow illumination gradients.

Coordinates are mapped to [-1, 1] (pixel centres) so the normal equations stay well
conditioned; both the adaptive grey threshold and the table estimate fit through these.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def powers(degree: int) -> list[tuple[int, int]]:
    """The (x power, y power) terms of a full polynomial of ``degree``."""
    return [(a, b) for b in range(degree + 1) for a in range(degree + 1 - b)]


def design(cols: NDArray[Any], rows: NDArray[Any], width: int, height: int,
           terms: list[tuple[int, int]]) -> F64:
    """The design matrix (points, terms) of pixel positions in a ``width`` x ``height`` image."""
    u = 2.0 * (np.ravel(cols) + 0.5) / width - 1.0
    v = 2.0 * (np.ravel(rows) + 0.5) / height - 1.0
    return np.stack([u**a * v**b for a, b in terms], axis=1)


def lstsq(a: F64, b: NDArray[Any]) -> F64:
    """Least squares through the (tiny, well-conditioned on [-1, 1]) normal equations."""
    return np.asarray(np.linalg.lstsq(a.T @ a, a.T @ b, rcond=None)[0], np.float64)

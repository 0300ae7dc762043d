"""Shared truths for the vision tests: exact distances to known outlines, rendered scenes."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.vision.render import render_polygons

Array = NDArray[np.float64]


def distance_to_polygon(points: Array, ring: Array) -> Array:
    """Distance of each point to the closed polyline ``ring`` (exact, vectorised)."""
    a = np.asarray(ring, dtype=float)
    b = np.roll(a, -1, axis=0)
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0.0, 1.0)
    d = ap - t[..., None] * ab[None]
    return np.asarray(np.sqrt((d * d).sum(-1)).min(axis=1))


def scene(objects_mm: list[list[Array]], mm_per_px: float = 0.5, width: int = 640,
          height: int = 480, **kw: float) -> tuple[NDArray[np.uint8], Calibration]:
    """Render objects (table mm, origin at the image's top-left) with a uniform scale."""
    cal = Calibration.from_scale(mm_per_px)
    return render_polygons(objects_mm, cal, width, height, **kw), cal  # type: ignore[arg-type]


def shifted(ring: Array, dx: float, dy: float) -> Array:
    return np.asarray(ring, dtype=float) + np.array([dx, dy])

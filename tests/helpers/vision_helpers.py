"""Shared truths for the vision tests: exact distances to known outlines, rendered scenes."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.planner.geometry import point_segment_distance
from graspd.vision.render import render_polygons

Array = NDArray[np.float64]


def distance_to_polygon(points: Array, ring: Array) -> Array:
    """Distance of each point to the closed polyline ``ring`` (exact, vectorised)."""
    a = np.asarray(ring, dtype=float)
    b = np.roll(a, -1, axis=0)
    return np.asarray(point_segment_distance(points[:, None, :], a[None], b[None]).min(axis=1))


def scene(objects_mm: list[list[Array]], mm_per_px: float = 0.5, width: int = 640,
          height: int = 480, **kw: float) -> tuple[NDArray[np.uint8], Calibration]:
    """Render objects (table mm, origin at the image's top-left) with a uniform scale."""
    cal = Calibration.from_scale(mm_per_px)
    return render_polygons(objects_mm, cal, width, height, **kw), cal  # type: ignore[arg-type]


def shifted(ring: Array, dx: float, dy: float) -> Array:
    return np.asarray(ring, dtype=float) + np.array([dx, dy])

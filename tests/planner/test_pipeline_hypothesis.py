"""Random simple polygons, rendered and planned: never a crash, and every grasp reported is in
force closure with the polygon's true normals at its contacts (found independently of the
regions: the inward normal of the polygon edge nearest each contact)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.plan import Pair, Triplet
from graspd.planner import forceclosure
from graspd.planner.pipeline import plan_image
from graspd.vision.render import render_polygons, signed_area

MM_PER_PX = 0.3
CENTER = np.array([96.0, 72.0])


@st.composite
def polygons(draw: st.DrawFn) -> np.ndarray:
    """A star-shaped polygon (simple by construction), or the convex hull of one."""
    n = draw(st.integers(3, 12))
    gaps = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    angles = np.cumsum(gaps) / gaps.sum() * 2 * math.pi + draw(st.floats(0, 2 * math.pi))
    radii = np.array(draw(st.lists(st.floats(15.0, 60.0), min_size=n, max_size=n)))
    poly = CENTER + np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    if draw(st.booleans()):
        poly = poly[ConvexHull(poly).vertices]
    return poly if signed_area(poly) > 0 else poly[::-1]


def true_normals(poly: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """Inward unit normal of the polygon edge nearest each contact (material on the left)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("cej,ej->ce", contacts[:, None, :] - a[None], d)
                / np.einsum("ej,ej->e", d, d), 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    edge = np.argmin(np.linalg.norm(foot - contacts[:, None, :], axis=2), axis=1)
    u = d[edge] / np.linalg.norm(d[edge], axis=1, keepdims=True)
    return np.stack([-u[:, 1], u[:, 0]], axis=1)


def test_every_grasp_is_force_closure_with_the_true_normals() -> None:
    checked: list[int] = []  # grasps checked per example: the loop below must not be vacuous

    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
              database=None)
    @given(polygons())
    def each(poly: np.ndarray) -> None:
        cfg = Config()
        cfg = dataclasses.replace(cfg, calibration=dataclasses.replace(cfg.calibration,
                                                                       mm_per_px=MM_PER_PX))
        img = render_polygons([[poly]], Calibration.from_scale(MM_PER_PX), 640, 480)
        plan = plan_image(img, cfg)
        mu = math.tan(math.radians(cfg.planner.beta_deg))
        grasps: list[Pair | Triplet] = [*plan.pairs, *plan.triplets]
        for grasp in grasps:
            normals = true_normals(poly, grasp.contacts_mm)
            eps = forceclosure.epsilon(grasp.contacts_mm[None], normals[None], mu, CENTER, 30.0)
            assert eps[0] > forceclosure.MIN_EPSILON, (grasp, poly.tolist())
        ids = [r.id for r in plan.regions]
        assert len(ids) == len(set(ids))
        checked.append(len(grasps))

    each()
    # Polygons of 3 to 12 sides, 30 to 120 mm across: most have grasps (a triangle has its
    # triplet); a run where few do would check nothing and pass.
    assert sum(n > 0 for n in checked) >= len(checked) // 2, checked

"""An injected calibration error: the plan's table coordinates are off by exactly it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspd.calibration import Calibration
from graspd.config import load_config
from graspd.fake.physics import polygon_mass_properties
from graspd.fake.scene import build_world, scene_grabber
from graspd.planner.pipeline import plan_image


def planned_and_true_centroid(**scene: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cfg = load_config(None, {"scene.sample": "rectangle", "scene.noise_grey": 0.0,
                             **{f"scene.{k}": v for k, v in scene.items()}})
    cal = Calibration.from_config(cfg.calibration)
    world, sample = build_world(cfg.scene, cal)
    grabbed = scene_grabber(world, sample, cfg.scene, cal).grab()
    assert grabbed is not None
    plan = plan_image(grabbed[0], cfg)
    (obj,) = plan.objects
    _, true_c, _ = polygon_mass_properties(world.objects[0].rings())
    centre = cal.px_to_mm(np.array([[cfg.scene.width_px / 2, cfg.scene.height_px / 2]]))[0]
    return np.array(obj.centroid_mm), true_c, centre


def test_a_shift_moves_the_plan_by_the_shift() -> None:
    planned0, true_c, _ = planned_and_true_centroid()
    planned, _, _ = planned_and_true_centroid(calibration_error_mm=[5.0, -3.0])
    assert planned0 == pytest.approx(true_c, abs=0.3)
    assert planned - planned0 == pytest.approx([5.0, -3.0], abs=0.1)


def test_a_rotation_turns_the_plan_about_the_view_centre() -> None:
    """The rectangle 60 mm off the view's centre: 3 degrees move its plan by 3.1 mm."""
    planned0, _, centre = planned_and_true_centroid(place_mm=[100.0, 100.0])
    planned, _, _ = planned_and_true_centroid(place_mm=[100.0, 100.0],
                                              calibration_error_deg=3.0)
    a = math.radians(3.0)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    assert np.linalg.norm(planned - planned0) > 3.0
    assert planned == pytest.approx(rot @ (planned0 - centre) + centre, abs=0.15)

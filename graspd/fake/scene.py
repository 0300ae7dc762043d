"""The synthetic scene: a bundled sample placed in the fake world, and its top-view camera.

The world holds the sample's polygons in the table frame (where ``scene.place_mm`` puts its
centroid, turned by ``scene.rotate_deg``); the scene frame source renders whatever the world
holds now with the configured calibration, so an object the fake hand lifts or drops shows up
where it really is, and the planner's millimetres are the world's millimetres.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspd.calibration import Calibration
from graspd.config import SceneConfig
from graspd.fake.arm import seeded_error
from graspd.fake.physical_world import PhysicalWorld
from graspd.fake.physics import PhysicsParams
from graspd.fake.world import World, WorldObject
from graspd.samples import Sample, get_sample, shapes
from graspd.vision.render import render_polygons

PolygonSet = Sequence[Sequence[ArrayLike]]  # per object: outer ring, then holes (table mm)


class SceneGrabber:
    """Renders the objects ``snapshot`` returns (the fake world's) as the camera would see them."""

    def __init__(self, snapshot: Callable[[], PolygonSet], cal: Calibration, width_px: int,
                 height_px: int, noise_grey: float = 0.0, seed: int = 0, name: str = "scene",
                 object_grey: float = 40.0, background_grey: float = 200.0) -> None:
        self.snapshot = snapshot
        self.cal = cal
        self.width_px, self.height_px = width_px, height_px
        self.noise_grey = noise_grey
        self.seed = seed
        self.name = name
        self.object_grey, self.background_grey = object_grey, background_grey
        self._n = 0

    paced = True

    def open(self) -> None:
        """Nothing to acquire."""

    def close(self) -> None:
        """Nothing to release."""

    def grab(self) -> tuple[NDArray[np.uint8], str] | None:
        self._n += 1
        img = render_polygons(self.snapshot(), self.cal, self.width_px, self.height_px,
                              object_grey=self.object_grey,
                              background_grey=self.background_grey,
                              noise_sigma=self.noise_grey, seed=self.seed + self._n)
        return img, self.name


def place(scene: SceneConfig, cal: Calibration) -> tuple[float, float]:
    """Table point of the sample's centroid: ``place_mm``, or the middle of the view."""
    if len(scene.place_mm) >= 2:
        return float(scene.place_mm[0]), float(scene.place_mm[1])
    mid = cal.px_to_mm(np.array([[scene.width_px / 2.0, scene.height_px / 2.0]]))[0]
    return float(mid[0]), float(mid[1])


def sample_objects(scene: SceneConfig, cal: Calibration) -> tuple[Sample, list[WorldObject]]:
    """The configured sample's objects, placed and turned, as world objects."""
    sample = get_sample(scene.sample)
    polys = shapes.transformed(shapes.centred(sample.polygons), angle_deg=scene.rotate_deg,
                               offset=place(scene, cal))
    objects = [WorldObject(f"{sample.name}{i if i else ''}", rings[0], tuple(rings[1:]))
               for i, rings in enumerate(polys)]
    return sample, objects


def physics_params(scene: SceneConfig) -> PhysicsParams:
    """The table's materials and the fingers' elasticity that ``[scene]`` describes."""
    return PhysicsParams(density_kg_m3=scene.density_kg_m3, height_mm=scene.height_mm,
                         mu_finger=scene.mu_finger, mu_table=scene.mu_table,
                         mu_objects=scene.mu_objects,
                         stiffness_n_per_mm=scene.finger_stiffness_n_per_mm,
                         full_scale_n=scene.finger_full_scale_n)


def build_world(scene: SceneConfig, cal: Calibration) -> tuple[World, Sample]:
    """A fake world holding the configured sample."""
    sample, objects = sample_objects(scene, cal)
    if scene.physics:
        return PhysicalWorld(objects, params=physics_params(scene)), sample
    return World(objects), sample


def snapshot(world: World) -> PolygonSet:
    """What the camera sees: every object's rings, as they are now."""
    return [list(o.rings()) for o in world.objects]


def calibration_error(scene: SceneConfig) -> tuple[float, float, float]:
    """The injected calibration error (dx mm, dy mm, rotation deg): fixed part plus one
    draw seeded by ``scene.seed``."""
    e = seeded_error([scene.seed, 1], scene.calibration_error_sigma_mm,
                     scene.calibration_error_sigma_deg, scene.calibration_error_mm,
                     scene.calibration_error_deg)
    return e.x_mm, e.y_mm, e.theta_deg


def true_calibration(scene: SceneConfig, cal: Calibration) -> Calibration:
    """The map the synthetic camera really has, when ``cal`` (what graspd believes) is off by
    the injected error E: the plan's table point is E(true point), so true = E^-1 o cal. E
    turns about the view's centre, then shifts."""
    dx, dy, dt = calibration_error(scene)
    if dx == 0.0 and dy == 0.0 and dt == 0.0:
        return cal
    cx, cy = cal.px_to_mm(np.array([[scene.width_px / 2.0, scene.height_px / 2.0]]))[0]
    a = np.radians(dt)
    c, s = np.cos(a), np.sin(a)
    rot = np.array([[c, -s], [s, c]])
    centre = np.array([cx, cy])
    e = np.eye(3)
    e[:2, :2] = rot
    e[:2, 2] = centre - rot @ centre + np.array([dx, dy])
    h = np.linalg.inv(e) @ cal.H
    return Calibration(h / h[2, 2], cal.mm_per_px)


def scene_grabber(world: World, sample: Sample, scene: SceneConfig,
                  cal: Calibration) -> SceneGrabber:
    """The synthetic camera over ``world``, in the sample's grey levels, through the true map
    (``cal`` off by the configured calibration error)."""
    cal = true_calibration(scene, cal)
    return SceneGrabber(lambda: snapshot(world), cal, scene.width_px, scene.height_px,
                        scene.noise_grey, scene.seed, name=f"scene {sample.name}",
                        object_grey=sample.object_grey, background_grey=sample.background_grey)

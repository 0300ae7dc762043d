"""The synthetic scene: a bundled sample placed in the fake world, and its top-view camera.

The world holds the sample's polygons in the table frame (where ``scene.place_mm`` puts its
centroid, turned by ``scene.rotate_deg``); the scene frame source renders whatever the world
holds now with the configured calibration, so an object the fake hand lifts or drops shows up
where it really is, and the planner's millimetres are the world's millimetres.
"""

from __future__ import annotations

import numpy as np

from graspd.calibration import Calibration
from graspd.config import CameraConfig, SceneConfig
from graspd.drivers.camera import FrameSource, PolygonSet, SceneGrabber
from graspd.fake.physical_world import PhysicalWorld
from graspd.fake.world import World, WorldObject
from graspd.samples import Sample, get_sample, shapes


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


def build_world(scene: SceneConfig, cal: Calibration) -> tuple[World, Sample]:
    """A fake world holding the configured sample."""
    sample, objects = sample_objects(scene, cal)
    if scene.physics:
        return PhysicalWorld(objects, params=scene.physics_params()), sample
    return World(objects), sample


def snapshot(world: World) -> PolygonSet:
    """What the camera sees: every object's rings, as they are now."""
    return [list(o.rings()) for o in world.objects]


def scene_source(world: World, sample: Sample, cam: CameraConfig, scene: SceneConfig,
                 cal: Calibration) -> FrameSource:
    """The synthetic camera over ``world``, in the sample's grey levels."""
    grabber = SceneGrabber(lambda: snapshot(world), cal, scene.width_px, scene.height_px,
                           scene.noise_grey, scene.seed, name=f"scene {sample.name}",
                           object_grey=sample.object_grey,
                           background_grey=sample.background_grey)
    return FrameSource(grabber, rate_hz=cam.rate_hz, frame_timeout_s=cam.frame_timeout_s)

"""Frame sources: replay order and looping, the synthetic scene, camera faults, no hangs."""

from __future__ import annotations

import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from graspd.calibration import Calibration
from graspd.config import CameraConfig, Config, SceneConfig
from graspd.drivers.camera import (
    CameraError,
    CameraGrabber,
    FrameSource,
    Grabber,
    Grey,
    ReplayGrabber,
    replay_files,
)
from graspd.drivers.factory import make_frames
from graspd.fake.scene import SceneGrabber, build_world
from graspd.fake.world import World, sample_object


def write_images(d: Path, greys: list[int]) -> list[Path]:
    paths = []
    for i, g in enumerate(greys):
        p = d / f"frame{i:02d}.png"
        cv2.imwrite(str(p), np.full((24, 32), g, np.uint8))
        paths.append(p)
    (d / "notes.txt").write_text("not an image")
    return paths


async def test_replay_loops_in_name_order(tmp_path: Path) -> None:
    write_images(tmp_path, [10, 20, 30])
    src = FrameSource(ReplayGrabber.from_spec(str(tmp_path)), rate_hz=200.0,
                      frame_timeout_s=2.0)
    src.start()
    try:
        last = 0
        for _ in range(5):
            f = await src.wait_frame(newer_than=last)
            assert f.id > last
            # Frame n is file (n - 1) mod 3 in name order, however many frames were skipped.
            assert int(f.image[0, 0]) == [10, 20, 30][(f.id - 1) % 3]
            assert f.origin.endswith(f"frame{(f.id - 1) % 3:02d}.png")
            last = f.id
    finally:
        src.stop()


def test_replay_glob_and_empty_specs(tmp_path: Path) -> None:
    write_images(tmp_path, [1, 2])
    assert [p.name for p in replay_files(str(tmp_path / "*.png"))] == ["frame00.png",
                                                                     "frame01.png"]
    with pytest.raises(CameraError, match="no image files match"):
        ReplayGrabber.from_spec(str(tmp_path / "*.jpg"))
    with pytest.raises(CameraError, match=r"camera\.replay is empty"):
        ReplayGrabber.from_spec("")


async def test_a_finished_replay_is_a_fault(tmp_path: Path) -> None:
    write_images(tmp_path, [5, 6])
    src = FrameSource(ReplayGrabber.from_spec(str(tmp_path), loop=False), rate_hz=200.0,
                      frame_timeout_s=5.0)
    src.start()
    try:
        with pytest.raises(CameraError, match="ended after 2 images"):
            while True:
                await src.wait_frame(newer_than=src.latest.id if src.latest else 0)
        assert src.fault is not None and "ended" in src.fault
        assert src.frames == 2
    finally:
        src.stop()


async def test_scene_renders_the_world_from_above() -> None:
    world = World([sample_object("box", 100.0, 60.0)])
    cal = Calibration.from_scale(1.0)

    def polygons() -> list[list[np.ndarray]]:
        return [list(o.rings()) for o in world.objects]

    src = FrameSource(SceneGrabber(polygons, cal, 200, 120), rate_hz=100.0, frame_timeout_s=2.0)
    src.start()
    try:
        f = await src.wait_frame()
        assert f.image.shape == (120, 200)
        # The box spans x 0..200, y 20..100 mm = px at 1 mm/px.
        assert f.image[60, 100] < 100 and f.image[10, 100] > 150 and f.image[110, 100] > 150
        world.clear_objects()
        # f2 is the latest frame after the clear (it may have been grabbed before it), f3 is
        # delivered after the clear, so f4 was grabbed after it: surely without the box.
        f2 = await src.wait_frame(newer_than=f.id)
        f3 = await src.wait_frame(newer_than=f2.id)
        f4 = await src.wait_frame(newer_than=f3.id)
        assert f4.image[60, 100] > 150
    finally:
        src.stop()


async def test_camera_that_stops_delivering_is_reported(tmp_path: Path) -> None:
    video = tmp_path / "short.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), 10, (64, 48))
    for i in range(3):
        w.write(np.full((48, 64, 3), 60 + 40 * i, np.uint8))
    w.release()
    src = FrameSource(CameraGrabber(str(video)), rate_hz=30.0, frame_timeout_s=0.3)
    src.start()
    try:
        f = await src.wait_frame()
        assert f.image.shape == (48, 64) and f.image.dtype == np.uint8
        with pytest.raises(CameraError, match="no new frame"):
            while True:
                f = await src.wait_frame(newer_than=f.id)
        assert src.fault is not None and "no new frame" in src.fault
    finally:
        src.stop()


async def test_camera_that_cannot_open_is_reported() -> None:
    src = FrameSource(CameraGrabber("/nonexistent/video9"), rate_hz=30.0, frame_timeout_s=5.0)
    src.start()
    try:
        with pytest.raises(CameraError, match="cannot open"):
            await src.wait_frame()
    finally:
        src.stop()


class Stuck(Grabber):
    """A driver call that never returns (a wedged camera)."""

    name = "stuck"

    def __init__(self) -> None:
        self.release = threading.Event()

    def grab(self) -> tuple[Grey, str] | None:
        self.release.wait(10.0)
        return None


async def test_a_wedged_grabber_is_a_fault_not_a_hang() -> None:
    g = Stuck()
    src = FrameSource(g, rate_hz=10.0, frame_timeout_s=0.2)
    src.start()
    try:
        with pytest.raises(CameraError, match="stuck: no frame yet"):
            await src.wait_frame()
        src.stop(join_s=0.05)  # returns although the thread is still stuck
    finally:
        g.release.set()


def test_make_frames_follows_the_config(tmp_path: Path) -> None:
    cal = Calibration.from_scale(0.5)

    def frames(cam: CameraConfig) -> FrameSource:
        return make_frames(Config(camera=cam), cal, None, None)

    with pytest.raises(CameraError, match=r"needs the fake world"):
        frames(CameraConfig(source="scene"))
    write_images(tmp_path, [1])
    src = frames(CameraConfig(source="replay", replay=str(tmp_path), rate_hz=3.0))
    assert isinstance(src.grabber, ReplayGrabber) and src.rate_hz == 3.0
    cam = frames(CameraConfig(source="camera", device="2", frame_timeout_s=1.5))
    assert isinstance(cam.grabber, CameraGrabber) and cam.frame_timeout_s == 1.5


async def test_the_scene_source_shows_the_configured_sample() -> None:
    cal = Calibration.from_scale(0.5)
    cfg = SceneConfig(sample="nut", place_mm=[100.0, 80.0], noise_grey=0.0)
    world, sample = build_world(cfg, cal)
    (nut,) = world.objects
    assert len(nut.holes) == 1
    centre = np.array([100.0, 80.0])
    assert not nut.contains(centre)  # the hole is at the placed centroid
    assert nut.contains(centre + np.array([25.0, 0.0]))  # 70 mm across flats, 30 mm hole
    src = make_frames(Config(camera=CameraConfig(source="scene", rate_hz=50.0), scene=cfg), cal,
                      world, sample)
    src.start()
    try:
        f = await src.wait_frame()
        # The nut is light on dark: material bright, hole and background dark.
        assert f.image[160, 250] > 150 and f.image[160, 200] < 100 and f.image[10, 10] < 100
    finally:
        src.stop()

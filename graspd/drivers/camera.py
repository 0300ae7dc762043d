"""Frame sources: an OpenCV camera or a replay of image files (the scene: graspd.fake.scene).

Each source runs its blocking work (``VideoCapture.read``, file decoding, rendering) in a
thread of its own and keeps only the latest frame, so the event loop never waits on a camera
and a slow consumer never builds a backlog. A source that delivers nothing for
``frame_timeout_s`` (unplugged camera, stalled stream, a replay that ended, a grabber that
raised) is reported through :attr:`FrameSource.fault` and :meth:`FrameSource.wait_frame`
raises :class:`CameraError` after at most that long: a fault, never a hang.

Frames are grey uint8 (``graspd.vision.io.to_grey``) or, for a source built with ``colour``
(the background segmentation, which separates a coloured object from a table of its own grey),
BGR uint8 when the camera or file has colour; either is what planning takes. Only the latest
frame is kept, so memory stays bounded either way. A source built with an ``undistort``
(graspd.drivers.factory, from ``calibration.camera_matrix``) undistorts every frame before it
is published, through one remap table per frame size computed on the first frame
(graspd.vision.lens).
"""

from __future__ import annotations

import asyncio
import contextlib
import glob
import itertools
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from graspd import logs
from graspd.errors import CameraError, GraspdError, InputError, SourceEnded
from graspd.vision.header import MAX_INPUT_MPX
from graspd.vision.io import colour_of, limit_size, limited_size, read_image, to_grey
from graspd.vision.lens import Undistorter

log = logs.get("frames")

Grey = NDArray[np.uint8]
Pixels = NDArray[np.uint8]  # (H, W) grey or (H, W, 3) BGR
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


@dataclass(frozen=True)
class Frame:
    """One frame (grey, or BGR) with its sequence number and capture times."""

    id: int
    image: Pixels
    time: float  # time.monotonic() at capture
    wall_time: float  # time.time() at capture
    origin: str  # what produced it: camera device, replay file, scene sample

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])


class Grabber(Protocol):
    """The blocking part of a source; every method runs in the source's thread.

    A protocol, so that the fake scene (:mod:`graspd.fake.scene`) is a grabber without
    importing the drivers; the defaults below serve the grabbers that subclass it.
    """

    name: str = "source"
    paced: bool = True  # sleep between frames to hold the rate (a camera paces itself)

    def open(self) -> None:
        """Acquire the device (may block)."""

    def grab(self) -> tuple[Pixels, str] | None:
        """One frame and its origin, None for "nothing this time", SourceEnded when finished."""
        ...

    def close(self) -> None:
        """Release the device."""


class FrameSource:
    """A grabber in a thread, its latest frame, and its fault state."""

    def __init__(self, grabber: Grabber, *, rate_hz: float, frame_timeout_s: float,
                 retry_s: float = 0.05, undistort: Undistorter | None = None) -> None:
        self.grabber = grabber
        self.undistort = undistort
        self.rate_hz = rate_hz
        self.frame_timeout_s = frame_timeout_s
        self.retry_s = retry_s
        self.frames = 0
        self._latest: Frame | None = None
        self._error: str | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = 0.0
        self._ids = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._event: asyncio.Event | None = None

    @property
    def name(self) -> str:
        return self.grabber.name

    def start(self) -> None:
        """Start the grabbing thread (call from the event loop that will wait for frames)."""
        try:
            self._loop = asyncio.get_running_loop()
            self._event = asyncio.Event()
        except RuntimeError:
            self._loop = None
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"frames-{self.name}",
                                        daemon=True)
        self._thread.start()

    def stop(self, join_s: float = 1.0) -> None:
        """Ask the thread to end; a thread stuck in a driver call is left behind (daemon)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(join_s)

    @property
    def latest(self) -> Frame | None:
        with self._lock:
            return self._latest

    @property
    def fault(self) -> str | None:
        """Why the source is not delivering, or None while frames keep coming.

        The text changes only when the kind of fault does (not with the time since the last
        frame: ``status`` has that as ``camera.age_s``), so it is reported once per kind.
        """
        with self._lock:
            latest, error = self._latest, self._error
        if error:
            return error
        now = time.monotonic()
        if self._thread is None:
            return f"{self.name}: not started"
        since = latest.time if latest is not None else self._started
        if now - since > self.frame_timeout_s:
            what = "no frame yet" if latest is None else "no new frame"
            return f"{self.name}: {what} for more than {self.frame_timeout_s:g} s"
        return None

    async def wait_frame(self, newer_than: int = 0, timeout_s: float | None = None) -> Frame:
        """The latest frame once its id exceeds ``newer_than``; CameraError when none comes."""
        timeout = self.frame_timeout_s if timeout_s is None else timeout_s
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while True:
            frame = self.latest
            if frame is not None and frame.id > newer_than:
                return frame
            with self._lock:
                error = self._error
            if error:
                raise CameraError(error)
            remaining = end - loop.time()
            if remaining <= 0:
                raise CameraError(self.fault or f"{self.name}: no new frame for {timeout:.1f} s")
            event = self._event
            if event is None:
                await asyncio.sleep(min(remaining, self.retry_s))
                continue
            try:
                async with asyncio.timeout(min(remaining, self.frame_timeout_s)):
                    await event.wait()
            except TimeoutError:
                continue

    # -- the thread -------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self.grabber.open()
        except (GraspdError, OSError) as err:
            self._set_error(str(err))
            return
        period = 1.0 / self.rate_hz
        try:
            while not self._stop.is_set():
                t0 = time.monotonic()
                try:
                    got = self.grabber.grab()
                except SourceEnded as err:
                    self._set_error(str(err))
                    return
                except (GraspdError, OSError) as err:
                    log.warning("grab_failed", source=self.name, error=str(err))
                    got = None
                except Exception as err:  # a decoder's own error (cv2.error, ...): skip it
                    log.error("grab_failed", source=self.name, error=f"{type(err).__name__}: "
                              f"{' '.join(str(err).split())}")
                    got = None
                if got is None:
                    self._stop.wait(self.retry_s)
                    continue
                self._publish(*got)
                if self.grabber.paced:
                    self._stop.wait(max(0.0, period - (time.monotonic() - t0)))
        finally:
            try:
                self.grabber.close()
            except (GraspdError, OSError) as err:
                log.warning("close_failed", source=self.name, error=str(err))

    def _publish(self, image: Pixels, origin: str) -> None:
        if self.undistort is not None:
            image = self.undistort(image)
        frame = Frame(next(self._ids), image, time.monotonic(), time.time(), origin)
        with self._lock:
            self._latest = frame
        self.frames += 1
        self._wake()

    def _set_error(self, message: str) -> None:
        with self._lock:
            self._error = message
        log.error("source_failed", source=self.name, error=message)
        self._wake()

    def _wake(self) -> None:
        loop, event = self._loop, self._event
        if loop is None or event is None:
            return
        with contextlib.suppress(RuntimeError):  # a closed loop: nobody waits any more
            loop.call_soon_threadsafe(self._renew_event, event)

    def _renew_event(self, event: asyncio.Event) -> None:
        self._event = asyncio.Event()
        event.set()


# -- the grabbers -----------------------------------------------------------------------------

class CameraGrabber(Grabber):
    """An OpenCV ``VideoCapture``: device index, device path, video file or stream URL."""

    paced = False

    def __init__(self, device: str, width_px: int = 0, height_px: int = 0,
                 auto_exposure: bool = True, exposure: float = 0.0,
                 max_image_px: int = 4096, colour: bool = False) -> None:
        self.device = device
        self.colour = colour
        self.width_px, self.height_px = width_px, height_px
        self.auto_exposure, self.exposure = auto_exposure, exposure
        self.max_image_px = max_image_px
        self.name = f"camera {device}"
        self._cap: Any = None

    def open(self) -> None:
        import cv2

        target: int | str = int(self.device) if self.device.isdigit() else self.device
        cap = cv2.VideoCapture(target)
        if not cap.isOpened():
            cap.release()
            raise CameraError(f"camera: cannot open {self.device!r}")
        if self.width_px:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width_px)
        if self.height_px:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height_px)
        if not self.auto_exposure:
            # V4L2 takes 1 for manual exposure, 3 for aperture priority (auto).
            cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)
            cap.set(cv2.CAP_PROP_EXPOSURE, self.exposure)
        self._cap = cap

    def grab(self) -> tuple[Pixels, str] | None:
        ok, image = self._cap.read()
        if not ok or image is None:
            return None
        what = f"camera {self.device}"
        if self.colour and image.ndim == 3:  # a colour frame needs no grey copy
            h, w = image.shape[:2]
            bgr = colour_of(image, *limited_size(w, h, self.max_image_px), what=what)
            if bgr is not None:
                return bgr, self.name
        grey = to_grey(image, what=what)
        if max(grey.shape) > self.max_image_px:
            grey = limit_size(grey, self.max_image_px).grey
        return grey, self.name

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def replay_files(spec: str) -> list[Path]:
    """The image files a replay spec names: a directory's images, or a glob, in name order."""
    p = Path(spec).expanduser()
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
    else:
        files = sorted(Path(f) for f in glob.glob(str(p)) if Path(f).is_file())
    return files


class ReplayGrabber(Grabber):
    """Image files in name order, looping (or ending) after the last."""

    def __init__(self, files: Sequence[Path], loop: bool = True, max_image_px: int = 4096,
                 name: str = "replay", max_input_mpx: float = MAX_INPUT_MPX,
                 colour: bool = False) -> None:
        self.colour = colour
        if not files:
            raise CameraError(f"{name}: no image files to replay")
        self.files = list(files)
        self.loop = loop
        self.max_image_px = max_image_px
        self.max_input_mpx = max_input_mpx
        self.name = name
        self._next = 0

    @classmethod
    def from_spec(cls, spec: str, loop: bool = True, max_image_px: int = 4096,
                  max_input_mpx: float = MAX_INPUT_MPX, colour: bool = False) -> ReplayGrabber:
        if not spec:
            raise CameraError("replay: camera.replay is empty (a directory or a glob of images)")
        files = replay_files(spec)
        if not files:
            raise CameraError(f"replay: no image files match {spec!r}")
        return cls(files, loop, max_image_px, name=f"replay {spec}", max_input_mpx=max_input_mpx,
                   colour=colour)

    def grab(self) -> tuple[Pixels, str] | None:
        if self._next >= len(self.files):
            if not self.loop:
                raise SourceEnded(f"{self.name}: ended after {len(self.files)} images")
            self._next = 0
        path = self.files[self._next]
        self._next += 1
        try:
            img = read_image(path, self.max_image_px, self.max_input_mpx, colour=self.colour)
        except InputError as err:
            raise CameraError(str(err)) from err
        return img.pixels, str(path)

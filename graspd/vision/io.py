"""Reading images: any common format, depth and channel layout becomes one grey uint8 frame.

Segmentation works on a single grey channel, so the conversion happens here, once:

* PNG, JPEG, BMP, TIFF (whatever OpenCV decodes), grey or colour (BGR order, as OpenCV gives
  it), 8- or 16-bit integers (16-bit is mapped by ``v / 257``, so full range stays full range),
  or floats in [0, 1].
* Alpha is composited away: transparent pixels become *background*. When the border of the
  image is mostly opaque, the background grey is the median of the opaque border pixels (the
  scene's own background); when the border is mostly transparent (a cut-out object), it is
  black or white, whichever contrasts more with the opaque pixels.
* An image whose longest side exceeds ``max_image_px`` is downscaled (area averaging) and the
  result says so: a note for the user and the scale, which :meth:`LoadedImage.calibration_for`
  folds into the calibration so millimetres stay right.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.calibration import Calibration
from graspd.errors import InputError
from graspd.vision import header
from graspd.vision.colour import is_grey

Grey = NDArray[np.uint8]


@dataclass(frozen=True)
class LoadedImage:
    """A frame ready for segmentation, and what was done to get it."""

    grey: Grey  # (H, W) uint8
    path: str | None
    original_size: tuple[int, int]  # (width, height) before any downscaling
    scale: tuple[float, float] = (1.0, 1.0)  # (sx, sy): new pixels per original pixel
    notes: tuple[str, ...] = ()
    colour: NDArray[np.uint8] | None = None  # (H, W, 3) BGR when asked for and not grey

    def mapped(self, fn: Callable[[NDArray[np.uint8]], NDArray[np.uint8]], note: str
               ) -> LoadedImage:
        """The same image with ``fn`` applied to its frames (e.g. undistortion), noted."""
        colour = None if self.colour is None else fn(self.colour)
        return dataclasses.replace(self, grey=fn(self.grey), colour=colour,
                                   notes=(*self.notes, note))

    @property
    def pixels(self) -> NDArray[np.uint8]:
        """What segmentation takes: the colour frame when there is one, else the grey."""
        return self.colour if self.colour is not None else self.grey

    @property
    def width(self) -> int:
        return int(self.grey.shape[1])

    @property
    def height(self) -> int:
        return int(self.grey.shape[0])

    def calibration_for(self, cal: Calibration) -> Calibration:
        """``cal`` (for the original image) re-expressed for the possibly downscaled frame."""
        sx, sy = self.scale
        if sx == 1.0 and sy == 1.0:
            return cal
        H = cal.H @ np.diag([1.0 / sx, 1.0 / sy, 1.0])
        return Calibration(H, cal.mm_per_px / float(np.sqrt(sx * sy)))


def read_image(path: str | Path, max_image_px: int = 4096,
               max_input_mpx: float = header.MAX_INPUT_MPX, colour: bool = False) -> LoadedImage:
    """Read an image file as a grey frame (and, with ``colour``, its BGR colour frame when it
    has colour); every failure is a one-line :class:`InputError`."""
    p = Path(path)
    data = header.read_checked_image(p, max_input_mpx)
    try:
        decoded = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    except cv2.error:  # a header the checks passed that the decoder still rejects
        decoded = None
    if decoded is None:
        raise InputError(f"image: {p} is not a readable image (PNG, JPEG, BMP or TIFF)")
    grey = to_grey(decoded, what=f"image: {p}")
    loaded = limit_size(grey, max_image_px, path=str(p))
    if colour:
        bgr = colour_of(decoded, loaded.width, loaded.height, what=f"image: {p}")
        if bgr is not None:
            loaded = dataclasses.replace(loaded, colour=bgr)
    return loaded


def colour_of(decoded: NDArray[np.generic], width: int, height: int, what: str = "image"
              ) -> NDArray[np.uint8] | None:
    """The BGR uint8 frame of a decoded colour image at ``width`` x ``height`` (area-averaged
    when smaller), or None when it has no colour (grey, or three equal channels)."""
    if decoded.ndim != 3 or decoded.shape[2] < 3:
        return None
    bgr = to_bgr(decoded, what=what)
    if is_grey(bgr):
        return None
    if bgr.shape[:2] != (height, width):
        bgr = np.asarray(cv2.resize(bgr, (width, height), interpolation=cv2.INTER_AREA),
                         np.uint8)
    return np.asarray(bgr, np.uint8)


def to_bgr(image: NDArray[np.generic], what: str = "image") -> NDArray[np.uint8]:
    """A decoded BGR or BGRA image (uint8/uint16/float) as BGR uint8; alpha is composited
    over the grey background :func:`to_grey` uses, in every channel."""
    a = np.asarray(image)
    if a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3:
        return a  # already what is asked for: no float round trip
    unit = _to_unit(a, what)
    bgr = unit[:, :, :3]
    if unit.shape[2] == 4:
        alpha = unit[:, :, 3]
        g = np.asarray(cv2.cvtColor(np.ascontiguousarray(bgr), cv2.COLOR_BGR2GRAY), np.float32)
        bg = (_composite(g, alpha) - alpha * g) / np.maximum(1.0 - alpha, 1e-6)
        bgr = alpha[:, :, None] * bgr + (1.0 - alpha[:, :, None]) * bg[:, :, None]
    return np.asarray(np.clip(np.rint(bgr * 255.0), 0, 255).astype(np.uint8))


def to_grey(image: NDArray[np.generic], what: str = "image") -> Grey:
    """Any decoded image array (grey, BGR, BGRA, grey+alpha; uint8/uint16/float) as grey uint8."""
    a = np.asarray(image)
    if a.ndim not in (2, 3) or a.size == 0 or min(a.shape[:2]) == 0:
        raise InputError(f"{what} is empty or not an image (shape {a.shape})")
    if a.ndim == 3 and a.shape[2] not in (1, 2, 3, 4):
        raise InputError(f"{what} has {a.shape[2]} channels; expected 1 to 4")
    if a.dtype == np.uint8 and a.ndim == 2:
        return a
    unit = _to_unit(a, what)  # float32 in [0, 1], channels kept
    if unit.ndim == 2:
        g = unit
    else:
        ch = unit.shape[2]
        alpha = unit[:, :, -1] if ch in (2, 4) else None
        if ch in (1, 2):
            g = unit[:, :, 0]
        else:
            g = np.asarray(cv2.cvtColor(np.ascontiguousarray(unit[:, :, :3]),
                                        cv2.COLOR_BGR2GRAY), dtype=np.float32)
        if alpha is not None:
            g = _composite(g, alpha)
    return np.asarray(np.clip(np.rint(g * 255.0), 0, 255).astype(np.uint8))


def _to_unit(a: NDArray[np.generic], what: str) -> NDArray[np.float32]:
    if a.dtype == np.uint8:
        return a.astype(np.float32) / np.float32(255.0)
    if a.dtype == np.uint16:
        return a.astype(np.float32) / np.float32(65535.0)
    if np.issubdtype(a.dtype, np.floating):
        f = np.nan_to_num(a.astype(np.float32), nan=0.0, posinf=1.0, neginf=0.0)
        return np.asarray(np.clip(f, 0.0, 1.0), dtype=np.float32)
    raise InputError(f"{what} has unsupported pixel type {a.dtype}")


def _composite(g: NDArray[np.float32], alpha: NDArray[np.float32]) -> NDArray[np.float32]:
    """Composite grey ``g`` over the background grey (see the module docstring)."""
    border_g = border_pixels(g)
    border_a = border_pixels(alpha)
    opaque = border_a > 0.5
    if opaque.mean() > 0.5:
        bg = float(np.median(border_g[opaque]))
    else:
        inner = g[alpha > 0.5]
        bg = 1.0 if inner.size and float(np.median(inner)) < 0.5 else 0.0
    return np.asarray(alpha * g + (1.0 - alpha) * np.float32(bg), dtype=np.float32)


def border_pixels(a: NDArray[Any]) -> NDArray[Any]:
    """The pixels of the one-pixel frame around an image, as a flat array."""
    return np.concatenate([a[0, :], a[-1, :], a[1:-1, 0], a[1:-1, -1]])


def limited_size(w: int, h: int, max_image_px: int) -> tuple[int, int]:
    """The size a ``w`` x ``h`` frame is planned at: longest side at most ``max_image_px``."""
    if max(w, h) <= max_image_px:
        return w, h
    f = max_image_px / max(w, h)
    return max(1, round(w * f)), max(1, round(h * f))


def limit_size(grey: Grey, max_image_px: int, path: str | None = None) -> LoadedImage:
    """Downscale ``grey`` so its longest side is at most ``max_image_px``, saying so."""
    h, w = grey.shape
    if max(w, h) <= max_image_px:
        return LoadedImage(grey, path, (w, h))
    nw, nh = limited_size(w, h, max_image_px)
    small = cv2.resize(grey, (nw, nh), interpolation=cv2.INTER_AREA)
    sx, sy = nw / w, nh / h
    note = (f"image: downscaled {w}x{h} to {nw}x{nh} (longest side above "
            f"vision.max_image_px = {max_image_px}); mm_per_px scaled by {1 / sx:.4g}")
    return LoadedImage(np.asarray(small, dtype=np.uint8), path, (w, h), (sx, sy), (note,))
